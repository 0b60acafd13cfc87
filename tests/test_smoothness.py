"""The smoothness study: smoothness.yaml, the smoothness block's checks, and the report's
section on synthetic tables with a known answer (the study itself runs for about an hour)."""

from __future__ import annotations

import copy
import functools
import types

import pandas as pd
import pytest
from conftest import ROOT
from test_report import CLAIM_SETTINGS, _tables

from pdtorch import config as cfg
from pdtorch import plan
from pdtorch.errors import ConfigError
from pdtorch.report import render, smoothness

SMOOTHNESS = ROOT / "workflow" / "config" / "smoothness.yaml"
STUDY = "pendulum"
ENTRIES = [
    "pendulum_paper_discrete",
    "pendulum_paper_improved",
    "pendulum_refined_discrete",
    "pendulum_refined_improved",
]
REPS = ["multilinear", "pchip", "bspline"]
BEST = ("pendulum_refined_improved", "bspline")  # the one configuration with a small gain


@functools.cache
def _config() -> dict:
    return cfg.load(SMOOTHNESS)


def test_smoothness_config_crosses_grid_critic_and_representation():
    config = _config()
    studies = cfg.smoothness_studies(config)
    assert list(studies) == ["pendulum", "double_pendulum"]
    for study, entries in studies.items():
        pairs = {(g, cfg.critic_label(config, e)) for e, g in entries.items()}
        assert pairs == {
            (g, c) for g in ("paper", "goal_refined") for c in ("discrete", "improved")
        }
        for e in entries:
            assert cfg.model_name(config, e) == study
            assert plan.representations(config, e) == REPS
    # the double pendulum runs at least 50 initial states (the paper run's seeded prefix)
    dp = config["systems"]["double_pendulum_paper_discrete"]
    assert dp["evaluation"]["initial_states"] >= 50


@pytest.mark.parametrize(
    "study, message",
    [
        (
            {"pendulum_paper_discrete": "x", "pendulum_refined_discrete": "x"},
            "each \\(grid, critic\\)",
        ),
        ({"pendulum_paper_discrete": "paper", "nowhere": "paper"}, "nowhere not under systems"),
        (
            {"pendulum_paper_improved": "paper", "pendulum_paper_discrete": "paper"},
            "must have the discrete critic",
        ),
        ({"pendulum_paper_discrete": "paper", "double_pendulum_paper_discrete": "x"}, "one model"),
    ],
)
def test_smoothness_block_errors_name_the_key(study, message):
    raw = cfg.load(SMOOTHNESS)
    raw["smoothness"] = {"pendulum": study}
    with pytest.raises(ConfigError, match=message) as err:
        cfg.validate(raw)
    assert "smoothness.pendulum" in str(err.value)


def _relabel(frames, rep: str):
    out = []
    for f in frames:
        f = f.copy()
        for col in ("vfunction", "baseline_vfunction"):
            if col in f:
                f[col] = rep
        out.append(f)
    return out


@functools.cache
def _synthetic():
    spec = {e: {"other": None} for e in ENTRIES}
    per_rep = {
        rep: _relabel(_tables(spec, seed=i), rep) for i, rep in enumerate(REPS)
    }  # fmt: skip
    ml = per_rep["multilinear"]
    others = [pd.concat([per_rep[r][k] for r in REPS[1:]], ignore_index=True) for k in range(3)]
    gains = []
    for e in ENTRIES:
        for rep in REPS:
            for method in ("discrete", "fine_grid", "chebyshev"):
                small = (e, rep) == BEST and method == "chebyshev"
                g = 0.05 if small else 0.5
                gains.append(
                    {
                        "system": e,
                        "vfunction": rep,
                        "method": method,
                        "gain_error": g,
                        "gain_error_ci_low": g - 0.01,
                        "gain_error_ci_high": g + 0.01,
                        "relative_residual": 0.1,
                        "v_ratio_r1": 2.0 if (e, rep) == BEST else 20.0,
                        "v_goal": -1.0 if rep == "bspline" else 0.0,
                        "v_excess_r1": 1.5 if (e, rep) == BEST else 15.0,
                    }
                )
    bench = [{"rule": "sample", "job": e, "seconds": 1.0, "max_rss_mb": 300.0} for e in ENTRIES]
    bench += [{"rule": "viterate", "job": e, "seconds": 2.0, "max_rss_mb": 500.0} for e in ENTRIES]
    bench += [{"rule": "improve", "job": ENTRIES[1], "seconds": 4.0, "max_rss_mb": 700.0}]
    bench += [{"rule": "represent", "job": f"{e}/bspline", "seconds": 8.0, "max_rss_mb": 900.0}
              for e in ENTRIES]  # fmt: skip
    bench += [{"rule": "evaluate", "job": f"{e}/discrete", "seconds": 99.0, "max_rss_mb": 9e3}
              for e in ENTRIES]  # fmt: skip
    return types.SimpleNamespace(
        config=_config(),
        summary=ml[0],
        tests=ml[1],
        episodes=ml[2],
        representation_summary=others[0],
        representation_tests=others[1],
        representation_episodes=others[2],
        gains=pd.DataFrame(gains),
        benchmarks=pd.DataFrame(bench),
    )


