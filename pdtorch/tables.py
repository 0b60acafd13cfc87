"""The run's CSV tables, read with the checks of an artifact: one reader for every stage.

``stats`` reads the evaluate jobs' episode tables; ``report`` reads ``episodes.csv``,
``summary.csv``, ``tests.csv``, the gain tables, the Gymnasium table and the trajectories.
Each goes through :func:`read_table` (or :func:`read_trajectories`), which checks, in the order
that names the true cause, and says in one line which file and which rule remakes it:

1. the file exists;
2. it is complete: not empty, its last line ends (a cut file's does not), it parses as CSV,
   no row lacks a value in a key column (a column that names the row, not a metric), and an
   episode table holds, per system, the same initial states ``0 .. n-1`` for every method (a
   file cut at a line end loses the end of its last method's episodes) -- else it is
   *corrupt* and moved aside to ``<name>.corrupt``, as a corrupt artifact is
   (:mod:`pdtorch.io`), so that rerunning Snakemake remakes it;
3. its columns are this pdtorch's -- else it was written by another pdtorch version (or is
   another table), and a workflow job moves it aside to ``<name>.rejected``
   (:func:`pdtorch.io.wrong`);
4. with the reader's ``code``, the code record beside it (``<name>.code.json``, written by
   the table's stage: :func:`pdtorch.io.save_code_sidecar`) names the installed classes --
   else it is stale, and the message names the class whose code changed (moved aside as 3.).
   A sidecar rather than a column: the tables' bytes and columns stay what their readers
   (and a byte-for-byte comparison of two runs' tables) know, and one record covers a
   whole table instead of repeating on every row;
5. its metrics are finite -- a NaN or infinite metric is not corruption but a closed loop that
   went non-finite, which this pdtorch's evaluation refuses (naming the state and step): the
   table is *wrong* and moved aside to ``<name>.rejected`` in a workflow job, like 3.

Whether the tables together hold the config's whole plan is a question about the set of
tables, not about one file, and not this module's.
"""

from __future__ import annotations

import dataclasses
import os
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .io import (
    ArtifactError,
    CodeRecord,
    CorruptArtifactError,
    check_code,
    move_aside,
    read_error,
    remade_by,
    table_code,
    wrong,
)


@dataclasses.dataclass(frozen=True)
class TableKind:
    """What a table of one kind holds and which stage writes it."""

    title: str
    stage: str
    keys: tuple[str, ...]  # columns that have a value in every row
    exact: bool = True  # the columns in order, else at least these
    episodes: bool = False  # one row per (system, vfunction, method, initial_state)
    columns: tuple[str, ...] = ()  # fixed columns; else the reader passes its writer's list
    metrics: tuple[str, ...] = ()  # measured columns, finite in every row


_EPISODE_KEYS = ("system", "method", "vfunction", "initial_state")
_EPISODE_METRICS = ("avg_reward", "discounted_return", "ss_error", "chattering")
KINDS: dict[str, TableKind] = {
    "evaluation": TableKind(
        "episode table",
        "evaluate",
        _EPISODE_KEYS,
        episodes=True,
        metrics=_EPISODE_METRICS,
    ),
    "episodes": TableKind(
        "episode table",
        "stats",
        _EPISODE_KEYS,
        episodes=True,
        metrics=_EPISODE_METRICS,
    ),
    "summary": TableKind(
        "summary table",
        "stats",
        ("system", "method", "vfunction", "n"),
        metrics=("mean_avg_reward",),
    ),
    "tests": TableKind(
        "test table",
        "stats",
        ("system", "outcome", "method", "baseline", "vfunction", "baseline_vfunction", "n"),
    ),
    "gain": TableKind(
        "gain table",
        "gain",
        ("system", "vfunction", "method", "ball_states"),
        exact=False,  # the gain and state columns are named after the system's variables
        columns=("system", "vfunction", "method", "ball_states", "gain_error"),
    ),
    "reference": TableKind(
        "reference table",
        "reference",
        ("system", "initial_state", "discounted_return"),
    ),
    "regret": TableKind(
        "regret table",
        "regret",
        ("system", "vfunction", "method", "initial_state", "regret"),
    ),
    "regret_summary": TableKind(
        "regret summary",
        "regret",
        ("system", "vfunction", "method", "n", "mean_regret"),
    ),
    "gym": TableKind(
        "Gymnasium table",
        "gym_eval",
        ("env_id", "method", "episodes"),
    ),
}


