"""The example plugin package examples/cartpole_swingup: its system against an independent
Lagrangian model and at the track ends, its method, and its entry points."""

from __future__ import annotations

import math
import sys
import tomllib

import numpy as np
import pytest
import torch
from conftest import ROOT

from pdtorch import derivation, representations
from pdtorch.derivation import Objective
from pdtorch.testing import CountingObjective

EXAMPLE = ROOT / "examples" / "cartpole_swingup"
sys.path.insert(0, str(EXAMPLE))  # the unit tests need no install; the workflow tests do it

from cartpole_swingup import local_grid as local_grid_module  # noqa: E402
from cartpole_swingup.local_grid import LocalGrid  # noqa: E402
from cartpole_swingup.nearest_core import NearestCore, NearestCoreVFunction  # noqa: E402
from cartpole_swingup.system import CartPoleSwingUp  # noqa: E402


def lagrangian_acceleration(s: CartPoleSwingUp, state, force):
    """(x_dd, theta_dd) from the cart-pole's Lagrangian, solved as a 2x2 linear system:
    pole centre of mass at (x + l sin θ, l cos θ), rod inertia m l²/3 about it."""
    _, _, theta, omega = state
    m, l, total = s.pole_mass, s.half_length, s.cart_mass + s.pole_mass
    mass = np.array([[total, m * l * np.cos(theta)], [m * l * np.cos(theta), 4 / 3 * m * l**2]])
    rhs = np.array([force + m * l * omega**2 * np.sin(theta), m * s.g * l * np.sin(theta)])
    return np.linalg.solve(mass, rhs)


def test_the_standard_constants():
    s = CartPoleSwingUp()
    assert (s.g, s.cart_mass, s.pole_mass, s.half_length) == (9.8, 1.0, 0.1, 0.5)
    assert (s.max_force, s.track) == (10.0, 2.4)


def test_dynamics_match_the_lagrangian():
    s = CartPoleSwingUp()
    rng = np.random.default_rng(0)
    states = rng.uniform([-2, -3, -math.pi, -8], [2, 3, math.pi, 8], size=(50, 4))
    forces = rng.uniform(-10, 10, size=50)
    got = s.derivative(torch.tensor(states), torch.tensor(forces)[:, None]).numpy()
    for row, (state, force) in enumerate(zip(states, forces, strict=True)):
        x_dd, theta_dd = lagrangian_acceleration(s, state, force)
        np.testing.assert_allclose(got[row], [state[1], x_dd, state[3], theta_dd], rtol=1e-12)


def test_energy_is_conserved_without_force_away_from_the_track_ends():
    s = CartPoleSwingUp()
    x = torch.tensor([[0.0, 0.0, 0.5, 0.0]], dtype=torch.float64)
    m, l, total = s.pole_mass, s.half_length, s.cart_mass + s.pole_mass

    def energy(x):
        _, v, th, om = x[0].tolist()
        kinetic = (
            0.5 * total * v**2 + m * l * math.cos(th) * v * om + 0.5 * 4 / 3 * m * l**2 * om**2
        )
        return kinetic + m * s.g * l * math.cos(th)

    e0 = energy(x)
    for _ in range(40):  # 2 s; the cart moves less than a metre
        x = s.step(x, torch.zeros(1, 1, dtype=torch.float64))
    assert abs(x[0, 0]) < 2.0
    assert abs(energy(x) - e0) < 1e-5 * m * s.g * l


def test_upright_at_rest_is_an_equilibrium_and_an_lqr_anchor():
    s = CartPoleSwingUp()
    x = torch.zeros(1, 4, dtype=torch.float64)
    assert torch.equal(s.step(x, torch.zeros(1, 1, dtype=torch.float64)), x)
    assert s.lqr_anchor() is None


