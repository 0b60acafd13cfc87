"""Whether a run's episode tables are the config's plan: every evaluation, each once, complete.

``pdtorch stats`` and ``pdtorch report`` refuse a set of tables that is not exactly what the
config's evaluate jobs make (a shell glob that misses ``eval/<rep>/*.csv``, a table of
another config, a truncated one), naming what is missing, so that a partial run never becomes
a report that looks complete.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from . import config as cfg
from .errors import InputError

REFERENCE = "multilinear"  # its tables keep the paper's paths, eval/<method>.csv


def planned_evaluations(config: dict[str, Any]) -> dict[tuple[str, str, str], int]:
    """``(system, representation, method)`` of every evaluate job -> its number of episodes
    (``evaluation.initial_states``), in the config's order: the Snakefile's evaluations."""
    plan = {}
    for name, entry in config["systems"].items():
        evaluation = entry.get("evaluation")
        if not evaluation:
            continue
        for rep in entry.get("representations") or {REFERENCE: {}}:
            for method in cfg.representation_methods(config, name, rep):
                plan[(name, rep, method)] = int(evaluation["initial_states"])
    return plan


def table_path(results: str | Path, system: str, representation: str, method: str) -> Path:
    """Where the evaluate job of ``(system, representation, method)`` writes its table."""
    sub = f"{method}.csv" if representation == REFERENCE else f"{representation}/{method}.csv"
    return Path(results) / system / "eval" / sub


def _names(keys: Iterable[tuple[str, str, str]], limit: int = 6) -> str:
    keys = list(keys)
    shown = ", ".join("/".join(k) for k in keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def check_plan(config: dict[str, Any], episodes: pd.DataFrame, *, what: str, remedy: str) -> None:
    """Raise :class:`InputError` unless ``episodes`` (columns system, vfunction, method,
    initial_state) holds exactly the config's planned evaluations, each with all its initial
    states. ``what`` names the input in the message; ``remedy`` says how to fix it."""
    plan = planned_evaluations(config)
    counts = episodes.groupby(["system", "vfunction", "method"], sort=False).size()
    found = {tuple(map(str, key)): int(n) for key, n in counts.items()}
    missing = [key for key in plan if key not in found]
    extra = [key for key in found if key not in plan]
    short = [key for key in plan if key in found and found[key] != plan[key]]
    problems = []
    if missing:
        results = Path("results") / str(config["run"])
        paths = ", ".join(str(table_path(results, *key)) for key in missing[:3])
        problems.append(
            f"{len(missing)} of the config's {len(plan)} evaluations are missing: "
            f"{_names(missing)} ({paths}{', ...' if len(missing) > 3 else ''})"
        )
    if extra:
        problems.append(f"{len(extra)} are not in the config's plan: {_names(extra)}")
    if short:
        problems.append(
            "wrong episode counts: "
            + ", ".join(f"{'/'.join(k)} has {found[k]} of {plan[k]}" for k in short[:6])
        )
    if problems:
        raise InputError(
            f"{what} do not match the config's plan (run {config['run']}, system/vfunction/"
            f"method): {'; '.join(problems)}; {remedy}"
        )


# what the README's stats command and the workflow give: every table of the run
EVERY_TABLE = "results/{run}/*/eval/*.csv results/{run}/*/eval/*/*.csv"
