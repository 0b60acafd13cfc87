"""Gymnasium's ``Pendulum-v1``, mirrored exactly as a batched torch system."""

from __future__ import annotations

import dataclasses
import math

import torch

from .base import System, as_tensor, wrap_angle


@dataclasses.dataclass(frozen=True)
class GymPendulum(System):
    """The inverted-pendulum swing-up of Gymnasium's ``Pendulum-v1`` (``PendulumEnv``).

    Mirrors ``gymnasium/envs/classic_control/pendulum.py`` (Gymnasium 1.x) step for step:

    - State ``[theta, theta_dot]``: angle in rad (0 upright, wrapped to [-pi, pi); Gymnasium
      keeps the angle unwrapped, which changes nothing since only ``sin`` and the
      normalised angle enter) and angular velocity in rad/s in ``[-max_speed, max_speed]``.
      Gymnasium's observation is ``(cos theta, sin theta, theta_dot)``.
    - Action ``[torque]`` in N m, clipped to ``[-max_torque, max_torque]``.
    - Dynamics, semi-implicit Euler over ``dt``:
      ``theta_dot' = clip(theta_dot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) dt)``,
      ``theta' = theta + theta_dot' dt``.
    - Reward ``-(theta^2 + 0.1 theta_dot^2 + 0.001 u^2)`` of the current (normalised) state
      and the clipped action, in [-16.27, 0].
    - Start: Gymnasium draws ``theta`` uniform in [-pi, pi] and ``theta_dot`` in [-1, 1];
      the canonical start is hanging down at rest ``[pi, 0]`` (stored as ``-pi``).
      Episodes are truncated after 200 steps; there is no terminal state.
    """

    name = "gym_pendulum"
    state_names = ("theta", "theta_dot")
    action_names = ("torque",)
    state_units = ("rad", "rad/s")
    action_units = ("N m",)
    periodic = (True, False)
    goal = (0.0, 0.0)
    error_dims = (0,)
    success_tolerance = 0.1  # rad
    horizon = 200  # Pendulum-v1's time limit

    dt: float = 0.05  # s
    # Undiscounted 200-step return: the swing-up takes ~60-80 steps, so the planning
    # horizon 1/(1 - gamma) must cover it; tuned in the gym-eval experiments.
    gamma: float = 0.99
    g: float = 10.0  # m/s^2, Gymnasium's default
    m: float = 1.0  # kg
    l: float = 1.0  # m
    max_torque: float = 2.0  # N m
    max_speed: float = 8.0  # rad/s

    def state_bounds(self):
        return as_tensor([-math.pi, -self.max_speed]), as_tensor([math.pi, self.max_speed])

    def action_bounds(self):
        return as_tensor([-self.max_torque]), as_tensor([self.max_torque])

    def discrete_actions(self):
        t = self.max_torque
        return [[-t, -t / 2, 0.0, t / 2, t]]

    def canonical_start(self):
        return as_tensor([-math.pi, 0.0])

    def initial_state_box(self):
        # Gymnasium's reset distribution
        return as_tensor([-math.pi, -1.0]), as_tensor([math.pi, 1.0])

    def step(self, x, u):
        x, u = self.as_batch(x, u)
        theta, omega = x[:, 0], x[:, 1]
        acc = (
            3.0 * self.g / (2.0 * self.l) * torch.sin(theta) + 3.0 / (self.m * self.l**2) * u[:, 0]
        )
        omega = (omega + acc * self.dt).clamp(-self.max_speed, self.max_speed)
        theta = theta + omega * self.dt
        return torch.stack([wrap_angle(theta), omega], dim=1)

    def lqr_anchor(self) -> str | None:
        return None  # upright: an equilibrium at u = 0, the reward quadratic near it

    def reward(self, x, u, x_next=None):
        u = self.clip_action(u)
        return -(wrap_angle(x[:, 0]) ** 2 + 0.1 * x[:, 1] ** 2 + 0.001 * u[:, 0] ** 2)
