"""Synchronous, tensorised fuzzy V-iteration.

``V_{l+1}[i] = max_j ( r_ij + gamma * (1 - terminal_ij) * sum_k phi_k(x'_ij) V_l[k] )``
until ``||V_{l+1} - V_l||_inf <= epsilon``; then ``||V - V*||_inf <= gamma eps / (1 - gamma)``.

One sweep is a sparse matrix-vector product: the transition memberships form a CSR
matrix ``P`` of shape ``(N*M, N)`` with 2^n entries per row (chosen by measurement: see
``benchmarks/viteration_kernels.py``), followed by a max over the M actions.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import torch
from tqdm.auto import tqdm

from .sampling import Transitions


@dataclasses.dataclass
class VIResult:
    """Outcome of V-iteration: the values at the cores and how they were reached."""

    values: torch.Tensor
    residuals: list[float]
    iterations: int
    converged: bool
    wall_time: float


def transition_matrix(transitions: Transitions) -> torch.Tensor:
    """The CSR matrix ``P`` (rows: state-action pairs, columns: cores), terminal rows zero."""
    n, m, k = transitions.next_idx.shape
    rows = n * m
    if rows * k >= 2**31:
        raise ValueError(f"{rows} x {k} memberships exceed the int32 index range of the kernel")
    weights = transitions.next_w * (~transitions.terminal).unsqueeze(-1).to(transitions.next_w)
    crow = torch.arange(0, rows * k + 1, k, dtype=torch.int32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        return torch.sparse_csr_tensor(
            crow,
            transitions.next_idx.reshape(-1),
            weights.reshape(-1),
            size=(rows, n),
            check_invariants=False,
        )


def bellman_sweep(
    matrix: torch.Tensor, reward: torch.Tensor, values: torch.Tensor, gamma: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """One synchronous Bellman backup: (new values ``(N,)``, greedy action index ``(N,)``)."""
    q = torch.addcmul(reward, torch.mv(matrix, values).view_as(reward), reward.new_tensor(gamma))
    return q.max(dim=1)


def check_parameters(gamma: float, epsilon: float, max_iterations: int) -> None:
    if not (0.0 < gamma < 1.0):
        raise ValueError(f"gamma must lie in (0, 1) for V-iteration to contract, got {gamma}")
    if not (epsilon > 0.0 and math.isfinite(epsilon)):
        raise ValueError(f"epsilon must be a positive finite number, got {epsilon}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")


def fuzzy_v_iteration(
    transitions: Transitions,
    gamma: float,
    epsilon: float,
    *,
    max_iterations: int = 10_000,
    initial: torch.Tensor | None = None,
    progress: bool = False,
) -> VIResult:
    """Iterate the fuzzy Bellman operator to ``||dV||_inf <= epsilon`` (or ``max_iterations``)."""
    check_parameters(gamma, epsilon, max_iterations)
    reward = transitions.reward
    if not torch.isfinite(reward).all():
        raise FloatingPointError("V-iteration: the sampled rewards contain non-finite values")
    n = transitions.num_states
    values = torch.zeros(n, dtype=reward.dtype) if initial is None else initial.clone()
    if values.shape != (n,):
        raise ValueError(f"initial values must have shape ({n},), got {tuple(values.shape)}")
    start = time.perf_counter()
    matrix = transition_matrix(transitions)
    residuals: list[float] = []
    bar = tqdm(total=max_iterations, desc="V-iteration", disable=not progress, unit="sweep")
    converged = False
    for it in range(1, max_iterations + 1):
        new_values, _ = bellman_sweep(matrix, reward, values, gamma)
        residual = float((new_values - values).abs().max())
        if not math.isfinite(residual):
            raise FloatingPointError(f"V-iteration: non-finite value at iteration {it}")
        residuals.append(residual)
        values = new_values
        bar.update(1)
        if it % 10 == 0:
            bar.set_postfix(residual=f"{residual:.3g}")
        if residual <= epsilon:
            converged = True
            break
    bar.close()
    return VIResult(values, residuals, len(residuals), converged, time.perf_counter() - start)
