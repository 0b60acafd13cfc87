"""The report's convergence section: how the results move as the V-function's grid refines.

A config's ``resolution`` block names studies, each a list of system entries (grid levels of
one model, coarse to fine; checked by :func:`pdtorch.config.check_studies`). Per study this
module tabulates every metric against the number of cores, per method and V-function
representation, with the V-iteration cost of each level (Snakemake's benchmark files: wall
time and peak RSS of ``sample`` and ``viterate``) and the claim verdicts read on each level
alone (:func:`pdtorch.report.claims.check_claims` on that level's rows). The answer to "does
the continuous methods' steady-state-error gap to ``discrete`` shrink with resolution, and do
the claims change verdict between levels?" is computed from those tables, never written in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns

from .. import config as cfg
from . import claims as claims_mod
from . import plots
from .inputs import every_representation

# summary.csv column, label; for the figure and the table
METRICS = (
    ("mean_avg_reward", "mean average reward"),
    ("mean_ss_error", "steady-state error"),
    ("mean_chattering", "chattering"),
    ("success_rate", "success rate"),
)
CONTINUOUS = claims_mod.PAPER_METHODS  # the methods whose gap to discrete is the question


def level_cores(config: dict[str, Any], levels: list[str]) -> dict[str, int]:
    """The number of cores of each level's grid."""
    return {e: cfg.build_partition(config, e).num_cores for e in levels}


def metric_table(summary: pd.DataFrame, levels: list[str], cores: dict[str, int]) -> pd.DataFrame:
    """One row per (level, representation, method): cores and the metrics of summary.csv."""
    rows = summary[summary["system"].isin(levels)].copy()
    rows["cores"] = rows["system"].map(cores)
    rows["level"] = rows["system"]
    keep = ["level", "cores", "vfunction", "method", "mean_ci_low", "mean_ci_high"]
    keep += [m for m, _ in METRICS]
    return rows[keep].sort_values(["vfunction", "method", "cores"], kind="stable")


def cost_table(
    benchmarks: pd.DataFrame,
    viteration: dict[str, dict],
    levels: list[str],
    cores: dict[str, int],
) -> list[dict]:
    """Per level: sampling and V-iteration wall time and peak RSS, backups and sweeps."""
    out = []
    for e in levels:

        def bench(rule: str, column: str, e=e) -> float:
            sel = benchmarks[(benchmarks["rule"] == rule) & (benchmarks["job"] == e)]
            return float(sel[column].iloc[-1]) if len(sel) else float("nan")

        info = viteration.get(e, {})
        out.append(
            {
                "level": e,
                "cores": cores[e],
                "sample_s": bench("sample", "seconds"),
                "sample_rss_gib": bench("sample", "max_rss_mb") / 1024,
                "viterate_s": bench("viterate", "seconds"),
                "viterate_rss_gib": bench("viterate", "max_rss_mb") / 1024,
                "algorithm": info.get("algorithm", "–"),
                "backups": info.get("iterations", float("nan")),
                "evaluation_sweeps": info.get("evaluation_sweeps", float("nan")),
            }
        )
    return out


def claims_per_level(
    summary: pd.DataFrame,
    tests: pd.DataFrame,
    episodes: pd.DataFrame,
    levels: list[str],
    *,
    margin: float,
    confidence: float,
) -> list[dict]:
    """Per level: the verdict of every claim read on that level's rows alone."""
    out = []
    for e in levels:
        found = claims_mod.check_claims(
            summary, tests, episodes, [e], margin=margin, confidence=confidence
        )
        out.append({"level": e, "verdicts": {c.number: c.verdict for c in found}})
    return out


def ss_gaps(table: pd.DataFrame, levels: list[str]) -> dict[str, list[float]]:
    """Per continuous paper method: its mean ss error minus discrete's at each level
    (multilinear V-function; nan where either was not run)."""
    ml = table[table["vfunction"] == "multilinear"].set_index(["level", "method"])
    gaps: dict[str, list[float]] = {}
    for m in CONTINUOUS:
        row = []
        for e in levels:
            try:
                row.append(
                    float(
                        ml.loc[(e, m), "mean_ss_error"] - ml.loc[(e, "discrete"), "mean_ss_error"]
                    )
                )
            except KeyError:
                row.append(float("nan"))
        gaps[m] = row
    return gaps


