"""Continuous-action improvement of the critic: per-core action augmentation.

The fuzzy V-iteration fixed point V_0 is the value of the *discrete* set U. Near an
unstable equilibrium it is far below the continuous-action optimum (holding it with
bang-bang actions is costly), and every policy derived from it inherits that. This stage
starts from V_0 and runs rounds k = 1, 2, ...:

1. derive a continuous action ``pi_k(x_i)`` at every core ``x_i`` from ``V_{k-1}`` with a
   derivation method (batched over all cores, in chunks), i.e. approximately maximise
   ``G(x_i, u) = r(x_i, u) + gamma V_{k-1}^(f(x_i, u))`` over the action box;
2. sample that one transition per core (the lean layout of :mod:`pdtorch.sampling`);
3. V-iterate, warm-started from ``V_{k-1}``, the operator with per-core action sets
   ``U_k(x_i) = U + {pi_1(x_i), ..., pi_k(x_i)}`` (earlier rounds' actions are kept):

       (T_k V)[i] = max over u in U_k(x_i) of
                    r(x_i, u) + gamma (1 - terminal) sum_c phi_c(f(x_i, u)) V[c]

Guarantees (``delta = gamma epsilon / (1 - gamma)``, the V-iteration bound):

- *Contraction.* The memberships are non-negative and sum to one, so every ``T_k`` is a
  gamma-contraction in the sup-norm (an averager), with a unique fixed point ``V_k*``;
  each round's V-iteration stops at ``||T_k V - V||_inf <= epsilon`` and returns a
  ``V_k`` with ``||V_k - V_k*||_inf <= delta``.
- *Monotone rounds.* ``U_k(x_i)`` contains ``U_{k-1}(x_i)``, so ``T_k V >= T_{k-1} V`` for
  every V, hence ``V_k* >= V_{k-1}*`` at every core, whatever the method derives (an action
  worse than U's best is never chosen by the max). The computed values satisfy
  ``V_k >= V_{k-1} - 2 delta``. The sequence is bounded above by ``V_box*``, the fixed point
  of the same operator with the max over the whole action box at every core, so it
  converges.
- *Stopping rule.* Stop after round k when ``||V_k - V_{k-1}||_inf <= tolerance``, or after
  ``rounds`` rounds.
- *Error bound.* The result is within ``delta`` of ``V_K*``, a lower bound of ``V_box*``.
  If the method maximised G exactly at every core (from ``V_{K-1}*``), then
  ``V_K* - V_{K-1}* >= T_box V_{K-1}* - V_{K-1}*`` and ``||V_box* - W|| <= ||T_box W - W||
  / (1 - gamma)`` give ``||V_box* - V_K||_inf <= (tolerance + 2 delta) / (1 - gamma) +
  delta`` on stopping by the tolerance; an inexact maximiser adds its shortfall at the
  cores to the tolerance.

Cost per round: one batched derivation over all cores (evaluations per core as the
method's), one transition per core (1/|U| more transition memory per round) and the
V-iteration's sweeps.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import torch

from .derivation.base import Method, make_objective
from .progress import bar as tqdm
from .sampling import Transitions, append_columns, sample_core_actions
from .vfunction import VFunction
from .viteration import check_parameters, fuzzy_v_iteration

log = logging.getLogger("pdtorch.improvement")

DEFAULT_METHOD = "chebyshev_refined"


@dataclasses.dataclass
class ImprovementResult:
    """The improved critic and how it was reached, round by round.

    ``values``: ``V_K`` at the cores; ``core_actions``: ``(N, K, m)``, ``pi_k(x_i)``;
    ``changes``: ``||V_k - V_{k-1}||_inf`` per round; ``iterations`` and ``residuals``: each
    round's V-iteration backups and residual history; ``converged``: stopped by the
    tolerance (not by ``rounds``); ``rounds_converged``: each round's V-iteration reached
    epsilon.
    """

    values: torch.Tensor
    core_actions: torch.Tensor
    changes: list[float]
    iterations: list[int]
    residuals: list[list[float]]
    converged: bool
    rounds_converged: list[bool]
    derivation_seconds: list[float]
    sampling_seconds: list[float]
    iteration_seconds: list[float]
    evaluations_per_core: list[int]

    @property
    def rounds(self) -> int:
        return len(self.changes)

    def info(self, method: str, params: dict[str, Any], tolerance: float) -> dict[str, Any]:
        """The artifact's ``info``: JSON-able metadata plus the per-core actions tensor (no
        timings: :meth:`timings`)."""
        return {
            "improvement": {
                "method": method,
                "method_params": dict(params),
                "rounds": self.rounds,
                "tolerance": float(tolerance),
                "changes": [float(c) for c in self.changes],
                "iterations": list(self.iterations),
                "residuals": [[float(r) for r in rs] for rs in self.residuals],
                "converged": bool(self.converged),
                "rounds_converged": list(self.rounds_converged),
                "evaluations_per_core": list(self.evaluations_per_core),
            },
            "core_actions": self.core_actions.clone(),
        }

    def timings(self) -> dict[str, list[float]]:
        """Each round's seconds (the summary's, never the artifact's: see :mod:`pdtorch.io`)."""
        return {
            "derivation_seconds": list(self.derivation_seconds),
            "sampling_seconds": list(self.sampling_seconds),
            "iteration_seconds": list(self.iteration_seconds),
        }


