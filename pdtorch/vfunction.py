"""V-functions: the interface derivation and evaluation use, and the one V-function artifact.

:class:`ValueFunction` is what a policy derivation needs from a V-function, whatever
represents it. :class:`GridVFunction` is what every V-function on a tensor grid of cores
shares, whichever representation reads the core values: its artifact, written and read by
:func:`save_vfunction` and :func:`load_vfunction` only. :class:`VFunction` (values at the
cores of a fuzzy partition, with the V-iteration's provenance) is the representation fuzzy
V-iteration produces.

The artifact (kind ``vfunction``, format version ``VFUNCTION_VERSION``) has the same keys for
every representation: ``representation``, ``system``, ``system_params``, ``cores``,
``periodic``, ``values``, ``actions``, ``gamma``, ``params`` (the representation's),
``info`` (provenance, no timings: the artifact's bytes depend on its content only),
``config_hash`` and ``code`` (the record of the classes that made it, :mod:`pdtorch.identity`).
Loading checks, in this order: the file exists; it is readable (else corrupt, moved aside);
its format version and representation; its system; its config hash; its code record; then
that its contents make a V-function. Every failure is one line
naming the path and the rule that remakes it (the class's ``stage``).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import torch

from . import systems
from .fuzzy import CoreGrid, FuzzyPartition
from .io import load_artifact, remade_by, save_artifact, wrong
from .systems.base import System

KIND = "vfunction"
# 2: one payload for every representation (version 1 held the multilinear V-function only,
# with the system's parameters under ``params``)
VFUNCTION_VERSION = 2


@runtime_checkable
class ValueFunction(Protocol):
    """A V-function ``V_hat`` of ``system``, as the derivation methods and the evaluation see it.

    - ``__call__(x)``: values ``(...)`` at states ``x`` ``(..., n)``, differentiable with
      respect to ``x`` (the gradient-based methods backpropagate through it);
    - ``system``: the model it was computed for (dynamics, rewards, bounds);
    - ``gamma``: the discount factor it was computed with;
    - ``actions``: the discrete set U ``(M, m)`` it was computed for;
    - optionally ``compiled_interpolant()``: ``None`` or a callable ``(x (B, n), *, gradient)
      -> (values (B,), dV/dx (B, n) or None)`` by compiled kernels, the same values as
      ``__call__`` (the fused objective uses it; PCHIP has one).
    """

    system: System
    gamma: float
    actions: torch.Tensor

    def __call__(self, x: torch.Tensor) -> torch.Tensor: ...


class GridVFunction:
    """A :class:`ValueFunction` given by values at the cores of ``grid``, with its artifact.

    A subclass has ``system``, ``grid`` (a :class:`~pdtorch.fuzzy.CoreGrid`), ``values``,
    ``actions``, ``gamma`` and ``config_hash``; it names its ``representation`` (the registry
    name stored in the artifact) and the ``stage`` that makes its artifact, and says what its
    ``params`` and ``info`` are and how :meth:`from_artifact` rebuilds it.
    """

    representation: ClassVar[str]
    stage: ClassVar[str] = "represent"

    system: System
    grid: CoreGrid
    values: torch.Tensor
    actions: torch.Tensor
    gamma: float
    config_hash: str
    code: dict

    def artifact_params(self) -> dict[str, Any]:
        """The representation's parameters (stored as ``params``)."""
        return {}

    def artifact_info(self) -> dict[str, Any]:
        """Provenance (stored as ``info``)."""
        return {}

    @classmethod
    def from_artifact(cls, **fields):
        """The V-function of an artifact's fields (``system`` already built)."""
        return cls(**fields)

    def core_states(self) -> torch.Tensor:
        """All cores as states, ``(num_cores, n)`` in C order."""
        return self.grid.core_states()

    def save(self, path: str | os.PathLike) -> None:
        save_vfunction(self, path)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike,
        *,
        config_hash: str | None = None,
        system: str | None = None,
        code: dict | None = None,
    ):
        """Load an artifact of this representation (see :func:`load_vfunction`)."""
        return load_vfunction(path, cls, config_hash=config_hash, system=system, code=code)


