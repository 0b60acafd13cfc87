"""Transition sampling on the cores of a fuzzy partition for every action of a discrete set."""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
from collections.abc import Iterator, Sequence

import torch

from .errors import NonFiniteError, vector_text
from .fuzzy import FuzzyPartition
from .io import load_artifact, save_artifact
from .progress import bar as tqdm
from .systems.base import DTYPE, System


def action_grid(values: Sequence[Sequence[float]]) -> torch.Tensor:
    """Tensor grid of per-dimension action values, ``(M, m)``, last dimension fastest."""
    if not values or any(len(v) == 0 for v in values):
        raise ValueError(f"each action dimension needs at least one value, got {values}")
    return torch.tensor(list(itertools.product(*values)), dtype=DTYPE)


# 2: lean transitions (base cell + fractions) instead of 2^n indices and weights
TRANSITIONS_FORMAT = 2


class _TransitionShape:
    """``num_states`` and ``num_actions`` of a transition layout, read off its ``reward``."""

    reward: torch.Tensor

    @property
    def num_states(self) -> int:
        return self.reward.shape[0]

    @property
    def num_actions(self) -> int:
        return self.reward.shape[1]


@dataclasses.dataclass
class DenseTransitions(_TransitionShape):
    """For core i and action j: the 2^n next-state memberships as indices and weights.

    ``next_idx``: ``(N, M, K)`` int32 core indices; ``next_w``: ``(N, M, K)`` memberships;
    ``reward``: ``(N, M)``; ``terminal``: ``(N, M)`` bool, the next state is absorbing.
    The reference layout (a CSR matrix in :mod:`pdtorch.viteration`); any K, any indices.
    """

    next_idx: torch.Tensor
    next_w: torch.Tensor
    reward: torch.Tensor
    terminal: torch.Tensor
    actions: torch.Tensor

    def nbytes(self) -> int:
        return sum(t.element_size() * t.numel() for t in (self.next_idx, self.next_w, self.reward))


