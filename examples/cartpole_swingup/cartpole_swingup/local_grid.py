"""``local_grid``: the discrete argmax, refined on a small grid of actions around it, plus a few
seeded random actions in the same local box."""

from __future__ import annotations

import dataclasses

import torch

from pdtorch.derivation.base import Derivation, Method, best_of

MAX_ACTION_DIM = 3  # points^m candidates: beyond 3 dimensions it is no longer a local search


@dataclasses.dataclass(frozen=True)
class LocalGrid(Method):
    """The best of U, then the best of ``points``^m grid actions and ``samples`` uniform random
    actions within ``±width`` of the action range around it (clipped to the bounds); kept only
    if better. #U + points^m + samples evaluations. The random actions come from a generator
    seeded by ``seed``: the same seed, states and call order give the same actions."""

    name = "local_grid"
    points: int = 5
    width: float = 0.25  # fraction of the action range on each side of the discrete argmax
    samples: int = 0  # random actions in the local box, besides the grid
    seed: int = 0

    def __post_init__(self):
        if self.points < 2:
            raise ValueError(f"points must be at least 2, got {self.points}")
        if not 0 < self.width <= 1:
            raise ValueError(f"width must lie in (0, 1], got {self.width}")
        if self.samples < 0:
            raise ValueError(f"samples must be >= 0, got {self.samples}")
        self.init_generator()  # checks seed, attaches self._generator

    def check_action_dim(self, m: int) -> None:
        """Refuse an action box of more than :data:`MAX_ACTION_DIM` dimensions."""
        if m > MAX_ACTION_DIM:
            raise ValueError(
                f"local_grid refines a tensor grid of points^m actions and takes at most "
                f"{MAX_ACTION_DIM} action dimensions, got {m} (use cem or monte_carlo)"
            )

    def evaluations_per_decision(self, action_dim: int, discrete_actions: int) -> int:
        """#U + points^m + samples: what ``derive`` counts, declared so that ``max_candidates``
        applies."""
        return discrete_actions + self.points**action_dim + self.samples

    def derive(self, objective, x):
        m = objective.action_dim
        low, high = objective.low.to(x.dtype), objective.high.to(x.dtype)
        actions = objective.actions.to(x.dtype)
        coarse, g_coarse = best_of(objective, x, actions)
        offsets = torch.linspace(-1.0, 1.0, self.points, dtype=x.dtype)
        grid = torch.cartesian_prod(*[offsets] * m).reshape(-1, m)
        noise = 2 * torch.rand(self.samples, m, generator=self._generator, dtype=x.dtype) - 1
        local = torch.cat([grid, noise])  # offsets in [-1, 1]^m, shared by every state
        candidates = coarse[:, None, :] + local[None] * (self.width * (high - low))
        candidates = torch.maximum(torch.minimum(candidates, high), low)
        fine, g_fine = best_of(objective, x, candidates)
        u = torch.where((g_fine > g_coarse)[:, None], fine, coarse)
        return Derivation(u, actions.shape[0] + local.shape[0])
