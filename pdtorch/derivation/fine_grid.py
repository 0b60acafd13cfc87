"""``fine_grid``: Algorithm 1, the argmax of G over a fine equidistant tensor grid A of actions."""

from __future__ import annotations

import dataclasses

from .base import Derivation, Method, best_of, box_grid


@dataclasses.dataclass(frozen=True)
class FineGrid(Method):
    """Greedy over ``points`` equidistant values per action dimension (bounds included).

    K^m evaluations per decision.
    """

    name = "fine_grid"
    points: int = 21

    def __post_init__(self):
        if self.points < 2:
            raise ValueError(f"points must be at least 2, got {self.points}")

    def derive(self, objective, x):
        grid = box_grid(objective.low.to(x.dtype), objective.high.to(x.dtype), self.points)
        u, _ = best_of(objective, x, grid)
        return Derivation(u, grid.shape[0])

    def evaluations_per_decision(self, action_dim, discrete_actions):
        return self.points**action_dim
