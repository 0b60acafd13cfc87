"""End-to-end tests of the Snakemake workflow on quick.yaml (through Snakemake's command line)."""

from __future__ import annotations

import copy
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import QUICK, snakemake, snakemake_command, snakemake_env

from pdtorch.vfunction import VFunction

pytestmark = pytest.mark.slow

TIMING = ["ms_per_decision"]


def eval_systems(config: dict) -> list[str]:
    return [s for s, c in config["systems"].items() if c.get("evaluation")]


def job_counts(dry_run_output: str) -> dict[str, int]:
    """The 'Job stats' table of a dry run: rule -> number of jobs."""
    counts, in_table = {}, False
    for line in dry_run_output.splitlines():
        if line.startswith("job ") and "count" in line:
            in_table = True
            continue
        if in_table:
            parts = line.split()
            if not parts or parts[0].startswith("-"):
                continue
            if parts[0] == "total":
                break
            counts[parts[0]] = int(parts[1])
    return counts


def evaluations(config: dict) -> list[tuple[str, str, str]]:
    """(system, representation, method) of every evaluation of ``config``."""
    from pdtorch.config import representation_methods, validate

    config = validate(config)
    return [
        (s, r, m)
        for s in eval_systems(config)
        for r in config["systems"][s]["representations"]
        for m in representation_methods(config, s, r)
    ]


def test_outputs_exist_with_a_row_per_system_method_state(quick_run):
    cfg = quick_run.config
    res = quick_run.results
    assert quick_run.report.exists()
    episodes = pd.read_csv(res / "episodes.csv")
    expected = {
        (s, r, m, i)
        for s, r, m in evaluations(cfg)
        for i in range(cfg["systems"][s]["evaluation"]["initial_states"])
    }
    assert {r for _, r, _, _ in expected} == {"multilinear", "pchip"}
    columns = ["system", "vfunction", "method", "initial_state"]
    got = list(episodes[columns].itertuples(index=False, name=None))
    assert len(got) == len(set(got)), "duplicate episodes"
    assert set(got) == expected
    summary = pd.read_csv(res / "summary.csv")
    assert set(summary[columns[:3]].itertuples(index=False, name=None)) == set(evaluations(cfg))
    for system, rep, method in evaluations(cfg):
        if rep != "multilinear":
            assert (res / system / f"vfunction.{rep}.pt").exists()
            table = pd.read_csv(res / system / "eval" / rep / f"{method}.csv")
            assert set(table["vfunction"]) == {rep}
    for system in cfg["systems"]:
        assert (res / system / "vfunction.pt").exists()
        assert (res / "logs" / "viterate" / f"{system}.log").exists()
        assert (res / "benchmarks" / "viterate" / f"{system}.tsv").exists()
    from pdtorch.config import representation_methods

    for system in eval_systems(cfg):
        for method in representation_methods(cfg, system, "multilinear"):
            table = pd.read_csv(res / system / "eval" / f"{method}.csv")
            assert len(table) == cfg["systems"][system]["evaluation"]["initial_states"]
            with np.load(res / system / "eval" / f"{method}.npz") as npz:
                assert 0 in npz["initial_state"]


def test_results_content(quick_run):
    """What is in the files: V-iteration converged, every table finite, and the pendulum's
    discrete policy succeeds somewhere (a broken pipeline would give zeros or NaN)."""
    import json

    cfg, res = quick_run.config, quick_run.results
    for system in cfg["systems"]:
        info = json.loads((res / system / "viteration.json").read_text())
        assert info["converged"] is True, (system, info)
        assert info["final_residual"] <= cfg["systems"][system]["viteration"]["epsilon"]
    for name in ("episodes", "summary", "tests"):
        table = pd.read_csv(res / f"{name}.csv")
        numeric = table.select_dtypes("number")
        assert not numeric.empty and np.isfinite(numeric.to_numpy()).all(), name
    summary = pd.read_csv(res / "summary.csv").set_index(["system", "vfunction", "method"])
    assert summary.loc[("pendulum", "multilinear", "discrete"), "success_rate"] > 0
    assert (summary["mean_ci_low"] <= summary["mean_avg_reward"]).all()
    assert (summary["mean_avg_reward"] <= summary["mean_ci_high"]).all()
    tests = pd.read_csv(res / "tests.csv")
    assert set(tests["outcome"]) == {"avg_reward", "ss_error", "chattering"}
    from pdtorch.config import representation_methods

    within = tests[
        (tests["vfunction"] == "multilinear") & (tests["baseline_vfunction"] == "multilinear")
    ]
    for (system, _), family in within.groupby(["system", "outcome"]):
        n_methods = len(representation_methods(cfg, system, "multilinear"))
        assert len(family) == 2 * n_methods - 3  # each pair once: fine_grid vs discrete once
    assert ((tests["p_value"] > 0) & (tests["p_holm"] <= 1)).all()
    assert (tests["p_holm"] >= tests["p_value"]).all()


