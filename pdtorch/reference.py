"""A reference optimum for systems with a 2-D state: how far from optimal every method is.

The reference is the project's own machinery at a much finer resolution: the run's fuzzy grid
with every cell split into ``factor`` equal parts per axis (:func:`refine_partition`, so the
run's cores and its goal core stay cores), a fine equidistant action grid (``points`` per
action dimension, bounds included), transitions sampled by :func:`pdtorch.sampling.
sample_transitions` and fuzzy V-iteration to epsilon. Its greedy policy (the argmax of G over
the same fine action grid, :class:`pdtorch.derivation.fine_grid.FineGrid`) is rolled out by
:func:`pdtorch.evaluation.rollout` from the run's own initial states with the run's horizon
and metrics: the reference is just another policy.

**Certified by refinement**: it is solved at two resolutions (state factor and action points
both finer in the second); the second is the reference, the first its check. When their mean
discounted returns differ by more than ``tolerance`` times the second's magnitude the stage
fails in one line (:class:`ReferenceNotCertified`), naming both numbers.

The value solved for is the discounted return of the system's own ``gamma``, which the
episode metric ``discounted_return`` measures over the run's finite horizon; regret
(:mod:`pdtorch.regret`) compares the two on the same initial states.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import time
from typing import Any

import torch

from .errors import InputError
from .fuzzy import TWO_PI, FuzzyPartition
from .memory import peak_rss
from .sampling import sample_transitions
from .systems.base import DTYPE, System, initial_states
from .vfunction import VFunction
from .viteration import fuzzy_v_iteration

log = logging.getLogger("pdtorch.reference")

# the columns of the reference's episode table (results/<run>/<system>/reference.csv)
TABLE_COLUMNS = [
    "system",
    "initial_state",
    "discounted_return",
    "discounted_return_check",
    "avg_reward",
    "ss_error",
    "success",
]


class ReferenceNotCertified(InputError):
    """The two resolutions of a reference disagree by more than the configured tolerance."""


@dataclasses.dataclass(frozen=True)
class Resolution:
    """One resolution of the reference: each run cell split ``factor`` times per axis, and
    ``points`` equidistant actions per action dimension."""

    factor: int
    points: int


def refine_partition(partition: FuzzyPartition, factor: int) -> FuzzyPartition:
    """``partition`` with every cell split into ``factor`` equal parts along every axis.

    The run's cores stay cores (nested grids: the refinement can only add detail); a
    periodic axis also splits its wrap-around cell (from the last core to the first + 2 pi).
    """
    if isinstance(factor, bool) or int(factor) != factor or factor < 1:
        raise ValueError(f"refinement factor must be an integer >= 1, got {factor!r}")
    steps = torch.arange(factor, dtype=DTYPE) / factor
    cores = []
    for c, periodic in zip(partition.cores, partition.periodic, strict=True):
        ends = torch.cat([c, c[:1] + TWO_PI]) if periodic else c
        fine = (ends[:-1, None] + (ends[1:] - ends[:-1])[:, None] * steps).reshape(-1)
        cores.append(fine if periodic else torch.cat([fine, c[-1:]]))
    return FuzzyPartition(cores, partition.periodic)


def action_points(system: System, points: int) -> torch.Tensor:
    """The fine action grid ``(points^m, m)`` over the system's action box, bounds included."""
    from .derivation.base import box_grid

    low, high = (t.to(DTYPE) for t in system.action_bounds())
    return box_grid(low, high, int(points))


@dataclasses.dataclass
class Solution:
    """One resolution's V-function and what it cost."""

    resolution: Resolution
    vfunction: VFunction
    sample_seconds: float
    viterate_seconds: float
    iterations: int
    converged: bool

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.vfunction.partition.shape)


def solve_resolution(
    system: System,
    partition: FuzzyPartition,
    resolution: Resolution,
    *,
    epsilon: float,
    max_iterations: int,
    initial: VFunction | None = None,
    layout: str = "csr",
) -> Solution:
    """The V-function of ``system`` on ``partition`` refined by ``resolution`` (mpi; the
    sweep ``layout`` of :func:`pdtorch.viteration.fuzzy_v_iteration`).

    ``initial``: a coarser solution interpolated onto the fine cores as the starting value
    (the same fixed point within the bound; fewer sweeps).
    """
    fine = refine_partition(partition, resolution.factor)
    actions = action_points(system, resolution.points)
    start = time.perf_counter()
    transitions = sample_transitions(system, fine, actions)
    sampled = time.perf_counter() - start
    v0 = None if initial is None else initial(fine.core_states())
    result = fuzzy_v_iteration(
        transitions,
        system.gamma,
        epsilon,
        max_iterations=max_iterations,
        initial=v0,
        algorithm="mpi",
        layout=layout,
    )
    vf = VFunction.from_iteration(system, fine, actions, result, epsilon)
    return Solution(resolution, vf, sampled, result.wall_time, result.iterations, result.converged)


