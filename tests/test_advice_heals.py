"""The advice a message gives must heal: each "rerun snakemake to remake it" is tested by
doing just that.

Every message of pdtorch that moves a file aside (``<name>.corrupt`` for a file that cannot be
read, ``<name>.rejected`` for a readable one that is wrong for its place) ends in "rerun
snakemake to remake it with rule X". Each case below damages one file of a finished run of a
small workflow the way a user (or a crash, or another pdtorch version) would, runs Snakemake
as the user did (it fails, and the message must say what it moved where and what to rerun),
then follows the advice, one plain rerun, which must succeed and remake the file.
:func:`test_every_message_that_moves_a_file_aside_has_a_case` keeps the cases complete: it
finds each function in pdtorch that builds such a message and asks for a case of it.
"""

from __future__ import annotations

import ast
import io
import shutil
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml
from conftest import ROOT, snakemake

RUN = "heal"
CONFIG = {
    "run": RUN,
    "seed": 3,
    "systems": {
        "pendulum": {
            "params": {},
            "grid": [{"count": 16}, {"count": 15, "exponent": 1.5}],
            "actions": None,
            "viteration": {"epsilon": 1.0e-3, "max_iterations": 2000},
            "evaluation": {"horizon": 40, "initial_states": 4, "trajectories": 1},
        }
    },
    "methods": {"discrete": {}, "fine_grid": {"points": 5}, "chebyshev": {"degree": 4}},
}
PENDULUM = Path("results", RUN, "pendulum")


@pytest.fixture(scope="module")
def healthy(tmp_path_factory) -> Path:
    """A finished run of the small workflow (its config beside it, as c.yaml)."""
    work = tmp_path_factory.mktemp("heal")
    (work / "c.yaml").write_text(yaml.safe_dump(CONFIG, sort_keys=False))
    snakemake(work, "--cores", "2", configfile=work / "c.yaml")
    return work


def _cut(path: Path) -> None:
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])


def _edit_artifact(key: str, value) -> Callable[[Path], None]:
    def edit(path: Path) -> None:
        data = torch.load(path, weights_only=True)
        data[key] = value
        torch.save(data, path)

    return edit


def _edit_table(edit: Callable[[pd.DataFrame], pd.DataFrame]) -> Callable[[Path], None]:
    def apply(path: Path) -> None:
        edit(pd.read_csv(path)).to_csv(path, index=False)

    return apply


def _set(column: str, value) -> Callable[[pd.DataFrame], pd.DataFrame]:
    def edit(table: pd.DataFrame) -> pd.DataFrame:
        table.loc[1, column] = value
        return table

    return edit


def _copy_from(other: str) -> Callable[[Path], None]:
    def copy(path: Path) -> None:
        shutil.copy(path.parent / other, path)

    return copy


# case: (file, damage, the function of pdtorch that builds the message, words of the message)
CASES = {
    "cut transitions": (
        PENDULUM / "transitions.pt",
        _cut,
        "pdtorch/io.py:load_artifact",
        "transitions artifact results/heal/pendulum/transitions.pt is corrupt",
    ),
    "cut V-function": (
        PENDULUM / "vfunction.pt",
        _cut,
        "pdtorch/io.py:load_artifact",
        "vfunction artifact results/heal/pendulum/vfunction.pt is corrupt",
    ),
    "transitions where the V-function goes": (
        PENDULUM / "vfunction.pt",
        _copy_from("transitions.pt"),
        "pdtorch/io.py:load_artifact",
        "results/heal/pendulum/vfunction.pt has format 'pdtorch.transitions/",
    ),
    "V-function of another system": (
        PENDULUM / "vfunction.pt",
        _edit_artifact("system", "double_pendulum"),
        "pdtorch/io.py:load_artifact",
        "holds a vfunction of system 'double_pendulum', not 'pendulum'",
    ),
    "stale V-function (another config)": (
        PENDULUM / "vfunction.pt",
        _edit_artifact("config_hash", "0123456789abcdef"),
        "pdtorch/io.py:load_artifact",
        "was made from config hash '0123456789abcdef' but the current config gives",
    ),
    "V-function made before code hashes were recorded": (
        PENDULUM / "vfunction.pt",
        _edit_artifact("code", {}),
        "pdtorch/io.py:check_code",
        "vfunction artifact results/heal/pendulum/vfunction.pt records no code hash of",
    ),
    "V-function this pdtorch cannot build": (
        PENDULUM / "vfunction.pt",
        _edit_artifact("system_params", {"no_such_constant": 1.0}),
        "pdtorch/vfunction.py:load_vfunction",
        "results/heal/pendulum/vfunction.pt: not a valid multilinear V-function",
    ),
    "cut episode table": (
        PENDULUM / "eval" / "fine_grid.csv",
        _cut,
        "pdtorch/tables.py:read_table",
        "episode table results/heal/pendulum/eval/fine_grid.csv is corrupt",
    ),
    "episode table of another version": (
        PENDULUM / "eval" / "chebyshev.csv",
        _edit_table(lambda t: t.drop(columns="chattering")),
        "pdtorch/tables.py:read_table",
        "written by another pdtorch version",
    ),
    "NaN metric in an episode table": (
        PENDULUM / "eval" / "discrete.csv",
        _edit_table(_set("avg_reward", float("nan"))),
        "pdtorch/tables.py:read_table",
        "holds a non-finite avg_reward (empty, i.e. NaN)",
    ),
    "cut trajectories": (
        PENDULUM / "eval" / "discrete.npz",
        _cut,
        "pdtorch/tables.py:read_trajectories",
        "trajectories results/heal/pendulum/eval/discrete.npz are corrupt",
    ),
    "cut gain table": (
        PENDULUM / "gain" / "multilinear.csv",
        _cut,
        "pdtorch/tables.py:read_table",
        "gain table results/heal/pendulum/gain/multilinear.csv is corrupt",
    ),
    "cut episodes.csv": (
        Path("results", RUN, "episodes.csv"),
        _cut,
        "pdtorch/tables.py:read_table",
        "episode table results/heal/episodes.csv is corrupt",
    ),
    "episodes.csv that is not the plan": (
        Path("results", RUN, "episodes.csv"),
        _edit_table(lambda t: t[t["method"] != "fine_grid"]),
        "pdtorch/report/__init__.py:check_episodes_plan",
        "do not match the config's plan",
    ),
    "NaN mean in summary.csv": (
        Path("results", RUN, "summary.csv"),
        _edit_table(_set("mean_avg_reward", float("nan"))),
        "pdtorch/tables.py:read_table",
        "holds a non-finite mean_avg_reward",
    ),
    "tests.csv of another version": (
        Path("results", RUN, "tests.csv"),
        _edit_table(lambda t: t.rename(columns={"p_holm": "p_adjusted"})),
        "pdtorch/tables.py:read_table",
        "results/heal/tests.csv: columns",
    ),
}


