"""Systems with exact solutions, for tests of the LQR, the gain fit and the reference optimum."""

from __future__ import annotations

import dataclasses

import torch

from ..systems.base import System, as_tensor


@dataclasses.dataclass(frozen=True)
class ScalarLinear(System):
    """x' = a x + b u, r = -(q x^2 + rho u^2): the scalar LQR has a closed form.

    Not registered: tests build it directly. Its goal 0 is an LQR anchor.
    """

    name = "scalar_linear"
    state_names = ("x",)
    action_names = ("u",)
    periodic = (False,)
    goal = (0.0,)
    error_dims = (0,)
    a: float = 1.1
    b: float = 0.5
    q: float = 2.0
    rho: float = 0.3
    gamma: float = 0.9

    def state_bounds(self):
        return as_tensor([-10.0]), as_tensor([10.0])

    def action_bounds(self):
        return as_tensor([-5.0]), as_tensor([5.0])

    def discrete_actions(self):  # not used by the LQR; the model interface requires them
        return [[-5.0, 0.0, 5.0]]

    def canonical_start(self):
        return as_tensor([1.0])

    def step(self, x, u):
        return self.a * x + self.b * u

    def reward(self, x, u, x_next=None):
        return -(self.q * x[:, 0] ** 2 + self.rho * u[:, 0] ** 2)

    def lqr_anchor(self):
        return None


@dataclasses.dataclass(frozen=True)
class ScalarLinearPlanar(System):
    """The scalar LQ system ``x' = a x + b u`` beside a passive, decoupled state ``y' = c y``:
    ``r = -(q x^2 + q_y y^2 + rho u^2)``. A 2-D state (what a reference needs) whose optimum
    is the scalar discounted LQR in ``x`` plus ``-q_y y^2 / (1 - gamma c^2)`` in ``y``.

    Not registered: tests build it directly.
    """

    name = "scalar_linear_planar"
    state_names = ("x", "y")
    action_names = ("u",)
    periodic = (False, False)
    goal = (0.0, 0.0)
    error_dims = (0, 1)
    a: float = 1.05
    b: float = 0.5
    c: float = 0.5
    q: float = 1.0
    q_y: float = 0.5
    rho: float = 0.5
    gamma: float = 0.9
    bound: float = 3.0

    def state_bounds(self):
        return as_tensor([-self.bound, -self.bound]), as_tensor([self.bound, self.bound])

    def action_bounds(self):
        return as_tensor([-3.0]), as_tensor([3.0])

    def discrete_actions(self):
        return [[-3.0, 0.0, 3.0]]

    def canonical_start(self):
        return as_tensor([1.0, 1.0])

    def initial_state_box(self):
        return as_tensor([-1.0, -1.0]), as_tensor([1.0, 1.0])

    def step(self, x, u):
        x, u = self._as_batch(x, u)
        return torch.stack([self.a * x[:, 0] + self.b * u[:, 0], self.c * x[:, 1]], dim=1)

    def reward(self, x, u, x_next=None):
        u = self.clip_action(u)
        return -(self.q * x[:, 0] ** 2 + self.q_y * x[:, 1] ** 2 + self.rho * u[:, 0] ** 2)

    def lqr_anchor(self):
        return None


@dataclasses.dataclass(frozen=True)
class MinimumTimeDoubleIntegrator(System):
    """``p'' = u``, ``|u| <= 1``, integrated exactly over ``dt``; reward ``-1`` per step until
    the state enters the target box ``|p|, |v| <= target`` (absorbing). Maximising the
    discounted return is minimising the time to the target, whose optimum is bang-bang in
    closed form: ``u = -sign(s)`` with the switching function ``s = p + v |v| / 2``.

    Not registered: tests build it directly.
    """

    name = "min_time_double_integrator"
    state_names = ("p", "v")
    action_names = ("u",)
    periodic = (False, False)
    goal = (0.0, 0.0)
    error_dims = (0, 1)
    dt: float = 0.05
    gamma: float = 0.99
    target: float = 0.05
    bound: float = 1.5

    def state_bounds(self):
        return as_tensor([-self.bound, -self.bound]), as_tensor([self.bound, self.bound])

    def action_bounds(self):
        return as_tensor([-1.0]), as_tensor([1.0])

    def discrete_actions(self):
        return [[-1.0, 0.0, 1.0]]

    def canonical_start(self):
        return as_tensor([0.5, 0.0])

    def initial_state_box(self):
        return as_tensor([-0.6, -0.6]), as_tensor([0.6, 0.6])

    def step(self, x, u):
        x, u = self._as_batch(x, u)
        p, v, a, h = x[:, 0], x[:, 1], u[:, 0], self.dt
        nxt = torch.stack([p + v * h + 0.5 * a * h * h, v + a * h], dim=1)
        return nxt.clamp(-self.bound, self.bound)

    def reward(self, x, u, x_next=None):
        return -torch.ones(x.shape[0], dtype=x.dtype)

    def terminal(self, x):
        return (x[:, 0].abs() <= self.target) & (x[:, 1].abs() <= self.target)

    def switching(self, x: torch.Tensor) -> torch.Tensor:
        """The closed-form switching function ``s = p + v |v| / 2`` (``u* = -sign(s)``)."""
        return x[:, 0] + 0.5 * x[:, 1] * x[:, 1].abs()
