"""What every V-function representation shares: the recipe interface and the core-value artifact.

A representation turns the paper's V-iteration result (the multilinear
:class:`~pdtorch.vfunction.VFunction`: system, cores, values, actions, gamma) into a
value function ``V_hat`` that the derivation methods maximise through G. Every value
function offers the same interface as ``VFunction``: ``__call__(x)`` on states ``(..., n)``
returning ``(...)`` (differentiable in ``x``), and ``system``, ``gamma``, ``actions``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, ClassVar

import torch

from .. import systems
from ..io import ArtifactError, load_artifact, save_artifact
from ..systems.base import DTYPE, System
from ..vfunction import VFunction

TWO_PI = 2 * math.pi


@dataclasses.dataclass(frozen=True)
class Representation:
    """A recipe ``build(base) -> value function``; its dataclass fields are its parameters."""

    name: ClassVar[str] = "representation"

    def build(self, base: VFunction, *, progress: bool = False):
        """The value function of this representation, from the multilinear ``base``."""
        raise NotImplementedError

    def load(self, path: str | os.PathLike, **checks):
        """Load this representation's artifact (see :meth:`CoreValueFunction.load`)."""
        raise NotImplementedError

    def params(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class CoreValueFunction:
    """Values at the cores of a tensor grid, read by a representation-specific interpolant.

    ``cores`` per state dimension (strictly increasing; periodic ones in [-pi, pi)),
    ``values`` ``(prod K_d,)`` in C order like :class:`~pdtorch.fuzzy.FuzzyPartition`;
    ``info`` is provenance (base V-iteration, own iterations, timings), ``params`` the
    representation's parameters.
    """

    kind: ClassVar[str] = "core"

    system: System
    cores: list[torch.Tensor]
    periodic: tuple[bool, ...]
    values: torch.Tensor
    actions: torch.Tensor
    gamma: float
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    config_hash: str = ""

    def __post_init__(self):
        self.cores = [torch.as_tensor(c, dtype=DTYPE).flatten() for c in self.cores]
        self.periodic = tuple(bool(p) for p in self.periodic)
        if len(self.cores) != len(self.periodic) or len(self.cores) != self.system.state_dim:
            raise ValueError(
                f"{len(self.cores)} core vectors and {len(self.periodic)} periodic flags for "
                f"{self.system.name} with {self.system.state_dim} states"
            )
        for d, c in enumerate(self.cores):
            if c.numel() < 3 or not (c[1:] > c[:-1]).all():
                raise ValueError(
                    f"dimension {d}: needs at least 3 strictly increasing cores, got {c.tolist()}"
                )
            if self.periodic[d] and (c[0] < -math.pi or c[-1] >= math.pi):
                raise ValueError(f"dimension {d} is periodic: cores must lie in [-pi, pi)")
        self.shape = tuple(c.numel() for c in self.cores)
        self.ndim = len(self.cores)
        self.num_cores = math.prod(self.shape)
        if self.values.shape != (self.num_cores,):
            raise ValueError(
                f"values must have shape ({self.num_cores},), got {tuple(self.values.shape)}"
            )
        self._strides = [math.prod(self.shape[d + 1 :]) for d in range(self.ndim)]
        self._setup()

    def _setup(self) -> None:
        """Precompute the interpolant's per-dimension tables (subclasses)."""

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def save(self, path: str | os.PathLike) -> None:
        save_artifact(
            path,
            f"vfunction.{self.kind}",
            {
                "system": self.system.name,
                "system_params": self.system.params(),
                "cores": [c.clone() for c in self.cores],
                "periodic": list(self.periodic),
                "values": self.values.detach().clone(),
                "actions": self.actions.clone(),
                "gamma": float(self.gamma),
                "params": dict(self.params),
                "info": dict(self.info),
                "config_hash": self.config_hash,
            },
        )

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        *,
        config_hash: str | None = None,
        system: str | None = None,
    ):
        """Load an artifact of this kind; with ``config_hash``/``system``, insist they match."""
        data = load_artifact(path, f"vfunction.{cls.kind}", config_hash=config_hash)
        if system is not None and data["system"] != system:
            raise ArtifactError(
                f"{path} holds a {cls.kind} V-function of {data['system']!r}, not {system!r}"
            )
        try:
            return cls(
                system=systems.make(data["system"], **data["system_params"]),
                cores=data["cores"],
                periodic=tuple(data["periodic"]),
                values=data["values"],
                actions=data["actions"],
                gamma=data["gamma"],
                params=data["params"],
                info=data["info"],
                config_hash=data["config_hash"],
            )
        except (ValueError, KeyError, TypeError) as exc:
            raise ArtifactError(f"{path}: invalid {cls.kind} V-function: {exc}") from exc

    def core_states(self) -> torch.Tensor:
        """All cores as states, ``(num_cores, n)`` in C order."""
        mesh = torch.meshgrid(*self.cores, indexing="ij")
        return torch.stack([m.reshape(-1) for m in mesh], dim=1)


def base_info(base: VFunction) -> dict[str, Any]:
    """Provenance of the multilinear V-function a representation was built from."""
    return {
        "base_iterations": int(base.iterations),
        "base_converged": bool(base.converged),
        "base_epsilon": float(base.epsilon),
        "base_config_hash": base.config_hash,
    }


def wrap(x: torch.Tensor) -> torch.Tensor:
    """Angles to [-pi, pi) (as :func:`pdtorch.systems.base.wrap_angle`)."""
    return systems.wrap_angle(x)
