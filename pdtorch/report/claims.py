"""The paper's claims, checked one by one against a run's tables.

Every verdict is computed here from ``summary.csv``, ``tests.csv`` and ``episodes.csv``;
nothing is hard-coded. A claim is checked per evaluated system and is

- *reproduced* when it holds on every evaluated system,
- *partly reproduced (k of n systems)* when it holds on some,
- *not reproduced* when it holds on none of the systems where it could be checked,
- *not testable* when on no system every method it is about was run (a system missing one of
  them is listed as not testable and counts as not holding), or
- *not testable (underpowered: n = 8, smallest p = 0.1)* when on no system a significant
  result is reachable at all: with n pairs and m comparisons in a Holm family the smallest
  adjusted p is ``m * 2 / 2**n`` (every difference of one sign), and if that is at least
  ``ALPHA`` no policy could pass or fail the claim there (such a system, too, counts as not
  holding when others decide).

The paper's continuous-action methods are ``fine_grid`` (Alg. 1) and ``chebyshev`` (§3.3);
the other continuous methods are listed for context but do not decide the verdicts.

One rule for every claim: a comparison is *significant* when its Holm-corrected p-value in
``tests.csv`` is below ``ALPHA`` (two-sided exact paired Wilcoxon signed-rank test; one Holm
family per system and outcome, each pair of methods once), and its *direction* is the sign of
the Hodges-Lehmann shift of the paired differences (the estimate that goes with that test).
A row whose mean difference has the other sign is flagged (``disagrees``) and named in the
claim's note: there the mean and the median-type shift tell different stories, and the
criterion says that the shift decides. A comparison whose shift lies within the outcome's
practical-equivalence floor (``tests.csv``'s ``floor`` and ``equal``, config ``stats.floors``)
is *equal*: it holds for no directional claim, whatever its p-value, and is named in the note.
Claim 4 is an equivalence claim: the two one-sided exact signed-rank tests (TOST) of the paired
differences chebyshev - fine_grid against a margin of ``margin`` x |fine_grid's mean|, each at
``ALPHA``, plus the ratio of model evaluations per decision.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import pandas as pd

from .. import plan
from ..stats import BASELINES, REFERENCE, find_test, tost_paired
from .verdicts import (  # noqa: F401 - ALPHA, VERDICTS and verdict are the claims' API too
    ALPHA,
    FEWER_FACTOR,
    PAPER_METHODS,
    VERDICTS,
    Claim,
    claim_row,
    holm_floor,
    lookup_summary,
    paired_values,
    significant,
    verdict,
)


def _directional(
    claim: Claim,
    view: _View,
    pairs: list[tuple[str, str, str, bool]],
    outcome: str,
    summary_column: str,
    sign: float,
) -> dict[str, list[bool]]:
    """Rows for (system, method, baseline, decides): holds when ``sign * hl_shift > 0`` and the
    Holm-corrected p < ALPHA (``sign`` = +1: higher is better, -1: lower is better). A system
    whose Holm family cannot reach ALPHA goes to ``claim.underpowered`` and not into the
    result (its rows are shown all the same)."""
    per_system: dict[str, list[bool]] = {}
    for system, method, baseline, decides in pairs:
        n, floor = holm_floor(view.tests, system, outcome, view.vfunction)
        blocked = floor >= ALPHA
        if blocked:
            claim.underpowered[system] = (n, floor)
        t = find_test(view.tests, system, method, baseline, outcome, view.vfunction)
        m = lookup_summary(view.summary, system, method, view.vfunction)
        b = lookup_summary(view.summary, system, baseline, view.vfunction)
        hl = float(t["hl_shift"]) if t else float("nan")
        ph = float(t["p_holm"]) if t else float("nan")
        p = float(t["p_value"]) if t else float("nan")
        # inside the practical-equivalence floor the two are equal: neither better nor worse
        equal = bool(t["equal"]) if t and "equal" in t else False
        holds = bool(sign * hl > 0 and significant(ph) and not equal)
        if decides and not blocked:
            per_system.setdefault(system, []).append(holds)
        md = float(t["mean_diff"]) if t else float("nan")
        claim.rows.append(
            claim_row(system, method, baseline, m[summary_column], b[summary_column], t,
                 p_value=p, p_holm=ph, holds=holds, decides=decides,
                 floor=float(t["floor"]) if t and "floor" in t else float("nan"),
                 equal="yes" if equal else "no",
                 disagrees=bool(md * hl < 0))  # the mean and the HL shift differ in sign
        )  # fmt: skip
    return per_system


_EFFECT_COLUMNS = [
    ("mean diff [CI]", "mean_diff"),
    ("HL shift", "hl_shift"),
    ("p", "p_value"),
    ("p (Holm)", "p_holm"),
    ("floor", "floor"),
    ("equal", "equal"),
]

DIRECTION = (
    "the Hodges–Lehmann shift of the paired differences decides the direction (not the mean; "
    "a row where the mean difference has the other sign is flagged ⚑), the Holm-corrected "
    f"exact paired Wilcoxon test (p < {ALPHA}) the significance; a shift within the outcome's "
    f"practical-equivalence floor (stats.floors) is equal, neither better nor worse; a system "
    f"where no comparison can reach p < {ALPHA} is underpowered, not a failure"
)


@dataclasses.dataclass
class _View:
    """The tables of one representation, and per system the methods run there (in order)."""

    summary: pd.DataFrame
    tests: pd.DataFrame
    episodes: pd.DataFrame
    systems: Sequence[str]
    vfunction: str

    def __post_init__(self):
        if "vfunction" in self.summary:
            self.summary = self.summary[self.summary["vfunction"] == self.vfunction]
        sel = {s: self.summary["system"] == s for s in self.systems}
        self.order = {s: list(self.summary.loc[sel[s], "method"]) for s in self.systems}
        self.present = {s: set(self.order[s]) for s in self.systems}

    def testable(self, claim: Claim, needed: set[str]) -> dict[str, bool | None]:
        """The systems where every method in ``needed`` ran; the others are listed on the
        claim (untestable, with the missing methods) and map to None."""
        per_system: dict[str, bool | None] = {}
        for s in self.systems:
            if not needed <= self.present[s]:
                per_system[s] = None
                claim.untestable.append(s)
                claim.missing[s] = sorted(needed - self.present[s])
        return per_system

    def decide(self, claim: Claim, pairs, outcome: str, column: str, sign: float) -> None:
        """The verdict: on a testable system, every deciding pair holds."""
        per_system: dict[str, bool | None] = dict.fromkeys(claim.untestable)
        for s, holds in _directional(claim, self, pairs, outcome, column, sign).items():
            per_system[s] = all(holds)
        claim.verdict = verdict({s: per_system.get(s) for s in self.systems}, claim.underpowered)


def _vs_discrete(view: _View, claim: Claim, outcome: str, column: str, sign: float, label: str):
    """Claims 1 and 2: every paper method better than discrete (the others for context)."""
    view.testable(claim, {"discrete", *PAPER_METHODS})
    pairs = [
        (s, m, "discrete", m in PAPER_METHODS)
        for s in view.systems
        if s not in claim.untestable
        for m in view.order[s]
        if m != "discrete"
    ]
    claim.columns = [(label, "value"), ("discrete", "baseline_value"), *_EFFECT_COLUMNS]
    view.decide(claim, pairs, outcome, column, sign)
    return claim


def claim_1(view: _View) -> Claim:
    """(1) continuous methods beat discrete in average reward."""
    claim = Claim(
        1,
        "Continuous-action policies derived from the discrete-action V-function beat the "
        "discrete policy (eq. 4) in average reward.",
        f"on a system: every paper method ({', '.join(PAPER_METHODS)}) has a higher average "
        f"reward than discrete; {DIRECTION}",
    )
    return _vs_discrete(view, claim, "avg_reward", "mean_avg_reward", 1.0, "mean avg reward")


def claim_2(view: _View) -> Claim:
    """(2) ... and in steady-state error."""
    claim = Claim(
        2,
        "The continuous-action policies also reduce the steady-state error.",
        f"on a system: every paper method has a lower steady-state error than discrete; "
        f"{DIRECTION}",
    )
    return _vs_discrete(view, claim, "ss_error", "mean_ss_error", -1.0, "mean ss error")


def claim_3(view: _View) -> Claim:
    """(3) Chebyshev avoids the chattering of the grid methods."""
    claim = Claim(
        3,
        "The smooth Chebyshev approximation over the action space avoids the chattering of "
        "the grid-based methods at unstable equilibria.",
        f"on a system: chebyshev's chattering (final 25 % of the horizon) is lower than both "
        f"discrete's and fine_grid's; {DIRECTION}",
        columns=[("chebyshev chattering", "value"), ("baseline", "baseline_value"),
                 *_EFFECT_COLUMNS],
    )  # fmt: skip
    view.testable(claim, {"chebyshev", *BASELINES})
    pairs = [
        (s, "chebyshev", b, True) for s in view.systems if s not in claim.untestable
        for b in BASELINES
    ]  # fmt: skip
    view.decide(claim, pairs, "chattering", "mean_chattering", -1.0)
    return claim


def claim_4(view: _View, margin: float, confidence: float) -> Claim:
    """(4) Chebyshev reaches fine_grid's average reward with far fewer evaluations."""
    claim = Claim(
        4,
        "Chebyshev reaches the average reward of the fine grid with far fewer model evaluations.",
        f"on a system: chebyshev's average reward is equivalent to fine_grid's - the two "
        f"one-sided exact paired Wilcoxon signed-rank tests (TOST) of the per-initial-state "
        f"differences chebyshev − fine_grid against the margin ±δ, δ = {margin:g} × |fine_grid's "
        f"mean|, both reject at α = {ALPHA} - and chebyshev uses at most 1/{FEWER_FACTOR:g} of "
        f"fine_grid's model evaluations per decision",
        columns=[
            ("chebyshev avg reward", "value"),
            ("fine_grid avg reward", "baseline_value"),
            (f"mean diff [{confidence * 100:g} % CI]", "mean_diff"),
            ("HL shift", "hl_shift"),
            ("margin δ", "margin"),
            ("p (TOST)", "p_tost"),
            ("equivalent", "equivalent"),
            ("discrete equivalent too", "control_equivalent"),
            ("evals ratio", "evals_ratio"),
        ],
    )
    per_system = view.testable(claim, {"chebyshev", "fine_grid"})
    uninformative = []  # systems where the margin accepts discrete as well
    for system in (s for s in view.systems if s not in claim.untestable):
        ch = lookup_summary(view.summary, system, "chebyshev", view.vfunction)
        fg = lookup_summary(view.summary, system, "fine_grid", view.vfunction)
        t = find_test(view.tests, system, "chebyshev", "fine_grid", "avg_reward", view.vfunction)

        def differences(method: str, system=system):
            x, y = paired_values(
                view.episodes, system, method, "fine_grid", "avg_reward", view.vfunction
            )
            return x - y

        delta = margin * abs(float(fg["mean_avg_reward"]))
        diff = differences("chebyshev")
        if delta > 0 and len(diff):
            p_low, p_high, p_tost = tost_paired(diff, delta)
        else:  # a zero mean leaves no relative margin: equivalence cannot be shown
            p_low = p_high = p_tost = float("nan")
        equivalent = significant(p_tost)
        # the control: the same TOST for discrete, which claim 1 says is worse. If the margin
        # accepts it too, equivalence at this margin says little on this system (reported,
        # not a criterion)
        control = "–"
        if "discrete" in view.present[system] and delta > 0:
            control = "yes" if significant(tost_paired(differences("discrete"), delta)[2]) else "no"
            if control == "yes":
                uninformative.append(system)
        ratio = float(ch["evals_per_decision"]) / float(fg["evals_per_decision"])
        holds = bool(equivalent and ratio * FEWER_FACTOR <= 1.0)
        floor = 2.0 ** -len(diff)  # each one-sided exact test's smallest p
        if floor >= ALPHA:
            claim.underpowered[system] = (len(diff), floor)
        per_system[system] = None if floor >= ALPHA else holds
        claim.rows.append(
            claim_row(system, "chebyshev", "fine_grid", ch["mean_avg_reward"],
                 fg["mean_avg_reward"], t, margin=delta, p_low=p_low, p_high=p_high, p_tost=p_tost,
                 equivalent="yes" if equivalent else "no", control_equivalent=control,
                 evals=float(ch["evals_per_decision"]),
                 baseline_evals=float(fg["evals_per_decision"]), evals_ratio=ratio,
                 holds=holds, decides=True)
        )  # fmt: skip
    claim.verdict = verdict({s: per_system[s] for s in view.systems}, claim.underpowered)
    _note(claim)
    if uninformative:
        claim.note = " ".join(
            filter(
                None,
                [
                    claim.note,
                    f"On {', '.join(uninformative)} the margin δ accepts discrete as equivalent "
                    f"to fine_grid too: there every method lies within δ, so equivalence at "
                    f"this margin says little (a smaller stats.equivalence_margin separates "
                    f"them).",
                ],
            )
        )
    return claim


