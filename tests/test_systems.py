"""Dynamics of the benchmark systems: conservation, equilibria, a reference integrator,
hand-computed mountain-car steps, wrapping/saturation, rewards, and the registry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.integrate import solve_ivp

from pdtorch import systems
from pdtorch.systems import wrap_angle

F64 = torch.float64


def t(rows) -> torch.Tensor:
    return torch.tensor(rows, dtype=F64)


def _max_energy_drift(system, x0: torch.Tensor, seconds: float = 10.0) -> float:
    """Largest |E(t) - E(0)| over ``seconds`` of unforced step() calls, relative to the
    system's potential-energy scale (energy itself can be ~0, so not relative to E(0))."""
    if system.name == "pendulum":
        scale = system.m * system.g * system.l
    else:
        _, _, _, g1, g2 = system.coefficients
        scale = g1 + g2
    u = torch.zeros(x0.shape[0], system.action_dim, dtype=F64)
    e0 = system.energy(x0)
    x, worst = x0, 0.0
    for _ in range(round(seconds / system.dt)):
        x = system.step(x, u)
        worst = max(worst, float(((system.energy(x) - e0).abs() / scale).max()))
    return worst


PENDULUM_STARTS = t([[math.pi / 2, 0.0], [-math.pi + 0.1, 5.0], [0.3, -20.0], [2.0, 10.0]])
DOUBLE_STARTS = t(
    [[math.pi / 2, 0.0, 0.0, 0.0], [-math.pi + 0.3, 1.0, 0.5, -2.0], [0.3, -2.0, 2.0, 3.0]]
)


def test_pendulum_conserves_energy_when_undamped():
    # b = 0 and K = 0 remove friction and back-EMF damping. With the default 20 RK4
    # substeps the drift over 10 s is ~1e-7 of m g l (measured); bound 1e-6. The starts
    # include full rotations (20 rad/s) that cross the +-pi wrap many times.
    pend = systems.make("pendulum", b=0.0, K=0.0)
    assert _max_energy_drift(pend, PENDULUM_STARTS) < 1e-6


def test_double_pendulum_conserves_energy_when_undamped():
    # Large max_speed so saturation never clips (speeds reach ~25 rad/s).
    # Default 5 substeps: drift ~3.6e-5 of (g1 + g2); 20 substeps: ~6e-8.
    dp = systems.make("double_pendulum", b1=0.0, b2=0.0, max_speed=1e3)
    assert _max_energy_drift(dp, DOUBLE_STARTS) < 1e-4
    fine = systems.make("double_pendulum", b1=0.0, b2=0.0, max_speed=1e3, substeps=20)
    assert _max_energy_drift(fine, DOUBLE_STARTS) < 1e-6


@pytest.mark.parametrize(
    ("name", "overrides", "starts"),
    [
        ("pendulum", {"b": 0.0, "K": 0.0}, PENDULUM_STARTS),
        ("double_pendulum", {"b1": 0.0, "b2": 0.0, "max_speed": 1e3}, DOUBLE_STARTS),
    ],
)
def test_energy_drift_is_integration_error(name, overrides, starts):
    """The drift shrinks at least 8x when the step halves (RK4: ~16-32x measured); a
    modelling error (a wrong Coriolis or gravity term) would give drift that does not."""
    coarse = _max_energy_drift(systems.make(name, substeps=5, **overrides), starts, 5.0)
    fine = _max_energy_drift(systems.make(name, substeps=10, **overrides), starts, 5.0)
    assert coarse > 0 and fine < coarse / 8


def test_damping_dissipates_energy():
    pend = systems.make("pendulum")
    x = t([[0.3, -20.0]])
    e0 = pend.energy(x)
    for _ in range(40):
        x = pend.step(x, t([[0.0]]))
    assert float(pend.energy(x)) < float(e0) - 1e-3


