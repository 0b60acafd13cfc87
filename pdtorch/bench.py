"""Benchmarks that print ratios measured side by side in one run, so machine load hits all alike.

``pdtorch bench viter``: fuzzy V-iteration to epsilon on one sampled grid by plain
iteration and modified policy iteration (``mpi``), each on the reference CSR layout and
on the lean transitions: time to epsilon, full backups, evaluation sweeps, peak RSS and
bytes per (state, action), every run in its own process, interleaved rounds, medians.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable
from typing import Any

import torch

from . import config as cfg
from . import memory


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


VARIANTS = ("plain-csr", "plain-lean", "mpi-csr", "mpi-lean")
# the B-spline representation's V-iteration (3^n memberships): dense (CSR) or lean layout
BSPLINE_VARIANTS = (
    "bspline-plain-dense",
    "bspline-plain-lean",
    "bspline-mpi-dense",
    "bspline-mpi-lean",
)


def parse_variant(variant: str, evaluation_sweeps: int) -> tuple[str, str, int]:
    """``"mpi-csr"`` or ``"mpi-csr/50"`` (50 evaluation sweeps) -> (algorithm, layout, sweeps);
    a B-spline variant's layout is ``bspline-dense`` or ``bspline-lean``."""
    name, _, sweeps = variant.partition("/")
    known = name in VARIANTS or name in BSPLINE_VARIANTS
    if not known or (sweeps and not (sweeps.isdigit() and "mpi" in name)):
        raise ValueError(
            f"unknown variant {variant!r}; expected one of {VARIANTS + BSPLINE_VARIANTS}, an mpi "
            "one optionally with /SWEEPS (e.g. mpi-csr/50)"
        )
    *family, algorithm, layout = name.split("-")
    layout = "-".join([*family, layout])
    return algorithm, layout, int(sweeps) if sweeps else evaluation_sweeps


def worker(task: dict[str, Any]) -> dict[str, Any]:
    """One measurement in a fresh process (so that its peak RSS is its own).

    ``sample``: sample the grid, save the lean transitions. ``run``: load them, build the
    variant's layout, V-iterate to epsilon, save the values.
    """
    if task.get("threads"):
        torch.set_num_threads(int(task["threads"]))
    from .sampling import Transitions, sample_transitions
    from .viteration import fuzzy_v_iteration

    config = config_with_counts(cfg.load(task["config"]), task["system"], task.get("counts"))
    name = task["system"]
    if task["kind"] == "sample":
        system = cfg.build_system(config, name)
        partition = cfg.build_partition(config, name, system)
        actions = cfg.build_actions(config, name, system)
        start = time.perf_counter()
        tr = sample_transitions(system, partition, actions)
        seconds = time.perf_counter() - start
        tr.save(task["transitions"], system=system)
        return {
            "seconds": seconds,
            "peak_rss": memory.peak_rss(),
            "cores": tr.num_states,
            "actions": tr.num_actions,
            "grid": list(partition.shape),
            "gamma": system.gamma,
        }
    vconf = cfg.system_config(config, name).get("viteration", {})
    algorithm, layout, sweeps = parse_variant(task["variant"], int(task["evaluation_sweeps"]))
    sampling = 0.0
    if layout.startswith("bspline"):  # sample the B-spline memberships here: part of the cost
        tr, sampling = _bspline_transitions(config, name, layout)
        layout, nbytes = "csr", tr.nbytes()  # dense ones take the CSR sweep, lean their own
    else:
        tr = Transitions.load(task["transitions"])
        if layout == "csr":  # column indices, weights, row pointer, reward: as CSR reads
            nbytes = tr.reward.numel() * (2 ** len(tr.grid_shape) * 12 + 4 + 8)
        else:
            nbytes = tr.nbytes()
    pairs = tr.reward.numel()
    cpu = time.process_time()
    res = fuzzy_v_iteration(
        tr,
        float(task["gamma"]),
        float(vconf.get("epsilon", 1e-6)),
        max_iterations=int(vconf.get("max_iterations", 10_000)),
        algorithm=algorithm,
        evaluation_sweeps=sweeps,
        layout=layout,
    )
    cpu = time.process_time() - cpu
    torch.save(res.values, task["values"])
    return {
        "sampling_seconds": sampling,  # B-spline variants: their own sampling, before the timing
        "seconds": res.wall_time,  # includes building the layout (CSR: expanding the cells)
        "cpu_seconds": cpu,  # all threads: on a loaded machine closer to the work than wall
        "peak_rss": memory.peak_rss(),
        "iterations": res.iterations,
        "evaluation_sweeps": res.evaluation_sweeps,
        "converged": res.converged,
        "bytes_per_pair": nbytes / pairs,
    }


