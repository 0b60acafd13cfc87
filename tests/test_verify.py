"""pdtorch verify and pdtorch archive: a tiny run re-executed, archived, tampered with.

The unit tests (compare, the dry-run parser) are fast; the rest share one tiny workflow run
(one pendulum, two methods: a minute or two) and are marked slow.
"""

from __future__ import annotations

import csv
import hashlib
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from conftest import ROOT, snakemake

from pdtorch import archive, compare, verify

TINY = {
    "run": "tiny",
    "seed": 2016,
    "systems": {
        "pendulum": {
            "params": {},
            "grid": [{"count": 16}, {"count": 15}],
            "actions": None,
            "viteration": {"epsilon": 1.0e-3, "max_iterations": 2000},
            "evaluation": {"horizon": 30, "initial_states": 3, "trajectories": 1},
        }
    },
    "methods": {"discrete": {}, "fine_grid": {"points": 5}},
}


# ---------------------------------------------------------------------------- unit
def write_csv(path: Path, rows: list[list[str]]) -> Path:
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    return path


def test_tables_name_row_and_column_and_ignore_timings(tmp_path):
    head = ["system", "return", "ms_per_decision", "derivation_seconds"]
    a = write_csv(tmp_path / "a.csv", [head, ["p", "1.5", "0.3", "2.0"], ["p", "2.5", "0.3", "1"]])
    b = write_csv(tmp_path / "b.csv", [head, ["p", "1.5", "9.9", "7.0"], ["p", "2.5", "0.1", "3"]])
    assert compare.first_difference(a, b) is None  # timings aside, the same
    c = write_csv(tmp_path / "c.csv", [head, ["p", "1.5", "0.3", "2.0"], ["p", "2.6", "0.3", "1"]])
    assert compare.first_difference(a, c) == "row 2, column return: 2.5 != 2.6"
    d = write_csv(tmp_path / "d.csv", [head, ["p", "1.5", "0.3", "2.0"]])
    assert compare.first_difference(a, d) == "2 rows != 1 rows"


def test_timing_names():
    for name in (
        "ms_per_decision",
        "wall_time",
        "wall_time_s",
        "derivation_seconds",
        "vi_time",
        "peak_rss_bytes",
        "max_rss_mb",
    ):
        assert compare.timing(name), name
    for name in ("return", "final_residual", "times_at_goal", "seconds_to_goal"):
        assert not compare.timing(name), name


def test_artifacts_name_the_key_and_the_element(tmp_path):
    v = torch.linspace(0, 1, 12, dtype=torch.float64).reshape(3, 4)
    data = {"format": "x/1", "V": v, "meta": {"gamma": 0.98, "wall_time": 1.0}, "res": [1.0, 2.0]}
    torch.save(data, tmp_path / "a.pt")
    torch.save({**data, "meta": {"gamma": 0.98, "wall_time": 5.0}}, tmp_path / "b.pt")
    assert compare.first_difference(tmp_path / "a.pt", tmp_path / "b.pt") is None
    w = v.clone()
    w[1, 2] = torch.nextafter(w[1, 2], torch.tensor(2.0, dtype=torch.float64))  # one ulp
    torch.save({**data, "V": w}, tmp_path / "c.pt")
    diff = compare.first_difference(tmp_path / "a.pt", tmp_path / "c.pt")
    assert diff.startswith("V[1, 2]: ") and "(1 of 12 elements differ)" in diff
    nan = v.clone()
    nan[0, 0] = float("nan")
    torch.save({**data, "V": nan}, tmp_path / "d.pt")
    torch.save({**data, "V": nan.clone()}, tmp_path / "e.pt")
    assert compare.first_difference(tmp_path / "d.pt", tmp_path / "e.pt") is None
    torch.save({**data, "V": v.float()}, tmp_path / "f.pt")
    assert "float64[3, 4] != float32[3, 4]" in compare.first_difference(
        tmp_path / "a.pt", tmp_path / "f.pt"
    )


def test_npz_arrays_and_json(tmp_path):
    np.savez(tmp_path / "a.npz", x=np.arange(5.0), y=np.zeros(2))
    np.savez(tmp_path / "b.npz", x=np.array([0.0, 1, 2, 3.5, 4]), y=np.zeros(2))
    assert compare.first_difference(tmp_path / "a.npz", tmp_path / "b.npz").startswith("x[3]: ")
    (tmp_path / "a.json").write_text(json.dumps({"iterations": 7, "wall_time_s": 1.0}))
    (tmp_path / "b.json").write_text(json.dumps({"iterations": 7, "wall_time_s": 3.0}))
    (tmp_path / "c.json").write_text(json.dumps({"iterations": 8, "wall_time_s": 1.0}))
    assert compare.first_difference(tmp_path / "a.json", tmp_path / "b.json") is None
    assert compare.first_difference(tmp_path / "a.json", tmp_path / "c.json") == (
        "iterations: 7 != 8"
    )