@pytest.mark.parametrize(
    ("name", "states"),
    [
        ("pendulum", [[0.0, 0.0], [math.pi, 0.0], [-math.pi, 0.0]]),
        (
            "double_pendulum",
            [
                [0.0, 0.0, 0.0, 0.0],
                [math.pi, 0.0, 0.0, 0.0],
                [-math.pi, 0.0, 0.0, 0.0],
                [0.0, 0.0, -math.pi, 0.0],
                [-math.pi, 0.0, -math.pi, 0.0],
            ],
        ),
    ],
)
def test_equilibria_under_zero_action(name, states):
    system = systems.make(name)
    x = t(states)
    u = torch.zeros(x.shape[0], system.action_dim, dtype=F64)
    for _ in range(20):
        x_next = system.step(x, u)
        diff = x_next - x
        for d, per in enumerate(system.periodic):
            if per:
                diff[:, d] = wrap_angle(diff[:, d])
        assert diff.abs().max() < 1e-12
        x = x_next


@pytest.mark.parametrize(("name", "angle_dim"), [("pendulum", 0), ("double_pendulum", 0)])
def test_upright_is_unstable_and_hanging_is_stable(name, angle_dim):
    """Angle 0 is upright: a small offset there grows, at pi it stays small."""
    system = systems.make(name)
    n = system.state_dim
    up, down = torch.zeros(1, n, dtype=F64), torch.zeros(1, n, dtype=F64)
    up[0, angle_dim], down[0, angle_dim] = 1e-3, math.pi - 1e-3
    u = torch.zeros(1, system.action_dim, dtype=F64)
    for _ in range(40):  # 2 s
        up, down = system.step(up, u), system.step(down, u)
    assert abs(float(up[0, angle_dim])) > 0.1
    assert abs(float(wrap_angle(down[0, angle_dim] - math.pi))) < 2e-3


@pytest.mark.parametrize("name", ["pendulum", "double_pendulum"])
def test_step_matches_dop853_reference(name):
    system = systems.make(name)
    n, m = system.state_dim, system.action_dim
    gen = torch.Generator().manual_seed(7)
    low, high = system.state_bounds()
    speed = torch.tensor([0.0 if p else 0.3 for p in system.periodic], dtype=F64)
    scale = torch.where(speed > 0, speed, torch.ones_like(speed))
    x = low * scale + (high - low) * scale * torch.rand(10, n, generator=gen, dtype=F64)
    a_low, a_high = system.action_bounds()
    # actions up to 1.5x the bounds: step() must clip them before integrating
    u = 1.5 * (a_low + (a_high - a_low) * torch.rand(10, m, generator=gen, dtype=F64))
    got = system.step(x, u)
    for i in range(x.shape[0]):
        ui = torch.clamp(u[i : i + 1], a_low, a_high)

        def f(_t, y, ui=ui):
            return system.derivative(torch.tensor(y[None], dtype=F64), ui)[0].numpy()

        sol = solve_ivp(f, (0.0, system.dt), x[i].numpy(), method="DOP853", rtol=1e-10, atol=1e-12)
        ref = torch.tensor(sol.y[:, -1], dtype=F64)
        diff = got[i] - ref
        for d, per in enumerate(system.periodic):
            if per:
                diff[d] = wrap_angle(diff[d : d + 1])[0]
            else:
                # the reference too is saturated like the model (rarely active here)
                diff[d] = got[i, d] - ref[d].clamp(low[d], high[d])
        assert diff.abs().max() < 1e-6, (i, diff)


def test_pendulum_angles_wrap_and_speeds_saturate():
    pend = systems.make("pendulum", max_speed=1.0)
    # theta = pi - 0.01 moving up at 0.99 rad/s crosses pi -> wraps to near -pi
    x = pend.step(
        t([[math.pi - 0.01, 0.99], [0.5, 0.99], [-0.5, -0.99]]), t([[0.0], [3.0], [-3.0]])
    )
    assert -math.pi <= float(x[0, 0]) < -math.pi + 0.1
    # gravity + full voltage accelerate beyond 1 rad/s: saturated exactly at the bound
    assert float(x[1, 1]) == 1.0 and float(x[2, 1]) == -1.0
    # many steps of a free rotation: always inside [-pi, pi)
    free = systems.make("pendulum", b=0.0, K=0.0)
    x = t([[0.0, 25.0], [1.0, -25.0]])
    for _ in range(100):
        x = free.step(x, torch.zeros(2, 1, dtype=F64))
        assert ((x[:, 0] >= -math.pi) & (x[:, 0] < math.pi)).all()