def greedy_metrics(
    solution: Solution, x0: torch.Tensor, horizon: int, objective: str = "fused"
) -> dict[str, torch.Tensor]:
    """The episode metrics of the solution's greedy policy (argmax of G over its fine
    action grid) from ``x0`` over ``horizon`` steps (:func:`pdtorch.evaluation.episode_metrics`)."""
    from .derivation.base import make_objective
    from .derivation.fine_grid import FineGrid
    from .evaluation import episode_metrics, rollout

    method = FineGrid(points=solution.resolution.points)
    roll = rollout(make_objective(solution.vfunction, objective), method, x0, horizon)
    return episode_metrics(roll)


@dataclasses.dataclass
class Reference:
    """A certified reference: the fine (``solutions[1]``) and check (``solutions[0]``)
    resolutions' metrics from the run's initial states, and the refinement difference."""

    system: str
    solutions: list[Solution]
    metrics: list[dict[str, torch.Tensor]]
    tolerance: float
    seconds: float

    @property
    def returns(self) -> torch.Tensor:
        """The reference's discounted return per initial state (the finer resolution)."""
        return self.metrics[1]["discounted_return"]

    def mean_returns(self) -> tuple[float, float]:
        """(check, reference) mean discounted returns over the initial states."""
        return tuple(float(m["discounted_return"].mean()) for m in self.metrics)

    def difference(self) -> float:
        """Reference minus check, mean discounted return."""
        check, ref = self.mean_returns()
        return ref - check

    def relative_difference(self) -> float:
        """|difference| over |reference's mean return| (the certified tolerance's unit)."""
        _, ref = self.mean_returns()
        return abs(self.difference()) / max(abs(ref), 1e-300)

    def certified(self) -> bool:
        return self.relative_difference() <= self.tolerance

    def columns(self) -> dict[str, list]:
        """The reference's episode table, :data:`TABLE_COLUMNS`."""
        fine, check = self.metrics[1], self.metrics[0]
        b = fine["discounted_return"].numel()
        return {
            "system": [self.system] * b,
            "initial_state": list(range(b)),
            "discounted_return": fine["discounted_return"].tolist(),
            "discounted_return_check": check["discounted_return"].tolist(),
            "avg_reward": fine["avg_reward"].tolist(),
            "ss_error": fine["ss_error"].tolist(),
            "success": fine["success"].tolist(),
        }

    def summary(self) -> dict[str, Any]:
        """The JSON summary: per resolution its grid, actions, cost and mean return."""
        means = self.mean_returns()
        return {
            "system": self.system,
            "tolerance": self.tolerance,
            "certified": self.certified(),
            "difference": self.difference(),
            "relative_difference": self.relative_difference(),
            "seconds": self.seconds,
            "peak_rss_bytes": peak_rss(),
            "resolutions": [
                {
                    "factor": s.resolution.factor,
                    "action_points": s.resolution.points,
                    "grid": list(s.shape),
                    "cores": math.prod(s.shape),
                    "actions": int(s.vfunction.actions.shape[0]),
                    "iterations": s.iterations,
                    "converged": s.converged,
                    "sample_seconds": s.sample_seconds,
                    "viterate_seconds": s.viterate_seconds,
                    "mean_discounted_return": mean,
                }
                for s, mean in zip(self.solutions, means, strict=True)
            ],
        }


