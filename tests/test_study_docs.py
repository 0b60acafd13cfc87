"""benchmarks/study_docs.py and benchmarks/run_time.py: the docs' study tables, figures and
run times, from a run's records."""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT
from PIL import Image

sys.path.insert(0, str(ROOT / "benchmarks"))  # as for a script: its directory comes first


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


study_docs = _load("study_docs")
run_time = _load("run_time")


def test_block_entries_of_lists_and_mappings_in_order():
    config = {
        "resolution": {"a": ["a_l1", "a_l2"], "b": ["b_l1"]},
        "smoothness": {"p": {"p_paper": "paper", "p_refined": "goal_refined"}},
    }
    assert study_docs.block_entries(config, "resolution") == ["a_l1", "a_l2", "b_l1"]
    assert study_docs.block_entries(config, "resolution", "b") == ["b_l1"]
    assert study_docs.block_entries(config, "smoothness", "p") == ["p_paper", "p_refined"]
    assert study_docs.block_entries(config, "action_scaling") == []


def test_summary_rows_filter_and_keep_the_tables_order(tmp_path):
    pd.DataFrame(
        {
            "system": ["s1", "s1", "s2"],
            "method": ["discrete", "chebyshev", "discrete"],
            "vfunction": ["multilinear", "pchip", "multilinear"],
            "mean_avg_reward": [-1.0, -0.5, -2.0],
            "mean_ci_low": [-1.1, -0.6, -2.1],
            "mean_ci_high": [-0.9, -0.4, -1.9],
            "mean_ss_error": [0.1, 0.2, 0.3],
            "mean_chattering": [0.01, 0.02, 0.03],
            "success_rate": [1.0, 0.5, 0.0],
            "evals_per_decision": [5.0, 10.0, 5.0],
        }
    ).to_csv(tmp_path / "summary.csv", index=False)
    columns, rows, _ = study_docs.summary_rows(tmp_path, vfunctions=["multilinear"])
    assert columns[:3] == ["system", "vfunction", "method"]
    assert [(r[0], r[3], r[6]) for r in rows] == [("s1", -1.0, 0.1), ("s2", -2.0, 0.3)]
    with pytest.raises(SystemExit, match="no rows"):
        study_docs.summary_rows(tmp_path, systems=["s3"])


def test_downsize_keeps_the_aspect_and_shrinks(tmp_path):
    rng = np.random.default_rng(0)
    pixels = (rng.random((600, 1800, 3)) * 255).astype(np.uint8)
    Image.fromarray(pixels).save(tmp_path / "big.png")
    out = study_docs.downsize(tmp_path / "big.png", tmp_path / "figures" / "small.png")
    with Image.open(out) as small:
        assert small.size == (study_docs.MAX_WIDTH, 300) and small.mode == "P"
    assert not list((tmp_path / "figures").glob("*.tmp"))


def test_run_row_from_the_runs_records(tmp_path):
    (tmp_path / "environment.json").write_text(
        json.dumps(
            {"started": "2026-01-01T10:00:00+00:00", "finished": "2026-01-01T10:06:00+00:00"}
        )
    )
    bench = tmp_path / "benchmarks"
    (bench / "sample").mkdir(parents=True)
    header = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    (bench / "sample" / "a.tsv").write_text(header + "10.0\t0:00:10\t512\t0\t0\t0\t0\t0\t90\t9.0\n")
    (bench / "stats.tsv").write_text(header + "30.0\t0:00:30\t2048\t0\t0\t0\t0\t0\t90\t20.0\n")
    columns, row, _ = run_time.run_row(tmp_path)
    got = dict(zip(columns, row, strict=True))
    assert got["wall min"] == 6.0 and got["jobs"] == 2
    assert got["job wall s (sum)"] == 40.0 and got["job CPU s (sum)"] == 29.0
    assert got["longest job"] == "stats" and got["its wall s"] == 30.0
    assert got["largest peak RSS GiB"] == 2.0


def test_an_unfinished_run_is_refused(tmp_path):
    (tmp_path / "environment.json").write_text(json.dumps({"started": "2026-01-01T10:00:00Z"}))
    with pytest.raises(SystemExit, match="not finished"):
        run_time.run_row(tmp_path)
