"""3-D mountain car: drive to the corner (0.5, 0.5) of a bowl and hold it there."""

from __future__ import annotations

import dataclasses
import math

import torch

from .base import System, as_tensor

DISTANCES = ("l1", "quadratic", "huber")


@dataclasses.dataclass(frozen=True)
class MountainCar3D(System):
    """The 3-D extension of mountain car: a car on the surface ``sin(3x) + sin(3y)``.

    - State ``[x, y, x_dot, y_dot]``: positions in ``[min_position, max_position]``,
      velocities in ``[-max_speed, max_speed]`` (per map step).
    - Action ``[a_x, a_y]``: thrust in ``[-1, 1]^2``.
    - Dynamics, one map step: ``v <- clip(v + power a - 0.0025 cos(3 p))``, ``p <- clip(p + v)``,
      and a coordinate that hits a position bound while moving outward stops.
    - Reward ``-(|x - g| + |y - g|)`` of the current state, ``g = goal_position = 0.5``
      (``distance = "l1"``, the paper's), or ``-((x - g)^2 + (y - g)^2)``
      (``distance = "quadratic"``: smooth at the goal, steeper far from it), or the
      pseudo-Huber ``-sum_i (sqrt(d_i^2 + w^2) - w)`` over ``d = (x - g, y - g)``,
      ``w = huber_width`` (``distance = "huber"``: smooth at the goal, the L1 reward's slope
      far from it, so that only the kink at the goal differs from the paper's).
    - Start: at rest at the bottom ``x = y = -pi/6``. Holding the goal on its slope
      takes a steady thrust of ``0.0025 cos(1.5) / 0.001 = 0.177``, which no action of
      the coarse set {-1, 0, 1}^2 gives.
    """

    name = "mountain_car_3d"
    state_names = ("x", "y", "x_dot", "y_dot")
    action_names = ("a_x", "a_y")
    state_units = ("", "", "1/step", "1/step")  # positions in the map's own units
    action_units = ("", "")  # thrust in [-1, 1]
    time_unit = "step"
    periodic = (False, False, False, False)
    error_dims = (0, 1)
    success_tolerance = 0.05
    horizon = 400

    dt: float = 1.0  # one map step
    gamma: float = 0.99
    power: float = 0.001  # velocity gain per unit thrust
    gravity: float = 0.0025  # slope coefficient
    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.5  # x and y of the goal corner
    distance: str = "l1"  # reward form: "l1", "quadratic" or "huber" distance to the goal
    huber_width: float = 0.05  # the "huber" reward is quadratic within about this of the goal

    def __post_init__(self):
        if self.distance not in DISTANCES:
            raise ValueError(
                f"distance must be one of {', '.join(map(repr, DISTANCES))}, got {self.distance!r}"
            )
        if not (math.isfinite(self.huber_width) and self.huber_width > 0):
            raise ValueError(f"huber_width must be finite and > 0, got {self.huber_width}")

    @property
    def goal(self) -> tuple[float, ...]:
        """At rest on the goal corner: the reward, grid centre and success test all use it."""
        return (self.goal_position, self.goal_position, 0.0, 0.0)

    def state_bounds(self):
        lo, hi, s = self.min_position, self.max_position, self.max_speed
        return as_tensor([lo, lo, -s, -s]), as_tensor([hi, hi, s, s])

    def action_bounds(self):
        return as_tensor([-1.0, -1.0]), as_tensor([1.0, 1.0])

    def discrete_actions(self):
        return [[-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]]

    def canonical_start(self):
        return as_tensor([-math.pi / 6, -math.pi / 6, 0.0, 0.0])

    def initial_state_box(self):
        return as_tensor([-0.9, -0.9, 0.0, 0.0]), as_tensor([-0.2, -0.2, 0.0, 0.0])

    def step(self, x, u):
        x, u = self.as_batch(x, u)
        pos, vel = x[:, :2], x[:, 2:]
        vel = (vel + self.power * u - self.gravity * torch.cos(3 * pos)).clamp(
            -self.max_speed, self.max_speed
        )
        pos = pos + vel
        hit = ((pos <= self.min_position) & (vel < 0)) | ((pos >= self.max_position) & (vel > 0))
        pos = pos.clamp(self.min_position, self.max_position)
        vel = torch.where(hit, torch.zeros_like(vel), vel)
        return torch.cat([pos, vel], dim=1)

    def lqr_anchor(self) -> str | None:
        if self.distance == "l1":
            return (
                "its reward -(|x - g| + |y - g|) has a kink at the goal: no quadratic expansion, "
                "so no LQR optimum to compare with"
            )
        return (
            "its goal lies on a slope: not an equilibrium at u = 0 (holding it takes a steady "
            "thrust), so no LQR about (goal, u = 0)"
        )

    def reward(self, x, u, x_next=None):
        dx, dy = x[:, 0] - self.goal_position, x[:, 1] - self.goal_position
        if self.distance == "quadratic":
            return -(dx**2 + dy**2)
        if self.distance == "huber":
            w = self.huber_width
            return -((dx**2 + w**2).sqrt() + (dy**2 + w**2).sqrt() - 2 * w)
        return -(dx.abs() + dy.abs())
