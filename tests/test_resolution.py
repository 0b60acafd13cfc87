"""The resolution study: its config block, per-level caching, and the report's convergence
section on synthetic tables (the resolution run itself is far too long for the test suite)."""

from __future__ import annotations

import copy
import functools
import re
import types
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import ROOT, snakemake
from test_report import CLAIM_SETTINGS, _tables

from pdtorch import config as cfg
from pdtorch.report import convergence, render

RESOLUTION = ROOT / "workflow" / "config" / "resolution.yaml"
DEFAULT = ROOT / "workflow" / "config" / "default.yaml"


def test_resolution_config_is_a_study_of_the_default_run():
    config = cfg.load(RESOLUTION)
    default = cfg.load(DEFAULT)
    assert config["run"] == "resolution"
    studies = cfg.studies(config)
    assert {"pendulum", "double_pendulum"} <= set(studies)
    for study, levels in studies.items():
        assert len(levels) >= 3, study
        cores = [cfg.build_partition(config, e).num_cores for e in levels]
        assert cores == sorted(cores) and len(set(cores)) == len(cores)
        model = cfg.model_name(config, levels[0])
        # the same seeded initial states and horizons as the default run, and its grid among
        # the levels
        assert config["seed"] == default["seed"]
        grids = [config["systems"][e]["grid"] for e in levels]
        assert default["systems"][model]["grid"] in grids
        for e in levels:
            assert config["systems"][e]["evaluation"] == default["systems"][model]["evaluation"]
            reps = config["systems"][e]["representations"]
            assert "multilinear" in reps and "pchip" in reps
    finest = studies["double_pendulum"][-1]
    assert cfg.build_partition(config, finest).num_cores >= 1_000_000
    assert {"discrete", "fine_grid", "chebyshev", "gradient"} <= set(config["methods"])
    for name in ("discrete", "fine_grid", "chebyshev", "gradient"):
        assert config["methods"][name] == default["methods"][name]


def _study_config(**studies) -> dict:
    """A small valid config with pendulum levels a < b < c, the double pendulum, and ``studies``."""

    def level(model, counts, evaluated=True):
        entry = {"model": model, "grid": [{"count": c} for c in counts]}
        if evaluated:
            entry["evaluation"] = {"horizon": 10, "initial_states": 2}
        return entry

    return {
        "run": "study",
        "systems": {
            "pendulum_a": level("pendulum", [10, 11]),
            "pendulum_b": level("pendulum", [20, 21]),
            "pendulum_c": level("pendulum", [30, 31]),
            "pendulum_idle": level("pendulum", [40, 41], evaluated=False),
            "double_pendulum": level("double_pendulum", [4, 3, 4, 3]),
        },
        "methods": {"discrete": {}},
        "resolution": studies,
    }


def test_a_valid_study_block():
    config = cfg.validate(_study_config(p=["pendulum_a", "pendulum_b", "pendulum_c"]))
    assert cfg.studies(config) == {"p": ["pendulum_a", "pendulum_b", "pendulum_c"]}
    no_block = _study_config()
    del no_block["resolution"]
    assert cfg.studies(cfg.validate(no_block)) == {}


@pytest.mark.parametrize(
    ("levels", "message"),
    [
        (["pendulum_a", "pendulum_x"], r"resolution\.p: pendulum_x not under systems"),
        (["pendulum_a", "double_pendulum"], r"resolution\.p: the levels of a study must run one "
         r"model, got pendulum_a: pendulum, double_pendulum: double_pendulum"),
        (["pendulum_b", "pendulum_a"], r"resolution\.p: levels must be ordered coarse to fine "
         r"\(strictly increasing cores\), got pendulum_b: 420, pendulum_a: 110"),
        (["pendulum_a", "pendulum_idle"], r"resolution\.p: pendulum_idle has no evaluation block"),
        (["pendulum_a"], r"config key resolution\.p: .*(too short|non-empty|fewer than 2)"),
        (["pendulum_a", "pendulum_a"], r"config key resolution\.p: .*non-unique"),
    ],
)  # fmt: skip
def test_study_block_errors_name_the_key(levels, message):
    with pytest.raises(cfg.ConfigError, match=message):
        cfg.validate(_study_config(p=levels))


def test_adding_a_level_leaves_the_other_levels_keys_alone():
    """What Snakemake re-runs a job on (its params) does not see the other levels."""
    two = cfg.validate(_study_config(p=["pendulum_a", "pendulum_b"]))
    config = _study_config(p=["pendulum_a", "pendulum_b", "pendulum_c"])
    three = cfg.validate(config)
    for e in ("pendulum_a", "pendulum_b"):
        assert cfg.viteration_key(two, e) == cfg.viteration_key(three, e)
        assert cfg.representation_key(two, e, "multilinear") == cfg.representation_key(
            three, e, "multilinear"
        )