def test_progress_is_logged(quick_run):
    """Long stages get --progress: their logs show tqdm bars."""
    system = next(iter(quick_run.config["systems"]))
    log = (quick_run.results / "logs" / "viterate" / f"{system}.log").read_text()
    assert re.search(r"\d+%\|", log) or "it/s" in log or "s/it" in log, log[-2000:]


def test_second_run_has_nothing_to_do(quick_run):
    proc = snakemake(quick_run.workdir, "-n", "--cores", "2")
    assert "Nothing to be done" in proc.stdout + proc.stderr, proc.stdout[-3000:]


def test_derivation_parameter_change_reruns_only_its_evaluation(quick_run, tmp_path):
    original = yaml.safe_load(QUICK.read_text())
    cfg = copy.deepcopy(original)
    method = "fine_grid"
    params = dict(cfg["methods"][method] or {})
    params["points"] = int(params.get("points", 21)) + 2
    cfg["methods"][method] = params
    edited = tmp_path / "edited.yaml"
    edited.write_text(yaml.safe_dump(cfg))
    proc = snakemake(quick_run.workdir, "-n", "--cores", "2", configfile=edited)
    out = proc.stdout + proc.stderr
    counts = job_counts(out)
    # one evaluate job per representation that runs the method (the paper's paths included)
    on_any = [e for e in evaluations(cfg) if e[2] == method]
    expected = {"evaluate": len(on_any), "stats": 1, "report": 1, "all": 1}
    gains = [(s, r) for s, r, m in evaluations(cfg) if m == method and s in gain_systems(cfg)]
    if gains:  # the gain tables of the representations that run the method
        expected["gain"] = len(gains)
    expected.update(regret_reruns(cfg, {s for s, _, _ in on_any}))
    if cfg.get("gym_eval"):  # the Gymnasium stage re-runs iff the method's gym settings changed
        from pdtorch.config import gym_eval_key, validate

        if gym_eval_key(validate(cfg)) != gym_eval_key(validate(original)):
            expected["gym_eval"] = 1
    assert counts == expected, out[-4000:]
    evaluated = set(re.findall(r"wildcards: system=\w+, evaluation=(?:\w+/)?(\w+)", out))
    assert evaluated == {method}
    assert "rule sample:" not in out and "rule viterate:" not in out


def regret_reruns(config: dict, systems: set[str]) -> dict[str, int]:
    """The regret job, when an evaluation of a system with a reference changed (it reads every
    evaluation of those systems)."""
    from pdtorch.config import validate
    from pdtorch.plan import referenced

    return {"regret": 1} if systems & set(referenced(validate(config))) else {}


def gain_systems(config: dict) -> list[str]:
    from pdtorch.config import validate
    from pdtorch.plan import gain_systems as anchored

    return anchored(validate(config))


def test_gain_and_representation_changes_rerun_only_their_gain_jobs(quick_run, tmp_path):
    """systems.<s>.gain re-runs that system's gain jobs and the report; a method added to a
    representation re-runs its evaluation and that representation's gain job only."""
    original = yaml.safe_load(QUICK.read_text())
    cfg = copy.deepcopy(original)
    cfg["systems"]["pendulum"]["gain"] = {"states": 150}
    edited = tmp_path / "gain.yaml"
    edited.write_text(yaml.safe_dump(cfg))
    out = snakemake(quick_run.workdir, "-n", "--cores", "2", configfile=edited).stdout
    reps = list(cfg["systems"]["pendulum"]["representations"])
    assert job_counts(out) == {"gain": len(reps), "report": 1, "all": 1}, out[-3000:]
    assert set(re.findall(r"wildcards: system=(\w+), vfunction=\w+", out)) == {"pendulum"}
    cfg = copy.deepcopy(original)
    pchip = cfg["systems"]["pendulum"]["representations"]["pchip"]
    new = next(m for m in cfg["methods"] if m not in pchip["methods"])
    pchip["methods"] = [*pchip["methods"], new]
    edited.write_text(yaml.safe_dump(cfg))
    out = snakemake(quick_run.workdir, "-n", "--cores", "2", configfile=edited).stdout
    expected = {"evaluate": 1, "gain": 1, **regret_reruns(cfg, {"pendulum"})}
    assert job_counts(out) == {**expected, "stats": 1, "report": 1, "all": 1}, out[-3000:]
    assert "wildcards: system=pendulum, vfunction=pchip" in out


def test_snakemake_report(quick_run):
    out = quick_run.workdir / "snakemake_report.zip"
    snakemake(quick_run.workdir, "--report", str(out), "--cores", "1")
    assert out.exists() and out.stat().st_size > 10_000