def test_double_pendulum_saturates_both_speeds():
    dp = systems.make("double_pendulum")
    s = dp.max_speed
    x = dp.step(t([[0.0, s - 1e-3, 0.0, -s + 1e-3]]), t([[3.0, -1.0]]))
    assert float(x[0, 1]) == s and float(x[0, 3]) == -s


def test_wrap_angle_range_including_float_edge_cases():
    a = t([np.nextafter(-math.pi, -4.0), -math.pi, math.pi, 3 * math.pi, -3 * math.pi, 7.0, -7.0])
    w = wrap_angle(a)
    assert ((w >= -math.pi) & (w < math.pi)).all(), w
    assert torch.allclose(torch.cos(w), torch.cos(a)) and torch.allclose(torch.sin(w), torch.sin(a))


# -------------------------------------------------------------- mountain car
# Hand-computed from the dynamics in MountainCar3D's docstring:
# v <- clip(v + 0.001 a - 0.0025 cos(3 p), +-0.07), p <- p + v, clip p to [-1.2, 0.6]
# and zero v where a bound is hit moving outward.
# The cosines are written out: cos(-1.5) = 0.0707372016677029, cos(0.9) = 0.6216099682706644,
# cos(-3) = -0.9899924966004454, cos(-3.54) = -0.9216800341052034,
# cos(1.74) = -0.16839744794907702, cos(1.8) = -0.2272020946930871,
# cos(-3.6) = -0.896758416334147, cos(1.77) = -0.197888814609109.
_VX_A = 0.01 + 0.001 * 1.0 - 0.0025 * 0.0707372016677029
_VY_A = -0.02 + 0.001 * -0.5 - 0.0025 * 0.6216099682706644
_VY_D = 0.0 - 0.0025 * -0.896758416334147
_VX_E = 0.01 + 0.001 * -1.0 - 0.0025 * -0.896758416334147
MOUNTAIN_CAR_CASES = [
    # plain step
    ([-0.5, 0.3, 0.01, -0.02], [1.0, -0.5], [-0.5 + _VX_A, 0.3 + _VY_A, _VX_A, _VY_A]),
    # a_x = 2 is clipped to 1; vx = 0.068 + 0.001 + 0.0025 * 0.98999 = 0.0715 -> 0.07,
    # vy = -0.069 - 0.001 - 0.0025 = -0.0725 -> -0.07
    ([-1.0, 0.0, 0.068, -0.069], [2.0, -1.0], [-1.0 + 0.07, 0.0 - 0.07, 0.07, -0.07]),
    # x below min moving left, y above max moving right: both stop at the bounds
    # (vx = -0.05 + 0.0025 * 0.92168 < 0, vy = 0.05 + 0.0025 * 0.16840 > 0)
    ([-1.18, 0.58, -0.05, 0.05], [0.0, 0.0], [-1.2, 0.6, 0.0, 0.0]),
    # at rest on the bounds: x = 0.6 is pulled outward (vx = +0.000568) -> stays, stops;
    # y = -1.2 is pulled inward (vy = +0.002242) -> moves, keeps its velocity
    ([0.6, -1.2, 0.0, 0.0], [0.0, 0.0], [0.6, -1.2 + _VY_D, 0.0, _VY_D]),
    # per coordinate: x leaves the min bound inward, y hits the max bound
    # (vy = 0.03 + 0.001 + 0.0025 * 0.19789 = 0.0315 -> y = 0.6215 > 0.6)
    ([-1.2, 0.59, 0.01, 0.03], [-1.0, 1.0], [-1.2 + _VX_E, 0.6, _VX_E, 0.0]),
]


@pytest.mark.parametrize(("x", "u", "expected"), MOUNTAIN_CAR_CASES)
def test_mountain_car_hand_computed_step(x, u, expected):
    car = systems.make("mountain_car_3d")
    got = car.step(t([x]), t([u]))[0]
    assert torch.allclose(got, t(expected), rtol=0, atol=1e-15), (got.tolist(), expected)


