"""1-DOF pendulum swing-up, driven by a DC motor."""

from __future__ import annotations

import dataclasses
import math

import torch

from .base import System, as_tensor, rk4, wrap_angle


@dataclasses.dataclass(frozen=True)
class Pendulum(System):
    """A DC-motor-driven pendulum that must be swung up and balanced upright.

    - State ``[theta, theta_dot]``: angle in rad (0 upright, wrapped to [-pi, pi)) and
      angular velocity in rad/s, saturated to ``[-max_speed, max_speed]``.
    - Action ``[voltage]`` in V, clipped to ``[-max_voltage, max_voltage]``.
    - Dynamics ``J theta_dd = m g l sin(theta) - (b + K^2/R) theta_dot + (K/R) u``,
      RK4 with ``substeps`` steps over ``dt``.
    - Reward ``-(5 theta^2 + 0.1 theta_dot^2 + u^2)`` of the current state and action.
    - Start: hanging down at rest ``[pi, 0]`` (stored as ``-pi`` after wrapping).
      ``max_voltage`` is too small to swing up in one go: the policy must pump.
    """

    name = "pendulum"
    state_names = ("theta", "theta_dot")
    action_names = ("voltage",)
    state_units = ("rad", "rad/s")
    action_units = ("V",)
    periodic = (True, False)
    goal = (0.0, 0.0)
    error_dims = (0,)
    success_tolerance = 0.1  # rad

    dt: float = 0.05  # s
    gamma: float = 0.98
    J: float = 1.91e-4  # kg m^2, inertia
    m: float = 0.055  # kg, mass
    g: float = 9.81  # m/s^2
    l: float = 0.042  # m, centre of mass distance
    b: float = 3e-6  # N m s/rad, viscous friction
    K: float = 0.0536  # N m/A, motor constant
    R: float = 9.5  # Ohm, armature resistance
    max_voltage: float = 3.0  # V
    max_speed: float = 15 * math.pi  # rad/s
    # 20 RK4 substeps (h = 2.5 ms): one step agrees with a DOP853 reference to < 1e-6 and
    # the undamped energy drifts < 1e-6 of m g l over 10 s; 5 substeps gave 1e-5 / 1e-4.
    substeps: int = 20

    def state_bounds(self):
        return as_tensor([-math.pi, -self.max_speed]), as_tensor([math.pi, self.max_speed])

    def action_bounds(self):
        return as_tensor([-self.max_voltage]), as_tensor([self.max_voltage])

    def discrete_actions(self):
        # Five levels, not three: one full-voltage step changes theta_dot by ~4.4 rad/s, so
        # with {-3, 0, 3} the discrete policy's limit cycle at upright measures ~0.24 rad
        # (100x101 grid), while {-3, -1, 0, 1, 3} holds |theta| < 0.1 rad.
        v = self.max_voltage
        return [[-v, -v / 3, 0.0, v / 3, v]]

    def canonical_start(self):
        return as_tensor([-math.pi, 0.0])

    def initial_state_box(self):
        # any angle, moderate speed: every start is a swing-up or a catch
        return as_tensor([-math.pi, -2 * math.pi]), as_tensor([math.pi, 2 * math.pi])

    def derivative(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Continuous-time ``dx/dt`` (unsaturated)."""
        theta, omega = x[:, 0], x[:, 1]
        acc = (
            self.m * self.g * self.l * torch.sin(theta)
            - (self.b + self.K**2 / self.R) * omega
            + (self.K / self.R) * u[:, 0]
        ) / self.J
        return torch.stack([omega, acc], dim=1)

    def energy(self, x: torch.Tensor) -> torch.Tensor:
        """Mechanical energy in J (potential zero at the pivot height)."""
        return 0.5 * self.J * x[:, 1] ** 2 + self.m * self.g * self.l * torch.cos(x[:, 0])

    def step(self, x, u):
        x, u = self.as_batch(x, u)
        x = rk4(self.derivative, x, u, self.dt, self.substeps)
        return torch.stack(
            [wrap_angle(x[:, 0]), x[:, 1].clamp(-self.max_speed, self.max_speed)], dim=1
        )

    def lqr_anchor(self) -> str | None:
        return None  # upright is an equilibrium at u = 0 and the reward is quadratic

    def reward(self, x, u, x_next=None):
        u = self.clip_action(u)
        return -(5.0 * wrap_angle(x[:, 0]) ** 2 + 0.1 * x[:, 1] ** 2 + u[:, 0] ** 2)
