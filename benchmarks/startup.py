"""Start-up of a fresh process: ``import torch``, ``import pdtorch`` and ``pdtorch <cmd> --help``.

Every workflow job is a fresh ``pdtorch`` process, so its start-up is paid once per job.
This times each command as a whole process (wall and CPU seconds, from ``os.wait4``), the
commands taking turns in every round so a change in the machine's load hits all alike, and
writes the medians and each command's median ratio to ``import torch`` (taken round by round)
to a data file (:mod:`pdtorch.measured`) that the documentation renders::

    nice python benchmarks/startup.py --rounds 15 --out docs/data/startup.json

``--before DIR`` adds the same commands run on another checkout's ``pdtorch`` (its directory
put first on ``PYTHONPATH``), interleaved with this one's, for a before/after comparison.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pdtorch import measured  # noqa: E402 (this checkout's pdtorch, also when not installed)

COMMANDS = {
    "import torch": ["-c", "import torch"],
    "import pdtorch": ["-c", "import pdtorch"],
    "pdtorch evaluate --help": ["-m", "pdtorch.cli", "evaluate", "--help"],
    "pdtorch sample --help": ["-m", "pdtorch.cli", "sample", "--help"],
    "pdtorch stats --help": ["-m", "pdtorch.cli", "stats", "--help"],
}


def run_once(args: list[str], pythonpath: Path) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one process running ``python args``."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"python {' '.join(args)} failed: {proc.stderr.read().decode()[-500:]}")
    proc.stderr.close()
    return wall, usage.ru_utime + usage.ru_stime


def measure(checkouts: dict[str, Path], rounds: int) -> list[list]:
    """Per (checkout, command): median wall s, median CPU s, median ratio of wall to
    ``import torch`` within the round (same checkout's PYTHONPATH: torch is the same)."""
    runs = {(c, k): [] for c in checkouts for k in COMMANDS}
    for _ in range(rounds + 1):  # the first round warms the file cache and is dropped
        for label, path in checkouts.items():
            for name, args in COMMANDS.items():
                runs[(label, name)].append(run_once(args, path))
    rows = []
    for label in checkouts:
        torch_walls = [w for w, _ in runs[(label, "import torch")][1:]]
        for name in COMMANDS:
            kept = runs[(label, name)][1:]
            walls, cpus = [w for w, _ in kept], [c for _, c in kept]
            ratio = statistics.median(w / t for w, t in zip(walls, torch_walls, strict=True))
            rows.append(
                [label, name, statistics.median(walls), statistics.median(cpus), ratio, rounds]
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15, help="timed rounds (default 15)")
    parser.add_argument("--before", type=Path, help="another checkout to compare with")
    parser.add_argument("--out", type=Path, help="data file to write (default: print only)")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be at least 1, got {args.rounds}")
    checkouts = {"this checkout": ROOT}
    if args.before is not None:
        if not (args.before / "pdtorch" / "__init__.py").exists():
            parser.error(f"--before {args.before}: no pdtorch/__init__.py there (a checkout?)")
        checkouts = {"before": args.before.resolve(), "after": ROOT}
    load = measured.loadavg()
    rows = measure(checkouts, args.rounds)
    columns = ["code", "command", "wall s", "CPU s", "wall / import torch", "rounds"]
    for row in rows:
        print(f"{row[0]:>14} {row[1]:<26} wall {row[2]:.3f} s  CPU {row[3]:.3f} s  {row[4]:.2f}x")
    if args.out:
        command = "python benchmarks/startup.py " + " ".join(argv or sys.argv[1:])
        measured.write(
            args.out,
            title="start-up of a fresh process",
            command=command,
            columns=columns,
            rows=rows,
            load_before=load,
            formats={"wall s": ".2f", "CPU s": ".2f", "wall / import torch": ".2f"},
            notes="Medians over the rounds; the ratio is the median of the per-round ratios.",
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
