"""The magnetic manipulation system (magman): its step against an independent ODE solution, the
energy and friction balance, the bound rule, the goal's holding currents, bad parameters, the
Gymnasium environment, and every derivation method batched at m = 1 .. 4."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

from pdtorch import config as cfg
from pdtorch import derivation, systems
from pdtorch.derivation import Objective
from pdtorch.errors import ConfigError
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import action_grid
from pdtorch.solver import solve
from pdtorch.testing import CountingObjective

F64 = torch.float64
# the published constants, typed in again here: the reference must not read the class
ALPHA, BETA, B, MASS, SPACING = 5.52e-10, 1.75e-4, 0.0161, 0.032, 0.025


def reference_rhs(n_coils: int, u: np.ndarray, b: float = B):
    """The published ODE in numpy: x' = v, m v' = -b v + sum_i u_i g(x - x_i)."""
    coils = SPACING * np.arange(1, n_coils + 1)

    def rhs(_t, y):
        d = y[0] - coils
        force = np.sum(u * (-ALPHA * d / (d * d + BETA) ** 3))
        return [y[1], (force - b * y[1]) / MASS]

    return rhs


# states away from the rail's ends (the bound rule is tested on its own), slow and fast,
# on both sides of the coils; actions across the box
STATES = [[0.0, 0.0], [0.03, 0.1], [0.06, -0.2], [0.012, 0.05], [0.08, 0.0], [-0.02, 0.15]]
ACTIONS = [[0.6, 0.0, 0.3, 0.6], [0.0, 0.0, 0.0, 0.0], [0.3, 0.6, 0.1, 0.2], [0.45, 0.05, 0.6, 0.0]]


def batch(n_coils: int):
    x = torch.tensor([s for s in STATES for _ in ACTIONS], dtype=F64)
    u = torch.tensor([a[:n_coils] for _ in STATES for a in ACTIONS], dtype=F64)
    return x, u


def reference_step(n_coils: int, x: torch.Tensor, u: torch.Tensor, dt: float) -> np.ndarray:
    out = []
    for xi, ui in zip(x.numpy(), u.numpy(), strict=True):
        sol = solve_ivp(
            reference_rhs(n_coils, ui), (0.0, dt), xi, method="DOP853", rtol=1e-12, atol=1e-14
        )
        out.append(sol.y[:, -1])
    return np.array(out)


@pytest.mark.parametrize("n_coils", [1, 2, 3, 4])
def test_step_matches_an_independent_solution_of_the_ode(n_coils):
    x, u = batch(n_coils)
    ref = reference_step(n_coils, x, u, 0.02)
    inside = (ref[:, 0] > -0.035) & (ref[:, 0] < 0.105) & (np.abs(ref[:, 1]) < 0.4)
    assert inside.all()  # no bound or saturation acts on these: the ODE alone
    # many RK4 substeps converge to the ODE's solution (RK4's error ~ h^4) ...
    fine = systems.make("magman", n_coils=n_coils, substeps=64).step(x, u).numpy()
    np.testing.assert_allclose(fine, ref, rtol=0, atol=1e-10)
    # ... and the published two substeps of Ts/2 are within their own truncation error: at
    # most 1.2e-6 m and 1.3e-4 m/s here (measured 2.4e-7 m and 3.5e-5 m/s at n = 4)
    coarse = systems.make("magman", n_coils=n_coils).step(x, u).numpy()
    assert np.abs(coarse[:, 0] - ref[:, 0]).max() < 1.2e-6
    assert np.abs(coarse[:, 1] - ref[:, 1]).max() < 1.3e-4


def test_coil_force_by_hand_and_direction():
    s = systems.make("magman")
    d = torch.tensor([0.01, -0.015, -0.025, 0.0], dtype=F64)
    # -alpha d / (d^2 + beta)^3 by hand: 5.52e-10 * 0.01 / 2.75e-4^3, 5.52e-10 * 0.015 / 4e-4^3
    expected = [-5.52e-12 / 2.75e-4**3, 8.28e-12 / 4e-4**3, 1.38e-11 / 8e-4**3, 0.0]
    assert s.coil_force(d).tolist() == pytest.approx(expected, rel=1e-12)
    # a coil attracts: a ball left of coil 1 (x = 0) is pulled right, one right of it left
    u = torch.tensor([[0.6, 0.0, 0.0, 0.0]] * 2, dtype=F64)
    acc = s.derivative(torch.tensor([[0.0, 0.0], [0.04, 0.0]], dtype=F64), u)[:, 1]
    assert acc[0] > 0 > acc[1]
    assert s.coil_positions.tolist() == pytest.approx([0.025, 0.05, 0.075, 0.1])


@pytest.mark.parametrize("n_coils", [1, 4])
def test_energy_changes_by_the_friction_loss_only(n_coils):
    """E = m v^2 / 2 - sum_i u_i alpha / (4 (d_i^2 + beta)^2) changes by -b int v^2 dt."""
    x, u = batch(n_coils)
    s = systems.make("magman", n_coils=n_coils)
    # undamped: the step conserves E to RK4's error (with 16 substeps measured 4e-8 of the
    # energy scale, ~2e-3 J, at n = 4; 64 substeps: 256x less; a wrong sign of the potential
    # is off by ~1e-2 of it)
    undamped = systems.make("magman", n_coils=n_coils, b=0.0, substeps=64)
    scale = float(s.energy(x, u).abs().max())
    drift = (undamped.energy(undamped.step(x, u), u) - undamped.energy(x, u)).abs().max()
    assert float(drift) < 2e-9 * scale
    # damped: the loss over one Ts is b int v^2 dt, integrated by Simpson over 200 sub-steps
    # of the system's own step (dt = Ts / 200), against the energy change
    k = 200
    sub = systems.make("magman", n_coils=n_coils, dt=s.dt / k, substeps=1)
    v2, xs = [x[:, 1] ** 2], x
    for _ in range(k):
        xs = sub.step(xs, u)
        v2.append(xs[:, 1] ** 2)
    v2 = torch.stack(v2)
    h = s.dt / k
    integral = h / 3 * (v2[0] + v2[-1] + 4 * v2[1:-1:2].sum(0) + 2 * v2[2:-1:2].sum(0))
    change = sub.energy(xs, u) - sub.energy(x, u)
    loss = s.b * integral
    assert torch.allclose(change, -loss, rtol=0, atol=1e-9 * float(loss.max()) + 1e-13)
    assert (loss[x[:, 1] != 0] > 0).all()  # a moving ball loses energy


def test_bound_rule_clips_the_position_and_stops_the_ball():
    s = systems.make("magman", n_coils=2)
    x = torch.tensor([[0.104, 0.3], [-0.034, -0.3], [0.105, 0.0], [-0.035, 0.0]], dtype=F64)
    u = torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.0, 0.6], [0.6, 0.0]], dtype=F64)
    out = s.step(x, u)
    assert out[0].tolist() == [0.105, 0.0]  # ran into the right end: on it, at rest
    assert out[1].tolist() == [-0.035, 0.0]  # the left end
    # on a bound, pulled inwards: it leaves the bound with the coil's pull
    assert -0.035 < float(out[3, 0]) and float(out[3, 1]) > 0
    assert float(out[2, 0]) < 0.105 and float(out[2, 1]) < 0
    # a ball at rest on the bound, no current: stays (no outward force, v = 0)
    rest = s.step(torch.tensor([[0.105, 0.0]], dtype=F64), torch.zeros(1, 2, dtype=F64))
    assert rest[0].tolist() == [0.105, 0.0]
    # the speed saturates at max_speed
    fast = s.step(torch.tensor([[0.0, 0.45]], dtype=F64), torch.zeros(1, 2, dtype=F64))
    assert float(fast[0, 1]) == pytest.approx(0.4)


def test_the_goal_is_held_by_all_coils_off_and_by_the_balanced_pair():
    s = systems.make("magman")
    goal = torch.tensor([[0.035, 0.0]], dtype=F64)
    off = s.step(goal, torch.zeros(1, 4, dtype=F64))
    assert off[0].tolist() == [0.035, 0.0]  # an equilibrium under u = 0
    # (u1, u2) = (0.3, 0.6) from the coarse set: coil 1 pulls back 0.0796 N, coil 2 forward
    # 0.0776 N: 2.5 % apart, so the ball moves < 0.1 mm in one step, while coil 1 alone
    # moves it 0.5 mm
    pair = s.step(goal, torch.tensor([[0.3, 0.6, 0.0, 0.0]], dtype=F64))
    alone = s.step(goal, torch.tensor([[0.3, 0.0, 0.0, 0.0]], dtype=F64))
    assert abs(float(pair[0, 0]) - 0.035) < 1e-4 < abs(float(alone[0, 0]) - 0.035)
    # the exact balance u2 = -u1 g(0.01) / g(-0.015) = 2.05 u1 holds it to rounding
    g1 = float(s.coil_force(torch.tensor(0.01, dtype=F64)))
    g2 = float(s.coil_force(torch.tensor(-0.015, dtype=F64)))
    exact = s.step(goal, torch.tensor([[0.2, -0.2 * g1 / g2, 0.0, 0.0]], dtype=F64))
    assert abs(float(exact[0, 0]) - 0.035) < 1e-15 and abs(float(exact[0, 1])) < 1e-14


def test_spaces_reward_start_and_no_lqr_anchor():
    for n in (1, 2, 3, 4):
        s = systems.make("magman", n_coils=n)
        assert s.action_dim == n and s.action_names == tuple(f"u{i}" for i in range(1, n + 1))
        low, high = s.action_bounds()
        assert low.tolist() == [0.0] * n and high.tolist() == [0.6] * n
        assert s.discrete_actions() == [[0.0, 0.3, 0.6]] * n
    s = systems.make("magman")
    assert s.state_bounds()[0].tolist() == [-0.035, -0.4]
    assert s.state_bounds()[1].tolist() == [0.105, 0.4]
    assert s.canonical_start().tolist() == [0.0, 0.0] and s.goal == (0.035, 0.0)
    x = torch.tensor([[0.035, 0.1], [0.0, 0.0], [0.1, -0.2]], dtype=F64)
    r = s.reward(x, torch.zeros(3, 4, dtype=F64))
    assert r.tolist() == pytest.approx([0.0, -(0.035**2), -(0.065**2)], abs=1e-18)
    reason = s.lqr_anchor()
    assert reason is not None and "one-sided" in reason
    low, high = s.initial_state_box()
    assert low[0] == -0.035 and high[0] == 0.105


def test_published_reward_variants_absolute_distance_and_action_cost():
    x = torch.tensor([[0.035, 0.1], [0.0, 0.0], [0.1, -0.2]], dtype=F64)
    u = torch.tensor([[0.0, 0.0], [0.3, 0.6], [0.6, 0.9]], dtype=F64)  # 0.9 is clipped to 0.6
    s = systems.make("magman", n_coils=2, distance="absolute")
    assert s.reward(x, u).tolist() == pytest.approx([0.0, -0.035, -0.065], abs=1e-18)
    s = systems.make("magman", n_coils=2, distance="absolute", action_cost=0.5)
    expected = [0.0, -0.035 - 0.5 * (0.09 + 0.36), -0.065 - 0.5 * (0.36 + 0.36)]
    assert s.reward(x, u).tolist() == pytest.approx(expected, abs=1e-15)
    s = systems.make("magman", n_coils=2, action_cost=0.5)  # quadratic distance, action cost
    assert s.reward(x, u)[1].item() == pytest.approx(-(0.035**2) - 0.5 * 0.45, abs=1e-15)
    with pytest.raises(ValueError, match="distance must be one of 'quadratic', 'absolute'"):
        systems.make("magman", distance="l1")
    with pytest.raises(ValueError, match="action_cost must be finite and >= 0, got -1"):
        systems.make("magman", action_cost=-1.0)


@pytest.mark.parametrize("bad", [0, 5, -1, 2.5, True, "4"])
def test_bad_n_coils_is_a_clear_error(bad):
    with pytest.raises(ValueError, match=rf"n_coils must be an integer in 1-4.*got {bad!r}"):
        systems.make("magman", n_coils=bad)


def _config(**system):
    entry = {
        "model": "magman",
        "params": {"n_coils": 2},
        "grid": [{"count": 9}, {"count": 9}],
        "evaluation": {"horizon": 5, "initial_states": 3},
        **system,
    }
    return {"run": "t", "systems": {"mag": entry}, "methods": {"discrete": {}, "fine_grid": {}}}


def test_config_errors_name_the_bad_value():
    with pytest.raises(ConfigError, match=r"systems\.mag\.params: n_coils must be .* got 7"):
        cfg.validate(_config(params={"n_coils": 7}))
    with pytest.raises(ConfigError, match=r"systems\.mag\.actions\[1\]: \[0\.7\] outside .*0\.6"):
        cfg.validate(_config(actions=[[0.0, 0.6], [0.0, 0.7]]))
    with pytest.raises(ConfigError, match=r"systems\.mag\.actions\[0\]: \[-0\.1\] outside"):
        cfg.validate(_config(actions=[[-0.1, 0.6], [0.0, 0.6]]))
    # the candidate cap: 31^4 fine-grid points at 4 coils, named with the value and the cap
    bad = _config(params={"n_coils": 4})
    bad["methods"]["fine_grid"] = {"points": 31}
    match = (
        r"methods\.fine_grid \(points: 31\) needs 923,521 candidates .* max_candidates = 100,000"
    )
    with pytest.raises(ConfigError, match=match):
        cfg.validate(bad)
    bad["systems"]["mag"]["method_params"] = {"fine_grid": {"points": 18}}  # 104,976
    with pytest.raises(ConfigError, match=r"systems\.mag\.method_params\.fine_grid \(points: 18"):
        cfg.validate(bad)
    bad["systems"]["mag"]["method_params"] = {"fine_grid": {"points": 17}}  # 83,521: fits
    good = cfg.validate(bad)
    assert cfg.build_method(good, "fine_grid", "mag").points == 17
    assert cfg.build_method(good, "fine_grid").points == 31
    bad["max_candidates"] = 80_000
    with pytest.raises(ConfigError, match=r"needs 83,521 .* max_candidates = 80,000"):
        cfg.validate(bad)


# ------------------------------------------------------------------ Gymnasium
@pytest.mark.parametrize("n_coils", [1, 3])
def test_gym_environment_passes_check_env_with_its_coils(n_coils):
    import pdtorch.gym.envs  # noqa: F401  (registers the environments)

    env = gymnasium.make("pdtorch/Magman-v0", n_coils=n_coils)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "use a symmetric, normalised action space"
        check_env(env.unwrapped)
    assert env.action_space.shape == (n_coils,) and env.observation_space.shape == (2,)
    assert env.spec.max_episode_steps == systems.REGISTRY["magman"].horizon
    env.reset(options={"state": [0.035, 0.0]})
    obs, reward, term, trunc, _ = env.step(np.zeros(n_coils, dtype=np.float32))
    assert obs.tolist() == pytest.approx([0.035, 0.0]) and reward == 0.0 and not term


# ------------------------------------------------------------------ derivation at m = 1 .. 4
CASES = {
    "discrete": {},
    "fine_grid": {"points": 4},
    "chebyshev": {"degree": 3},
    "chebyshev_refined": {"method": "chebyshev", "degree": 3, "refine_steps": 2},
    "chebyshev_separable": {"degree": 4, "sweeps": 2},
    "gradient": {"steps": 3},
    "monte_carlo": {"samples": 9, "seed": 1},
    "binary_search": {"levels": 4},
    "cem": {"population": 6, "iterations": 2, "elites": 2, "seed": 1},
}


@pytest.fixture(scope="module")
def magman_vfunctions():
    out = {}
    for n in (1, 2, 3, 4):
        s = systems.make("magman", n_coils=n)
        low, high = s.state_bounds()
        part = FuzzyPartition(
            [make_cores(float(low[d]), float(high[d]), 15) for d in range(2)], s.periodic
        )
        out[n] = solve(s, part, action_grid(s.discrete_actions()), epsilon=1e-6)
    return out


@pytest.mark.parametrize("name", sorted(CASES))
def test_every_method_runs_batched_at_every_action_dimension(name, magman_vfunctions):
    params = dict(CASES[name])
    registered = params.pop("method", name)
    x = torch.tensor([[0.0, 0.0], [0.03, 0.1], [0.09, -0.2], [0.05, 0.0], [-0.03, 0.3]], dtype=F64)
    for n, vf in magman_vfunctions.items():
        method = derivation.make(registered, **params)
        counting = CountingObjective(Objective(vf))
        res = method.derive(counting, x)
        assert res.actions.shape == (5, n)
        assert ((res.actions >= 0) & (res.actions <= 0.6)).all() and torch.isfinite(
            res.actions
        ).all()
        assert res.evaluations == method.evaluations_per_decision(n, 3**n), (name, n)
        assert counting.total == res.evaluations * x.shape[0]
        # never worse in G than the discrete argmax, for the methods that start from it
        if name in ("gradient", "chebyshev_separable"):
            g = counting(x, res.actions.unsqueeze(1))[:, 0]
            disc = derivation.make("discrete").derive(Objective(vf), x).actions
            assert (g >= counting(x, disc.unsqueeze(1))[:, 0] - 1e-15).all()
