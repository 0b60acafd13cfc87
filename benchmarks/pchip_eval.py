"""PCHIP evaluation: the fast interpolant against the straightforward one, side by side.

``python benchmarks/pchip_eval.py results/paper/double_pendulum/vfunction.pchip.pt
[--points 8100] [--rounds 7]``: times ``PchipVFunction.__call__`` (first-stage slopes
precomputed per V-function) and :func:`pdtorch.testing.pchip_reference.full_stencil_pchip`
(every slope at every point, 4^n stencil values) on the same seeded states, one thread,
alternating, median of ``--rounds``, and checks that both give the same bits. 8,100 points
are one decision of ``chebyshev`` (81 nodes) for 100 states.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from pdtorch.representations.pchip import PchipVFunction
from pdtorch.testing.pchip_reference import full_stencil_pchip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("vfunction", help="a vfunction.pchip.pt artifact")
    parser.add_argument("--points", type=int, default=8100)
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    torch.set_num_threads(1)
    f = PchipVFunction.load(args.vfunction)
    low, high = f.system.state_bounds()
    gen = torch.Generator().manual_seed(0)
    x = low + (high - low) * torch.rand(args.points, f.ndim, dtype=torch.float64, generator=gen)
    same = torch.equal(f(x), full_stencil_pchip(f, x))
    times: dict[str, list[float]] = {"fast": [], "full stencil": []}
    for _ in range(args.rounds):
        for name, fn in (("fast", f), ("full stencil", lambda y: full_stencil_pchip(f, y))):
            start = time.perf_counter()
            fn(x)
            times[name].append(time.perf_counter() - start)
    fast, full = (statistics.median(times[k]) for k in ("fast", "full stencil"))
    print(f"{f.system.name}: {args.points} points, {f.ndim}-D, same bits: {same}")
    print(f"fast {1e3 * fast:.1f} ms, full stencil {1e3 * full:.1f} ms: {full / fast:.2f}x")


if __name__ == "__main__":
    main()
