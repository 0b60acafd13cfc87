"""Magnetic manipulation (magman): a steel ball on a rail above a row of 1-4 electromagnets."""

from __future__ import annotations

import dataclasses
import math

import torch

from .base import System, as_tensor, rk4

MAX_COILS = 4
DISTANCES = ("quadratic", "absolute")  # the public magman code's two position rewards


@dataclasses.dataclass(frozen=True)
class Magman(System):
    """A steel ball rolls on a rail above ``n_coils`` electromagnets; one action per coil.

    - State ``[x, v]``: the ball's position in m on ``[x_min, x_max]`` and its velocity in
      m/s, saturated to ``[-max_speed, max_speed]``.
    - Action ``[u_1, ..., u_n]``: the coil currents in A, each clipped to ``[0, max_current]``
      (a coil only attracts: the actions are one-sided), ``n = n_coils`` in 1-4.
    - Dynamics ``x_dot = v``, ``mass v_dot = -b v + sum_i u_i g(x - x_i)`` with the coil force
      per ampere ``g(d) = -alpha d / (d^2 + beta)^3`` (pulling the ball towards the coil) and
      the coils at ``x_i = coil_spacing i``, ``i = 1 .. n``; RK4 with ``substeps`` steps over
      ``dt``, u held constant. After the step the bound rule: a ball on or beyond a position
      bound is put on the bound with ``v = 0`` (the rail's end stops it).
    - Reward ``-(x - goal_position)^2`` of the current state (``distance = "quadratic"``, the
      default) or ``-|x - goal_position|`` (``distance = "absolute"``), the public magman
      code's two position rewards; minus ``action_cost * ||u||^2`` (default 0), which makes
      modulating the currents pay.
    - Start: at rest at ``x = 0``. The goal ``(goal_position, 0)`` lies between coils 1 and 2;
      every state at rest is an equilibrium under ``u = 0`` (no force along the rail but the
      coils'), so all coils off holds the goal, and so do balanced pairs: coil 1 pulls back
      with ``0.265 u_1`` N at the goal, coil 2 forward with ``0.129 u_2`` N, so the coarse
      action ``(0.3, 0.6, 0, 0)`` holds it within 3 % of a balance (``u_2 = 2.05 u_1``).
    """

    name = "magman"
    state_names = ("x", "v")
    periodic = (False, False)
    error_dims = (0,)
    success_tolerance = 0.002  # m: within 2 mm of the goal over the final window
    horizon = 100

    dt: float = 0.02  # s, sampling period Ts
    gamma: float = 0.98
    n_coils: int = MAX_COILS  # coils (action dimensions), 1-4
    alpha: float = 5.52e-10  # N m^5 / A, coil force constant
    beta: float = 1.75e-4  # m^2, coil force shape constant
    b: float = 0.0161  # N s/m, viscous friction of the rolling ball
    mass: float = 0.032  # kg, ball mass
    coil_spacing: float = 0.025  # m, coil i sits at x = coil_spacing * i
    x_min: float = -0.035  # m
    x_max: float = 0.105  # m
    max_speed: float = 0.4  # m/s
    max_current: float = 0.6  # A, per coil
    goal_position: float = 0.035  # m
    substeps: int = 2  # RK4 steps of dt / 2, as published
    distance: str = "quadratic"  # position reward: "quadratic" or "absolute" distance to the goal
    action_cost: float = 0.0  # 1/A^2, weight of -||u||^2 in the reward

    def __post_init__(self):
        n = self.n_coils
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_COILS:
            raise ValueError(
                f"n_coils must be an integer in 1-{MAX_COILS} (one coil per action), got {n!r}"
            )
        for field in ("alpha", "beta", "mass", "coil_spacing", "max_speed", "max_current"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{field} must be finite and > 0, got {value}")
        if self.distance not in DISTANCES:
            raise ValueError(
                f"distance must be one of {', '.join(map(repr, DISTANCES))}, got {self.distance!r}"
            )
        if not (math.isfinite(self.action_cost) and self.action_cost >= 0):
            raise ValueError(f"action_cost must be finite and >= 0, got {self.action_cost}")
        if not (math.isfinite(self.b) and self.b >= 0):
            raise ValueError(f"b must be finite and >= 0, got {self.b}")
        if not self.x_min < self.goal_position < self.x_max:
            raise ValueError(
                f"goal_position must lie inside (x_min, x_max) = ({self.x_min}, {self.x_max}), "
                f"got {self.goal_position}"
            )

    @property
    def action_names(self) -> tuple[str, ...]:
        return tuple(f"u{i}" for i in range(1, self.n_coils + 1))

    @property
    def goal(self) -> tuple[float, ...]:
        """At rest on the goal position: the reward, grid centre and success test all use it."""
        return (self.goal_position, 0.0)

    @property
    def coil_positions(self) -> torch.Tensor:
        """``(n_coils,)`` positions ``x_i`` of the coils in m."""
        return self.coil_spacing * torch.arange(1, self.n_coils + 1, dtype=torch.float64)

    def state_bounds(self):
        s = self.max_speed
        return as_tensor([self.x_min, -s]), as_tensor([self.x_max, s])

    def action_bounds(self):
        n = self.n_coils
        return as_tensor([0.0] * n), as_tensor([self.max_current] * n)

    def discrete_actions(self):
        # off, half and full current per coil: 3^n actions; (0.3, 0.6) on coils 1 and 2
        # nearly balances at the goal (see the class docstring)
        i = self.max_current
        return [[0.0, i / 2, i] for _ in range(self.n_coils)]

    def canonical_start(self):
        return as_tensor([0.0, 0.0])

    def initial_state_box(self):
        # anywhere on the rail, moving slowly: starts on both sides of the goal and beyond
        # the outer coils, where coils 3 and 4 are the ones that reach the ball
        return as_tensor([self.x_min, -0.1]), as_tensor([self.x_max, 0.1])

    def coil_force(self, d: torch.Tensor) -> torch.Tensor:
        """Force per ampere ``g(d)`` in N/A of a coil at signed distance ``d = x - x_i`` (m)."""
        return -self.alpha * d / (d * d + self.beta) ** 3

    def derivative(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Continuous-time ``dx/dt`` (no bounds applied)."""
        pos, vel = x[:, 0], x[:, 1]
        d = pos.unsqueeze(1) - self.coil_positions.to(x)  # (B, n)
        force = (u * self.coil_force(d)).sum(dim=1)
        return torch.stack([vel, (force - self.b * vel) / self.mass], dim=1)

    def energy(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Kinetic plus the coils' potential energy in J under constant currents ``u``.

        ``g(d) = dW/dd`` with ``W(d) = alpha / (4 (d^2 + beta)^2)``, so the potential is
        ``-sum_i u_i W(x - x_i)`` and ``dE/dt = -b v^2``: friction is the only loss.
        """
        d = x[:, :1] - self.coil_positions.to(x)
        potential = -(u * (self.alpha / (4.0 * (d * d + self.beta) ** 2))).sum(dim=1)
        return 0.5 * self.mass * x[:, 1] ** 2 + potential

    def step(self, x, u):
        x, u = self.as_batch(x, u)
        x = rk4(self.derivative, x, u, self.dt, self.substeps)
        pos, vel = x[:, 0], x[:, 1]
        at_bound = (pos <= self.x_min) | (pos >= self.x_max)
        vel = torch.where(
            at_bound, torch.zeros_like(vel), vel.clamp(-self.max_speed, self.max_speed)
        )
        return torch.stack([pos.clamp(self.x_min, self.x_max), vel], dim=1)

    def lqr_anchor(self) -> str | None:
        return (
            "its actions are one-sided (coil currents u >= 0) and the goal is held by u = 0, on "
            "the bound of the action box, where every state at rest is an equilibrium: the "
            "optimum there is a constrained one, not the LQR about (goal, u = 0)"
        )

    def reward(self, x, u, x_next=None):
        error = x[:, 0] - self.goal_position
        r = -error.abs() if self.distance == "absolute" else -(error**2)
        if self.action_cost:  # the default reward keeps its bits
            r = r - self.action_cost * (self.clip_action(u) ** 2).sum(dim=1)
        return r
