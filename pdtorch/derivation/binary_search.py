"""``binary_search``: related work (Pazis and Lagoudakis, 2009), per-dimension interval halving.

Every action dimension starts with its whole interval and the current action at the
box centre. Each of ``levels`` levels visits the dimensions in order: G is evaluated at
the two quarter points of that dimension's interval, the other coordinates held at the
current action, and the interval halves towards the better quarter point, whose value
becomes the coordinate (it is the centre of the new interval). Evaluations per decision:
``2 * levels * m``; the returned action is the last winner, so its G has been evaluated.
The final resolution is ``(high - low) / 2^(levels + 1)`` per dimension; an optimum on a
bound is approached to within that, never reached exactly.
"""

from __future__ import annotations

import dataclasses

import torch

from .base import Derivation, Method


@dataclasses.dataclass(frozen=True)
class BinarySearch(Method):
    """Interval halving per dimension, ``levels`` levels."""

    name = "binary_search"
    levels: int = 10

    def __post_init__(self):
        if self.levels < 1:
            raise ValueError(f"levels must be at least 1, got {self.levels}")

    def derive(self, objective, x):
        dtype = x.dtype
        b, m = x.shape[0], objective.action_dim
        lo = objective.low.to(dtype).expand(b, m).clone()
        hi = objective.high.to(dtype).expand(b, m).clone()
        u = 0.5 * (lo + hi)
        for _ in range(self.levels):  # loop over levels
            for i in range(m):  # ... and dimensions
                width = hi[:, i] - lo[:, i]
                q1, q3 = lo[:, i] + 0.25 * width, lo[:, i] + 0.75 * width
                cand = u.unsqueeze(1).repeat(1, 2, 1)  # (B, 2, m)
                cand[:, 0, i], cand[:, 1, i] = q1, q3
                g = objective(x, cand)
                left = g[:, 0] > g[:, 1]  # ties go right, deterministically
                mid = 0.5 * (lo[:, i] + hi[:, i])
                hi[:, i] = torch.where(left, mid, hi[:, i])
                lo[:, i] = torch.where(left, lo[:, i], mid)
                u = u.clone()
                u[:, i] = torch.where(left, q1, q3)
        return Derivation(u, 2 * self.levels * m)

    def evaluations_per_decision(self, action_dim, discrete_actions):
        return 2 * self.levels * action_dim
