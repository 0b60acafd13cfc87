"""pdtorch systems as Gymnasium environments, registered as Gymnasium registers its own.

One class per system (``PendulumSwingUpEnv`` ...), each a :class:`SystemEnv` naming its
system; each class's docstring is written from its system in the layout of Gymnasium's
classic-control environments (``help(pdtorch.gym.envs.PendulumSwingUpEnv)``). Importing this
module registers every system (:func:`register_envs`) under its record's id with the time
limit ``system.horizon``; a system without a class here is registered as :class:`SystemEnv`
with ``kwargs={"system": name}``.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
import torch
from gymnasium import spaces

from pdtorch import systems
from pdtorch.systems.base import DTYPE, System

from ..systems.gym_catalog import GymSystem, records


def _box(low: torch.Tensor, high: torch.Tensor) -> spaces.Box:
    return spaces.Box(
        low=low.numpy().astype(np.float32), high=high.numpy().astype(np.float32), dtype=np.float32
    )


def _table(names: Sequence[str], low: torch.Tensor, high: torch.Tensor, label: str) -> str:
    rows = [f"| Num | {label} | Min | Max |", "|-----|------|-----|-----|"]
    rows += [
        f"| {i} | {n} | {float(lo):.4g} | {float(hi):.4g} |"
        for i, (n, lo, hi) in enumerate(zip(names, low, high, strict=True))
    ]
    return "\n".join(rows)


def env_doc(system: System) -> str:
    """A docstring for ``system``'s environment in the layout of Gymnasium's classic control."""
    desc = inspect.cleandoc(type(system).__doc__ or "")
    s_low, s_high = system.state_bounds()
    a_low, a_high = system.action_bounds()
    i_low, i_high = system.initial_state_box()
    start = ", ".join(
        f"{n} in [{float(lo):.4g}, {float(hi):.4g}]"
        for n, lo, hi in zip(system.state_names, i_low, i_high, strict=True)
    )
    end = (
        "1. Termination: the next state is terminal (``system.terminal``).\n"
        if system.has_terminal_states
        else "1. Termination: never (the system has no terminal states).\n"
    )
    return f"""pdtorch system ``{system.name}`` as a Gymnasium environment.

## Description

{desc}

## Action Space

A float32 ``Box`` of shape ({system.action_dim},), clipped by the dynamics:

{_table(system.action_names, a_low, a_high, "Action")}

## Observation Space

The state as a float32 ``Box`` of shape ({system.state_dim},):

{_table(system.state_names, s_low, s_high, "Observation")}

## Rewards

The system's reward ``r(x, u, x')`` of each transition (see Description), summed
undiscounted by Gymnasium; the V-function discounts with ``gamma = {system.gamma}``.

## Starting State

Uniform: {start}; or ``reset(options={{"state": x}})``.

## Episode End

{end}2. Truncation: after {system.horizon} steps (``system.horizon``).
"""


class SystemEnv(gymnasium.Env):
    """A pdtorch system as a Gymnasium environment (see the per-system subclasses' docs).

    Observations are the state as float32 (the environment integrates in float64 and keeps
    the exact state in ``self.state``); actions are float32 Boxes of the system's bounds,
    clipped by the system. ``reset(options={"state": x})`` starts from a given state.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    system_name: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.system_name:
            cls.__doc__ = env_doc(systems.make(cls.system_name))

    def __init__(self, system: str | None = None, render_mode: str | None = None, **params):
        name = system or self.system_name
        if not name:
            raise ValueError("SystemEnv needs a system name, e.g. SystemEnv('pendulum')")
        if render_mode is not None:
            raise ValueError(f"{name}: rendering is not supported, got render_mode={render_mode!r}")
        self.render_mode = None
        self.system: System = systems.make(name, **params)
        self.observation_space = _box(*self.system.state_bounds())
        self.action_space = _box(*self.system.action_bounds())
        self.state: torch.Tensor | None = None  # (1, n) float64

    def _obs(self) -> np.ndarray:
        obs = self.state[0].numpy().astype(np.float32)
        # float32 rounding is monotonic, so this only guards the observation space
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "state" in options:
            x = np.asarray(options["state"], dtype=np.float64).reshape(-1)
            if x.shape != (self.system.state_dim,) or not np.isfinite(x).all():
                raise ValueError(
                    f"{self.system.name}: options['state'] must be {self.system.state_dim} finite "
                    f"numbers ({', '.join(self.system.state_names)}), got {options['state']!r}"
                )
        else:
            low, high = self.system.initial_state_box()
            x = self.np_random.uniform(low.numpy(), high.numpy())
        self.state = torch.as_tensor(x, dtype=DTYPE).reshape(1, -1)
        return self._obs(), {}

    def step(self, action):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        u = torch.as_tensor(np.asarray(action, dtype=np.float64)).reshape(1, -1)
        x_next, reward, done = self.system.transition(self.state, u)
        self.state = x_next
        return self._obs(), float(reward[0]), bool(done[0]), False, {}


class PendulumSwingUpEnv(SystemEnv):
    system_name = "pendulum"


class DoublePendulumSwingUpEnv(SystemEnv):
    system_name = "double_pendulum"


class MountainCar3DEnv(SystemEnv):
    system_name = "mountain_car_3d"


class MagmanEnv(SystemEnv):
    # gymnasium.make("pdtorch/Magman-v0", n_coils=2): the spaces follow the system's params
    system_name = "magman"


class GymPendulumEnv(SystemEnv):
    system_name = "gym_pendulum"


class GymMountainCarContinuousEnv(SystemEnv):
    system_name = "gym_mountain_car"


def _register(rec: GymSystem) -> None:
    kwargs = {}
    if rec.class_name in globals():
        entry_point = f"{__name__}:{rec.class_name}"
    else:  # a system added without a class here: the generic environment
        entry_point, kwargs = f"{__name__}:SystemEnv", {"system": rec.system}
    gymnasium.register(
        id=rec.env_id,
        entry_point=entry_point,
        max_episode_steps=systems.REGISTRY[rec.system].horizon,
        kwargs=kwargs,
    )


def register_envs() -> list[str]:
    """Register every pdtorch system with Gymnasium (idempotent); returns the ids."""
    for rec in records():
        if rec.env_id not in gymnasium.registry:
            _register(rec)
    return [rec.env_id for rec in records()]


register_envs()
