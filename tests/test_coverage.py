"""The run's plan against its tables (pdtorch.coverage): stats and report refuse a partial set."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml
from conftest import QUICK

from pdtorch import cli
from pdtorch import config as cfg
from pdtorch.coverage import check_plan, planned_evaluations, table_path
from pdtorch.errors import InputError


@pytest.fixture
def quick():
    return cfg.load(QUICK)


def episodes_of(plan: dict) -> pd.DataFrame:
    rows = [(s, r, m, i) for (s, r, m), n in plan.items() for i in range(n)]
    return pd.DataFrame(rows, columns=["system", "vfunction", "method", "initial_state"])


def test_the_plan_is_the_quick_runs_evaluations(quick):
    plan = planned_evaluations(quick)
    # pendulum: 8 methods on multilinear + 3 on pchip; double pendulum 5; mountain car 6
    assert len(plan) == 8 + 3 + 5 + 6 and set(plan.values()) == {8}
    assert ("pendulum", "pchip", "chebyshev") in plan
    assert not any(s.startswith("gym_") for s, _, _ in plan)  # no evaluation block
    assert table_path("results/quick", "pendulum", "pchip", "discrete").as_posix() == (
        "results/quick/pendulum/eval/pchip/discrete.csv"
    )
    check_plan(quick, episodes_of(plan), what="x", remedy="y")  # the plan itself passes


def test_a_partial_episodes_csv_is_refused_by_report(quick, tmp_path, caplog):
    plan = planned_evaluations(quick)
    partial = episodes_of({k: n for k, n in plan.items() if k[1] != "pchip"})
    (tmp_path / "results").mkdir()
    partial.to_csv(tmp_path / "results" / "episodes.csv", index=False)
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(quick))
    args = ["report", "--config", str(config), "--results", str(tmp_path / "results")]
    assert cli.main([*args, "--out", str(tmp_path / "r.html")]) == 2
    (line,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert line.startswith(f"the episodes of {tmp_path / 'results' / 'episodes.csv'} do not match")
    assert "3 of the config's 22 evaluations are missing: pendulum/pchip/discrete" in line
    assert "remake it with rule stats" in line and not (tmp_path / "r.html").exists()
    assert (tmp_path / "results" / "episodes.csv").exists()  # by hand: left where it is


def test_in_a_workflow_job_a_partial_episodes_csv_is_moved_aside(
    quick, tmp_path, caplog, monkeypatch
):
    """So that a plain rerun remakes it with rule stats instead of failing the same way (a
    table cut exactly at a method's end has no cut line for pdtorch.tables to see)."""
    from pdtorch.io import MOVE_WRONG_ASIDE

    monkeypatch.setenv(MOVE_WRONG_ASIDE, "1")
    plan = planned_evaluations(quick)
    (tmp_path / "results").mkdir()
    episodes_csv = tmp_path / "results" / "episodes.csv"
    episodes_of(dict(list(plan.items())[:-1])).to_csv(episodes_csv, index=False)
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(quick))
    args = ["report", "--config", str(config), "--results", str(tmp_path / "results")]
    assert cli.main([*args, "--out", str(tmp_path / "r.html")]) == 2
    (line,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert "1 of the config's 22 evaluations are missing" in line and "rule stats" in line
    assert not episodes_csv.exists() and episodes_csv.with_name("episodes.csv.rejected").exists()


def test_a_duplicate_free_but_short_table_names_its_count(quick):
    plan = planned_evaluations(quick)
    episodes = episodes_of(plan)
    episodes = episodes.drop(index=episodes.index[-1])  # the last evaluation's last episode
    last = "/".join(list(plan)[-1])
    with pytest.raises(InputError, match=f"wrong episode counts: {last} has 7 of 8"):
        check_plan(quick, episodes, what="x", remedy="y")