def test_a_cart_at_the_track_end_is_stopped_not_only_clamped():
    s = CartPoleSwingUp()
    x = torch.tensor(
        [[2.39, 3.0, 0.0, 0.0], [-2.39, -3.0, 0.0, 0.0], [2.4, -1.0, 0.0, 0.0]],
        dtype=torch.float64,
    )
    nxt = s.step(x, torch.zeros(3, 1, dtype=torch.float64))
    # outward: held at the end with its velocity zeroed
    assert nxt[0, 0] == 2.4 and nxt[0, 1] == 0.0
    assert nxt[1, 0] == -2.4 and nxt[1, 1] == 0.0
    # inward from the end: it moves freely
    assert nxt[2, 0] < 2.4 and nxt[2, 1] < 0.0
    # pushed into the end: it stays there at rest
    held = s.step(torch.tensor([[2.4, 0.0, 0.0, 0.0]], dtype=torch.float64), torch.tensor([[10.0]]))
    assert held[0, 0] == 2.4 and held[0, 1] == 0.0


def test_local_grid_beats_discrete_and_counts_its_evaluations():
    s = CartPoleSwingUp()

    def value(x):  # a smooth V: the upright cost-to-go's shape
        return -(
            x[..., 2] ** 2 + 0.5 * x[..., 0] ** 2 + 0.1 * x[..., 1] ** 2 + 0.1 * x[..., 3] ** 2
        )

    class V:
        system, gamma = s, s.gamma
        actions = torch.tensor([[-10.0], [0.0], [10.0]], dtype=torch.float64)

        def __call__(self, x):
            return value(x)

    objective = CountingObjective(Objective(V()))
    x = torch.tensor([[0.0, 0.0, 0.1, 0.0], [0.5, 0.2, -0.2, 0.5]], dtype=torch.float64)
    method = LocalGrid(points=5, width=0.25)
    result = method.derive(objective, x)
    assert result.evaluations == 3 + 5
    assert objective.total == 8 * x.shape[0]  # counted by the wrapper, not by the method
    low, high = s.action_bounds()
    assert ((result.actions >= low) & (result.actions <= high)).all()
    coarse = derivation.make("discrete").derive(Objective(V()), x).actions
    g = Objective(V())
    assert (g(x, result.actions[:, None]) >= g(x, coarse[:, None])).all()
    with pytest.raises(ValueError, match="points must be at least 2"):
        LocalGrid(points=1)
    with pytest.raises(ValueError, match=r"width must lie in \(0, 1\]"):
        LocalGrid(width=0)


def test_the_entry_points_name_the_classes():
    meta = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]["entry-points"]
    assert meta["pdtorch.systems"] == {
        "cartpole_swingup": "cartpole_swingup.system:CartPoleSwingUp"
    }
    assert meta["pdtorch.methods"] == {"local_grid": "cartpole_swingup.local_grid:LocalGrid"}
    assert meta["pdtorch.representations"] == {
        "nearest_core": "cartpole_swingup.nearest_core:NearestCore"
    }
    assert CartPoleSwingUp.name == "cartpole_swingup" and LocalGrid.name == "local_grid"
    assert NearestCore.name == "nearest_core"


# ------------------------------------------------------------------ the hooks, each exercised
@pytest.fixture
def registered(monkeypatch):
    """The example's classes (and a method that does not declare its cost) registered in this
    process only, installed or not."""
    import dataclasses

    from pdtorch import systems
    from pdtorch.derivation.base import Derivation, Method

    @dataclasses.dataclass(frozen=True)
    class Golden(Method):  # the golden-section method: no evaluations_per_decision
        name = "golden"
        iterations: int = 10

        def derive(self, objective, x):
            return Derivation(objective.low.expand(x.shape[0], -1).to(x.dtype), self.iterations)

    for reg, extra in (
        (systems.REGISTRY, {"cartpole_swingup": CartPoleSwingUp}),
        (derivation.REGISTRY, {"local_grid": LocalGrid, "golden": Golden}),
        (representations.REGISTRY, {"nearest_core": NearestCore}),
    ):
        monkeypatch.setattr(reg, "_data", {**reg.data, **extra})
        monkeypatch.setattr(reg, "origins", {**reg.origins, **dict.fromkeys(extra, "test")})


def example_config(**methods) -> dict:
    import yaml

    config = yaml.safe_load((EXAMPLE / "config.yaml").read_text())
    config["methods"].update(methods)
    return config


def test_units_label_the_figures():
    from pdtorch.report.plots import _with_unit

    s = CartPoleSwingUp()
    assert len(s.state_units) == s.state_dim and len(s.action_units) == s.action_dim
    labels = [_with_unit(n, s.state_units, d) for d, n in enumerate(s.state_names)]
    assert [label.split(" ", 1)[1] for label in labels] == ["(m)", "(m/s)", "(rad)", "(rad/s)"]
    assert _with_unit("force", s.action_units, 0) == "force (N)"


