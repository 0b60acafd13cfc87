"""``chebyshev_separable``: ours, coordinate-wise 1-D Chebyshev fits of G, a few sweeps.

Starting from the discrete argmax over U (``start: discrete``, #U evaluations, so it is
never worse in G than ``discrete``) or from the centre of the action box (``start: center``),
each sweep visits the action dimensions in order: G is sampled at the ``d + 1``
Lobatto points of that dimension with the other coordinates held at the current
action, the 1-D interpolant is maximised without model calls, and the coordinate
moves to its maximiser. With ``safeguard`` (default) G is evaluated once at the final
action, which is kept only if it beats the best of all sampled points. Evaluations per
decision: ``sweeps * m * (d + 1)``, plus #U from the discrete start, plus 1 with the safeguard.
"""

from __future__ import annotations

import dataclasses

import torch

from . import chebyshev_poly as cp
from .base import Derivation, Method, best_of


@dataclasses.dataclass(frozen=True)
class ChebyshevSeparable(Method):
    """Coordinate ascent with 1-D Chebyshev interpolants (``degree``, ``sweeps``, ``safeguard``)."""

    name = "chebyshev_separable"
    degree: int = 8
    sweeps: int = 2
    safeguard: bool = True
    newton_steps: int = 25
    start: str = "discrete"

    def __post_init__(self):
        if self.start not in ("discrete", "center"):
            raise ValueError(f"start must be 'discrete' or 'center', got {self.start!r}")
        if isinstance(self.degree, bool) or not isinstance(self.degree, int) or self.degree < 1:
            raise ValueError(f"degree must be an int >= 1, got {self.degree!r}")
        if self.sweeps < 1:
            raise ValueError(f"sweeps must be at least 1, got {self.sweeps}")
        if not isinstance(self.safeguard, bool):
            raise ValueError(f"safeguard must be true or false, got {self.safeguard!r}")
        if self.newton_steps < 0:
            raise ValueError(f"newton_steps must be >= 0, got {self.newton_steps}")

    def derive(self, objective, x):
        dtype = x.dtype
        b, m = x.shape[0], objective.action_dim
        low, high = objective.low.to(dtype), objective.high.to(dtype)
        nodes = cp.lobatto_nodes(self.degree, dtype)  # (d + 1,)
        evaluations = self.sweeps * m * nodes.numel()
        if self.start == "discrete":
            # measured: from the box centre, two sweeps left the double pendulum off upright
            u, best_g = best_of(objective, x, objective.actions.to(dtype))
            evaluations += objective.actions.shape[0]
        else:
            u = (0.5 * (low + high)).expand(b, m).clone()
            best_g = torch.full((b,), -torch.inf, dtype=dtype)
        best_u = u.clone()
        rows = torch.arange(b)
        for _ in range(self.sweeps):  # loop over sweeps
            for i in range(m):  # ... and action dimensions
                cand = u.unsqueeze(1).repeat(1, nodes.numel(), 1)  # (B, d + 1, m)
                cand[:, :, i] = cp.from_unit(nodes, low[i], high[i])
                g = objective(x, cand)
                g_max, arg = g.max(dim=1)
                improved = g_max > best_g
                best_g = torch.where(improved, g_max, best_g)
                best_u = torch.where(improved[:, None], cand[rows, arg], best_u)
                ubar, _ = cp.maximise(
                    cp.coefficients(g.detach()),
                    steps=self.newton_steps,
                    extra_starts=nodes[arg].view(b, 1, 1),
                    compiled=getattr(objective, "compiled", False),
                )
                u = u.clone()
                u[:, i] = cp.from_unit(ubar[:, 0], low[i], high[i])
        if self.safeguard:
            g_final = objective(x, u.unsqueeze(1)).squeeze(1)
            u = torch.where((g_final > best_g)[:, None], u, best_u)
            evaluations += 1
        return Derivation(u.detach(), evaluations)

    def evaluations_per_decision(self, action_dim, discrete_actions):
        start = discrete_actions if self.start == "discrete" else 0
        return self.sweeps * action_dim * (self.degree + 1) + start + int(self.safeguard)
