"""Reading the table of paired tests (``tests.csv``) that :mod:`pdtorch.stats` writes.

A pair of methods is tested once (``fine_grid`` vs ``discrete`` is one row), so a lookup in
the other direction comes back mirrored. :mod:`pdtorch.stats` re-exports :func:`find_test`.
"""

from __future__ import annotations

import pandas as pd

from .representations import DEFAULT


def find_test(
    tests: pd.DataFrame,
    system: str,
    method: str,
    baseline: str,
    outcome: str = "avg_reward",
    vfunction: str = DEFAULT,
) -> dict | None:
    """The test of ``method`` against ``baseline`` on representation ``vfunction``, read in that
    direction: a row stored as (baseline, method) comes back mirrored (differences negated,
    P(improvement) = 1 - P)."""
    sel = tests[(tests["system"] == system) & (tests["outcome"] == outcome)]
    if "vfunction" in sel:
        sel = sel[(sel["vfunction"] == vfunction) & (sel["baseline_vfunction"] == vfunction)]
    row = sel[(sel["method"] == method) & (sel["baseline"] == baseline)]
    if not row.empty:
        return {**row.iloc[0].to_dict(), "mirrored": False}
    row = sel[(sel["method"] == baseline) & (sel["baseline"] == method)]
    if row.empty:
        return None
    r = row.iloc[0].to_dict()
    r.update(
        method=method,
        baseline=baseline,
        mean_diff=-r["mean_diff"],
        mean_diff_ci_low=-r["mean_diff_ci_high"],
        mean_diff_ci_high=-r["mean_diff_ci_low"],
        hl_shift=-r["hl_shift"],
        prob_improvement=1.0 - r["prob_improvement"],
        mirrored=True,
    )
    return r
