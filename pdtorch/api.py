"""The public API: the names ``import pdtorch`` exposes, for the common path in a few lines.

Make a system, a fuzzy grid on it and its V-function (:func:`solve`), derive a policy by
a method's name, evaluate it in closed loop, and read a finished run's tables::

    import pdtorch

    system = pdtorch.make_system("pendulum")
    vf = pdtorch.solve(system, pdtorch.make_grid(system, [40, 41]), epsilon=1e-5)
    x0 = pdtorch.initial_states(system, 10, seed=0)
    table, _ = pdtorch.evaluate(vf, pdtorch.make_method("chebyshev"), x0, horizon=200)

Everything else stays in its module (:mod:`pdtorch.sampling`, :mod:`pdtorch.derivation`, ...).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from . import derivation, systems
from .config.builders import partition_from_grid
from .errors import InputError, UserError
from .evaluation import evaluate
from .fuzzy import FuzzyPartition
from .solver import solve
from .systems.base import System, initial_states

if TYPE_CHECKING:
    import pandas as pd

    from .vfunction import GridVFunction

__all__ = [
    "Run",
    "UserError",
    "evaluate",
    "initial_states",
    "load_vfunction",
    "make_grid",
    "make_method",
    "make_system",
    "read_run",
    "solve",
]


def make_system(name: str, **params) -> System:
    """The registered system ``name`` (see ``pdtorch plugins``) with its constants overridden
    by ``params``, e.g. ``make_system("pendulum", gamma=0.99)``."""
    return systems.make(name, **params)


def make_method(name: str, **params) -> derivation.Method:
    """The registered derivation method ``name`` with ``params``, e.g.
    ``make_method("chebyshev", degree=6)``."""
    return derivation.make(name, **params)


def make_grid(
    system: System, counts: Sequence[int], exponents: Sequence[float] | None = None
) -> FuzzyPartition:
    """The fuzzy grid of ``system``: ``counts[d]`` cores on state dimension ``d`` over the
    system's state bounds, denser near the goal for an exponent above 1 (as a config's
    ``systems.<name>.grid`` of ``{count, exponent}`` entries)."""
    if len(counts) != system.state_dim:
        raise InputError(
            f"make_grid: counts {list(counts)} has {len(counts)} entries, expected one per "
            f"state dimension of {system.name} ({', '.join(system.state_names)})"
        )
    exponents = exponents or [1.0] * len(counts)
    if len(exponents) != len(counts):
        raise InputError(
            f"make_grid: exponents {list(exponents)} has {len(exponents)} entries, expected "
            f"{len(counts)} (one per count)"
        )
    grid = [{"count": c, "exponent": e} for c, e in zip(counts, exponents, strict=True)]
    return partition_from_grid(system, grid, "make_grid")


def load_vfunction(path: str | os.PathLike) -> GridVFunction:
    """The V-function artifact at ``path`` (``vfunction.pt`` or ``vfunction.<rep>.pt`` of a
    run), whichever representation wrote it; a bad file is one
    :class:`~pdtorch.io.ArtifactError` line."""
    from .io import load_artifact
    from .representations import make
    from .vfunction import KIND, VFUNCTION_VERSION

    data = load_artifact(path, KIND, version=VFUNCTION_VERSION)
    return make(str(data.get("representation"))).load(path)


@dataclasses.dataclass(frozen=True)
class Run:
    """A finished run's tables (pandas DataFrames, checked as the stages check them)."""

    episodes: pd.DataFrame  # one row per episode: results/<run>/episodes.csv
    summary: pd.DataFrame  # one row per system x vfunction x method
    tests: pd.DataFrame  # the paired tests


def read_run(results: str | os.PathLike) -> Run:
    """The tables of the run whose results directory is ``results`` (e.g. ``results/quick``);
    a missing, cut or foreign table is one line naming it and the rule that remakes it."""
    from .evaluation import TABLE_COLUMNS
    from .stats import SUMMARY_COLUMNS, TEST_COLUMNS
    from .tables import read_table

    results = Path(results)
    if not results.is_dir():
        raise InputError(f"read_run: {results} is not a directory (expected results/<run>)")
    return Run(
        episodes=read_table(results / "episodes.csv", "episodes", TABLE_COLUMNS),
        summary=read_table(results / "summary.csv", "summary", SUMMARY_COLUMNS),
        tests=read_table(results / "tests.csv", "tests", TEST_COLUMNS),
    )
