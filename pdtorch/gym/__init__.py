"""Gymnasium bridge: pdtorch systems as environments, a V-function agent, an external referee.

- :mod:`~pdtorch.systems.gym_catalog` (with the systems, below the config, which checks env
  ids with it): one :class:`GymSystem` record per system (its Gymnasium id, the Gymnasium
  environment it mirrors, the observation map); :func:`lookup_env`,
  :func:`reference_returns` (published returns for comparison).
- :mod:`~pdtorch.gym.envs`: the environments (``pdtorch/PendulumSwingUp-v0`` ...), registered
  by :func:`register_envs` (idempotent; importing ``pdtorch.gym.envs`` runs it).
- :mod:`~pdtorch.gym.agent`: :class:`Agent`, ``action = agent(obs)`` for any Gymnasium loop.
- :mod:`~pdtorch.gym.evaluate`: the gym-eval stage (``pdtorch gym-eval``) in Gymnasium's own
  ``Pendulum-v1`` and ``MountainCarContinuous-v0``.

``import pdtorch.gym`` loads only the catalog; the other names import their module (and
gymnasium) on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

from ..systems.gym_catalog import (
    RECORDS,
    GymSystem,
    identity_observation,
    lookup_env,
    pendulum_observation_to_state,
    record,
    records,
    reference_returns,
)

_LAZY = {
    "register_envs": "envs",
    "SystemEnv": "envs",
    "Agent": "agent",
    "EpisodeReturns": "evaluate",
    "run_episodes": "evaluate",
    "summarize_returns": "evaluate",
    "gym_eval": "evaluate",
    "register_cli": "evaluate",
}

__all__ = [
    "RECORDS",
    "GymSystem",
    "identity_observation",
    "lookup_env",
    "pendulum_observation_to_state",
    "record",
    "records",
    "reference_returns",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