def _bspline_transitions(config: dict[str, Any], name: str, layout: str):
    """The B-spline memberships of the config's grid for U, dense or lean, and seconds taken."""
    from .representations.bspline import BSplinePartition
    from .representations.bspline_lean import sample_lean_bspline_transitions
    from .sampling import sample_dense_transitions

    system = cfg.build_system(config, name)
    fuzzy = cfg.build_partition(config, name, system)
    partition = BSplinePartition(fuzzy.cores, fuzzy.periodic)
    actions = cfg.build_actions(config, name, system)
    sample = (
        sample_lean_bspline_transitions if layout == "bspline-lean" else sample_dense_transitions
    )
    start = time.perf_counter()
    tr = sample(system, partition, actions)
    return tr, time.perf_counter() - start


def _spawn(task: dict[str, Any]) -> dict[str, Any]:
    import json
    import subprocess
    import sys

    code = "import json, sys; from pdtorch.bench import worker; "
    code += "print(json.dumps(worker(json.loads(sys.argv[1]))))"
    proc = subprocess.run(
        [sys.executable, "-c", code, json.dumps(task)], capture_output=True, text=True
    )
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark worker {task} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def viter_benchmark(
    config_path: str,
    system_name: str = "double_pendulum",
    *,
    counts: list[int] | None = None,
    rounds: int = 3,
    variants: tuple[str, ...] = VARIANTS,
    evaluation_sweeps: int = 40,
    threads: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, dict[str, float]]:
    """Time to epsilon, peak RSS and bytes per (state, action) of each variant, side by side.

    Every measurement runs in its own process; the variants take turns in every round (in
    a rotated order), so a change of the shared machine's load hits them alike. Medians
    over the rounds; the spread (min-max) is printed as the noise.
    """
    import tempfile
    from pathlib import Path

    for v in variants:
        parse_variant(v, evaluation_sweeps)  # refuses a bad name before sampling
    config = config_with_counts(cfg.load(config_path), system_name, counts)
    epsilon = float(cfg.system_config(config, system_name).get("viteration", {})["epsilon"])
    with tempfile.TemporaryDirectory(prefix="pdtorch-bench-") as tmp:
        base = {"config": config_path, "system": system_name, "counts": counts}
        base["threads"] = threads
        tr_path = str(Path(tmp) / "transitions.pt")
        info = _spawn({**base, "kind": "sample", "transitions": tr_path})
        gamma = info["gamma"]
        log(
            f"{system_name}: grid {'x'.join(map(str, info['grid']))} = {info['cores']} cores x "
            f"{info['actions']} actions; sampled in {info['seconds']:.1f} s, sampling peak RSS "
            f"{info['peak_rss'] / 2**30:.2f} GiB; epsilon {epsilon:g}, gamma {gamma}, "
            f"torch threads {threads or torch.get_num_threads()}"
        )
        runs: dict[str, list[dict]] = {v: [] for v in variants}
        for r in range(rounds):
            order = variants[r % len(variants) :] + variants[: r % len(variants)]
            for v in order:
                task = {**base, "kind": "run", "variant": v, "transitions": tr_path}
                task.update(gamma=gamma, evaluation_sweeps=evaluation_sweeps)
                task["values"] = str(Path(tmp) / f"{v.replace('/', '_')}.pt")
                runs[v].append(_spawn(task))
                log(f"  round {r + 1}: {v:<19} {runs[v][-1]['seconds']:8.1f} s")
        values = {v: torch.load(Path(tmp) / f"{v.replace('/', '_')}.pt") for v in variants}

    def family(v: str) -> str:  # |dV| within a family: B-spline and multilinear V differ
        return "bspline" if v.startswith("bspline") else "multilinear"

    refs = {family(v): v for v in reversed(variants)}  # the first variant of each family
    ref = variants[0]
    bound = gamma * epsilon / (1 - gamma)
    log(
        f"\ntime to epsilon: median of {rounds} interleaved rounds [min-max] (shared machine; "
        "CPU s: the process's CPU time over all threads, median; per-round: median of the "
        f"speed-ups against {variants[0]} within each round); "
        f"|dV| = max |V - V_ref| (ref: the first variant of its family, multilinear or "
        f"B-spline), each V is within {bound:.2g} of V*"
    )
    head = (
        f"{'variant':<19} {'time to eps (s)':>22} {'speed-up':>8} {'backups':>7} "
        f"{'eval sweeps':>11} {'peak RSS GiB':>12} {'B/(s,a)':>8} {'|dV|':>8} "
        f"{'CPU s':>7} {'CPU speed-up':>12} {'per-round':>9}"
    )
    log(head)
    out: dict[str, dict[str, float]] = {}
    t_ref = statistics.median(x["seconds"] for x in runs[ref])
    c_ref = statistics.median(x.get("cpu_seconds", float("nan")) for x in runs[ref])
    for v in variants:
        ts = [x["seconds"] for x in runs[v]]
        t = statistics.median(ts)
        cpu = statistics.median(x.get("cpu_seconds", float("nan")) for x in runs[v])
        # the ratio within each round (its runs are adjacent: less exposed to load drift)
        per_round = statistics.median(
            a["seconds"] / b["seconds"] for a, b in zip(runs[ref], runs[v], strict=True)
        )
        last = runs[v][-1]
        dv = float((values[v] - values[refs[family(v)]]).abs().max())
        out[v] = {
            "seconds": t,
            "min_s": min(ts),
            "max_s": max(ts),
            "speedup": t_ref / t,
            "cpu_seconds": cpu,
            "round_speedup": per_round,
            "cpu_speedup": c_ref / cpu,
            "iterations": last["iterations"],
            "evaluation_sweeps": last["evaluation_sweeps"],
            "peak_rss": max(x["peak_rss"] for x in runs[v]),
            "bytes_per_pair": last["bytes_per_pair"],
            "max_dv": dv,
            "converged": all(x["converged"] for x in runs[v]),
        }
        o = out[v]
        log(
            f"{v:<19} {t:8.1f} [{min(ts):6.1f}-{max(ts):6.1f}] {o['speedup']:7.2f}x "
            f"{o['iterations']:7d} {o['evaluation_sweeps']:11d} {o['peak_rss'] / 2**30:12.2f} "
            f"{o['bytes_per_pair']:8.1f} {dv:8.1e} {cpu:7.1f} {o['cpu_speedup']:11.2f}x "
            f"{per_round:8.2f}x"
        )
        if not o["converged"]:
            log(f"  warning: {v} stopped at max_iterations before epsilon")
        if dv > 2 * bound:
            log(
                f"  ERROR: {v} differs from {refs[family(v)]} by more than 2x the bound {bound:.2g}"
            )
        if last["sampling_seconds"]:
            log(f"  {v}: sampling its B-spline memberships took {last['sampling_seconds']:.1f} s")
    out["_sampling"] = {k: info[k] for k in ("seconds", "peak_rss", "cores", "actions")}
    return out


