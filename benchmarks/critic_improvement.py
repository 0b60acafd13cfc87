"""The critic improvement's effect and cost on one system of a config, round by round.

    python benchmarks/critic_improvement.py --config workflow/config/default.yaml \\
        --system pendulum [--rounds 2] [--method chebyshev_refined] \\
        [--methods discrete fine_grid chebyshev chebyshev_refined gradient] [--out T.csv]

Samples and V-iterates the system on the config's grid (its viteration block: epsilon,
algorithm, sweeps), then runs
``pdtorch.improvement.improve`` with ``--method`` (an entry of the config's methods block),
and after V-iteration and after every round tabulates what the gain stage computes
(``pdtorch.gain.gain_table``: on the config's gain ball, default the grid's, 200 seeded
states): V_hat / LQR cost-to-go at 0.25, 0.5 and 1 (the ball's edge) of the half-axes, and
every ``--methods`` method's fitted gain error against K*. Prints the derivation, sampling
and iteration time of every round and the process's peak RSS (a loaded, shared machine:
the CPU times are printed beside the wall times).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import pandas as pd
import torch

from pdtorch import config as cfg
from pdtorch import memory
from pdtorch.gain import gain_table
from pdtorch.improvement import improve
from pdtorch.sampling import Transitions, sample_transitions
from pdtorch.vfunction import VFunction
from pdtorch.viteration import fuzzy_v_iteration


def peak_rss_gib() -> float:
    return memory.peak_rss() / 2**30


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--system", default="pendulum")
    parser.add_argument("--rounds", type=int, default=2, help="0: V-iteration's critic only")
    parser.add_argument("--method", default="chebyshev_refined")
    parser.add_argument(
        "--methods", nargs="+", default=["discrete", "chebyshev", "chebyshev_refined", "gradient"]
    )
    parser.add_argument("--chunk-size", type=int, default=4096)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--objective", default="fused", help="fused | eager (G at the cores)")
    parser.add_argument("--resamples", type=int, default=999)
    parser.add_argument("--out", help="CSV of the gain tables, one block per round")
    parser.add_argument("--transitions", help="reuse these (sample's artifact) instead of sampling")
    parser.add_argument("--vfunction", help="reuse this V-function instead of V-iterating")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = cfg.load(args.config)
    name = args.system
    system = cfg.build_system(config, name)
    partition = cfg.build_partition(config, name, system)
    actions = cfg.build_actions(config, name, system)
    vconf = cfg.system_config(config, name)["viteration"]
    gain = cfg.system_config(config, name)["gain"]
    method = cfg.build_method(config, args.method)
    methods = {m: cfg.build_method(config, m) for m in args.methods}
    print(f"{name}: {partition.num_cores} cores x {actions.shape[0]} actions", flush=True)
    t0, c0 = time.perf_counter(), time.process_time()
    if args.transitions:
        transitions = Transitions.load(args.transitions, system=system.name)
    else:
        transitions = sample_transitions(system, partition, actions)
    print(f"sampled in {time.perf_counter() - t0:.1f} s ({time.process_time() - c0:.1f} CPU s)")
    if args.vfunction:
        base = VFunction.load(args.vfunction, system=system.name)
    else:
        epsilon = float(vconf["epsilon"])
        result = fuzzy_v_iteration(
            transitions,
            system.gamma,
            epsilon,
            max_iterations=int(vconf["max_iterations"]),
            algorithm=str(vconf["algorithm"]),
            evaluation_sweeps=int(vconf["evaluation_sweeps"]),
        )
        base = VFunction.from_iteration(system, partition, actions, result, epsilon)
    base.config_hash = ""
    print(f"V-iteration: {base.iterations} sweeps, {base.wall_time:.1f} s", flush=True)
    tables = []

    def measure(k: int, values: torch.Tensor) -> None:
        vf = dataclasses.replace(base, values=values)
        t = gain_table(
            vf,
            methods,
            system_label=name,
            representation="multilinear",
            cores=[c.numpy() for c in partition.cores],
            ball=gain["ball"],
            states=int(gain["states"]),
            action_fraction=float(gain["action_fraction"]),
            seed=int(config["seed"]),
            resamples=args.resamples,
        )
        t.insert(0, "round", k)
        tables.append(t)
        ratios = ", ".join(
            f"{c[len('v_ratio_r') :]}: {t[c].iloc[0]:.3g}" for c in t if c.startswith("v_ratio")
        )
        errors = ", ".join(
            f"{m} {e:.3f}" for m, e in zip(t["method"], t["gain_error"], strict=True)
        )
        print(f"round {k}: V_hat / LQR at radius {ratios}; gain error {errors}", flush=True)

    measure(0, base.values)
    if args.rounds == 0:  # the critic as V-iteration left it (e.g. to compare grids)
        print(f"peak RSS {peak_rss_gib():.2f} GiB")
        return 0
    c1 = time.process_time()
    res = improve(
        base,
        transitions,
        method,
        rounds=args.rounds,
        epsilon=float(vconf["epsilon"]),
        algorithm=str(vconf["algorithm"]),
        evaluation_sweeps=int(vconf["evaluation_sweeps"]),
        chunk_size=args.chunk_size,
        objective=args.objective,
        on_round=measure,
    )
    cpu = time.process_time() - c1
    for k in range(res.rounds):
        print(
            f"round {k + 1}: derivation {res.derivation_seconds[k]:.1f} s "
            f"({res.evaluations_per_core[k]} evaluations per core), sampling "
            f"{res.sampling_seconds[k]:.2f} s, {res.iterations[k]} sweeps in "
            f"{res.iteration_seconds[k]:.1f} s; ||V_k - V_k-1|| = {res.changes[k]:.3g}"
        )
    print(f"improvement CPU {cpu:.1f} s (with the gain tables); peak RSS {peak_rss_gib():.2f} GiB")
    if args.out:
        pd.concat(tables).to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