def _note(claim: Claim) -> None:
    """The note on what could not be tested, and on the rows the HL shift decides against
    the mean."""
    notes = []
    if claim.verdict == "not testable":
        notes.append("The methods this claim is about were not all evaluated in this run.")
    elif claim.untestable:
        notes.append(
            f"Not testable on {', '.join(claim.untestable)} (a method it is about was not run "
            f"there); counted as not holding."
        )
    if claim.underpowered:
        where = ", ".join(f"{s} (n = {n}, smallest p = {p:.2g})"
                          for s, (n, p) in claim.underpowered.items())  # fmt: skip
        counted = "" if claim.verdict.startswith("not testable") else " Counted as not holding."
        notes.append(
            f"Underpowered on {where}: no comparison there can reach p < {ALPHA}, whatever the "
            f"policies do; more initial states (evaluation.initial_states) make it "
            f"testable.{counted}"
        )
    equal = [f"{r['system']}: {r['method']} vs {r['baseline']}" for r in claim.rows
             if r.get("equal") == "yes" and r.get("decides")]  # fmt: skip
    if equal:
        notes.append(
            f"Equal within the practical-equivalence floor (|HL shift| ≤ floor, stats.floors): "
            f"{', '.join(equal)}; such a difference is below any practical meaning and decides "
            f"neither way (the claim does not hold there)."
        )
    flagged = [f"{r['system']}: {r['method']}" for r in claim.rows
               if r.get("disagrees") and r.get("decides")]  # fmt: skip
    if flagged:
        notes.append(
            f"⚑ {', '.join(flagged)}: the mean difference and the Hodges–Lehmann shift disagree "
            f"in sign; the shift decides (most initial states move one way, a few large "
            f"differences pull the mean the other)."
        )
    claim.note = " ".join(notes)


