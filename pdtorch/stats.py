"""Statistics over the episode tables of a run: summaries with bootstrap CIs and paired tests.

Per system and method (over its episodes, one per initial state):

- mean and IQM (interquartile mean, ``scipy.stats.trim_mean(x, 0.25)``) of ``avg_reward``, each
  with a 95 % bootstrap CI (``scipy.stats.bootstrap``, BCa, falling back to percentile when BCa
  is undefined; resampling seeded by the config seed, afresh for every interval, so an interval
  does not depend on which other tables are present). If all values are equal the CI is the
  value itself.
- median, success rate, mean ``ss_error``, ``chattering``, ``evals_per_decision`` and
  ``ms_per_decision``.

Paired comparisons of every method against each baseline (``discrete`` and ``fine_grid``; a
method is never compared with itself), paired by ``initial_state``: the two-sided Wilcoxon
signed-rank test of ``avg_reward`` (``scipy.stats.wilcoxon`` with its defaults; ``p = 1`` when
every difference is zero), Holm-corrected over all comparisons within a system, and the
probability of improvement ``P(X_method > X_baseline)`` over the paired episodes, ties
counting 1/2.
"""

from __future__ import annotations

import argparse
import logging
import warnings
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from .evaluation import TABLE_COLUMNS

log = logging.getLogger("pdtorch.stats")

BASELINES = ("discrete", "fine_grid")
SUMMARY_COLUMNS = [
    "system",
    "method",
    "n",
    "mean_avg_reward",
    "mean_ci_low",
    "mean_ci_high",
    "iqm_avg_reward",
    "iqm_ci_low",
    "iqm_ci_high",
    "median_avg_reward",
    "success_rate",
    "mean_ss_error",
    "mean_chattering",
    "evals_per_decision",
    "ms_per_decision",
]
TEST_COLUMNS = [
    "system",
    "method",
    "baseline",
    "statistic",
    "p_value",
    "p_holm",
    "prob_improvement",
    "n",
]


def iqm(values: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (``trim_mean`` cutting 25 % each side)."""
    return sps.trim_mean(values, 0.25, axis=axis)


def bootstrap_ci(
    values: Sequence[float],
    statistic: Callable[..., np.ndarray],
    seed: int,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
) -> tuple[float, float]:
    """Bootstrap CI of ``statistic(values, axis=-1)``; (value, value) for constant data.

    BCa first; percentile if BCa gives a non-finite bound (it can for heavily tied data).
    """
    x = np.asarray(values, dtype=float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"bootstrap needs a non-empty 1-D sample, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"bootstrap sample has non-finite values: {x[~np.isfinite(x)][:5]}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    point = float(statistic(x, axis=-1))
    if np.all(x == x[0]):  # no spread: every resample gives the same value
        return point, point
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():  # degenerate-data warnings: handled by the fallback
            warnings.simplefilter("ignore")
            res = sps.bootstrap(
                (x,),
                statistic,
                n_resamples=n_resamples,
                confidence_level=confidence,
                method=method,
                vectorized=True,
                axis=-1,
                rng=np.random.default_rng(seed),
            )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if np.isfinite(low) and np.isfinite(high):
            return low, high
    return point, point  # all resamples identical (e.g. one distinct value dominates)


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm step-down adjusted p-values (NaN entries stay NaN and do not count).

    With the ``m`` p-values sorted ascending (1-based ranks),
    ``p_holm_(i) = max_{j <= i} min(1, (m - j + 1) p_(j))``; rejecting ``p_holm <= alpha``
    controls the family-wise error rate at ``alpha``.
    """
    p = np.asarray(p_values, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p)
    q = p[ok]
    m = q.size
    if m == 0:
        return out
    order = np.argsort(q, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * q[order]))
    res = np.empty(m)
    res[order] = adjusted
    out[ok] = res
    return out


