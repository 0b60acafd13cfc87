"""What every V-function representation shares: the recipe interface and the core-value artifact.

A representation turns the paper's V-iteration result (the multilinear
:class:`~pdtorch.vfunction.VFunction`: system, cores, values, actions, gamma) into a
value function ``V_hat`` that the derivation methods maximise through G. Every value
function offers the same interface as ``VFunction``: ``__call__(x)`` on states ``(..., n)``
returning ``(...)`` (differentiable in ``x``), and ``system``, ``gamma``, ``actions``; and
every one is a :class:`~pdtorch.vfunction.GridVFunction`, saved and loaded by the one
V-function artifact path of :mod:`pdtorch.vfunction`.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, ClassVar

import torch

from .. import systems
from ..fuzzy import CoreGrid
from ..systems.base import System
from ..vfunction import GridVFunction, VFunction, load_vfunction

TWO_PI = 2 * math.pi


@dataclasses.dataclass(frozen=True)
class Representation:
    """A recipe ``build(base) -> value function``; its dataclass fields are its parameters.

    ``value_type``: the class of the value functions it builds, whose artifact
    :meth:`load` reads (:func:`pdtorch.vfunction.load_vfunction`, checked like every artifact).
    """

    name: ClassVar[str] = "representation"
    value_type: ClassVar[type[GridVFunction]]

    def build(self, base: VFunction, *, progress: bool = False):
        """The value function of this representation, from the multilinear ``base``."""
        raise NotImplementedError

    def load(self, path: str | os.PathLike, **checks) -> GridVFunction:
        """Load this representation's artifact (``checks``: ``system``, ``config_hash``,
        ``code``)."""
        return load_vfunction(path, self.value_type, **checks)

    def params(self) -> dict:
        return dataclasses.asdict(self)

    def on_cores(self, base: VFunction) -> GridVFunction:
        """``value_type`` holding ``base``'s core values as they are (no new V-iteration): the
        build of a representation that only reads the multilinear V-function differently."""
        return self.value_type(
            system=base.system,
            cores=base.partition.cores,
            periodic=base.partition.periodic,
            values=base.values.clone(),
            actions=base.actions.clone(),
            gamma=float(base.gamma),
            params=self.params(),
            info=base_info(base),
            config_hash=base.config_hash,
        )


@dataclasses.dataclass
class CoreValueFunction(GridVFunction):
    """Values at the cores of a tensor grid, read by a representation-specific interpolant.

    ``cores`` per state dimension (checked by :class:`~pdtorch.fuzzy.CoreGrid`),
    ``values`` ``(prod K_d,)`` in C order like :class:`~pdtorch.fuzzy.FuzzyPartition`;
    ``info`` is provenance (base V-iteration, own iterations, timings), ``params`` the
    representation's parameters. A subclass gives :meth:`_evaluate` on a chunk of states;
    ``__call__`` evaluates in chunks of ``chunk_size`` states (bounding the memory of the
    gathered stencils, not a loop over states).
    """

    system: System
    cores: list[torch.Tensor]
    periodic: tuple[bool, ...]
    values: torch.Tensor
    actions: torch.Tensor
    gamma: float
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    config_hash: str = ""
    code: dict[str, Any] = dataclasses.field(default_factory=dict)
    chunk_size: int = 1 << 14

    def __post_init__(self):
        grid = self.make_grid(self.cores, self.periodic)
        if grid.ndim != self.system.state_dim:
            raise ValueError(
                f"{grid.ndim} core vectors for {self.system.name} with "
                f"{self.system.state_dim} states"
            )
        grid.check_values(self.values)
        self.grid = grid
        self.cores, self.periodic = grid.cores, grid.periodic
        self.shape, self.ndim, self.num_cores = grid.shape, grid.ndim, grid.num_cores
        self._strides = grid.strides
        self._setup()

    def make_grid(self, cores, periodic) -> CoreGrid:
        """The checked grid of the cores (a subclass may need more cores or memberships)."""
        return CoreGrid(cores, periodic, min_cores=3)

    def _setup(self) -> None:
        """Precompute the interpolant's per-dimension tables (subclasses)."""

    def _evaluate(self, x: torch.Tensor) -> torch.Tensor:
        """Values ``(B,)`` at states ``x`` ``(B, n)``."""
        raise NotImplementedError

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """``V_hat`` at states ``x`` ``(..., n)``: ``(...)``, differentiable in ``x``."""
        if x.shape[-1] != self.ndim:
            raise ValueError(f"states must have shape (..., {self.ndim}), got {tuple(x.shape)}")
        lead = x.shape[:-1]
        flat = x.reshape(-1, self.ndim)
        out = [
            self._evaluate(flat[s : s + self.chunk_size])
            for s in range(0, flat.shape[0], self.chunk_size)
        ]
        if not out:
            return torch.zeros(lead, dtype=x.dtype)
        return torch.cat(out).reshape(lead)

    def artifact_params(self) -> dict[str, Any]:
        return dict(self.params)

    def artifact_info(self) -> dict[str, Any]:
        return dict(self.info)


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
