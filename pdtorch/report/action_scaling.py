"""The report's "Scaling with action dimension" section: every method's cost and results as m grows.

A config's ``action_scaling`` block names studies, each a list of system entries of one model
with growing action dimension m (checked by :func:`pdtorch.config.check_action_studies`).
Per study this module tabulates, per method on the multilinear V̂ and per m: model evaluations
and wall time per decision, mean average reward, steady-state error and chattering with
bootstrap CIs (over the same seeded initial states), and the claims read on each level alone.
Computed from those tables, never written in:

- the growth of evaluations and time per added action dimension, per method: the ratio
  ``exp(slope)`` of a least-squares line through ``log(value)`` against m, and the exponent
  ``k`` of a power law ``value ~ m^k`` (a line through ``log(value)`` against ``log(m)``);
- the answer at the largest m: does some Chebyshev variant (a method running ``chebyshev`` or
  ``chebyshev_separable``) reach fine_grid's mean average reward by claim 4's test (the
  paired TOST against ``equivalence_margin`` x |fine_grid's mean|) with at most 1/10 of
  fine_grid's evaluations per decision? fine_grid there is the reference, at the resolution
  the config sets for that level.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .. import config as cfg
from ..config import action_studies
from ..estimators import bootstrap_ci, tost_paired
from . import claims as claims_mod
from . import plots as report_figures

CHEBYSHEV_METHODS = ("chebyshev", "chebyshev_separable")  # registered methods of the variants
COST = (
    ("evals_per_decision", "model evaluations per decision"),
    ("ms_per_decision", "ms per decision"),
)
RESULTS = (
    ("avg_reward", "mean average reward"),
    ("ss_error", "steady-state error"),
    ("chattering", "chattering"),
)


def level_dims(config: dict[str, Any], levels: list[str]) -> dict[str, int]:
    """The action dimension m of each level."""
    return {e: cfg.build_system(config, e).action_dim for e in levels}


def metric_table(
    summary: pd.DataFrame,
    episodes: pd.DataFrame,
    levels: list[str],
    dims: dict[str, int],
    *,
    seed: int,
    confidence: float,
    resamples: int,
) -> pd.DataFrame:
    """One row per (level, method) on the multilinear V̂: m, cost, and every result with its
    bootstrap CI of the mean (avg reward's from summary.csv, the others from the episodes)."""
    rows = []
    for _, r in summary[summary["system"].isin(levels)].iterrows():
        eps = episodes[(episodes["system"] == r["system"]) & (episodes["method"] == r["method"])]
        row = {
            "level": r["system"],
            "m": dims[r["system"]],
            "method": r["method"],
            "n": int(r["n"]),
            "evals_per_decision": float(r["evals_per_decision"]),
            "ms_per_decision": float(r["ms_per_decision"]),
            "success_rate": float(r["success_rate"]),
            "avg_reward": float(r["mean_avg_reward"]),
            "avg_reward_ci_low": float(r["mean_ci_low"]),
            "avg_reward_ci_high": float(r["mean_ci_high"]),
        }
        for column in ("ss_error", "chattering"):
            x = eps[column].to_numpy(float)
            row[column] = float(np.mean(x))
            row[f"{column}_ci_low"], row[f"{column}_ci_high"] = bootstrap_ci(
                x, np.mean, seed, confidence=confidence, n_resamples=resamples
            )
        rows.append(row)
    table = pd.DataFrame(rows)
    return table.sort_values(["m", "method"], kind="stable").reset_index(drop=True)


def growth(table: pd.DataFrame, column: str) -> dict[str, dict[str, float]]:
    """Per method: ``ratio`` per added action dimension (``exp`` of the slope of log(value)
    against m) and the power-law ``exponent`` (slope of log(value) against log(m)), by least
    squares over the levels where the value is positive; nan with fewer than two."""
    out = {}
    for method, g in table.groupby("method", sort=False):
        g = g[g[column] > 0]
        if g["m"].nunique() < 2:
            out[method] = {"ratio": math.nan, "exponent": math.nan}
            continue
        m, y = g["m"].to_numpy(float), np.log(g[column].to_numpy(float))
        out[method] = {
            "ratio": float(math.exp(np.polyfit(m, y, 1)[0])),
            "exponent": float(np.polyfit(np.log(m), y, 1)[0]),
        }
    return out


def chebyshev_variants(config: dict[str, Any], methods: list[str]) -> list[str]:
    """The config's methods that run a Chebyshev method (``chebyshev_refined`` included)."""
    return [m for m in methods if cfg.method_spec(config, m)[0] in CHEBYSHEV_METHODS]


def answer_at(
    config: dict[str, Any],
    table: pd.DataFrame,
    episodes: pd.DataFrame,
    level: str,
    *,
    margin: float,
) -> dict[str, Any]:
    """At one level: every Chebyshev variant against fine_grid by claim 4's test and budget."""
    rows_here = table[table["level"] == level].set_index("method")
    if "fine_grid" not in rows_here.index:
        return {"reference": None, "variants": [], "reached": []}
    fg = rows_here.loc["fine_grid"]
    fine = cfg.build_method(config, "fine_grid", level)
    delta = margin * abs(float(fg["avg_reward"]))
    variants = []
    for method in chebyshev_variants(config, list(rows_here.index)):
        x, y = claims_mod.paired_values(episodes, level, method, "fine_grid", "avg_reward")
        p_tost = tost_paired(x - y, delta)[2] if delta > 0 and len(x) else math.nan
        ratio = float(rows_here.loc[method, "evals_per_decision"]) / float(fg["evals_per_decision"])
        equivalent = claims_mod.significant(p_tost)
        variants.append(
            {
                "method": method,
                "avg_reward": float(rows_here.loc[method, "avg_reward"]),
                "mean_diff": float(np.mean(x - y)) if len(x) else math.nan,
                "p_tost": p_tost,
                "equivalent": equivalent,
                "evals": float(rows_here.loc[method, "evals_per_decision"]),
                "evals_ratio": ratio,
                "reaches": bool(equivalent and ratio * claims_mod.FEWER_FACTOR <= 1.0),
            }
        )
    return {
        "reference": {
            "points": getattr(fine, "points", None),
            "evals": float(fg["evals_per_decision"]),
            "avg_reward": float(fg["avg_reward"]),
            "ci_low": float(fg["avg_reward_ci_low"]),
            "ci_high": float(fg["avg_reward_ci_high"]),
            "margin": delta,
            "key": _params_key(config, level, "fine_grid"),
        },
        "variants": variants,
        "reached": [v["method"] for v in variants if v["reaches"]],
    }


def _params_key(config: dict[str, Any], system: str, method: str) -> str:
    from ..config.method_budget import params_key

    return params_key(config, system, method)


def overridden(config: dict[str, Any], levels: list[str]) -> list[dict[str, Any]]:
    """The per-level method parameters that differ from the methods block (what the report
    states beside the evaluations)."""
    from ..config.method_budget import overrides

    return [
        {"level": e, "method": m, "params": p}
        for e in levels
        for m, p in overrides(config, e).items()
    ]


def regret_rows(
    regret: pd.DataFrame | None,
    episodes: pd.DataFrame,
    levels: list[str],
    dims: dict[str, int],
    *,
    seed: int,
    confidence: float,
    resamples: int,
) -> list[dict[str, Any]]:
    """Per level and method: the mean regret with its CI and the share of discrete's regret
    closed. Against the reference optimum where the level has one (``regret_summary.csv``,
    2-D actions at most); else against the best method's mean discounted return on that
    level (``yardstick`` says which), per initial state ``J_best - J_method`` with the best
    method chosen by its mean."""
    rows = []
    for level in levels:
        eps = episodes[episodes["system"] == level]
        own = None
        if regret is not None:  # the multilinear V-hat's rows, as the section's
            own = regret[(regret["system"] == level) & (regret["vfunction"] == "multilinear")]
        if own is not None and not own.empty:
            for _, r in own.iterrows():
                rows.append(
                    {"level": level, "m": dims[level], "method": r["method"],
                     "yardstick": "reference optimum", "regret": float(r["mean_regret"]),
                     "ci_low": float(r["regret_ci_low"]), "ci_high": float(r["regret_ci_high"]),
                     "relative": float(r["relative_regret"]),
                     "closed": float(r["closed_fraction"]),
                     "evals": float(r["evals_per_decision"]), "resolved": bool(r["resolved"])}
                )  # fmt: skip
            continue
        returns = eps.pivot(index="initial_state", columns="method", values="discounted_return")
        if returns.empty:
            continue
        best = returns.mean().idxmax()
        gaps = {m: (returns[best] - returns[m]).to_numpy(float) for m in returns.columns}
        base = float(np.mean(gaps["discrete"])) if "discrete" in gaps else math.nan
        j_best = abs(float(returns[best].mean()))
        evals = eps.groupby("method")["evals_per_decision"].mean()
        for method in dict.fromkeys(eps["method"]):
            x = gaps[method]
            lo, hi = bootstrap_ci(x, np.mean, seed, confidence=confidence, n_resamples=resamples)
            mean = float(np.mean(x))
            rows.append(
                {"level": level, "m": dims[level], "method": method,
                 "yardstick": f"best method ({best})", "regret": mean, "ci_low": lo,
                 "ci_high": hi, "relative": mean / j_best if j_best else math.nan,
                 "closed": 1.0 - mean / base if base > 0 else math.nan,
                 "evals": float(evals[method]), "resolved": None}
            )  # fmt: skip
    return rows


def closes_most(rows: list[dict[str, Any]], config: dict[str, Any], level: str) -> dict:
    """At ``level``: the Chebyshev variants that close most (over half) of discrete's regret
    with at most 1/10 of fine_grid's evaluations per decision."""
    at = {r["method"]: r for r in rows if r["level"] == level}
    fine = at.get("fine_grid")
    variants = []
    for method in chebyshev_variants(config, list(at)):
        r = at[method]
        ratio = r["evals"] / fine["evals"] if fine else math.nan
        cheap = bool(fine and ratio * claims_mod.FEWER_FACTOR <= 1.0)
        most = bool(math.isfinite(r["closed"]) and r["closed"] > 0.5)
        variants.append({**r, "evals_ratio": ratio, "closes": bool(cheap and most)})
    yardstick = next(iter(at.values()))["yardstick"] if at else ""
    discrete = at.get("discrete")
    return {
        "level": level,
        "yardstick": yardstick,
        "discrete_regret": discrete["regret"] if discrete else math.nan,
        "variants": variants,
        "closes": [v["method"] for v in variants if v["closes"]],
    }


def _lines(ax, table: pd.DataFrame, column: str, colors, order, ci: bool) -> None:
    for method in order:
        g = table[table["method"] == method].sort_values("m")
        if g.empty:
            continue
        if ci:
            err = np.vstack(
                [g[column] - g[f"{column}_ci_low"], g[f"{column}_ci_high"] - g[column]]
            ).clip(min=0)
            ax.errorbar(
                g["m"], g[column], yerr=err, marker="o", capsize=3, color=colors[method],
                label=method,
            )  # fmt: skip
        else:
            ax.plot(g["m"], g[column], marker="o", color=colors[method], label=method)
    ax.set_xticks(sorted(table["m"].unique()))
    ax.set_xlabel("action dimension m")


def _figure(
    table: pd.DataFrame, study: str, methods: list[str], panels, *, width: float, log: bool
) -> plt.Figure:
    """One panel per ``(column, label)`` of ``panels`` against m, a line per method (CIs on
    linear panels, none on log ones)."""
    found = list(dict.fromkeys(table["method"]))
    colors = report_figures.palette([*methods, *(m for m in found if m not in methods)])
    order = [m for m in colors if m in found]
    fig, axes = plt.subplots(1, len(panels), figsize=(width * len(panels), 3.8))
    for ax, (column, label) in zip(axes, panels, strict=True):
        _lines(ax, table, column, colors, order, ci=not log)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.set_title(f"{study}: {label}", fontsize=10)
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1), fontsize=8)
    fig.tight_layout()
    return fig


