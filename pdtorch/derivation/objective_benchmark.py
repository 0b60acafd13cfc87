"""Cost of one evaluation of G, eager against fused, and its arithmetic bound (``pdtorch bench
derive``, the second table).

Per V-function and batch (``states`` x the candidates per state of a method), side by side in
one process: microseconds per evaluation of G without and with its gradient in u, for the eager
objective (torch ops) and the fused one (compiled kernels), as medians of interleaved repeats
of the process's CPU time (one thread: on a loaded machine the time other processes take from
it does not count). The arithmetic bound of one evaluation is its flop count divided by a
measured peak: the model's flops counted by running the kernel's model on a counting scalar
type (``+ - * /`` and the transcendental calls separately), the multilinear interpolation's
from its formula; the peaks are the same library's register-resident multiply-add chains
(flop/s) and independent ``sin`` calls (calls/s), measured in the same run. ``first_call_s`` is
the cost of the first use on a machine: building the kernels into an empty cache in a fresh
process (``build_s``), and loading them from the cache in a fresh process (``load_s``).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time

import torch

from .. import kernels
from ..systems.base import DTYPE
from ..vfunction import VFunction
from .base import Objective
from .fused_objective import FusedObjective

COLUMNS = [
    "system",
    "candidates",
    "batch",
    "eager_us",
    "fused_us",
    "speedup",
    "eager_grad_us",
    "fused_grad_us",
    "speedup_grad",
    "flops",
    "transcendental",
    "bound_us",
    "fused_over_bound",
    "build_s",
    "load_s",
]


def interpolation_flops(n: int, periodic: tuple[bool, ...]) -> int:
    """Flops of one multilinear interpolation and the G combination: per dimension the
    fraction (3) and its complement (1), wrapping a periodic one (3); the 2^n corner weights
    as a product tree (2^(n+1) - 2) and their weighted sum (2^(n+1)); then r + gamma v (2)."""
    per_dim = 4 * n + 3 * sum(periodic)
    return per_dim + (2 ** (n + 1) - 2) + 2 ** (n + 1) + 2


def peaks(repeats: int = 5) -> tuple[float, float]:
    """(flop/s of multiply-add chains, sin calls/s): medians of ``repeats`` measurements."""
    lib = kernels.library()
    arith, sin = [], []
    for _ in range(repeats):
        iters = 2_000_000
        start = time.process_time()
        lib.pdtorch_peak_loop(iters, 0.999999, 1e-7)
        arith.append(16 * iters / (time.process_time() - start))
        calls = 500_000
        start = time.process_time()
        lib.pdtorch_peak_sin(calls, 0.3)
        sin.append(calls / (time.process_time() - start))
    return statistics.median(arith), statistics.median(sin)


def first_call_costs() -> tuple[float, float]:
    """(build CPU seconds into an empty cache, load CPU seconds from it), each in a fresh
    process, the compiler's included."""
    # CPU seconds of the process and of its children (ninja, the compiler): load-independent
    code = (
        "import resource as r, time, pdtorch.kernels as k\n"
        "def cpu():\n"
        "    s, c = r.getrusage(r.RUSAGE_SELF), r.getrusage(r.RUSAGE_CHILDREN)\n"
        "    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime\n"
        "t = cpu(); k.library(); print(cpu() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**__import__("os").environ, "PDTORCH_KERNEL_CACHE": cache}
        out = []
        for _ in range(2):  # the first builds, the second finds it built
            proc = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            out.append(float(proc.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def objective_costs(
    vfunctions: list[VFunction],
    candidates: dict[str, list[int]],
    *,
    states: int = 100,
    repeats: int = 3,
    seed: int = 0,
    first_call: bool = True,
    log=print,
) -> list[dict]:
    """One row per V-function and candidate count (per state) in ``candidates[system]``."""
    arith_peak, sin_peak = peaks()  # again per row below, interleaved with the timings
    build_s, load_s = first_call_costs() if first_call else (float("nan"), float("nan"))
    log(
        f"peaks: {arith_peak / 1e9:.2f} Gflop/s (multiply-add chains), "
        f"{sin_peak / 1e6:.1f} M sin/s; kernels: build {build_s:.1f} s, load {load_s:.3f} s"
    )
    rows = []
    for vf in vfunctions:
        system = vf.system
        eager, fused = Objective(vf), FusedObjective(vf)
        gen = torch.Generator().manual_seed(seed)
        lo, hi = (t.to(DTYPE) for t in system.state_bounds())
        ulo, uhi = (t.to(DTYPE) for t in system.action_bounds())
        x = lo + (hi - lo) * torch.rand(states, lo.numel(), generator=gen, dtype=DTYPE)
        model = fused.model
        flops, trans = (0, 0) if model is None else model.flops(x[0], 0.5 * (ulo + uhi))
        if fused.grid is not None:
            flops += interpolation_flops(system.state_dim, vf.partition.periodic)
        for k in candidates.get(system.name, []):
            shape = (states, k, ulo.numel())
            u = ulo + (uhi - ulo) * torch.rand(*shape, generator=gen, dtype=DTYPE)
            n = states * k

            def value(obj, x=x, u=u):
                with torch.no_grad():
                    obj(x, u)

            def gradient(obj, x=x, u=u):
                uu = u.clone().requires_grad_(True)
                torch.autograd.grad(obj(x, uu).sum(), uu)

            for obj in (eager, fused):  # warm-up (first calls allocate)
                value(obj)
                gradient(obj)
            times: dict[str, list[float]] = {}
            peak_runs = []
            for _ in range(repeats):  # interleaved: the machine's load hits all four alike
                peak_runs.append(peaks(1))
                for name, fn, obj in (
                    ("eager_us", value, eager),
                    ("fused_us", value, fused),
                    ("eager_grad_us", gradient, eager),
                    ("fused_grad_us", gradient, fused),
                ):
                    start = time.process_time()
                    fn(obj)
                    times.setdefault(name, []).append(1e6 * (time.process_time() - start) / n)
            t = {name: statistics.median(v) for name, v in times.items()}
            arith_peak = statistics.median(p[0] for p in peak_runs)
            sin_peak = statistics.median(p[1] for p in peak_runs)
            bound_us = 1e6 * (flops / arith_peak + trans / sin_peak)
            row = {
                "system": system.name,
                "candidates": k,
                "batch": n,
                **t,
                "speedup": t["eager_us"] / t["fused_us"],
                "speedup_grad": t["eager_grad_us"] / t["fused_grad_us"],
                "flops": flops,
                "transcendental": trans,
                "bound_us": bound_us,
                "fused_over_bound": t["fused_us"] / bound_us if bound_us else float("nan"),
                "build_s": build_s,
                "load_s": load_s,
            }
            rows.append(row)
            log(
                f"{system.name:16s} K={k:4d} batch={n:6d}  G: eager {t['eager_us']:8.3f} "
                f"fused {t['fused_us']:7.3f} us ({row['speedup']:5.1f}x)  G+grad: eager "
                f"{t['eager_grad_us']:8.3f} fused {t['fused_grad_us']:7.3f} us "
                f"({row['speedup_grad']:5.1f}x)  bound {bound_us:6.3f} us "
                f"({flops} flops + {trans} sin/cos): fused/bound {row['fused_over_bound']:.1f}"
            )
    return rows
