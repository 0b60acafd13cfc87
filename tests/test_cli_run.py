"""`pdtorch run`: the config is validated before Snakemake reads it."""

from __future__ import annotations

import logging
import subprocess
from pathlib import Path

import pytest

from pdtorch import cli
from pdtorch.cli import main

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "workflow" / "config" / "quick.yaml"


@pytest.fixture
def no_snakemake(monkeypatch):
    """Fail the test if Snakemake would be started."""
    calls = []
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    return calls


def test_missing_config_is_one_line_and_snakemake_never_starts(tmp_path, caplog, no_snakemake):
    with caplog.at_level(logging.ERROR, logger="pdtorch"):
        code = main(["run", "--config", str(tmp_path / "nosuch.yaml"), "--cores", "2"])
    assert code == 2 and not no_snakemake
    assert caplog.messages == [
        f"invalid config: config file {tmp_path / 'nosuch.yaml'} does not exist"
    ]


def test_yaml_error_names_file_and_line(tmp_path, caplog, no_snakemake):
    bad = tmp_path / "bad.yaml"
    bad.write_text("run: quick\nsystems: [\n")
    with caplog.at_level(logging.ERROR, logger="pdtorch"):
        code = main(["run", "--config", str(bad)])
    assert code == 2 and not no_snakemake
    assert len(caplog.messages) == 1 and f"{bad}:3:1: YAML syntax error" in caplog.messages[0]


def test_valid_config_passes_every_other_argument_to_snakemake(no_snakemake):
    code = main(["run", "--config", str(QUICK), "-n", "--cores", "2", "all"])
    assert code == 0
    (cmd,) = no_snakemake
    # targets and options before --configfile, which takes every value after it
    assert cmd[1:] == ["-m", "snakemake", "-n", "--cores", "2", "all", "--configfile", str(QUICK)]


def test_snakemake_exit_status_is_returned(monkeypatch):
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd: 3)
    assert main(["run", "--config", str(QUICK)]) == 3


def test_dry_run_through_snakemake(tmp_path):
    # in an empty directory, so that results of the checkout (a quick run done by hand)
    # cannot make it "Nothing to be done"
    out = subprocess.run(
        ["pdtorch", "run", "--config", str(QUICK), "-n", "--cores", "2"]
        + ["--snakefile", str(ROOT / "Snakefile"), "--directory", str(tmp_path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "a valid config (run quick)" in out.stderr
    assert "This was a dry-run" in out.stdout + out.stderr
    assert "rule sample:" in out.stdout + out.stderr  # it planned the run