def cost_figure(table: pd.DataFrame, study: str, methods: list[str]) -> plt.Figure:
    """Evaluations and ms per decision against m (log scale), one line per method."""
    return _figure(table, study, methods, COST, width=5.2, log=True)


def results_figure(table: pd.DataFrame, study: str, methods: list[str]) -> plt.Figure:
    """Mean average reward, ss error and chattering against m with bootstrap CIs."""
    return _figure(table, study, methods, RESULTS, width=4.4, log=False)


def section(
    inputs, embed: Callable[[plt.Figure, str, str], Any], *, margin: float, confidence: float
) -> list[dict] | None:
    """The section's content per study, or None without an ``action_scaling`` block.

    ``inputs``: :class:`pdtorch.report.inputs.Inputs` (multilinear rows); ``embed(fig, name,
    caption)`` turns a figure into the report's embedded figure.
    """
    config = inputs.config
    found = action_studies(config)
    if not found:
        return None
    # the bootstrap settings of both the metric and the regret tables
    resampling = {
        "seed": int(config["seed"]),
        "confidence": confidence,
        "resamples": int(config["stats"]["resamples"]),
    }
    out = []
    for study, levels in found.items():
        dims = level_dims(config, levels)
        table = metric_table(inputs.summary, inputs.episodes, levels, dims, **resampling)
        per_level = []
        for e in levels:
            found_claims = claims_mod.check_claims(
                inputs.summary, inputs.tests, inputs.episodes, [e], margin=margin,
                confidence=confidence, regret=inputs.regret,
            )  # fmt: skip
            per_level.append(
                {"level": e, "m": dims[e], "verdicts": {c.number: c.verdict for c in found_claims}}
            )
        methods = list(config.get("methods") or {})
        top = levels[-1]
        regrets = regret_rows(inputs.regret, inputs.episodes, levels, dims, **resampling)
        out.append(
            {
                "study": study,
                "model": cfg.model_name(config, levels[0]),
                "levels": [{"level": e, "m": dims[e]} for e in levels],
                "top": {"level": top, "m": dims[top]},
                "rows": table.to_dict("records"),
                "claims": per_level,
                "claim_numbers": sorted({n for r in per_level for n in r["verdicts"]}),
                "growth": {
                    "evals": growth(table, "evals_per_decision"),
                    "ms": growth(table, "ms_per_decision"),
                },
                "answer": answer_at(config, table, inputs.episodes, top, margin=margin),
                "regret": regrets,
                "closes": closes_most(regrets, config, top),
                "overridden": overridden(config, levels),
                "cost_figure": embed(
                    cost_figure(table, study, methods),
                    f"action_scaling_cost_{study}",
                    f"{study}: model evaluations of G and wall time per decision against the "
                    "action dimension m (log scale), per method (multilinear V̂; time on the "
                    "run's machine).",
                ),
                "results_figure": embed(
                    results_figure(table, study, methods),
                    f"action_scaling_results_{study}",
                    f"{study}: mean average reward, steady-state error and chattering against m "
                    f"per method, with {confidence * 100:g} % bootstrap CIs of the mean over the "
                    "same seeded initial states.",
                ),
            }
        )
    return out
