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

from .progress import bar as tqdm
from .sampling import Transitions


@dataclasses.dataclass
class VIResult:
    """Outcome of V-iteration: the values at the cores and how they were reached."""

    values: torch.Tensor
    residuals: list[float]
    iterations: int
    converged: bool
    wall_time: float


def transition_matrix(transitions: Transitions, dtype: torch.dtype | None = None) -> torch.Tensor:
    """The CSR matrix ``P`` (rows: state-action pairs, columns: cores), terminal rows zero.

    ``dtype`` of the weights defaults to that of ``transitions.next_w``; float32 reads a
    third fewer bytes per sweep but then the values must be float32 too (torch's sparse
    mat-vec does not mix dtypes), which limits the reachable epsilon.
    """
    n, m, k = transitions.next_idx.shape
    rows = n * m
    if rows * k >= 2**31:
        raise ValueError(f"{rows} x {k} memberships exceed the int32 index range of the kernel")
    weights = transitions.next_w.to(dtype or transitions.next_w.dtype)
    if transitions.terminal.any():  # no future value after an absorbing state
        weights = weights * (~transitions.terminal).unsqueeze(-1).to(weights)
    crow = torch.arange(0, rows * k + 1, k, dtype=torch.int32)
    cols = transitions.next_idx.reshape(-1)
    if cols.dtype != torch.int32:
        cols = cols.to(torch.int32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        return torch.sparse_csr_tensor(
            crow, cols, weights.reshape(-1), size=(rows, n), check_invariants=False
        )


def bellman_sweep(
    matrix: torch.Tensor,
    reward: torch.Tensor,
    values: torch.Tensor,
    gamma: float,
    *,
    out: torch.Tensor | None = None,
    q_buffer: torch.Tensor | None = None,
    greedy: bool = True,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """One synchronous Bellman backup: (new values ``(N,)``, greedy action index ``(N,)``).

    ``q = r + gamma P V`` in one fused sparse ``addmv``, then the max over actions.
    ``out`` ``(N,)`` and ``q_buffer`` ``(N*M,)`` are reused when given (large fresh
    allocations are slow on this kind of machine: DESIGN.md §7); ``out`` must not alias
    ``values``. With ``greedy=False`` the argmax is skipped (None): a max that also
    returns indices costs ~20x more than ``amax`` over 9 actions, measured.
    """
    n, m = reward.shape
    if q_buffer is None:
        q_buffer = torch.empty(n * m, dtype=values.dtype)
    q = torch.addmv(reward.reshape(-1), matrix, values, alpha=gamma, out=q_buffer).view(n, m)
    if greedy:
        best, index = q.max(dim=1)
        if out is not None:
            best = out.copy_(best)
        return best, index
    if out is None:
        return torch.amax(q, dim=1), None
    return torch.amax(q, dim=1, out=out), None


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
    matrix = transition_matrix(transitions, dtype=reward.dtype)
    values = values.to(reward.dtype)
    # two value buffers used in turn, one q buffer: no large allocation inside the loop
    spare = torch.empty_like(values)
    q_buffer = torch.empty(reward.numel(), dtype=reward.dtype)
    diff = torch.empty_like(values)
    residuals: list[float] = []
    bar = tqdm(total=max_iterations, desc="V-iteration", disable=not progress, unit="sweep")
    converged = False
    for it in range(1, max_iterations + 1):
        new_values, _ = bellman_sweep(
            matrix, reward, values, gamma, out=spare, q_buffer=q_buffer, greedy=False
        )
        residual = float(torch.sub(new_values, values, out=diff).abs_().max())
        if not math.isfinite(residual):
            raise FloatingPointError(f"V-iteration: non-finite value at iteration {it}")
        residuals.append(residual)
        values, spare = new_values, values
        bar.update(1)
        if it % 10 == 0:
            bar.set_postfix(residual=f"{residual:.3g}")
        if residual <= epsilon:
            converged = True
            break
    bar.close()
    return VIResult(values, residuals, len(residuals), converged, time.perf_counter() - start)
