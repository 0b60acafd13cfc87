"""Memory estimates of the stages (pdtorch.memory): against the artifacts' bytes, against the
peak RSS of real jobs, the check's warning, and the one line of a job that runs out."""

from __future__ import annotations

import resource
import subprocess
import sys

import pytest
import torch
import yaml
from conftest import QUICK, snakemake_env

from pdtorch import cli, memory
from pdtorch import config as cfg
from pdtorch.sampling import sample_transitions
from pdtorch.viteration import transition_matrix

RUNNER = """
import sys
from pdtorch.cli import main
from pdtorch.memory import peak_rss
status = main(sys.argv[1:])
print("PEAK_RSS", peak_rss(), file=sys.stderr)
sys.exit(status)
"""


def double_pendulum_config(tmp_path, counts, **reps) -> tuple[dict, str]:
    config = yaml.safe_load(QUICK.read_text())
    entry = config["systems"]["double_pendulum"]
    entry["grid"] = [{"count": c} for c in counts]
    entry["viteration"] = {"epsilon": 1e-2, "max_iterations": 20}
    entry["representations"] = {"multilinear": {}, **reps}
    config["systems"] = {"double_pendulum": entry}
    config["methods"] = {k: config["methods"][k] for k in ("discrete", "fine_grid", "chebyshev")}
    del config["gym_eval"]
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    return cfg.load(path), str(path)


def estimate_of(config, stage: str, target: str) -> int:
    (found,) = [e for e in memory.estimates(config) if (e.stage, e.target) == (stage, target)]
    return found.bytes


def test_a_subprocess_peak_is_its_own_not_its_parents():
    """A large parent (pytest late in a session) does not lend its peak to a job it starts:
    ``ru_maxrss`` would (Linux keeps the high-water mark of the vforked image across exec;
    seen in CI as a 659 MiB sample job that peaks at 282 MiB alone)."""
    ballast = torch.ones(2**30 // 8, dtype=torch.float64)  # 1 GiB, every page touched
    code = "from pdtorch.memory import peak_rss; print(peak_rss())"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    child = int(proc.stdout)
    assert memory.peak_rss() >= ballast.numel() * 8
    assert child < 0.6 * ballast.numel() * 8, child / 2**20  # the child: Python, torch, pdtorch
    del ballast


def test_the_per_pair_bytes_are_the_artifacts(tmp_path):
    config, _ = double_pendulum_config(tmp_path, [6, 5, 6, 5])
    system = cfg.build_system(config, "double_pendulum")
    partition = cfg.build_partition(config, "double_pendulum", system)
    actions = cfg.build_actions(config, "double_pendulum", system)
    tr = sample_transitions(system, partition, actions)
    pairs = partition.num_cores * actions.shape[0]
    assert tr.nbytes() == pairs * memory.lean_bytes_per_pair(4)
    csr = transition_matrix(tr.dense())
    stored = csr.values().nbytes + csr.col_indices().nbytes
    assert stored == pairs * 2**4 * 12  # what the viterate estimate counts per pair
    # and the estimates are these bytes on top of the base
    viterate = estimate_of(config, "viterate", "double_pendulum")
    assert viterate == memory.BASE_BYTES + pairs * (memory.lean_bytes_per_pair(4) + 192 + 16)


def peak_rss(args: list[str], cwd) -> int:
    """The peak RSS of the pdtorch job ``args``, run in a fresh process in ``cwd``."""
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER, *args],
        cwd=cwd,
        env=snakemake_env(),
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return int(proc.stderr.rsplit("PEAK_RSS", 1)[1].split()[0])


@pytest.mark.slow
def test_the_estimates_match_the_measured_peak_rss(tmp_path):
    """sample, viterate (CSR) and the B-spline representation on a 4-D grid of 36,864 cores
    (the B-spline factor was calibrated on another grid, 90,000 cores): within 15 %."""
    config, path = double_pendulum_config(tmp_path, [16, 12, 16, 12], bspline={"max_iterations": 3})
    common = ["--config", path, "--system", "double_pendulum", "--threads", "1"]
    measured = {
        "sample": peak_rss(["sample", *common, "--out", "t.pt"], tmp_path),
        "viterate": peak_rss(
            ["viterate", *common, "--transitions", "t.pt", "--out", "v.pt"], tmp_path
        ),
        "represent": peak_rss(
            [
                "represent",
                *common,
                "--representation",
                "bspline",
                "--vfunction",
                "v.pt",
                "--out",
                "b.pt",
            ],
            tmp_path,
        ),  # fmt: skip
    }
    for stage, rss in measured.items():
        target = "double_pendulum/bspline" if stage == "represent" else "double_pendulum"
        estimate = estimate_of(config, stage, target)
        print(f"{stage}: measured {rss / 2**20:.0f} MiB, estimated {estimate / 2**20:.0f} MiB")
        assert 0.85 <= rss / estimate <= 1.15, (stage, rss / 2**20, estimate / 2**20)
    # the data, not the base, decide the B-spline's: the estimate without them would be far off
    assert measured["represent"] > 2.5 * memory.BASE_BYTES


