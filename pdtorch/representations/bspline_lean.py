"""Lean B-spline transitions: the 3^n memberships formed inside the sweep.

The dense layout stores 3^n (index, weight) pairs per (state, action): 972 bytes for n = 4,
about 3 GB on the double pendulum's 345,744 x 9 pairs. The lean layout stores what they
are made of, as the lean multilinear layout does (:class:`pdtorch.sampling.Transitions`):

- ``base``: the lower corner of the next state's 3 x ... x 3 block of cores, as a C-order
  index into the *padded* grid (each dimension with the B-spline's ghost cores on both
  sides, :func:`~pdtorch.representations.bspline._extended`), so the block never wraps or
  mirrors: its corners are ``base + offset``;
- ``weights``: ``(n, 3, N, M)``, the three 1-D B-spline weights per dimension, exactly
  those of :meth:`BSplinePartition._dim_weights`;
- rewards and terminal flags as usual: ``4 + 24 n + 9`` bytes per pair (109 for n = 4).

A sweep builds V on the padded grid (ghost cores carry the values they fold onto), gathers
the 3^n block values per row, and contracts one dimension at a time with its 3 weights.
That is the same sum as the dense row's ``sum_k (prod_d w_d) V_k`` in another order
(nested per-dimension sums instead of 3^n products), so the two layouts agree to
floating-point reassociation, ~1e-15 relative, not bit for bit.
"""

from __future__ import annotations

import dataclasses
import math

import torch

from ..sampling import _check_inputs, _TransitionShape, one_thread
from ..systems.base import DTYPE, System
from ..viteration import LeanOperator
from .bspline import _PAD, BSplinePartition


@dataclasses.dataclass
class LeanBSplineTransitions(_TransitionShape):
    """Per core i and action j: the padded-grid block corner and the 1-D B-spline weights."""

    base: torch.Tensor  # (N, M) int32
    weights: torch.Tensor  # (n, 3, N, M)
    reward: torch.Tensor  # (N, M)
    terminal: torch.Tensor  # (N, M) bool
    actions: torch.Tensor
    folds: list[torch.Tensor]  # per dimension: padded index -> core index

    def nbytes(self) -> int:
        tensors = (self.base, self.weights, self.reward, self.terminal)
        return sum(t.element_size() * t.numel() for t in tensors)

    def operator(self) -> LeanBSplineOperator:
        """The Bellman operator on this layout (what :func:`pdtorch.viteration.make_operator`
        returns for it)."""
        return LeanBSplineOperator(self)


def _padded_folds(partition: BSplinePartition) -> list[torch.Tensor]:
    return [fold for _, _, fold in partition._tables]


def _block_corners(partition: BSplinePartition, x: torch.Tensor):
    """Padded-grid lower block corner ``(B,)`` and weights ``(n, 3, B)`` of states ``x``."""
    folds = _padded_folds(partition)
    sizes = [f.numel() for f in folds]
    strides = [math.prod(sizes[d + 1 :]) for d in range(partition.ndim)]
    base = torch.zeros(x.shape[0], dtype=torch.long)
    weights = []
    for d in range(partition.ndim):
        lower, w = partition._block(x[:, d], d)
        base += (lower - 1) * strides[d]  # lower: the padded index of the nearest core
        weights.append(w)
    return base, torch.stack(weights)