def save_vfunction(vf: GridVFunction, path: str | os.PathLike) -> None:
    """Write ``vf``'s artifact to ``path`` (atomically): the same keys for every representation."""
    payload = {
        "representation": vf.representation,
        "system": vf.system.name,
        "system_params": vf.system.params(),
        "cores": [c.clone() for c in vf.grid.cores],
        "periodic": list(vf.grid.periodic),
        "values": vf.values.detach().clone(),
        "actions": vf.actions.clone(),
        "gamma": float(vf.gamma),
        "params": dict(vf.artifact_params()),
        "info": dict(vf.artifact_info()),
        "config_hash": vf.config_hash,
        "code": dict(getattr(vf, "code", None) or {}),
    }
    save_artifact(path, KIND, payload, version=VFUNCTION_VERSION)


def load_vfunction(
    path: str | os.PathLike,
    cls: type[GridVFunction],
    *,
    config_hash: str | Callable[[str], str | None] | None = None,
    system: str | None = None,
    stage: str | None = None,
    code: dict | Callable[[str], dict | None] | None = None,
):
    """Load a V-function artifact of class ``cls``; with ``system``/``config_hash``/``code``,
    insist it matches them (``config_hash`` and ``code`` may be functions of the artifact's
    system name).

    The checks run in the module docstring's order; each failure is an
    :class:`~pdtorch.io.ArtifactError` naming ``path`` and the rule that remakes it:
    ``stage``, else ``cls.stage``.
    """
    data = load_artifact(
        path,
        KIND,
        version=VFUNCTION_VERSION,
        stage=stage or cls.stage,
        expect={"representation": cls.representation},
        system=system,
        config_hash=config_hash,
        code=code,
    )
    try:
        return cls.from_artifact(
            system=systems.make(data["system"], **data["system_params"]),
            cores=data["cores"],
            periodic=tuple(data["periodic"]),
            values=data["values"],
            actions=data["actions"],
            gamma=float(data["gamma"]),
            params=data["params"],
            info=data["info"],
            config_hash=data["config_hash"],
            code=dict(data.get("code") or {}),
        )
    except (ValueError, KeyError, TypeError) as exc:
        # readable, but not what this pdtorch's classes make of it (e.g. a system parameter
        # renamed since): wrong, so that a workflow job moves it aside and a rerun remakes it
        raise wrong(
            Path(path),
            f"{path}: not a valid {cls.representation} V-function ({exc})",
            remade_by(KIND, stage or cls.stage),
        ) from None


@dataclasses.dataclass
class VFunction(GridVFunction):
    """``V_hat(x) = sum_k phi_k(x) values[k]`` for ``system`` on ``partition``: a
    :class:`ValueFunction`.

    ``actions`` is the discrete set U it was computed for; ``residuals`` the
    ``||dV||_inf`` of every V-iteration sweep; ``info`` what else made it (empty for plain
    V-iteration; the critic improvement's rounds and per-core actions,
    :mod:`pdtorch.improvement`).
    """

    representation: ClassVar[str] = "multilinear"
    stage: ClassVar[str] = "viterate"

    system: System
    partition: FuzzyPartition
    values: torch.Tensor
    actions: torch.Tensor
    gamma: float
    epsilon: float
    iterations: int
    residuals: list[float]
    converged: bool
    wall_time: float = float("nan")  # seconds; not stored in the artifact (its summary has it)
    config_hash: str = ""
    info: dict = dataclasses.field(default_factory=dict)
    code: dict = dataclasses.field(default_factory=dict)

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

    def __post_init__(self):
        if self.partition.ndim != self.system.state_dim:
            raise ValueError(
                f"{self.partition.ndim} grid dimensions for {self.system.name} with "
                f"{self.system.state_dim} states"
            )
        self.partition.check_values(self.values)

    @property
    def grid(self) -> FuzzyPartition:
        return self.partition

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Interpolated value at states ``x`` ``(..., n)``."""
        return self.partition.interpolate(self.values, x)

    def artifact_info(self) -> dict[str, Any]:
        return {
            "epsilon": float(self.epsilon),
            "iterations": int(self.iterations),
            "residuals": [float(r) for r in self.residuals],
            "converged": bool(self.converged),
            **self.info,  # empty for plain V-iteration: its artifact is unchanged
        }

    @classmethod
    def from_artifact(cls, *, cores, periodic, params, info, **fields) -> VFunction:
        own = {f.name for f in dataclasses.fields(cls)}
        extra = {k: v for k, v in info.items() if k not in own}
        kept = {k: v for k, v in info.items() if k in own}
        return cls(partition=FuzzyPartition(cores, periodic), **fields, **kept, info=extra)
