"""The report's "Smoothness study" section: which critic closes the gap near the goal.

A config's ``smoothness`` block names studies, each a set of system entries of one model that
differ in grid and critic (:mod:`pdtorch.config.smoothness_study`). A *configuration* is one
(entry, representation): grid x critic x representation. Per configuration and method this
module tabulates, from the run's tables (never written in):

- mean average reward with its bootstrap CI, success rate, steady-state error, chattering
  and model evaluations per decision (``summary.csv``);
- each method's gain error ``||K_hat - K*|| / ||K*||`` with its CI, and V_hat against the LQR
  cost-to-go at the edge of the gain ball (``gain/<representation>.csv``): the raw ratio
  ``v_ratio_r1``, V_hat at the goal ``v_goal``, and the ratio with that value taken off,
  ``v_excess_r1`` (what the derivations see; a B-spline V_hat is offset at the goal);
- the critic's cost: wall seconds of sample, viterate, improve and represent for that
  configuration, and the largest peak RSS among them (the Snakemake benchmark files).

Claims 2 and 3 (:mod:`pdtorch.report.claims`) are re-judged on each configuration alone, and
claim 5 (:mod:`pdtorch.report.local_optimality`) on each smooth one against the multilinear
V_hat of the same entry. The *targets* of a chebyshev variant (a method running
``chebyshev``): 100 % success, steady-state error below the reference configuration's
discrete one, chattering below the reference's fine_grid, and gain error at most
:data:`GAIN_TARGET`. The reference is the study's first entry on multilinear (the paper's
grid and critic). The best configuration is the one whose chebyshev variant meets the most
targets (ties: the lowest gain error).
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from .. import config as cfg
from .. import plan
from ..config import critic_label, smoothness_studies
from ..representations import DEFAULT
from . import claims as claims_mod
from . import local_optimality as lqr_report
from .inputs import every_representation

GAIN_TARGET = 0.30  # the gain error a chebyshev variant must reach on the best configuration
TARGET_METHODS = ("chebyshev",)  # registered methods whose rows carry the targets
CLAIMS = (2, 3)  # re-judged per configuration from the paired tests (claim 5 from the gains)
CRITIC_RULES = ("sample", "viterate", "improve")  # per entry; represent per representation
# V_hat / LQR cost-to-go on the gain ball's edge (pdtorch.gain.RADII): raw, and with V_hat's
# value at the goal taken off (NaN in gain tables written before that column)
EDGE = {"v_ratio_edge": "v_ratio_r1", "v_excess_edge": "v_excess_r1", "v_goal": "v_goal"}


def critic_cost(benchmarks: pd.DataFrame, entry: str, representation: str) -> dict[str, float]:
    """Wall seconds of the jobs that made the critic of (entry, representation), summed, and
    the largest peak RSS among them (MB); NaN where no benchmark file was found."""
    jobs = benchmarks[
        (benchmarks["rule"].isin(CRITIC_RULES) & (benchmarks["job"] == entry))
        | ((benchmarks["rule"] == "represent") & (benchmarks["job"] == f"{entry}/{representation}"))
    ]
    if jobs.empty:
        return {"critic_seconds": math.nan, "critic_rss_mb": math.nan}
    return {
        "critic_seconds": float(jobs["seconds"].sum()),
        "critic_rss_mb": float(jobs["max_rss_mb"].max()),
    }


def _gain_rows(gains: pd.DataFrame | None, entry: str, representation: str) -> pd.DataFrame:
    if gains is None:
        return pd.DataFrame()
    return gains[(gains["system"] == entry) & (gains["vfunction"] == representation)]


def study_table(inputs, summary: pd.DataFrame, entries: dict[str, str]) -> pd.DataFrame:
    """One row per configuration (entry, representation) and method of the study
    (``summary``: every representation's rows)."""
    config = inputs.config
    rows = []
    for entry, grid in entries.items():
        for rep in plan.representations(config, entry):
            gain = _gain_rows(inputs.gains, entry, rep).set_index("method")
            edge = {
                key: float(gain[col].iloc[0]) if col in gain and not gain.empty else math.nan
                for key, col in EDGE.items()
            }
            cost = critic_cost(inputs.benchmarks, entry, rep)
            here = summary[(summary["system"] == entry) & (summary["vfunction"] == rep)]
            for _, s in here.iterrows():
                method = s["method"]
                g = gain.loc[method] if method in gain.index else None
                rows.append(
                    {
                        "entry": entry,
                        "grid": grid,
                        "critic": critic_label(config, entry),
                        "representation": rep,
                        "method": method,
                        "avg_reward": float(s["mean_avg_reward"]),
                        "avg_reward_ci_low": float(s["mean_ci_low"]),
                        "avg_reward_ci_high": float(s["mean_ci_high"]),
                        "success_rate": float(s["success_rate"]),
                        "ss_error": float(s["mean_ss_error"]),
                        "chattering": float(s["mean_chattering"]),
                        "evals_per_decision": float(s["evals_per_decision"]),
                        "gain_error": math.nan if g is None else float(g["gain_error"]),
                        "gain_ci_low": math.nan if g is None else float(g["gain_error_ci_low"]),
                        "gain_ci_high": math.nan if g is None else float(g["gain_error_ci_high"]),
                        **edge,
                        **cost,
                    }
                )
    return pd.DataFrame(rows)


def configuration_claims(
    inputs, tables: dict[str, pd.DataFrame], entries: dict[str, str], *, margin: float,
    confidence: float,
):  # fmt: skip
    """Per configuration: the verdicts of claims 2 and 3 on it alone, and of claim 5 on a
    smooth representation against the same entry's multilinear V_hat (None: not judged).
    ``tables``: every representation's summary, tests and episodes."""
    summary, tests, episodes = (tables[n] for n in ("summary", "tests", "episodes"))
    out = []
    for entry in entries:
        for rep in plan.representations(inputs.config, entry):
            found = claims_mod.check_claims(
                summary, tests, episodes, [entry], margin=margin, confidence=confidence,
                vfunction=rep,
            )  # fmt: skip
            verdicts = {c.number: c.verdict for c in found if c.number in CLAIMS}
            verdicts[lqr_report.NUMBER] = None
            if rep != DEFAULT and inputs.gains is not None:
                pair = inputs.gains[
                    (inputs.gains["system"] == entry)
                    & inputs.gains["vfunction"].isin([DEFAULT, rep])
                ]
                if not pair.empty:
                    verdicts[lqr_report.NUMBER] = lqr_report.lqr_claim(pair, [entry], {}).verdict
            out.append({"entry": entry, "representation": rep, "verdicts": verdicts})
    return out


def targets(config: dict[str, Any], table: pd.DataFrame, reference: str) -> dict[str, Any]:
    """The targets from the reference configuration, each chebyshev variant's row against
    them, and the best configuration (most targets met; ties: lowest gain error)."""
    ref = table[(table["entry"] == reference) & (table["representation"] == DEFAULT)]
    ref = ref.set_index("method")
    bounds = {
        "ss_error": float(ref.loc["discrete", "ss_error"]) if "discrete" in ref.index else None,
        "chattering": (
            float(ref.loc["fine_grid", "chattering"]) if "fine_grid" in ref.index else None
        ),
        "gain_error": GAIN_TARGET,
    }
    variants = [
        m for m in dict.fromkeys(table["method"]) if cfg.method_spec(config, m)[0] in TARGET_METHODS
    ]
    rows = []
    for _, r in table[table["method"].isin(variants)].iterrows():
        met = {
            "success": r["success_rate"] >= 1.0,
            "ss_error": bounds["ss_error"] is not None and r["ss_error"] < bounds["ss_error"],
            "chattering": (
                bounds["chattering"] is not None and r["chattering"] < bounds["chattering"]
            ),
            "gain_error": bool(r["gain_error"] <= GAIN_TARGET),  # NaN (not fitted): missed
        }
        rows.append({**r.to_dict(), "met": met, "count": sum(met.values())})
    best = None
    if rows:
        best = max(
            rows,
            key=lambda x: (
                x["count"],
                -x["gain_error"] if math.isfinite(x["gain_error"]) else -math.inf,
            ),
        )
    return {"reference": reference, "bounds": bounds, "rows": rows, "best": best}


def section(inputs, *, margin: float, confidence: float) -> list[dict] | None:
    """The section's content per study, or None without a ``smoothness`` block.

    ``inputs``: :class:`pdtorch.report.inputs.Inputs` (every representation's rows).
    """
    found = smoothness_studies(inputs.config)
    if not found:
        return None
    tables = {n: every_representation(inputs, n) for n in ("summary", "tests", "episodes")}
    out = []
    for study, entries in found.items():
        table = study_table(inputs, tables["summary"], entries)
        out.append(
            {
                "study": study,
                "model": cfg.model_name(inputs.config, next(iter(entries))),
                "entries": [
                    {"entry": e, "grid": g, "critic": critic_label(inputs.config, e)}
                    for e, g in entries.items()
                ],
                "rows": table.to_dict("records"),
                "claims": configuration_claims(
                    inputs, tables, entries, margin=margin, confidence=confidence
                ),
                "targets": targets(inputs.config, table, next(iter(entries))),
            }
        )
    return out
