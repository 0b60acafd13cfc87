"""Cost of the B-spline representation against the multilinear one, side by side.

``python benchmarks/bspline_cost.py BASE.pt [--sweeps 20]``: samples the base's grid with
triangular (2^n) and quadratic B-spline (3^n) memberships, builds both sparse matrices,
times alternating Bellman sweeps (median of ``--rounds``), runs ``--sweeps`` warm-started
B-spline sweeps and extrapolates the sweeps to the base's epsilon from the observed
contraction rate. Peak RSS from ``pdtorch.memory.peak_rss``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import torch

from pdtorch import memory
from pdtorch.representations.bspline import BSplinePartition
from pdtorch.sampling import sample_dense_transitions, sample_transitions
from pdtorch.vfunction import VFunction
from pdtorch.viteration import bellman_sweep, transition_matrix


def rss_gb() -> float:
    return memory.peak_rss() / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("base")
    parser.add_argument("--sweeps", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    base = VFunction.load(args.base)
    system, actions = base.system, base.actions
    parts = {
        "multilinear": base.partition,
        "bspline": BSplinePartition(base.partition.cores, base.partition.periodic),
    }
    mats, rewards = {}, {}
    for name, part in parts.items():
        start = time.perf_counter()
        if name == "multilinear":  # the lean cells, expanded to their 2^n memberships
            tr = sample_transitions(system, part, actions).dense()
        else:
            tr = sample_dense_transitions(system, part, actions)
        sampling = time.perf_counter() - start
        mats[name], rewards[name] = transition_matrix(tr), tr.reward
        print(
            f"{system.name} {name}: {part.num_memberships} memberships per next state, "
            f"sampling {sampling:.1f} s, {tr.nbytes() / 1e9:.2f} GB, peak RSS {rss_gb():.2f} GB",
            flush=True,
        )
        del tr
    times = {name: [] for name in mats}
    v = base.values.clone()
    for _ in range(args.rounds):  # alternate: the machine's load hits both alike
        for name in mats:
            start = time.perf_counter()
            bellman_sweep(mats[name], rewards[name], v, base.gamma, greedy=False)
            times[name].append(time.perf_counter() - start)
    med = {k: statistics.median(t) for k, t in times.items()}
    print(
        f"sweep median: multilinear {med['multilinear']:.3f} s, bspline {med['bspline']:.3f} s "
        f"(ratio {med['bspline'] / med['multilinear']:.2f}); all: {times}",
        flush=True,
    )
    residuals = []
    for _ in range(args.sweeps):
        new, _ = bellman_sweep(mats["bspline"], rewards["bspline"], v, base.gamma, greedy=False)
        residuals.append(float((new - v).abs().max()))
        v = new
    rate = (residuals[-1] / residuals[len(residuals) // 2]) ** (
        1.0 / (len(residuals) - 1 - len(residuals) // 2)
    )
    remaining = math.log(base.epsilon / residuals[-1]) / math.log(rate) if rate < 1 else math.inf
    print(
        f"warm-started bspline residuals {[f'{r:.3g}' for r in residuals]}; rate {rate:.4f}; "
        f"about {args.sweeps + max(0.0, remaining):.0f} sweeps to epsilon {base.epsilon:g} "
        f"(multilinear from zero: {base.iterations})",
        flush=True,
    )


if __name__ == "__main__":
    main()
