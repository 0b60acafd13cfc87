"""The estimators and paired tests behind :mod:`pdtorch.stats`, on plain arrays.

IQM, seeded bootstrap CIs, Holm's correction, the exact Wilcoxon signed-rank p-value, the
Hodges-Lehmann shift, the paired equivalence test (TOST) and the probability of improvement.
:mod:`pdtorch.stats` applies them to the episode tables; its docstring says how.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats as sps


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
