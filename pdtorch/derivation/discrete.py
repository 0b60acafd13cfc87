"""``discrete``: eq. (4), the argmax of G over the coarse action set U of the V-function."""

from __future__ import annotations

import dataclasses

from .base import Derivation, Method, best_of


@dataclasses.dataclass(frozen=True)
class Discrete(Method):
    """Greedy over the discrete actions U the V-function was computed for; #U evaluations."""

    name = "discrete"

    def derive(self, objective, x):
        actions = objective.actions.to(x.dtype)
        u, _ = best_of(objective, x, actions)
        return Derivation(u, actions.shape[0])

    def evaluations_per_decision(self, action_dim, discrete_actions):
        return discrete_actions
