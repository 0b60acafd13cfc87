"""What every derivation method shares: the objective G and the method interface.

:class:`ActionObjective` is what a method may use of G; :class:`Objective` is G built
from a V-function and its system's model, the one the pipeline uses.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import ClassVar, Protocol, runtime_checkable

import torch

from ..vfunction import ValueFunction


@runtime_checkable
class ActionObjective(Protocol):
    """What a derivation method needs of the objective G, and all it may use.

    - ``__call__(x, u)``: G for states ``x`` ``(B, n)`` and candidates ``u`` ``(B, K, m)``,
      ``(B, K)``; each (state, candidate) pair is one model evaluation;
    - ``low``, ``high``: the action box ``(m,)``;
    - ``action_dim``: ``m``;
    - ``actions``: the discrete set U ``(M, m)`` of the V-function behind G;
    - optionally ``compiled`` (absent: False): whether the method's own arithmetic may use
      the compiled kernels too (the config's ``objective: fused``), e.g. the Chebyshev
      methods' polynomial maximiser.
    """

    low: torch.Tensor
    high: torch.Tensor
    actions: torch.Tensor

    @property
    def action_dim(self) -> int: ...

    def __call__(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor: ...


class Objective:
    """``G(x, u) = r(x, u) + gamma * V_hat(f(x, u))`` (eq. 7), batched over states and candidates.

    An :class:`ActionObjective`; it also keeps the ``vfunction``, its ``system`` and
    ``gamma``, which the closed-loop evaluation uses. A transition into a terminal state
    earns its reward and no future value. Each (state, candidate) pair of a call is one
    model evaluation of G.
    """

    compiled = False  # the eager reference: torch ops throughout

    def __init__(self, vfunction: ValueFunction, *, chunk_size: int = 1 << 18):
        self.vfunction = vfunction
        self.system = vfunction.system
        self.gamma = float(vfunction.gamma)
        self.actions = vfunction.actions
        low, high = self.system.action_bounds()
        self.low, self.high = low, high
        self.chunk_size = chunk_size

    @property
    def action_dim(self) -> int:
        return self.system.action_dim

    def route(self) -> tuple[str, str]:
        """``(kind, why)``: which objective this is - ``"fused/compiled"``, ``"fused"`` or
        ``"eager"`` (:class:`~pdtorch.derivation.fused_objective.FusedObjective` says which
        of its parts are compiled) - and why, for the evaluate job's log and the report."""
        return "eager", "evaluation.objective: eager (torch ops throughout, the reference)"

    def __call__(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """G for states ``x`` ``(B, n)`` and candidates ``u`` ``(B, K, m)``: returns ``(B, K)``.

        Differentiable with respect to ``u`` (for the autograd-based methods).
        """
        b, k, m = u.shape
        xs = x.unsqueeze(1).expand(b, k, x.shape[1]).reshape(b * k, -1)
        us = u.reshape(b * k, m)
        out = []
        for s in range(0, b * k, self.chunk_size):  # bounds memory, not a loop over states
            xc, uc = xs[s : s + self.chunk_size], us[s : s + self.chunk_size]
            x_next, r, done = self.system.transition(xc, uc)
            v = self.vfunction(x_next)
            out.append(r + self.gamma * torch.where(done, torch.zeros_like(v), v))
        return torch.cat(out).view(b, k)

    def transition(self, x: torch.Tensor, u: torch.Tensor):
        """(next state, reward, terminal) of one action per state: the closed loop's step."""
        return self.system.transition(x, u)


def make_objective(vfunction: ValueFunction, kind: str = "fused") -> Objective:
    """G of ``vfunction``: ``"fused"`` (compiled kernels,
    :class:`~pdtorch.derivation.fused_objective.FusedObjective`) or ``"eager"`` (torch ops, the
    reference :class:`Objective`); the two agree within rounding."""
    if kind == "eager":
        return Objective(vfunction)
    if kind == "fused":
        from .fused_objective import FusedObjective  # the kernels load on first use

        return FusedObjective(vfunction)
    raise ValueError(f"objective must be 'fused' or 'eager', got {kind!r}")


@dataclasses.dataclass
class Derivation:
    """Actions ``(B, m)`` chosen for a batch of states, and the model evaluations of G per state."""

    actions: torch.Tensor
    evaluations: int


@dataclasses.dataclass(frozen=True)
class Method(abc.ABC):
    """A policy derivation method; its dataclass fields are its parameters."""

    name: ClassVar[str] = "method"

    @abc.abstractmethod
    def derive(self, objective: ActionObjective, x: torch.Tensor) -> Derivation:
        """Choose in-bounds actions for states ``x`` ``(B, n)``."""

    def params(self) -> dict:
        return dataclasses.asdict(self)

    def evaluations_per_decision(self, action_dim: int, discrete_actions: int) -> int | None:
        """Model evaluations of G one decision makes on an ``action_dim``-dimensional box with
        ``discrete_actions`` actions in U (the ``evaluations`` of :meth:`derive`), known before
        running; ``None`` when the method cannot say: then the ``max_candidates`` check cannot
        apply, and ``pdtorch check`` and the workflow's validation warn about it."""
        return None

    # Optional hook, looked up by the config check: ``check_action_dim(m)`` raises ValueError
    # (its message names the limit) when the method cannot run on an m-dimensional action box.

    def init_generator(self) -> None:
        """Validate ``self.seed`` and attach the generator of a randomised method (call it in
        ``__post_init__``; draw from ``self._generator``).

        Not a field: random state that advances across calls (the dataclass stays frozen).
        """
        seed = self.seed  # type: ignore[attr-defined]
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"seed must be an int, got {seed!r}")
        object.__setattr__(self, "_generator", torch.Generator().manual_seed(seed))

    _init_generator = init_generator  # its former name, kept working


def box_grid(low: torch.Tensor, high: torch.Tensor, points: int | list[int]) -> torch.Tensor:
    """Equidistant tensor grid over the box [low, high], ``(K^m, m)``, last dim fastest."""
    m = low.numel()
    counts = [points] * m if isinstance(points, int) else list(points)
    axes = [
        torch.linspace(float(low[d]), float(high[d]), counts[d], dtype=low.dtype) for d in range(m)
    ]
    mesh = torch.meshgrid(*axes, indexing="ij")
    return torch.stack([g.reshape(-1) for g in mesh], dim=1)


def best_of(
    objective: ActionObjective, x: torch.Tensor, candidates: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Best of shared ``(K, m)`` or per-state ``(B, K, m)`` candidates: (actions (B, m), G (B,))."""
    b = x.shape[0]
    if candidates.ndim == 2:
        candidates = candidates.unsqueeze(0).expand(b, *candidates.shape)
    g = objective(x, candidates)
    best, arg = g.max(dim=1)
    return candidates[torch.arange(b), arg], best
