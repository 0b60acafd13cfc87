"""End to end on a small grid: sample, V-iterate, and swing the pendulum up greedily."""

from __future__ import annotations

import math

from pdtorch import systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import action_grid, sample_transitions
from pdtorch.viteration import fuzzy_v_iteration


def test_greedy_discrete_policy_swings_up_and_holds():
    system = systems.make("pendulum")
    partition = FuzzyPartition(
        [
            make_cores(-math.pi, math.pi, 40, periodic=True),
            make_cores(-system.max_speed, system.max_speed, 41, center=0.0, exponent=1.5),
        ],
        system.periodic,
    )
    actions = action_grid(system.discrete_actions())
    transitions = sample_transitions(system, partition, actions)
    result = fuzzy_v_iteration(transitions, system.gamma, 1e-5)
    assert result.converged

    x = system.canonical_start()[None]
    assert abs(abs(float(x[0, 0])) - math.pi) < 1e-12  # hanging down
    steps = round(5.0 / system.dt)
    thetas = []
    for _ in range(steps):
        # greedy over U: argmax_u r(x, u) + gamma V(f(x, u)), all actions in one batch
        xs = x.expand(actions.shape[0], -1)
        x_next = system.step(xs, actions)
        q = system.reward(xs, actions, x_next) + system.gamma * partition.interpolate(
            result.values, x_next
        )
        x = x_next[int(q.argmax())][None]
        thetas.append(float(x[0, 0]))
    last_second = thetas[-round(1.0 / system.dt) :]
    assert max(abs(th) for th in last_second) < 0.1, last_second
    assert max(abs(th) for th in thetas) > 3.0  # it did start from the bottom
