"""V-functions: the interface derivation and evaluation use, and the fuzzy V-function artifact.

:class:`ValueFunction` is what a policy derivation needs from a V-function, whatever
represents it; :class:`VFunction` (values at the cores of a fuzzy partition, with its
provenance) is the representation fuzzy V-iteration produces.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Protocol, runtime_checkable

import torch

from . import systems
from .fuzzy import FuzzyPartition
from .io import ArtifactError, load_artifact, save_artifact
from .systems.base import System


@runtime_checkable
class ValueFunction(Protocol):
    """A V-function ``V_hat`` of ``system``, as the derivation methods and the evaluation see it.

    - ``__call__(x)``: values ``(...)`` at states ``x`` ``(..., n)``, differentiable with
      respect to ``x`` (the gradient-based methods backpropagate through it);
    - ``system``: the model it was computed for (dynamics, rewards, bounds);
    - ``gamma``: the discount factor it was computed with;
    - ``actions``: the discrete set U ``(M, m)`` it was computed for.
    """

    system: System
    gamma: float
    actions: torch.Tensor

    def __call__(self, x: torch.Tensor) -> torch.Tensor: ...


@dataclasses.dataclass
class VFunction:
    """``V_hat(x) = sum_k phi_k(x) values[k]`` for ``system`` on ``partition``: a
    :class:`ValueFunction`.

    ``actions`` is the discrete set U it was computed for; ``residuals`` the
    ``||dV||_inf`` of every V-iteration sweep; ``info`` what else made it (empty for plain
    V-iteration; the critic improvement's rounds and per-core actions,
    :mod:`pdtorch.improvement`).
    """

    system: System
    partition: FuzzyPartition
    values: torch.Tensor
    actions: torch.Tensor
    gamma: float
    epsilon: float
    iterations: int
    residuals: list[float]
    converged: bool
    wall_time: float
    config_hash: str = ""
    info: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def from_iteration(
        cls, system: System, partition: FuzzyPartition, actions, result, epsilon: float, **kw
    ) -> VFunction:
        """The V-function of a V-iteration ``result`` (:class:`pdtorch.viteration.VIResult`)
        on ``partition`` for the discrete set ``actions``; ``kw``: e.g. ``config_hash``."""
        return cls(
            system=system,
            partition=partition,
            values=result.values,
            actions=actions,
            gamma=system.gamma,
            epsilon=epsilon,
            iterations=result.iterations,
            residuals=result.residuals,
            converged=result.converged,
            wall_time=result.wall_time,
            **kw,
        )

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Interpolated value at states ``x`` ``(..., n)``."""
        return self.partition.interpolate(self.values, x)

    def save(self, path: str | os.PathLike) -> None:
        save_artifact(
            path,
            "vfunction",
            {
                "system": self.system.name,
                "params": self.system.params(),
                "cores": [c.clone() for c in self.partition.cores],
                "periodic": list(self.partition.periodic),
                "values": self.values.clone(),
                "actions": self.actions.clone(),
                "gamma": float(self.gamma),
                "epsilon": float(self.epsilon),
                "iterations": int(self.iterations),
                "residuals": [float(r) for r in self.residuals],
                "converged": bool(self.converged),
                "wall_time": float(self.wall_time),
                "config_hash": self.config_hash,
                **({"info": self.info} if self.info else {}),
            },
        )

    @classmethod
    def load(
        cls, path: str | os.PathLike, *, config_hash: str | None = None, system: str | None = None
    ) -> VFunction:
        """Load a V-function; with ``config_hash``/``system``, insist it matches them."""
        # checks in the order that names the true cause: readable, kind, system, config hash
        data = load_artifact(path, "vfunction", config_hash=config_hash, system=system)
        partition = FuzzyPartition(data["cores"], data["periodic"])
        if data["values"].shape != (partition.num_cores,):
            raise ArtifactError(
                f"{path}: {tuple(data['values'].shape)} values for {partition.num_cores} cores"
            )
        return cls(
            system=systems.make(data["system"], **data["params"]),
            partition=partition,
            values=data["values"],
            actions=data["actions"],
            gamma=data["gamma"],
            epsilon=data["epsilon"],
            iterations=data["iterations"],
            residuals=data["residuals"],
            converged=data["converged"],
            wall_time=data["wall_time"],
            config_hash=data["config_hash"],
            info=data.get("info", {}),
        )
