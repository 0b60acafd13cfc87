"""V-function representations: the PCHIP interpolant and the B-spline V-iteration.

PCHIP: exact at the cores, scipy's PchipInterpolator on every grid line (1-D and 2-D
successive), no new extrema (hypothesis), C1 across faces, periodic, saturating.
B-spline: non-negative partition of unity, scipy's BSpline in 1-D, C1, a gamma-contraction,
monotone data stays monotone. Both: artifacts validated on load.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline as ScipyBSpline
from scipy.interpolate import PchipInterpolator

from pdtorch import representations, systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.io import ArtifactError
from pdtorch.representations.bspline import BSplinePartition, _extended
from pdtorch.representations.pchip import PchipVFunction
from pdtorch.sampling import action_grid, sample_dense_transitions, sample_transitions
from pdtorch.testing.pchip_reference import full_stencil_pchip
from pdtorch.vfunction import VFunction
from pdtorch.viteration import bellman_sweep, fuzzy_v_iteration, transition_matrix

DT = torch.float64
PI = math.pi
PENDULUM = systems.make("pendulum")
MCAR = systems.make("mountain_car_3d")  # four non-periodic dimensions


def pchip(cores, periodic, values, system=PENDULUM):
    return PchipVFunction(
        system=system,
        cores=cores,
        periodic=periodic,
        values=values,
        actions=torch.zeros(1, system.action_dim, dtype=DT),
        gamma=0.98,
    )


def pendulum_grid(k0=12, k1=9):
    return [make_cores(-PI, PI, k0, periodic=True), make_cores(-20.0, 20.0, k1, center=0.0)]


def line(f, d, fixed, t):
    """States along dimension ``d`` at values ``t``, the others at ``fixed``."""
    x = torch.tensor(fixed, dtype=DT).repeat(t.numel(), 1)
    x[:, d] = t
    return f(x)


def periodic_reference(cores, values):
    """scipy's PCHIP on three turns of periodic data: the middle turn is the periodic one."""
    c = cores.numpy()
    return PchipInterpolator(np.concatenate([c - 2 * PI, c, c + 2 * PI]), np.tile(values, 3))


# ----------------------------------------------------------------------------- pchip
def test_pchip_interpolates_every_core_exactly():
    cores = pendulum_grid()
    v = torch.randn(12 * 9, dtype=DT, generator=torch.Generator().manual_seed(0))
    f = pchip(cores, (True, False), v)
    assert torch.allclose(f(f.core_states()), v, atol=1e-13, rtol=0)


def test_pchip_matches_scipy_along_grid_lines_in_1d():
    cores = pendulum_grid()
    v = torch.randn(12, 9, dtype=DT, generator=torch.Generator().manual_seed(1))
    f = pchip(cores, (True, False), v.reshape(-1))
    c0, c1 = cores
    # non-periodic velocity: scipy's end slopes differ (ours are 0 for saturation), so
    # compare on the cells away from the two end cores
    t = torch.linspace(float(c1[1]), float(c1[-2]), 301, dtype=DT)
    for i in (0, 3, 11):
        ref = PchipInterpolator(c1.numpy(), v[i].numpy())(t.numpy())
        assert np.abs(line(f, 1, [float(c0[i]), 0.0], t).numpy() - ref).max() < 1e-12
    # periodic angle: everywhere, including the wrapping cell
    t = torch.linspace(-PI, PI, 401, dtype=DT)[:-1]
    for j in (0, 4, 8):
        ref = periodic_reference(c0, v[:, j].numpy())(t.numpy())
        assert np.abs(line(f, 0, [0.0, float(c1[j])], t).numpy() - ref).max() < 1e-12


def test_pchip_is_successive_scipy_pchip_in_2d():
    cores = pendulum_grid()
    gen = torch.Generator().manual_seed(2)
    v = torch.randn(12, 9, dtype=DT, generator=gen)
    f = pchip(cores, (True, False), v.reshape(-1))
    c0, c1 = (c.numpy() for c in cores)
    pts = torch.stack(
        [
            torch.rand(40, dtype=DT, generator=gen) * 2 * PI - PI,
            torch.rand(40, dtype=DT, generator=gen) * (c1[-2] - c1[1]) + c1[1],
        ],
        dim=1,
    )
    ref = []
    for p in pts.numpy():  # velocity first (the last dimension), then the angle
        g = np.array([PchipInterpolator(c1, v[i].numpy())(p[1]) for i in range(12)])
        ref.append(periodic_reference(torch.from_numpy(c0), g)(p[0]))
    assert np.abs(f(pts).numpy() - np.array(ref)).max() < 1e-12