def check_improvement(rounds: Any, tolerance: Any, chunk_size: Any = 1) -> None:
    """``rounds`` an integer >= 1, ``tolerance`` >= 0 and finite, ``chunk_size`` >= 1."""
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds must be an integer >= 1, got {rounds!r}")
    if isinstance(tolerance, bool) or not isinstance(tolerance, int | float):
        raise ValueError(f"tolerance must be a number >= 0, got {tolerance!r}")
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")


def derive_at_cores(
    vfunction: VFunction,
    method: Method,
    *,
    chunk_size: int = 2048,
    objective: str = "fused",
    progress: bool = False,
) -> tuple[torch.Tensor, int]:
    """``pi(x_i)`` ``(N, m)`` at every core of ``vfunction``'s partition (G from its values,
    ``objective`` as :func:`pdtorch.derivation.base.make_objective`), ``chunk_size`` cores per
    call of ``method.derive``, and its evaluations per core."""
    states = vfunction.partition.core_states()
    objective = make_objective(vfunction, objective)
    out = torch.empty(states.shape[0], vfunction.system.action_dim, dtype=states.dtype)
    evaluations = 0
    starts = range(0, states.shape[0], chunk_size)
    desc = f"deriving {method.name} at the cores"
    for s in tqdm(starts, desc=desc, disable=not progress, unit="chunk"):
        d = method.derive(objective, states[s : s + chunk_size])
        out[s : s + chunk_size] = d.actions.detach()
        evaluations = int(d.evaluations)
    return out, evaluations


def improve(
    vfunction: VFunction,
    transitions: Transitions,
    method: Method,
    *,
    rounds: int = 1,
    tolerance: float = 0.0,
    epsilon: float | None = None,
    max_iterations: int = 10_000,
    algorithm: str = "plain",
    evaluation_sweeps: int = 40,
    layout: str = "csr",
    chunk_size: int = 2048,
    objective: str = "fused",
    progress: bool = False,
    on_round: Callable[[int, torch.Tensor], None] | None = None,
) -> ImprovementResult:
    """Rounds of per-core action augmentation from the discrete fixed point ``vfunction``.

    ``transitions``: the lean transitions of U on ``vfunction``'s grid (the ``sample``
    artifact); ``method``: the derivation method of ``pi_k``; ``epsilon`` of each round's
    V-iteration (None: ``vfunction.epsilon``); ``algorithm``, ``evaluation_sweeps`` and
    ``layout`` as in :func:`~pdtorch.viteration.fuzzy_v_iteration` (mpi: the same fixed
    point and bound); ``objective``: how G is computed at the cores (``"fused"`` compiled
    kernels or ``"eager"`` torch ops, equal within rounding); ``chunk_size``
    cores per derive call; ``on_round(k, V_k)`` is called after every round (benchmarks
    measure each round's V). See the module docstring for the guarantees.
    """
    check_improvement(rounds, tolerance, chunk_size)
    if not isinstance(method, Method):
        raise TypeError(f"method must be a pdtorch.derivation.Method, got {type(method).__name__}")
    epsilon = float(vfunction.epsilon if epsilon is None else epsilon)
    gamma = float(vfunction.gamma)
    check_parameters(gamma, epsilon, max_iterations, algorithm, evaluation_sweeps)
    partition, system = vfunction.partition, vfunction.system
    if transitions.num_states != partition.num_cores or (
        tuple(transitions.grid_shape) != tuple(partition.shape)
    ):
        raise ValueError(
            f"the transitions ({transitions.num_states} cores, grid {transitions.grid_shape}) "
            f"do not belong to the V-function's grid {partition.shape}"
        )
    values = vfunction.values.clone()
    augmented = transitions
    actions: list[torch.Tensor] = []
    result = ImprovementResult(values, torch.empty(0), [], [], [], False, [], [], [], [], [])
    for k in range(1, rounds + 1):
        current = dataclasses.replace(vfunction, values=values)
        start = time.perf_counter()
        pi, evaluations = derive_at_cores(
            current, method, chunk_size=chunk_size, objective=objective, progress=progress
        )
        result.derivation_seconds.append(time.perf_counter() - start)
        result.evaluations_per_core.append(evaluations)
        start = time.perf_counter()
        augmented = append_columns(augmented, sample_core_actions(system, partition, pi))
        result.sampling_seconds.append(time.perf_counter() - start)
        actions.append(pi)
        vi = fuzzy_v_iteration(
            augmented,
            gamma,
            epsilon,
            max_iterations=max_iterations,
            initial=values,
            progress=progress,
            algorithm=algorithm,
            evaluation_sweeps=evaluation_sweeps,
            layout=layout,
        )
        change = float((vi.values - values).abs().max())
        values = vi.values
        result.changes.append(change)
        result.iterations.append(vi.iterations)
        result.residuals.append([float(r) for r in vi.residuals])
        result.rounds_converged.append(bool(vi.converged))
        result.iteration_seconds.append(vi.wall_time)
        log.info(
            "round %d: %s at %d cores in %.1f s (%d evaluations each); %d backups in %.1f s; "
            "||V_k - V_k-1||_inf = %.3g",
            k,
            method.name,
            partition.num_cores,
            result.derivation_seconds[-1],
            evaluations,
            vi.iterations,
            vi.wall_time,
            change,
        )
        if on_round is not None:
            on_round(k, values)
        if change <= tolerance:
            result.converged = True
            break
    result.values = values
    result.core_actions = torch.stack(actions, dim=1)
    return result