def test_lint_is_clean(quick_run):
    proc = snakemake(quick_run.workdir, "--lint", "--cores", "1", check=False)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Lints for" not in text, text[-3000:]


def test_planning_does_not_import_gymnasium(tmp_path):
    """Parsing the Snakefile (every `snakemake` call) does not pay for gymnasium's imports."""
    cmd = snakemake_command(tmp_path, "-n", "--cores", "1")
    cmd[1:1] = ["-X", "importtime"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=snakemake_env())
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "gym_eval" in proc.stdout  # the config has a gym_eval block: the rule is planned
    imported = {line.split("|")[-1].strip() for line in proc.stderr.splitlines() if "|" in line}
    assert "pdtorch.config" in imported
    # the env-id check reads pdtorch.systems.gym_catalog (plain records), nothing that needs
    # gymnasium
    light = {"pdtorch.gym"}
    heavy = {
        m
        for m in imported
        if m.split(".")[0] == "gymnasium" or (m.startswith("pdtorch.gym") and m not in light)
    }
    assert not heavy, sorted(heavy)[:10]


def _read_tables(results: Path) -> dict[str, pd.DataFrame]:
    return {
        "episodes": pd.read_csv(results / "episodes.csv").drop(columns=TIMING),
        "summary": pd.read_csv(results / "summary.csv").drop(columns=TIMING),
        "tests": pd.read_csv(results / "tests.csv"),
    }


def test_killed_during_viterate_then_rerun_gives_the_same_tables(quick_run, tmp_path):
    workdir = tmp_path / "killed"
    workdir.mkdir()
    run = quick_run.config["run"]
    logs = workdir / "results" / run / "logs" / "viterate"
    cmd = snakemake_command(workdir, "--cores", "2")
    proc = subprocess.Popen(
        cmd,
        env=snakemake_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill reaches every job
    )
    deadline = time.monotonic() + 600
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if logs.is_dir() and any(p.stat().st_size > 0 for p in logs.glob("*.log")):
                # a V-iteration job is running; kill it mid-sweep, not in the instant the
                # job starts (when Snakemake is still recording the previous job's outputs)
                time.sleep(0.3)
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the workflow finished before V-iteration could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    results = workdir / "results" / run
    systems = list(quick_run.config["systems"])
    vfunctions = [results / s / "vfunction.pt" for s in systems]
    assert not all(p.exists() for p in vfunctions), "kill came after V-iteration"
    assert not (results / "summary.csv").exists()
    # the jobs killed mid-run: a V-iteration log with output but no benchmark (Snakemake writes
    # that when a job ends); their artifacts must be absent, not truncated
    killed_jobs = {
        s
        for s in systems
        if (logs / f"{s}.log").exists()
        and (logs / f"{s}.log").stat().st_size > 0
        and not (results / "benchmarks" / "viterate" / f"{s}.tsv").exists()
    }
    assert killed_jobs, "no V-iteration job was running at the kill"
    for s in killed_jobs:
        # absent, or complete if the job had written it before the kill (Snakemake writes the
        # benchmark only after the job ends): never truncated
        path = results / s / "vfunction.pt"
        if path.exists():
            VFunction.load(path, system=s)
    missing_vf = {s for s, p in zip(systems, vfunctions, strict=True) if not p.exists()}
    missing_tr = {s for s in systems if not (results / s / "transitions.pt").exists()}
    snakemake(workdir, "--unlock", "--cores", "1")
    resume = snakemake(workdir, "--cores", "2", "--rerun-incomplete")
    out = resume.stdout + resume.stderr
    reran = {
        rule: set(re.findall(rf"rule {rule}:\n(?:[^\n]*\n)*?\s+wildcards: system=(\w+)", out))
        for rule in ("sample", "viterate")
    }
    # The resume re-made what was missing (the killed and not-yet-started jobs) and no job that
    # had not started. A job that started may be remade although its artifact is complete: if it
    # ended just before the kill, Snakemake had not yet recorded it and still marks the output
    # incomplete (seen in CI, with the V-iteration log and benchmark both written).
    started = {
        rule: {s for s in systems if (results / "logs" / rule / f"{s}.log").exists()}
        for rule in ("sample", "viterate")
    }
    assert missing_vf <= reran["viterate"] <= missing_vf | started["viterate"], out[-4000:]
    assert missing_tr <= reran["sample"] <= missing_tr | started["sample"], out[-4000:]
    assert not list(workdir.rglob("*.tmp")), "a temporary file was left behind"
    killed, clean = _read_tables(workdir / "results" / run), _read_tables(quick_run.results)
    for name in clean:
        # Exact: sampling, V-iteration and evaluation are deterministic (timing columns aside).
        pd.testing.assert_frame_equal(killed[name], clean[name], check_exact=True)
