"""From a system, a fuzzy partition and a discrete action set to a V-function.

The library form of the ``sample`` and ``viterate`` stages without their artifacts:
:func:`solve` samples the transitions on the cores for every action of U and runs fuzzy
V-iteration on them; :func:`solve_sampled` does the second half on transitions already
sampled (e.g. loaded from a transition artifact).
"""

from __future__ import annotations

import torch

from .fuzzy import FuzzyPartition
from .sampling import Transitions, action_grid, sample_transitions
from .systems.base import System
from .vfunction import VFunction
from .viteration import fuzzy_v_iteration


def solve(
    system: System,
    partition: FuzzyPartition,
    actions: torch.Tensor | None = None,
    *,
    epsilon: float,
    max_iterations: int = 10_000,
    progress: bool = False,
) -> VFunction:
    """The fuzzy V-function of ``system`` on ``partition`` for the discrete set ``actions``
    ``(M, m)`` (default: the system's own set U): sample, then V-iterate (discount
    ``system.gamma``) to ``||dV||_inf <= epsilon``.

    Stopping at ``max_iterations`` first is not an error: the result says
    ``converged=False``.
    """
    if actions is None:
        actions = action_grid(system.discrete_actions())
    transitions = sample_transitions(system, partition, actions, progress=progress)
    return solve_sampled(
        system,
        partition,
        transitions,
        epsilon=epsilon,
        max_iterations=max_iterations,
        progress=progress,
    )


def solve_sampled(
    system: System,
    partition: FuzzyPartition,
    transitions: Transitions,
    *,
    epsilon: float,
    max_iterations: int = 10_000,
    progress: bool = False,
) -> VFunction:
    """V-iterate ``transitions`` (sampled from ``system`` on ``partition``) to a V-function."""
    if transitions.num_states != partition.num_cores:
        raise ValueError(
            f"the transitions have {transitions.num_states} states but the partition has "
            f"{partition.num_cores} cores"
        )
    result = fuzzy_v_iteration(
        transitions, system.gamma, epsilon, max_iterations=max_iterations, progress=progress
    )
    return VFunction.from_iteration(system, partition, transitions.actions, result, epsilon)
