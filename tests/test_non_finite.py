"""A model that returns NaN: the job that meets it fails in one line naming where, exit 2.

A system that is NaN only between its grid's cores passes sampling and V-iteration (they
evaluate the model at the cores only); the closed loop meets the NaN, and the evaluate job
fails naming the system, method, initial state, step, state and action. Before, every
evaluate job succeeded with NaN metrics and `stats` then called the episode table corrupt,
moved it aside and asked for a rerun, which failed the same way, forever. A NaN at a core is
met by sampling: one line too, not a traceback.
"""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from conftest import snakemake, snakemake_env

from pdtorch import config as cfg
from pdtorch.evaluation import initial_states

# the plugins, a module beside the config (the config's `plugins:` finds it in the job's cwd)
MODULE = '''
import dataclasses

import torch

from pdtorch.systems.pendulum import Pendulum

HOLE = 0.3  # no core of a 16-core angle axis (spacing 2 pi / 16 = 0.39) lies in 0 < |a| < HOLE


@dataclasses.dataclass(frozen=True)
class HoleyPendulum(Pendulum):
    """NaN next state from the angles 0 < |alpha| < HOLE: between the grid's cores only."""

    name = "holey_pendulum"

    def transition(self, x, u):
        x_next, r, done = super().transition(x, u)
        hole = (x[:, 0].abs() > 0) & (x[:, 0].abs() < HOLE)
        return torch.where(hole[:, None], torch.nan, x_next), r, done


@dataclasses.dataclass(frozen=True)
class CoreNanPendulum(Pendulum):
    """NaN reward from the upright angle, a core of the grid: sampling meets it."""

    name = "core_nan_pendulum"

    def transition(self, x, u):
        x_next, r, done = super().transition(x, u)
        return x_next, torch.where(x[:, 0] == 0, torch.nan, r), done
'''
HOLE = 0.3
SYSTEM = {
    "params": {},
    "grid": [{"count": 16}, {"count": 15, "exponent": 1.5}],
    "actions": None,
    "viteration": {"epsilon": 1.0e-3, "max_iterations": 2000},
    "evaluation": {"horizon": 100, "initial_states": 4, "trajectories": 2},
}
CONFIG = {
    "run": "nan",
    "seed": 7,
    "plugins": ["holey:HoleyPendulum", "holey:CoreNanPendulum"],
    "systems": {
        "holey": {"model": "holey_pendulum", **SYSTEM},
        "core_nan": {"model": "core_nan_pendulum", **SYSTEM},
    },
    "methods": {"discrete": {}, "fine_grid": {"points": 5}, "chebyshev": {"degree": 4}},
}
NUMBER = r"[-+0-9.e]+|nan|inf"
VECTOR = rf"\[((?:{NUMBER})(?:, (?:{NUMBER}))*)\]"


def _plain(name: str):
    """The config validated with the built-in pendulum in the plugin's place (the same grid,
    box and initial states: the plugins change only the model's values), and the system."""
    plain = {**CONFIG, "plugins": []}
    plain["systems"] = {name: {**CONFIG["systems"][name], "model": "pendulum"}}
    config = cfg.validate(plain)
    return config, cfg.build_system(config, name)


def _vector(text: str) -> list[float]:
    return [float(v) for v in text.split(", ")]


def _setup(directory: Path) -> Path:
    (directory / "holey.py").write_text(textwrap.dedent(MODULE))
    path = directory / "c.yaml"
    path.write_text(yaml.safe_dump(CONFIG, sort_keys=False))
    return path


def _pdtorch(directory: Path, *args: str) -> subprocess.CompletedProcess:
    """A `pdtorch` command as a user runs it, in ``directory`` (where the plugin module is)."""
    return subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", *args, "--config", "c.yaml"],
        cwd=directory,
        env=snakemake_env(),
        capture_output=True,
        text=True,
    )


@pytest.fixture(scope="module")
def holey(tmp_path_factory) -> Path:
    """A directory with the plugins, the config and the holey system's V-function."""
    directory = tmp_path_factory.mktemp("holey")
    _setup(directory)
    for args in (
        ["sample", "--system", "holey", "--out", "t.pt"],
        ["viterate", "--system", "holey", "--transitions", "t.pt", "--out", "v.pt"],
    ):
        proc = _pdtorch(directory, *args)
        assert proc.returncode == 0, proc.stderr  # the cores are finite: both stages pass
    return directory


