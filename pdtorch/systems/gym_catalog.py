"""How each pdtorch system meets Gymnasium: one :class:`GymSystem` record per system.

A record names the system's own Gymnasium id (and so its environment class in
:mod:`pdtorch.gym.envs`) and, for the mirrors of Gymnasium's environments, the environment
it copies and how that environment's observations map to the system's state. This module
does not import gymnasium, and sits with the systems (below the config): config checks look
environments up here. :mod:`pdtorch.gym` re-exports its names.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from .. import systems


def identity_observation(obs: np.ndarray) -> np.ndarray:
    """The observation is the state (``MountainCarContinuous-v0``, the pdtorch environments)."""
    return obs


def pendulum_observation_to_state(obs: np.ndarray) -> np.ndarray:
    """Pendulum-v1 observations ``(cos theta, sin theta, theta_dot)`` -> ``[theta, theta_dot]``."""
    return np.stack([np.arctan2(obs[:, 1], obs[:, 0]), obs[:, 2]], axis=1)


@dataclasses.dataclass(frozen=True)
class GymSystem:
    """The Gymnasium side of pdtorch system ``system``."""

    system: str  # name in pdtorch.systems.REGISTRY
    env_id: str  # its own Gymnasium id, "pdtorch/<Name>-v0"
    mirrors: str | None = None  # the Gymnasium environment whose dynamics and rewards it copies
    # maps observations (B, obs_dim) of `mirrors` to states (B, n); own observations are states
    observation_to_state: Callable[[np.ndarray], np.ndarray] = identity_observation

    @property
    def class_name(self) -> str:
        """Its class in :mod:`pdtorch.gym.envs`: ``pdtorch/<Name>-v0`` -> ``<Name>Env``."""
        return self.env_id.split("/", 1)[1].rsplit("-v", 1)[0] + "Env"


RECORDS: tuple[GymSystem, ...] = (
    GymSystem("pendulum", "pdtorch/PendulumSwingUp-v0"),
    GymSystem("double_pendulum", "pdtorch/DoublePendulumSwingUp-v0"),
    GymSystem("mountain_car_3d", "pdtorch/MountainCar3D-v0"),
    GymSystem("magman", "pdtorch/Magman-v0"),
    GymSystem(
        "gym_pendulum",
        "pdtorch/GymPendulum-v0",
        mirrors="Pendulum-v1",
        observation_to_state=pendulum_observation_to_state,
    ),
    GymSystem(
        "gym_mountain_car",
        "pdtorch/GymMountainCarContinuous-v0",
        mirrors="MountainCarContinuous-v0",
    ),
)
_BY_SYSTEM = {r.system: r for r in RECORDS}


def record(system: str) -> GymSystem:
    """The record of ``system``; a system without one gets ``pdtorch/<CamelCase>-v0``."""
    if system not in systems.REGISTRY:
        raise ValueError(f"unknown system {system!r}; valid systems: {', '.join(systems.names())}")
    if system in _BY_SYSTEM:
        return _BY_SYSTEM[system]
    camel = "".join(p.capitalize() for p in system.split("_"))
    return GymSystem(system, f"pdtorch/{camel}-v0")


def records() -> list[GymSystem]:
    """One record per registered system (registry order)."""
    return [record(name) for name in systems.names()]


def lookup_env(env_id: str) -> GymSystem:
    """The record of the system that drives Gymnasium environment ``env_id``.

    ``env_id`` is a pdtorch environment or a Gymnasium environment that a system mirrors;
    any other id raises ``ValueError`` naming the valid ones.
    """
    for rec in records():
        if env_id in (rec.env_id, rec.mirrors):
            return rec
    mirrored = [r.mirrors for r in records() if r.mirrors]
    raise ValueError(
        f"{env_id!r} has no pdtorch system behind it; valid: {', '.join(mirrored)} "
        f"(mirrored) or {', '.join(r.env_id for r in records())}"
    )


def reference_returns():
    """Published returns for comparison (a DataFrame): RL Baselines3 Zoo, deterministic evaluation.

    ``std_return`` is NaN where the benchmark table was quoted without it.
    """
    import pandas as pd

    nan = float("nan")
    rows = [
        ("Pendulum-v1", "TD3", -151.9, 90.2),
        ("Pendulum-v1", "DDPG", -152.1, nan),
        ("Pendulum-v1", "SAC", -157.0, nan),
        ("Pendulum-v1", "PPO", -172.2, nan),
        ("MountainCarContinuous-v0", "ARS", 96.67, 0.78),
        ("MountainCarContinuous-v0", "SAC", 94.68, nan),
        ("MountainCarContinuous-v0", "TD3", 93.48, nan),
    ]
    df = pd.DataFrame(rows, columns=["env_id", "algorithm", "mean_return", "std_return"])
    df["source"] = "RL Baselines3 Zoo benchmark (deterministic evaluation)"
    return df
