"""The quick workflow on a real (one-node) SLURM cluster through workflow/profiles/slurm.

The cluster comes from scripts/slurm-cluster.sh (Debian's slurm-wlm, munge; needs root) and
is stopped again by PID. Where it cannot come up the test is skipped, saying why — except
under CI=true, where that is a failure. Job state comes from squeue (no accounting database).
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from conftest import ROOT, snakemake

pytestmark = [pytest.mark.slow, pytest.mark.slurm]

SCRIPT = ROOT / "scripts" / "slurm-cluster.sh"
TABLES = ["summary.csv", "tests.csv", "episodes.csv", "gym_eval.csv", "gym_eval_episodes.csv"]
TIMING = "ms_per_decision"


def unavailable(reason: str):
    if os.environ.get("CI") == "true":
        pytest.fail(f"SLURM cluster required under CI=true: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def slurm_cluster(tmp_path_factory):
    if os.geteuid() != 0:
        unavailable("starting munged/slurmctld/slurmd needs root")
    missing = [b for b in ("munged", "slurmctld", "slurmd", "sbatch") if shutil.which(b) is None]
    if missing:
        unavailable(f"{', '.join(missing)} not installed (apt-get install slurm-wlm)")
    try:
        import snakemake_executor_plugin_slurm  # noqa: F401
    except ImportError:
        unavailable('the executor plugin is missing: pip install -e ".[slurm]"')
    state = Path(os.environ.get("PDTORCH_SLURM_STATE", "/tmp/pdtorch-slurm"))
    env = dict(os.environ, PDTORCH_SLURM_STATE=str(state))
    if subprocess.run([str(SCRIPT), "status"], env=env, capture_output=True).returncode == 0:
        yield state / "slurm.conf"  # somebody else's cluster: use it, leave it running
        return
    up = subprocess.run([str(SCRIPT), "up"], env=env, capture_output=True, text=True)
    if up.returncode != 0:
        subprocess.run([str(SCRIPT), "down"], env=env, capture_output=True)
        unavailable(f"the one-node cluster did not come up: {up.stdout}{up.stderr}")
    try:
        yield state / "slurm.conf"
    finally:
        subprocess.run([str(SCRIPT), "down"], env=env, check=True)


def csv_without(path: Path, column: str) -> list[list[str]]:
    """The CSV's fields as written (text, not parsed numbers), without ``column``."""
    rows = list(csv.reader(path.read_text().splitlines()))
    keep = [i for i, name in enumerate(rows[0]) if name != column]
    return [[row[i] for i in keep] for row in rows]


def test_quick_workflow_on_slurm_matches_the_local_run(
    slurm_cluster, quick_run, tmp_path, monkeypatch
):
    monkeypatch.setenv("SLURM_CONF", str(slurm_cluster))
    work = tmp_path / "slurm_run"
    work.mkdir()
    start = time.perf_counter()
    proc = snakemake(
        work,
        "--profile",
        str(ROOT / "workflow" / "profiles" / "slurm"),
        "--slurm-status-command",
        "squeue",
        timeout=3600,
    )
    print(f"quick workflow on SLURM: {time.perf_counter() - start:.0f} s")
    # the plugin deletes the logs of successful jobs; its own lines name every submission
    submitted = re.findall(r"has been submitted with SLURM jobid (\d+)", proc.stdout + proc.stderr)
    assert len(set(submitted)) >= 30, f"every job should have gone through sbatch: {submitted}"
    for name in TABLES:
        local, slurm = quick_run.results / name, work / "results" / "quick" / name
        # byte for byte, field by field, apart from the measured time per decision
        assert csv_without(slurm, TIMING) == csv_without(local, TIMING), name