def _extrema(y: np.ndarray) -> int:
    """Strict interior local extrema of a sampled curve (plateaus count once)."""
    d = np.sign(np.diff(y))
    d = d[d != 0]
    return int((d[1:] != d[:-1]).sum())


@settings(max_examples=40, deadline=None)
@given(
    k=st.integers(4, 9),
    exponent=st.floats(1.0, 2.5),
    seed=st.integers(0, 2**31 - 1),
    shape=st.sampled_from(["monotone", "unimodal", "random"]),
)
def test_pchip_creates_no_new_extrema_along_an_axis(k, exponent, seed, shape):
    """Along every grid line: monotone data gives a monotone curve, unimodal one maximum,
    and any data no interior extremum inside a cell (each cell stays between its ends)."""
    gen = np.random.default_rng(seed)
    c1 = make_cores(-5.0, 5.0, 2 * (k // 2) + 1, center=0.0, exponent=exponent)
    n1 = c1.numel()
    cores = [make_cores(-PI, PI, 6, periodic=True), c1]
    steps = gen.exponential(size=(6, n1))
    steps[gen.random(steps.shape) < 0.2] = 0.0  # plateaus
    if shape == "monotone":
        data = np.cumsum(steps, axis=1)
    elif shape == "unimodal":
        peak = gen.integers(1, n1 - 1)
        sign = np.where(np.arange(n1) <= peak, 1.0, -1.0)
        data = np.cumsum(steps * sign, axis=1)
    else:
        data = gen.normal(size=(6, n1))
    f = pchip(cores, (True, False), torch.from_numpy(data.reshape(-1)))
    t = torch.linspace(-6.0, 6.0, 2001, dtype=DT)
    for i in range(6):
        y = line(f, 1, [float(cores[0][i]), 0.0], t).numpy()
        if shape == "monotone":
            assert np.all(np.diff(y) >= -1e-12)
        elif shape == "unimodal":
            assert _extrema(np.round(y, 10)) <= 1
        # every cell between its end values: no extremum the data does not have
        cell = (torch.searchsorted(c1, t.clamp(c1[0], c1[-1]), right=True) - 1).clamp(0, n1 - 2)
        a, b = data[i][cell.numpy()], data[i][cell.numpy() + 1]
        assert np.all(y >= np.minimum(a, b) - 1e-12) and np.all(y <= np.maximum(a, b) + 1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_pchip_stays_within_its_cell_corner_values_in_4d(seed):
    gen = torch.Generator().manual_seed(seed)
    low, high = MCAR.state_bounds()
    cores = [
        make_cores(float(low[d]), float(high[d]), 5 + d, center=float(MCAR.goal[d]), exponent=1.5)
        if (5 + d) % 2
        else make_cores(float(low[d]), float(high[d]), 5 + d)
        for d in range(4)
    ]
    shape = [c.numel() for c in cores]
    v = torch.randn(math.prod(shape), dtype=DT, generator=gen)
    f = pchip(cores, (False,) * 4, v, system=MCAR)
    x = low + (high - low) * torch.rand(200, 4, dtype=DT, generator=gen)
    y = f(x)
    grid = v.view(*shape)
    for p, val in zip(x, y, strict=True):
        lo = [
            int(torch.searchsorted(c, p[d], right=True).clamp(1, len(c) - 1)) - 1
            for d, c in enumerate(cores)
        ]
        corner = grid[tuple(slice(i, i + 2) for i in lo)]
        assert corner.min() - 1e-12 <= val <= corner.max() + 1e-12


def test_pchip_has_no_new_extrema_along_the_axes_of_a_real_vfunction(small_pendulum):
    f = representations.make("pchip").build(small_pendulum)
    c0, c1 = small_pendulum.partition.cores
    v = small_pendulum.values.view(len(c0), len(c1))
    t0 = torch.linspace(-PI, PI, 2001, dtype=DT)[:-1]
    t1 = torch.linspace(float(c1[0]), float(c1[-1]), 2001, dtype=DT)
    for j in range(len(c1)):  # along theta, every velocity core (periodic data: cyclic count)
        y = line(f, 0, [0.0, float(c1[j])], t0).numpy()
        data = v[:, j].numpy()
        assert _extrema(np.r_[y, y[:1]]) <= _extrema(np.r_[data, data[:1], data[1:2]]) + 1
    for i in range(len(c0)):  # along the velocity, every angle core
        y = line(f, 1, [float(c0[i]), 0.0], t1).numpy()
        assert _extrema(y) <= _extrema(v[i].numpy())


def test_pchip_is_c1_across_cell_faces_and_periodic():
    cores = pendulum_grid()
    v = torch.randn(12 * 9, dtype=DT, generator=torch.Generator().manual_seed(3))
    f = pchip(cores, (True, False), v)
    h = 1e-7

    def grad(x):
        x = torch.tensor(x, dtype=DT).unsqueeze(0).requires_grad_(True)
        (g,) = torch.autograd.grad(f(x).sum(), x)
        return g[0]

    off = [0.37, 3.3]  # off-grid in the other dimension
    for face in cores[1][1:-1].tolist():  # velocity faces
        a, b = grad([off[0], face - h]), grad([off[0], face + h])
        assert torch.allclose(a, b, atol=1e-5, rtol=1e-5), (face, a, b)
    for face in cores[0].tolist():  # angle faces, including the wrap at -pi
        a, b = grad([face - h, off[1]]), grad([face + h, off[1]])
        assert torch.allclose(a, b, atol=1e-5, rtol=1e-5), (face, a, b)
    t = torch.linspace(-PI, PI, 50, dtype=DT)
    assert torch.allclose(line(f, 0, [0, 3.3], t), line(f, 0, [0, 3.3], t + 2 * PI))


def test_pchip_saturates_beyond_the_end_cores_with_zero_slope():
    cores = pendulum_grid()
    v = torch.randn(12 * 9, dtype=DT, generator=torch.Generator().manual_seed(4))
    f = pchip(cores, (True, False), v)
    x = torch.tensor([[0.5, 20.0], [0.5, 35.0], [0.5, -20.0], [0.5, -99.0]], dtype=DT)
    y = f(x)
    assert y[0] == y[1] and y[2] == y[3]
    x = torch.tensor([[0.5, 20.0 - 1e-6], [0.5, -20.0 + 1e-6]], dtype=DT).requires_grad_(True)
    (g,) = torch.autograd.grad(f(x).sum(), x)
    assert g[:, 1].abs().max() < 1e-4  # slope 0 at the end core: the constant extension is C1


@settings(max_examples=30, deadline=None)
@given(
    periodic=st.sampled_from([2, 4]).flatmap(
        lambda n: st.lists(st.booleans(), min_size=n, max_size=n)
    ),
    seed=st.integers(0, 2**31 - 1),
)
def test_pchip_precomputed_first_stage_slopes_give_the_same_bits(periodic, seed):
    # the first stage's slopes are computed once per V-function, not per point: values and
    # gradients must equal the straightforward evaluation exactly, inside and outside the box
    gen = torch.Generator().manual_seed(seed)
    half = torch.randint(2, 5, (len(periodic),), generator=gen).tolist()
    counts = [2 * h + (not per) for h, per in zip(half, periodic, strict=True)]  # centred: odd
    cores = [
        make_cores(-PI, PI, k, periodic=True)
        if per
        else make_cores(-2.0, 3.0, k, center=0.5, exponent=1.4)
        for k, per in zip(counts, periodic, strict=True)
    ]
    v = torch.randn(math.prod(counts), dtype=DT, generator=gen)
    f = pchip(cores, tuple(periodic), v, system=PENDULUM if len(periodic) == 2 else MCAR)
    x = (torch.rand(300, len(periodic), dtype=DT, generator=gen) * 10 - 5).requires_grad_(True)
    y = f(x)
    (g,) = torch.autograd.grad(y.sum(), x)
    xr = x.detach().clone().requires_grad_(True)
    yr = full_stencil_pchip(f, xr)
    (gr,) = torch.autograd.grad(yr.sum(), xr)
    assert torch.equal(y, yr)
    assert torch.equal(g, gr)


def test_pchip_rejects_bad_input():
    with pytest.raises(ValueError, match="values must have shape"):
        pchip(pendulum_grid(), (True, False), torch.zeros(5, dtype=DT))
    f = pchip(pendulum_grid(), (True, False), torch.zeros(108, dtype=DT))
    with pytest.raises(ValueError, match="states must have shape"):
        f(torch.zeros(3, 3, dtype=DT))


# --------------------------------------------------------------------------- bspline
@settings(max_examples=40, deadline=None)
@given(
    k=st.integers(4, 10),
    exponent=st.floats(1.0, 2.5),
    periodic=st.booleans(),
    seed=st.integers(0, 2**31 - 1),
)
def test_bspline_memberships_are_a_nonnegative_partition_of_unity(k, exponent, periodic, seed):
    gen = torch.Generator().manual_seed(seed)
    if periodic:
        c = make_cores(-PI, PI, 2 * (k // 2), periodic=True, exponent=exponent)
    else:
        c = make_cores(-2.0, 3.0, 2 * (k // 2) + 1, center=0.5, exponent=exponent)
    p = BSplinePartition([c, make_cores(-1.0, 1.0, 5)], [periodic, False])
    x = torch.rand(500, 2, dtype=DT, generator=gen) * 10 - 5  # also far outside the box
    idx, w = p.memberships(x)
    assert idx.shape == (500, 9) and (idx >= 0).all() and (idx < p.num_cores).all()
    assert (w >= 0).all()
    assert torch.allclose(w.sum(1), torch.ones(500, dtype=DT), atol=1e-14, rtol=0)


def test_bspline_matches_scipy_bspline_in_1d():
    c = make_cores(-5.0, 5.0, 9, center=0.0, exponent=1.5)
    p = BSplinePartition([c], [False])
    v = torch.randn(9, dtype=DT, generator=torch.Generator().manual_seed(5))
    pos, fold = _extended(c, False)
    knots = ((pos[1:] + pos[:-1]) / 2).numpy()
    # the B-spline on knots[i..i+3] belongs to the core of extended index i + 2
    coef = v[fold].numpy()[2 : 2 + len(knots) - 3]
    x = torch.linspace(float(c[0]), float(c[-1]), 999, dtype=DT)
    ref = ScipyBSpline(knots, coef, 2)(x.numpy())
    assert np.abs(p.interpolate(v, x[:, None]).numpy() - ref).max() < 1e-13


def test_bspline_is_c1_symmetric_at_the_ends_and_periodic():
    c = make_cores(-5.0, 5.0, 9, center=0.0, exponent=1.5)
    cp = make_cores(-PI, PI, 10, periodic=True, exponent=1.3)
    p = BSplinePartition([cp, c], [True, False])
    v = torch.randn(90, dtype=DT, generator=torch.Generator().manual_seed(6))
    pos, _ = _extended(c, False)
    knots = (pos[1:] + pos[:-1]) / 2
    knots = knots[(knots > c[0]) & (knots < c[-1])].tolist()

    def grad(x):
        x = torch.tensor(x, dtype=DT).unsqueeze(0).requires_grad_(True)
        (g,) = torch.autograd.grad(p.interpolate(v, x).sum(), x)
        return g[0]

    h = 1e-7
    for knot in knots:  # C1 across the knots of the non-periodic dimension
        assert torch.allclose(grad([0.3, knot - h]), grad([0.3, knot + h]), atol=1e-5)
    for end in (-5.0 + 1e-9, 5.0 - 1e-9):  # zero slope at the end cores
        assert abs(float(grad([0.3, end])[1])) < 1e-6
    x = torch.tensor([[0.3, 5.0], [0.3, 50.0]], dtype=DT)
    assert p.interpolate(v, x)[0] == p.interpolate(v, x)[1]
    t = torch.linspace(-PI, PI, 77, dtype=DT)
    xa = torch.stack([t, torch.full_like(t, 0.7)], 1)
    xb = torch.stack([t + 2 * PI, torch.full_like(t, 0.7)], 1)
    assert torch.allclose(p.interpolate(v, xa), p.interpolate(v, xb), atol=1e-13)
    assert torch.allclose(grad([PI - 1e-9, 0.7]), grad([-PI + 1e-9, 0.7]), atol=1e-5)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_bspline_keeps_monotone_data_monotone_everywhere(seed):
    gen = np.random.default_rng(seed)
    c0 = make_cores(-PI, PI, 8, periodic=True)
    c1 = make_cores(-3.0, 3.0, 9, center=0.0, exponent=1.7)
    data = np.cumsum(gen.exponential(size=(8, 9)), axis=1)  # increasing along dimension 1
    p = BSplinePartition([c0, c1], [True, False])
    v = torch.from_numpy(data.reshape(-1))
    t = torch.linspace(-4, 4, 801, dtype=DT)
    for a in gen.uniform(-PI, PI, size=5):  # off-grid lines too
        y = p.interpolate(v, torch.stack([torch.full_like(t, a), t], 1)).numpy()
        assert np.all(np.diff(y) >= -1e-12)


def test_bspline_bellman_operator_is_a_gamma_contraction(small_pendulum):
    part = BSplinePartition(small_pendulum.partition.cores, small_pendulum.partition.periodic)
    tr = sample_dense_transitions(PENDULUM, part, small_pendulum.actions)
    assert tr.next_idx.shape[-1] == 9
    matrix = transition_matrix(tr)
    # the sparse rows (duplicate columns at the mirrored ends included) are the memberships
    x_next = PENDULUM.step(
        part.core_states().repeat_interleave(tr.num_actions, 0),
        small_pendulum.actions.repeat(tr.num_states, 1),
    )
    gen = torch.Generator().manual_seed(7)
    v1 = torch.randn(tr.num_states, dtype=DT, generator=gen) * 10
    v2 = torch.randn(tr.num_states, dtype=DT, generator=gen) * 10
    assert torch.allclose(matrix @ v1, part.interpolate(v1, x_next), atol=1e-12)
    t1, _ = bellman_sweep(matrix, tr.reward, v1, 0.98)
    t2, _ = bellman_sweep(matrix, tr.reward, v2, 0.98)
    assert (t1 - t2).abs().max() <= 0.98 * (v1 - v2).abs().max() + 1e-12


def test_bspline_representation_converges_and_is_smooth(small_pendulum):
    f = representations.make("bspline", epsilon=1e-3).build(small_pendulum)
    assert f.info["converged"] and f.info["iterations"] >= 1
    part = BSplinePartition(f.cores, f.periodic)
    tr = sample_dense_transitions(PENDULUM, part, f.actions)
    # the fixed point of the B-spline operator, to within the V-iteration bound
    tv, _ = bellman_sweep(transition_matrix(tr), tr.reward, f.values, f.gamma)
    assert (tv - f.values).abs().max() <= 1e-3 + 1e-12
    x = torch.tensor([[0.1, 0.5]], dtype=DT, requires_grad=True)
    (g,) = torch.autograd.grad(f(x).sum(), x)
    assert torch.isfinite(g).all()


# ------------------------------------------------------------------ registry, artifacts
def test_registry_and_multilinear_is_the_vfunction_itself(small_pendulum):
    # the built-ins (CI installs the example plugin, whose nearest_core joins names())
    assert sorted(representations.REGISTRY.builtins) == ["bspline", "multilinear", "pchip"]
    assert set(representations.REGISTRY.builtins) <= set(representations.names())
    assert representations.make("multilinear").build(small_pendulum) is small_pendulum
    with pytest.raises(ValueError, match="unknown representation 'cubic'"):
        representations.make("cubic")
    with pytest.raises(ValueError, match="unknown parameter"):
        representations.make("pchip", degree=3)
    with pytest.raises(ValueError, match="max_iterations"):
        representations.make("bspline", max_iterations=0)


@pytest.mark.parametrize("name", ["pchip", "bspline"])
def test_artifact_roundtrip_and_validation(name, small_pendulum, tmp_path):
    rep = representations.make(name, **({"epsilon": 1e-2} if name == "bspline" else {}))
    f = rep.build(small_pendulum)
    path = tmp_path / f"{name}.pt"
    f.save(path)
    g = rep.load(path, config_hash=small_pendulum.config_hash, system="pendulum")
    x = torch.tensor([[0.3, -1.0], [3.0, 10.0]], dtype=DT)
    assert torch.equal(f(x), g(x)) and g.params == rep.params()
    with pytest.raises(ArtifactError, match="config hash"):
        rep.load(path, config_hash="other")
    with pytest.raises(ArtifactError, match="not 'double_pendulum'"):
        rep.load(path, system="double_pendulum")
    other = "bspline" if name == "pchip" else "pchip"
    with pytest.raises(ArtifactError, match=f"representation '{name}', not '{other}'"):
        representations.make(other).load(path)
    small_pendulum.save(tmp_path / "ml.pt")
    with pytest.raises(ArtifactError, match=f"representation 'multilinear', not '{name}'"):
        rep.load(tmp_path / "ml.pt")


@pytest.fixture(scope="module")
def small_pendulum() -> VFunction:
    """A tiny pendulum V-function: 12 x 11 cores, 5 actions (~1 s)."""
    low, high = PENDULUM.state_bounds()
    partition = FuzzyPartition(
        [
            make_cores(-PI, PI, 12, periodic=True),
            make_cores(float(low[1]), float(high[1]), 11, center=0.0, exponent=1.5),
        ],
        PENDULUM.periodic,
    )
    actions = action_grid(PENDULUM.discrete_actions())
    transitions = sample_transitions(PENDULUM, partition, actions)
    result = fuzzy_v_iteration(transitions, PENDULUM.gamma, 1e-4, max_iterations=3000)
    return VFunction(
        PENDULUM,
        partition,
        result.values,
        actions,
        PENDULUM.gamma,
        1e-4,
        result.iterations,
        result.residuals,
        result.converged,
        result.wall_time,
        "abc",
    )