def improved_vfunction(
    base: VFunction,
    result: ImprovementResult,
    *,
    method: str,
    params: dict[str, Any],
    tolerance: float,
    epsilon: float,
    config_hash: str = "",
    code: dict | None = None,
) -> VFunction:
    """The improved critic as a V-function artifact like V-iteration's (same class and
    format): its values, the last round's residuals, all rounds' backups, ``info``."""
    return VFunction(
        system=base.system,
        partition=base.partition,
        values=result.values,
        actions=base.actions,
        gamma=base.gamma,
        epsilon=epsilon,
        iterations=sum(result.iterations),
        residuals=result.residuals[-1],
        converged=all(result.rounds_converged),
        wall_time=sum(result.derivation_seconds + result.sampling_seconds)
        + sum(result.iteration_seconds),
        config_hash=config_hash,
        code=dict(code or {}),
        info=result.info(method, params, tolerance),
    )


# ---------------------------------------------------------------------------- CLI
def cmd_improve(args: argparse.Namespace) -> None:
    import json

    from . import config as cfg
    from .errors import ConfigError
    from .io import atomic_write_text

    config = cfg.load(args.config)
    block = cfg.improvement_block(config, args.system)
    if block is None:
        raise ConfigError(
            f"systems.{args.system}.improvement: not in this config; `pdtorch improve` needs it"
        )
    name, method = cfg.improvement_method(config, args.system)
    model = cfg.model_name(config, args.system)
    base = VFunction.load(
        args.vfunction,
        config_hash=cfg.viteration_hash(config, args.system),
        system=model,
        code=cfg.viteration_code(config, args.system),
    )
    transitions = Transitions.load(
        args.transitions,
        config_hash=cfg.sampling_hash(config, args.system),
        system=model,
        code=cfg.sampling_code(config, args.system),
    )
    vconf = cfg.system_config(config, args.system)["viteration"]
    epsilon = float(block["epsilon"] if block["epsilon"] is not None else vconf["epsilon"])
    result = improve(
        base,
        transitions,
        method,
        rounds=int(block["rounds"]),
        tolerance=float(block["tolerance"]),
        epsilon=epsilon,
        max_iterations=int(vconf["max_iterations"]),
        algorithm=str(vconf["algorithm"]),
        evaluation_sweeps=int(vconf["evaluation_sweeps"]),
        layout=str(vconf["layout"]),
        chunk_size=int(block["chunk_size"]),
        objective=str(block["objective"]),
        progress=args.progress,
    )
    improved = improved_vfunction(
        base,
        result,
        method=name,
        params=method.params(),
        tolerance=float(block["tolerance"]),
        epsilon=epsilon,
        config_hash=cfg.improvement_hash(config, args.system),
        code=cfg.improvement_code(config, args.system),
    )
    improved.save(args.out)
    if args.summary:
        summary = {**improved.info["improvement"], **result.timings()}
        summary.pop("residuals")
        summary.update(system=args.system, num_cores=base.partition.num_cores)
        atomic_write_text(args.summary, json.dumps(summary, indent=2))


def register_cli(sub, stage) -> None:
    """Add ``pdtorch improve`` to the command line."""
    p = stage(
        "improve",
        cmd_improve,
        "continuous-action improvement of the critic: rounds of per-core action augmentation",
    )
    p.add_argument("--system", required=True)
    p.add_argument("--vfunction", required=True, help="V-function artifact from `pdtorch viterate`")
    p.add_argument("--transitions", required=True, help="transition artifact from `pdtorch sample`")
    p.add_argument("--out", required=True, help="improved V-function artifact (.pt) to write")
    p.add_argument("--summary", help="optional JSON summary (rounds, changes, times)")
