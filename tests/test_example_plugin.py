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

from pdtorch import derivation
from pdtorch.derivation import Objective
from pdtorch.testing import CountingObjective

EXAMPLE = ROOT / "examples" / "cartpole_swingup"
sys.path.insert(0, str(EXAMPLE))  # the unit tests need no install; the workflow tests do it

from cartpole_swingup.local_grid import LocalGrid  # noqa: E402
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
    assert CartPoleSwingUp.name == "cartpole_swingup" and LocalGrid.name == "local_grid"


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