def test_mountain_car_batched_equals_rowwise():
    car = systems.make("mountain_car_3d")
    xs = t([c[0] for c in MOUNTAIN_CAR_CASES])
    us = t([c[1] for c in MOUNTAIN_CAR_CASES])
    assert torch.allclose(car.step(xs, us), t([c[2] for c in MOUNTAIN_CAR_CASES]), atol=1e-15)


# -------------------------------------------------------------- rewards
def test_rewards_hand_computed():
    pend = systems.make("pendulum")
    # theta = 2 pi - 0.5 wraps to -0.5; u = 4 V is clipped to 3 V
    r = pend.reward(t([[2 * math.pi - 0.5, 2.0]]), t([[4.0]]))
    assert float(r) == pytest.approx(-(5 * 0.25 + 0.1 * 4.0 + 9.0), abs=1e-12)
    dp = systems.make("double_pendulum")
    r = dp.reward(t([[0.5, 1.0, -0.2, 2.0]]), t([[1.0, 1.0]]))
    assert float(r) == pytest.approx(-(0.25 + 0.05 * 1.0 + 0.04 + 0.05 * 4.0), abs=1e-12)
    car = systems.make("mountain_car_3d")
    r = car.reward(t([[0.2, 0.7, 0.01, 0.0]]), t([[1.0, 0.0]]))
    assert float(r) == pytest.approx(-(0.3 + 0.2), abs=1e-12)


def test_step_rejects_bad_shapes():
    pend = systems.make("pendulum")
    with pytest.raises(ValueError, match=r"states must have shape \(B, 2\)"):
        pend.step(t([0.0, 0.0]), t([[0.0]]))
    with pytest.raises(ValueError, match=r"actions must have shape \(1, 1\)"):
        pend.step(t([[0.0, 0.0]]), t([[0.0, 1.0]]))


# -------------------------------------------------------------- registry
def test_registry_names_and_make():
    assert {"double_pendulum", "mountain_car_3d", "pendulum"} <= set(systems.names())
    assert systems.make("pendulum", b=0.0).b == 0.0
    assert systems.make("pendulum").params()["R"] == 9.5


def test_unknown_system_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown system 'cartpole'") as err:
        systems.make("cartpole")
    for name in systems.names():
        assert name in str(err.value)


def test_unknown_override_lists_valid_parameters():
    with pytest.raises(ValueError, match="'mass'") as err:
        systems.make("pendulum", mass=1.0)
    msg = str(err.value)
    for field in ("J", "m", "b", "K", "R", "max_voltage", "substeps"):
        assert f" {field}" in msg or f"{field}," in msg


# -------------------------------------------------------------- each fact stored once
@pytest.mark.parametrize("name", ["mountain_car_3d", "gym_mountain_car"])
def test_goal_position_moves_reward_grid_centre_and_success_test_together(name):
    from pdtorch import config as cfg

    default, moved = systems.make(name), systems.make(name, goal_position=0.2)
    assert moved.goal[0] == 0.2 and default.goal[0] == default.goal_position != 0.2
    grid = [{"count": 9, "exponent": 2.0}] * default.state_dim
    for system, goal in ((default, default.goal_position), (moved, 0.2)):
        config = {"systems": {name: {"params": system.params(), "grid": grid}}}
        cores = cfg.build_partition(config, name).cores[0]
        assert bool((cores == goal).any()), (goal, cores)  # the grid is centred on the goal
        at_goal = torch.tensor([system.goal], dtype=F64)
        assert float(system.state_error(at_goal)) == 0.0  # the success test measures to it
    at_new_goal = torch.tensor([moved.goal], dtype=F64)
    assert float(default.state_error(at_new_goal)) > 0.0
    if name == "mountain_car_3d":  # reward: 0 on the goal, negative elsewhere
        u = torch.zeros(1, 2, dtype=F64)
        assert float(moved.reward(at_new_goal, u)) == 0.0
        assert float(default.reward(at_new_goal, u)) < 0.0
    else:  # reward: the bonus of the step that reaches the goal line
        x = torch.tensor([[0.19, 0.02]], dtype=F64)
        u = torch.zeros(1, 1, dtype=F64)
        assert bool(moved.terminal(moved.step(x, u)))
        assert not bool(default.terminal(default.step(x, u)))
        assert float(moved.reward(x, u)) == moved.goal_reward
        assert float(default.reward(x, u)) == 0.0


