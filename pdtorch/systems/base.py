"""Common machinery of the benchmark systems.

A system is a frozen dataclass whose fields are its physical constants (with units in
the field comments); overrides are given by field name to :func:`pdtorch.systems.make`.
Everything is batched torch: states are ``(B, n)``, actions ``(B, m)``.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable
from typing import ClassVar

import torch

# The one dtype of states, actions, rewards and values throughout pdtorch (float32 would
# limit the epsilon that V-iteration can reach).
DTYPE = torch.float64


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Wrap angles to [-pi, pi)."""
    w = torch.remainder(a + math.pi, 2 * math.pi) - math.pi
    # remainder() of a tiny negative number rounds up to 2*pi, which would give +pi
    return torch.where(w >= math.pi, w - 2 * math.pi, w)


def rk4(
    deriv: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    x: torch.Tensor,
    u: torch.Tensor,
    dt: float,
    substeps: int,
) -> torch.Tensor:
    """Fixed-step classical Runge-Kutta over ``dt`` with ``substeps`` steps, u held constant."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = deriv(x, u)
        k2 = deriv(x + 0.5 * h * k1, u)
        k3 = deriv(x + 0.5 * h * k2, u)
        k4 = deriv(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@dataclasses.dataclass(frozen=True)
class System(abc.ABC):
    """Base class. Subclasses set the class attributes below and implement the abstract
    methods (bounds, discrete actions, start, ``step``, ``reward``).

    Class attributes (not overridable, they define the task):

    - ``name``: registry name.
    - ``state_names`` / ``action_names``: one label per dimension; ``state_units`` /
      ``action_units`` their units for figures (``""``: none; empty: none given).
    - ``time_unit``: what ``dt`` counts, ``"s"`` for a sampled continuous model, ``"step"``
      for a discrete map whose ``dt`` is one step (the figures' time axis says it).
    - ``periodic``: which state dimensions are angles wrapped to [-pi, pi).
    - ``goal``: the state the task drives to (on a core of the default grids: the grids
      are centred on it). A system whose goal is a parameter (a dataclass field) defines
      ``goal`` as a property of that field instead, so that overriding the field moves
      the reward, the grid centre and the success test together.
    - ``error_dims``: the state dimensions whose distance to the goal is the
      steady-state error; ``success_tolerance`` bounds it for success.
    - ``horizon``: steps of one episode of the task (the time limit of its Gymnasium
      environment; a mirror of a Gymnasium environment uses that environment's limit).
    """

    name: ClassVar[str] = "system"
    state_names: ClassVar[tuple[str, ...]] = ()
    action_names: ClassVar[tuple[str, ...]] = ()
    state_units: ClassVar[tuple[str, ...]] = ()
    action_units: ClassVar[tuple[str, ...]] = ()
    time_unit: ClassVar[str] = "s"
    periodic: ClassVar[tuple[bool, ...]] = ()
    goal: ClassVar[tuple[float, ...]] = ()
    error_dims: ClassVar[tuple[int, ...]] = ()
    success_tolerance: ClassVar[float] = 0.1
    horizon: ClassVar[int] = 200

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    dt: float = 0.05  # s, sampling period Ts
    gamma: float = 0.98  # discount factor

    @abc.abstractmethod
    def state_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high), each ``(n,)``: the box the state lives in (angles: [-pi, pi])."""

    @abc.abstractmethod
    def action_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high), each ``(m,)``."""

    @abc.abstractmethod
    def discrete_actions(self) -> list[list[float]]:
        """Per action dimension, the coarse values whose tensor grid is the set U."""

    @abc.abstractmethod
    def canonical_start(self) -> torch.Tensor:
        """The paper's start state, ``(n,)``."""

    def initial_state_box(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high) of the box that evaluation initial states are drawn from."""
        return self.state_bounds()

    @abc.abstractmethod
    def step(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """Next state ``(B, n)`` after one sampling period from ``x`` under ``u`` (clipped)."""

    @abc.abstractmethod
    def reward(
        self, x: torch.Tensor, u: torch.Tensor, x_next: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Reward ``(B,)`` of the transition from ``x`` under ``u`` (to ``x_next``)."""

    def lqr_anchor(self) -> str | None:
        """``None`` when the discounted LQR at the goal is the task's local optimum, else why not.

        It is when the goal is an equilibrium under ``u = 0`` and the reward is smooth there
        (quadratic to second order: :func:`pdtorch.lqr.reward_weights` is exact enough). The
        local-optimality stage (``pdtorch gain``) runs only on systems where this is ``None``;
        the report prints the reason for the others. A system says so itself: autograd cannot
        tell a kink (``|x|`` has derivative 0 at 0 in torch) from a smooth optimum.
        """
        return f"{self.name} declares no LQR anchor at its goal"

    def terminal(self, x: torch.Tensor) -> torch.Tensor:
        """Which states ``(B,)`` are absorbing: reaching one ends the episode, no future value.

        None by default; a system with absorbing states overrides this.
        """
        return torch.zeros(x.shape[0], dtype=torch.bool, device=x.device)

    @property
    def has_terminal_states(self) -> bool:
        """Whether any state can be absorbing: whether the system overrides :meth:`terminal`."""
        return type(self).terminal is not System.terminal

    # ------------------------------------------------------------------ helpers
    def transition(
        self, x: torch.Tensor, u: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(next state, reward, next state is terminal) for a batch."""
        x_next = self.step(x, u)
        return x_next, self.reward(x, u, x_next), self.terminal(x_next)

    def clip_action(self, u: torch.Tensor) -> torch.Tensor:
        """``u`` clipped to :meth:`action_bounds` (what :meth:`as_batch` applies; a ``reward``
        that is called with unclipped actions clips them too). Override for another
        saturation (e.g. a norm bound); the closed loop applies the clipped action."""
        low, high = self.action_bounds()
        return torch.clamp(u, low.to(u), high.to(u))

    def state_error(self, x: torch.Tensor) -> torch.Tensor:
        """Euclidean distance ``(...,)`` of the error dims to the goal (angles wrapped)."""
        goal = torch.tensor(self.goal, dtype=x.dtype)
        diff = x - goal
        for d, per in enumerate(self.periodic):
            if per:
                diff[..., d] = wrap_angle(diff[..., d])
        return diff[..., list(self.error_dims)].norm(dim=-1)

    def params(self) -> dict[str, float | int]:
        """The overridable constants (dataclass fields) and their values."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def as_batch(self, x: torch.Tensor, u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(x, clip_action(u))`` after checking that ``x`` is ``(B, n)`` and ``u`` ``(B, m)``:
        the first line of a ``step`` (one clear error for a wrongly shaped batch, and the
        action clipped to the box as ``step`` promises)."""
        if x.ndim != 2 or x.shape[1] != self.state_dim:
            raise ValueError(
                f"{self.name}: states must have shape (B, {self.state_dim}), got {tuple(x.shape)}"
            )
        if u.ndim != 2 or u.shape[1] != self.action_dim or u.shape[0] != x.shape[0]:
            raise ValueError(
                f"{self.name}: actions must have shape ({x.shape[0]}, {self.action_dim}), "
                f"got {tuple(u.shape)}"
            )
        return x, self.clip_action(u)

    _as_batch = as_batch  # its former name, kept working for systems written against it


def as_tensor(values, dtype=DTYPE) -> torch.Tensor:
    return torch.tensor(values, dtype=dtype)


def initial_states(system: System, count: int, seed: int) -> torch.Tensor:
    """``(count, n)`` evaluation start states: row 0 the canonical start, the rest uniform.

    The others are drawn uniformly from ``system.initial_state_box()`` with a
    ``torch.Generator`` seeded by ``seed``, so every method sees the same set.
    """
    if int(count) != count or count < 1:
        raise ValueError(f"count of initial states must be an integer >= 1, got {count!r}")
    count = int(count)
    low, high = (t.to(DTYPE) for t in system.initial_state_box())
    gen = torch.Generator().manual_seed(int(seed))
    u = torch.rand(count - 1, system.state_dim, generator=gen, dtype=DTYPE)
    rest = low + (high - low) * u
    return torch.cat([system.canonical_start().to(DTYPE).unsqueeze(0), rest], dim=0)