def sample_lean_bspline_transitions(
    system: System,
    partition: BSplinePartition,
    actions: torch.Tensor,
    *,
    chunk_size: int = 4096,
) -> LeanBSplineTransitions:
    """Like :func:`pdtorch.sampling.sample_dense_transitions`, in the lean layout; the same
    next states (fixed chunks, one thread: bitwise reproducible). ``actions``: the set U
    ``(M, m)`` shared by every core, or ``(N, M, m)``, per core (an improved critic's)."""
    per_core = actions.ndim == 3
    _check_inputs(system, partition, actions[0] if per_core else actions, chunk_size)
    if math.prod(f.numel() for f in _padded_folds(partition)) >= 2**31:
        raise ValueError(f"grid {partition.shape} exceeds the int32 padded index range")
    states = partition.core_states()
    n_states, n_actions, n = states.shape[0], actions.shape[-2], partition.ndim
    if per_core and actions.shape[0] != n_states:
        raise ValueError(f"per-core actions for {actions.shape[0]} cores, not {n_states}")
    base = torch.empty(n_states, n_actions, dtype=torch.int32)
    weights = torch.empty(n, 3, n_states, n_actions, dtype=DTYPE)
    reward = torch.empty(n_states, n_actions, dtype=DTYPE)
    terminal = torch.empty(n_states, n_actions, dtype=torch.bool)
    with one_thread():
        for s in range(0, n_states, chunk_size):
            e = min(s + chunk_size, n_states)
            x = states[s:e].repeat_interleave(n_actions, dim=0)
            u = (
                actions[s:e].reshape(-1, actions.shape[-1])
                if per_core
                else actions.repeat(e - s, 1)
            )
            x_next, r, done = system.transition(x, u)
            b, w = _block_corners(partition, x_next)
            base[s:e] = b.view(e - s, n_actions).to(torch.int32)
            weights[:, :, s:e] = w.view(n, 3, e - s, n_actions)
            reward[s:e] = r.view(e - s, n_actions)
            terminal[s:e] = done.view(e - s, n_actions)
    return LeanBSplineTransitions(
        base, weights, reward, terminal, actions, _padded_folds(partition)
    )


def append_lean_columns(
    transitions: LeanBSplineTransitions, extra: LeanBSplineTransitions
) -> LeanBSplineTransitions:
    """The transitions with ``extra``'s columns (per-core actions) appended."""
    tr = transitions
    return LeanBSplineTransitions(
        torch.cat([tr.base, extra.base], 1),
        torch.cat([tr.weights, extra.weights], 3),
        torch.cat([tr.reward, extra.reward], 1),
        torch.cat([tr.terminal, extra.terminal], 1),
        tr.actions,
        tr.folds,
    )


class LeanBSplineOperator(LeanOperator):
    """The Bellman operator on lean B-spline transitions: :class:`pdtorch.viteration.LeanOperator`
    (its ``backup`` and ``policy``) with 3^n memberships formed from per-dimension weights."""

    def __init__(self, transitions: LeanBSplineTransitions, *, chunk_rows: int = 1 << 14):
        tr = self.tr = transitions
        self.num_states, self.num_actions = tr.reward.shape
        self.ndim = len(tr.folds)
        sizes = [f.numel() for f in tr.folds]
        strides = torch.tensor([math.prod(sizes[d + 1 :]) for d in range(self.ndim)])
        k = torch.arange(3**self.ndim)
        digits = torch.stack([(k // 3**p) % 3 for p in range(self.ndim - 1, -1, -1)], 1)
        # (3^n,), C order (the last dim fastest); int32 like the bases: half the index bytes
        self.offsets = (digits * strides).sum(1).to(torch.int32)
        self.chunk_states = max(1, chunk_rows // self.num_actions)

    def extend(self, values: torch.Tensor) -> torch.Tensor:
        """V on the padded grid, flat: every ghost core carries the value it folds onto."""
        v = values.view([f.numel() - 2 * _PAD for f in self.tr.folds])
        for d, fold in enumerate(self.tr.folds):
            v = v.index_select(d, fold)
        return v.reshape(-1)

    def _future(self, v_pad, base, weights):
        b = base.numel()
        idx = base.unsqueeze(0) + self.offsets.unsqueeze(1)  # (3^n, B) int32
        vals = v_pad.index_select(0, idx.view(-1)).view(-1, b)
        for d in range(self.ndim - 1, -1, -1):  # the last dimension is the fastest digit
            vals, w = vals.view(-1, 3, b), weights[d]
            # w0 v0 + w1 v1 + w2 v2 by two fused addcmuls: ~2x faster than (v * w).sum(1)
            vals = torch.addcmul(
                torch.addcmul(vals[:, 0] * w[0], vals[:, 1], w[1]), vals[:, 2], w[2]
            )
        return vals.view(b)

    @property
    def memberships(self) -> torch.Tensor:
        """The 1-D weights ``(n, 3, N, m)`` that ``_future`` forms the 3^n memberships from."""
        return self.tr.weights
