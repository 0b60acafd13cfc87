"""benchmarks/summary_shift.py: shifts of summary means in CI half-widths, verdicts compared."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "summary_shift.py"


@pytest.fixture(scope="module")
def summary_shift():
    spec = importlib.util.spec_from_file_location("summary_shift", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_summary(directory: Path, means: list[float]) -> Path:
    """Two rows, CI half-width 0.5 around each mean; IQM = mean."""
    directory.mkdir()
    rows = []
    for method, mean in zip(["discrete", "chebyshev"], means, strict=True):
        rows.append(
            {
                "system": "pendulum",
                "method": method,
                "vfunction": "multilinear",
                "mean_avg_reward": mean,
                "mean_ci_low": mean - 0.5,
                "mean_ci_high": mean + 0.5,
                "iqm_avg_reward": mean,
                "iqm_ci_low": mean - 0.5,
                "iqm_ci_high": mean + 0.5,
            }
        )
    pd.DataFrame(rows).to_csv(directory / "summary.csv", index=False)
    return directory


def test_shift_is_in_half_widths_of_the_reference(summary_shift, tmp_path):
    ref = write_summary(tmp_path / "ref", [-1.0, -2.0])
    new = write_summary(tmp_path / "new", [-1.025, -1.9])  # 0.05 and 0.2 half-widths
    table = summary_shift.shifts(new, ref).set_index("method")
    assert table.loc["discrete", "mean_avg_reward_shift"] == pytest.approx(0.05)
    assert table.loc["chebyshev", "mean_avg_reward_shift"] == pytest.approx(0.2)
    assert summary_shift.main([str(new), str(ref)]) == 1  # one row above 0.1
    assert summary_shift.main([str(new), str(ref), "--limit", "0.25"]) == 0


def test_verdicts_are_compared_in_order(summary_shift, tmp_path, capsys):
    ref = write_summary(tmp_path / "ref", [-1.0, -2.0])
    a, b = tmp_path / "a.html", tmp_path / "b.html"
    a.write_text(
        '<span class="verdict">reproduced</span><span class="verdict">not reproduced</span>'
    )
    b.write_text('<span class="verdict">reproduced</span><span class="verdict">reproduced</span>')
    assert summary_shift.verdicts(a) == ["reproduced", "not reproduced"]
    assert summary_shift.main([str(ref), str(ref), "--reports", str(a), str(a)]) == 0
    assert summary_shift.main([str(ref), str(ref), "--reports", str(a), str(b)]) == 1
    assert "#1: 'not reproduced' vs 'reproduced'" in capsys.readouterr().out


def test_a_row_in_one_summary_only_is_an_error(summary_shift, tmp_path):
    ref = write_summary(tmp_path / "ref", [-1.0, -2.0])
    new = tmp_path / "new"
    new.mkdir()
    pd.read_csv(ref / "summary.csv").iloc[:1].to_csv(new / "summary.csv", index=False)
    with pytest.raises(SystemExit, match="rows in one summary only"):
        summary_shift.shifts(new, ref)
