"""Faults a user meets: corrupt artifacts, the wrong artifact, a full disk.

Each names the file, the cause and what remakes it, in one line; nothing partial is left.
"""

from __future__ import annotations

import argparse
import errno
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml
from conftest import QUICK, ROOT, snakemake
from test_io import make_vfunction

import pdtorch.io
from pdtorch.io import (
    ArtifactError,
    CorruptArtifactError,
    WriteError,
    atomic_write_text,
    load_artifact,
    save_artifact,
)
from pdtorch.sampling import Transitions
from pdtorch.vfunction import VFunction

TORCH_ADVICE = ("weights_only", "file an issue", "miniz", "PytorchStreamReader")


def corrupt_variants(good: bytes) -> dict[str, bytes]:
    """Truncations, random bytes, and a valid torch file whose pickle is not allowed."""
    rng = torch.Generator().manual_seed(0)
    noise = bytes(torch.randint(0, 256, (4096,), generator=rng, dtype=torch.uint8).tolist())
    return {
        "empty": b"",
        "truncated-half": good[: len(good) // 2],
        "truncated-tail": good[:-10],
        "random": noise,
        "random-pickle-like": b"\x80\x02" + noise,
    }


def unsafe_pickle(path: Path) -> None:
    torch.save({"format": "pdtorch.vfunction/1", "x": argparse.Namespace(a=1)}, path)


@pytest.mark.parametrize("kind", ["vfunction", "transitions"])
def test_corrupt_artifact_is_named_moved_aside_and_its_stage_named(tmp_path, kind):
    good = tmp_path / "good.pt"
    make_vfunction().save(good)
    stage = {"vfunction": "viterate", "transitions": "sample"}[kind]
    for name, content in corrupt_variants(good.read_bytes()).items():
        path = tmp_path / f"{name}.pt"
        path.write_bytes(content)
        with pytest.raises(CorruptArtifactError) as info:
            load_artifact(path, kind)
        msg = str(info.value)
        assert str(path) in msg and "corrupt" in msg, (name, msg)
        assert f"rule {stage}" in msg and "rerun snakemake" in msg, (name, msg)
        assert not any(a in msg for a in TORCH_ADVICE), (name, msg)
        assert "\n" not in msg
        # out of the way (Snakemake remakes a missing input), but kept for inspection
        assert not path.exists() and (tmp_path / f"{name}.pt.corrupt").read_bytes() == content


def test_disallowed_pickle_gets_no_weights_only_advice(tmp_path):
    path = tmp_path / "v.pt"
    unsafe_pickle(path)
    with pytest.raises(CorruptArtifactError) as info:
        VFunction.load(path)
    assert not any(a in str(info.value) for a in TORCH_ADVICE), str(info.value)


def test_wrong_system_is_reported_before_a_config_hash_mismatch(tmp_path):
    vf = make_vfunction()  # a pendulum V-function, hash "cafe"
    vf.save(tmp_path / "v.pt")
    with pytest.raises(ArtifactError, match=r"system 'pendulum', not 'double_pendulum'"):
        VFunction.load(tmp_path / "v.pt", config_hash="other", system="double_pendulum")
    from pdtorch.sampling import TRANSITIONS_FORMAT

    save_artifact(
        tmp_path / "t.pt",
        "transitions",
        {"system": "gym_pendulum", "config_hash": "h"},
        version=TRANSITIONS_FORMAT,
    )
    with pytest.raises(ArtifactError, match=r"system 'gym_pendulum', not 'pendulum'"):
        Transitions.load(tmp_path / "t.pt", config_hash="other", system="pendulum")
    with pytest.raises(ArtifactError, match=r"stale; remake it with rule viterate"):
        VFunction.load(tmp_path / "v.pt", config_hash="other", system="pendulum")


def test_an_io_error_is_not_taken_for_corruption(tmp_path, monkeypatch):
    path = tmp_path / "v.pt"
    make_vfunction().save(path)

    def eio(*args, **kwargs):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(torch, "load", eio)
    monkeypatch.setattr(pdtorch.io, "open", eio, raising=False)  # the disk's: it recurs
    with pytest.raises(ArtifactError, match="cannot read vfunction artifact .*Input/output"):
        load_artifact(path, "vfunction")
    assert path.exists()  # left alone


def test_a_cut_file_that_torch_reports_as_an_os_error_is_corrupt(tmp_path):
    """torch.load reports most cuts of a larger file as OSError(EINVAL, no file name): before,
    that was taken for an I/O error, the file stayed, and every rerun failed the same way."""
    good = tmp_path / "good.pt"
    save_artifact(good, "transitions", {"values": torch.arange(5000, dtype=torch.float64)})
    raw = good.read_bytes()
    path = tmp_path / "t.pt"
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(OSError):
        torch.load(path, weights_only=True)  # the premise (torch 2.13)
    with pytest.raises(CorruptArtifactError, match="moved it to t.pt.corrupt; rerun snakemake"):
        load_artifact(path, "transitions")
    assert not path.exists()


def run_cli(argv: list[str], capsys=None) -> tuple[int, str]:
    """``pdtorch ARGV`` as a user runs it: exit code and stderr."""
    proc = subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", *argv], capture_output=True, text=True
    )
    return proc.returncode, proc.stderr


