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

from . import plan
from .errors import InputError


def planned_evaluations(config: dict[str, Any]) -> dict[tuple[str, str, str], int]:
    """``(system, representation, method)`` of every evaluate job (:func:`pdtorch.plan.evaluations`)
    -> its number of episodes (``evaluation.initial_states``), in the plan's order."""
    return {
        tuple(job): int(config["systems"][job.system]["evaluation"]["initial_states"])
        for job in plan.evaluations(config)
    }


def table_path(results: str | Path, system: str, representation: str, method: str) -> Path:
    """Where the evaluate job of ``(system, representation, method)`` writes its table."""
    return plan.Layout.at(results).evaluation(system, representation, method)


def _names(keys: Iterable[tuple[str, str, str]], limit: int = 6) -> str:
    keys = list(keys)
    shown = ", ".join("/".join(k) for k in keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def check_plan(config: dict[str, Any], episodes: pd.DataFrame, *, what: str, remedy: str) -> None:
    """Raise :class:`InputError` unless ``episodes`` (columns system, vfunction, method,
    initial_state) holds exactly the config's planned evaluations, each with all its initial
    states. ``what`` names the input in the message; ``remedy`` says how to fix it."""
    planned = planned_evaluations(config)
    counts = episodes.groupby(["system", "vfunction", "method"], sort=False).size()
    found = {tuple(map(str, key)): int(n) for key, n in counts.items()}
    missing = [key for key in planned if key not in found]
    extra = [key for key in found if key not in planned]
    short = [key for key in planned if key in found and found[key] != planned[key]]
    problems = []
    if missing:
        layout = plan.Layout.of(config)
        paths = ", ".join(str(layout.evaluation(*key)) for key in missing[:3])
        problems.append(
            f"{len(missing)} of the config's {len(planned)} evaluations are missing: "
            f"{_names(missing)} ({paths}{', ...' if len(missing) > 3 else ''})"
        )
    if extra:
        problems.append(f"{len(extra)} are not in the config's plan: {_names(extra)}")
    if short:
        problems.append(
            "wrong episode counts: "
            + ", ".join(f"{'/'.join(k)} has {found[k]} of {planned[k]}" for k in short[:6])
        )
    if problems:
        raise InputError(
            f"{what} do not match the config's plan (run {config['run']}, system/vfunction/"
            f"method): {'; '.join(problems)}; {remedy}"
        )


# what the README's stats command and the workflow give: every table of the run
EVERY_TABLE = "results/{run}/*/eval/*.csv results/{run}/*/eval/*/*.csv"
