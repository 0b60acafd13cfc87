"""``local_grid``: the discrete argmax, refined on a small grid of actions around it."""

from __future__ import annotations

import dataclasses

import torch

from pdtorch.derivation.base import Derivation, Method, best_of


@dataclasses.dataclass(frozen=True)
class LocalGrid(Method):
    """The best of U, then the best of ``points``^m actions within ``±width`` of the action
    range around it (clipped to the bounds); kept only if better. #U + points^m evaluations."""

    name = "local_grid"
    points: int = 5
    width: float = 0.25  # fraction of the action range on each side of the discrete argmax

    def __post_init__(self):
        if self.points < 2:
            raise ValueError(f"points must be at least 2, got {self.points}")
        if not 0 < self.width <= 1:
            raise ValueError(f"width must lie in (0, 1], got {self.width}")

    def evaluations_per_decision(self, action_dim: int, discrete_actions: int) -> int:
        """#U + points^m: what ``derive`` counts, declared so that ``max_candidates`` applies."""
        return discrete_actions + self.points**action_dim

    def derive(self, objective, x):
        low, high = objective.low.to(x.dtype), objective.high.to(x.dtype)
        actions = objective.actions.to(x.dtype)
        coarse, g_coarse = best_of(objective, x, actions)
        offsets = torch.linspace(-1.0, 1.0, self.points, dtype=x.dtype)
        grid = torch.cartesian_prod(*[offsets] * objective.action_dim).reshape(
            -1, objective.action_dim
        )
        candidates = coarse[:, None, :] + grid[None] * (self.width * (high - low))
        candidates = torch.maximum(torch.minimum(candidates, high), low)
        fine, g_fine = best_of(objective, x, candidates)
        u = torch.where((g_fine > g_coarse)[:, None], fine, coarse)
        return Derivation(u, actions.shape[0] + grid.shape[0])
