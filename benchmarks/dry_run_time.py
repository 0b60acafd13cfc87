"""Wall time of `snakemake -n` (parse + plan) for one or more checkouts, interleaved rounds.

    python benchmarks/dry_run_time.py . /tmp/other-checkout --rounds 3

Each round runs every checkout's Snakefile once on its own quick.yaml in a fresh empty
working directory (so every job is planned), with that checkout first on PYTHONPATH (its
`pdtorch` validates and its `pdtorch` runs). Prints, per checkout, the median and every
round of the wall time and of the CPU time (user + system; less sensitive to a loaded machine).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def dry_run(checkout: Path) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the snakemake process) of one dry run."""
    env = dict(os.environ, PYTHONPATH=str(checkout))
    with tempfile.TemporaryDirectory() as work:
        cmd = [sys.executable, "-m", "snakemake", "-n", "--cores", "1", "-s"]
        cmd += [str(checkout / "Snakefile"), "-d", work]
        cmd += ["--configfile", str(checkout / "workflow/config/quick.yaml")]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkouts", nargs="+", type=Path)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    times: dict[Path, list[tuple[float, float]]] = {c.resolve(): [] for c in args.checkouts}
    for _ in range(args.rounds):
        for checkout in times:
            times[checkout].append(dry_run(checkout))
    for checkout, ts in times.items():
        wall, cpu = [w for w, _ in ts], [c for _, c in ts]
        print(
            f"{checkout}: wall median {statistics.median(wall):.2f} s "
            f"({', '.join(f'{t:.2f}' for t in wall)}), CPU median {statistics.median(cpu):.2f} s "
            f"({', '.join(f'{t:.2f}' for t in cpu)})"
        )


if __name__ == "__main__":
    main()