@pytest.mark.slow  # two Snakemake runs per case
@pytest.mark.parametrize("case", list(CASES))
def test_rerunning_as_the_message_says_heals(healthy, tmp_path, case):
    target, damage, _, words = CASES[case]
    work = tmp_path / "work"
    shutil.copytree(healthy, work, symlinks=True)
    good = (work / target).read_bytes()
    damage(work / target)
    first = snakemake(work, "--cores", "2", configfile=work / "c.yaml", check=False)
    out = first.stdout + first.stderr
    assert first.returncode != 0, f"{case}: the damage went unnoticed\n{out[-3000:]}"
    lines = [line for line in out.splitlines() if words in line]
    assert lines, f"{case}: {words!r} not in the output\n{out[-3000:]}"
    line = lines[0]
    assert "Traceback" not in out, out[-3000:]
    # the message says where the file went and what to do, and it went there
    suffix = ".corrupt" if " is corrupt" in line or " are corrupt" in line else ".rejected"
    aside = target.name + suffix
    # ("moved to" when a concurrent job had moved it first)
    assert f" to {aside}; rerun snakemake to remake it with rule " in line, line
    assert not (work / target).exists() and (work / target).with_name(aside).exists()
    # the advice: rerun snakemake
    snakemake(work, "--cores", "2", configfile=work / "c.yaml")
    assert (work / target).exists(), f"{case}: not remade"
    if target.suffix == ".csv":  # the remade table is the good one (ms_per_decision aside)
        remade, before = (
            pd.read_csv(io.BytesIO(raw)) for raw in ((work / target).read_bytes(), good)
        )
        machine = [c for c in ("ms_per_decision",) if c in before]
        pd.testing.assert_frame_equal(remade.drop(columns=machine), before.drop(columns=machine))
    rest = snakemake(work, "-n", configfile=work / "c.yaml")
    assert "Nothing to be done" in rest.stdout + rest.stderr  # healed: nothing left to remake


# the helpers of pdtorch.io that end a message in "rerun snakemake to remake it" (move_aside)
MOVERS = {"move_aside", "wrong", "_corrupt"}


def _message_builders() -> set[str]:
    """``path:function`` of every function in pdtorch that calls one of :data:`MOVERS`,
    except the movers themselves."""
    found = set()
    for path in sorted((ROOT / "pdtorch").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef) or node.name in MOVERS:
                continue
            calls = {
                c.func.id if isinstance(c.func, ast.Name) else getattr(c.func, "attr", None)
                for c in ast.walk(node)
                if isinstance(c, ast.Call)
            }
            if calls & MOVERS:
                found.add(f"{path.relative_to(ROOT)}:{node.name}")
    return found


def test_every_message_that_moves_a_file_aside_has_a_case():
    covered = {site for _, _, site, _ in CASES.values()}
    builders = _message_builders()
    assert not builders - covered, f"no case for the messages of {sorted(builders - covered)}"
    assert covered <= builders, sorted(covered - builders)  # a case of a function that went
