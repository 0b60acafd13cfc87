"""Transition sampling on the cores of a fuzzy partition."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from pdtorch import systems
from pdtorch.errors import NonFiniteError, UserError
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import Transitions, action_grid, sample_transitions
from pdtorch.systems.pendulum import Pendulum

F64 = torch.float64


def pendulum_setup():
    system = systems.make("pendulum")
    part = FuzzyPartition(
        [make_cores(-math.pi, math.pi, 8, periodic=True), make_cores(-30.0, 30.0, 7, center=0.0)],
        system.periodic,
    )
    return system, part, action_grid(system.discrete_actions())


def car_setup():
    system = systems.make("mountain_car_3d")
    part = FuzzyPartition(
        [
            make_cores(-1.2, 0.6, 5, center=0.5),
            make_cores(-1.2, 0.6, 5, center=0.5),
            make_cores(-0.07, 0.07, 3, center=0.0),
            make_cores(-0.07, 0.07, 3, center=0.0),
        ],
        system.periodic,
    )
    return system, part, action_grid(system.discrete_actions())


def test_action_grid_order_and_errors():
    grid = action_grid([[-1.0, 1.0], [0.0, 2.0, 3.0]])
    assert grid.tolist() == [[-1, 0], [-1, 2], [-1, 3], [1, 0], [1, 2], [1, 3]]
    with pytest.raises(ValueError, match="at least one value"):
        action_grid([[1.0], []])


@pytest.mark.parametrize("setup", [pendulum_setup, car_setup])
def test_shapes_and_dtypes(setup):
    system, part, actions = setup()
    tr = sample_transitions(system, part, actions)
    n, m, d = part.num_cores, actions.shape[0], system.state_dim
    assert tr.base.shape == (n, m) and tr.base.dtype == torch.int32
    assert tr.frac.shape == (d, n, m) and tr.frac.dtype == F64
    assert tr.reward.shape == (n, m) and tr.terminal.shape == (n, m)
    assert tr.terminal.dtype == torch.bool and not tr.terminal.any()
    assert torch.equal(tr.actions, actions)
    assert tr.num_states == n and tr.num_actions == m
    assert tr.grid_shape == part.shape and tr.periodic == part.periodic
    assert (tr.base >= 0).all() and (tr.base < math.prod(tr.ext_shape)).all()
    assert ((tr.frac >= 0) & (tr.frac <= 1)).all()
    dense = tr.dense()
    assert dense.next_idx.shape == (n, m, 2**d) and dense.next_idx.dtype == torch.int32
    assert (dense.next_idx >= 0).all() and (dense.next_idx < n).all()
    assert torch.allclose(dense.next_w.sum(-1), torch.ones(n, m, dtype=F64), atol=1e-12)
    assert (dense.next_w >= 0).all()


FIELDS = ("base", "frac", "reward", "terminal")


@pytest.mark.parametrize("setup", [pendulum_setup, car_setup])
def test_chunked_equals_unchunked(setup):
    system, part, actions = setup()
    whole = sample_transitions(system, part, actions, chunk_size=10**6)
    for chunk in (1, 7, 50):
        parts = sample_transitions(system, part, actions, chunk_size=chunk)
        for name in FIELDS:
            assert torch.equal(getattr(parts, name), getattr(whole, name)), (chunk, name)


@pytest.mark.parametrize("setup", [pendulum_setup, car_setup])
def test_entries_equal_system_step_and_reward(setup):
    system, part, actions = setup()
    tr = sample_transitions(system, part, actions, chunk_size=5)
    dense = tr.dense()
    cores = part.core_states()
    for i in (0, 3, part.num_cores // 2, part.num_cores - 1):
        for j in range(actions.shape[0]):
            x, u = cores[i : i + 1], actions[j : j + 1]
            x_next = system.step(x, u)
            assert float(tr.reward[i, j]) == float(system.reward(x, u, x_next)[0])
            idx, w = part.memberships(x_next)
            assert torch.equal(dense.next_idx[i, j].long(), idx[0])
            assert torch.equal(dense.next_w[i, j], w[0])
            lo, t = part.cells(x_next)
            assert torch.equal(tr.frac[:, i, j], t[:, 0])


def test_memberships_reproduce_next_states():
    """sum_k phi_k(x') c_k = x' for next states inside the (non-periodic) grid: the stored
    cells point at the right cores, not just any cores with the right weights."""
    system, part, actions = car_setup()
    tr = sample_transitions(system, part, actions).dense()
    cores = part.core_states()
    recon = (cores[tr.next_idx.long()] * tr.next_w.unsqueeze(-1)).sum(-2)  # (N, M, n)
    x = cores.repeat_interleave(actions.shape[0], 0)
    x_next = system.step(x, actions.repeat(part.num_cores, 1)).view(part.num_cores, -1, 4)
    assert torch.allclose(recon, x_next, atol=1e-12)


def test_bad_inputs_are_rejected():
    system, part, actions = pendulum_setup()
    with pytest.raises(ValueError, match=r"actions must have shape \(M, 1\)"):
        sample_transitions(system, part, actions.flatten())
    with pytest.raises(ValueError, match=r"actions must have shape \(M, 1\)"):
        sample_transitions(system, part, torch.zeros(3, 2, dtype=F64))
    with pytest.raises(ValueError, match="chunk_size"):
        sample_transitions(system, part, actions, chunk_size=0)
    _, car_part, _ = car_setup()
    with pytest.raises(ValueError, match="4 dimensions but pendulum has 2"):
        sample_transitions(system, car_part, actions)


def test_non_finite_transition_is_reported():
    system = systems.make("pendulum", J=0.0)  # division by zero inertia
    part = FuzzyPartition(
        [make_cores(-math.pi, math.pi, 4, periodic=True), torch.tensor([-1.0, 1.0])], [True, False]
    )
    with pytest.raises(NonFiniteError, match="non-finite value: pendulum: sampling core 0 at"):
        try:
            sample_transitions(system, part, action_grid(system.discrete_actions()))
        except NonFiniteError as exc:
            raise NonFiniteError(exc.one_line()) from None


@dataclasses.dataclass(frozen=True)
class NanAtOneCore(Pendulum):
    """NaN next state at one core, under one action only."""

    name = "nan_at_one_core"

    def transition(self, x, u):
        x_next, r, done = super().transition(x, u)
        core = pendulum_setup()[1].core_states()[BAD_CORE]
        hit = (x == core).all(1) & (u[:, 0] == BAD_ACTION)
        return torch.where(hit[:, None], torch.nan, x_next), r, done


BAD_CORE, BAD_ACTION = 13, 3.0


@pytest.mark.parametrize("chunk_size", [1, 4, 5, 4096])
def test_a_nan_at_one_core_names_that_core_state_and_action(chunk_size):
    """The core index counts across chunks and actions (rows are core-major)."""
    _, part, actions = pendulum_setup()
    system = NanAtOneCore()
    x = part.core_states()[BAD_CORE]
    with pytest.raises(NonFiniteError) as err:
        sample_transitions(system, part, actions, chunk_size=chunk_size)
    expected = (
        f"non-finite value: nan_at_one_core: sampling core {BAD_CORE} at state "
        f"[{x[0]:.6g}, {x[1]:.6g}] under action [{BAD_ACTION:g}] gave next state [nan, nan] and "
        f"reward "
    )
    line = err.value.one_line()
    assert line.startswith(expected) and "\n" not in line, line
    assert isinstance(err.value, UserError)  # one line and exit status 2 from the command line


def test_save_load_round_trip(tmp_path):
    system, part, actions = pendulum_setup()
    tr = sample_transitions(system, part, actions)
    tr.save(tmp_path / "t.pt", system=system, config_hash="abc")
    back = Transitions.load(tmp_path / "t.pt", config_hash="abc")
    for name in (*FIELDS, "actions"):
        assert torch.equal(getattr(back, name), getattr(tr, name))
    assert back.grid_shape == tr.grid_shape and back.periodic == tr.periodic


def test_old_format_is_refused_clearly(tmp_path):
    from pdtorch.io import ArtifactError, save_artifact

    save_artifact(tmp_path / "old.pt", "transitions", {"config_hash": "abc"}, version=1)
    with pytest.raises(
        ArtifactError,
        match=r"transitions/1.*expected 'pdtorch.transitions/2'.*remake it with rule sample",
    ):
        Transitions.load(tmp_path / "old.pt")
