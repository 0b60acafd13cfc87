"""Regret against the reference optimum: how far from the best controller each method is.

Per episode of a system with a reference (:mod:`pdtorch.reference`), from the same initial
state over the same horizon: ``regret = J_ref(x0) - J_method(x0)``, ``J`` the discounted
return (the episode tables' ``discounted_return``). The episode, summary and test tables of
the stats stage are left as they are; the regret has its own two tables:

- ``regret.csv``: one row per episode (system, vfunction, method, initial_state), the
  method's and the reference's returns and the regret;
- ``regret_summary.csv``: per system x vfunction x method, the mean regret with its bootstrap
  CI (:func:`pdtorch.stats.bootstrap_ci`, seeded like every other CI), the mean relative to
  ``|mean J_ref|``, the fraction of the ``discrete`` policy's mean regret (same system and
  vfunction) that the method closes, ``1 - regret / regret_discrete``, and the reference's
  certified tolerance in the same units (``tolerance * |mean J_ref|``): a mean regret within
  it cannot be told from zero, ``resolved`` is false.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd

from .estimators import bootstrap_ci
from .evaluation import TABLE_COLUMNS
from .reference import TABLE_COLUMNS as REFERENCE_COLUMNS

log = logging.getLogger("pdtorch.regret")

EPISODE_COLUMNS = [
    "system",
    "vfunction",
    "method",
    "initial_state",
    "discounted_return",
    "reference_return",
    "regret",
]
SUMMARY_COLUMNS = [
    "system",
    "vfunction",
    "method",
    "n",
    "mean_regret",
    "regret_ci_low",
    "regret_ci_high",
    "relative_regret",
    "closed_fraction",
    "reference_return",
    "tolerance",
    "resolved",
    "evals_per_decision",
]


def regret_episodes(episodes: pd.DataFrame, references: pd.DataFrame) -> pd.DataFrame:
    """Every episode of a system in ``references`` with its regret, :data:`EPISODE_COLUMNS`
    (order of ``episodes``). Each episode must have its reference row (same system and
    initial state): a reference from other initial states is an error, not a NaN."""
    ref = references[["system", "initial_state", "discounted_return"]].rename(
        columns={"discounted_return": "reference_return"}
    )
    chosen = episodes[episodes["system"].isin(set(ref["system"]))]
    merged = chosen.merge(ref, on=["system", "initial_state"], how="left", validate="m:1")
    missing = merged["reference_return"].isna()
    if missing.any():
        row = merged.loc[missing, ["system", "initial_state"]].iloc[0].tolist()
        raise ValueError(
            f"episode {row} (system, initial_state) has no reference row: the reference "
            "was made from other initial states; remake it (rule reference)"
        )
    merged["regret"] = merged["reference_return"] - merged["discounted_return"]
    return merged[EPISODE_COLUMNS].reset_index(drop=True)


def summarize_regret(
    regret: pd.DataFrame,
    episodes: pd.DataFrame,
    tolerances: dict[str, float],
    seed: int,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
) -> pd.DataFrame:
    """One row per system x vfunction x method of ``regret``, :data:`SUMMARY_COLUMNS`;
    ``tolerances``: system -> its reference's relative tolerance."""
    evals = episodes.groupby(["system", "vfunction", "method"], sort=False)[
        "evals_per_decision"
    ].mean()
    rows = []
    for (system, vfunction, method), group in regret.groupby(
        ["system", "vfunction", "method"], sort=False
    ):
        x = group["regret"].to_numpy(dtype=float)
        lo, hi = bootstrap_ci(x, np.mean, seed, confidence=confidence, n_resamples=n_resamples)
        j_ref = float(group["reference_return"].mean())
        mean = float(np.mean(x))
        tol = float(tolerances[system]) * abs(j_ref)
        rows.append(
            {
                "system": system,
                "vfunction": vfunction,
                "method": method,
                "n": len(x),
                "mean_regret": mean,
                "regret_ci_low": lo,
                "regret_ci_high": hi,
                "relative_regret": mean / abs(j_ref) if j_ref else float("nan"),
                "reference_return": j_ref,
                "tolerance": tol,
                "resolved": bool(abs(mean) > tol),
                "evals_per_decision": float(evals[(system, vfunction, method)]),
            }
        )
    table = pd.DataFrame(rows, columns=[c for c in SUMMARY_COLUMNS if c != "closed_fraction"])
    discrete = table[table["method"] == "discrete"].set_index(["system", "vfunction"])
    base = table.set_index(["system", "vfunction"]).index.map(
        lambda k: discrete["mean_regret"].get(k, float("nan"))
    )
    base = np.asarray(base, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        closed = np.where(base > 0, 1.0 - table["mean_regret"].to_numpy() / base, np.nan)
    table["closed_fraction"] = closed
    return table[SUMMARY_COLUMNS]


def load_references(paths: Sequence[str], code=None) -> tuple[pd.DataFrame, dict[str, float]]:
    """The reference tables (``<system>/reference.csv``) and, from the JSON summary beside
    each, its system's relative tolerance; ``code``: as :func:`pdtorch.tables.read_table`'s."""
    from pathlib import Path

    from .tables import read_table

    frames, tolerances = [], {}
    for path in paths:
        table = read_table(path, "reference", REFERENCE_COLUMNS, code=code)
        info = json.loads(Path(path).with_suffix(".json").read_text())
        tolerances[str(table["system"].iloc[0])] = float(info["tolerance"])
        frames.append(table)
    return pd.concat(frames, ignore_index=True), tolerances


def cmd_regret(args: argparse.Namespace) -> None:
    from . import config as cfg
    from . import plan
    from .io import atomic_write, save_code_sidecar
    from .stats import evaluation_made_by, load_tables

    config = cfg.load(args.config)
    made_by = evaluation_made_by(config)

    def reference_made_by(table: pd.DataFrame) -> dict | None:
        system = str(table["system"].iloc[0]) if not table.empty else None
        return cfg.reference_code(config, system) if system in config["systems"] else None

    episodes = load_tables(
        args.tables,
        system_order=list(config.get("systems") or {}),
        method_order=list(config.get("methods") or {}),
        code=made_by,
    )
    references, tolerances = load_references(args.references, code=reference_made_by)
    regret = regret_episodes(episodes[TABLE_COLUMNS], references)
    settings = config["stats"]
    summary = summarize_regret(
        regret,
        episodes,
        tolerances,
        int(config["seed"]),
        confidence=float(settings["confidence"]),
        n_resamples=int(settings["resamples"]),
    )
    code = cfg.regret_code(config, plan.evaluations(config), plan.referenced(config))
    for path, table in [(args.out_episodes, regret), (args.out_summary, summary)]:
        atomic_write(path, lambda tmp, table=table: table.to_csv(tmp, index=False))
        save_code_sidecar(path, code)
    log.info("regret: %d episodes, %d summaries", len(regret), len(summary))


def register_cli(sub, stage) -> None:
    """Add ``pdtorch regret`` to the command line."""
    p = stage("regret", cmd_regret, "regret of every method against the reference optimum")
    p.add_argument("--tables", nargs="+", required=True, help="episode tables (evaluate)")
    p.add_argument("--references", nargs="+", required=True, help="reference tables (reference)")
    p.add_argument("--out-episodes", required=True, help="per-episode regret table (.csv)")
    p.add_argument("--out-summary", required=True, help="regret summary table (.csv)")
