"""Compare the CSV tables of two result directories, byte for byte apart from timing columns.

    python benchmarks/compare_tables.py results/quick /tmp/before/results/quick

Every ``*.csv`` in either directory, at any depth, is compared by its relative path (a table in
only one of them is a difference: ``summary.csv`` beside ``<system>/eval/<method>.csv`` and
``<system>/gain/<representation>.csv``); the ``ms_per_decision`` column (wall time) is
dropped first, every other byte of every other column must agree. Exit status 0 when all
agree, 1 otherwise.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

TIMING = ("ms_per_decision",)


def without_timing(path: Path, timing: tuple[str, ...] = TIMING) -> str:
    """The CSV text of ``path`` with the timing columns removed (all other bytes as they are)."""
    text = path.read_text()
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or not any(c in rows[0] for c in timing):
        return text
    keep = [i for i, name in enumerate(rows[0]) if name not in timing]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    for row in rows:
        writer.writerow([row[i] for i in keep])
    return out.getvalue()


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def compare(a: Path, b: Path, timing: tuple[str, ...] = TIMING) -> list[str]:
    """The differences between the tables of directories ``a`` and ``b`` (empty: identical)."""
    names = sorted({_rel(p, a) for p in a.rglob("*.csv")} | {_rel(p, b) for p in b.rglob("*.csv")})
    problems = []
    for name in names:
        pa, pb = a / name, b / name
        if not (pa.exists() and pb.exists()):
            problems.append(f"{name}: only in {a if pa.exists() else b}")
        elif without_timing(pa, timing) != without_timing(pb, timing):
            problems.append(f"{name}: differs (apart from {', '.join(timing)})")
    if not names:
        problems.append(f"no CSV tables in {a} or {b}")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="a results directory, e.g. results/quick")
    parser.add_argument("b", type=Path, help="the results directory to compare it with")
    args = parser.parse_args(argv)
    problems = compare(args.a, args.b)
    for line in problems:
        print(line)
    names = sorted(_rel(p, args.a) for p in args.a.rglob("*.csv"))
    if not problems:
        print(f"{len(names)} tables identical apart from {', '.join(TIMING)}: {', '.join(names)}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