def wilcoxon_paired(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """(statistic, p) of the two-sided Wilcoxon signed-rank test of paired ``x`` and ``y``.

    Every difference zero: (0, 1) - no evidence of a difference (scipy would fail).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples must be 1-D of equal length, got {x.shape} and {y.shape}")
    if x.size == 0:
        return float("nan"), float("nan")
    if np.all(x == y):
        return 0.0, 1.0
    with warnings.catch_warnings():  # small-sample / ties notes from scipy
        warnings.simplefilter("ignore")
        res = sps.wilcoxon(x, y)
    return float(res.statistic), float(res.pvalue)


def prob_improvement(x: Sequence[float], y: Sequence[float]) -> float:
    """``P(X > Y)`` over the paired episodes, ties counting 1/2."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.size == 0:
        raise ValueError(
            f"paired samples must be non-empty and equal in length, got {x.shape}, {y.shape}"
        )
    return float(np.mean((x > y) + 0.5 * (x == y)))


# ---------------------------------------------------------------------------- tables
def _ordered(found: Iterable[str], preferred: Sequence[str] | None) -> list[str]:
    """``found`` in the order of ``preferred`` (e.g. the config), the rest alphabetically."""
    found = set(found)
    first = [name for name in (preferred or []) if name in found]
    return first + sorted(found - set(first))


def load_tables(
    paths: Sequence[str],
    *,
    system_order: Sequence[str] | None = None,
    method_order: Sequence[str] | None = None,
) -> pd.DataFrame:
    """The episode tables concatenated and sorted by system, method, initial state."""
    from .errors import InputError

    if not paths:
        raise InputError("no episode tables given")
    frames = []
    for path in paths:
        frame = pd.read_csv(path)
        if list(frame.columns) != TABLE_COLUMNS:
            raise InputError(
                f"{path}: columns {list(frame.columns)} are not the episode table's {TABLE_COLUMNS}"
            )
        frames.append(frame)
    return sort_episodes(pd.concat(frames, ignore_index=True), system_order, method_order)


def sort_episodes(
    episodes: pd.DataFrame,
    system_order: Sequence[str] | None = None,
    method_order: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Check for duplicate episodes and sort deterministically (config order first)."""
    key = ["system", "method", "initial_state"]
    dup = episodes.duplicated(key)
    if dup.any():
        first = episodes.loc[dup, key].iloc[0].tolist()
        raise ValueError(f"episode {first} (system, method, initial_state) appears more than once")
    episodes = episodes.astype({"system": str, "method": str, "initial_state": np.int64})
    episodes["success"] = episodes["success"].astype(bool)
    sys_rank = {s: i for i, s in enumerate(_ordered(episodes["system"], system_order))}
    met_rank = {m: i for i, m in enumerate(_ordered(episodes["method"], method_order))}
    order = np.lexsort(
        (
            episodes["initial_state"].to_numpy(),
            episodes["method"].map(met_rank).to_numpy(),
            episodes["system"].map(sys_rank).to_numpy(),
        )
    )
    return episodes.iloc[order].reset_index(drop=True)[TABLE_COLUMNS]


def summarize(
    episodes: pd.DataFrame,
    seed: int,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
) -> pd.DataFrame:
    """One row per system x method (order of ``episodes``), columns :data:`SUMMARY_COLUMNS`."""
    rows = []
    for (system, method), group in episodes.groupby(["system", "method"], sort=False):
        x = group["avg_reward"].to_numpy(dtype=float)
        ci = {"confidence": confidence, "n_resamples": n_resamples}
        mean_lo, mean_hi = bootstrap_ci(x, np.mean, seed, **ci)
        iqm_lo, iqm_hi = bootstrap_ci(x, iqm, seed, **ci)
        rows.append(
            {
                "system": system,
                "method": method,
                "n": len(x),
                "mean_avg_reward": float(np.mean(x)),
                "mean_ci_low": mean_lo,
                "mean_ci_high": mean_hi,
                "iqm_avg_reward": float(iqm(x)),
                "iqm_ci_low": iqm_lo,
                "iqm_ci_high": iqm_hi,
                "median_avg_reward": float(np.median(x)),
                "success_rate": float(group["success"].astype(bool).mean()),
                "mean_ss_error": float(group["ss_error"].mean()),
                "mean_chattering": float(group["chattering"].mean()),
                "evals_per_decision": float(group["evals_per_decision"].mean()),
                "ms_per_decision": float(group["ms_per_decision"].mean()),
            }
        )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def compare(episodes: pd.DataFrame, baselines: Sequence[str] = BASELINES) -> pd.DataFrame:
    """Paired tests of every method against every present baseline, Holm within each system.

    One row per (system, method, baseline) with method != baseline, columns :data:`TEST_COLUMNS`.
    """
    rows = []
    for system, sys_eps in episodes.groupby("system", sort=False):
        by_method = {
            m: g.set_index("initial_state")["avg_reward"]
            for m, g in sys_eps.groupby("method", sort=False)
        }
        first = len(rows)
        for baseline in baselines:
            if baseline not in by_method:
                continue
            for method, values in by_method.items():
                if method == baseline:
                    continue
                paired = pd.concat(
                    [values.rename("x"), by_method[baseline].rename("y")], axis=1, join="inner"
                ).sort_index()
                x, y = paired["x"].to_numpy(float), paired["y"].to_numpy(float)
                if len(paired) < min(len(values), len(by_method[baseline])):
                    log.warning(
                        "%s: %s and %s share only %d initial states",
                        system,
                        method,
                        baseline,
                        len(x),
                    )
                statistic, p = wilcoxon_paired(x, y)
                rows.append(
                    {
                        "system": system,
                        "method": method,
                        "baseline": baseline,
                        "statistic": statistic,
                        "p_value": p,
                        "p_holm": np.nan,
                        "prob_improvement": prob_improvement(x, y) if len(x) else np.nan,
                        "n": len(x),
                    }
                )
        adjusted = holm([r["p_value"] for r in rows[first:]])
        for r, p in zip(rows[first:], adjusted, strict=True):
            r["p_holm"] = float(p)
    return pd.DataFrame(rows, columns=TEST_COLUMNS)


# ---------------------------------------------------------------------------- CLI
def cmd_stats(args: argparse.Namespace) -> None:
    from . import config as cfg
    from .io import atomic_write

    config = cfg.load(args.config)
    episodes = load_tables(
        args.tables,
        system_order=list(config.get("systems") or {}),
        method_order=list(config.get("methods") or {}),
    )
    settings = config["stats"]  # the command line overrides the config's stats block
    summary = summarize(
        episodes,
        int(config["seed"]),
        confidence=float(args.confidence or settings["confidence"]),
        n_resamples=int(args.resamples or settings["resamples"]),
    )
    tests = compare(episodes)
    for path, table in [
        (args.out_episodes, episodes),
        (args.out_summary, summary),
        (args.out_tests, tests),
    ]:
        atomic_write(path, lambda tmp, table=table: table.to_csv(tmp, index=False))
    log.info(
        "stats: %d episodes, %d system x method summaries, %d paired tests",
        len(episodes),
        len(summary),
        len(tests),
    )


def register_cli(sub, stage) -> None:
    """Add ``pdtorch stats`` to the command line."""
    p = stage(
        "stats", cmd_stats, "summaries with bootstrap CIs and paired tests over episode tables"
    )
    p.add_argument(
        "--tables", nargs="+", required=True, help="episode tables from `pdtorch evaluate`"
    )
    p.add_argument("--out-episodes", required=True, help="all episodes, one tidy CSV")
    p.add_argument("--out-summary", required=True, help="one row per system x method (CSV)")
    p.add_argument("--out-tests", required=True, help="paired tests against the baselines (CSV)")
    p.add_argument(
        "--resamples", type=int, help="bootstrap resamples (default: config stats.resamples)"
    )
    p.add_argument("--confidence", type=float, help="CI level (default: config stats.confidence)")
