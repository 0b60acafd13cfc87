"""``gradient``: ours, projected gradient ascent on G itself, from the discrete argmax.

G is differentiated by torch.autograd through the model and the fuzzy interpolation of
V. Each step evaluates G and its gradient at the current trial action (one forward and
one backward pass, counted as 2 evaluations: a reverse-mode gradient costs about one
more model pass), so the cost per decision is ``#U + 2 * steps``.

The step is adaptive per state, in normalised action units (the box mapped to
[-1, 1]^m): the trial action moves ``radius`` along the projected, normalised gradient
and is clipped to the box; a trial that improves on the best G so far is accepted and
the radius grows by ``expand``, otherwise the step is retried from the best action with
the radius halved. G is piecewise smooth (multilinear interpolation of V), so a fixed
step would either stall or oscillate. The result is the best evaluated action, never
worse than the discrete argmax.
"""

from __future__ import annotations

import dataclasses

import torch

from .base import Derivation, Method, best_of


@dataclasses.dataclass(frozen=True)
class Gradient(Method):
    """Adaptive projected gradient ascent on G (``steps``, initial ``radius``, ``expand``)."""

    name = "gradient"
    steps: int = 10
    radius: float = 0.25
    expand: float = 1.5

    def __post_init__(self):
        if self.steps < 0:
            raise ValueError(f"steps must be >= 0, got {self.steps}")
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0 (in normalised action units), got {self.radius}")
        if not self.expand >= 1:
            raise ValueError(f"expand must be >= 1, got {self.expand}")

    def derive(self, objective, x):
        actions = objective.actions.to(x.dtype)
        best_u, best_g = best_of(objective, x, actions)
        best_u, _ = ascend(
            objective, x, best_u.detach(), best_g.detach(), self.steps, self.radius, self.expand
        )
        return Derivation(best_u, actions.shape[0] + 2 * self.steps)

    def evaluations_per_decision(self, action_dim, discrete_actions):
        return discrete_actions + 2 * self.steps


def ascend(
    objective,
    x: torch.Tensor,
    start_u: torch.Tensor,
    start_g: torch.Tensor,
    steps: int,
    radius: float,
    expand: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Adaptive projected gradient ascent on G from ``start_u`` (with value ``start_g``).

    ``steps`` evaluations of G and its gradient (2 model evaluations each); returns the
    best evaluated action and its G ``(B, m)``, ``(B,)``: never worse than the start.
    """
    dtype = x.dtype
    b = x.shape[0]
    low, high = objective.low.to(dtype), objective.high.to(dtype)
    half = 0.5 * (high - low)
    best_u, best_g = start_u, start_g
    rad = torch.full((b, 1), float(radius), dtype=dtype)
    direction = torch.zeros_like(best_u)  # normalised ascent direction at best_u
    trial = best_u
    for step in range(steps):  # loop over iterations
        with torch.enable_grad():
            u = trial.detach().clone().requires_grad_(True)
            g = objective(x, u.unsqueeze(1)).squeeze(1)
            (grad,) = torch.autograd.grad(g.sum(), u)
        g = g.detach()
        # step 0 evaluates the start itself: accept it to get its gradient
        accept = (g > best_g) | (step == 0)
        best_g = torch.where(accept, g, best_g)
        best_u = torch.where(accept[:, None], trial, best_u)
        if step > 0:
            rad = torch.where(accept[:, None], rad * expand, rad * 0.5)
        grad = torch.nan_to_num(grad * half, nan=0.0, posinf=0.0, neginf=0.0)  # normalised units
        outward = ((trial <= low) & (grad < 0)) | ((trial >= high) & (grad > 0))
        grad = torch.where(outward, torch.zeros_like(grad), grad)  # project onto the box
        norm = grad.norm(dim=1, keepdim=True)
        new_dir = torch.where(norm > 0, grad / norm.clamp_min(1e-300), torch.zeros_like(grad))
        direction = torch.where(accept[:, None], new_dir, direction)
        trial = torch.minimum(torch.maximum(best_u + rad * half * direction, low), high)
    return best_u, best_g
