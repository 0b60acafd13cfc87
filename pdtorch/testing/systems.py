"""Systems with exact solutions, for tests of the LQR and the gain fit."""

from __future__ import annotations

import dataclasses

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
