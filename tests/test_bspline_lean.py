"""The lean B-spline layout: the same Bellman operator as the dense one, in 1/9 of the memory.

The lean sweep sums the same 3^n weighted core values as the dense CSR row, nested one
dimension at a time instead of as 3^n products: equal up to floating-point reassociation,
so the comparisons are to 1e-12 (relative to the values' scale), not bit for bit.
"""

from __future__ import annotations

import math

import pytest
import torch

from pdtorch import representations, systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.representations.bspline import BSplinePartition
from pdtorch.representations.bspline_lean import (
    append_lean_columns,
    sample_lean_bspline_transitions,
)
from pdtorch.sampling import (
    action_grid,
    append_dense_columns,
    sample_dense_core_actions,
    sample_dense_transitions,
)
from pdtorch.solver import solve
from pdtorch.viteration import fuzzy_v_iteration, make_operator

DT = torch.float64


def grid(system, counts, exponent):
    low, high = system.state_bounds()
    return [
        make_cores(
            float(low[d]),
            float(high[d]),
            counts[d],
            center=system.goal[d],
            exponent=exponent,
            periodic=system.periodic[d],
        )
        for d in range(system.state_dim)
    ]


CASES = [  # (system, counts, exponent): periodic and mirrored ends, uniform and goal-refined
    ("pendulum", [12, 11], 1.0),
    ("pendulum", [12, 11], 2.0),
    ("double_pendulum", [8, 7, 8, 7], 1.3),
    ("mountain_car_3d", [7, 7, 5, 5], 1.5),
]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0]}-{c[2]}")
def layouts(request):
    name, counts, exponent = request.param
    system = systems.make(name)
    part = BSplinePartition(grid(system, counts, exponent), system.periodic)
    actions = action_grid(system.discrete_actions())
    dense = sample_dense_transitions(system, part, actions)
    lean = sample_lean_bspline_transitions(system, part, actions)
    return system, part, actions, dense, lean


def test_lean_stores_the_same_rewards_and_nine_times_fewer_bytes_in_4d(layouts):
    system, part, _, dense, lean = layouts
    assert torch.equal(dense.reward, lean.reward) and torch.equal(dense.terminal, lean.terminal)
    if part.ndim == 4:
        assert dense.nbytes() / lean.nbytes() > 8


def test_lean_backup_and_policy_sweep_equal_the_dense_ones(layouts):
    system, part, _, dense, lean = layouts
    gen = torch.Generator().manual_seed(3)
    v = torch.randn(part.num_cores, dtype=DT, generator=gen) * 100
    d_op, l_op = make_operator(dense), make_operator(lean)
    td, idx = d_op.backup(v, 0.98, torch.empty_like(v), greedy=True)
    tl, idx_l = l_op.backup(v, 0.98, torch.empty_like(v), greedy=True)
    scale = float(v.abs().max())
    assert float((td - tl).abs().max()) <= 1e-12 * scale
    pd = d_op.policy(idx)(v, 0.98, torch.empty_like(v))
    pl = l_op.policy(idx)(v, 0.98, torch.empty_like(v))
    assert float((pd - pl).abs().max()) <= 1e-12 * scale
    # and both are the B-spline interpolation of V at the next states
    x_next, r, _ = system.transition(part.core_states(), dense.actions[idx])
    ref = r + 0.98 * part.interpolate(v, x_next)
    assert float((ref - pl).abs().max()) <= 1e-12 * scale


def test_lean_and_dense_v_iteration_reach_the_same_v(layouts):
    system, part, _, dense, lean = layouts
    rd = fuzzy_v_iteration(dense, system.gamma, 1e-6, max_iterations=3000)
    rl = fuzzy_v_iteration(lean, system.gamma, 1e-6, max_iterations=3000)
    assert rd.iterations == rl.iterations
    assert float((rd.values - rl.values).abs().max()) <= 1e-12 * float(rd.values.abs().max())


def test_per_core_columns_match_the_dense_ones(layouts):
    system, part, actions, dense, lean = layouts
    gen = torch.Generator().manual_seed(5)
    low, high = system.action_bounds()
    extra = low + (high - low) * torch.rand(part.num_cores, 2, system.action_dim, generator=gen)
    d = append_dense_columns(dense, sample_dense_core_actions(system, part, extra))
    lean_extra = sample_lean_bspline_transitions(system, part, extra)
    lean_all = append_lean_columns(lean, lean_extra)
    assert lean_all.num_actions == d.num_actions == actions.shape[0] + 2
    v = torch.randn(part.num_cores, dtype=DT, generator=gen)
    td, _ = make_operator(d).backup(v, 0.9, torch.empty_like(v), greedy=False)
    tl, _ = make_operator(lean_all).backup(v, 0.9, torch.empty_like(v), greedy=False)
    assert float((td - tl).abs().max()) <= 1e-12 * float(v.abs().max())


def test_the_representation_builds_the_same_v_in_both_layouts():
    system = systems.make("pendulum")
    cores = grid(system, [16, 15], 1.5)
    base = solve(
        system,
        FuzzyPartition(cores, system.periodic),
        action_grid(system.discrete_actions()),
        epsilon=1e-6,
    )
    dense = representations.make("bspline", epsilon=1e-6).build(base)
    lean = representations.make("bspline", epsilon=1e-6, layout="lean").build(base)
    mpi = representations.make("bspline", epsilon=1e-6, layout="lean", algorithm="mpi").build(base)
    scale = float(dense.values.abs().max())
    assert float((dense.values - lean.values).abs().max()) <= 1e-12 * scale
    bound = 2 * system.gamma * 1e-6 / (1 - system.gamma)  # both within the bound of V*
    assert float((dense.values - mpi.values).abs().max()) <= bound
    assert lean.info["transition_bytes"] < dense.info["transition_bytes"]
    with pytest.raises(ValueError, match="layout must be 'dense' or 'lean', got 'csr'"):
        representations.make("bspline", layout="csr")
    with pytest.raises(ValueError, match="unknown V-iteration algorithm 'pi'"):
        representations.make("bspline", algorithm="pi")


def test_padded_index_range_is_checked():
    system = systems.make("pendulum")
    big = [
        torch.linspace(-math.pi, math.pi - 1e-3, 50_000, dtype=DT),
        torch.linspace(-1, 1, 50_000),
    ]
    part = BSplinePartition(big, system.periodic)
    with pytest.raises(ValueError, match="exceeds the int32 padded index range"):
        sample_lean_bspline_transitions(system, part, action_grid(system.discrete_actions()))
