"""Statistics over the episode tables of a run: summaries with bootstrap CIs and paired tests.

Per system, V-function representation (the ``vfunction`` column: ``multilinear`` is the paper's
fuzzy V-function) and method (over its episodes, one per initial state):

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
- Holm's correction over one family per (system, representation, outcome): the distinct
  comparisons of that outcome on that system's representation (with 8 methods: 7 against
  ``discrete`` + 6 against ``fine_grid``);
- across representations, one more family per (system, representation, outcome): every method
  on that representation against the same method on ``multilinear`` (``baseline_vfunction``),
  paired by initial state as well (all representations share the system's initial states);
- effect sizes: the paired mean difference with a bootstrap CI of the mean of the differences
  (resampling initial states, i.e. pairs; seeded like the summaries), and the Hodges-Lehmann
  shift (the median of the Walsh averages of the differences) - the estimate that goes with the
  signed-rank test, and the one statistic that decides the *direction* of a comparison
  everywhere (report markers and claims): ``hl_shift > 0`` means the method's values are higher;
- the probability of improvement ``P(X_method > X_baseline)`` over the paired episodes, ties
  counting 1/2;
- a practical-equivalence floor per outcome (:func:`floor`, config ``stats.floors``): a
  comparison whose Hodges-Lehmann shift lies within it, ``|hl_shift| <= floor``, is *equal*
  (column ``equal``) whatever its p-value - a difference below any physical meaning (a
  chattering of 2e-11 against 0) decides nothing. Defaults (:data:`FLOORS`): ``avg_reward``
  1e-4 of the pair's mean ``|avg_reward|`` (the reward's own scale on that system: rounding,
  not control, below it); ``ss_error`` 0.01 of the system's ``success_tolerance``;
  ``chattering`` (already ``|du|`` per step over the action span) 1e-3 of the action span.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from .estimators import (  # noqa: F401 - part of this module's API
    bootstrap_ci,
    hodges_lehmann,
    holm,
    iqm,
    prob_improvement,
    signed_rank_p,
    tost_paired,
    wilcoxon_paired,
)
from .evaluation import TABLE_COLUMNS
from .representations import DEFAULT
from .tests_table import find_test  # noqa: F401 - part of this module's API

log = logging.getLogger("pdtorch.stats")

BASELINES = ("discrete", "fine_grid")
OUTCOMES = ("avg_reward", "ss_error", "chattering")  # the episode columns compared in tests.csv
SUMMARY_COLUMNS = [
    "system",
    "method",
    "vfunction",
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
    "vfunction",
    "baseline_vfunction",
    "n",
    "statistic",
    "p_value",
    "p_holm",
    "mean_diff",
    "mean_diff_ci_low",
    "mean_diff_ci_high",
    "hl_shift",
    "prob_improvement",
    "floor",
    "equal",
]
# the practical-equivalence floors' defaults (config stats.floors), see floor()
FLOORS = {"avg_reward": 1e-4, "ss_error": 0.01, "chattering": 1e-3}


# ---------------------------------------------------------------------------- tables
def _ordered(found: Iterable[str], preferred: Sequence[str] | None) -> list[str]:
    """``found`` in the order of ``preferred`` (e.g. the config), the rest alphabetically."""
    found = set(found)
    first = [name for name in (preferred or []) if name in found]
    return first + sorted(found - set(first))


TABLE_KEY = ("system", "vfunction", "method")  # one evaluate job's table
REFERENCE = DEFAULT  # the paper's V-function: the other representations are compared to it


def load_tables(
    paths: Sequence[str],
    *,
    system_order: Sequence[str] | None = None,
    method_order: Sequence[str] | None = None,
    code=None,
) -> pd.DataFrame:
    """The episode tables concatenated and sorted by system, vfunction, method, initial state
    (each checked by :func:`pdtorch.tables.read_table`: missing, cut off, another version's;
    with ``code``, a function of a table giving the code record it must have, made by the
    installed classes)."""
    from .errors import InputError
    from .tables import read_table

    if not paths:
        raise InputError("no episode tables given")
    frames = [read_table(path, "evaluation", TABLE_COLUMNS, code=code) for path in paths]
    return sort_episodes(pd.concat(frames, ignore_index=True), system_order, method_order)


def sort_episodes(
    episodes: pd.DataFrame,
    system_order: Sequence[str] | None = None,
    method_order: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Check for duplicate episodes and sort deterministically (config order first, then
    ``multilinear`` before the other representations)."""
    key = ["system", "vfunction", "method", "initial_state"]
    dup = episodes.duplicated(key)
    if dup.any():
        first = episodes.loc[dup, key].iloc[0].tolist()
        raise ValueError(
            f"episode {first} (system, vfunction, method, initial_state) appears more than once"
        )
    episodes = episodes.astype(
        {"system": str, "vfunction": str, "method": str, "initial_state": np.int64}
    )
    episodes["success"] = episodes["success"].astype(bool)
    sys_rank = {s: i for i, s in enumerate(_ordered(episodes["system"], system_order))}
    rep_rank = {r: i for i, r in enumerate(_ordered(episodes["vfunction"], [REFERENCE]))}
    met_rank = {m: i for i, m in enumerate(_ordered(episodes["method"], method_order))}
    order = np.lexsort(
        (
            episodes["initial_state"].to_numpy(),
            episodes["method"].map(met_rank).to_numpy(),
            episodes["vfunction"].map(rep_rank).to_numpy(),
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
    """One row per system x vfunction x method (order of ``episodes``), :data:`SUMMARY_COLUMNS`."""
    rows = []
    groups = episodes.groupby(["system", "vfunction", "method"], sort=False)
    for (system, vfunction, method), group in groups:
        x = group["avg_reward"].to_numpy(dtype=float)
        ci = {"confidence": confidence, "n_resamples": n_resamples}
        mean_lo, mean_hi = bootstrap_ci(x, np.mean, seed, **ci)
        iqm_lo, iqm_hi = bootstrap_ci(x, iqm, seed, **ci)
        rows.append(
            {
                "system": system,
                "method": method,
                "vfunction": vfunction,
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


def floor(
    outcome: str,
    x: np.ndarray,
    y: np.ndarray,
    fractions: Mapping[str, float] = FLOORS,
    tolerance: float = 0.0,
) -> float:
    """The practical-equivalence floor of a comparison of paired ``x`` and ``y`` on ``outcome``:
    ``fractions[outcome]`` of the outcome's scale - for ``avg_reward`` the mean of
    ``(|x| + |y|) / 2`` (symmetric: a pair read either way has one floor), for ``ss_error`` the
    system's success ``tolerance``, for ``chattering`` the action span (its unit). An outcome
    without a fraction has floor 0 (only an exactly zero shift is equal)."""
    fraction = float(fractions.get(outcome, 0.0))
    if outcome == "avg_reward":
        scale = float(np.mean((np.abs(x) + np.abs(y)) / 2)) if len(x) else 0.0
    elif outcome == "ss_error":
        scale = float(tolerance)
    else:
        scale = 1.0
    return fraction * scale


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
    floors: Mapping[str, float] = FLOORS,
    tolerances: Mapping[str, float] | None = None,
) -> pd.DataFrame:
    """Paired tests of every method against every present baseline, for every outcome, within
    each (system, vfunction); then every method on a representation other than ``multilinear``
    against the same method on ``multilinear``.

    One row per test, columns :data:`TEST_COLUMNS`; Holm within each family (system, vfunction,
    outcome) of the within-representation tests, and within each (system, vfunction, outcome)
    of the cross-representation ones. ``floors``: the fractions of :func:`floor` per outcome;
    ``tolerances``: system -> its success tolerance (the ``ss_error`` floor's scale; a system
    without one has an ``ss_error`` floor of 0).
    """
    ci = {"seed": seed, "confidence": confidence, "n_resamples": n_resamples}
    ci |= {"floors": floors, "tolerances": tolerances or {}}
    rows: list[dict] = []
    groups = list(episodes.groupby(["system", "vfunction"], sort=False))
    for (system, vfunction), eps in groups:
        methods = list(dict.fromkeys(eps["method"]))
        pairs = [((m, vfunction), (b, vfunction)) for m, b in comparisons(methods, baselines)]
        rows += _family(system, eps, pairs, outcomes, **ci)
    for (system, vfunction), eps in groups:
        reference = episodes[(episodes["system"] == system) & (episodes["vfunction"] == REFERENCE)]
        if vfunction == REFERENCE or reference.empty:
            continue
        present = set(reference["method"])
        pairs = [
            ((m, vfunction), (m, REFERENCE)) for m in dict.fromkeys(eps["method"]) if m in present
        ]
        rows += _family(system, pd.concat([eps, reference]), pairs, outcomes, **ci)
    return pd.DataFrame(rows, columns=TEST_COLUMNS)


def _family(
    system: str,
    eps: pd.DataFrame,
    pairs: list[tuple[tuple[str, str], tuple[str, str]]],
    outcomes: Sequence[str],
    *,
    floors: Mapping[str, float],
    tolerances: Mapping[str, float],
    **ci,
) -> list[dict]:
    """The paired tests of ``pairs`` ((method, vfunction) vs (baseline, baseline_vfunction))
    on one system, Holm-corrected within each outcome."""
    rows: list[dict] = []
    for outcome in outcomes:
        series = {
            key: g.set_index("initial_state")[outcome]
            for key, g in eps.groupby(["method", "vfunction"])
        }
        first = len(rows)
        for a, b in pairs:
            label_a, label_b = (a[0], b[0]) if a[1] == b[1] else ("/".join(a), "/".join(b))
            paired = pd.concat(
                [series[a].rename("x"), series[b].rename("y")], axis=1, join="inner"
            ).sort_index()
            if len(paired) < max(len(series[a]), len(series[b])):
                log.warning(
                    "%s: %s and %s share only %d initial states",
                    system,
                    label_a,
                    label_b,
                    len(paired),
                )
            if paired.empty:
                raise ValueError(f"{system}: {label_a} and {label_b} share no initial state")
            x, y = paired["x"].to_numpy(float), paired["y"].to_numpy(float)
            result = paired_test(x, y, **ci)
            result["floor"] = floor(outcome, x, y, floors, tolerances.get(system, 0.0))
            result["equal"] = bool(abs(result["hl_shift"]) <= result["floor"])
            rows.append(
                {
                    "system": system,
                    "outcome": outcome,
                    "method": a[0],
                    "baseline": b[0],
                    "vfunction": a[1],
                    "baseline_vfunction": b[1],
                    "p_holm": np.nan,
                    **result,
                }
            )
        adjusted = holm([r["p_value"] for r in rows[first:]])
        for r, p in zip(rows[first:], adjusted, strict=True):
            r["p_holm"] = float(p)
    return rows


# ---------------------------------------------------------------------------- CLI
def evaluation_made_by(config: dict) -> Callable[[pd.DataFrame], dict | None]:
    """For :func:`load_tables`: the code record of an evaluate job's table under ``config``
    (None for a table not of this config's plan: the plan check names it)."""
    from . import config as cfg

    def made_by(table: pd.DataFrame) -> dict | None:
        if table.empty:
            return None
        system, vfunction, method = (str(table[k].iloc[0]) for k in TABLE_KEY)
        if system not in config["systems"] or method not in config["methods"]:
            return None
        return cfg.evaluation_code(config, system, vfunction, method)

    return made_by


def cmd_stats(args: argparse.Namespace) -> None:
    from . import config as cfg
    from . import plan
    from .io import atomic_write, save_code_sidecar

    config = cfg.load(args.config)
    made_by = evaluation_made_by(config)

    episodes = load_tables(
        args.tables,
        system_order=list(config.get("systems") or {}),
        method_order=list(config.get("methods") or {}),
        code=made_by,
    )
    from .coverage import EVERY_TABLE, check_plan

    check_plan(
        config,
        episodes,
        what=f"the {len(args.tables)} --tables",
        remedy=f"give every table of the run, e.g. --tables {EVERY_TABLE.format(run=config['run'])}"
        ", or run the workflow (snakemake) to make the missing ones",
    )
    settings = config["stats"]  # the command line overrides the config's stats block
    ci = {
        "confidence": float(args.confidence or settings["confidence"]),
        "n_resamples": int(args.resamples or settings["resamples"]),
    }
    seed = int(config["seed"])
    code = cfg.run_code(config, plan.evaluations(config))
    summary = summarize(episodes, seed, **ci)
    tolerances = {
        name: float(cfg.build_system(config, name).success_tolerance)
        for name in dict.fromkeys(episodes["system"])
    }
    tests = compare(episodes, seed=seed, floors=settings["floors"], tolerances=tolerances, **ci)
    for path, table in [
        (args.out_episodes, episodes),
        (args.out_summary, summary),
        (args.out_tests, tests),
    ]:
        atomic_write(path, lambda tmp, table=table: table.to_csv(tmp, index=False))
        save_code_sidecar(path, code)
    log.info(
        "stats: %d episodes, %d system x vfunction x method summaries, %d paired tests",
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