DRY_RUN = """Building DAG of jobs...
[Tue Dec 22 06:37:28 2026]
rule sample:
    output: results/r/p/transitions.pt
    log: results/r/logs/sample/p.log
    jobid: 4
    wildcards: system=p
Shell command: pdtorch sample --out results/r/p/transitions.pt > results/r/logs/sample/p.log 2>&1

[Tue Dec 22 06:37:29 2026]
rule stats:
    input: results/r/p/eval/a.csv, results/r/p/eval/b.csv
    output: results/r/episodes.csv (update), results/r/summary.csv (update)
    log: results/r/logs/stats.log
    jobid: 11
Shell command: pdtorch stats --tables results/r/p/eval/a.csv results/r/p/eval/b.csv

[Tue Dec 22 06:37:29 2026]
localrule all:
    input: results/r/summary.csv
    jobid: 0
Shell command: None
"""


def test_the_dry_run_parser_reads_rules_files_and_commands():
    jobs = verify.parse_dry_run(DRY_RUN)
    assert [j.rule for j in jobs] == ["sample", "stats"]  # `all` runs no command
    sample, stats = jobs
    assert sample.wildcards == "system=p" and sample.inputs == ()
    assert sample.outputs == ("results/r/p/transitions.pt",)
    assert sample.shell.startswith("pdtorch sample --out results/r/p/transitions.pt")
    assert stats.inputs == ("results/r/p/eval/a.csv", "results/r/p/eval/b.csv")
    assert stats.outputs == ("results/r/episodes.csv", "results/r/summary.csv")  # flags dropped


def test_archive_names_must_have_a_format(tmp_path):
    assert archive.archive_name(tmp_path / "run.tar.gz") == "run"
    assert archive.archive_name(tmp_path / "run.zip") == "run"
    with pytest.raises(archive.InputError, match=r"must end in \.tar\.gz, \.tgz or \.zip"):
        archive.archive_name(tmp_path / "run.rar")