def test_evaluate_with_a_truncated_vfunction_says_so_in_one_line(tmp_path, capsys):
    vf = tmp_path / "vfunction.pt"
    make_vfunction().save(vf)
    vf.write_bytes(vf.read_bytes()[:100])
    code, err = run_cli(
        [
            "evaluate",
            "--config",
            str(QUICK),
            "--system",
            "pendulum",
            "--method",
            "discrete",
            "--vfunction",
            str(vf),
            "--out-table",
            str(tmp_path / "t.csv"),
            "--out-trajectories",
            str(tmp_path / "t.npz"),
        ],
        capsys,
    )
    assert code == 2
    lines = [line for line in err.splitlines() if "ERROR" in line]
    assert len(lines) == 1 and "corrupt" in lines[0] and str(vf) in lines[0], err
    assert "rule viterate" in lines[0] and "Traceback" not in err
    assert not vf.exists() and (tmp_path / "vfunction.pt.corrupt").exists()


def test_viterate_with_random_bytes_for_transitions(tmp_path, capsys):
    tr = tmp_path / "transitions.pt"
    tr.write_bytes(os.urandom(3000))
    code, err = run_cli(
        [
            "viterate",
            "--config",
            str(QUICK),
            "--system",
            "pendulum",
            "--transitions",
            str(tr),
            "--out",
            str(tmp_path / "v.pt"),
        ],
        capsys,
    )
    assert code == 2 and "corrupt" in err and "rule sample" in err, err
    assert not any(a in err for a in TORCH_ADVICE), err
    assert not (tmp_path / "v.pt").exists()


@pytest.mark.slow
def test_snakemake_remakes_a_corrupt_vfunction_on_rerun(quick_run, tmp_path):
    """The failing job moves the corrupt file aside, so the next run remakes it."""
    work = tmp_path / "copy"
    shutil.copytree(quick_run.workdir, work, symlinks=True)
    vf = work / "results" / "quick" / "pendulum" / "vfunction.pt"
    vf.write_bytes(vf.read_bytes()[:1000])
    table = work / "results" / "quick" / "pendulum" / "eval" / "discrete.csv"
    table.unlink()
    # only this job, so that it is the one that meets the corrupt file (every pendulum
    # evaluation would re-run, and the first to start would move the file aside)
    target = "results/quick/pendulum/eval/discrete.csv"
    first = snakemake(work, "--cores", "1", target, check=False)
    assert first.returncode != 0
    log = (
        work / "results" / "quick" / "logs" / "evaluate" / "pendulum" / "discrete.log"
    ).read_text()
    assert "is corrupt" in log and "rule viterate" in log, log
    assert not vf.exists()
    snakemake(work, "--cores", "2")
    assert vf.exists() and table.exists()
    VFunction.load(vf, system="pendulum")


# -- disk full -------------------------------------------------------------------------------


@pytest.fixture
def tiny_tmpfs(tmp_path):
    """A 64 KiB tmpfs (needs root and mount permission; skipped, saying why, elsewhere)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip() or proc.returncode}")
    try:
        yield mnt
    finally:
        # lazy: a failed torch.save can hold its (deleted) temporary file open until collected
        subprocess.run(["umount", "--lazy", str(mnt)], check=False)


def test_disk_full_names_file_and_cause_and_leaves_nothing(tiny_tmpfs):
    path = tiny_tmpfs / "run" / "transitions.pt"
    big = {"config_hash": "", "x": torch.zeros(200_000, dtype=torch.float64)}  # 1.6 MB
    with pytest.raises(WriteError) as info:
        save_artifact(path, "transitions", big)
    msg = str(info.value)
    assert str(path) in msg and "no space left on device (ENOSPC)" in msg, msg
    assert "inline_container" not in msg and "\n" not in msg
    assert info.value.errno == errno.ENOSPC
    assert list((tiny_tmpfs / "run").iterdir()) == []
    with pytest.raises(WriteError, match="ENOSPC"):
        atomic_write_text(tiny_tmpfs / "big.txt", "x" * 200_000)
    assert list(tiny_tmpfs.glob("*.txt*")) == []


def test_disk_full_simulated_write(tmp_path, monkeypatch):
    """The same without a tmpfs: torch.save's write fails as on a full disk."""

    def full(obj, f, *args, **kwargs):
        f.write(b"partial")  # pdtorch.io saves through a file object (a fixed archive name)
        raise RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0")

    monkeypatch.setattr(torch, "save", full)
    monkeypatch.setattr("pdtorch.io._disk_full", lambda directory: True)
    path = tmp_path / "vfunction.pt"
    with pytest.raises(WriteError, match=rf"cannot write {path}: no space left on device"):
        save_artifact(path, "vfunction", {"config_hash": ""})
    assert list(tmp_path.iterdir()) == []


