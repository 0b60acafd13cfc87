"""Which objective G an evaluation ran as, and why: the evaluate job's log, its trajectories'
record, and the report's table (a plugin system gets the eager path and is told so)."""

from __future__ import annotations

import dataclasses
import logging
import sys
import types

import numpy as np
import torch
from conftest import ROOT

from pdtorch import derivation
from pdtorch.derivation.base import make_objective
from pdtorch.evaluation import evaluate_columns
from pdtorch.fuzzy import FuzzyPartition
from pdtorch.report.tables import objective_rows
from pdtorch.systems.base import DTYPE, initial_states
from pdtorch.systems.pendulum import Pendulum
from pdtorch.vfunction import VFunction

sys.path.insert(0, str(ROOT / "examples" / "cartpole_swingup"))
from cartpole_swingup.system import CartPoleSwingUp  # noqa: E402


def bowl(system, counts) -> VFunction:
    low, high = system.state_bounds()
    cores = [
        torch.linspace(float(lo), float(hi), c + (1 if p else 0), dtype=DTYPE)[: c if p else None]
        for lo, hi, c, p in zip(low, high, counts, system.periodic, strict=True)
    ]
    part = FuzzyPartition(cores, system.periodic)
    grid = torch.cartesian_prod(*part.cores).reshape(-1, system.state_dim)
    actions = torch.cartesian_prod(
        *[torch.tensor(a, dtype=DTYPE) for a in system.discrete_actions()]
    )
    actions = actions.reshape(-1, system.action_dim)
    return VFunction(system, part, -(grid**2).sum(1), actions, system.gamma, 1e-6, 0, [], True, 0.0)


def run(vf, kind="fused"):
    x0 = initial_states(vf.system, 3, 0)
    return evaluate_columns(vf, derivation.make("discrete"), x0, 3, [0], objective=kind)


def test_a_plugin_system_runs_eager_and_says_why(caplog):
    vf = bowl(CartPoleSwingUp(), [4, 4, 6, 4])
    with caplog.at_level(logging.INFO, logger="pdtorch.evaluation"):
        _, traj = run(vf)
    assert traj["objective"].tolist() == ["eager"]
    why = str(traj["objective_reason"][0])
    assert "system cartpole_swingup has no compiled step" in why
    assert any(
        "cartpole_swingup/multilinear/discrete: objective eager (system cartpole_swingup has no "
        "compiled step" in r.getMessage()
        for r in caplog.records
    )


def test_a_built_in_system_runs_fused_and_eager_when_asked():
    vf = bowl(Pendulum(), [9, 9])
    assert make_objective(vf, "fused").route()[0] == "fused/compiled"
    _, traj = run(vf, "eager")
    assert traj["objective"].tolist() == ["eager"]
    assert "evaluation.objective: eager" in str(traj["objective_reason"][0])


def test_a_subclass_of_a_built_in_does_not_get_its_kernel():
    @dataclasses.dataclass(frozen=True)
    class Heavier(Pendulum):
        pass  # same name, another class: its model may differ from the kernel's

    kind, why = make_objective(bowl(Heavier(), [9, 9]), "fused").route()
    assert kind == "eager" and "is not the class that the kernel of pendulum mirrors" in why


def test_the_report_lists_the_objective_of_every_evaluation():
    record = {"objective": np.asarray(["eager"]), "objective_reason": np.asarray(["no step"])}
    fused = {"objective": np.asarray(["fused/compiled"]), "objective_reason": np.asarray(["k"])}
    inputs = types.SimpleNamespace(
        representation_trajectories={
            "cart": {"multilinear": {"discrete": record, "local_grid": record}},
            "pendulum": {"multilinear": {"discrete": fused, "old": {"states": np.zeros(1)}}},
        }
    )
    rows = objective_rows(inputs)
    assert [(r["system"], r["objective"], r["methods"]) for r in rows] == [
        ("cart", "eager", "discrete, local_grid"),
        ("pendulum", "fused/compiled", "discrete"),
        ("pendulum", "not recorded", "old"),
    ]