def _with_regret(claim: Claim, regret: pd.DataFrame | None, vfunction: str) -> None:
    """Regret beside the relative comparison (claims 1 and 4): each row gets the mean regret
    of its method and baseline (``pdtorch.regret``, where the system has a reference), and a
    system where the claim holds while every method compared there is within the
    reference's certified tolerance is *vacuous here*: it counts as not holding, and when no
    other system decides, the verdict is ``vacuous here``."""
    if regret is None or regret.empty:
        return
    table = regret[regret["vfunction"] == vfunction].set_index(["system", "method"])
    claim.columns = [*claim.columns, ("regret", "regret"), ("baseline regret", "baseline_regret")]
    per_system: dict[str, bool | None] = {}
    unresolved: dict[str, bool] = {}
    for row in claim.rows:
        system = row["system"]
        for key, method in (("regret", row["method"]), ("baseline_regret", row["baseline"])):
            hit = (system, method) in table.index
            row[key] = float(table.loc[(system, method), "mean_regret"]) if hit else float("nan")
            if row.get("decides"):
                within = hit and not bool(table.loc[(system, method), "resolved"])
                unresolved[system] = unresolved.get(system, True) and within
        if row.get("decides") and system not in claim.underpowered:
            per_system[system] = per_system.get(system, True) and bool(row["holds"])
    vacuous = [s for s, holds in per_system.items() if holds and unresolved.get(s)]
    if not vacuous:
        return
    claim.vacuous = vacuous
    decided = {s: (None if s in vacuous else v) for s, v in per_system.items()}
    others = dict.fromkeys([*claim.untestable, *claim.underpowered])
    result = verdict({**decided, **others}, claim.underpowered)
    claim.verdict = "vacuous here" if result.startswith("not testable") else result
    tol = {
        s: float(
            regret[(regret["system"] == s) & (regret["vfunction"] == vfunction)]["tolerance"].iloc[
                0
            ]
        )
        for s in vacuous
    }
    where = ", ".join(f"{s} (±{tol[s]:.3g})" for s in vacuous)
    claim.note = " ".join(
        filter(
            None,
            [
                claim.note,
                f"Vacuous here on {where}: the claim holds, but every method it compares has a "
                f"mean regret within the reference optimum's certified tolerance, so the "
                f"comparison cannot tell the methods from the optimum (counted as not holding).",
            ],
        )
    )