def test_cli_reports_a_full_disk_in_one_line(tiny_tmpfs, capsys):
    out = tiny_tmpfs / "transitions.pt"
    code, err = run_cli(
        ["sample", "--config", str(QUICK), "--system", "pendulum", "--out", str(out)], capsys
    )
    errors = [line for line in err.splitlines() if "ERROR" in line]
    assert code == 2 and len(errors) == 1, err
    assert str(out) in errors[0] and "ENOSPC" in errors[0] and "Traceback" not in err
    assert list(tiny_tmpfs.iterdir()) == []


# -- V-iteration that stops at max_iterations -------------------------------------------------


def test_max_iterations_warns_or_fails_as_the_config_asks(tmp_path):
    config = yaml.safe_load(QUICK.read_text())
    config["systems"] = {"pendulum": config["systems"]["pendulum"]}
    del config["gym_eval"]  # its systems are gone
    config["systems"]["pendulum"]["viteration"] = {"epsilon": 1e-9, "max_iterations": 3}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    tr = tmp_path / "t.pt"
    assert (
        run_cli(["sample", "--config", str(path), "--system", "pendulum", "--out", str(tr)])[0] == 0
    )
    argv = ["viterate", "--config", str(path), "--system", "pendulum", "--transitions", str(tr)]
    code, err = run_cli([*argv, "--out", str(tmp_path / "v.pt")])
    assert code == 0 and "WARNING" in err and "not converged" in err, err
    assert "max_iterations=3" in err
    config["systems"]["pendulum"]["viteration"]["require_convergence"] = True
    path.write_text(yaml.safe_dump(config))
    code, err = run_cli([*argv, "--out", str(tmp_path / "v2.pt")])
    assert code == 2 and "require_convergence is true" in err and "Traceback" not in err, err
    assert not (tmp_path / "v2.pt").exists()


def test_snakemake_prints_unconverged_systems_on_the_terminal(tmp_path):
    """The onsuccess hook reads viteration.json (a job's log is not shown on success)."""
    import json

    results = tmp_path / "results"
    for system, converged in (("a", True), ("b", False)):
        (results / system).mkdir(parents=True)
        info = {"converged": converged, "iterations": 5000, "final_residual": 3e-3}
        (results / system / "viteration.json").write_text(json.dumps(info))
    from pdtorch.plan import Layout
    from pdtorch.viteration import unconverged_warnings

    layout = Layout.at(results)
    lines = unconverged_warnings({s: layout.viteration_summary(s) for s in ("a", "b", "missing")})
    smk = (ROOT / "workflow" / "rules" / "common.smk").read_text()
    assert "unconverged_warnings(summaries)" in smk  # the onsuccess hook prints these
    assert len(lines) == 1 and "V-iteration of b did not converge" in lines[0], lines


# -- a failing re-run keeps the last good results ----------------------------------------------


def _snapshot(work: Path) -> dict[str, bytes]:
    """The report, its figures and the run's tables, by path."""
    files = [work / "reports" / "quick" / "report.html"]
    files += sorted((work / "reports" / "quick" / "figures").glob("*.png"))
    files += sorted((work / "results" / "quick").glob("*.csv"))
    files += sorted((work / "results" / "quick").glob("*/eval/**/*.csv"))
    return {str(f.relative_to(work)): f.read_bytes() for f in files}


