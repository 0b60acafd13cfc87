"""Local optimality at the goal: the discounted LQR of a system's linearised step.

At the goal equilibrium ``(x*, u* = 0)`` the step is ``x' - x* ~ A (x - x*) + B u`` with
``A``, ``B`` the Jacobians of ``system.step`` by autograd, and the reward is
``r ~ -(dx^T Q dx + u^T R u)`` with ``Q``, ``R`` minus half its Hessians. Maximising
``sum_k gamma^k r_k`` is the LQR of the sqrt(gamma)-scaled system: ``P`` solves the DARE
of ``(sqrt(gamma) A, sqrt(gamma) B, Q, R)``, the optimal feedback is ``u = -K* dx`` with
``K* = (R + gamma B^T P B)^-1 gamma B^T P A``, and the optimal value ``-dx^T P dx``.

A reward without an action cost (``R = 0``) has the cheap-control limit: solve with
``R = r I`` for decreasing ``r`` and take ``K*`` once it has converged.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np
import scipy.linalg
import torch

from .systems.base import DTYPE, System, wrap_angle


@dataclasses.dataclass
class LQRSolution:
    """``K`` ``(m, n)``, ``P`` ``(n, n)`` and the model ``A``, ``B``, ``Q``, ``R``, ``gamma``."""

    K: np.ndarray
    P: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    gamma: float

    def value(self, dx: np.ndarray) -> np.ndarray:
        """LQR cost-to-go as a value, ``-dx^T P dx`` for rows ``dx`` ``(B, n)``."""
        return -np.einsum("bi,ij,bj->b", dx, self.P, dx)


def goal_state(system: System) -> torch.Tensor:
    return torch.tensor(system.goal, dtype=DTYPE)


def linearize(system: System) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``A`` ``(n, n)``, ``B`` ``(n, m)`` of ``system.step`` at the goal, ``u = 0``."""
    x0 = goal_state(system)
    u0 = torch.zeros(system.action_dim, dtype=DTYPE)
    a, b = torch.autograd.functional.jacobian(
        lambda x, u: system.step(x[None], u[None])[0], (x0, u0)
    )
    return a.numpy(), b.numpy()