def _error_line(proc: subprocess.CompletedProcess) -> str:
    """The command's one line (exit 2, no traceback, no other ERROR line)."""
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    (line,) = [line for line in proc.stderr.splitlines() if " ERROR " in line]
    return line.split(" ERROR pdtorch: ", 1)[1]


@pytest.mark.parametrize("method", ["discrete", "chebyshev"])
def test_evaluate_fails_at_the_first_nan_naming_where(holey, method):
    args = ["evaluate", "--system", "holey", "--method", method, "--vfunction", "v.pt"]
    proc = _pdtorch(holey, *args, "--out-table", "e.csv", "--out-trajectories", "e.npz")
    line = _error_line(proc)
    match = re.fullmatch(
        rf"non-finite value: system holey, method {method} \(multilinear V-function\): the "
        rf"episode from initial state (\d+) {VECTOR} at step (\d+): state {VECTOR} under "
        rf"action {VECTOR} gave next state \[nan, nan\] and reward ({NUMBER}); the system's "
        r"transition is not finite there \(sampling checks only the cores\)",
        line,
    )
    assert match, line
    row, x0, step, state, action, _ = match.groups()
    config, system = _plain("holey")
    starts = initial_states(system, 4, int(config["seed"]))
    # the initial state named is that row's, the state named is in the hole, the action in
    # the box, and the step is after the start (every initial state here is out of the hole)
    assert _vector(x0) == pytest.approx(starts[int(row)].tolist(), rel=1e-5)
    assert 0 < abs(_vector(state)[0]) < HOLE
    low, high = system.action_bounds()
    assert low.item() <= _vector(action)[0] <= high.item()
    assert (starts[:, 0].abs() >= HOLE).all() and int(step) >= 1
    assert not (holey / "e.csv").exists() and not (holey / "e.npz").exists()


def test_sample_names_the_core_of_a_nan_in_one_line(tmp_path):
    _setup(tmp_path)
    line = _error_line(_pdtorch(tmp_path, "sample", "--system", "core_nan", "--out", "t.pt"))
    match = re.fullmatch(
        rf"non-finite value: core_nan_pendulum: sampling core (\d+) at state {VECTOR} under "
        rf"action {VECTOR} gave next state {VECTOR} and reward nan; the system's transition "
        r"must be finite on the whole grid \(check its model there, or the grid\)",
        line,
    )
    assert match, line
    core, state = int(match.group(1)), _vector(match.group(2))
    config, system = _plain("core_nan")
    partition = cfg.build_partition(config, "core_nan", system)
    cores = partition.core_states()
    assert state == pytest.approx(cores[core].tolist(), rel=1e-5) and state[0] == 0
    assert (cores[:core, 0] != 0).all()  # the first such core, in the sampling order
    assert not (tmp_path / "t.pt").exists()


@pytest.mark.slow  # two workflow runs on 16 x 15 grids
def test_the_workflow_names_the_nan_and_a_rerun_names_it_again(tmp_path):
    """The issue's loop: the evaluate jobs used to succeed, then stats called their tables
    corrupt on every run. Now the failing jobs name the cause on the terminal, and a rerun
    (the advice of no message here) names the same cause, not a corrupt table."""
    _setup(tmp_path)
    outputs = []
    for _ in range(2):
        proc = snakemake(
            tmp_path, "--cores", "2", "--keep-going", configfile=tmp_path / "c.yaml", check=False
        )
        out = proc.stdout + proc.stderr
        assert proc.returncode != 0
        assert "corrupt" not in out and "Traceback" not in out, out[-4000:]
        for method in CONFIG["methods"]:
            assert (
                f"rule evaluate (system=holey, evaluation={method}): non-finite value: system "
                f"holey, method {method} (multilinear V-function): the episode from initial "
                f"state " in out
            ), out[-4000:]
        assert (
            "rule sample (system=core_nan): non-finite value: core_nan_pendulum: sampling core"
            in out
        ), out[-4000:]
        outputs.append(sorted(re.findall(r"rule \w+ \(system=\w+.*", out)))
        assert not (tmp_path / "results" / "nan" / "episodes.csv").exists()
    assert outputs[0] == outputs[1]  # the same causes, named the same way