def _viter_command(args: argparse.Namespace) -> str:
    """The command line that reproduces ``args`` (for the data file)."""
    parts = ["pdtorch bench viter", f"--config {args.config}", f"--system {args.system}"]
    if args.counts:
        parts.append("--counts " + " ".join(map(str, args.counts)))
    parts += [f"--rounds {args.rounds}", "--variants " + " ".join(args.variants)]
    parts.append(f"--evaluation-sweeps {args.evaluation_sweeps}")
    if args.threads:
        parts.append(f"--threads {args.threads}")
    return " ".join([*parts, f"--data {args.data}"])


def cmd_bench_viter(args: argparse.Namespace) -> None:
    from . import measured

    load = measured.loadavg()
    out = viter_benchmark(
        args.config,
        args.system,
        counts=args.counts,
        rounds=args.rounds,
        variants=tuple(args.variants),
        evaluation_sweeps=args.evaluation_sweeps,
        threads=args.threads,
        log=lambda line: print(line, flush=True),  # rounds show as they finish
    )
    if args.data:  # the documentation's data file (pdtorch.measured)
        columns = ["variant", "time to ε s", "min s", "max s", "speed-up", "per-round speed-up"]
        columns += ["CPU s", "full backups", "eval sweeps", "peak RSS GiB", "bytes/(s,a)"]
        columns += ["max ΔV"]
        rows = [
            [v, o["seconds"], o["min_s"], o["max_s"], o["speedup"], o["round_speedup"]]
            + [o["cpu_seconds"], o["iterations"], o["evaluation_sweeps"], o["peak_rss"] / 2**30]
            + [o["bytes_per_pair"], o["max_dv"]]
            for v, o in out.items()
            if not v.startswith("_")
        ]
        formats = {c: ".1f" for c in ("time to ε s", "min s", "max s", "CPU s", "bytes/(s,a)")}
        formats.update({"speed-up": ".2f", "per-round speed-up": ".2f", "peak RSS GiB": ".2f"})
        sampled = out["_sampling"]
        measured.write(
            args.data,
            title=f"V-iteration to epsilon on {args.system}",
            command=_viter_command(args),
            columns=columns,
            rows=rows,
            load_before=load,
            formats={**formats, "max ΔV": ".1e"},
            notes=f"{args.system}: {sampled['cores']:,} cores × {sampled['actions']} actions; "
            f"medians of {args.rounds} interleaved rounds, every run in its own process.",
        )


