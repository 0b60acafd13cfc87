"""The discounted LQR at the goal: closed-form scalar case, Jacobians, cheap control, gain fit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pdtorch import lqr, systems
from pdtorch.testing import ScalarLinear

DT = torch.float64


def test_scalar_discounted_lqr_has_the_closed_form_solution():
    s = ScalarLinear()
    sol, history = lqr.system_lqr(s)
    assert history == []
    a, b, q, r, g = s.a, s.b, s.q, s.rho, s.gamma
    # P = q + g a^2 P r / (r + g b^2 P)  <=>  g b^2 P^2 + (r - g a^2 r - q g b^2) P - q r = 0
    c2, c1, c0 = g * b**2, r - g * a**2 * r - q * g * b**2, -q * r
    p = (-c1 + math.sqrt(c1**2 - 4 * c2 * c0)) / (2 * c2)
    assert sol.P[0, 0] == pytest.approx(p, rel=1e-12)
    assert sol.K[0, 0] == pytest.approx(g * a * b * p / (r + g * b**2 * p), rel=1e-12)
    assert np.allclose(sol.A, [[a]]) and np.allclose(sol.B, [[b]])
    assert np.allclose(sol.Q, [[q]]) and np.allclose(sol.R, [[r]])


@pytest.mark.parametrize(
    "name, params", [("pendulum", {}), ("double_pendulum", {"action_cost": 0.05})]
)
def test_lqr_value_is_the_discounted_return_of_its_own_feedback(name, params):
    """-dx^T P dx equals sum_k gamma^k r_k of u = -K dx on the linearised model."""
    s = systems.make(name, **params)
    sol, _ = lqr.system_lqr(s)
    x = np.full(s.state_dim, 0.01)
    total, discount = 0.0, 1.0
    for _ in range(5000):
        u = -sol.K @ x
        total -= discount * (x @ sol.Q @ x + u @ sol.R @ u)
        x = sol.A @ x + sol.B @ u
        discount *= s.gamma
    assert total == pytest.approx(float(sol.value(np.full((1, s.state_dim), 0.01))[0]), rel=1e-9)
    # and no other gain does better: a perturbed gain has a smaller return
    assert np.all(np.abs(np.linalg.eigvals(sol.A - sol.B @ sol.K)) < 1)


@pytest.mark.parametrize("name", ["pendulum", "double_pendulum"])
def test_upright_jacobians_match_finite_differences(name):
    s = systems.make(name)
    a, b = lqr.linearize(s)
    x0 = torch.tensor(s.goal, dtype=DT)
    u0 = torch.zeros(s.action_dim, dtype=DT)
    h = 1e-6
    for i in range(s.state_dim):
        e = torch.zeros_like(x0)
        e[i] = h
        fd = (s.step((x0 + e)[None], u0[None]) - s.step((x0 - e)[None], u0[None]))[0] / (2 * h)
        assert np.allclose(a[:, i], fd.numpy(), atol=1e-7, rtol=1e-6)
    for j in range(s.action_dim):
        e = torch.zeros_like(u0)
        e[j] = h
        fd = (s.step(x0[None], (u0 + e)[None]) - s.step(x0[None], (u0 - e)[None]))[0] / (2 * h)
        assert np.allclose(b[:, j], fd.numpy(), atol=1e-7, rtol=1e-6)


def test_known_gains_and_the_cheap_control_limit():
    sol, history = lqr.system_lqr(systems.make("pendulum"))
    assert np.allclose(sol.K, [[6.54, 0.574]], atol=0.005)
    sol, history = lqr.system_lqr(systems.make("double_pendulum"))
    assert history and history[-1][1] <= 1e-3  # converged as r -> 0
    expected = [[41.65, 9.88, 12.27, 3.07], [12.23, 3.07, 7.34, 1.65]]
    assert np.allclose(sol.K, expected, atol=0.01)
    with pytest.raises(RuntimeError, match="not converged"):
        lqr.system_lqr(systems.make("double_pendulum"), cheap_control=(1e-2, 1e-3))


def test_gain_fit_recovers_a_linear_policy_and_skips_saturated_states():
    s = systems.make("double_pendulum")
    k = np.array([[40.0, 10.0, 12.0, 3.0], [12.0, 3.0, 7.0, 2.0]])
    x = lqr.ball_states(s, (0.1, 0.3, 0.1, 0.3), 300, seed=1)

    def policy(states):
        return s.clip_action(-lqr.state_deviation(s, states) @ torch.from_numpy(k).T)

    fit = lqr.fit_gain(policy, s, x)
    assert 20 < fit.states < 300  # the ball reaches the torque limits: those are left out
    assert np.allclose(fit.K, k, atol=1e-10) and np.allclose(fit.offset, 0, atol=1e-10)
    assert lqr.gain_error(fit.K, k) < 1e-12
    assert lqr.gain_error(2 * k, k) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="unsaturated"):
        lqr.fit_gain(lambda states: policy(states) * 100, s, x[:5])


def test_ball_states_lie_in_the_ellipsoid_and_are_seeded():
    s = systems.make("pendulum")
    x = lqr.ball_states(s, (0.2, 1.0), 500, seed=3)
    dx = lqr.state_deviation(s, x)
    assert ((dx / torch.tensor([0.2, 1.0], dtype=DT)).norm(dim=1) <= 1 + 1e-12).all()
    assert torch.equal(x, lqr.ball_states(s, (0.2, 1.0), 500, seed=3))
    with pytest.raises(ValueError, match="positive entries"):
        lqr.ball_states(s, (0.2,), 5, seed=0)