@dataclasses.dataclass
class Transitions(_TransitionShape):
    """Lean transitions: per core i and action j, the next state's cell and fractions.

    ``base``: ``(N, M)`` int32, the next state's lower-corner core in the *extended* grid
    (C order over ``ext_shape``: a periodic dimension gets one more core, the first one
    again, so that a cell never wraps and its 2^n corners are ``base + offset``);
    ``frac``: ``(n, N, M)`` float64, the per-dimension fractions t (memberships ``1 - t``
    of the lower, ``t`` of the upper core, exactly :meth:`FuzzyPartition.cells`);
    ``reward``: ``(N, M)``; ``terminal``: ``(N, M)`` bool, the next state is absorbing.
    ``4 + 8 n`` bytes per (state, action) for the memberships, against ``12 * 2^n`` dense.
    """

    base: torch.Tensor
    frac: torch.Tensor
    reward: torch.Tensor
    terminal: torch.Tensor
    actions: torch.Tensor
    grid_shape: tuple[int, ...]
    periodic: tuple[bool, ...]

    def __post_init__(self):
        self.grid_shape = tuple(int(k) for k in self.grid_shape)
        self.periodic = tuple(bool(p) for p in self.periodic)
        n = len(self.grid_shape)
        if len(self.periodic) != n or self.frac.shape != (n, *self.base.shape):
            raise ValueError(
                f"lean transitions: grid of {n} dimensions, periodic flags "
                f"{self.periodic}, base {tuple(self.base.shape)}, frac {tuple(self.frac.shape)}"
            )

    @property
    def ext_shape(self) -> tuple[int, ...]:
        return tuple(k + p for k, p in zip(self.grid_shape, self.periodic, strict=True))

    def nbytes(self) -> int:
        """Bytes of what a sweep reads per (state, action): base, fractions, reward, terminal."""
        tensors = (self.base, self.frac, self.reward, self.terminal)
        return sum(t.element_size() * t.numel() for t in tensors)

    def dense(self, chunk_rows: int = 1 << 16) -> DenseTransitions:
        """The same memberships as 2^n (index, weight) pairs, bit-equal to
        :meth:`FuzzyPartition.memberships` of the next states (same products, same order).
        Formed ``chunk_rows`` (state, action) pairs at a time: no large temporaries."""
        n, (N, M) = len(self.grid_shape), self.base.shape
        k = 2**n
        next_idx = torch.empty(N * M, k, dtype=torch.int32)
        next_w = torch.empty(N * M, k, dtype=self.frac.dtype)
        flat_base, flat_frac = self.base.reshape(-1), self.frac.reshape(n, -1)
        for s in range(0, N * M, chunk_rows):
            e = min(s + chunk_rows, N * M)
            rest = flat_base[s:e].long()
            digits = []
            for size in reversed(self.ext_shape):  # C order: the last dimension is fastest
                digits.append(rest % size)
                rest = rest // size
            digits.reverse()
            b = e - s
            idx = torch.zeros(b, 1, dtype=torch.long)
            w = torch.ones(b, 1, dtype=self.frac.dtype)
            for d in range(n):  # as FuzzyPartition._corners: grow the corners one dim at a time
                size, lo, t = self.grid_shape[d], digits[d], flat_frac[d, s:e]
                hi = (lo + 1) % size if self.periodic[d] else lo + 1
                # rows of corners (b, 2^d) -> (b, 2^d, 2): contiguous writes, no transpose
                idx = (idx.unsqueeze(2) * size + torch.stack([lo, hi], 1).unsqueeze(1)).view(b, -1)
                w = (w.unsqueeze(2) * torch.stack([1.0 - t, t], 1).unsqueeze(1)).view(b, -1)
            next_idx[s:e] = idx
            next_w[s:e] = w
        return DenseTransitions(
            next_idx.view(N, M, k), next_w.view(N, M, k), self.reward, self.terminal, self.actions
        )

    def save(
        self, path, *, system: System, config_hash: str = "", code: dict | None = None
    ) -> None:
        """Write the transition artifact (atomically); ``code``: the code record of the classes
        that made it (:mod:`pdtorch.identity`)."""
        save_artifact(
            path,
            "transitions",
            {
                "system": system.name,
                "params": system.params(),
                "config_hash": config_hash,
                "code": dict(code or {}),
                **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)},
            },
            version=TRANSITIONS_FORMAT,
        )

    @classmethod
    def load(
        cls,
        path,
        *,
        config_hash: str | None = None,
        system: str | None = None,
        code: dict | None = None,
    ) -> Transitions:
        """Read a transition artifact; with ``system``/``config_hash``/``code``, insist it
        matches them."""
        data = load_artifact(
            path,
            "transitions",
            config_hash=config_hash,
            system=system,
            code=code,
            version=TRANSITIONS_FORMAT,
        )
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls)})


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run torch single-threaded inside the block (bitwise reproducibility, see below)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def sample_transitions(
    system: System,
    partition: FuzzyPartition,
    actions: torch.Tensor,
    *,
    chunk_size: int = 4096,
    progress: bool = False,
) -> Transitions:
    """Next states' cells and fractions, rewards and terminal flags for every core and action.

    The fractions are :meth:`FuzzyPartition.cells` of the next states, computed by the same
    code (and in the same chunks, whatever the thread count) as the memberships.

    The cores are processed ``chunk_size`` at a time (times all actions), so peak memory
    beyond the output is bounded by the chunk. Small chunks are also faster here: the
    temporaries stay cached instead of being freshly mapped (double pendulum, 90k cores:
    2048 -> 2.9 s, 8192 -> 3.7 s, 65536 -> 4.2-6.2 s, measured on a loaded machine).

    Bitwise reproducible by construction: the chunks are fixed by ``chunk_size`` alone, and
    each is computed in one thread, so no vectorised kernel's result depends on where a
    thread's share of a tensor starts (torch's SIMD body and scalar tail round some
    functions, e.g. ``atan2`` and ``pow``, differently in the last bit); MKL's vector maths
    runs on one pinned code path (``MKL_CBWR``, set in :mod:`pdtorch`). The result is the
    same for any ``torch.set_num_threads``, any competing load and any run.
    """
    _check_inputs(system, partition, actions, chunk_size)
    states = partition.core_states()
    n_states, n_actions, n = states.shape[0], actions.shape[0], partition.ndim
    ext_shape = [k + p for k, p in zip(partition.shape, partition.periodic, strict=True)]
    if math.prod(ext_shape) >= 2**31:
        raise ValueError(f"grid {partition.shape} exceeds the int32 core index range")
    ext_strides = torch.tensor(
        [math.prod(ext_shape[d + 1 :]) for d in range(n)], dtype=torch.long
    ).unsqueeze(1)
    base = torch.empty(n_states, n_actions, dtype=torch.int32)
    frac = torch.empty(n, n_states, n_actions, dtype=DTYPE)
    reward = torch.empty(n_states, n_actions, dtype=DTYPE)
    terminal = torch.empty(n_states, n_actions, dtype=torch.bool)
    for s, e, x_next, r, done in _next_states(system, states, actions, chunk_size, progress):
        lo, t = partition.cells(x_next)
        base[s:e] = (lo * ext_strides).sum(0).view(e - s, n_actions).to(torch.int32)
        frac[:, s:e] = t.view(n, e - s, n_actions)
        reward[s:e] = r.view(e - s, n_actions)
        terminal[s:e] = done.view(e - s, n_actions)
    return Transitions(base, frac, reward, terminal, actions, partition.shape, partition.periodic)


