"""Transition sampling on the cores of a fuzzy partition for every action of a discrete set."""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
from collections.abc import Iterator, Sequence

import torch

from .fuzzy import FuzzyPartition
from .io import load_artifact, save_artifact
from .progress import bar as tqdm
from .systems.base import DTYPE, System


def action_grid(values: Sequence[Sequence[float]]) -> torch.Tensor:
    """Tensor grid of per-dimension action values, ``(M, m)``, last dimension fastest."""
    if not values or any(len(v) == 0 for v in values):
        raise ValueError(f"each action dimension needs at least one value, got {values}")
    return torch.tensor(list(itertools.product(*values)), dtype=DTYPE)


@dataclasses.dataclass
class Transitions:
    """For core i and action j: memberships of the next state, reward, terminal flag.

    ``next_idx``: ``(N, M, 2^n)`` int32 core indices; ``next_w``: ``(N, M, 2^n)`` memberships;
    ``reward``: ``(N, M)``; ``terminal``: ``(N, M)`` bool, the next state is absorbing.
    """

    next_idx: torch.Tensor
    next_w: torch.Tensor
    reward: torch.Tensor
    terminal: torch.Tensor
    actions: torch.Tensor

    @property
    def num_states(self) -> int:
        return self.reward.shape[0]

    @property
    def num_actions(self) -> int:
        return self.reward.shape[1]

    def nbytes(self) -> int:
        return sum(t.element_size() * t.numel() for t in (self.next_idx, self.next_w, self.reward))

    def save(self, path, *, system: System, config_hash: str = "") -> None:
        """Write the transition artifact (atomically)."""
        save_artifact(
            path,
            "transitions",
            {
                "system": system.name,
                "params": system.params(),
                "config_hash": config_hash,
                **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)},
            },
        )

    @classmethod
    def load(
        cls, path, *, config_hash: str | None = None, system: str | None = None
    ) -> Transitions:
        """Read a transition artifact; with ``system``/``config_hash``, insist it matches them."""
        data = load_artifact(path, "transitions", config_hash=config_hash, system=system)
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
    """Next states, rewards and next-state memberships for every core and every action.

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
    states = partition.core_states()
    n_states, n_actions, k = states.shape[0], actions.shape[0], partition.num_memberships
    next_idx = torch.empty(n_states, n_actions, k, dtype=torch.int32)
    next_w = torch.empty(n_states, n_actions, k, dtype=DTYPE)
    reward = torch.empty(n_states, n_actions, dtype=DTYPE)
    terminal = torch.empty(n_states, n_actions, dtype=torch.bool)
    starts = range(0, n_states, chunk_size)
    bar = tqdm(starts, desc=f"sampling {system.name}", disable=not progress, unit="chunk")
    with one_thread():  # see the docstring: the result must not depend on the thread count
        for s in bar:
            e = min(s + chunk_size, n_states)
            x = states[s:e].repeat_interleave(n_actions, dim=0)
            u = actions.repeat(e - s, 1)
            x_next, r, done = system.transition(x, u)
            if not torch.isfinite(x_next).all() or not torch.isfinite(r).all():
                bad = (~torch.isfinite(x_next).all(1)) | (~torch.isfinite(r))
                i = int(bad.nonzero()[0])
                raise FloatingPointError(
                    f"{system.name}: non-finite transition from state {x[i].tolist()} "
                    f"under action {u[i].tolist()}"
                )
            idx, w = partition.memberships(x_next)
            next_idx[s:e] = idx.view(e - s, n_actions, k).to(torch.int32)
            next_w[s:e] = w.view(e - s, n_actions, k)
            reward[s:e] = r.view(e - s, n_actions)
            terminal[s:e] = done.view(e - s, n_actions)
    return Transitions(next_idx, next_w, reward, terminal, actions)
