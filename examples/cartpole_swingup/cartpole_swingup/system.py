"""The cart-pole swing-up: a pole hinged on a cart on a finite track, swung up and balanced."""

from __future__ import annotations

import dataclasses
import math

import torch

from pdtorch.systems.base import System, as_tensor, wrap_angle


@dataclasses.dataclass(frozen=True)
class CartPoleSwingUp(System):
    """Swing the pole up from hanging and balance it upright over the middle of the track.

    The constants are the standard cart-pole's (Barto, Sutton & Anderson 1983, "Neuronlike
    adaptive elements that can solve difficult learning control problems"; the same values as
    Gymnasium's ``CartPole-v1``): g = 9.8 m/s², cart mass 1.0 kg, pole mass 0.1 kg, pole
    half-length 0.5 m, force ±10 N, track ±2.4 m. Frictionless, with the pole a uniform rod
    (inertia about its centre m l²/3):

        θ̈ = (g sin θ − cos θ (F + m_p l θ̇² sin θ)/M) / (l (4/3 − m_p cos² θ / M))
        ẍ = (F + m_p l (θ̇² sin θ − θ̈ cos θ)) / M,    M = m_c + m_p

    - State ``[x, x_dot, theta, theta_dot]``: cart position (m) and velocity (m/s), pole
      angle (rad, 0 upright, wrapped to [-pi, pi)) and angular velocity (rad/s); the
      velocities are saturated to their bounds.
    - Action ``[force]`` in N on the cart, clipped to ``[-max_force, max_force]``.
    - The track ends at ``±track``: a cart that reaches an end while moving outward is stopped
      there (position held at the end, its velocity zeroed, after every RK4 substep), not
      merely clamped; the pole keeps its own motion (an inelastic end stop).
    - Hitting an end stop is a crash: a state with the cart at an end is terminal (the
      episode ends, no future value), and the transition into it costs :meth:`crash_cost`,
      the worst per-step cost held forever, so that crashing never beats going on.
    - Reward ``-(theta² + 0.1 theta_dot² + 0.5 x² + 0.1 x_dot² + 0.001 force²)``: quadratic,
      so the upright equilibrium is an LQR anchor (the crash is far from it).
    - Start: hanging down at rest in the middle of the track, ``[0, 0, pi, 0]`` (stored as
      ``-pi``).
    - Time in seconds (``dt`` s a step); an episode of the task lasts ``horizon`` = 300 steps,
      15 s: the swing-up, then the balance.
    """

    name = "cartpole_swingup"
    state_names = ("x", "x_dot", "theta", "theta_dot")
    action_names = ("force",)
    state_units = ("m", "m/s", "rad", "rad/s")  # the figures' axis labels carry them
    action_units = ("N",)
    periodic = (False, False, True, False)
    goal = (0.0, 0.0, 0.0, 0.0)
    error_dims = (0, 2)
    success_tolerance = 0.2  # m and rad together (Euclidean)
    time_unit = "s"  # a sampled continuous model: dt is in seconds
    horizon = 300  # steps: 15 s at dt = 0.05

    dt: float = 0.05  # s
    gamma: float = 0.98
    g: float = 9.8  # m/s^2
    cart_mass: float = 1.0  # kg
    pole_mass: float = 0.1  # kg
    half_length: float = 0.5  # m, pivot to the pole's centre of mass
    max_force: float = 10.0  # N
    track: float = 2.4  # m, half the track length
    max_speed: float = 5.0  # m/s, cart
    max_angular_speed: float = 3 * math.pi  # rad/s, pole
    substeps: int = 5  # RK4 steps per dt (h = 10 ms)

    def state_bounds(self):
        return (
            as_tensor([-self.track, -self.max_speed, -math.pi, -self.max_angular_speed]),
            as_tensor([self.track, self.max_speed, math.pi, self.max_angular_speed]),
        )

    def action_bounds(self):
        return as_tensor([-self.max_force]), as_tensor([self.max_force])

    def discrete_actions(self):
        f = self.max_force
        return [[-f, 0.0, f]]

    def canonical_start(self):
        return as_tensor([0.0, 0.0, -math.pi, 0.0])

    def initial_state_box(self):
        return (
            as_tensor([-1.0, -0.5, -math.pi, -1.0]),
            as_tensor([1.0, 0.5, math.pi, 1.0]),
        )

    def derivative(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Continuous-time ``dx/dt`` of the frictionless cart-pole (no track ends)."""
        total = self.cart_mass + self.pole_mass
        pl = self.pole_mass * self.half_length
        v, theta, omega = x[:, 1], x[:, 2], x[:, 3]
        sin, cos = torch.sin(theta), torch.cos(theta)
        temp = (u[:, 0] + pl * omega**2 * sin) / total
        alpha = (self.g * sin - cos * temp) / (
            self.half_length * (4.0 / 3.0 - self.pole_mass * cos**2 / total)
        )
        acc = temp - pl * alpha * cos / total
        return torch.stack([v, acc, omega, alpha], dim=1)

    def stop_at_track_ends(self, x: torch.Tensor) -> torch.Tensor:
        """Hold a cart that reached an end of the track there, its outward velocity zeroed."""
        pos, vel = x[:, 0], x[:, 1]
        hit = ((pos <= -self.track) & (vel < 0)) | ((pos >= self.track) & (vel > 0))
        pos = pos.clamp(-self.track, self.track)
        vel = torch.where(hit, torch.zeros_like(vel), vel)
        return torch.stack([pos, vel, x[:, 2], x[:, 3]], dim=1)

    def step(self, x, u):
        x, u = self.as_batch(x, u)  # (B, 4) and (B, 1) checked, the force clipped
        h = self.dt / self.substeps
        for _ in range(self.substeps):  # the end stop acts within the step, not only after it
            k1 = self.derivative(x, u)
            k2 = self.derivative(x + 0.5 * h * k1, u)
            k3 = self.derivative(x + 0.5 * h * k2, u)
            k4 = self.derivative(x + h * k3, u)
            x = self.stop_at_track_ends(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        return torch.stack(
            [
                x[:, 0],
                x[:, 1].clamp(-self.max_speed, self.max_speed),
                wrap_angle(x[:, 2]),
                x[:, 3].clamp(-self.max_angular_speed, self.max_angular_speed),
            ],
            dim=1,
        )

    def lqr_anchor(self) -> str | None:
        return None  # has one: upright is an equilibrium at force 0 and the reward is quadratic

    def terminal(self, x: torch.Tensor) -> torch.Tensor:
        """The cart at an end of the track (where the end stop holds it): a crash."""
        return x[:, 0].abs() >= self.track

    def crash_cost(self) -> float:
        """The largest per-step cost on the state and action boxes, held forever
        (``/ (1 - gamma)``): no continuation costs more, so a crash never pays."""
        worst = (
            math.pi**2
            + 0.1 * self.max_angular_speed**2
            + 0.5 * self.track**2
            + 0.1 * self.max_speed**2
            + 0.001 * self.max_force**2
        )
        return worst / (1.0 - self.gamma)

    def reward(self, x, u, x_next=None):
        u = self.clip_action(u)  # the force applied, as in step: a larger request costs no more
        if x_next is None:
            x_next = self.step(x, u)
        crash = self.terminal(x_next).to(x.dtype) * self.crash_cost()
        return -(
            wrap_angle(x[:, 2]) ** 2
            + 0.1 * x[:, 3] ** 2
            + 0.5 * x[:, 0] ** 2
            + 0.1 * x[:, 1] ** 2
            + 0.001 * u[:, 0] ** 2
            + crash
        )
