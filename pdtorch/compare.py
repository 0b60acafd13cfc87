"""The first difference between a job's recorded output and its re-execution's.

Tables (``.csv``) are compared cell for cell as the text written, which is byte for byte but
for the timing columns (:func:`timing`); JSON summaries key for key; artifacts (``.pt``)
and trajectories (``.npz``) tensor for tensor, bit for bit (NaN equal to NaN); anything else
byte for byte. Each function returns None when the two are the same, else one phrase naming
where they differ with both values (the run's first).
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch

# Measured durations and memory peaks: they differ from run to run by nature, not by a
# changed result.
_TIMING = re.compile(
    r"(^|_)(ms_per_decision|wall_time|wall_time_s|seconds|time|time_s)$|(^|_)(peak_|max_)?rss"
)


def timing(name: str) -> bool:
    """Whether a column or key holds a measurement of the run itself: a duration
    (``ms_per_decision``, ``*_seconds``, ``wall_time``, ``*_time`` ...) or a memory peak
    (``peak_rss_bytes``, ``max_rss`` ...), left out of the comparison."""
    return bool(_TIMING.search(str(name)))


def first_difference(recorded: Path, remade: Path) -> str | None:
    """Where ``remade`` first differs from ``recorded`` (None: the same)."""
    if recorded.is_dir() or remade.is_dir():
        return _directories(recorded, remade)
    if not remade.exists():
        return "not written by the re-execution"
    suffix = recorded.suffix
    if suffix == ".csv":
        return tables(recorded, remade)
    if suffix == ".json":
        return jsons(recorded, remade)
    if suffix == ".pt":
        return artifacts(recorded, remade)
    if suffix == ".npz":
        return arrays(recorded, remade)
    return None if recorded.read_bytes() == remade.read_bytes() else "the bytes differ"


def _directories(recorded: Path, remade: Path) -> str | None:
    names = {p.relative_to(recorded).as_posix() for p in recorded.rglob("*") if p.is_file()}
    new = {p.relative_to(remade).as_posix() for p in remade.rglob("*") if p.is_file()}
    if names != new:
        only = sorted(names ^ new)[0]
        return f"{only}: only in the {'run' if only in names else 're-execution'}"
    for name in sorted(names):
        diff = first_difference(recorded / name, remade / name)
        if diff:
            return f"{name}: {diff}"
    return None


def tables(recorded: Path, remade: Path) -> str | None:
    """The first row and column whose text differs (timing columns aside)."""
    with open(recorded, newline="") as a, open(remade, newline="") as b:
        old, new = list(csv.reader(a)), list(csv.reader(b))
    if not old or not new:
        return None if old == new else "one of the two tables is empty"
    if old[0] != new[0]:
        return f"header {old[0]} != {new[0]}"
    header = old[0]
    if len(old) != len(new):
        return f"{len(old) - 1} rows != {len(new) - 1} rows"
    keep = [i for i, name in enumerate(header) if not timing(name)]
    for row, (x, y) in enumerate(zip(old[1:], new[1:], strict=True), start=1):
        for i in keep:
            a_val = x[i] if i < len(x) else ""
            b_val = y[i] if i < len(y) else ""
            if a_val != b_val:
                return f"row {row}, column {header[i]}: {a_val} != {b_val}"
    return None


def jsons(recorded: Path, remade: Path) -> str | None:
    """The first key (a/b/0 ...) whose value differs (timing keys aside)."""
    old = dict(_leaves(json.loads(recorded.read_text())))
    new = dict(_leaves(json.loads(remade.read_text())))
    return _mappings(old, new, _plain)


def artifacts(recorded: Path, remade: Path) -> str | None:
    """The first key whose value differs, tensors element for element (timing keys aside)."""
    old = dict(_leaves(torch.load(recorded, map_location="cpu", weights_only=True)))
    new = dict(_leaves(torch.load(remade, map_location="cpu", weights_only=True)))
    return _mappings(old, new, _values)


def arrays(recorded: Path, remade: Path) -> str | None:
    """The first array of two ``.npz`` files that differs, and where."""
    with np.load(recorded, allow_pickle=False) as a, np.load(remade, allow_pickle=False) as b:
        old = {k: a[k] for k in a.files}
        new = {k: b[k] for k in b.files}
    return _mappings(old, new, _values)


def _mappings(old: dict, new: dict, same) -> str | None:
    keys = [k for k in old.keys() | new.keys() if not timing(k.rsplit("/", 1)[-1])]
    for key in sorted(keys):
        if key not in new or key not in old:
            return f"{key}: only in the {'run' if key in old else 're-execution'}"
        diff = same(old[key], new[key])
        if diff:
            return f"{key}{diff}"
    return None


def _leaves(obj: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(path, value) of every leaf of nested dicts and lists; a tensor or array is a leaf."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{prefix}/{k}" if prefix else str(k))
    elif isinstance(obj, list | tuple) and not _all_scalars(obj):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{prefix}/{i}")
    else:
        yield prefix, obj


def _all_scalars(seq) -> bool:
    return all(isinstance(v, int | float | str | bool) or v is None for v in seq)


def _plain(a: Any, b: Any) -> str | None:
    return None if a == b or (_nan(a) and _nan(b)) else f": {a!r} != {b!r}"


def _nan(x: Any) -> bool:
    return isinstance(x, float) and x != x


def _values(a: Any, b: Any) -> str | None:
    """Bitwise: tensors and arrays of the same dtype and shape with the same elements."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        if not (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor)):
            return f": {type(a).__name__} != {type(b).__name__}"
        a, b = a.detach().numpy(force=True), b.detach().numpy(force=True)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype != b.dtype or a.shape != b.shape:
            return f": {a.dtype}{list(a.shape)} != {b.dtype}{list(b.shape)}"
        if a.dtype.kind in "fc":
            equal = (a == b) | (np.isnan(a) & np.isnan(b))
        else:
            equal = a == b
        if equal.all():
            return None
        index = tuple(int(i) for i in np.argwhere(~equal)[0])
        where = f"[{', '.join(map(str, index))}]" if index else ""
        count = int((~equal).sum())
        return f"{where}: {a[index]!r} != {b[index]!r} ({count} of {a.size} elements differ)"
    return _plain(a, b)
