"""Gymnasium's ``MountainCarContinuous-v0``, mirrored exactly as a batched torch system."""

from __future__ import annotations

import dataclasses

import torch

from .base import System, as_tensor


@dataclasses.dataclass(frozen=True)
class GymMountainCar(System):
    """The continuous mountain car of Gymnasium's ``MountainCarContinuous-v0``.

    Mirrors ``gymnasium/envs/classic_control/continuous_mountain_car.py`` (Gymnasium 1.x);
    Gymnasium rounds the state to float32 after every step, this mirror stays in float64.

    - State ``[position, velocity]``: position in ``[min_position, max_position]``,
      velocity (per step) in ``[-max_speed, max_speed]``; it is also the observation.
    - Action ``[force]``, clipped to ``[-1, 1]`` for the dynamics.
    - Dynamics, one map step: ``v <- clip(v + power u - 0.0025 cos(3 p))``,
      ``p <- clip(p + v)``, and the car stops (``v = 0``) when it sits on the left wall
      ``p = min_position`` moving left.
    - Reward ``-0.1 u^2`` (of the *unclipped* action, as Gymnasium does) plus ``+100`` on the
      step that reaches the goal; it depends on the next state.
    - Terminal: ``position >= goal_position`` and ``velocity >= goal_velocity``; the episode
      ends there (an absorbing state: no future reward).
    - Start: Gymnasium draws the position uniform in [-0.6, -0.4] at rest; the canonical
      start is ``[-0.5, 0]``. Episodes are truncated after 999 steps.
    """

    name = "gym_mountain_car"
    state_names = ("position", "velocity")
    action_names = ("force",)
    state_units = ("", "1/step")
    action_units = ("",)
    time_unit = "step"
    periodic = (False, False)
    error_dims = (0,)
    success_tolerance = 0.05
    horizon = 999  # MountainCarContinuous-v0's time limit

    dt: float = 1.0  # one map step
    # The return is undiscounted over up to 999 steps and the cheapest way up is slow, so
    # gamma must be close to 1; tuned in the gym-eval experiments.
    gamma: float = 0.999
    power: float = 0.0015  # velocity gain per unit force
    gravity: float = 0.0025  # slope coefficient
    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.45
    goal_velocity: float = 0.0
    goal_reward: float = 100.0
    action_cost: float = 0.1  # per unit force squared

    @property
    def goal(self) -> tuple[float, ...]:
        """The slowest state that ends the episode: the grid centre and the success test."""
        return (self.goal_position, self.goal_velocity)

    def state_bounds(self):
        return (
            as_tensor([self.min_position, -self.max_speed]),
            as_tensor([self.max_position, self.max_speed]),
        )

    def action_bounds(self):
        return as_tensor([-1.0]), as_tensor([1.0])

    def discrete_actions(self):
        # small forces matter: the cheapest swing-up pumps gently (cost 0.1 u^2 per step)
        return [[-1.0, -0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5, 1.0]]

    def canonical_start(self):
        return as_tensor([-0.5, 0.0])

    def initial_state_box(self):
        # Gymnasium's reset distribution
        return as_tensor([-0.6, 0.0]), as_tensor([-0.4, 0.0])

    def step(self, x, u):
        x, u = self.as_batch(x, u)
        pos, vel = x[:, 0], x[:, 1]
        vel = (vel + self.power * u[:, 0] - self.gravity * torch.cos(3 * pos)).clamp(
            -self.max_speed, self.max_speed
        )
        pos = (pos + vel).clamp(self.min_position, self.max_position)
        vel = torch.where((pos == self.min_position) & (vel < 0), torch.zeros_like(vel), vel)
        return torch.stack([pos, vel], dim=1)

    def terminal(self, x):
        return (x[:, 0] >= self.goal_position) & (x[:, 1] >= self.goal_velocity)

    def lqr_anchor(self) -> str | None:
        return "its goal is a terminal region with a bonus: no equilibrium to linearise about"

    def reward(self, x, u, x_next=None):
        if x_next is None:
            x_next = self.step(x, u)
        bonus = torch.where(self.terminal(x_next), self.goal_reward, 0.0).to(x.dtype)
        return bonus - self.action_cost * u[:, 0].to(x.dtype) ** 2