@pytest.mark.slow
def test_adding_a_level_runs_only_that_level(tmp_path):
    """A real run of two tiny levels; with a third added, the dry run plans only its jobs
    (and the run-wide stats and report)."""
    config = _study_config(p=["pendulum_a", "pendulum_b"])
    del config["systems"]["pendulum_c"], config["systems"]["double_pendulum"]
    for e in ("pendulum_a", "pendulum_b", "pendulum_idle"):
        config["systems"][e]["viteration"] = {"epsilon": 1e-3}
    config["stats"] = {"resamples": 100}
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(config))
    snakemake(tmp_path, "--cores", "2", configfile=path)
    bigger = copy.deepcopy(config)
    bigger["systems"]["pendulum_c"] = {
        **copy.deepcopy(config["systems"]["pendulum_b"]),
        "grid": [{"count": 30}, {"count": 31}],
    }
    bigger["resolution"]["p"].append("pendulum_c")
    path.write_text(yaml.safe_dump(bigger))
    dry = snakemake(tmp_path, "-n", "--cores", "2", configfile=path).stdout
    jobs = re.findall(r"rule (\w+):\n((?:\s+\w+:.*\n)*)", dry)
    assert jobs, dry
    rules, systems = set(), set()
    for rule, body in jobs:
        rules.add(rule)
        found = re.search(r"wildcards: .*?system=([\w]+)", body)
        if found:
            systems.add(found.group(1))
    assert systems == {"pendulum_c"}, dry
    assert {"sample", "viterate", "evaluate", "stats", "report"} <= rules, dry


# ------------------------------------------------------------- convergence on synthetic tables
@functools.cache
def _synthetic_tables(spec_items: tuple) -> tuple:
    return _tables({s: {**dict(o), "other": None} for s, o in spec_items})


def _synthetic_study():
    """Three levels of one model: chebyshev's ss error closes on discrete's (|gap| 0.2, 0.1,
    0.05); fine_grid's jumps above it on the finest level (|gap| 0.3, 0.3, 0.4: claim 2
    fails there)."""
    spec = {
        "pendulum_a": {"chebyshev": (0.5, 0.3, 0.05, 10.0), "fine_grid": (0.5, 0.2, 0.3, 121.0)},
        "pendulum_b": {"chebyshev": (0.5, 0.4, 0.05, 10.0), "fine_grid": (0.5, 0.2, 0.3, 121.0)},
        "pendulum_c": {"chebyshev": (0.5, 0.45, 0.05, 10.0), "fine_grid": (0.5, 0.9, 0.3, 121.0)},
    }
    summary, tests, episodes = _synthetic_tables(
        tuple((s, tuple(o.items())) for s, o in spec.items())
    )
    config = cfg.validate(_study_config(p=list(spec)))
    benchmarks = pd.DataFrame(
        [
            {"rule": r, "job": e, "seconds": s, "max_rss_mb": m, "cpu_seconds": s}
            for e, s, m in (("pendulum_a", 1.0, 100), ("pendulum_b", 2.0, 200),
                            ("pendulum_c", 4.0, 2048))
            for r in ("sample", "viterate")
        ]
    )  # fmt: skip
    inputs = types.SimpleNamespace(
        config=config,
        summary=summary,
        tests=tests,
        episodes=episodes,
        representation_summary=None,
        benchmarks=benchmarks,
        viteration={
            e: {"algorithm": "mpi", "iterations": 7, "evaluation_sweeps": 120} for e in spec
        },
    )
    return inputs, summary


def test_convergence_section_from_synthetic_tables(tmp_path):
    inputs, summary = _synthetic_study()
    embedded = []

    def embed(fig, name, caption):
        embedded.append(name)
        return types.SimpleNamespace(data="", caption=caption)

    (s,) = convergence.section(inputs, embed, **CLAIM_SETTINGS)
    assert embedded == ["convergence_p"]
    assert [lv["cores"] for lv in s["levels"]] == [110, 420, 930]
    # the table holds summary.csv's numbers, one row per (level, representation, method)
    for r in s["rows"]:
        want = summary[(summary["system"] == r["level"]) & (summary["method"] == r["method"])]
        assert r["mean_ss_error"] == pytest.approx(float(want["mean_ss_error"].iloc[0]))
        assert r["mean_avg_reward"] == pytest.approx(float(want["mean_avg_reward"].iloc[0]))
    gap = s["gaps"]["chebyshev"]
    assert [round(gap[e], 2) for e in ("pendulum_a", "pendulum_b", "pendulum_c")] == [
        -0.2,
        -0.1,
        -0.05,
    ]
    assert "chebyshev − discrete" in s["answer"]["gaps"][1]
    assert "shrinks (monotonically)" in s["answer"]["gaps"][1]
    assert "grows (monotonically) by 33 %" in s["answer"]["gaps"][0]
    verdicts = {r["level"]: r["verdicts"] for r in s["claims"]}
    assert verdicts["pendulum_a"][2] == verdicts["pendulum_b"][2] == "reproduced"
    assert verdicts["pendulum_c"][2] == "not reproduced"
    assert any(line.startswith("claim 2: ") for line in s["answer"]["changes"])
    assert not any(line.startswith("claim 1: ") for line in s["answer"]["changes"])
    cost = {c["level"]: c for c in s["cost"]}
    assert cost["pendulum_c"]["viterate_rss_gib"] == 2.0
    html = render.environment().get_template("convergence.html").render(studies=[s])
    assert 'id="convergence-p"' in html
    assert "shrinks (monotonically)" in html and "claim 2: " in html
    assert html.count('<tr data-level="pendulum_') == len(s["rows"]) + 2 * 3


def test_no_study_no_section():
    inputs, _ = _synthetic_study()
    inputs.config = {**inputs.config, "resolution": None}
    assert convergence.section(inputs, lambda *a: None, **CLAIM_SETTINGS) is None


def test_trend_words():
    assert convergence._trend([0.2, 0.1, 0.05]).startswith("shrinks (monotonically) by 75 %")
    assert convergence._trend([0.2, 0.3, 0.1]).startswith("shrinks (not monotonically)")
    assert convergence._trend([-0.1, 0.2]).startswith("grows (monotonically) by 100 %")
    assert convergence._trend([0.1, float("nan")]).startswith("cannot be told")
    assert Path(RESOLUTION).exists()
