"""``action = agent(observation)``: a V-function and a derivation method as a Gymnasium policy."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from pdtorch.derivation.base import Method, make_objective
from pdtorch.systems.base import DTYPE
from pdtorch.vfunction import VFunction

from ..systems.gym_catalog import identity_observation, lookup_env


class Agent:
    """``action = agent(observation)``: a derivation method applied to G of a V-function.

    Observations are NumPy arrays, one ``(obs_dim,)`` or a batch ``(B, obs_dim)``; one
    ``derive`` call serves the whole batch. Actions come back as float32 ``(m,)`` or
    ``(B, m)``, clipped into the action bounds. A non-finite observation (or the state it
    maps to) raises ``ValueError``.
    """

    def __init__(
        self,
        vfunction: VFunction,
        method: Method,
        *,
        observation_to_state: Callable[[np.ndarray], np.ndarray] = identity_observation,
    ):
        self.vfunction = vfunction
        self.method = method
        self.objective = make_objective(vfunction)
        self.observation_to_state = observation_to_state
        low, high = vfunction.system.action_bounds()
        self.low = low.numpy().astype(np.float32)
        self.high = high.numpy().astype(np.float32)
        self.evaluations = 0  # model evaluations of G, summed over all decisions

    @classmethod
    def for_env(cls, env_id: str, vfunction: VFunction, method: Method) -> Agent:
        """An agent for Gymnasium environment ``env_id`` (a mirrored or a pdtorch one).

        Checks that ``vfunction`` is of the system behind ``env_id`` and maps the
        environment's observations to that system's state.
        """
        rec = lookup_env(env_id)
        if vfunction.system.name != rec.system:
            raise ValueError(
                f"{env_id} needs a V-function of system {rec.system!r}, "
                f"got one of {vfunction.system.name!r}"
            )
        to_state = rec.observation_to_state if env_id == rec.mirrors else identity_observation
        return cls(vfunction, method, observation_to_state=to_state)

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs.reshape(1, -1) if single else obs
        if batch.ndim != 2:
            raise ValueError(f"observations must be (obs_dim,) or (B, obs_dim), got {obs.shape}")
        _check_finite(batch, "observation")
        state = self.observation_to_state(batch)
        n = self.vfunction.system.state_dim
        if state.ndim != 2 or state.shape[1] != n:
            raise ValueError(
                f"observations of shape {obs.shape} map to states of shape {state.shape}, "
                f"but {self.vfunction.system.name} has dimension {n}"
            )
        _check_finite(state, "state")
        # no torch.no_grad(): some methods (gradient, chebyshev) differentiate G in u
        d = self.method.derive(self.objective, torch.as_tensor(state, dtype=DTYPE))
        self.evaluations += d.evaluations * batch.shape[0]  # d.evaluations is per state
        actions = np.clip(d.actions.detach().numpy().astype(np.float32), self.low, self.high)
        return actions[0] if single else actions


def _check_finite(values: np.ndarray, what: str) -> None:
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        raise ValueError(
            f"non-finite {what} in row(s) {rows[:5].tolist()}: {values[rows[0]].tolist()}; "
            f"the agent needs finite {what}s"
        )