@pytest.fixture
def readonly_results(quick_run, tmp_path):
    """A copy of the quick run whose results/quick is a read-only bind mount (needs root and
    mount permission; skipped, saying why, elsewhere)."""
    work = tmp_path / "copy"
    shutil.copytree(quick_run.workdir, work, symlinks=True)
    results = work / "results" / "quick"
    proc = subprocess.run(["mount", "--bind", str(results), str(results)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot bind-mount here: {proc.stderr.decode().strip()}")
    try:
        subprocess.run(["mount", "-o", "remount,bind,ro", str(results)], check=True)
        yield work
    finally:
        subprocess.run(["umount", str(results)], check=False)


@pytest.mark.slow
def test_a_read_only_results_directory_stops_before_any_job(readonly_results):
    """Snakemake removed reports/quick/ (a job's outputs, then failed on its log) before."""
    work = readonly_results
    before = _snapshot(work)
    proc = snakemake(work, "--cores", "2", "--forcerun", "report", check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "cannot write to results/quick: Read-only file system" in out, out[-3000:]
    assert "Traceback" not in out
    assert _snapshot(work) == before


@pytest.mark.slow
def test_a_failing_rerun_keeps_the_last_good_report_and_tables_and_heals(quick_run, tmp_path):
    """A cut episodes.csv, then a V-function of another system: each failing job says why on
    the terminal, no report, figure or table is lost, and one plain rerun heals. Before, the
    report crashed with a traceback and Snakemake deleted reports/quick/; the V-function's
    evaluations were deleted and every rerun failed the same way."""
    work = tmp_path / "copy"
    shutil.copytree(quick_run.workdir, work, symlinks=True)
    results = work / "results" / "quick"
    good = _snapshot(work)
    # rule all asks for the figures too
    shutil.rmtree(work / "reports" / "quick" / "figures")
    dry = snakemake(work, "-n", check=False)
    assert "reports/quick/figures" in dry.stdout + dry.stderr and "report" in dry.stdout
    shutil.copytree(
        quick_run.workdir / "reports" / "quick" / "figures", work / "reports" / "quick" / "figures"
    )

    episodes = results / "episodes.csv"
    episodes.write_bytes(episodes.read_bytes()[: episodes.stat().st_size // 2])
    cut = _snapshot(work)
    first = snakemake(work, "--cores", "2", check=False)
    out = first.stdout + first.stderr
    assert first.returncode != 0
    assert "rule report: episode table results/quick/episodes.csv is corrupt" in out, out[-3000:]
    assert "moved it to episodes.csv.corrupt" in out
    assert _snapshot(work) == {k: v for k, v in cut.items() if k != "results/quick/episodes.csv"}
    snakemake(work, "--cores", "2")  # stats and report
    healed = _snapshot(work)
    assert healed.keys() == good.keys()
    assert healed["results/quick/episodes.csv"] == good["results/quick/episodes.csv"]

    # a V-function of another system copied over one: the job that reads it names it, moves
    # it aside and keeps its table
    vf = results / "pendulum" / "vfunction.pt"
    shutil.copy(results / "double_pendulum" / "vfunction.pt", vf)
    table = "results/quick/pendulum/eval/fine_grid.csv"
    second = snakemake(work, "--cores", "1", table, check=False)
    out = second.stdout + second.stderr
    assert second.returncode != 0
    assert (
        "rule evaluate (system=pendulum, evaluation=fine_grid): results/quick/pendulum/"
        "vfunction.pt holds a vfunction of system 'double_pendulum', not 'pendulum'" in out
    ), out[-3000:]
    assert _snapshot(work) == healed  # the table is kept ...
    assert not vf.exists() and vf.with_name("vfunction.pt.rejected").exists()  # ... the wrong V not
    shutil.copy2(quick_run.results / "pendulum" / "vfunction.pt", vf)  # (saves a V-iteration)
    snakemake(work, "--cores", "1", table)  # the kept table was marked out of date: remade
    remade, before = (
        pd.read_csv(io.BytesIO(t)) for t in ((work / table).read_bytes(), good[table])
    )
    wall = ["ms_per_decision"]  # the one machine-dependent column
    pd.testing.assert_frame_equal(remade.drop(columns=wall), before.drop(columns=wall))

    # the same at gym_pendulum's place (gym-eval used to take any system's file there and
    # fail on every rerun): one plain rerun fails and moves it aside, the next heals
    gvf = results / "gym_pendulum" / "vfunction.pt"
    shutil.copy(quick_run.results / "pendulum" / "vfunction.pt", gvf)
    third = snakemake(work, "--cores", "2", check=False)
    out = third.stdout + third.stderr
    assert third.returncode != 0
    assert (
        "rule gym_eval: results/quick/gym_pendulum/vfunction.pt holds a vfunction of system "
        "'pendulum', not 'gym_pendulum'" in out
    ), out[-3000:]
    assert _snapshot(work).keys() == good.keys()  # nothing lost
    snakemake(work, "--cores", "2")
    assert _snapshot(work).keys() == good.keys()
    VFunction.load(gvf, system="gym_pendulum")