def solve_reference(
    system: System,
    partition: FuzzyPartition,
    resolutions: list[Resolution],
    x0: torch.Tensor,
    horizon: int,
    *,
    epsilon: float,
    max_iterations: int = 10_000,
    tolerance: float = 1e-3,
    objective: str = "fused",
    name: str | None = None,
    layout: str = "csr",
) -> Reference:
    """Solve the two ``resolutions`` (coarse check first, warm-starting the second) and roll
    out both greedy policies from ``x0``; see the module docstring."""
    if system.state_dim != 2:
        raise ValueError(
            f"{system.name}: a reference needs a 2-D state, got {system.state_dim} dimensions"
        )
    if len(resolutions) != 2:
        raise ValueError(f"a reference needs two resolutions, got {len(resolutions)}")
    start = time.perf_counter()
    solutions, metrics, previous = [], [], None
    for res in resolutions:
        sol = solve_resolution(
            system,
            partition,
            res,
            epsilon=epsilon,
            max_iterations=max_iterations,
            initial=previous,
            layout=layout,
        )
        solutions.append(sol)
        metrics.append(greedy_metrics(sol, x0, horizon, objective))
        previous = sol.vfunction
        log.info(
            "%s x%d, %d actions per axis: grid %s, %d full backups (converged=%s), sampling "
            "%.1f s, V-iteration %.1f s, mean discounted return %.6g",
            name or system.name,
            res.factor,
            res.points,
            "x".join(map(str, sol.shape)),
            sol.iterations,
            sol.converged,
            sol.sample_seconds,
            sol.viterate_seconds,
            float(metrics[-1]["discounted_return"].mean()),
        )
    return Reference(
        name or system.name, solutions, metrics, tolerance, time.perf_counter() - start
    )


def check_certified(reference: Reference) -> None:
    """Raise :class:`ReferenceNotCertified` (one line) if the two resolutions disagree."""
    if not reference.certified():
        check, ref = reference.mean_returns()
        (a, b) = (s.resolution for s in reference.solutions)
        raise ReferenceNotCertified(
            f"reference of {reference.system} not certified: mean discounted return "
            f"{ref:.6g} (x{b.factor} grid, {b.points} actions per axis) against {check:.6g} "
            f"(x{a.factor}, {a.points}) differ by {100 * reference.relative_difference():.3g} "
            f"% > tolerance {100 * reference.tolerance:.3g} %; refine the resolutions or "
            "raise systems.<s>.reference.tolerance"
        )


# ---------------------------------------------------------------------------- CLI
def cmd_reference(args: argparse.Namespace) -> None:
    from . import config as cfg
    from .evaluation import csv_text, evaluation_settings
    from .io import atomic_write_text, save_code_sidecar

    config = cfg.load(args.config)
    system = cfg.build_system(config, args.system)
    block = cfg.reference_block(config, args.system)
    partition = cfg.build_partition(config, args.system, system)
    settings = evaluation_settings(config, args.system)
    x0 = initial_states(system, settings["initial_states"], int(config["seed"]))
    vconf = cfg.system_config(config, args.system)["viteration"]
    resolutions = [
        Resolution(int(f), int(p))
        for f, p in zip(block["factors"], block["action_points"], strict=True)
    ]
    reference = solve_reference(
        system,
        partition,
        resolutions,
        x0,
        settings["horizon"],
        epsilon=float(block["epsilon"] or vconf["epsilon"]),
        max_iterations=int(vconf["max_iterations"]),
        tolerance=float(block["tolerance"]),
        objective=settings["objective"],
        name=args.system,
        layout=str(block["layout"]),
    )
    summary = reference.summary()
    summary["config_hash"] = cfg.reference_hash(config, args.system)
    check, ref = reference.mean_returns()
    log.info(
        "reference %s: mean discounted return %.6g (check %.6g, difference %.3g %%), "
        "%.1f s, peak RSS %.0f MiB",
        args.system,
        ref,
        check,
        100 * reference.relative_difference(),
        reference.seconds,
        summary["peak_rss_bytes"] / 2**20,
    )
    check_certified(reference)  # before writing: an uncertified reference leaves no table
    atomic_write_text(args.out_summary, json.dumps(summary, indent=2) + "\n")
    atomic_write_text(args.out_table, csv_text(reference.columns()))
    save_code_sidecar(args.out_table, cfg.reference_code(config, args.system))


def register_cli(sub, stage) -> None:
    """Add ``pdtorch reference`` to the command line."""
    p = stage(
        "reference",
        cmd_reference,
        "a certified reference optimum of a 2-D-state system (fine V-iteration, two resolutions)",
    )
    p.add_argument("--system", required=True)
    p.add_argument("--out-table", required=True, help="the reference's episode table (.csv)")
    p.add_argument("--out-summary", required=True, help="its JSON summary (resolutions, cost)")
