"""Closed-loop evaluation jobs with the eager and the fused objective, side by side in one process.

    python benchmarks/objective_jobs.py --config workflow/config/default.yaml \
        --results results/paper pendulum/multilinear/gradient double_pendulum/pchip/chebyshev

Per job ``system/representation/method`` (the V-function from ``--results``, as the workflow
writes it): the CPU seconds of ``evaluate_columns`` (derive and roll out, without the process
start-up) with ``objective: eager`` and ``objective: fused``, in alternating order, their
ratio, and how far the episode table moved (the mean and the largest change of
``avg_reward``). CPU time of one thread, so that other processes' load does not count.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from pdtorch import config as cfg
from pdtorch.evaluation import evaluate_columns, evaluation_settings, initial_states
from pdtorch.represent import load_value_function


def run_job(config: dict, results: Path, job: str, states: int | None, repeats: int) -> dict:
    system, representation, method = job.split("/")
    settings = evaluation_settings(config, system)
    name = "vfunction.pt" if representation == "multilinear" else f"vfunction.{representation}.pt"
    vf = load_value_function(config, system, representation, results / system / name)
    count = states or settings["initial_states"]
    x0 = initial_states(cfg.build_system(config, system), count, int(config["seed"]))
    cpu: dict[str, list[float]] = {"eager": [], "fused": []}
    columns = {}
    for r in range(repeats):
        for kind in ("eager", "fused") if r % 2 == 0 else ("fused", "eager"):
            start = time.process_time()
            columns[kind], _ = evaluate_columns(
                vf, cfg.build_method(config, method), x0, settings["horizon"], [0], objective=kind
            )
            cpu[kind].append(time.process_time() - start)
    eager, fused = (statistics.median(cpu[k]) for k in ("eager", "fused"))
    a, b = columns["eager"]["avg_reward"], columns["fused"]["avg_reward"]
    return {
        "job": job,
        "states": count,
        "eager_cpu_s": eager,
        "fused_cpu_s": fused,
        "speedup": eager / fused,
        "mean_shift": statistics.mean(b) - statistics.mean(a),
        "max_shift": max(abs(x - y) for x, y in zip(a, b, strict=True)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("jobs", nargs="+", help="system/representation/method")
    parser.add_argument("--config", default="workflow/config/default.yaml")
    parser.add_argument("--results", required=True, help="results/<run> holding the V-functions")
    parser.add_argument("--states", type=int, help="initial states (default: the config's)")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    config = cfg.load(args.config)
    total = {"eager": 0.0, "fused": 0.0}
    for job in args.jobs:
        row = run_job(config, Path(args.results), job, args.states, args.repeats)
        total["eager"] += row["eager_cpu_s"]
        total["fused"] += row["fused_cpu_s"]
        print(
            f"{job:45s} {row['states']:4d} states: eager {row['eager_cpu_s']:7.2f} CPU s, "
            f"fused {row['fused_cpu_s']:7.2f} ({row['speedup']:5.1f}x); mean avg_reward moved "
            f"{row['mean_shift']:+.2e}, an episode at most {row['max_shift']:.2e}",
            flush=True,
        )
    print(
        f"all: eager {total['eager']:.1f} CPU s, fused {total['fused']:.1f}: "
        f"{total['eager'] / total['fused']:.2f}x"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