def read_table(
    path: str | os.PathLike,
    kind: str,
    columns: Sequence[str] | None = None,
    *,
    code: CodeRecord | Callable[[pd.DataFrame], CodeRecord | None] | None = None,
) -> pd.DataFrame:
    """The table at ``path``, checked as a table of ``kind`` (a key of :data:`KINDS`) whose
    columns are ``columns``: the writer's list, passed by the reader, which sits above the
    writer in the layers (this module sits below them all); a kind with fixed columns needs
    none. ``code``: the code record the installed classes give the table (or a function of
    the table giving it), compared with the one stored beside it (4. below).

    Raises :class:`~pdtorch.io.ArtifactError` (:class:`~pdtorch.io.CorruptArtifactError` for an
    incomplete file, moved aside) naming ``path`` and the rule that remakes it.
    """
    path = Path(path)
    spec = KINDS[kind]
    remake = remade_by(kind, spec.stage)
    if not path.exists():
        raise ArtifactError(f"{spec.title} {path} does not exist; {remake} makes it")
    try:
        raw = path.read_bytes()
    except OSError as exc:  # an I/O error is not corruption: leave the file alone
        raise ArtifactError(f"cannot read {spec.title} {path}: {exc.strerror or exc}") from None
    if not raw.strip():
        raise _corrupt(path, spec, "the file is empty", remake)
    if not raw.endswith(b"\n"):
        raise _corrupt(path, spec, f"its last line is cut off ({len(raw)} bytes)", remake)
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        cause = " ".join(str(exc).split())[:120]
        raise _corrupt(path, spec, f"not a CSV table ({cause})", remake) from None
    if columns is None and not spec.columns:
        raise TypeError(f"read_table: a {spec.title} needs the columns of its writer")
    expected = list(spec.columns if columns is None else columns)
    found = list(table.columns)
    if (found != expected) if spec.exact else not set(expected) <= set(found):
        raise wrong(
            path,
            f"{path}: columns {found[:8]}{' ...' if len(found) > 8 else ''} are not the "
            f"{spec.title}'s {expected}: written by another pdtorch version, or another file",
            remake,
        )
    empty = table[list(spec.keys)].isna().any(axis=1).to_numpy()
    if empty.any():
        row = int(np.flatnonzero(empty)[0]) + 2  # the file's line: header is line 1
        raise _corrupt(path, spec, f"line {row} lacks a value in a key column", remake)
    if spec.episodes:
        short = _short_episodes(table)
        if short:
            raise _corrupt(path, spec, short, remake)
    if callable(code):
        code = code(table)
    check_code(path, table_code(path), code, spec.title, remake)
    non_finite = _non_finite(table, spec)
    if non_finite:
        raise wrong(path, f"{spec.title} {path}: {non_finite}", remake)
    return table


def _short_episodes(table: pd.DataFrame) -> str | None:
    """Why an episode table is incomplete, or None: per system every (vfunction, method) must
    hold the initial states 0 .. n-1, with the same n."""
    for system, rows in table.groupby("system", sort=False):
        counts = {}
        for (vfunction, method), group in rows.groupby(["vfunction", "method"], sort=False):
            states = np.sort(group["initial_state"].to_numpy())
            if not np.array_equal(states, np.arange(len(states))):
                return f"{system}/{vfunction}/{method} lacks some of its initial states"
            counts[(vfunction, method)] = len(states)
        n = max(counts.values())
        for (vfunction, method), k in counts.items():
            if k != n:
                return (
                    f"{system}/{vfunction}/{method} has {k} episodes, the system's other "
                    f"methods {n}"
                )
    return None


def _non_finite(table: pd.DataFrame, spec: TableKind) -> str | None:
    """The first row with a NaN or infinite metric, described, or None. Not corruption (the
    file is whole): the evaluation that wrote it reached NaN, which this pdtorch's refuses."""
    if not spec.metrics:
        return None
    values = table[list(spec.metrics)].apply(pd.to_numeric, errors="coerce").to_numpy(float)
    bad = ~np.isfinite(values)
    if not bad.any():
        return None
    row, col = (int(i[0]) for i in np.nonzero(bad))
    where = "/".join(str(table[k].iloc[row]) for k in ("system", "vfunction", "method"))
    if "initial_state" in table:
        where += f", initial state {table['initial_state'].iloc[row]}"
    metric = spec.metrics[col]
    raw = table[metric].iloc[row]
    shown = "empty, i.e. NaN" if pd.isna(raw) else str(raw)  # NaN is written as an empty cell
    return (
        f"line {row + 2} ({where}) holds a non-finite {metric} ({shown}), "
        f"from a closed loop that reached NaN or infinity (this pdtorch's evaluate job fails "
        f"there instead, naming the state and step)"
    )


def read_trajectories(
    path: str | os.PathLike, *, code: CodeRecord | None = None
) -> dict[str, np.ndarray]:
    """The arrays of an evaluate job's ``.npz`` trajectories, checked as an artifact (with
    ``code``: against the code record its job wrote beside it and its table)."""
    path = Path(path)
    remake = remade_by("trajectories", "evaluate")
    if not path.exists():
        raise ArtifactError(f"trajectories {path} do not exist; {remake} makes them")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except OSError:
        failed = read_error(path)
        if failed is not None:  # an I/O error is not corruption: leave the file alone
            raise ArtifactError(f"cannot read trajectories {path}: {failed}") from None
        arrays = None  # the content's (a cut file), not the disk's
    except (ValueError, EOFError, KeyError, zipfile.BadZipFile):
        arrays = None
    if arrays is None or "states" not in arrays:
        size = path.stat().st_size
        moved = move_aside(path, ".corrupt", remake)
        raise CorruptArtifactError(
            f"trajectories {path} are corrupt: not a complete .npz file, {size} bytes; {moved}"
        )
    check_code(path, table_code(path), code, "trajectories", remake)
    return arrays


def _corrupt(path: Path, spec: TableKind, what: str, remake: str) -> CorruptArtifactError:
    return CorruptArtifactError(
        f"{spec.title} {path} is corrupt: {what}; {move_aside(path, '.corrupt', remake)}"
    )
