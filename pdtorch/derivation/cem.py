"""``cem``: related work, the cross-entropy method over the action box.

Per state a diagonal Gaussian starts at the box centre with standard deviation equal
to the half-width of the box; each of ``iterations`` iterations draws ``population``
actions from it (a seeded ``torch.Generator``, advancing across calls like
``monte_carlo``), clips them to the box (clipping puts mass on the bounds, where
torque-limited optima often sit), evaluates G, and refits mean and standard deviation
to the ``elites`` best. The result is the best action evaluated over all iterations.
Evaluations per decision: ``population * iterations``.
"""

from __future__ import annotations

import dataclasses

import torch

from .base import Derivation, Method


@dataclasses.dataclass(frozen=True)
class CEM(Method):
    """Cross-entropy method: ``population`` samples x ``iterations``, refit to ``elites``."""

    name = "cem"
    population: int = 20
    iterations: int = 5
    elites: int = 5
    seed: int = 0

    def __post_init__(self):
        if self.population < 2:
            raise ValueError(f"population must be at least 2, got {self.population}")
        if self.iterations < 1:
            raise ValueError(f"iterations must be at least 1, got {self.iterations}")
        if not 1 <= self.elites <= self.population:
            raise ValueError(
                f"elites must lie in [1, population={self.population}], got {self.elites}"
            )
        self.init_generator()

    def derive(self, objective, x):
        dtype = x.dtype
        b, m = x.shape[0], objective.action_dim
        low, high = objective.low.to(dtype), objective.high.to(dtype)
        mean = (0.5 * (low + high)).expand(b, m)
        std = (0.5 * (high - low)).expand(b, m)
        best_g = torch.full((b,), -torch.inf, dtype=dtype)
        best_u = mean.clone()
        rows = torch.arange(b)
        for _ in range(self.iterations):  # loop over iterations
            noise = torch.randn(b, self.population, m, generator=self._generator, dtype=dtype)
            cand = torch.minimum(torch.maximum(mean[:, None] + std[:, None] * noise, low), high)
            g = objective(x, cand)
            g_max, arg = g.max(dim=1)
            improved = g_max > best_g
            best_g = torch.where(improved, g_max, best_g)
            best_u = torch.where(improved[:, None], cand[rows, arg], best_u)
            elite = cand.gather(1, g.topk(self.elites, dim=1).indices[..., None].expand(-1, -1, m))
            mean = elite.mean(dim=1)
            std = elite.std(dim=1, unbiased=False)
        return Derivation(best_u, self.population * self.iterations)

    def evaluations_per_decision(self, action_dim, discrete_actions):
        return self.population * self.iterations