def _section():
    inputs = copy.copy(_synthetic())
    inputs.config = {**inputs.config, "smoothness": {STUDY: inputs.config["smoothness"][STUDY]}}
    (s,) = smoothness.section(inputs, **CLAIM_SETTINGS)
    return inputs, s


def test_rows_are_the_summary_gains_and_critic_cost_of_each_configuration():
    inputs, s = _section()
    assert len(s["rows"]) == len(ENTRIES) * len(REPS) * 3
    summary = pd.concat([inputs.summary, inputs.representation_summary])
    for r in s["rows"]:
        (row,) = summary[
            (summary["system"] == r["entry"])
            & (summary["vfunction"] == r["representation"])
            & (summary["method"] == r["method"])
        ].to_dict("records")
        assert r["avg_reward"] == row["mean_avg_reward"] and r["ss_error"] == row["mean_ss_error"]
        assert r["avg_reward_ci_low"] <= r["avg_reward"] <= r["avg_reward_ci_high"]
        assert r["critic"] == ("improved" if r["entry"].endswith("improved") else "discrete")
        assert r["grid"] == ("paper" if "_paper_" in r["entry"] else "goal_refined")
        best = (r["entry"], r["representation"]) == BEST
        assert r["v_ratio_edge"] == (2.0 if best else 20.0)
        assert r["v_excess_edge"] == (1.5 if best else 15.0)
        assert r["v_goal"] == (-1.0 if r["representation"] == "bspline" else 0.0)
        assert r["gain_error"] == (0.05 if best and r["method"] == "chebyshev" else 0.5)
        # sample + viterate (+ improve on its entry) (+ the B-spline's represent), not evaluate
        seconds = 3.0 + 4.0 * (r["entry"] == ENTRIES[1]) + 8.0 * (r["representation"] == "bspline")
        assert r["critic_seconds"] == seconds
        rss = (
            900.0
            if r["representation"] == "bspline"
            else 700.0
            if r["entry"] == ENTRIES[1]
            else 500.0
        )
        assert r["critic_rss_mb"] == rss


def test_targets_come_from_the_reference_and_pick_the_best_configuration():
    inputs, s = _section()
    t = s["targets"]
    ref = inputs.summary[inputs.summary["system"] == ENTRIES[0]].set_index("method")
    assert t["reference"] == ENTRIES[0]
    assert t["bounds"]["ss_error"] == ref.loc["discrete", "mean_ss_error"]
    assert t["bounds"]["chattering"] == ref.loc["fine_grid", "mean_chattering"]
    assert t["bounds"]["gain_error"] == smoothness.GAIN_TARGET
    # chebyshev rows only (the registered method), one per configuration
    assert {r["method"] for r in t["rows"]} == {"chebyshev"}
    assert len(t["rows"]) == len(ENTRIES) * len(REPS)
    for r in t["rows"]:  # synthetic chebyshev: success, ss 0.1 < 0.5, chattering 0.05 < 0.3
        assert r["met"]["success"] and r["met"]["ss_error"] and r["met"]["chattering"]
        assert r["met"]["gain_error"] == ((r["entry"], r["representation"]) == BEST)
    assert (t["best"]["entry"], t["best"]["representation"]) == BEST and t["best"]["count"] == 4


def test_claims_per_configuration_and_claim_5_against_the_same_entrys_multilinear():
    _, s = _section()
    verdicts = {(c["entry"], c["representation"]): c["verdicts"] for c in s["claims"]}
    assert set(verdicts) == {(e, r) for e in ENTRIES for r in REPS}
    for (e, rep), v in verdicts.items():
        assert v[2] == v[3] == "reproduced"  # chebyshev: lower ss error and chattering
        if rep == "multilinear":
            assert v[5] is None
        else:
            assert v[5] == ("reproduced" if (e, rep) == BEST else "not reproduced")


def test_the_section_renders_every_row_and_no_block_no_section():
    _, s = _section()
    html = (
        render.environment()
        .get_template("smoothness.html")
        .render(smoothness_studies=[s], confidence=0.95)
    )
    assert html.count('<tr data-entry="') == len(s["rows"]) + len(s["targets"]["rows"]) + len(
        s["claims"]
    )
    assert (
        f'data-entry="{BEST[0]}" data-representation="{BEST[1]}" data-method="chebyshev">' in html
    )
    inputs = copy.copy(_synthetic())
    inputs.config = {**inputs.config, "smoothness": None}
    assert smoothness.section(inputs, **CLAIM_SETTINGS) is None
