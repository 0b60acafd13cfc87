"""A wrapper around any objective that counts the model evaluations made through it."""

from __future__ import annotations

import torch

from ..derivation.base import ActionObjective


class CountingObjective:
    """``objective`` as is, counting its (state, candidate) evaluations in ``total``.

    A call with a candidate tensor that requires grad counts 2 per pair (value and
    gradient: one forward and one backward pass), the convention of the methods' own
    counts. ``calls`` counts the calls. Every other attribute (``low``, ``high``,
    ``actions``, ``system``, ...) is the wrapped objective's.
    """

    def __init__(self, objective: ActionObjective):
        self.objective = objective
        self.total = 0
        self.calls = 0

    def __getattr__(self, name: str):
        if name == "objective":  # not set yet (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.objective, name)

    def __call__(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        if u.ndim != 3 or u.shape[0] != x.shape[0]:
            raise ValueError(
                f"candidates must have shape ({x.shape[0]}, K, m) for {x.shape[0]} states, "
                f"got {tuple(u.shape)}"
            )
        self.total += u.shape[0] * u.shape[1] * (2 if u.requires_grad else 1)
        self.calls += 1
        return self.objective(x, u)