def check_claims(
    summary: pd.DataFrame,
    tests: pd.DataFrame,
    episodes: pd.DataFrame,
    systems: Sequence[str],
    *,
    margin: float,
    confidence: float,
    vfunction: str = REFERENCE,
    regret: pd.DataFrame | None = None,
) -> list[Claim]:
    """The four claims of the paper, each with its verdict and the numbers behind it.

    ``margin``: claim 4's equivalence margin as a fraction of |fine_grid's mean average reward|;
    ``confidence``: the level of the bootstrap CIs in ``tests.csv`` (for the labels). Both
    come from the run config's ``stats`` block (``equivalence_margin``, ``confidence``).
    ``vfunction``: the representation the claims are checked on (its rows of the tables, its
    own test families); a system where a method a claim needs is missing is listed in the
    claim's ``missing`` (system -> those methods). ``regret``: the regret summary
    (``pdtorch.regret``), shown beside claims 1 and 4 (see :func:`_with_regret`).
    """
    view = _View(summary, tests, episodes, systems, vfunction)
    claims = [claim_1(view), claim_2(view), claim_3(view)]
    for claim in claims:
        _note(claim)
    claims.append(claim_4(view, margin, confidence))
    for claim in (claims[0], claims[3]):
        _with_regret(claim, regret, vfunction)
    return claims


def representation_claims(
    config: dict,
    systems: Sequence[str],
    summary: pd.DataFrame | None,
    tests: pd.DataFrame,
    episodes: pd.DataFrame,
    *,
    margin: float,
    confidence: float,
) -> list[dict]:
    """The claims re-checked on every representation in ``summary`` (those but multilinear),
    over the ``systems`` that evaluate it: ``[{"vfunction", "systems", "claims"}]``."""
    out = []
    for rep in dict.fromkeys(summary["vfunction"]) if summary is not None else []:
        on = [s for s in systems if rep in plan.representations(config, s)]
        claims = check_claims(
            summary, tests, episodes, on, margin=margin, confidence=confidence, vfunction=rep
        )
        out.append({"vfunction": rep, "systems": on, "claims": claims})
    return out