def sample_core_actions(
    system: System,
    partition: FuzzyPartition,
    actions: torch.Tensor,
    *,
    chunk_size: int = 4096,
) -> Transitions:
    """One transition per core under its own action: ``actions`` ``(N, m)``, row i at core i.

    The lean layout of :func:`sample_transitions` with one column (``M = 1``): the next
    state's base cell and fractions, reward and terminal flag of ``(c_i, actions[i])``, by
    the same arithmetic, in fixed chunks, one thread (bitwise reproducible). Its
    ``actions`` field holds the per-core actions ``(N, m)``.
    """
    n_states, n = partition.num_cores, partition.ndim
    if actions.shape != (n_states, system.action_dim):
        raise ValueError(
            f"per-core actions must have shape ({n_states}, {system.action_dim}), "
            f"got {tuple(actions.shape)}"
        )
    _check_inputs(system, partition, actions[:1], chunk_size)
    states = partition.core_states()
    ext_shape = [k + p for k, p in zip(partition.shape, partition.periodic, strict=True)]
    ext_strides = torch.tensor(
        [math.prod(ext_shape[d + 1 :]) for d in range(n)], dtype=torch.long
    ).unsqueeze(1)
    base = torch.empty(n_states, 1, dtype=torch.int32)
    frac = torch.empty(n, n_states, 1, dtype=DTYPE)
    reward = torch.empty(n_states, 1, dtype=DTYPE)
    terminal = torch.empty(n_states, 1, dtype=torch.bool)
    with one_thread():
        for s in range(0, n_states, chunk_size):
            e = min(s + chunk_size, n_states)
            x_next, r, done = system.transition(states[s:e], actions[s:e].to(DTYPE))
            _check_finite(system, states[s:e], actions[s:e].to(DTYPE), x_next, r, s)
            lo, t = partition.cells(x_next)
            base[s:e, 0] = (lo * ext_strides).sum(0).to(torch.int32)
            frac[:, s:e, 0] = t
            reward[s:e, 0] = r
            terminal[s:e, 0] = done
    return Transitions(
        base, frac, reward, terminal, actions.to(DTYPE), partition.shape, partition.periodic
    )


def append_columns(transitions: Transitions, extra: Transitions) -> Transitions:
    """The transitions with the columns (actions) of ``extra`` appended, per core: the
    action set of every core grows. ``actions`` stays that of ``transitions``."""
    tr = transitions
    if extra.base.shape[0] != tr.base.shape[0] or extra.grid_shape != tr.grid_shape:
        raise ValueError(
            f"cannot append transitions of {extra.base.shape[0]} cores on grid "
            f"{extra.grid_shape} to {tr.base.shape[0]} cores on grid {tr.grid_shape}"
        )
    return Transitions(
        torch.cat([tr.base, extra.base], 1),
        torch.cat([tr.frac, extra.frac], 2),
        torch.cat([tr.reward, extra.reward], 1),
        torch.cat([tr.terminal, extra.terminal], 1),
        tr.actions,
        tr.grid_shape,
        tr.periodic,
    )


def sample_dense_core_actions(
    system: System, partition, actions: torch.Tensor, *, chunk_size: int = 4096
) -> DenseTransitions:
    """Like :func:`sample_core_actions` for any partition with ``memberships`` (e.g. the
    B-spline basis): ``actions`` ``(N, K, m)``, K actions per core, one column each."""
    n_states, k = partition.num_cores, actions.shape[1]
    if actions.ndim != 3 or actions.shape[0] != n_states or actions.shape[2] != system.action_dim:
        raise ValueError(
            f"per-core actions must have shape ({n_states}, K, {system.action_dim}), "
            f"got {tuple(actions.shape)}"
        )
    states = partition.core_states()
    width = partition.num_memberships
    next_idx = torch.empty(n_states, k, width, dtype=torch.int32)
    next_w = torch.empty(n_states, k, width, dtype=DTYPE)
    reward = torch.empty(n_states, k, dtype=DTYPE)
    terminal = torch.empty(n_states, k, dtype=torch.bool)
    with one_thread():
        for j in range(k):  # the rounds' columns, a handful
            for s in range(0, n_states, chunk_size):
                e = min(s + chunk_size, n_states)
                x_next, r, done = system.transition(states[s:e], actions[s:e, j].to(DTYPE))
                idx, w = partition.memberships(x_next)
                next_idx[s:e, j], next_w[s:e, j] = idx.to(torch.int32), w
                reward[s:e, j], terminal[s:e, j] = r, done
    return DenseTransitions(next_idx, next_w, reward, terminal, actions.to(DTYPE))


