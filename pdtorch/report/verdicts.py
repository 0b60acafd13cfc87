"""The verdict rules shared by every claim: the verdict of per-system results, the smallest p a
Holm family allows, and the rows of a claim table (``pdtorch.report.claims`` checks the claims
themselves)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from ..stats import REFERENCE

ALPHA = 0.05
PAPER_METHODS = ("fine_grid", "chebyshev")
FEWER_FACTOR = 10.0  # "far fewer evaluations": at most a tenth of fine_grid's
VERDICTS = ("reproduced", "partly reproduced", "not reproduced", "not testable", "vacuous here")


@dataclasses.dataclass
class Claim:
    """One claim: its statement, verdict, the criterion, and the numbers behind it."""

    number: int
    statement: str
    criterion: str
    verdict: str = "not testable"
    rows: list[dict] = dataclasses.field(default_factory=list)
    columns: list[tuple[str, str]] = dataclasses.field(default_factory=list)
    untestable: list[str] = dataclasses.field(default_factory=list)
    missing: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    # system -> (pairs n, smallest reachable p) where no comparison can be significant
    underpowered: dict[str, tuple[int, float]] = dataclasses.field(default_factory=dict)
    # systems where the claim holds while every method it compares has a mean regret within
    # the reference optimum's certified tolerance (pdtorch.regret): counted as not holding
    vacuous: list[str] = dataclasses.field(default_factory=list)
    note: str = ""

    @property
    def css(self) -> str:
        return self.verdict.split(" (")[0].replace(" ", "-")


def verdict(
    per_system: dict[str, bool | None], underpowered: dict[str, tuple[int, float]] | None = None
) -> str:
    """The verdict from per-system results (``None``: not testable on that system;
    ``underpowered``: those of them where no result could be significant, with n and the
    smallest reachable p)."""
    tested = [v for v in per_system.values() if v is not None]
    if not tested and underpowered:
        ns = sorted({n for n, _ in underpowered.values()})
        floor = min(p for _, p in underpowered.values())
        return (
            f"not testable (underpowered: n = {', '.join(map(str, ns))}, smallest p = {floor:.2g})"
        )
    if not tested:
        return "not testable"
    k, n = sum(tested), len(per_system)
    if k == n:
        return "reproduced"
    if k == 0:
        return "not reproduced"
    return f"partly reproduced ({k} of {n} systems)"


def lookup_summary(
    summary: pd.DataFrame, system: str, method: str, vfunction: str = REFERENCE
) -> pd.Series | None:
    sel = (summary["system"] == system) & (summary["method"] == method)
    if "vfunction" in summary:
        sel &= summary["vfunction"] == vfunction
    row = summary[sel]
    return None if row.empty else row.iloc[0]


def paired_values(
    episodes: pd.DataFrame, system: str, a: str, b: str, column: str, vfunction: str = REFERENCE
):
    """Paired values of ``column`` of methods ``a`` and ``b`` on ``system`` (by initial state)."""
    sel = episodes[episodes["system"] == system]
    if "vfunction" in sel:
        sel = sel[sel["vfunction"] == vfunction]
    x = sel[sel["method"] == a].set_index("initial_state")[column]
    y = sel[sel["method"] == b].set_index("initial_state")[column]
    both = pd.concat([x.rename("x"), y.rename("y")], axis=1, join="inner").sort_index()
    return both["x"].to_numpy(float), both["y"].to_numpy(float)


def claim_row(system, method, baseline, value, baseline_value, t, **more) -> dict:
    """A claim table row: the two values, the paired test ``t`` (None: not run), ``more``."""
    nan = float("nan")
    effects = ("mean_diff", "mean_diff_ci_low", "mean_diff_ci_high", "hl_shift")
    row = {"system": system, "method": method, "baseline": baseline}
    row |= {"value": float(value), "baseline_value": float(baseline_value)}
    return row | {k: float(t[k]) if t else nan for k in effects} | more


def holm_floor(
    tests: pd.DataFrame, system: str, outcome: str, vfunction: str = REFERENCE
) -> tuple[int, float]:
    """``(n, floor)``: the pairs of the (system, representation, outcome) Holm family and the
    smallest Holm-adjusted p it allows, ``min(1, m * 2 / 2**n)`` for m comparisons."""
    fam = tests[(tests["system"] == system) & (tests["outcome"] == outcome)]
    if "vfunction" in fam:
        fam = fam[(fam["vfunction"] == vfunction) & (fam["baseline_vfunction"] == vfunction)]
    if fam.empty:
        return 0, 1.0
    n = int(fam["n"].max())
    return n, min(1.0, len(fam) * 2.0 ** (1 - n))


def significant(p: float) -> bool:
    return bool(np.isfinite(p) and p < ALPHA)