def _trend(values: list[float]) -> str:
    """How |gap| moves from the coarsest to the finest level, in words."""
    finite = [abs(v) for v in values if math.isfinite(v)]
    if len(finite) < 2:
        return "cannot be told (fewer than two levels with both methods)"
    first, last = finite[0], finite[-1]
    monotone = all(b <= a for a, b in zip(finite, finite[1:], strict=False)) or all(
        b >= a for a, b in zip(finite, finite[1:], strict=False)
    )
    how = "monotonically" if monotone else "not monotonically"
    if last < first:
        return (
            f"shrinks ({how}) by {100 * (1 - last / first):.0f} % of |gap|" if first else "shrinks"
        )
    if last > first:
        return f"grows ({how}) by {100 * (last / first - 1):.0f} % of |gap|" if first else "grows"
    return "does not change"


def answer(
    gaps: dict[str, list[float]], levels: list[str], cores: dict[str, int], per_level: list[dict]
) -> dict[str, Any]:
    """The study's answer in sentences: the ss-error gap's trend per method, and every claim
    whose verdict differs between levels."""
    gap_lines = []
    for m, values in gaps.items():
        steps = " → ".join(
            f"{v:+.4g} ({cores[e]:,} cores)" for v, e in zip(values, levels, strict=True)
        )
        gap_lines.append(f"{m} − discrete: {steps}; |gap| {_trend(values)}")
    changes = []
    numbers = sorted({n for r in per_level for n in r["verdicts"]})
    for n in numbers:
        verdicts = [r["verdicts"].get(n, "–") for r in per_level]
        if len(set(verdicts)) > 1:
            changes.append(
                f"claim {n}: "
                + ", ".join(
                    f"{v} at {r['level']}" for v, r in zip(verdicts, per_level, strict=True)
                )
            )
    return {"gaps": gap_lines, "changes": changes}


def figure(table: pd.DataFrame, study: str, methods: list[str]) -> plt.Figure:
    """Each metric against cores (log scale): a colour per method (the report's colours for
    ``methods``, the config's order), a line style per representation; mean average reward
    with its bootstrap CI as error bars."""
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 3.6))
    found = list(dict.fromkeys(table["method"]))
    colors = plots.palette([*methods, *(m for m in found if m not in methods)])
    order = [m for m in colors if m in found]
    for ax, (column, label) in zip(axes, METRICS, strict=True):
        sns.lineplot(
            data=table,
            x="cores",
            y=column,
            hue="method",
            style="vfunction",
            markers=True,
            palette=colors,
            hue_order=order,
            ax=ax,
            legend=ax is axes[-1],
        )
        if column == "mean_avg_reward":
            for (_, method), g in table.groupby(["vfunction", "method"], sort=False):
                err = np.vstack([g[column] - g["mean_ci_low"], g["mean_ci_high"] - g[column]]).clip(
                    min=0
                )
                ax.errorbar(g["cores"], g[column], yerr=err, fmt="none", ecolor=colors[method])
        ax.set_xscale("log")
        ax.set_xlabel("cores")
        ax.set_ylabel(label)
        ax.set_title(f"{study}: {label}", fontsize=10)
    if axes[-1].get_legend() is not None:
        sns.move_legend(axes[-1], "upper left", bbox_to_anchor=(1.02, 1), fontsize=8)
    fig.tight_layout()
    return fig


def section(
    inputs, embed: Callable[[plt.Figure, str, str], Any], *, margin: float, confidence: float
) -> list[dict] | None:
    """The convergence section's content per study, or None without a ``resolution`` block.

    ``inputs``: :class:`pdtorch.report.inputs.Inputs`; ``embed(fig, name, caption)`` turns
    a figure into the report's embedded figure.
    """
    config = inputs.config
    found = cfg.studies(config)
    if not found:
        return None
    summary = every_representation(inputs, "summary")
    out = []
    for study, levels in found.items():
        cores = level_cores(config, levels)
        table = metric_table(summary, levels, cores)
        per_level = claims_per_level(
            inputs.summary,
            inputs.tests,
            inputs.episodes,
            levels,
            margin=margin,
            confidence=confidence,
        )
        gaps = ss_gaps(table, levels)
        fig = figure(table, study, list(config.get("methods") or {}))
        out.append(
            {
                "study": study,
                "model": cfg.model_name(config, levels[0]),
                "levels": [{"level": e, "cores": cores[e]} for e in levels],
                "rows": table.to_dict("records"),
                "cost": cost_table(inputs.benchmarks, inputs.viteration, levels, cores),
                "claims": per_level,
                "claim_numbers": sorted({n for r in per_level for n in r["verdicts"]}),
                "gaps": {m: dict(zip(levels, v, strict=True)) for m, v in gaps.items()},
                "answer": answer(gaps, levels, cores, per_level),
                "figure": embed(
                    fig,
                    f"convergence_{study}",
                    f"{study}: every metric against the number of cores (log scale) per method "
                    "(colour) and V-function representation (line style); mean average reward "
                    "with its bootstrap CI.",
                ),
            }
        )
    return out
