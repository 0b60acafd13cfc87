"""Representations as an axis of the pipeline: config keys, `pdtorch represent`, the workflow
plan, and the statistics per (system, representation) and across representations."""

from __future__ import annotations

import copy
import logging
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from conftest import QUICK, snakemake_command, snakemake_env

from pdtorch import config as cfg
from pdtorch.cli import main
from pdtorch.evaluation import TABLE_COLUMNS
from pdtorch.represent import load_value_function
from pdtorch.representations import PchipVFunction
from pdtorch.stats import compare, find_test, summarize
from pdtorch.vfunction import VFunction


def _quick() -> dict:
    return yaml.safe_load(QUICK.read_text())


def _invalid(conf: dict) -> str:
    with pytest.raises(cfg.ConfigError) as info:
        cfg.validate(conf)
    return str(info.value)


# ------------------------------------------------------------------ config
def test_representations_default_to_multilinear_with_every_method():
    raw = _quick()
    del raw["systems"]["double_pendulum"]["representations"]
    conf = cfg.validate(raw)
    assert conf["systems"]["double_pendulum"]["representations"] == {"multilinear": {}}
    assert cfg.representation_methods(conf, "double_pendulum", "multilinear") == list(
        conf["methods"]
    )
    assert cfg.representation_methods(conf, "pendulum", "pchip") == [
        "discrete",
        "fine_grid",
        "chebyshev",
    ]
    assert cfg.representation_params(conf, "pendulum", "pchip") == {}  # methods is not a param


def test_unknown_representation_is_named():
    conf = _quick()
    conf["systems"]["pendulum"]["representations"] = {"multilinear": {}, "spline9": {}}
    msg = _invalid(conf)
    assert "systems.pendulum.representations.spline9" in msg and "bspline" in msg


def test_bad_representation_parameter_is_named():
    conf = _quick()
    conf["systems"]["pendulum"]["representations"] = {
        "multilinear": {},
        "bspline": {"max_iterations": "many"},
    }
    msg = _invalid(conf)
    assert "systems.pendulum.representations.bspline.max_iterations" in msg
    assert "integer" in msg and "'many'" in msg
    conf["systems"]["pendulum"]["representations"] = {"multilinear": {}, "pchip": {"smoothness": 2}}
    msg = _invalid(conf)
    assert "systems.pendulum.representations.pchip" in msg and "'smoothness'" in msg


def test_representation_methods_must_be_in_the_methods_block():
    conf = _quick()
    conf["systems"]["pendulum"]["representations"] = {
        "multilinear": {},
        "pchip": {"methods": ["newton"]},
    }
    msg = _invalid(conf)
    assert "systems.pendulum.representations.pchip.methods" in msg and "newton" in msg


def test_multilinear_runs_at_least_the_baselines_and_the_papers_methods():
    conf = _quick()
    conf["systems"]["pendulum"]["representations"] = {"pchip": {}}
    assert "systems.pendulum.representations: multilinear" in _invalid(conf)
    conf["systems"]["pendulum"]["representations"] = {"multilinear": {"methods": ["discrete"]}}
    msg = _invalid(conf)
    assert "systems.pendulum.representations.multilinear.methods" in msg
    assert "needs fine_grid, chebyshev" in msg and "['discrete']" in msg
    # a subset with the three runs only those on multilinear; the others stay in the block
    subset = ["discrete", "fine_grid", "chebyshev", "gradient"]
    conf["systems"]["pendulum"]["representations"] = {"multilinear": {"methods": subset}}
    conf = cfg.validate(conf)
    assert cfg.representation_methods(conf, "pendulum", "multilinear") == subset
    assert cfg.representation_methods(conf, "mountain_car_3d", "multilinear") == [
        "discrete",
        "fine_grid",
        "chebyshev",
        "monte_carlo",
        "binary_search",
        "cem",
    ]


def test_multilinear_methods_are_what_stats_and_claims_compare():
    from pdtorch.report.claims import PAPER_METHODS
    from pdtorch.stats import BASELINES

    assert set(cfg.MULTILINEAR_METHODS) == set(BASELINES) | set(PAPER_METHODS)


