"""How long a finished run took, and how long a test selection takes, as data files.

``run``: reads ``results/<run>/environment.json`` (the workflow's start and end) and every
Snakemake benchmark file under ``results/<run>/benchmarks/`` (one per job: wall seconds, CPU
seconds, peak RSS), and writes one row: the run's wall time, its jobs, their summed wall and
CPU time, the longest job and the largest peak RSS::

    python benchmarks/run_time.py run --results results/paper --out docs/data/run_time_paper.json

``tests``: runs ``pytest`` with the given arguments and writes its wall time and outcome::

    python benchmarks/run_time.py tests --out docs/data/test_time_unit.json -- -m "not slow"

The load is recorded before and after (a run made beside other work reads slower).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from pdtorch import measured

ROOT = Path(__file__).resolve().parent.parent


def _shown(path: str | Path) -> str:
    """A path as the recorded command shows it: relative to the checkout when inside it."""
    path = Path(path).resolve()
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)


def _when(text: str) -> dt.datetime:
    return dt.datetime.fromisoformat(text)


def run_row(results: Path) -> tuple[list[str], list, dict[str, str]]:
    environment = json.loads((results / "environment.json").read_text())
    if not environment.get("finished"):
        raise SystemExit(f"{results}/environment.json has no end time: the run is not finished")
    wall = (_when(environment["finished"]) - _when(environment["started"])).total_seconds()
    files = sorted((results / "benchmarks").rglob("*.tsv"))
    if not files:
        raise SystemExit(f"{results}/benchmarks holds no Snakemake benchmark files")
    jobs = pd.concat([pd.read_csv(f, sep="\t").assign(job=f) for f in files], ignore_index=True)
    longest = jobs.loc[jobs["s"].idxmax()]
    name = longest["job"].relative_to(results / "benchmarks").with_suffix("").as_posix()
    columns = [
        "run",
        "wall min",
        "jobs",
        "job wall s (sum)",
        "job CPU s (sum)",
        "longest job",
        "its wall s",
        "largest peak RSS GiB",
    ]
    row = [
        results.name,
        wall / 60,
        len(files),
        float(jobs["s"].sum()),
        float(jobs["cpu_time"].sum()),
        name,
        float(longest["s"]),
        float(jobs["max_rss"].max()) / 1024,
    ]
    formats = {c: ".1f" for c in ("wall min", "job wall s (sum)", "job CPU s (sum)")}
    formats |= {"its wall s": ".1f", "largest peak RSS GiB": ".2f"}
    return columns, row, formats


def tests_row(pytest_args: list[str]) -> tuple[list[str], list, dict[str, str]]:
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *pytest_args],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - start
    last = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else ""
    outcome = re.sub(r"\s+in [0-9.]+s.*$", "", last.strip("= "))
    columns = ["tests", "wall min", "outcome"]
    return (
        columns,
        [f"pytest {shlex.join(pytest_args)}".strip(), wall / 60, outcome],
        {"wall min": ".1f"},
    )


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run", help="a finished run's time, from its records")
    r.add_argument("--results", type=Path, required=True)
    r.add_argument("--out", required=True)
    t = sub.add_parser("tests", help="time a pytest selection (arguments after --)")
    t.add_argument("--out", required=True)
    t.add_argument("pytest_args", nargs="*")
    for parser in (r, t):
        parser.add_argument("--notes", default="", help="what else the machine ran meanwhile")
    args = p.parse_args(argv)
    load = measured.loadavg()
    notes = args.notes
    if args.what == "run":
        columns, row, formats = run_row(args.results)
        env = json.loads((args.results / "environment.json").read_text())
        made = (
            f"The run: commit {env.get('git_commit') or 'unknown'}, code {env['code_hash'][:12]}."
        )
        notes = f"{made} {notes}".strip()
        command = (
            f"python benchmarks/run_time.py run --results {args.results} --out {_shown(args.out)}"
        )
        title = f"the {args.results.name} run's time"
    else:
        columns, row, formats = tests_row(args.pytest_args)
        command = f"python benchmarks/run_time.py tests --out {_shown(args.out)} -- " + shlex.join(
            args.pytest_args
        )
        title = "the tests' time"
    measured.write(
        args.out,
        title=title,
        command=command.strip(),
        columns=columns,
        rows=[row],
        load_before=load,
        formats=formats,
        notes=notes,
    )
    print(measured.table(measured.read(args.out)))


if __name__ == "__main__":
    main()
