"""``monte_carlo``: related work (Sallans and Hinton, 2004), best of S uniform samples of the box.

Samples come from a ``torch.Generator`` seeded by ``seed`` when the method is built; it
advances with every call, so consecutive decisions use fresh samples and a method built
with the same seed and called on the same inputs in the same order reproduces every
action. Evaluations per decision: ``samples``.
"""

from __future__ import annotations

import dataclasses

import torch

from .base import Derivation, Method, best_of


@dataclasses.dataclass(frozen=True)
class MonteCarlo(Method):
    """Best of ``samples`` seeded uniform random actions per state."""

    name = "monte_carlo"
    samples: int = 100
    seed: int = 0

    def __post_init__(self):
        if self.samples < 1:
            raise ValueError(f"samples must be at least 1, got {self.samples}")
        self.init_generator()

    def derive(self, objective, x):
        dtype = x.dtype
        b, m = x.shape[0], objective.action_dim
        low, high = objective.low.to(dtype), objective.high.to(dtype)
        r = torch.rand(b, self.samples, m, generator=self._generator, dtype=dtype)
        cand = torch.minimum(low + r * (high - low), high)
        u, _ = best_of(objective, x, cand)
        return Derivation(u, self.samples)

    def evaluations_per_decision(self, action_dim, discrete_actions):
        return self.samples
