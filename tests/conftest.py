"""Shared fixtures. ``quick_run``: one run of the whole Snakemake workflow on quick.yaml,
shared by the workflow and report tests (session scope keeps the suite fast)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "workflow" / "config" / "quick.yaml"


def snakemake_env() -> dict[str, str]:
    """The environment of a Snakemake subprocess: this interpreter's bin dir first on PATH."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def snakemake_command(workdir: Path, *args: str, configfile: Path = QUICK) -> list[str]:
    """The command line running this repository's Snakefile in ``workdir``."""
    return [
        sys.executable,
        "-m",
        "snakemake",
        "--snakefile",
        str(ROOT / "Snakefile"),
        "--directory",
        str(workdir),
        "--configfile",
        str(configfile),
        *args,
    ]


def snakemake(workdir: Path, *args: str, configfile: Path = QUICK, check: bool = True, **kw):
    """Run ``snakemake`` on this repository's Snakefile in ``workdir`` (a CompletedProcess)."""
    cmd = snakemake_command(workdir, *args, configfile=configfile)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=snakemake_env(), **kw)
    if check and proc.returncode != 0:
        raise AssertionError(
            f"{' '.join(cmd)} failed ({proc.returncode}):\n"
            f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
        )
    return proc


class QuickRun:
    """A finished quick workflow: its directory, config, and output paths."""

    def __init__(self, workdir: Path):
        self.workdir = workdir
        self.config = yaml.safe_load(QUICK.read_text())
        self.results = workdir / "results" / self.config["run"]
        self.report = workdir / "reports" / self.config["run"] / "report.html"


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory) -> QuickRun:
    workdir = tmp_path_factory.mktemp("quick_workflow")
    snakemake(workdir, "--cores", "2")
    return QuickRun(workdir)


def write_code_sidecars(config_path, paths) -> None:
    """Beside each hand-made episode table of ``paths``, the code record that `pdtorch
    evaluate` writes (the installed classes' of its system, representation and method), as
    if the evaluate job had made it; a table of another config's method gets none."""
    import pandas as pd

    from pdtorch import config as cfg
    from pdtorch.io import save_code_sidecar

    config = cfg.load(config_path)
    for path in paths:
        first = pd.read_csv(path).iloc[0]
        if first["method"] in config["methods"] and first["system"] in config["systems"]:
            code = cfg.evaluation_code(config, first["system"], first["vfunction"], first["method"])
            save_code_sidecar(path, code)
