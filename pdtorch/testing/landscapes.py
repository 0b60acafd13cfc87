"""Synthetic objectives for tests and benchmarks of the derivation methods.

Each is an :class:`~pdtorch.derivation.base.ActionObjective` with no model and no
V-function behind it. A :class:`BoxObjective` is any ``G(x, u) = f(x, u)`` over an
action box. A :class:`Landscape` is a smooth, non-separable ``G`` where each state ``x``
``(B, 2m)`` encodes its own landscape (a centre and phases), so a batch of states is a
batch of different problems. :func:`true_maximum` finds the maximum of any objective by
a fine grid followed by zooming grids around the best point.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch

from ..derivation.base import ActionObjective
from ..sampling import action_grid
from ..systems.base import DTYPE

# action boxes of different widths per dimension, so methods must handle the scaling
_LOW = (-3.0, -1.0, -2.0)
_HIGH = (3.0, 1.0, 2.0)


class BoxObjective:
    """``G(x, u) = f(x, u)`` over the action box ``[low, high]``, no model behind it.

    ``f`` maps states ``(B, n)`` and candidates ``(B, K, m)`` to ``(B, K)``. Its discrete
    set U (``actions``) is the tensor grid of {low, centre, high} per dimension.
    """

    def __init__(
        self,
        f: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        low: Sequence[float],
        high: Sequence[float],
    ):
        self.f = f
        self.low = torch.tensor(list(low), dtype=DTYPE)
        self.high = torch.tensor(list(high), dtype=DTYPE)
        if self.low.shape != self.high.shape or not (self.low < self.high).all():
            raise ValueError(f"need low < high of equal length, got {list(low)}, {list(high)}")
        self.actions = action_grid(
            [[lo, 0.5 * (lo + hi), hi] for lo, hi in zip(low, high, strict=True)]
        )

    @property
    def action_dim(self) -> int:
        return self.low.numel()

    def __call__(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.f(x, u)


class Landscape(BoxObjective):
    """``G(x, u) = -(v - c)^T A (v - c) + beta * sum_i sin(omega v_i + phi_i)``, v = normalised u.

    ``x[:, :m]`` is the centre ``c`` (normalised units; outside [-1, 1] puts the maximiser
    on a bound), ``x[:, m:]`` the phases. ``A`` has unit diagonal and ``coupling``
    off-diagonal (not separable for coupling != 0). Smooth, with ``beta`` sized so that
    the maximiser moves but stays unique for most states.
    """

    def __init__(self, m: int, *, beta: float = 0.3, omega: float = 3.0, coupling: float = 0.3):
        if not 1 <= m <= 3:
            raise ValueError(f"synthetic landscapes exist for 1 to 3 action dimensions, got {m}")
        super().__init__(self._value, _LOW[:m], _HIGH[:m])
        self.m = m
        self.beta, self.omega = beta, omega
        a = torch.full((m, m), coupling, dtype=DTYPE)
        a.fill_diagonal_(1.0)
        self.a = a

    def _value(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        m = self.m
        v = 2.0 * (u - self.low) / (self.high - self.low) - 1.0  # (B, K, m)
        d = v - x[:, None, :m]
        quad = torch.einsum("bki,ij,bkj->bk", d, self.a, d)
        wave = torch.sin(self.omega * v + x[:, None, m : 2 * m]).sum(-1)
        return -quad + self.beta * wave

    def states(self, count: int, kind: str, seed: int = 0) -> torch.Tensor:
        """``count`` landscapes: ``interior`` (centres in [-0.6, 0.6]^m), ``boundary``
        (every centre coordinate beyond a bound: the maximiser is in a corner) or
        ``mixed`` (each coordinate independently either)."""
        gen = torch.Generator().manual_seed(seed)
        m = self.m
        inner = (torch.rand(count, m, generator=gen, dtype=DTYPE) * 2 - 1) * 0.6
        sign = torch.where(torch.rand(count, m, generator=gen, dtype=DTYPE) < 0.5, -1.0, 1.0)
        outer = sign * (1.3 + 0.7 * torch.rand(count, m, generator=gen, dtype=DTYPE))
        if kind == "interior":
            centre = inner
        elif kind == "boundary":
            centre = outer
        elif kind == "mixed":
            centre = torch.where(
                torch.rand(count, m, generator=gen, dtype=DTYPE) < 0.5, inner, outer
            )
        else:
            raise ValueError(f"unknown landscape kind {kind!r}; valid: interior, boundary, mixed")
        phase = torch.rand(count, m, generator=gen, dtype=DTYPE) * 2 * math.pi
        return torch.cat([centre, phase], dim=1)


def _grid(low: torch.Tensor, high: torch.Tensor, points: int) -> torch.Tensor:
    """Per-state tensor grids ``(B, points^m, m)`` over boxes ``low``/``high`` ``(B, m)``."""
    m = low.shape[1]
    t = torch.linspace(0.0, 1.0, points, dtype=low.dtype)
    mesh = torch.stack([g.reshape(-1) for g in torch.meshgrid(*[t] * m, indexing="ij")], dim=1)
    return low[:, None, :] + mesh[None] * (high - low)[:, None, :]


def true_maximum(
    objective: ActionObjective,
    x: torch.Tensor,
    *,
    points: int | None = None,
    zooms: int = 4,
    chunk: int = 1 << 20,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Maximiser ``(B, m)`` and maximum ``(B,)`` of G by a fine grid plus zooming grids.

    The first grid has ``points`` per dimension (default 4001 / 301 / 61 for m = 1 / 2 / 3);
    each zoom lays a ``min(points, 21)``-point grid over +-2 cells around the best point,
    so the final resolution is far below any method's. Chunked over states.
    """
    m = objective.action_dim
    points = points or {1: 4001, 2: 301, 3: 61}.get(m, 11)
    dtype = x.dtype
    low, high = objective.low.to(dtype), objective.high.to(dtype)
    per_state = max(1, chunk // points**m)
    best_u, best_g = [], []
    with torch.no_grad():
        for s in range(0, x.shape[0], per_state):  # bounds memory; each chunk is batched
            xs = x[s : s + per_state]
            b = xs.shape[0]
            lo, hi = low.expand(b, m), high.expand(b, m)
            cell = (hi - lo) / (points - 1)
            n = points
            u, g = None, None
            for level in range(zooms + 1):  # loop over zoom levels
                cand = _grid(lo, hi, n)
                gc = objective(xs, cand)
                gmax, arg = gc.max(dim=1)
                cu = cand[torch.arange(b), arg]
                if g is None:
                    u, g = cu, gmax
                else:
                    better = gmax > g
                    u, g = torch.where(better[:, None], cu, u), torch.where(better, gmax, g)
                if level < zooms:
                    lo = torch.maximum(u - 2 * cell, low)
                    hi = torch.minimum(u + 2 * cell, high)
                    n = min(points, 21)
                    cell = (hi - lo) / (n - 1)
            best_u.append(u)
            best_g.append(g)
    return torch.cat(best_u), torch.cat(best_g)
