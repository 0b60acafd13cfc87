"""``pdtorch.solver``: system, partition and actions to a V-function, checked against its
pieces, and good enough on a small grid for the greedy policy to swing the pendulum up."""

from __future__ import annotations

import math

import pytest
import torch

from pdtorch import systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import action_grid, sample_transitions
from pdtorch.solver import solve, solve_sampled
from pdtorch.vfunction import ValueFunction, VFunction
from pdtorch.viteration import fuzzy_v_iteration


def pendulum_partition(system, angles: int, speeds: int) -> FuzzyPartition:
    return FuzzyPartition(
        [
            make_cores(-math.pi, math.pi, angles, periodic=True),
            make_cores(-system.max_speed, system.max_speed, speeds, center=0.0, exponent=1.5),
        ],
        system.periodic,
    )


def test_solve_is_sampling_then_v_iteration():
    """Same values as the pieces called by hand, with the provenance of the run."""
    system = systems.make("pendulum", gamma=0.9)
    partition = pendulum_partition(system, 8, 7)
    actions = action_grid(system.discrete_actions())
    vf = solve(system, partition, actions, epsilon=1e-4, max_iterations=500)
    by_hand = fuzzy_v_iteration(
        sample_transitions(system, partition, actions), 0.9, 1e-4, max_iterations=500
    )
    assert isinstance(vf, VFunction) and isinstance(vf, ValueFunction)
    assert torch.equal(vf.values, by_hand.values)
    assert vf.iterations == by_hand.iterations and vf.residuals == by_hand.residuals
    assert vf.converged and vf.residuals[-1] <= 1e-4
    assert vf.gamma == 0.9 and vf.epsilon == 1e-4 and vf.system is system
    assert vf.partition is partition and torch.equal(vf.actions, actions)
    # the V-function interpolates its values at the cores
    assert torch.allclose(vf(partition.core_states()), vf.values, atol=1e-12, rtol=0)


def test_solve_reports_a_run_stopped_at_max_iterations():
    system = systems.make("pendulum")
    partition = pendulum_partition(system, 8, 7)
    vf = solve(
        system, partition, action_grid(system.discrete_actions()), epsilon=1e-9, max_iterations=3
    )
    assert not vf.converged and vf.iterations == 3 and len(vf.residuals) == 3


def test_solve_sampled_rejects_transitions_of_another_grid():
    system = systems.make("pendulum")
    actions = action_grid(system.discrete_actions())
    transitions = sample_transitions(system, pendulum_partition(system, 8, 7), actions)
    with pytest.raises(ValueError, match="56 states but the partition has 30 cores"):
        solve_sampled(system, pendulum_partition(system, 6, 5), transitions, epsilon=1e-3)


def test_the_v_function_is_differentiable_in_the_state():
    """What the Protocol promises: autograd through V equals a central difference."""
    system = systems.make("pendulum")
    partition = pendulum_partition(system, 10, 9)
    vf = solve(system, partition, action_grid(system.discrete_actions()), epsilon=1e-3)
    x = torch.tensor([[0.31, 1.7], [-2.2, -4.1]], dtype=torch.float64, requires_grad=True)
    (grad,) = torch.autograd.grad(vf(x).sum(), x)
    h = 1e-6
    for d in range(2):
        step = torch.zeros(2, dtype=torch.float64)
        step[d] = h
        with torch.no_grad():
            fd = (vf(x + step) - vf(x - step)) / (2 * h)
        assert torch.allclose(grad[:, d], fd, atol=1e-5, rtol=1e-6)
    assert grad.abs().sum() > 0


def test_greedy_discrete_policy_swings_up_and_holds():
    system = systems.make("pendulum")
    partition = pendulum_partition(system, 40, 41)
    actions = action_grid(system.discrete_actions())
    vf = solve(system, partition, actions, epsilon=1e-5)
    assert vf.converged

    x = system.canonical_start()[None]
    assert abs(abs(float(x[0, 0])) - math.pi) < 1e-12  # hanging down
    steps = round(5.0 / system.dt)
    thetas = []
    for _ in range(steps):
        # greedy over U: argmax_u r(x, u) + gamma V(f(x, u)), all actions in one batch
        xs = x.expand(actions.shape[0], -1)
        x_next = system.step(xs, actions)
        q = system.reward(xs, actions, x_next) + system.gamma * vf(x_next)
        x = x_next[int(q.argmax())][None]
        thetas.append(float(x[0, 0]))
    last_second = thetas[-round(1.0 / system.dt) :]
    assert max(abs(th) for th in last_second) < 0.1, last_second
    assert max(abs(th) for th in thetas) > 3.0  # it did start from the bottom
