"""Cost and accuracy of the derivation methods (``pdtorch bench derive``, benchmarks/derivation.py).

For synthetic landscapes (m = 1, 2, 3; interior, boundary and mixed maximisers, from
:mod:`pdtorch.testing`) and for real V-functions (artifact paths), per method: model
evaluations of G per decision (counted by :class:`pdtorch.testing.CountingObjective`,
and checked against the method's own count), wall time per 1,000 decisions (median of
repeats, decisions batched as in a rollout), and the mean and max gap to the true
maximum of G (fine grid plus zooming grids, :func:`pdtorch.testing.true_maximum`).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import pandas as pd
import torch

from ..derivation import make
from . import CountingObjective, Landscape, true_maximum

COLUMNS = [
    "problem",
    "m",
    "method",
    "params",
    "evals_per_decision",
    "ms_per_1000_decisions",
    "mean_gap",
    "max_gap",
    "states",
]


def problems(states: int, seed: int, vfunctions: list[str]):
    """(name, objective, states) for the synthetic landscapes and the given V-functions."""
    for m in (1, 2, 3):
        land = Landscape(m)
        for kind in ("interior", "boundary", "mixed"):
            yield f"landscape_{kind}", land, land.states(states, kind, seed)
    for path in vfunctions:
        from ..vfunction import VFunction
        from .base import Objective

        vf = VFunction.load(path)
        low, high = vf.system.state_bounds()
        gen = torch.Generator().manual_seed(seed)
        x = low + torch.rand(states, low.numel(), generator=gen, dtype=low.dtype) * (high - low)
        yield vf.system.name, Objective(vf), x


def benchmark(
    methods: dict[str, dict],
    *,
    states: int = 100,
    repeats: int = 3,
    seed: int = 0,
    vfunctions: list[str] = (),
    log=print,
) -> pd.DataFrame:
    rows = []
    for name, objective, x in problems(states, seed, list(vfunctions)):
        _, g_true = true_maximum(objective, x)
        for method_name, params in methods.items():
            counting = CountingObjective(objective)
            res = make(method_name, **params).derive(counting, x)
            if counting.total != res.evaluations * x.shape[0]:
                raise RuntimeError(
                    f"{method_name}: reports {res.evaluations} evaluations per decision but made "
                    f"{counting.total / x.shape[0]:g}"
                )
            times = []
            for _ in range(repeats):  # a fresh method each time: same seeds, same work
                method = make(method_name, **params)
                start = time.perf_counter()
                method.derive(objective, x)
                times.append(time.perf_counter() - start)
            g = objective(x, res.actions.unsqueeze(1)).squeeze(1)
            gap = (g_true - g).clamp_min(0.0)  # a method may beat the reference by rounding
            rows.append(
                {
                    "problem": name,
                    "m": objective.action_dim,
                    "method": method_name,
                    "params": ",".join(f"{k}={v}" for k, v in params.items()),
                    "evals_per_decision": res.evaluations,
                    "ms_per_1000_decisions": 1e6 * statistics.median(times) / x.shape[0],
                    "mean_gap": float(gap.mean()),
                    "max_gap": float(gap.max()),
                    "states": x.shape[0],
                }
            )
            log(
                f"{name:22s} m={objective.action_dim} {method_name:20s} "
                f"evals={res.evaluations:6d} ms/1000={rows[-1]['ms_per_1000_decisions']:9.1f} "
                f"gap mean={rows[-1]['mean_gap']:.2e} max={rows[-1]['max_gap']:.2e}"
            )
    return pd.DataFrame(rows, columns=COLUMNS)


def add_arguments(p: argparse.ArgumentParser, *, shared: bool = False) -> None:
    """Options of the derivation benchmark; ``shared``: inside ``pdtorch bench``, whose
    parser already has ``--config`` (the methods come from its ``methods:`` block) and
    ``--repeats``."""
    if not shared:
        p.add_argument(
            "--config",
            help="YAML config whose `methods:` block to benchmark "
            "(default: workflow/config/default.yaml if present, else every method's defaults)",
        )
        p.add_argument("--repeats", type=int, default=3, help="timing repeats (median)")
    p.add_argument("--vfunction", nargs="*", default=[], help="V-function artifacts to include")
    p.add_argument("--states", type=int, default=100, help="states (decisions) per problem")
    p.add_argument("--seed", type=int, default=0, help="seed of the benchmark states")
    p.add_argument("--out", help="CSV to write")


def run(args: argparse.Namespace) -> pd.DataFrame:
    """Benchmark the methods of ``args.config`` (or all, with defaults); print, write the CSV."""
    from . import names

    methods = {n: {} for n in names()}
    default = Path("workflow/config/default.yaml")
    path = args.config or (default if default.exists() else None)
    if path:
        import yaml

        block = (yaml.safe_load(Path(path).read_text()) or {}).get("methods")
        if block:
            methods = {k: dict(v or {}) for k, v in block.items()}
    table = benchmark(
        methods,
        states=args.states,
        repeats=args.repeats,
        seed=args.seed,
        vfunctions=args.vfunction,
    )
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(table.drop(columns=["params"]).to_string(index=False, float_format="%.3g"))
    if args.out:
        from ..io import atomic_write_text

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out, table.to_csv(index=False))
    return table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    run(args)
    return 0