def test_as_batch_checks_shapes_and_clips_and_the_old_name_still_works():
    s = CartPoleSwingUp()
    x = torch.zeros(2, 4, dtype=torch.float64)
    _, u = s.as_batch(x, torch.tensor([[25.0], [-3.0]], dtype=torch.float64))
    assert u[:, 0].tolist() == [10.0, -3.0]  # clipped by clip_action to ±max_force
    with pytest.raises(ValueError, match=r"cartpole_swingup: states must have shape \(B, 4\)"):
        s.as_batch(torch.zeros(2, 3), u)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 1\)"):
        s.step(x, torch.zeros(2, 2))
    assert torch.equal(s._as_batch(x, u)[1], u)  # the former private name


def test_clip_action_bounds_what_the_reward_charges():
    s = CartPoleSwingUp()
    x = torch.tensor([[0.1, 0.0, 0.2, 0.0]], dtype=torch.float64)
    big, limit = torch.tensor([[40.0]]), torch.tensor([[10.0]])
    assert torch.equal(s.reward(x, big.double()), s.reward(x, limit.double()))
    assert torch.equal(s.step(x, big.double()), s.step(x, limit.double()))
    assert s.clip_action(torch.tensor([[-40.0]]).double()).item() == -10.0


def test_local_grid_declares_the_cost_it_counts():
    s = CartPoleSwingUp()
    for points in (2, 5, 9):
        method = LocalGrid(points=points)
        assert method.evaluations_per_decision(1, 3) == 3 + points
        assert method.evaluations_per_decision(2, 9) == 9 + points**2
    objective = CountingObjective(
        Objective(
            type(
                "V",
                (),
                {
                    "system": s,
                    "gamma": s.gamma,
                    "actions": torch.tensor([[-10.0], [0.0], [10.0]], dtype=torch.float64),
                    "__call__": lambda self, x: -(x**2).sum(-1),
                },
            )()
        )
    )
    x = torch.zeros(3, 4, dtype=torch.float64)
    result = LocalGrid(points=7).derive(objective, x)
    assert result.evaluations == LocalGrid(points=7).evaluations_per_decision(1, 3)
    assert objective.total == result.evaluations * x.shape[0]


def test_the_budget_check_applies_to_the_plugin_method(registered):
    from pdtorch import config as cfg

    config = example_config(local_grid={"points": 400})
    config["max_candidates"] = 100
    with pytest.raises(cfg.ConfigError, match=r"methods.local_grid \(points: 400\) needs 403"):
        cfg.validate(config)
    assert cfg.method_budget.undeclared_costs(cfg.validate(example_config())) == []


def test_a_method_that_does_not_declare_its_cost_is_one_warning(registered, tmp_path, caplog):
    import logging

    import yaml

    from pdtorch import cli
    from pdtorch import config as cfg

    config = example_config(golden={"iterations": 200000})
    lines = cfg.method_budget.undeclared_costs(cfg.validate(config))
    assert lines == [
        "methods.golden: golden does not declare its model evaluations per decision "
        "(Method.evaluations_per_decision returns None), so max_candidates = 100,000 is not "
        "checked for it on cartpole_swingup"
    ]
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(config))
    with caplog.at_level(logging.WARNING):
        cli.main(["check", "--config", str(path)])
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert warned.count(lines[0]) == 1


GOLDEN = """
import dataclasses

from pdtorch.derivation.base import Derivation, Method


@dataclasses.dataclass(frozen=True)
class Golden(Method):
    name = "golden"
    iterations: int = 10

    def derive(self, objective, x):
        return Derivation(objective.low.expand(x.shape[0], -1).to(x.dtype), self.iterations)
"""