def test_terminal_states_exactly_where_terminal_is_overridden():
    for name in systems.names():
        system = systems.make(name)
        overrides = type(system).terminal is not systems.System.terminal
        assert system.has_terminal_states == overrides, name
    assert systems.make("gym_mountain_car").has_terminal_states
    assert not systems.make("pendulum").has_terminal_states


def test_a_system_must_implement_the_model():
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class NoReward(systems.System):
        state_names = ("x",)
        action_names = ("u",)

        def state_bounds(self):
            return t([0.0]), t([1.0])

        def action_bounds(self):
            return t([0.0]), t([1.0])

        def discrete_actions(self):
            return [[0.0, 1.0]]

        def canonical_start(self):
            return t([0.0])

        def step(self, x, u):
            return x

    with pytest.raises(TypeError, match="abstract method '?reward"):
        NoReward()
    with pytest.raises(TypeError, match="abstract"):
        systems.System()


# ------------------------------------------------------------------ double pendulum, by hand
# Worked out by hand for l1 = l2 = 0.4 m, m1 = 1.25 kg, m2 = 0.8 kg, g = 9.81 m/s^2 from the
# two-link arm's P1/P2/P3 form, c_i = l_i / 2, I_i = m_i l_i^2 / 3:
#   I1 = 1.25 * 0.16 / 3 = 0.0666..., I2 = 0.8 * 0.16 / 3 = 0.04266...
#   P1 = m1 c1^2 + m2 l1^2 + I1 = 0.05 + 0.128 + 0.0666... = 0.24466...
#   P2 = m2 c2^2 + I2 = 0.032 + 0.04266... = 0.07466...
#   P3 = m2 l1 c2 = 0.064
#   M(th) = [[P1 + P2 + 2 P3 cos th2, P2 + P3 cos th2], [P2 + P3 cos th2, P2]]
#   potential (theta = 0 upright) V = g1 cos th1 + g2 cos(th1 + th2), g1 = (m1 c1 + m2 l1) g =
#   0.57 * 9.81 = 5.5917, g2 = m2 c2 g = 0.16 * 9.81 = 1.5696; G(th) = dV/dth.
_P1, _P2, _P3 = 0.05 + 0.128 + 0.2 / 3, 0.032 + 0.128 / 3, 0.064
_HAND = [  # (theta1, theta2) -> M (row-major), G
    ((0.0, 0.0), (0.44733333333, 0.13866666667, 0.07466666667), (0.0, 0.0)),
    ((math.pi / 2, 0.0), (0.44733333333, 0.13866666667, 0.07466666667), (-7.1613, -1.5696)),
    ((math.pi / 2, -math.pi / 2), (0.31933333333, 0.07466666667, 0.07466666667), (-5.5917, 0.0)),
    ((math.pi / 6, math.pi / 3), (0.38333333333, 0.10666666667, 0.07466666667),
     (-5.5917 / 2 - 1.5696, -1.5696)),
    ((-2.0, math.pi), (0.19133333333, 0.01066666667, 0.07466666667),
     (5.5917 * math.sin(2.0) - 1.5696 * math.sin(-2.0 + math.pi),
      -1.5696 * math.sin(-2.0 + math.pi))),
]  # fmt: skip


def test_double_pendulum_coefficients_by_hand():
    dp = systems.make("double_pendulum")
    p1, p2, p3, g1, g2 = dp.coefficients
    assert (p1, p2, p3) == pytest.approx((_P1, _P2, _P3), rel=1e-12)
    assert (g1, g2) == pytest.approx((5.5917, 1.5696), rel=1e-12)


