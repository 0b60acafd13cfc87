"""The report's lead for systems the paper never studied: every method against the baselines.

The paper's claims are about its systems: pdtorch's built-in models (the paper's pendulum,
double pendulum and 3-D mountain car, their variants and Gymnasium mirrors). A system whose
model is a plugin's is not one of them, so no claim is checked on it and no *not reproduced*
verdict is shown for it; instead the report leads with its comparison: every method against
``discrete`` and ``fine_grid`` on every outcome, read from the same paired tests
(``tests.csv``: exact Wilcoxon, Holm per system and outcome, the Hodges-Lehmann shift for the
direction, the practical-equivalence floor for *equal*), the user's own (plugin) methods first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .. import derivation, systems
from ..config import builders
from ..stats import BASELINES, OUTCOMES, find_test
from .tables import number
from .verdicts import significant

if TYPE_CHECKING:
    from .inputs import Inputs

# +1: higher is better, -1: lower is better
SIGN = {"avg_reward": 1.0, "ss_error": -1.0, "chattering": -1.0}
LABEL = {
    "avg_reward": "average reward",
    "ss_error": "steady-state error",
    "chattering": "chattering",
}


def is_paper_system(config: dict[str, Any], system: str) -> bool:
    """Whether ``systems.<system>`` runs a built-in model (one the paper's claims are about)."""
    model = (config["systems"][system] or {}).get("model") or system
    registry = systems.REGISTRY
    return model in registry.builtins and registry.get(model) is registry.builtins[model]


def paper_systems(config: dict[str, Any], names: Sequence[str]) -> list[str]:
    return [s for s in names if is_paper_system(config, s)]


def user_methods(config: dict[str, Any]) -> list[str]:
    """The config's methods whose registered class is not a built-in (config order)."""
    out = []
    for name, entry in (config.get("methods") or {}).items():
        registered, _ = builders.split_method(name, entry)
        registry = derivation.REGISTRY
        if registry.get(registered) is not registry.builtins.get(registered):
            out.append(name)
    return out


def verdict(t: dict | None, outcome: str) -> dict:
    """One comparison's cell: ``better``, ``worse``, ``equal`` (within the floor) or
    ``no significant difference``, with the HL shift and the Holm-corrected p."""
    if t is None:
        return {"word": "–", "css": "muted", "hl": None, "p": None}
    if bool(t.get("equal", False)):
        word, css = "equal", "equal"
    elif significant(float(t["p_holm"])):
        better = SIGN[outcome] * float(t["hl_shift"]) > 0
        word, css = ("better", "yes") if better else ("worse", "no")
    else:
        word, css = "no significant difference", "muted"
    return {
        "word": word,
        "css": css,
        "hl": number(t["hl_shift"], "hl_shift", digits=3),
        "p": number(t["p_holm"], "p_holm", digits=2),
        "floor": float(t.get("floor", float("nan"))),
    }


def section(inputs: Inputs) -> list[dict]:
    """Per evaluated system the paper did not study: its methods (the user's first), each
    against every present baseline, one verdict cell per outcome."""
    config = inputs.config
    mine = user_methods(config)
    out = []
    for system in inputs.eval_systems:
        if is_paper_system(config, system):
            continue
        present = list(inputs.summary.loc[inputs.summary["system"] == system, "method"])
        ordered = [m for m in mine if m in present] + [m for m in present if m not in mine]
        rows = []
        for method in ordered:
            for baseline in BASELINES:
                if baseline == method or baseline not in present:
                    continue
                if method in BASELINES and BASELINES.index(method) < BASELINES.index(baseline):
                    continue  # the two baselines once: fine_grid vs discrete
                cells = {
                    o: verdict(find_test(inputs.tests, system, method, baseline, o), o)
                    for o in OUTCOMES
                }
                rows.append(
                    {"method": method, "baseline": baseline, "mine": method in mine,
                     "cells": cells}
                )  # fmt: skip
        model = (config["systems"][system] or {}).get("model") or system
        out.append(
            {
                "system": system,
                "origin": systems.REGISTRY.origins.get(model, "?"),
                "rows": rows,
                "mine": [m for m in mine if m in present],
            }
        )
    return out