def test_the_workflows_validation_warns_once_about_an_undeclared_cost(tmp_path):
    """`snakemake -n` (the workflow's own validation) prints the warning line: the issue's
    `golden: {iterations: 200000}` no longer passes the budget check silently."""
    import yaml
    from conftest import QUICK, snakemake

    (tmp_path / "goldenplug.py").write_text(GOLDEN)
    config = yaml.safe_load(QUICK.read_text())
    config["systems"] = {"pendulum": config["systems"]["pendulum"]}
    config["systems"]["pendulum"]["representations"] = {"multilinear": {}}
    config["methods"] = {"discrete": {}, "golden": {"iterations": 200000}}
    config.pop("gym_eval", None)
    config["plugins"] = ["goldenplug:Golden"]
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    proc = snakemake(tmp_path, "-n", configfile=path)
    line = (
        "warning: methods.golden: golden does not declare its model evaluations per decision "
        "(Method.evaluations_per_decision returns None), so max_candidates = 100,000 is not "
        "checked for it on pendulum"
    )
    assert proc.stderr.count(line) == 1, proc.stderr[-2000:]


# ------------------------------------------------- terminal, time_unit, horizon (the system)
def test_hitting_an_end_stop_is_a_terminal_crash_that_never_pays():
    s = CartPoleSwingUp()
    assert s.has_terminal_states  # pdtorch reads terminal() only when it is overridden
    x = torch.tensor([[2.39, 3.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    u = torch.zeros(2, 1, dtype=torch.float64)
    x_next, r, done = s.transition(x, u)
    assert done.tolist() == [True, False] and x_next[0, 0] == s.track
    # the crash's reward: the step's own cost plus the worst per-step cost held forever
    step_cost = 0.5 * 2.39**2 + 0.1 * 3.0**2
    assert r[0].item() == pytest.approx(-(step_cost + s.crash_cost()), rel=1e-12)
    assert r[1].item() == 0.0  # upright at rest in the middle: no cost, no crash
    # the worst per-step cost on the boxes is reached at their corner and is the crash's bound
    corner = torch.tensor([[0.0, s.max_speed, -math.pi, s.max_angular_speed]], dtype=torch.float64)
    corner_cost = -s.reward(corner, torch.tensor([[s.max_force]]).double(), corner).item()
    worst = corner_cost + 0.5 * s.track**2  # x at the end adds the last term
    assert s.crash_cost() == pytest.approx(worst / (1 - s.gamma), rel=1e-12)


def test_a_cart_driven_into_the_end_stop_ends_its_episode_early():
    """pdtorch's closed loop honours the hook: the pushed cart's episode stops at the crash."""
    from pdtorch.derivation.base import Derivation, Method
    from pdtorch.evaluation import rollout

    s = CartPoleSwingUp()

    class Push(Method):  # full force to the right, whatever G says
        name = "push"

        def derive(self, objective, x):
            return Derivation(objective.high.expand(x.shape[0], -1).to(x.dtype), 0)

    class V:
        system, gamma = s, s.gamma
        actions = torch.tensor([[-10.0], [0.0], [10.0]], dtype=torch.float64)

        def __call__(self, x):
            return torch.zeros(x.shape[:-1], dtype=x.dtype)

    x0 = torch.tensor([[0.0, 0.0, -math.pi, 0.0], [-2.0, 0.0, -math.pi, 0.0]], dtype=torch.float64)
    roll = rollout(Objective(V()), Push(), x0, horizon=100)
    lengths = roll.lengths.tolist()
    assert all(0 < k < 100 for k in lengths)
    assert lengths[0] < lengths[1]  # the cart that starts nearer the end crashes first
    for row, k in enumerate(lengths):
        assert roll.states[k, row, 0].item() == s.track
        assert roll.rewards[k - 1, row].item() < -s.crash_cost()  # the crash was charged
        assert (roll.states[k:, row] == roll.states[k, row]).all()  # frozen after it


def test_the_horizon_is_the_gymnasium_time_limit(registered):
    """``horizon`` (300 steps, not the base class's 200) truncates the environment."""
    import gymnasium

    from pdtorch.gym.envs import _register
    from pdtorch.systems import gym_catalog, make

    assert CartPoleSwingUp.horizon == 300 != make("pendulum").horizon
    assert CartPoleSwingUp.time_unit == "s" and CartPoleSwingUp.horizon * 0.05 == 15.0
    rec = gym_catalog.record("cartpole_swingup")
    installed = rec.env_id in gymnasium.registry  # by the installed plugin's entry point
    if not installed:
        _register(rec)
    try:
        env = gymnasium.make(rec.env_id)
        env.reset(options={"state": [0.0, 0.0, -math.pi, 0.0]})  # hanging at rest: no crash
        steps, truncated, terminated = 0, False, False
        while not (truncated or terminated):
            _, _, terminated, truncated, _ = env.step(np.zeros(1))
            steps += 1
        assert (steps, truncated, terminated) == (300, True, False)
    finally:
        if not installed:
            del gymnasium.registry[rec.env_id]


def test_the_time_unit_labels_the_trajectory_axis():
    """The figures' time axis says seconds and spans horizon x dt (the default unit is also
    "s": this checks that the example declares the unit its dt has, not that it is read)."""
    import matplotlib

    matplotlib.use("Agg")
    from pdtorch.report.plots import trajectories

    s = CartPoleSwingUp()
    steps = 20
    run = {"states": np.zeros((steps + 1, s.state_dim)), "actions": np.zeros((steps, 1))}
    fig = trajectories(
        s.name, s.state_names, s.periodic, s.action_names, s.dt, {"discrete": run}, {},
        time_unit=s.time_unit,
    )  # fmt: skip
    assert fig.axes[-1].get_xlabel() == "time (s)"
    x_axis = fig.axes[0].get_lines()[0].get_xdata()  # a state: steps + 1 samples from 0
    assert x_axis[-1] == pytest.approx(steps * s.dt)


# ------------------------------------------------------ check_action_dim, init_generator
def test_local_grid_refuses_too_many_action_dimensions_through_the_config_check(
    registered, monkeypatch
):
    from pdtorch import config as cfg

    LocalGrid().check_action_dim(3)
    with pytest.raises(ValueError, match="at most 3 action dimensions, got 4"):
        LocalGrid().check_action_dim(4)
    # the config check calls the hook: with the limit at 1, a 2-D action box is refused
    monkeypatch.setattr(local_grid_module, "MAX_ACTION_DIM", 1)
    import yaml
    from conftest import QUICK

    config = example_config()
    entry = yaml.safe_load(QUICK.read_text())["systems"]["double_pendulum"]
    entry.pop("representations", None)
    config["systems"]["double_pendulum"] = entry
    with pytest.raises(
        cfg.ConfigError,
        match=r"methods.local_grid: local_grid .* at most 1 action dimensions, got 2 .*"
        r"\(system double_pendulum\)",
    ):
        cfg.validate(config)


def seeded_landscape():
    """A V whose best next state needs an off-grid force: random actions can find it."""
    s = CartPoleSwingUp()

    class V:
        system, gamma = s, s.gamma
        actions = torch.tensor([[-10.0], [0.0], [10.0]], dtype=torch.float64)

        def __call__(self, x):
            return -((x[..., 1] - 0.0173) ** 2)  # a cart velocity that no grid force gives

    return CountingObjective(Objective(V()))


def test_local_grid_random_actions_are_seeded_and_counted():
    x = torch.tensor([[0.0, 0.0, 0.3, 0.0], [0.5, -0.2, -0.2, 0.5]], dtype=torch.float64)
    runs = {}
    for seed in (1, 1, 2):
        objective = seeded_landscape()
        method = LocalGrid(points=3, width=0.1, samples=6, seed=seed)
        first, second = method.derive(objective, x), method.derive(objective, x)
        assert first.evaluations == 3 + 3 + 6 == method.evaluations_per_decision(1, 3)
        assert objective.total == 2 * first.evaluations * x.shape[0]
        runs.setdefault(seed, []).append((first.actions, second.actions))
    (a1, b1), (a2, b2) = runs[1]
    assert torch.equal(a1, a2) and torch.equal(b1, b2)  # the same seed: the same actions
    assert not torch.equal(a1, b1)  # the generator advances between calls
    assert not torch.equal(runs[2][0][0], a1)  # another seed, other actions
    # within ±width of the action range around the discrete argmax, and in bounds
    coarse = derivation.make("discrete").derive(seeded_landscape(), x).actions
    assert ((a1 - coarse).abs() <= 0.1 * 20.0 + 1e-12).all() and (a1.abs() <= 10.0).all()
    with pytest.raises(ValueError, match="seed must be an int, got 1.5"):
        LocalGrid(seed=1.5)
    with pytest.raises(ValueError, match="samples must be >= 0, got -1"):
        LocalGrid(samples=-1)


# ------------------------------------------------------------ the representation plugin
def small_base(s: CartPoleSwingUp, seed: int = 0):
    """A multilinear V-function on a small cart-pole grid with random core values."""
    from pdtorch.fuzzy import FuzzyPartition, make_cores
    from pdtorch.vfunction import VFunction

    cores = [
        make_cores(-2.4, 2.4, 5, center=0.0),
        make_cores(-5.0, 5.0, 3, center=0.0),
        make_cores(-math.pi, math.pi, 6, periodic=True),
        make_cores(-3 * math.pi, 3 * math.pi, 4),
    ]
    partition = FuzzyPartition(cores, (False, False, True, False))
    values = torch.rand(partition.num_cores, generator=torch.Generator().manual_seed(seed))
    return VFunction(
        system=s, partition=partition, values=values.double(),
        actions=torch.tensor([[-10.0], [0.0], [10.0]], dtype=torch.float64), gamma=s.gamma,
        epsilon=1e-4, iterations=1, residuals=[0.0], converged=True,
    )  # fmt: skip


def brute_force_nearest(base, x: np.ndarray) -> np.ndarray:
    """The value of the nearest core in the Euclidean (wrapped) distance, by enumeration."""
    cores = base.partition.core_states().numpy()
    gap = x[:, None, :] - cores[None]
    gap[..., 2] = (gap[..., 2] + math.pi) % (2 * math.pi) - math.pi
    return base.values.numpy()[(gap**2).sum(-1).argmin(1)]


def test_nearest_core_is_the_value_of_the_nearest_core(registered, tmp_path):
    s = CartPoleSwingUp()
    base = small_base(s)
    rep = representations.make("nearest_core")  # through the registry, as the workflow does
    assert isinstance(rep, NearestCore)
    vf = rep.build(base)
    rng = np.random.default_rng(1)
    x = rng.uniform([-3.0, -6.0, -math.pi, -12.0], [3.0, 6.0, math.pi, 12.0], size=(500, 4))
    np.testing.assert_array_equal(vf(torch.tensor(x)).numpy(), brute_force_nearest(base, x))
    cores = base.partition.core_states()
    assert torch.equal(vf(cores), base.values)  # at the cores: the V-iteration's values
    torch.testing.assert_close(base(cores), base.values, rtol=0, atol=1e-12)  # as multilinear
    # the angle wraps: just below +pi is nearest to the first core, -pi
    near_pi = cores[:1].clone()
    near_pi[0, 2] = math.pi - 0.01
    assert vf(near_pi).item() == base.values[0].item()
    # on a midpoint between two cores: the core below it (searchsorted on the midpoints)
    c0 = base.partition.cores[0]
    mid = cores[:1].clone()
    mid[0, 0] = 0.5 * (c0[0] + c0[1])
    assert vf(mid).item() == base.values[0].item()
    mid[0, 0] = torch.nextafter(mid[0, 0], torch.tensor(math.inf, dtype=torch.float64))
    assert vf(mid).item() == base.values[base.partition.strides[0]].item()
    # two cores per dimension suffice (make_grid), as for the multilinear V
    two = [torch.tensor([-1.0, 1.0], dtype=torch.float64)] * 3 + [base.partition.cores[3]]
    crisp = NearestCoreVFunction(
        system=s, cores=two, periodic=(False, False, False, False), values=torch.arange(32.0),
        actions=base.actions, gamma=s.gamma,
    )  # fmt: skip
    assert crisp(torch.tensor([[0.5, -0.5, 0.1, 9.0]], dtype=torch.float64)).item() == 16 + 4 + 3
    # piecewise constant: a zero gradient, not an error
    xg = torch.tensor(x[:3], requires_grad=True)
    vf(xg).sum().backward()
    assert torch.equal(xg.grad, torch.zeros_like(xg))
    # its artifact round-trips through the representation's load
    path = tmp_path / "vfunction.nearest_core.pt"
    vf.save(path)
    loaded = rep.load(path, system="cartpole_swingup")
    assert isinstance(loaded, NearestCoreVFunction)
    assert torch.equal(loaded(torch.tensor(x)), vf(torch.tensor(x)))
