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


def problems(states: int, seed: int, vfunctions: list[str], objective_kind: str = "fused"):
    """(name, objective, states) for the synthetic landscapes and the given V-functions
    (their G ``objective_kind``: fused or eager)."""
    for m in (1, 2, 3):
        land = Landscape(m)
        for kind in ("interior", "boundary", "mixed"):
            yield f"landscape_{kind}", land, land.states(states, kind, seed)
    for path in vfunctions:
        from ..vfunction import VFunction
        from .base import make_objective

        vf = VFunction.load(path)
        low, high = vf.system.state_bounds()
        gen = torch.Generator().manual_seed(seed)
        x = low + torch.rand(states, low.numel(), generator=gen, dtype=low.dtype) * (high - low)
        yield vf.system.name, make_objective(vf, objective_kind), x


def benchmark(
    methods: dict[str, dict],
    *,
    states: int = 100,
    repeats: int = 3,
    seed: int = 0,
    vfunctions: list[str] = (),
    objective_kind: str = "fused",
    log=print,
) -> pd.DataFrame:
    rows = []
    for name, objective, x in problems(states, seed, list(vfunctions), objective_kind):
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
    p.add_argument(
        "--objective", choices=["fused", "eager"], default="fused", help="G of the methods table"
    )
    p.add_argument(
        "--tables",
        nargs="+",
        choices=["methods", "objective"],
        default=["methods", "objective"],
        help="methods: evaluations, time and gaps per method; objective: eager vs fused cost "
        "of one G evaluation and its arithmetic bound (CSV: --out with .objective.csv)",
    )
    p.add_argument(
        "--no-first-call",
        action="store_true",
        help="objective table: skip measuring the kernels' build in an empty cache",
    )


def run(args: argparse.Namespace) -> pd.DataFrame:
    """Benchmark the methods of ``args.config`` (or all, with defaults) and the cost of G;
    print, write the CSVs."""
    from . import names

    methods = {n: {} for n in names()}
    default = Path("workflow/config/default.yaml")
    path = args.config or (default if default.exists() else None)
    block = None
    if path:
        import yaml

        block = (yaml.safe_load(Path(path).read_text()) or {}).get("methods")
        if block:
            methods = {k: dict(v or {}) for k, v in block.items()}
    table = pd.DataFrame(columns=COLUMNS)
    if "methods" in args.tables:
        table = benchmark(
            methods,
            states=args.states,
            repeats=args.repeats,
            seed=args.seed,
            vfunctions=args.vfunction,
            objective_kind=args.objective,
        )
        with pd.option_context("display.width", 200, "display.max_rows", 500):
            print(table.drop(columns=["params"]).to_string(index=False, float_format="%.3g"))
    if args.out:
        from ..io import atomic_write_text

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        if "methods" in args.tables:
            atomic_write_text(args.out, table.to_csv(index=False))
    if "objective" in args.tables:
        costs = objective_table(args, path, methods)
        if args.out:
            atomic_write_text(
                str(Path(args.out).with_suffix(".objective.csv")), costs.to_csv(index=False)
            )
    return table


def objective_table(args: argparse.Namespace, config_path, methods: dict) -> pd.DataFrame:
    """The eager-vs-fused cost of G (:mod:`.objective_benchmark`) on the given V-functions, or
    on V-functions over the config's grids of the three paper systems, at the candidate counts
    of the config's ``fine_grid`` and ``chebyshev``."""
    from ..vfunction import VFunction
    from .objective_benchmark import COLUMNS as COST_COLUMNS
    from .objective_benchmark import objective_costs

    if args.vfunction:
        vfs = [VFunction.load(p) for p in args.vfunction]
    else:
        vfs = [synthetic_vfunction(config_path, s) for s in PAPER_SYSTEMS]
    points = int(methods.get("fine_grid", {}).get("points", 31))
    degree = methods.get("chebyshev", {}).get("degree", 8)
    counts = {}
    for vf in vfs:
        m = vf.system.action_dim
        degrees = [degree] * m if isinstance(degree, int) else list(degree)
        nodes = 1
        for d in degrees:
            nodes *= d + 1
        counts[vf.system.name] = [nodes, points**m]
    rows = objective_costs(
        vfs,
        counts,
        states=args.states,
        repeats=max(args.repeats, 3),
        seed=args.seed,
        first_call=not args.no_first_call,
    )
    costs = pd.DataFrame(rows, columns=COST_COLUMNS)
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(costs.to_string(index=False, float_format="%.3g"))
    return costs


PAPER_SYSTEMS = ("pendulum", "double_pendulum", "mountain_car_3d")


def synthetic_vfunction(config_path, system: str):
    """A multilinear V-function on ``systems.<system>.grid`` of the config (values: minus the
    squared distance to the goal in box units; the cost of G does not depend on them)."""
    from .. import config as cfg
    from ..vfunction import VFunction

    config = cfg.load(config_path) if config_path else None
    if config is None or system not in config["systems"]:
        raise SystemExit(f"the objective table needs --vfunction or a config with {system!r}")
    sys_ = cfg.build_system(config, system)
    part = cfg.build_partition(config, system, sys_)
    lo, hi = sys_.state_bounds()
    z = (part.core_states() - torch.tensor(sys_.goal, dtype=lo.dtype)) / (hi - lo)
    values = -(z**2).sum(dim=1)
    actions = cfg.build_actions(config, system, sys_)
    return VFunction(sys_, part, values, actions, sys_.gamma, 0.0, 0, [], True, 0.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    run(args)
    return 0
