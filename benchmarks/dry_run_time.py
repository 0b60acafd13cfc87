"""Wall time of `snakemake -n` (parse + plan) for one or more checkouts, interleaved rounds.

    python benchmarks/dry_run_time.py . /tmp/other-checkout --rounds 3

Each round runs every checkout's Snakefile once on its own quick.yaml in a fresh empty
working directory (so every job is planned), with that checkout first on PYTHONPATH (its
`pdtorch` validates and its `pdtorch` runs). Prints the median and all rounds per checkout.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def dry_run(checkout: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    with tempfile.TemporaryDirectory() as work:
        cmd = [sys.executable, "-m", "snakemake", "-n", "--cores", "1", "-s"]
        cmd += [str(checkout / "Snakefile"), "-d", work]
        cmd += ["--configfile", str(checkout / "workflow/config/quick.yaml")]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkouts", nargs="+", type=Path)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    times: dict[Path, list[float]] = {c.resolve(): [] for c in args.checkouts}
    for _ in range(args.rounds):
        for checkout in times:
            times[checkout].append(dry_run(checkout))
    for checkout, ts in times.items():
        rounds = ", ".join(f"{t:.2f}" for t in ts)
        print(f"{checkout}: median {statistics.median(ts):.2f} s ({rounds})")


if __name__ == "__main__":
    main()
