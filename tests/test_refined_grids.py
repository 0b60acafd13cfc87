"""Goal-refined grids (grid axes with ``center`` and ``exponent``) under every representation.

On such a grid the cores crowd toward the goal, so the cells there are small and the LQR
ball spans several of them. Every registered representation must handle the non-uniform
cores: partition of unity (constants stay constants), interpolation of the core values where
the representation interpolates (multilinear, pchip), exact reproduction of affine data
along a non-periodic axis where it is a property of the representation, and, for the
B-spline basis, non-negative memberships summing to one, so that V-hat stays a convex
combination of the core values.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pdtorch import config as cfg
from pdtorch import representations, systems
from pdtorch.gain import goal_spacing
from pdtorch.representations.bspline import BSplinePartition, BSplineVFunction
from pdtorch.representations.pchip import PchipVFunction
from pdtorch.vfunction import VFunction

DT = torch.float64

GRIDS = {  # goal-refined grids as a config gives them: the goal is always a core
    "pendulum": [{"count": 20, "exponent": 2.0}, {"count": 21, "exponent": 2.5}],
    "double_pendulum": [
        {"count": 10, "exponent": 2.0},
        {"count": 9, "exponent": 2.0},
        {"count": 10, "exponent": 2.0},
        {"count": 9, "exponent": 2.0},
    ],
    "mountain_car_3d": [
        {"count": 9, "exponent": 2.0},
        {"count": 9, "exponent": 2.0, "center": 0.0},
        {"count": 7, "exponent": 2.0},
        {"count": 7, "exponent": 2.0},
    ],
}


def partition(name: str):
    config = {
        "run": "t",
        "systems": {name: {"grid": GRIDS[name]}},
        "methods": {"discrete": {}},
    }
    return cfg.build_partition(cfg.validate(config), name)


def value_function(rep: str, system, part, values):
    actions = torch.zeros(1, system.action_dim, dtype=DT)
    if rep == "multilinear":
        return VFunction(system, part, values, actions, 0.98, 1e-6, 0, [], True, 0.0)
    cls = {"pchip": PchipVFunction, "bspline": BSplineVFunction}[rep]
    return cls(
        system=system,
        cores=part.cores,
        periodic=part.periodic,
        values=values,
        actions=actions,
        gamma=0.98,
    )


INTERPOLATES = {"multilinear": True, "pchip": True, "bspline": False}
AFFINE_EXACT = {"multilinear": True, "pchip": True, "bspline": False}  # see the B-spline test


def random_states(system, b: int, seed: int) -> torch.Tensor:
    low, high = system.state_bounds()
    gen = torch.Generator().manual_seed(seed)
    return low + (high - low) * torch.rand(b, system.state_dim, generator=gen, dtype=DT)


def test_every_representation_has_a_case():
    assert set(representations.REGISTRY.builtins) == set(INTERPOLATES) == set(AFFINE_EXACT)


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_the_grids_are_refined_at_the_goal(name):
    system, part = systems.make(name), partition(name)
    spacing = goal_spacing(system, [c.numpy() for c in part.cores])
    for d, c in enumerate(part.cores):
        gaps = torch.diff(c)
        center = GRIDS[name][d].get("center", system.goal[d])
        assert (c == center).sum() == 1  # the center (default: the goal) is a core
        assert float(gaps.max()) > 2.0 * float(gaps.min())  # strongly non-uniform
        if center == system.goal[d]:
            assert np.isclose(spacing[d], float(gaps.min()))  # the finest cell is at the goal


@pytest.mark.parametrize("name", sorted(GRIDS))
@pytest.mark.parametrize("rep", sorted(INTERPOLATES))
def test_partition_of_unity_and_interpolation_on_refined_grids(name, rep):
    system, part = systems.make(name), partition(name)
    x = random_states(system, 400, 0)
    const = value_function(rep, system, part, torch.full((part.num_cores,), -3.25, dtype=DT))
    torch.testing.assert_close(const(x), torch.full((400,), -3.25, dtype=DT), rtol=0, atol=1e-12)
    gen = torch.Generator().manual_seed(1)
    values = torch.randn(part.num_cores, generator=gen, dtype=DT)
    vf = value_function(rep, system, part, values)
    cores = part.core_states()
    if INTERPOLATES[rep]:
        torch.testing.assert_close(vf(cores), values, rtol=0, atol=1e-12)
    else:  # a convex combination of the core values: within their range, not through them
        assert float((vf(cores) - values).abs().max()) > 1e-3
        assert float(vf(x).min()) >= float(values.min()) - 1e-12
        assert float(vf(x).max()) <= float(values.max()) + 1e-12
    # affine data along a non-periodic axis (the others constant), away from its end cells
    # (pchip's slope is 0 at the end cores: the saturating extension beyond them is C1)
    d = next(i for i, p in enumerate(system.periodic) if not p)
    slope, c = 0.37, part.cores[d]
    affine = value_function(rep, system, part, 1.0 + slope * cores[:, d])
    x = x[(x[:, d] >= c[1]) & (x[:, d] <= c[-2])]
    assert x.shape[0] > 50
    error = float((affine(x) - (1.0 + slope * x[:, d])).abs().max())
    if AFFINE_EXACT[rep]:
        assert error <= 1e-12
    else:
        assert error > 1e-6  # bspline: see the next test for why, and its bound


@pytest.mark.parametrize("name", sorted(GRIDS))
def test_bspline_memberships_on_refined_grids_and_why_affine_data_bends(name):
    """Non-negative, sum to one, 3^n per state. The quadratic B-spline of core k has its
    Greville point at g_k = (c_{k-1} + 2 c_k + c_{k+1}) / 4, which is c_k only on a uniform
    grid: coefficients 1 + s g_k reproduce the affine 1 + s x exactly (Marsden's identity; away
    from the mirrored ends), so affine *core values* 1 + s c_k bend by s (c_k - g_k)."""
    system, part = systems.make(name), partition(name)
    bs = BSplinePartition(part.cores, part.periodic)
    x = random_states(system, 500, 2)
    idx, w = bs.memberships(x)
    assert idx.shape == (500, 3**system.state_dim)
    assert float(w.min()) >= 0.0
    torch.testing.assert_close(w.sum(1), torch.ones(500, dtype=DT), rtol=0, atol=1e-12)
    d = next(i for i, p in enumerate(system.periodic) if not p)
    c, slope = part.cores[d], 0.37
    greville = c.clone()
    greville[1:-1] = (c[:-2] + 2 * c[1:-1] + c[2:]) / 4
    k = torch.bucketize(part.core_states()[:, d].contiguous(), c)  # index along d
    values = 1.0 + slope * greville[k]
    x = x[(x[:, d] >= c[2]) & (x[:, d] <= c[-3])]
    assert x.shape[0] > 20
    got = bs.interpolate(values, x)
    torch.testing.assert_close(got, 1.0 + slope * x[:, d], rtol=0, atol=1e-12)
    assert float((greville - c).abs().max()) > 1e-3  # non-uniform: the offset is real
