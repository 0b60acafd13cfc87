"""The report's tables: per-system results and paired tests, cells formatted for the template.

Each number keeps its full value beside its text, so the browser test can check what the
page shows against the CSVs.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import pandas as pd

from ..stats import BASELINES, find_test
from . import claims as claims_mod

if TYPE_CHECKING:
    from .inputs import Inputs


def number(
    value: Any, column: str, *, digits: int = 4, scale: float = 1.0, suffix: str = ""
) -> dict:
    """A table number: shown with ``digits`` significant digits, full value kept for checks."""
    v = float(value)
    if not math.isfinite(v):
        return {"text": "–", "value": repr(v), "col": column, "digits": digits, "scale": scale}
    text = f"{v * scale:.{digits}g}"
    if text.startswith("-"):
        text = "−" + text[1:]  # a typographic minus (the checks map it back)
    return {"text": text, "value": repr(v), "col": column, "digits": digits, "scale": scale}


def _direction(cell: dict, t, sign: float) -> None:
    """A p-value cell's marks: ``equal`` when the shift is within the practical-equivalence
    floor (then never significant), else ``significant`` and ``better`` (``sign`` = +1: higher
    is better) by the Hodges-Lehmann shift, the one direction statistic."""
    equal = bool(t["equal"]) if "equal" in t else False
    cell["equal"] = equal
    cell["floor"] = float(t["floor"]) if "floor" in t else float("nan")
    cell["significant"] = claims_mod.significant(float(t["p_holm"])) and not equal
    cell["better"] = sign * float(t["hl_shift"]) > 0
    cell["hl"] = float(t["hl_shift"])


def results_tables(
    inputs: Inputs, vfunction: str = "multilinear", summary: pd.DataFrame | None = None
) -> dict[str, list[dict]]:
    """Per system, one row per method: the cells of the report's results table (on the
    representation ``vfunction``; ``summary``/tests default to the multilinear ones)."""
    tables: dict[str, list[dict]] = {}
    tests = inputs.tests if summary is None else inputs.representation_tests
    summary = inputs.summary if summary is None else summary
    for system in inputs.eval_systems:
        rows = []
        sel = summary[summary["system"] == system]
        if sel.empty:
            continue
        best = sel["mean_avg_reward"].max()
        for _, r in sel.iterrows():
            cells: dict[str, Any] = {
                "method": r["method"],
                "best": bool(r["mean_avg_reward"] == best),
                "n": int(r["n"]),
                "mean": number(r["mean_avg_reward"], "mean_avg_reward"),
                "mean_ci": (
                    number(r["mean_ci_low"], "mean_ci_low"),
                    number(r["mean_ci_high"], "mean_ci_high"),
                ),
                "iqm": number(r["iqm_avg_reward"], "iqm_avg_reward"),
                "iqm_ci": (
                    number(r["iqm_ci_low"], "iqm_ci_low"),
                    number(r["iqm_ci_high"], "iqm_ci_high"),
                ),
                "success": number(r["success_rate"], "success_rate", digits=3, scale=100.0),
                "ss_error": number(r["mean_ss_error"], "mean_ss_error", digits=3),
                "chattering": number(r["mean_chattering"], "mean_chattering", digits=3),
                "evals": number(r["evals_per_decision"], "evals_per_decision", digits=6),
                "ms": number(r["ms_per_decision"], "ms_per_decision", digits=3),
            }
            for baseline in BASELINES:
                t = find_test(tests, system, r["method"], baseline, "avg_reward", vfunction)
                if t is None:
                    cells[baseline] = None
                    continue
                cell = number(t["p_holm"], "p_holm", digits=2)
                _direction(cell, t, 1.0)
                cells[baseline] = cell
            rows.append(cells)
        tables[system] = rows
    return tables


def representation_tables(inputs: Inputs) -> list[dict]:
    """Per (system, representation other than multilinear): its results table, and per method
    the test against the same method on multilinear (avg_reward, chattering)."""
    summary, tests = inputs.representation_summary, inputs.representation_tests
    out: list[dict] = []
    if summary is None or summary.empty:
        return out
    for vfunction in dict.fromkeys(summary["vfunction"]):
        tables = results_tables(inputs, vfunction, summary[summary["vfunction"] == vfunction])
        for system, rows in tables.items():
            for r in rows:
                for outcome in ("avg_reward", "chattering"):
                    sel = tests[
                        (tests["system"] == system)
                        & (tests["outcome"] == outcome)
                        & (tests["method"] == r["method"])
                        & (tests["baseline"] == r["method"])
                        & (tests["vfunction"] == vfunction)
                        & (tests["baseline_vfunction"] == "multilinear")
                    ]
                    cell = None
                    if not sel.empty:
                        t = sel.iloc[0]
                        cell = number(t["p_holm"], "p_holm", digits=2)
                        # higher avg_reward is better, lower chattering is
                        _direction(cell, t, 1.0 if outcome == "avg_reward" else -1.0)
                    r[f"vs_multilinear_{outcome}"] = cell
            out.append({"system": system, "vfunction": vfunction, "rows": rows})
    return out


def significance_floors(tests: pd.DataFrame, alpha: float) -> list[dict]:
    """Per system: the smallest Holm-adjusted p its family allows, ``min(1, m * 2 / 2**n)``
    (m comparisons of n pairs, every difference of one sign), flagged when it is >= alpha -
    then no comparison on that system can be significant, whatever the policies do."""
    out = []
    for system, fam in tests[tests["outcome"] == "avg_reward"].groupby("system", sort=False):
        m, n = len(fam), int(fam["n"].max())
        floor = min(1.0, m * 2.0 ** (1 - n))
        out.append({"system": system, "m": m, "n": n, "floor": floor, "blocked": floor >= alpha})
    return out


TEST_TABLE_COLUMNS = [
    ("W", "statistic", 4),
    ("p", "p_value", 2),
    ("p (Holm)", "p_holm", 2),
    ("mean diff", "mean_diff", 3),
    ("CI low", "mean_diff_ci_low", 3),
    ("CI high", "mean_diff_ci_high", 3),
    ("HL shift", "hl_shift", 3),
    ("P(improvement)", "prob_improvement", 3),
    ("floor", "floor", 2),
]


def paired_test_tables(inputs: Inputs) -> dict[str, list[dict]]:
    """Per system, every row of ``tests.csv`` (all outcomes) as report cells."""
    out: dict[str, list[dict]] = {}
    for system in inputs.eval_systems:
        rows = []
        for _, t in inputs.tests[inputs.tests["system"] == system].iterrows():
            rows.append(
                {
                    "outcome": t["outcome"],
                    "method": t["method"],
                    "baseline": t["baseline"],
                    "n": int(t["n"]),
                    "cells": [number(t[col], col, digits=d) for _, col, d in TEST_TABLE_COLUMNS],
                    "equal": bool(t["equal"]),
                    "significant": claims_mod.significant(float(t["p_holm"]))
                    and not bool(t["equal"]),
                }
            )
        out[system] = rows
    return out


def regret_tables(inputs: Inputs, vfunction: str = "multilinear") -> dict[str, dict]:
    """Per system with a reference: the reference's two resolutions (returns, difference,
    cost) and one row per method of its regret (``regret_summary.csv``)."""
    out: dict[str, dict] = {}
    if inputs.regret is None:
        return out
    table = inputs.regret[inputs.regret["vfunction"] == vfunction]
    for system, info in inputs.references.items():
        sel = table[table["system"] == system]
        rows = [
            {
                "method": r["method"],
                "n": int(r["n"]),
                "regret": number(r["mean_regret"], "mean_regret"),
                "ci": (
                    number(r["regret_ci_low"], "regret_ci_low"),
                    number(r["regret_ci_high"], "regret_ci_high"),
                ),
                "relative": number(r["relative_regret"], "relative_regret", digits=3, scale=100.0),
                "closed": number(r["closed_fraction"], "closed_fraction", digits=3, scale=100.0),
                "resolved": bool(r["resolved"]),
                "evals": number(r["evals_per_decision"], "evals_per_decision", digits=6),
            }
            for _, r in sel.iterrows()
        ]
        resolutions = [
            {
                "factor": res["factor"],
                "points": res["action_points"],
                "grid": " × ".join(map(str, res["grid"])),
                "actions": res["actions"],
                "return": number(res["mean_discounted_return"], "mean_discounted_return", digits=7),
                "seconds": number(
                    res["sample_seconds"] + res["viterate_seconds"], "seconds", digits=3
                ),
                "converged": res["converged"],
            }
            for res in info["resolutions"]
        ]
        out[system] = {
            "rows": rows,
            "resolutions": resolutions,
            "difference": number(info["difference"], "difference"),
            "relative": number(
                info["relative_difference"], "relative_difference", digits=3, scale=100.0
            ),  # fmt: skip
            "tolerance": 100 * float(info["tolerance"]),
            "seconds": number(info["seconds"], "seconds", digits=3),
            "rss": number(info["peak_rss_bytes"] / 2**30, "peak_rss_gib", digits=3),
            "abs_tolerance": number(
                float(sel["tolerance"].iloc[0]) if len(sel) else float("nan"), "tolerance"
            ),
        }
    return out


def objective_rows(inputs: Inputs) -> list[dict]:
    """Which objective G each evaluation ran as, and why, from what the evaluate jobs recorded
    in their trajectories (``objective``, ``objective_reason``): one row per system,
    representation and (kind, reason), naming its methods."""
    rows: list[dict] = []
    for system, per_rep in inputs.representation_trajectories.items():
        for vfunction, per_method in per_rep.items():
            groups: dict[tuple[str, str], list[str]] = {}
            for method, arrays in per_method.items():
                if "objective" in arrays:
                    key = (str(arrays["objective"][0]), str(arrays["objective_reason"][0]))
                else:
                    key = ("not recorded", "the evaluation predates this record: rerun it")
                groups.setdefault(key, []).append(method)
            for (kind, why), methods in groups.items():
                rows.append(
                    {"system": system, "vfunction": vfunction, "objective": kind, "why": why,
                     "methods": ", ".join(methods)}
                )  # fmt: skip
    return rows