def add_viter_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, help="run config (YAML) whose grid to use")
    p.add_argument("--system", default="double_pendulum", help="system (default: %(default)s)")
    p.add_argument("--counts", type=int, nargs="+", help="core counts, e.g. 40 25 40 25")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (median)")
    p.add_argument(
        "--variants",
        nargs="+",
        default=list(VARIANTS),
        help=f"what to run, some of {' '.join(VARIANTS + BSPLINE_VARIANTS)}; an mpi variant may "
        "name its sweeps "
        "per backup, e.g. mpi-csr/50 (default: --evaluation-sweeps); the first is the reference",
    )
    p.add_argument("--evaluation-sweeps", type=int, default=40, help="mpi sweeps per backup")
    p.add_argument(
        "--data", help="also write the table as a documentation data file (pdtorch.measured)"
    )


def cmd_bench_derive(args: argparse.Namespace) -> None:
    from .testing.derivation_benchmark import run

    run(args)


def register_cli(sub, stage) -> None:
    """``pdtorch bench viter ...`` (V-iteration kernels) and ``pdtorch bench derive ...``."""
    bench = sub.add_parser("bench", help="benchmarks: print tables of medians and ratios")
    kinds = bench.add_subparsers(dest="benchmark", required=True)
    p = kinds.add_parser(
        "viter", help="V-iteration to epsilon: plain vs mpi, CSR vs lean transitions"
    )
    add_viter_arguments(p)
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    p.set_defaults(func=cmd_bench_viter)
    try:
        from .testing.derivation_benchmark import add_arguments
    except ImportError:
        return
    p = kinds.add_parser("derive", help="derivation methods: evaluations, time and gap to the max")
    add_arguments(p)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.set_defaults(func=cmd_bench_derive)
