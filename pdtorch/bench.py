"""Benchmarks that print ratios measured side by side in one run, so machine load hits all alike.

``pdtorch bench viter``: one fuzzy Bellman sweep on identical transition data by
(a) our kernel (:func:`pdtorch.viteration.bellman_sweep` on :func:`transition_matrix`),
(b) a scipy.sparse CSR mat-vec doing the same sweep (what a user would write instead),
(c) the memory-streaming bound: the bytes a sweep must read divided by the read
bandwidth of this machine measured in the same run. Medians over repeats.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from . import config as cfg


def median_times(kernels: dict[str, Callable[[], Any]], repeats: int) -> dict[str, float]:
    """Median wall time (s) of each kernel; the kernels take turns in every round, so a
    change in the load of the shared machine hits all of them alike."""
    for fn in kernels.values():  # warm-up: first-touch allocations, thread pools
        fn()
    times: dict[str, list[float]] = {name: [] for name in kernels}
    for _ in range(repeats):
        for name, fn in kernels.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(ts) for name, ts in times.items()}


def read_bandwidth(gigabytes: float = 2.0, repeats: int = 5) -> float:
    """Read bandwidth in bytes/s: median time of a torch sum over a ``gigabytes`` array.

    The array is much larger than any cache, so the sum streams it from memory; a sum
    is compute-trivial, so its time is the time to read the bytes.
    """
    n = int(gigabytes * 1e9) // 8
    big = torch.ones(n, dtype=torch.float64)  # touched: pages are resident before timing
    seconds = median_times({"sum": big.sum}, repeats)["sum"]
    nbytes = big.numel() * big.element_size()
    del big
    return nbytes / seconds


def config_with_counts(config: dict[str, Any], system: str, counts: list[int] | None) -> dict:
    """A copy of ``config`` whose ``system`` grid has the given core counts (same exponents)."""
    if counts is None:
        return config
    config = copy.deepcopy(config)
    grid = cfg.system_config(config, system)["grid"]
    if len(counts) != len(grid):
        raise ValueError(f"--counts needs {len(grid)} values for {system}, got {len(counts)}")
    for spec, count in zip(grid, counts, strict=True):
        spec["count"] = int(count)
        spec.pop("cores", None)
    return config


def sweep_bytes(matrix: torch.Tensor, reward: torch.Tensor) -> int:
    """Bytes one sweep must read: CSR indices + weights + row pointers, rewards, and V once."""
    cols, vals, crow = matrix.col_indices(), matrix.values(), matrix.crow_indices()
    return (
        cols.numel() * cols.element_size()
        + vals.numel() * vals.element_size()
        + crow.numel() * crow.element_size()
        + reward.numel() * reward.element_size()
        + matrix.shape[1] * vals.element_size()
    )


def viter_benchmark(
    config_path: str,
    system_name: str = "double_pendulum",
    *,
    counts: list[int] | None = None,
    repeats: int = 7,
    bandwidth_gb: float = 2.0,
    float32: bool = False,
    transitions_path: str | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, float]:
    """Time one Bellman sweep three ways on the same data; print a table; return the numbers."""
    import scipy.sparse

    from .sampling import Transitions, sample_transitions
    from .viteration import bellman_sweep, transition_matrix

    config = config_with_counts(cfg.load(config_path), system_name, counts)
    system = cfg.build_system(config, system_name)
    gamma = system.gamma
    if transitions_path:
        transitions = Transitions.load(transitions_path)
        grid = f"from {transitions_path}"
    else:
        partition = cfg.build_partition(config, system_name, system)
        actions = cfg.build_actions(config, system_name, system)
        grid = "x".join(map(str, partition.shape))
        start = time.perf_counter()
        transitions = sample_transitions(system, partition, actions)
        log(f"sampled {system_name} {grid} in {time.perf_counter() - start:.1f} s")
    n, m, k = transitions.next_idx.shape
    log(
        f"{system_name}: grid {grid}, {n} cores x {m} actions x {k} memberships = "
        f"{n * m * k / 1e6:.1f}M nonzeros, torch threads {torch.get_num_threads()}"
    )

    dtype = torch.float32 if float32 else transitions.next_w.dtype
    matrix = transition_matrix(transitions, dtype=dtype)
    reward = transitions.reward.to(dtype)
    gen = torch.Generator().manual_seed(0)
    values = torch.randn(n, generator=gen, dtype=torch.float64).to(dtype)
    out, q_buffer = torch.empty_like(values), torch.empty(n * m, dtype=dtype)

    # (b) scipy CSR on the very same arrays (no copies: int32 indices, same weights)
    csr = scipy.sparse.csr_matrix(
        (matrix.values().numpy(), matrix.col_indices().numpy(), matrix.crow_indices().numpy()),
        shape=tuple(matrix.shape),
        copy=False,
    )
    r_np, v_np = reward.numpy(), values.numpy()

    kernels: dict[str, Callable[[], Any]] = {
        # as fuzzy_v_iteration runs it: reused buffers, no argmax
        "ours": lambda: bellman_sweep(
            matrix, reward, values, gamma, out=out, q_buffer=q_buffer, greedy=False
        ),
        # the default call: fresh allocations and the greedy index as well
        "ours_default": lambda: bellman_sweep(matrix, reward, values, gamma),
        "scipy": lambda: (r_np + gamma * (csr @ v_np).reshape(n, m)).max(axis=1),
    }
    # all kernels must agree before any is timed
    ref = kernels["scipy"]()
    tol = (1e-4 if float32 else 1e-9) * max(1.0, float(np.abs(ref).max()))
    for name in ("ours", "ours_default"):
        err = float(np.abs(kernels[name]()[0].numpy() - ref).max())
        if not err <= tol:
            raise RuntimeError(f"{name} disagrees with scipy: max |difference| = {err}")

    t = median_times(kernels, repeats)
    bandwidth = read_bandwidth(bandwidth_gb, repeats=max(3, repeats // 2))
    nbytes = sweep_bytes(matrix, reward)
    t_bound = nbytes / bandwidth

    weights = str(dtype).removeprefix("torch.")
    rows = [
        (f"ours: bellman_sweep, reused buffers, no argmax ({weights})", t["ours"]),
        (f"ours: bellman_sweep default call, with argmax ({weights})", t["ours_default"]),
        (f"scipy.sparse CSR: (r + g * (csr @ V).reshape) .max ({weights})", t["scipy"]),
        (f"streaming bound: {nbytes / 1e6:.0f} MB / {bandwidth / 1e9:.1f} GB/s", t_bound),
    ]
    log(f"\none Bellman sweep, median of {repeats} interleaved rounds (shared cores: noisy)")
    log(f"{'kernel':<64} {'ms':>9}")
    for name, seconds in rows:
        log(f"{name:<64} {1e3 * seconds:9.1f}")
    log(f"\nscipy / ours  = {t['scipy'] / t['ours']:5.2f}x   (goal >= 2)")
    log(f"ours / bound  = {t['ours'] / t_bound:5.2f}x   (goal <= 3)")
    log(f"default / ours = {t['ours_default'] / t['ours']:5.2f}x")
    return {
        "ours_s": t["ours"],
        "ours_default_s": t["ours_default"],
        "scipy_s": t["scipy"],
        "bound_s": t_bound,
        "bandwidth_Bps": bandwidth,
        "sweep_bytes": float(nbytes),
        "nonzeros": float(n * m * k),
        "threads": float(torch.get_num_threads()),
    }


def cmd_bench_viter(args: argparse.Namespace) -> None:
    viter_benchmark(
        args.config,
        args.system,
        counts=args.counts,
        repeats=args.repeats,
        bandwidth_gb=args.bandwidth_gb,
        float32=args.float32,
        transitions_path=args.transitions,
    )


def add_viter_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="run config (YAML) whose grid to use")
    p.add_argument("--system", default="double_pendulum", help="system (default: %(default)s)")
    p.add_argument("--counts", type=int, nargs="+", help="core counts, e.g. 25 25 25 25")
    p.add_argument("--repeats", type=int, default=9, help="interleaved timing rounds (median)")
    p.add_argument("--bandwidth-gb", type=float, default=2.0, help="bandwidth probe size")
    p.add_argument("--float32", action="store_true", help="float32 weights and values")
    p.add_argument("--transitions", help="use this transition artifact instead of sampling")


def cmd_bench_derive(args: argparse.Namespace) -> None:
    from .derivation.benchmark import run

    run(args)


def register_cli(sub, stage) -> None:
    """``pdtorch bench viter ...`` (V-iteration kernels) and ``pdtorch bench derive ...``."""
    bench = sub.add_parser("bench", help="benchmarks: print tables of medians and ratios")
    kinds = bench.add_subparsers(dest="benchmark", required=True)
    p = kinds.add_parser("viter", help="V-iteration sweep: ours vs scipy CSR vs streaming bound")
    add_viter_arguments(p)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.set_defaults(func=cmd_bench_viter)
    try:
        from .derivation.benchmark import add_arguments
    except ImportError:
        return
    p = kinds.add_parser("derive", help="derivation methods: evaluations, time and gap to the max")
    add_arguments(p)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.set_defaults(func=cmd_bench_derive)
