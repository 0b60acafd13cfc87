"""The paper's claims, checked one by one against a run's tables.

Every verdict is computed here from ``summary.csv``, ``tests.csv`` and ``episodes.csv``;
nothing is hard-coded. A claim is checked per evaluated system and is

- *reproduced* when it holds on every system,
- *partly reproduced* when it holds on some,
- *not reproduced* when it holds on none,
- *not testable* when the methods it is about were not run.

The paper's continuous-action methods are ``fine_grid`` (Alg. 1) and ``chebyshev`` (§3.3);
the other continuous methods are listed for context but do not decide the verdicts.
Significance: two-sided paired Wilcoxon signed-rank tests at ``ALPHA``, Holm-corrected -
for the average reward those of ``tests.csv`` (Holm within a system over all comparisons);
for steady-state error and chattering, which ``tests.csv`` does not test, computed here from
the episodes with Holm over the claim's own family of comparisons.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..stats import BASELINES, holm, wilcoxon_paired

ALPHA = 0.05
PAPER_METHODS = ("fine_grid", "chebyshev")
FEWER_FACTOR = 10.0  # "far fewer evaluations": at most a tenth of fine_grid's


@dataclasses.dataclass
class Claim:
    """One claim: its statement, verdict, the criterion, and the numbers behind it."""

    number: int
    statement: str
    criterion: str
    verdict: str = "not testable"
    rows: list[dict] = dataclasses.field(default_factory=list)
    columns: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    note: str = ""

    @property
    def css(self) -> str:
        return self.verdict.replace(" ", "-")


def _verdict(holds: Sequence[bool]) -> str:
    if not holds:
        return "not testable"
    if all(holds):
        return "reproduced"
    if any(holds):
        return f"partly reproduced ({sum(holds)} of {len(holds)} systems)"
    return "not reproduced"


def _paired(episodes: pd.DataFrame, system: str, a: str, b: str, column: str):
    """Paired values of ``column`` of methods ``a`` and ``b`` on ``system`` (by initial state)."""
    sel = episodes[episodes["system"] == system]
    x = sel[sel["method"] == a].set_index("initial_state")[column]
    y = sel[sel["method"] == b].set_index("initial_state")[column]
    both = pd.concat([x.rename("x"), y.rename("y")], axis=1, join="inner").sort_index()
    return both["x"].to_numpy(float), both["y"].to_numpy(float)


def _lookup(summary: pd.DataFrame, system: str, method: str) -> pd.Series | None:
    row = summary[(summary["system"] == system) & (summary["method"] == method)]
    return None if row.empty else row.iloc[0]


def _test_row(tests: pd.DataFrame, system: str, method: str, baseline: str) -> pd.Series | None:
    row = tests[
        (tests["system"] == system) & (tests["method"] == method) & (tests["baseline"] == baseline)
    ]
    return None if row.empty else row.iloc[0]


def _lower_is_better(
    claim: Claim,
    episodes: pd.DataFrame,
    summary: pd.DataFrame,
    pairs: list[tuple[str, str, str]],
    column: str,
    summary_column: str,
    deciding: set[tuple[str, str, str]],
) -> dict[str, list[bool]]:
    """Rows comparing ``column`` (lower is better) for (system, method, baseline) pairs.

    p-values: paired Wilcoxon on the episodes, Holm-corrected over all ``pairs``.
    """
    raw = []
    for system, method, baseline in pairs:
        x, y = _paired(episodes, system, method, baseline, column)
        raw.append(wilcoxon_paired(x, y)[1] if len(x) else float("nan"))
    adjusted = holm(raw)
    per_system: dict[str, list[bool]] = {}
    for (system, method, baseline), p, ph in zip(pairs, raw, adjusted, strict=True):
        m, b = _lookup(summary, system, method), _lookup(summary, system, baseline)
        vm, vb = float(m[summary_column]), float(b[summary_column])
        holds = bool(vm < vb and ph < ALPHA)
        decides = (system, method, baseline) in deciding
        if decides:
            per_system.setdefault(system, []).append(holds)
        claim.rows.append(
            {
                "system": system,
                "method": method,
                "baseline": baseline,
                "value": vm,
                "baseline_value": vb,
                "p_value": float(p),
                "p_holm": float(ph),
                "holds": holds,
                "decides": decides,
            }
        )
    return per_system


def check_claims(
    summary: pd.DataFrame, tests: pd.DataFrame, episodes: pd.DataFrame, systems: Sequence[str]
) -> list[Claim]:
    """The four claims of the paper, each with its verdict and the numbers behind it."""
    present = {s: set(summary.loc[summary["system"] == s, "method"]) for s in systems}
    claims = []

    # (1) continuous methods beat discrete in average reward
    c1 = Claim(
        1,
        "Continuous-action policies derived from the discrete-action V-function beat the "
        "discrete policy (eq. 4) in average reward.",
        f"on a system: every paper method ({', '.join(PAPER_METHODS)}) has a higher mean "
        f"average reward than discrete and a Holm-corrected p < {ALPHA}",
        columns=[("mean avg reward", "value"), ("discrete", "baseline_value")],
    )
    per_system: dict[str, list[bool]] = {}
    for system in systems:
        if "discrete" not in present[system]:
            continue
        base = _lookup(summary, system, "discrete")
        for method in (
            m for m in summary.loc[summary["system"] == system, "method"] if m != "discrete"
        ):
            row, test = (
                _lookup(summary, system, method),
                _test_row(tests, system, method, "discrete"),
            )
            ph = float(test["p_holm"]) if test is not None else float("nan")
            holds = bool(row["mean_avg_reward"] > base["mean_avg_reward"] and ph < ALPHA)
            decides = method in PAPER_METHODS
            if decides:
                per_system.setdefault(system, []).append(holds)
            c1.rows.append(
                {
                    "system": system,
                    "method": method,
                    "baseline": "discrete",
                    "value": float(row["mean_avg_reward"]),
                    "baseline_value": float(base["mean_avg_reward"]),
                    "p_value": float(test["p_value"]) if test is not None else float("nan"),
                    "p_holm": ph,
                    "holds": holds,
                    "decides": decides,
                }
            )
    c1.verdict = _verdict([all(v) for v in per_system.values()])
    claims.append(c1)

    # (2) ... and in steady-state error
    c2 = Claim(
        2,
        "The continuous-action policies also reduce the steady-state error.",
        f"on a system: every paper method has a lower mean steady-state error than discrete, "
        f"paired Wilcoxon on the episodes' ss_error, Holm over this table, p < {ALPHA}",
        columns=[("mean ss error", "value"), ("discrete", "baseline_value")],
    )
    pairs = [
        (s, m, "discrete")
        for s in systems
        if "discrete" in present[s]
        for m in summary.loc[summary["system"] == s, "method"]
        if m != "discrete"
    ]
    deciding = {p for p in pairs if p[1] in PAPER_METHODS}
    res = _lower_is_better(c2, episodes, summary, pairs, "ss_error", "mean_ss_error", deciding)
    c2.verdict = _verdict([all(v) for v in res.values()])
    claims.append(c2)

    # (3) Chebyshev avoids the chattering of the grid methods
    c3 = Claim(
        3,
        "The smooth Chebyshev approximation over the action space avoids the chattering of "
        "the grid-based methods at unstable equilibria.",
        f"on a system: chebyshev's mean chattering (final 25 % of the horizon) is lower than "
        f"both discrete's and fine_grid's, paired Wilcoxon, Holm over this table, p < {ALPHA}",
        columns=[("chebyshev chattering", "value"), ("baseline", "baseline_value")],
    )
    pairs = [
        (s, "chebyshev", b)
        for s in systems
        if "chebyshev" in present[s]
        for b in BASELINES
        if b in present[s]
    ]
    res = _lower_is_better(
        c3, episodes, summary, pairs, "chattering", "mean_chattering", set(pairs)
    )
    c3.verdict = _verdict([all(v) and len(v) == len(BASELINES) for v in res.values()])
    claims.append(c3)

    # (4) Chebyshev reaches fine_grid's average reward with far fewer evaluations
    c4 = Claim(
        4,
        "Chebyshev reaches the average reward of the fine grid with far fewer model evaluations.",
        f"on a system: chebyshev's mean average reward lies at or above the lower end of "
        f"fine_grid's 95 % bootstrap CI of the mean, with at most 1/{FEWER_FACTOR:g} of "
        f"fine_grid's evaluations per decision",
        columns=[
            ("chebyshev avg reward", "value"),
            ("fine_grid avg reward", "baseline_value"),
            ("chebyshev evals", "evals"),
            ("fine_grid evals", "baseline_evals"),
        ],
    )
    holds_all = []
    for system in systems:
        if not {"chebyshev", "fine_grid"} <= present[system]:
            continue
        ch, fg = _lookup(summary, system, "chebyshev"), _lookup(summary, system, "fine_grid")
        test = _test_row(tests, system, "chebyshev", "fine_grid")
        ph = float(test["p_holm"]) if test is not None else float("nan")
        reaches = bool(ch["mean_avg_reward"] >= fg["mean_ci_low"])
        fewer = bool(ch["evals_per_decision"] * FEWER_FACTOR <= fg["evals_per_decision"])
        holds = reaches and fewer
        holds_all.append(holds)
        c4.rows.append(
            {
                "system": system,
                "method": "chebyshev",
                "baseline": "fine_grid",
                "value": float(ch["mean_avg_reward"]),
                "baseline_value": float(fg["mean_avg_reward"]),
                "evals": float(ch["evals_per_decision"]),
                "baseline_evals": float(fg["evals_per_decision"]),
                "p_value": float(test["p_value"]) if test is not None else float("nan"),
                "p_holm": ph,
                "holds": holds,
                "decides": True,
            }
        )
    c4.verdict = _verdict(holds_all)
    claims.append(c4)
    for c in claims:
        if c.verdict == "not testable":
            c.note = "The methods this claim is about were not evaluated in this run."
    return claims


def significant(p: float) -> bool:
    return bool(np.isfinite(p) and p < ALPHA)
