"""``chebyshev``: §3.3 + ours, a tensor-product Chebyshev interpolant of G over the action box.

Per state: sample G on the ``(d_1 + 1) x ... x (d_m + 1)`` Chebyshev-Lobatto points of
the action box (bounds included), get the coefficients by the discrete Chebyshev
transform (exact interpolation at the nodes), maximise the polynomial without model
calls (dense evaluation for starts, projected Newton refinement), then
evaluate G once at the refined action and keep it only if it beats the best sampled
node. Evaluations per decision: ``prod(d_i + 1) + 1``: the paper's variant.

With ``refine_steps > 0`` the chosen action is then refined on the true objective G
itself (model and V_hat), by adaptive projected gradient ascent with torch.autograd (as
in ``gradient``): the polynomial finds the basin, G fixes the argmax. The result is the
best evaluated action, so the safeguard still holds; each step costs 2 evaluations.
"""

from __future__ import annotations

import dataclasses

import torch

from . import chebyshev_poly as cp
from .base import Derivation, Method
from .gradient import ascend

# states per chunk of the polynomial work, so the dense start grid stays a few MB
_STATE_CHUNK = 256


def check_degree(degree) -> int | tuple[int, ...]:
    """Validate an int or per-dimension list of degrees (>= 1); lists become tuples."""
    if isinstance(degree, bool):
        raise ValueError(f"degree must be an int >= 1 or a list of them, got {degree!r}")
    if isinstance(degree, int):
        if degree < 1:
            raise ValueError(f"degree must be at least 1, got {degree}")
        return degree
    if isinstance(degree, list | tuple) and degree:
        if all(isinstance(d, int) and not isinstance(d, bool) and d >= 1 for d in degree):
            return tuple(degree)
    raise ValueError(f"degree must be an int >= 1 or a non-empty list of them, got {degree!r}")


def degrees_for(degree: int | tuple[int, ...], m: int) -> list[int]:
    """Per-dimension degrees for an ``m``-dimensional action space."""
    if isinstance(degree, int):
        return [degree] * m
    if len(degree) != m:
        raise ValueError(
            f"degree {list(degree)} has {len(degree)} entries but the action space has "
            f"{m} dimensions"
        )
    return list(degree)


@dataclasses.dataclass(frozen=True)
class Chebyshev(Method):
    """Chebyshev interpolation of G on Lobatto points, polynomial maximisation, safeguard.

    Parameters: ``degree`` (int or one per action dimension), ``grid`` (points per
    dimension of the dense polynomial evaluation that picks starts; 0 = 201/41/15 for
    m = 1/2/3, :func:`~pdtorch.derivation.chebyshev_poly.default_grid`), ``starts``
    (local maxima of that grid refined), ``newton_steps`` (projected Newton iterations
    per start), ``autograd`` (derivatives of the polynomial by torch.autograd instead of
    the recurrence: same result, slower). Only the ``prod(d_i + 1)`` node samples and the
    one safeguard evaluation call the model.
    """

    name = "chebyshev"
    degree: int | tuple[int, ...] = 8
    grid: int = 0
    starts: int = 4
    newton_steps: int = 25
    autograd: bool = False
    refine_steps: int = 0
    refine_radius: float = 0.05
    refine_expand: float = 1.5

    def __post_init__(self):
        object.__setattr__(self, "degree", check_degree(self.degree))
        if self.grid != 0 and self.grid < 2:
            raise ValueError(f"grid must be 0 (auto) or at least 2 points, got {self.grid}")
        if self.starts < 1:
            raise ValueError(f"starts must be at least 1, got {self.starts}")
        if self.newton_steps < 0:
            raise ValueError(f"newton_steps must be >= 0, got {self.newton_steps}")
        if isinstance(self.refine_steps, bool) or not isinstance(self.refine_steps, int):
            raise ValueError(f"refine_steps must be an int >= 0, got {self.refine_steps!r}")
        if self.refine_steps < 0:
            raise ValueError(f"refine_steps must be >= 0, got {self.refine_steps}")
        if not self.refine_radius > 0:
            raise ValueError(f"refine_radius must be > 0, got {self.refine_radius}")
        if not self.refine_expand >= 1:
            raise ValueError(f"refine_expand must be >= 1, got {self.refine_expand}")

    def check_action_dim(self, m: int) -> None:
        """Raise ``ValueError`` if ``degree`` does not fit an ``m``-dimensional action space."""
        degrees_for(self.degree, m)

    def derive(self, objective, x):
        dtype = x.dtype
        b, m = x.shape[0], objective.action_dim
        low, high = objective.low.to(dtype), objective.high.to(dtype)
        degrees = degrees_for(self.degree, m)
        nodes = cp.node_grid(degrees, dtype)  # (K, m) in ubar
        g_nodes = objective(x, cp.from_unit(nodes, low, high).expand(b, *nodes.shape))  # (B, K)
        best_node_g, best_node = g_nodes.max(dim=1)
        values = g_nodes.view(b, *[d + 1 for d in degrees])
        ubar = torch.empty(b, m, dtype=dtype)
        for s in range(0, b, _STATE_CHUNK):  # bounds memory; each chunk is batched
            sl = slice(s, s + _STATE_CHUNK)
            coeffs = cp.coefficients(values[sl])
            ubar[sl], _ = cp.maximise(
                coeffs,
                grid=self.grid,
                starts=self.starts,
                steps=self.newton_steps,
                extra_starts=nodes[best_node[sl]].unsqueeze(1),
                autograd=self.autograd,
                compiled=getattr(objective, "compiled", False),
            )
        refined = cp.from_unit(ubar, low, high)
        g_refined = objective(x, refined.unsqueeze(1)).squeeze(1)  # the "+1" evaluation
        node_u = cp.from_unit(nodes[best_node], low, high)
        keep = g_refined > best_node_g
        actions = torch.where(keep[:, None], refined, node_u).detach()
        evaluations = nodes.shape[0] + 1
        if self.refine_steps:
            best_g = torch.where(keep, g_refined, best_node_g).detach()
            actions, _ = ascend(
                objective,
                x,
                actions,
                best_g,
                self.refine_steps,
                self.refine_radius,
                self.refine_expand,
            )
            evaluations += 2 * self.refine_steps
        return Derivation(actions.detach(), evaluations)

    def evaluations_per_decision(self, action_dim, discrete_actions):
        nodes = 1
        for d in degrees_for(self.degree, action_dim):
            nodes *= d + 1
        return nodes + 1 + 2 * self.refine_steps