def test_representation_hash_covers_the_vfunction_and_the_parameters():
    conf = cfg.validate(_quick())
    base = cfg.representation_hash(conf, "pendulum", "pchip")
    other = copy.deepcopy(conf)
    other["systems"]["pendulum"]["viteration"]["epsilon"] = 1e-3
    assert cfg.representation_hash(other, "pendulum", "pchip") != base
    other = copy.deepcopy(conf)
    other["systems"]["pendulum"]["representations"]["pchip"]["methods"] = ["discrete"]
    assert cfg.representation_hash(other, "pendulum", "pchip") == base  # not a parameter


# ------------------------------------------------------------------ pdtorch represent
@pytest.fixture(scope="module")
def pendulum_vfunction(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("represent")
    args = ["--config", str(QUICK), "--system", "pendulum", "--threads", "1"]
    assert main(["sample", *args, "--out", str(tmp / "t.pt")]) == 0
    viterate = ["viterate", *args, "--transitions", str(tmp / "t.pt")]
    assert main([*viterate, "--out", str(tmp / "v.pt")]) == 0
    return tmp / "v.pt"


def test_represent_round_trip_and_hash_refusal(pendulum_vfunction, tmp_path, caplog):
    conf = cfg.load(QUICK)
    out = tmp_path / "vfunction.pchip.pt"
    args = ["represent", "--config", str(QUICK), "--system", "pendulum"]
    args += ["--representation", "pchip", "--vfunction", str(pendulum_vfunction)]
    assert main([*args, "--out", str(out)]) == 0
    value = load_value_function(conf, "pendulum", "pchip", out)
    assert isinstance(value, PchipVFunction)
    assert value.config_hash == cfg.representation_hash(conf, "pendulum", "pchip")
    base = VFunction.load(pendulum_vfunction)
    # PCHIP interpolates the core values: equal to the multilinear V at every core
    cores = value.core_states()
    torch.testing.assert_close(value(cores), base.values, rtol=0, atol=1e-9)
    # another config (the V-function's key changed): the artifact is refused, one line, exit 2
    other = yaml.safe_load(QUICK.read_text())
    other["systems"]["pendulum"]["viteration"]["epsilon"] = 1e-3
    other_path = tmp_path / "other.yaml"
    other_path.write_text(yaml.safe_dump(other))
    with pytest.raises(Exception, match="config"):
        load_value_function(cfg.load(other_path), "pendulum", "pchip", out)
    caplog.clear()
    evaluate = ["evaluate", "--config", str(other_path), "--system", "pendulum"]
    evaluate += ["--representation", "pchip", "--method", "discrete", "--vfunction", str(out)]
    evaluate += ["--out-table", str(tmp_path / "e.csv")]
    evaluate += ["--out-trajectories", str(tmp_path / "e.npz")]
    with caplog.at_level(logging.ERROR):
        assert main(evaluate) == 2
    assert "hash" in caplog.text or "config" in caplog.text
    assert not (tmp_path / "e.csv").exists()
    # multilinear is the V-iteration artifact: nothing to build
    multilinear = [a if a != "pchip" else "multilinear" for a in args]
    assert main([*multilinear, "--out", str(tmp_path / "m.pt")]) == 2


def test_evaluate_on_a_representation_writes_its_name(pendulum_vfunction, tmp_path):
    out = tmp_path / "vfunction.pchip.pt"
    args = ["--config", str(QUICK), "--system", "pendulum", "--threads", "1"]
    rep = ["--representation", "pchip"]
    represent = ["represent", *args, *rep, "--vfunction", str(pendulum_vfunction)]
    assert main([*represent, "--out", str(out)]) == 0
    evaluate = ["evaluate", *args, *rep, "--method", "discrete", "--vfunction", str(out)]
    evaluate += ["--out-table", str(tmp_path / "e.csv")]
    evaluate += ["--out-trajectories", str(tmp_path / "e.npz")]
    assert main(evaluate) == 0
    table = pd.read_csv(tmp_path / "e.csv")
    assert list(table.columns) == TABLE_COLUMNS
    assert set(table["vfunction"]) == {"pchip"} and len(table) == 8


# ------------------------------------------------------------------ workflow plan
def test_dry_run_plans_represent_and_the_pchip_evaluations(tmp_path):
    from test_workflow import job_counts

    proc = subprocess.run(
        snakemake_command(tmp_path, "-n", "--cores", "1"),
        capture_output=True,
        text=True,
        env=snakemake_env(),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    counts = job_counts(proc.stdout)
    conf = cfg.load(QUICK)
    n_eval = sum(
        len(cfg.representation_methods(conf, s, "multilinear"))
        for s, c in conf["systems"].items()
        if c.get("evaluation")
    )
    assert n_eval == 8 + 5 + 6  # the pendulum every method, the 4-D systems their lists
    assert counts["represent"] == 1
    assert counts["evaluate"] == n_eval + 3  # multilinear (at the paper's paths), then pchip
    assert "double_pendulum/eval/cem.csv" not in proc.stdout  # not in its multilinear list
    for method in ("discrete", "fine_grid", "chebyshev"):
        assert f"pendulum/eval/pchip/{method}.csv" in proc.stdout
    assert "pendulum/vfunction.pchip.pt" in proc.stdout
    assert "pendulum/eval/pchip/gradient.csv" not in proc.stdout


# ------------------------------------------------------------------ stats
def _episodes(n: int = 12, seed: int = 0) -> pd.DataFrame:
    """Two representations of one system: pchip = multilinear + 1 for chebyshev, + 0 for
    discrete (exactly), with the initial states shuffled in the pchip rows."""
    rng = np.random.default_rng(seed)
    rows = []
    base = rng.normal(-5, 1, n)
    shift = {("multilinear", "discrete"): 0.0, ("multilinear", "chebyshev"): 0.3}
    shift |= {("pchip", "discrete"): 0.0, ("pchip", "chebyshev"): 1.3}
    for (rep, method), s in shift.items():
        order = rng.permutation(n) if rep == "pchip" else np.arange(n)
        for i in order:
            v = base[i] + s
            rows.append(["p", method, rep, i, v, 10 * v, 0.1, 0.2, True, 3, 0.5])
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def test_stats_pair_by_initial_state_within_and_across_representations():
    episodes = _episodes()
    summary = summarize(episodes, 0, n_resamples=999)
    assert list(zip(summary["vfunction"], summary["method"], strict=True)) == [
        ("multilinear", "discrete"),
        ("multilinear", "chebyshev"),
        ("pchip", "discrete"),
        ("pchip", "chebyshev"),
    ]
    tests = compare(episodes, baselines=("discrete",), n_resamples=999)
    reward = tests[tests["outcome"] == "avg_reward"]
    within = reward[reward["vfunction"] == reward["baseline_vfunction"]]
    assert len(within) == 2  # chebyshev vs discrete, on each representation
    ml = find_test(tests, "p", "chebyshev", "discrete")
    pc = find_test(tests, "p", "chebyshev", "discrete", vfunction="pchip")
    # paired by initial state despite the shuffle: every difference is the shift exactly
    assert ml["mean_diff"] == pytest.approx(0.3) and ml["hl_shift"] == pytest.approx(0.3)
    assert pc["mean_diff"] == pytest.approx(1.3) and pc["prob_improvement"] == 1.0
    across = reward[reward["vfunction"] != reward["baseline_vfunction"]]
    assert set(zip(across["method"], across["baseline"], strict=True)) == {
        ("discrete", "discrete"),
        ("chebyshev", "chebyshev"),
    }
    assert set(across["vfunction"]) == {"pchip"} and set(across["baseline_vfunction"]) == {
        "multilinear"
    }
    cheb = across[across["method"] == "chebyshev"].iloc[0]
    assert cheb["mean_diff"] == pytest.approx(1.0) and cheb["n"] == 12
    disc = across[across["method"] == "discrete"].iloc[0]
    assert disc["mean_diff"] == 0.0 and disc["p_value"] == 1.0  # identical episodes
    # Holm within the cross family of 2: p_holm = min(1, 2 p) for the smaller p
    assert cheb["p_holm"] == pytest.approx(min(1.0, 2 * cheb["p_value"]))


def test_multilinear_tests_do_not_depend_on_other_representations():
    episodes = _episodes()
    alone = compare(episodes[episodes["vfunction"] == "multilinear"], n_resamples=999)
    both = compare(episodes, n_resamples=999)
    ml = both[(both["vfunction"] == "multilinear") & (both["baseline_vfunction"] == "multilinear")]
    pd.testing.assert_frame_equal(alone, ml.reset_index(drop=True))
