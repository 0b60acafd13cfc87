"""A bad config stops the workflow before any job starts, with a message naming the key."""

from __future__ import annotations

import copy

import pytest
import yaml
from conftest import QUICK, snakemake


def _edit(c: dict, path: list, value) -> None:
    for key in path[:-1]:
        c = c[key]
    c[path[-1]] = value


CASES = {
    # kind: (edit of quick.yaml, words the message must contain)
    "unknown key": (
        lambda c: _edit(c, ["systems", "pendulum", "viteration", "tolerance"], 1e-3),
        ["systems.pendulum.viteration.tolerance", "epsilon"],
    ),
    "unknown top-level key": (lambda c: _edit(c, ["method"], {}), ["method", "methods"]),
    "wrong type": (
        lambda c: _edit(c, ["systems", "pendulum", "evaluation", "horizon"], "long"),
        ["systems.pendulum.evaluation.horizon", "integer"],
    ),
    "out of range count": (
        lambda c: _edit(c, ["systems", "pendulum", "grid", 0, "count"], 1),
        ["systems.pendulum.grid[0].count", "minimum of 2"],
    ),
    "out of range epsilon": (
        lambda c: _edit(c, ["systems", "pendulum", "viteration", "epsilon"], 0.0),
        ["systems.pendulum.viteration.epsilon"],
    ),
    "out of range gamma": (
        lambda c: _edit(c, ["systems", "pendulum", "params", "gamma"], 1.0),
        ["systems.pendulum.params.gamma", "maximum of 1"],
    ),
    "unknown system": (
        lambda c: _edit(c, ["systems", "cartpole"], copy.deepcopy(c["systems"]["pendulum"])),
        ["systems.cartpole", "unknown system", "pendulum"],
    ),
    "unknown method": (
        lambda c: _edit(c, ["methods", "newton"], {}),
        ["methods.newton", "unknown derivation method", "fine_grid"],
    ),
    "unknown method parameter": (
        lambda c: _edit(c, ["methods", "fine_grid"], {"pts": 3}),
        ["methods.fine_grid", "pts", "points"],
    ),
}


@pytest.mark.slow  # a Snakemake start-up each (~3-6 s)
@pytest.mark.parametrize("kind", list(CASES))
def test_bad_config_names_the_key_and_starts_no_job(kind, tmp_path):
    edit, words = CASES[kind]
    config = yaml.safe_load(QUICK.read_text())
    edit(config)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    workdir = tmp_path / "work"
    workdir.mkdir()
    proc = snakemake(workdir, "--cores", "1", configfile=path, check=False)
    text = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "invalid config" in text
    for word in words:
        assert word in text, f"{kind}: {word!r} not in:\n{text[-2000:]}"
    assert not (workdir / "results").exists(), "a job (or the run) started"
    assert "Building DAG" not in text and "localrule" not in text


@pytest.mark.slow
def test_good_config_passes(tmp_path):
    """The control: quick.yaml itself is accepted (a dry run plans jobs)."""
    proc = snakemake(tmp_path, "-n", "--cores", "1")
    assert "sample" in proc.stdout
