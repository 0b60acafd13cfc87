"""Every table a stage reads is checked like an artifact (pdtorch.tables): missing, cut off,
incomplete rows, another version's columns -- one line naming the file and the rule that
remakes it; a corrupt one is moved aside, a wrong one too inside a workflow job."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from conftest import QUICK
from test_io import make_vfunction
from test_stats import _episodes

from pdtorch.evaluation import TABLE_COLUMNS
from pdtorch.io import MOVE_WRONG_ASIDE, ArtifactError, CorruptArtifactError, staged_directory
from pdtorch.stats import SUMMARY_COLUMNS
from pdtorch.tables import read_table, read_trajectories
from pdtorch.vfunction import VFunction


@pytest.fixture
def episodes_csv(tmp_path):
    path = tmp_path / "episodes.csv"
    _episodes(n=6).to_csv(path, index=False)
    return path


def test_a_good_table_reads_back(episodes_csv):
    assert len(read_table(episodes_csv, "episodes", TABLE_COLUMNS)) == 2 * 3 * 6


def test_missing_table_names_the_rule(tmp_path):
    with pytest.raises(
        ArtifactError, match=r"summary table .*summary.csv does not exist; rule stats"
    ):
        read_table(tmp_path / "summary.csv", "summary", SUMMARY_COLUMNS)


@pytest.mark.parametrize(
    "cut, why",
    [
        (lambda raw: raw[: len(raw) // 2], "last line is cut off"),
        (lambda raw: b"", "the file is empty"),
        # cut at a line end: the last method of the last system lacks episodes
        (lambda raw: b"".join(raw.splitlines(keepends=True)[:-2]), "has 4 episodes, the system"),
        # a row of the right length whose key value is gone
        (
            lambda raw: raw.replace(b"pendulum,other,multilinear,3,", b",other,multilinear,3,"),
            "lacks",
        ),
    ],
)
def test_a_cut_table_is_corrupt_named_and_moved_aside(episodes_csv, cut, why):
    raw = episodes_csv.read_bytes()
    episodes_csv.write_bytes(cut(raw))
    with pytest.raises(CorruptArtifactError) as info:
        read_table(episodes_csv, "episodes", TABLE_COLUMNS)
    msg = str(info.value)
    assert why in msg and str(episodes_csv) in msg and "\n" not in msg, msg
    assert "rerun snakemake to remake it with rule stats" in msg, msg
    assert not episodes_csv.exists() and episodes_csv.with_name("episodes.csv.corrupt").exists()


def test_another_versions_columns_are_wrong_and_moved_aside_only_in_a_job(
    episodes_csv, monkeypatch
):
    _episodes(n=6).drop(columns="chattering").to_csv(episodes_csv, index=False)
    with pytest.raises(ArtifactError, match="another pdtorch version.*remake it with rule stats"):
        read_table(episodes_csv, "episodes", TABLE_COLUMNS)
    assert episodes_csv.exists()  # by hand: it may be a good file handed to the wrong use
    monkeypatch.setenv(MOVE_WRONG_ASIDE, "1")
    with pytest.raises(ArtifactError, match=r"moved it to episodes.csv.rejected; rerun snakemake"):
        read_table(episodes_csv, "episodes", TABLE_COLUMNS)
    assert not episodes_csv.exists()


@pytest.mark.parametrize("metric", ["avg_reward", "discounted_return", "ss_error", "chattering"])
@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_non_finite_metric_is_named_not_called_corrupt(episodes_csv, monkeypatch, metric, value):
    """Before, a NaN avg_reward was "corrupt: line 2 lacks a value in a key column", and the
    rerun the message asked for wrote the same NaN: a loop that never named the cause."""
    table = _episodes(n=6)
    table.loc[7, metric] = value
    table.to_csv(episodes_csv, index=False)
    row = table.iloc[7]
    where = (
        f"{row['system']}/{row['vfunction']}/{row['method']}, initial state {row['initial_state']}"
    )
    with pytest.raises(ArtifactError) as info:
        read_table(episodes_csv, "episodes", TABLE_COLUMNS)
    msg = info.value.one_line()
    assert not isinstance(info.value, CorruptArtifactError) and "corrupt" not in msg, msg
    assert msg.startswith(
        f"episode table {episodes_csv}: line 9 ({where}) holds a non-finite {metric} "
        f"({'empty, i.e. NaN' if np.isnan(value) else 'inf'}), from a closed loop that "
        "reached NaN or infinity"
    ), msg
    assert msg.endswith("remake it with rule stats (`pdtorch stats`)"), msg
    assert episodes_csv.exists()  # by hand: left where it is
    monkeypatch.setenv(MOVE_WRONG_ASIDE, "1")
    with pytest.raises(ArtifactError, match=r"moved it to episodes.csv.rejected; rerun snakemake"):
        read_table(episodes_csv, "episodes", TABLE_COLUMNS)
    assert not episodes_csv.exists()


def test_a_nan_summary_mean_is_named_not_called_corrupt(tmp_path):
    path = tmp_path / "summary.csv"
    rows = {c: [1.0, 2.0] for c in SUMMARY_COLUMNS}
    rows.update(system=["pendulum"] * 2, method=["discrete", "chebyshev"], vfunction=["m"] * 2)
    rows["mean_avg_reward"] = [-1.0, np.nan]
    pd.DataFrame(rows).to_csv(path, index=False)
    with pytest.raises(ArtifactError, match=r"line 3 \(pendulum/m/chebyshev\) holds a non-finite "
                       r"mean_avg_reward \(empty, i.e. NaN\)") as info:  # fmt: skip
        read_table(path, "summary", SUMMARY_COLUMNS)
    assert not isinstance(info.value, CorruptArtifactError)


def test_a_wrong_vfunction_is_moved_aside_in_a_job(tmp_path, monkeypatch):
    path = tmp_path / "vfunction.pt"
    make_vfunction().save(path)  # a pendulum V-function
    with pytest.raises(ArtifactError, match="not 'double_pendulum'.*remake it with rule viterate"):
        VFunction.load(path, system="double_pendulum")
    assert path.exists()
    monkeypatch.setenv(MOVE_WRONG_ASIDE, "1")
    with pytest.raises(ArtifactError, match=r"not 'double_pendulum'.*moved it to vfunction.pt.rej"):
        VFunction.load(path, system="double_pendulum")
    assert not path.exists() and (tmp_path / "vfunction.pt.rejected").exists()


def test_cut_trajectories_are_corrupt_and_moved_aside(tmp_path):
    path = tmp_path / "discrete.npz"
    np.savez(path, states=np.zeros((2, 3, 2)), initial_state=np.arange(2))
    assert set(read_trajectories(path)) == {"states", "initial_state"}
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CorruptArtifactError, match="discrete.npz are corrupt.*rule evaluate"):
        read_trajectories(path)
    assert (tmp_path / "discrete.npz.corrupt").exists()


def test_staged_directory_keeps_the_old_one_until_the_new_one_is_complete(tmp_path):
    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "old.png").write_text("old")
    with pytest.raises(RuntimeError), staged_directory(figures) as staging:
        (staging / "new.png").write_text("new")
        raise RuntimeError("the report failed")
    assert [p.name for p in tmp_path.iterdir()] == ["figures"]
    assert [p.name for p in figures.iterdir()] == ["old.png"]
    with staged_directory(figures) as staging:
        (staging / "new.png").write_text("new")
    assert [p.name for p in tmp_path.iterdir()] == ["figures"]
    assert [p.name for p in figures.iterdir()] == ["new.png"]


def test_report_with_a_cut_summary_is_one_line(tmp_path):
    """What `pdtorch report` said was a traceback from deep inside the claims."""
    results = tmp_path / "results" / "quick"
    results.mkdir(parents=True)
    (results / "summary.csv").write_text("system,method,vfunction,n,mean_avg_reward\npendulum,di")
    proc = subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", "report", "--config", str(QUICK)]
        + ["--results", str(results), "--out", str(tmp_path / "report.html")],
        capture_output=True,
        text=True,
    )
    errors = [line for line in proc.stderr.splitlines() if "ERROR" in line]
    assert proc.returncode == 2 and len(errors) == 1, proc.stderr
    assert "summary.csv is corrupt: its last line is cut off" in errors[0]
    assert "rule stats" in errors[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "report.html").exists()
