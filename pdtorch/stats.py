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
method is never compared with itself, and a pair of methods is compared once: ``fine_grid`` vs
``discrete`` is one row), paired by ``initial_state``, for each outcome of :data:`OUTCOMES`:

- the two-sided Wilcoxon signed-rank test of the differences ``method - baseline``, its p-value
  *exact* for every n: the sign-flip distribution of the signed-rank sum conditional on the
  observed ranks (midranks for ties, zero differences dropped as in ``scipy.stats.wilcoxon``'s
  default), enumerated by dynamic programming - no normal approximation, so no floor below
  which p stops being a measurement (its smallest value is ``2 / 2**n``); ``p = 1`` when
  every difference is zero;
- Holm's correction over one family per (system, outcome): the distinct comparisons of that
  outcome on that system (with 8 methods: 7 against ``discrete`` + 6 against ``fine_grid``);
- effect sizes: the paired mean difference with a bootstrap CI of the mean of the differences
  (resampling initial states, i.e. pairs; seeded like the summaries), and the Hodges-Lehmann
  shift (the median of the Walsh averages of the differences) - the estimate that goes with the
  signed-rank test, and the one statistic that decides the *direction* of a comparison
  everywhere (report markers and claims): ``hl_shift > 0`` means the method's values are higher;
- the probability of improvement ``P(X_method > X_baseline)`` over the paired episodes, ties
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
OUTCOMES = ("avg_reward", "ss_error", "chattering")  # the episode columns compared in tests.csv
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
    "outcome",
    "method",
    "baseline",
    "n",
    "statistic",
    "p_value",
    "p_holm",
    "mean_diff",
    "mean_diff_ci_low",
    "mean_diff_ci_high",
    "hl_shift",
    "prob_improvement",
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


def _signed_rank_sum(d: np.ndarray) -> tuple[np.ndarray, int]:
    """(doubled midranks of ``|d|`` for the non-zero ``d``, doubled positive-rank sum ``2 W+``).

    Midranks are multiples of 1/2, so doubled they are exact integers.
    """
    d = d[d != 0]
    ranks2 = np.rint(2 * sps.rankdata(np.abs(d))).astype(np.int64)
    return ranks2, int(ranks2[d > 0].sum())


def _rank_sum_null(ranks2: np.ndarray) -> np.ndarray:
    """Null distribution of ``2 W+``: probability of each sum 0 .. sum(ranks2) when every sign
    is an independent fair coin (the sign-flip distribution given the ranks; exact with ties).
    """
    pmf = np.zeros(int(ranks2.sum()) + 1)
    pmf[0] = 1.0
    top = 0
    for r in ranks2:  # one vectorised convolution with {0, r} per pair: O(n * sum of ranks)
        top += int(r)
        shifted = pmf[: top + 1 - r].copy()
        pmf[: top + 1] *= 0.5
        pmf[r : top + 1] += 0.5 * shifted
    return pmf


def signed_rank_p(d: Sequence[float], alternative: str = "two-sided") -> tuple[float, float]:
    """(statistic, exact p) of the Wilcoxon signed-rank test that the differences ``d`` centre on 0.

    ``alternative``: ``"two-sided"``, ``"greater"`` (``d`` tends to be positive) or ``"less"``.
    The statistic is scipy's: ``min(W+, W-)`` two-sided, ``W+`` one-sided. Zero differences are
    dropped; every difference zero gives p = 1 (no evidence of any shift).
    """
    d = np.asarray(d, dtype=float)
    if d.ndim != 1 or not np.isfinite(d).all():
        raise ValueError(f"differences must be a finite 1-D sample, got shape {d.shape}")
    if alternative not in ("two-sided", "greater", "less"):
        raise ValueError(f"alternative must be two-sided, greater or less, got {alternative!r}")
    ranks2, w2 = _signed_rank_sum(d)
    total2 = int(ranks2.sum())
    if total2 == 0:
        return 0.0, 1.0
    pmf = _rank_sum_null(ranks2)
    cdf = float(pmf[: w2 + 1].sum())  # P(2W+ <= observed)
    sf = float(pmf[w2:].sum())  # P(2W+ >= observed)
    w_plus = w2 / 2
    if alternative == "greater":
        return w_plus, min(1.0, sf)
    if alternative == "less":
        return w_plus, min(1.0, cdf)
    return min(w_plus, total2 / 2 - w_plus), min(1.0, 2 * min(cdf, sf))