def test_check_warns_above_the_memory_limit(tmp_path, caplog):
    config, path = double_pendulum_config(tmp_path, [16, 12, 16, 12], bspline={})
    caplog.set_level("INFO")
    assert cli.main(["check", "--config", path, "--memory-limit", "0.5"]) == 0
    # the memory warnings (check also warns of, e.g., an environment that differs from the lock)
    warnings = [
        r.getMessage()
        for r in caplog.records
        if r.levelname == "WARNING" and "(--memory-limit)" in r.getMessage()
    ]
    bspline = estimate_of(config, "represent", "double_pendulum/bspline")
    assert warnings == [
        f"represent double_pendulum/bspline needs about {bspline / 2**30:.2f} GiB, above the "
        "memory limit of 0.50 GiB (--memory-limit)"
    ]
    infos = [r.getMessage() for r in caplog.records if r.levelname == "INFO"]
    assert sum(m.startswith("peak memory of ") for m in infos) == 3  # sample, viterate, represent
    caplog.clear()
    assert cli.main(["check", "--config", path, "--memory-limit", "-1"]) == 2
    assert "--memory-limit must be a positive number of GiB, got '-1'" in caplog.text


def test_an_allocation_failure_is_one_line_with_the_estimate(tmp_path, caplog, monkeypatch):
    config, path = double_pendulum_config(tmp_path, [16, 12, 16, 12])

    def out_of_memory(*args, **kwargs):
        raise RuntimeError(
            "[enforce fail at alloc_cpu.cpp:117] data. DefaultCPUAllocator: not enough memory: "
            "you tried to allocate 3758096384 bytes."
        )

    monkeypatch.setattr("pdtorch.sampling.sample_transitions", out_of_memory)
    args = ["sample", "--config", path, "--system", "double_pendulum", "--out", "t.pt"]
    assert cli.main(args) == 2
    (line,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    estimate = estimate_of(config, "sample", "double_pendulum")
    assert line.startswith("pdtorch sample of double_pendulum ran out of memory; this stage needs")
    assert f"about {estimate / 2**30:.2f} GiB (36,864 cores x 9 actions" in line
    assert f"pdtorch check --config {path}" in line and "Traceback" not in caplog.text
    # any other RuntimeError is a bug and keeps its traceback
    monkeypatch.setattr(
        "pdtorch.sampling.sample_transitions",
        lambda *a, **k: (_ for _ in ()).throw(RuntimeError("a bug")),
    )
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(args)


@pytest.mark.slow
def test_a_real_allocation_failure_under_a_memory_limit(tmp_path):
    """The B-spline representation under an address-space limit below its estimate: torch's
    allocator fails, and the job says so in one line with the estimate (exit status 2)."""
    # 82,944 cores: 0.68 GiB of memberships per copy, beyond what the limit leaves
    _, path = double_pendulum_config(tmp_path, [24, 12, 24, 12], bspline={"max_iterations": 3})
    common = ["--config", path, "--system", "double_pendulum", "--threads", "1"]
    peak_rss(["sample", *common, "--out", "t.pt"], tmp_path)
    peak_rss(["viterate", *common, "--transitions", "t.pt", "--out", "v.pt"], tmp_path)

    def limit():  # torch's own mappings take ~0.7 GB of address space: room for them only
        resource.setrlimit(resource.RLIMIT_AS, (1200 * 2**20, 1200 * 2**20))

    args = ["represent", *common, "--representation", "bspline", "--vfunction", "v.pt"]
    proc = subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", *args, "--out", "b.pt"],
        cwd=tmp_path,
        env=snakemake_env(),
        capture_output=True,
        text=True,
        preexec_fn=limit,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    (line,) = [x for x in proc.stderr.splitlines() if "ERROR" in x]
    assert "pdtorch represent of double_pendulum ran out of memory; this stage needs about" in line
    assert "81 B-spline memberships per pair" in line