def append_dense_columns(transitions: DenseTransitions, extra: DenseTransitions):
    """:func:`append_columns` for the dense layout."""
    tr = transitions
    return DenseTransitions(
        torch.cat([tr.next_idx, extra.next_idx], 1),
        torch.cat([tr.next_w, extra.next_w], 1),
        torch.cat([tr.reward, extra.reward], 1),
        torch.cat([tr.terminal, extra.terminal], 1),
        tr.actions,
    )


def sample_dense_transitions(
    system: System,
    partition,
    actions: torch.Tensor,
    *,
    chunk_size: int = 4096,
    progress: bool = False,
) -> DenseTransitions:
    """Like :func:`sample_transitions`, for any partition with ``core_states()`` and
    ``memberships(x) -> (indices (B, K), weights (B, K))`` (e.g. the B-spline basis of
    :mod:`pdtorch.representations.bspline`): the memberships are stored as they are, ``K``
    per next state. Bitwise reproducible in the same way."""
    _check_inputs(system, partition, actions, chunk_size)
    states = partition.core_states()
    n_states, n_actions, k = states.shape[0], actions.shape[0], partition.num_memberships
    # written in place, chunk by chunk: no list of chunks and a concatenated copy (2x peak)
    next_idx = torch.empty(n_states, n_actions, k, dtype=torch.int32)
    next_w = torch.empty(n_states, n_actions, k, dtype=DTYPE)
    reward = torch.empty(n_states, n_actions, dtype=DTYPE)
    terminal = torch.empty(n_states, n_actions, dtype=torch.bool)
    for s, e, x_next, r, done in _next_states(system, states, actions, chunk_size, progress):
        idx, w = partition.memberships(x_next)
        next_idx[s:e] = idx.reshape(e - s, n_actions, k)
        next_w[s:e] = w.reshape(e - s, n_actions, k)
        reward[s:e] = r.view(e - s, n_actions)
        terminal[s:e] = done.view(e - s, n_actions)
    return DenseTransitions(next_idx, next_w, reward, terminal, actions)


def _check_inputs(system: System, partition, actions: torch.Tensor, chunk_size: int) -> None:
    if actions.ndim != 2 or actions.shape[1] != system.action_dim:
        raise ValueError(
            f"actions must have shape (M, {system.action_dim}) for {system.name}, "
            f"got {tuple(actions.shape)}"
        )
    if partition.ndim != system.state_dim:
        raise ValueError(
            f"the partition has {partition.ndim} dimensions but {system.name} has "
            f"{system.state_dim} states"
        )
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be positive, got {chunk_size}")


def _next_states(system: System, states, actions, chunk_size: int, progress: bool):
    """``(start, end, x_next, reward, done)`` for the cores ``states[start:end]`` times every
    action, chunk by chunk, each chunk in one thread (see :func:`sample_transitions`)."""
    n_states, n_actions = states.shape[0], actions.shape[0]
    starts = range(0, n_states, chunk_size)
    bar = tqdm(starts, desc=f"sampling {system.name}", disable=not progress, unit="chunk")
    with one_thread():  # the result must not depend on the thread count
        for s in bar:
            e = min(s + chunk_size, n_states)
            x = states[s:e].repeat_interleave(n_actions, dim=0)
            u = actions.repeat(e - s, 1)
            x_next, r, done = system.transition(x, u)
            _check_finite(system, x, u, x_next, r, s, n_actions)
            yield s, e, x_next, r, done


def _check_finite(system: System, x, u, x_next, r, first: int, per_core: int = 1) -> None:
    """Raise :class:`NonFiniteError` naming the first transition ``(x, u) -> (x_next, r)`` of a
    chunk that is NaN or infinite; ``first`` is the chunk's first core, ``per_core`` the
    transitions per core (the chunk's rows are core-major)."""
    finite = torch.isfinite(x_next).all(1) & torch.isfinite(r)
    if bool(finite.all()):
        return
    i = int((~finite).nonzero()[0])
    state, action, after = (vector_text(v[i].tolist()) for v in (x, u, x_next))
    raise NonFiniteError(
        f"{system.name}: sampling core {first + i // per_core} at state {state} under action "
        f"{action} gave next state {after} and reward {float(r[i]):.6g}; the system's "
        f"transition must be finite on the whole grid (check its model there, or the grid)"
    )