# ---------------------------------------------------------------------------- end to end
def pdtorch(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def snapshot(*dirs: Path) -> dict[str, tuple[str, int]]:
    """Every file's SHA-256 and mtime under ``dirs``: what "nothing was written" compares."""
    out = {}
    for d in dirs:
        for p in sorted(d.rglob("*")):
            if p.is_file():
                out[str(p)] = (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """A finished tiny run: its results directory."""
    workdir = tmp_path_factory.mktemp("tiny_run")
    config = workdir / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    snakemake(workdir, "--cores", "2", configfile=config)
    return workdir / "results" / "tiny"


@pytest.fixture(scope="module")
def tiny_archive(tiny, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny_archive") / "tiny.tar.gz"
    before = snapshot(tiny)
    proc = pdtorch("archive", str(tiny), str(out), "--with-artifacts")
    assert proc.returncode == 0, proc.stderr
    assert snapshot(tiny) == before, "pdtorch archive wrote under the run directory"
    return out


def unpacked(tiny_archive: Path, dest: Path) -> Path:
    with tarfile.open(tiny_archive) as t:
        t.extractall(dest, filter="data")
    return dest / "tiny"


@pytest.mark.slow
def test_the_run_records_code_hash_lock_and_times(tiny):
    record = json.loads((tiny / "environment.json").read_text())
    from pdtorch import environment

    assert record["code_hash"] == environment.code_hash()
    assert record["started"] <= record["finished"]
    assert (tiny / "requirements.lock").read_text() == (ROOT / "requirements.lock").read_text()
    # the report's provenance: the code hash beside the git commit, the lock comparison
    html = (tiny.parent.parent / "reports" / "tiny" / "report.html").read_text()
    assert f'<td class="text">{environment.code_hash()}</td>' in html
    assert environment.lock_comparison().line().replace("'", "&#39;") in html


@pytest.mark.slow
def test_the_archive_carries_the_run_with_manifest_and_crate(tiny_archive, tmp_path):
    root = unpacked(tiny_archive, tmp_path)
    names = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    for name in (
        "results/tiny/config.yaml",
        "results/tiny/requirements.lock",
        "results/tiny/environment.json",
        "results/tiny/episodes.csv",
        "results/tiny/benchmarks/stats.tsv",
        "results/tiny/pendulum/vfunction.pt",
        "results/tiny/pendulum/transitions.pt",
        "reports/tiny/report.html",
        "Snakefile",
        "ro-crate-metadata.json",
        "MANIFEST.sha256",
    ):
        assert name in names, name
    assert archive.check_manifest(root) == []
    # sha256sum reads the manifest too
    check = subprocess.run(
        ["sha256sum", "--check", "--quiet", "MANIFEST.sha256"], cwd=root, capture_output=True
    )
    assert check.returncode == 0, check.stdout
    crate = json.loads((root / "ro-crate-metadata.json").read_text())
    graph = {e["@id"]: e for e in crate["@graph"]}
    profiles = {c["@id"] for c in graph["./"]["conformsTo"]}
    assert "https://w3id.org/ro/wfrun/workflow/0.5" in profiles
    assert graph["./"]["mainEntity"] == {"@id": "Snakefile"}
    action = next(e for e in graph.values() if e.get("@type") == "CreateAction")
    assert action["instrument"] == {"@id": "Snakefile"}
    assert action["object"] == [{"@id": "results/tiny/config.yaml"}]
    assert {"@id": "results/tiny/episodes.csv"} in action["result"]
    assert action["startTime"] <= action["endTime"]
    pdt = graph["#software-pdtorch"]
    record = json.loads((root / "results/tiny/environment.json").read_text())
    assert pdt["identifier"] == f"sha256:{record['code_hash']}"


@pytest.mark.slow
def test_verify_passes_on_the_unpacked_archive_and_writes_nothing_there(tiny_archive, tmp_path):
    root = unpacked(tiny_archive, tmp_path)
    before = snapshot(root / "results")
    proc = pdtorch("verify", str(root / "results" / "tiny"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    for stage in ("sample", "viterate", "evaluate", "gain", "stats"):
        assert any(line.startswith(f"same      {stage}") for line in lines), (stage, lines)
    assert lines[-1].startswith("verified: 5 of 5 jobs the same")
    assert snapshot(root / "results") == before
    stamp = json.loads((root / "reports" / "tiny" / "verification.json").read_text())
    assert stamp["verified"] is True and len(stamp["jobs"]) == 5


@pytest.mark.slow
def test_an_edited_number_in_episodes_csv_is_named_by_file_row_and_column(tiny_archive, tmp_path):
    root = unpacked(tiny_archive, tmp_path / "a")
    table = root / "results" / "tiny" / "episodes.csv"
    rows = list(csv.reader(table.open(newline="")))
    column = rows[0].index("discounted_return")
    rows[2][column] = repr(float(rows[2][column]) + 1e-9)
    write_csv(table, rows)
    edited = tmp_path / "edited.tar.gz"
    with tarfile.open(edited, "w:gz") as t:
        t.add(root, arcname="tiny")
    proc = pdtorch("verify", str(edited))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "manifest  results/tiny/episodes.csv: changed since archiving" in proc.stdout
    assert (
        "DIFFERS   stats: results/tiny/episodes.csv: row 2, column discounted_return: "
        in proc.stdout
    )
    assert proc.stdout.splitlines()[-1].startswith("NOT VERIFIED")


@pytest.mark.slow
def test_one_changed_value_of_a_vfunction_is_named(tiny_archive, tmp_path):
    root = unpacked(tiny_archive, tmp_path)
    path = root / "results" / "tiny" / "pendulum" / "vfunction.pt"
    data = torch.load(path, weights_only=True)
    key = next(k for k, v in data.items() if isinstance(v, torch.Tensor) and v.numel() > 10)
    flat = data[key].view(-1)
    flat[7] = torch.nextafter(flat[7], flat[7] + 1)
    torch.save(data, path)
    proc = pdtorch("verify", str(root / "results" / "tiny"), "--jobs", "5")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert (
        f"DIFFERS   viterate (system=pendulum): results/tiny/pendulum/vfunction.pt: {key}["
        in proc.stdout
    )


@pytest.mark.slow
def test_drift_and_bad_input_are_one_line_and_run_nothing(tiny, tiny_archive, tmp_path):
    root = unpacked(tiny_archive, tmp_path / "u")
    results = root / "results" / "tiny"
    # another lock
    lock = results / "requirements.lock"
    lock.write_text(lock.read_text().replace("\nnumpy==", "\nnumpy==0.0.1+", 1))
    proc = pdtorch("verify", str(results))
    assert proc.returncode == 2
    assert "verify refused" in proc.stderr and "lock: the run's differs" in proc.stderr
    assert "numpy 0.0.1+" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "same" not in proc.stdout  # refused before any job
    # another code hash
    env = results / "environment.json"
    record = json.loads(env.read_text())
    env.write_text(json.dumps({**record, "code_hash": "0" * 64}))
    proc = pdtorch("verify", str(results))
    assert proc.returncode == 2 and "code hash: the run's 000000000000" in proc.stderr
    # a run directory without a config
    (results / "config.yaml").unlink()
    proc = pdtorch("verify", str(results))
    assert proc.returncode == 2 and "no config.yaml here" in proc.stderr
    proc = pdtorch("archive", str(results), str(tmp_path / "x.zip"))
    assert proc.returncode == 2 and "no config.yaml" in proc.stderr
    assert not (tmp_path / "x.zip").exists()
    # not an archive; a truncated one
    junk = tmp_path / "junk.tar.gz"
    junk.write_bytes(b"not an archive at all\n" * 10)
    proc = pdtorch("verify", str(junk))
    assert proc.returncode == 2 and "not an archive" in proc.stderr
    truncated = tmp_path / "truncated.tar.gz"
    truncated.write_bytes(tiny_archive.read_bytes()[: tiny_archive.stat().st_size // 2])
    proc = pdtorch("verify", str(truncated))
    assert proc.returncode == 2 and "truncated or damaged archive" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert tiny_archive.stat().st_size > truncated.stat().st_size  # the archive is untouched