def reward_weights(system: System) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Q`` ``(n, n)``, ``R`` ``(m, m)``, cross term ``N`` ``(n, m)``: minus half the Hessians
    of the reward at the goal (exact for a quadratic reward)."""
    x0 = goal_state(system)
    u0 = torch.zeros(system.action_dim, dtype=DTYPE)
    hxx, hxu, _, huu = (
        h
        for row in torch.autograd.functional.hessian(
            lambda x, u: system.reward(x[None], u[None])[0], (x0, u0)
        )
        for h in row
    )
    return -0.5 * hxx.numpy(), -0.5 * huu.numpy(), -0.5 * hxu.numpy()


def discounted_lqr(
    a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, gamma: float
) -> LQRSolution:
    """The discounted DARE and its gain (see the module docstring)."""
    if not 0 < gamma <= 1:
        raise ValueError(f"gamma must lie in (0, 1], got {gamma}")
    s = np.sqrt(gamma)
    p = scipy.linalg.solve_discrete_are(s * a, s * b, q, r)
    p = 0.5 * (p + p.T)
    k = np.linalg.solve(r + gamma * b.T @ p @ b, gamma * b.T @ p @ a)
    return LQRSolution(K=k, P=p, A=a, B=b, Q=q, R=r, gamma=float(gamma))


def system_lqr(
    system: System,
    *,
    cheap_control: Sequence[float] = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8),
    tolerance: float = 1e-3,
) -> tuple[LQRSolution, list[tuple[float, float]]]:
    """The discounted LQR of ``system`` at its goal, and how the cheap-control limit converged.

    With a positive definite ``R`` that is the answer and the history is empty. With
    ``R = 0`` (no action cost), ``R = r I`` for each ``r`` of ``cheap_control`` in turn,
    stopping once ``||K(r) - K(r_prev)|| / ||K(r)|| <= tolerance``; the history lists
    ``(r, relative change)``. Raises if it has not converged by the last ``r``.
    """
    a, b = linearize(system)
    q, r, n = reward_weights(system)
    if np.abs(n).max() > 0:
        raise ValueError(f"{system.name}: the reward has a state-action cross term {n.tolist()}")
    if np.all(np.linalg.eigvalsh(r) > 0):
        return discounted_lqr(a, b, q, r, system.gamma), []
    history: list[tuple[float, float]] = []
    previous = None
    for eps in cheap_control:
        sol = discounted_lqr(a, b, q, r + eps * np.eye(r.shape[0]), system.gamma)
        if previous is not None:
            change = float(np.linalg.norm(sol.K - previous.K) / np.linalg.norm(sol.K))
            history.append((float(eps), change))
            if change <= tolerance:
                return sol, history
        previous = sol
    raise RuntimeError(
        f"{system.name}: the cheap-control gain has not converged to {tolerance} by "
        f"r = {cheap_control[-1]}: history {history}"
    )


def ball_states(system: System, scale: Sequence[float], count: int, seed: int) -> torch.Tensor:
    """``count`` states uniform in the ellipsoid ``sum (dx_d / scale_d)^2 <= 1`` around the goal."""
    scale_t = torch.as_tensor(scale, dtype=DTYPE)
    if scale_t.shape != (system.state_dim,) or not (scale_t > 0).all():
        raise ValueError(f"scale needs {system.state_dim} positive entries, got {list(scale)}")
    gen = torch.Generator().manual_seed(int(seed))
    direction = torch.randn(count, system.state_dim, generator=gen, dtype=DTYPE)
    direction = direction / direction.norm(dim=1, keepdim=True)
    radius = torch.rand(count, 1, generator=gen, dtype=DTYPE) ** (1.0 / system.state_dim)
    x = goal_state(system) + scale_t * radius * direction
    for d, per in enumerate(system.periodic):
        if per:
            x[:, d] = wrap_angle(x[:, d])
    return x


def state_deviation(system: System, x: torch.Tensor) -> torch.Tensor:
    """``x - goal`` with angle differences wrapped, ``(B, n)``."""
    dx = x - goal_state(system)
    for d, per in enumerate(system.periodic):
        if per:
            dx[:, d] = wrap_angle(dx[:, d])
    return dx


@dataclasses.dataclass
class GainFit:
    """Least-squares ``u ~ -K dx + c`` on the unsaturated ball states."""

    K: np.ndarray
    offset: np.ndarray
    states: int
    residual: float  # RMS of the fit's residual actions
    kept: np.ndarray | None = None  # (B,) bool: the unsaturated states the fit used


def fit_gain(
    policy: Callable[[torch.Tensor], torch.Tensor],
    system: System,
    x: torch.Tensor,
    *,
    saturation: float = 0.999,
) -> GainFit:
    """Fit a linear feedback to ``policy`` (states ``(B, n)`` -> actions ``(B, m)``) on ``x``.

    States where an action is within ``saturation`` of its bound are left out (there the
    policy cannot be linear); at least ``n + 2`` must remain.
    """
    u = policy(x).detach().to(DTYPE)
    low, high = system.action_bounds()
    half, mid = 0.5 * (high - low), 0.5 * (high + low)
    keep = ((u - mid).abs() < saturation * half).all(dim=1)
    n = system.state_dim
    if int(keep.sum()) < n + 2:
        raise ValueError(
            f"only {int(keep.sum())} of {x.shape[0]} states are unsaturated: too few for a fit"
        )
    dx = state_deviation(system, x[keep]).numpy()
    design = np.hstack([-dx, np.ones((dx.shape[0], 1))])
    coef, *_ = np.linalg.lstsq(design, u[keep].numpy(), rcond=None)
    residual = u[keep].numpy() - design @ coef
    return GainFit(
        K=coef[:n].T.copy(),
        offset=coef[n].copy(),
        states=int(keep.sum()),
        residual=float(np.sqrt((residual**2).mean())),
        kept=keep.numpy(),
    )


def gain_error(k_hat: np.ndarray, k_star: np.ndarray) -> float:
    """``||K_hat - K*|| / ||K*||`` (Frobenius)."""
    return float(np.linalg.norm(k_hat - k_star) / np.linalg.norm(k_star))