def wilcoxon_paired(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """(statistic, exact p) of the two-sided Wilcoxon signed-rank test of paired ``x`` and ``y``.

    See :func:`signed_rank_p`; every difference zero gives (0, 1).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"paired samples must be 1-D of equal length, got {x.shape} and {y.shape}")
    if x.size == 0:
        return float("nan"), float("nan")
    return signed_rank_p(x - y)


def hodges_lehmann(d: Sequence[float]) -> float:
    """Hodges-Lehmann shift of paired differences: the median of the Walsh averages
    ``(d_i + d_j) / 2`` over ``i <= j`` (the estimate belonging to the signed-rank test)."""
    d = np.asarray(d, dtype=float)
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"Hodges-Lehmann needs a non-empty 1-D sample, got shape {d.shape}")
    i, j = np.triu_indices(d.size)
    return float(np.median((d[i] + d[j]) / 2))


def tost_paired(d: Sequence[float], margin: float) -> tuple[float, float, float]:
    """Equivalence of paired differences ``d`` within ``(-margin, margin)`` by two one-sided
    exact signed-rank tests: (p of H0 shift <= -margin, p of H0 shift >= +margin, TOST p = max).

    Equivalence at level alpha when the TOST p < alpha (each one-sided test at alpha).
    """
    d = np.asarray(d, dtype=float)
    if not (np.isfinite(margin) and margin > 0):
        raise ValueError(f"equivalence margin must be positive and finite, got {margin}")
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"TOST needs a non-empty 1-D sample, got shape {d.shape}")
    p_low = signed_rank_p(d + margin, "greater")[1]
    p_high = signed_rank_p(d - margin, "less")[1]
    return p_low, p_high, max(p_low, p_high)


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


def comparisons(
    methods: Sequence[str], baselines: Sequence[str] = BASELINES
) -> list[tuple[str, str]]:
    """The distinct (method, baseline) pairs of one system: every present baseline against every
    other method, a pair of methods once (``discrete`` vs ``fine_grid`` appears only as
    ``(fine_grid, discrete)``, under the first baseline)."""
    pairs: list[tuple[str, str]] = []
    seen: set[frozenset[str]] = set()
    for baseline in baselines:
        if baseline not in methods:
            continue
        for method in methods:
            key = frozenset((method, baseline))
            if method != baseline and key not in seen:
                seen.add(key)
                pairs.append((method, baseline))
    return pairs


def paired_test(
    x: np.ndarray,
    y: np.ndarray,
    seed: int,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
) -> dict[str, float]:
    """Wilcoxon test and effect sizes of paired ``x - y`` (the columns of :data:`TEST_COLUMNS`)."""
    d = x - y
    statistic, p = wilcoxon_paired(x, y)
    low, high = bootstrap_ci(d, np.mean, seed, confidence=confidence, n_resamples=n_resamples)
    return {
        "n": len(d),
        "statistic": statistic,
        "p_value": p,
        "mean_diff": float(np.mean(d)),
        "mean_diff_ci_low": low,
        "mean_diff_ci_high": high,
        "hl_shift": hodges_lehmann(d),
        "prob_improvement": prob_improvement(x, y),
    }


def compare(
    episodes: pd.DataFrame,
    baselines: Sequence[str] = BASELINES,
    *,
    outcomes: Sequence[str] = OUTCOMES,
    seed: int = 0,
    confidence: float = 0.95,
    n_resamples: int = 9999,
) -> pd.DataFrame:
    """Paired tests of every method against every present baseline, for every outcome.

    One row per (system, outcome, method, baseline) of :func:`comparisons`, columns
    :data:`TEST_COLUMNS`; Holm within each (system, outcome).
    """
    rows = []
    for system, sys_eps in episodes.groupby("system", sort=False):
        methods = list(dict.fromkeys(sys_eps["method"]))
        pairs = comparisons(methods, baselines)
        for outcome in outcomes:
            by_method = {
                m: g.set_index("initial_state")[outcome] for m, g in sys_eps.groupby("method")
            }
            first = len(rows)
            for method, baseline in pairs:
                paired = pd.concat(
                    [by_method[method].rename("x"), by_method[baseline].rename("y")],
                    axis=1,
                    join="inner",
                ).sort_index()
                if len(paired) < max(len(by_method[method]), len(by_method[baseline])):
                    log.warning(
                        "%s: %s and %s share only %d initial states",
                        system,
                        method,
                        baseline,
                        len(paired),
                    )
                if paired.empty:
                    raise ValueError(f"{system}: {method} and {baseline} share no initial state")
                result = paired_test(
                    paired["x"].to_numpy(float),
                    paired["y"].to_numpy(float),
                    seed,
                    confidence=confidence,
                    n_resamples=n_resamples,
                )
                rows.append(
                    {
                        "system": system,
                        "outcome": outcome,
                        "method": method,
                        "baseline": baseline,
                        "p_holm": np.nan,
                        **result,
                    }
                )
            adjusted = holm([r["p_value"] for r in rows[first:]])
            for r, p in zip(rows[first:], adjusted, strict=True):
                r["p_holm"] = float(p)
    return pd.DataFrame(rows, columns=TEST_COLUMNS)


def find_test(
    tests: pd.DataFrame, system: str, method: str, baseline: str, outcome: str = "avg_reward"
) -> dict | None:
    """The test of ``method`` against ``baseline``, read in that direction: a row stored as
    (baseline, method) comes back mirrored (differences negated, P(improvement) = 1 - P)."""
    sel = tests[(tests["system"] == system) & (tests["outcome"] == outcome)]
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
    ci = {
        "confidence": float(args.confidence or settings["confidence"]),
        "n_resamples": int(args.resamples or settings["resamples"]),
    }
    seed = int(config["seed"])
    summary = summarize(episodes, seed, **ci)
    tests = compare(episodes, seed=seed, **ci)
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