@pytest.mark.parametrize(("theta", "mass", "gravity"), _HAND)
def test_double_pendulum_mass_matrix_and_gravity_by_hand(theta, mass, gravity):
    """Recover M(theta) and G(theta) from the accelerations at rest without damping:
    theta_dd = M^-1 (u - G), so u = 0 gives -M^-1 G and unit torques give M^-1's columns."""
    dp = systems.make("double_pendulum", b1=0.0, b2=0.0)
    x = torch.tensor([[theta[0], 0.0, theta[1], 0.0]] * 3, dtype=torch.float64)
    u = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], dtype=torch.float64)
    acc = dp.derivative(x, u)[:, [1, 3]]
    m_inv = torch.stack([acc[1] - acc[0], acc[2] - acc[0]], dim=1)
    m = torch.linalg.inv(m_inv)
    m11, m12, m22 = mass
    expected = torch.tensor([[m11, m12], [m12, m22]], dtype=torch.float64)
    assert torch.allclose(m, expected, atol=1e-9, rtol=0)
    g = -(m @ acc[0])
    assert torch.allclose(g, torch.tensor(gravity, dtype=torch.float64), atol=1e-9, rtol=0)
    # the derivative's first and third components are the velocities
    assert torch.equal(dp.derivative(x, u)[:, [0, 2]], x[:, [1, 3]])


def test_default_reward_forms_are_the_papers_bit_for_bit():
    gen = torch.Generator().manual_seed(11)
    dp = systems.make("double_pendulum")
    x = torch.randn(64, 4, generator=gen, dtype=torch.float64) * 3
    u = torch.randn(64, 2, generator=gen, dtype=torch.float64) * 3
    th1, th2 = systems.wrap_angle(x[:, 0]), systems.wrap_angle(x[:, 2])
    paper = -(th1**2 + 0.05 * x[:, 1] ** 2 + th2**2 + 0.05 * x[:, 3] ** 2)
    assert torch.equal(dp.reward(x, u), paper)
    costly = systems.make("double_pendulum", action_cost=0.05)
    uc = dp.clip_action(u)
    assert torch.allclose(costly.reward(x, u), paper - 0.05 * (uc**2).sum(1), atol=1e-14)
    mc = systems.make("mountain_car_3d")
    p = torch.rand(64, 4, generator=gen, dtype=torch.float64)
    l1 = -((p[:, 0] - 0.5).abs() + (p[:, 1] - 0.5).abs())
    assert torch.equal(mc.reward(p, u), l1)
    quad = systems.make("mountain_car_3d", distance="quadratic").reward(p, u)
    assert torch.allclose(quad, -((p[:, 0] - 0.5) ** 2 + (p[:, 1] - 0.5) ** 2), atol=0)
    huber = systems.make("mountain_car_3d", distance="huber", huber_width=0.1)
    d = (p[:, :2] - 0.5).numpy()
    expected = -(np.sqrt(d**2 + 0.01) - 0.1).sum(axis=1)  # numpy, independently
    np.testing.assert_allclose(huber.reward(p, u).numpy(), expected, rtol=0, atol=1e-15)
    # smooth at the goal (zero slope, curvature 1/w per axis), the L1 slope far from it
    at_goal = torch.tensor([[0.5, 0.5, 0.0, 0.0]], dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(huber.reward(at_goal, u[:1]).sum(), at_goal)
    assert torch.equal(grad[0, :2], torch.zeros(2, dtype=torch.float64))
    far = torch.tensor([[-1.0, 0.5, 0.0, 0.0]], dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(huber.reward(far, u[:1]).sum(), far)
    assert 0.99 < float(grad[0, 0]) < 1.0  # reward rises toward the goal at L1's rate 1
    with pytest.raises(ValueError, match="distance must be one of 'l1', 'quadratic', 'huber'"):
        systems.make("mountain_car_3d", distance="l2")
    with pytest.raises(ValueError, match="huber_width must be finite and > 0"):
        systems.make("mountain_car_3d", distance="huber", huber_width=0.0)
    with pytest.raises(ValueError, match="action_cost must be finite and >= 0"):
        systems.make("double_pendulum", action_cost=-1.0)
