"""2-DOF double pendulum swing-up, both joints actuated."""

from __future__ import annotations

import dataclasses
import math

import torch

from .base import System, as_tensor, rk4, wrap_angle


@dataclasses.dataclass(frozen=True)
class DoublePendulum(System):
    """A two-link arm in the vertical plane to be swung up and balanced with both links upright.

    - State ``[theta1, theta1_dot, theta2, theta2_dot]``: theta1 is link 1's angle from
      upright, theta2 link 2's angle relative to link 1 (rad, wrapped to [-pi, pi));
      velocities in rad/s saturated to ``[-max_speed, max_speed]``.
    - Action ``[tau1, tau2]`` in N m, clipped to ``[-max_tau1, max_tau1] x [-max_tau2, max_tau2]``.
    - Dynamics ``M(theta) theta_dd + C(theta, theta_dot) theta_dot + G(theta) = u`` of two
      uniform links (centre of mass at ``l_i / 2``, inertia ``m_i l_i^2 / 3`` about its
      joint) with viscous joint damping ``b_i`` (in ``C``):
      ``M = [[p1 + p2 + 2 p3 cos theta2, p2 + p3 cos theta2], [p2 + p3 cos theta2, p2]]``,
      ``G = -[g1 sin theta1 + g2 sin(theta1 + theta2), g2 sin(theta1 + theta2)]``, the
      constants ``p1 .. g2`` from :attr:`coefficients`; RK4 with ``substeps`` steps over ``dt``.
    - Reward ``-(theta1^2 + 0.05 theta1_dot^2 + theta2^2 + 0.05 theta2_dot^2
      + action_cost (tau1^2 + tau2^2))`` (the paper's: ``action_cost = 0``).
    - Start: hanging down at rest, ``theta1 = pi`` (stored as ``-pi``), ``theta2 = 0``.
    """

    name = "double_pendulum"
    state_names = ("theta1", "theta1_dot", "theta2", "theta2_dot")
    action_names = ("tau1", "tau2")
    state_units = ("rad", "rad/s", "rad", "rad/s")
    action_units = ("N m", "N m")
    periodic = (True, False, True, False)
    goal = (0.0, 0.0, 0.0, 0.0)
    error_dims = (0, 2)
    success_tolerance = 0.1  # rad

    dt: float = 0.05  # s
    gamma: float = 0.98
    l1: float = 0.4  # m, link lengths
    l2: float = 0.4  # m
    m1: float = 1.25  # kg, link masses
    m2: float = 0.8  # kg
    b1: float = 0.08  # kg/s, joint damping
    b2: float = 0.02  # kg/s
    g: float = 9.81  # m/s^2
    max_tau1: float = 3.0  # N m
    max_tau2: float = 1.0  # N m
    max_speed: float = 2 * math.pi  # rad/s
    substeps: int = 5
    action_cost: float = 0.0  # 1/(N m)^2, weight of the quadratic action cost in the reward

    # Derived inertial parameters (c_i = l_i / 2, I_i = m_i l_i^2 / 3).
    @property
    def coefficients(self) -> tuple[float, float, float, float, float]:
        c1, c2 = self.l1 / 2, self.l2 / 2
        i1, i2 = self.m1 * self.l1**2 / 3, self.m2 * self.l2**2 / 3
        p1 = self.m1 * c1**2 + self.m2 * self.l1**2 + i1
        p2 = self.m2 * c2**2 + i2
        p3 = self.m2 * self.l1 * c2
        g1 = (self.m1 * c1 + self.m2 * self.l1) * self.g
        g2 = self.m2 * c2 * self.g
        return p1, p2, p3, g1, g2

    def state_bounds(self):
        s = self.max_speed
        return as_tensor([-math.pi, -s, -math.pi, -s]), as_tensor([math.pi, s, math.pi, s])

    def action_bounds(self):
        return as_tensor([-self.max_tau1, -self.max_tau2]), as_tensor(
            [self.max_tau1, self.max_tau2]
        )

    def discrete_actions(self):
        return [[-self.max_tau1, 0.0, self.max_tau1], [-self.max_tau2, 0.0, self.max_tau2]]

    def canonical_start(self):
        return as_tensor([-math.pi, 0.0, 0.0, 0.0])

    def initial_state_box(self):
        # any configuration, nearly at rest
        return as_tensor([-math.pi, -1.0, -math.pi, -1.0]), as_tensor([math.pi, 1.0, math.pi, 1.0])

    def derivative(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Continuous-time ``dx/dt`` (unsaturated), solving the 2x2 mass matrix in closed form."""
        p1, p2, p3, g1, g2 = self.coefficients
        th1, w1, th2, w2 = x.unbind(1)
        c, s = torch.cos(th2), torch.sin(th2)
        m11 = p1 + p2 + 2 * p3 * c
        m12 = p2 + p3 * c
        m22 = torch.full_like(c, p2)
        # rhs = u - C theta_dot - G
        h1 = (self.b1 - p3 * w2 * s) * w1 - p3 * (w1 + w2) * s * w2
        h2 = p3 * w1 * s * w1 + self.b2 * w2
        s12 = torch.sin(th1 + th2)
        gg1 = -g1 * torch.sin(th1) - g2 * s12
        gg2 = -g2 * s12
        r1 = u[:, 0] - h1 - gg1
        r2 = u[:, 1] - h2 - gg2
        det = m11 * m22 - m12 * m12
        a1 = (m22 * r1 - m12 * r2) / det
        a2 = (m11 * r2 - m12 * r1) / det
        return torch.stack([w1, a1, w2, a2], dim=1)

    def energy(self, x: torch.Tensor) -> torch.Tensor:
        """Mechanical energy in J: kinetic ``0.5 w^T M w`` plus potential (zero at the pivot)."""
        p1, p2, p3, g1, g2 = self.coefficients
        th1, w1, th2, w2 = x.unbind(1)
        c = torch.cos(th2)
        kinetic = 0.5 * ((p1 + p2 + 2 * p3 * c) * w1**2 + 2 * (p2 + p3 * c) * w1 * w2 + p2 * w2**2)
        return kinetic + g1 * torch.cos(th1) + g2 * torch.cos(th1 + th2)

    def step(self, x, u):
        x, u = self.as_batch(x, u)
        x = rk4(self.derivative, x, u, self.dt, self.substeps)
        s = self.max_speed
        return torch.stack(
            [wrap_angle(x[:, 0]), x[:, 1].clamp(-s, s), wrap_angle(x[:, 2]), x[:, 3].clamp(-s, s)],
            dim=1,
        )

    def __post_init__(self):
        if not (math.isfinite(self.action_cost) and self.action_cost >= 0):
            raise ValueError(f"action_cost must be finite and >= 0, got {self.action_cost}")

    def lqr_anchor(self) -> str | None:
        return None  # both links upright: an equilibrium at u = 0, the reward quadratic

    def reward(self, x, u, x_next=None):
        th1, th2 = wrap_angle(x[:, 0]), wrap_angle(x[:, 2])
        cost = th1**2 + 0.05 * x[:, 1] ** 2 + th2**2 + 0.05 * x[:, 3] ** 2
        if self.action_cost:  # the paper's reward has no action term: keep it bit for bit
            u = self.clip_action(u)
            cost = cost + self.action_cost * (u**2).sum(dim=1)
        return -cost
