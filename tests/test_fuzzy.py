"""Fuzzy partition: property tests (hypothesis) and a cross-check against an independent
numpy implementation of the triangular memberships."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pdtorch.fuzzy import FuzzyPartition, make_cores

F64 = torch.float64
TWO_PI = 2 * math.pi


# -------------------------------------------------------------- strategies
@st.composite
def core_vector(draw, periodic: bool) -> np.ndarray:
    """Strictly increasing cores with gaps >= 0.01 (periodic: inside [-pi, pi))."""
    k = draw(st.integers(2, 6))
    if periodic:
        # k distinct points on a grid of 0.01 rad steps inside [-pi, pi)
        steps = int(TWO_PI / 0.01)
        picks = draw(st.lists(st.integers(0, steps - 1), min_size=k, max_size=k, unique=True))
        return np.sort(-math.pi + 0.01 * np.array(picks, dtype=float))
    start = draw(st.floats(-10, 10))
    gaps = draw(st.lists(st.floats(0.01, 5.0), min_size=k - 1, max_size=k - 1))
    return start + np.concatenate([[0.0], np.cumsum(gaps)])


@st.composite
def partition_and_states(draw, allow_periodic: bool = True, far: bool = True):
    n = draw(st.integers(1, 3))
    periodic = [draw(st.booleans()) if allow_periodic else False for _ in range(n)]
    cores = [draw(core_vector(p)) for p in periodic]
    b = draw(st.integers(1, 8))
    spread = 1e3 if far else 0.0
    lows = [c[0] - spread for c in cores]
    highs = [c[-1] + spread for c in cores]
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    x = np.stack([rng.uniform(lo, hi, size=b) for lo, hi in zip(lows, highs, strict=True)], 1)
    # also include the cores themselves and the end points exactly
    corners = np.array([[c[0] for c in cores], [c[-1] for c in cores]])
    x = np.concatenate([x, corners])
    part = FuzzyPartition([torch.tensor(c, dtype=F64) for c in cores], periodic)
    return part, cores, periodic, torch.tensor(x, dtype=F64)


# -------------------------------------------------------------- independent reference
def _wrap(a: np.ndarray) -> np.ndarray:
    return np.mod(a + math.pi, TWO_PI) - math.pi


def reference_dim_memberships(x: np.ndarray, cores: np.ndarray, periodic: bool) -> np.ndarray:
    """(B, k) memberships in one dimension from np.interp of unit hat vectors."""
    k = len(cores)
    out = np.zeros((len(x), k))
    for j in range(k):
        e = np.zeros(k)
        e[j] = 1.0
        if periodic:
            # close the circle: one copy of the last core below, the first above
            xs = np.concatenate([[cores[-1] - TWO_PI], cores, [cores[0] + TWO_PI]])
            ys = np.concatenate([[e[-1]], e, [e[0]]])
            out[:, j] = np.interp(_wrap(x), xs, ys)
        else:
            out[:, j] = np.interp(x, cores, e)  # np.interp saturates beyond the ends
    return out


def reference_dense(x: np.ndarray, cores, periodic) -> np.ndarray:
    """(B, prod k) dense memberships in C order: the outer product of the 1-D ones."""
    dense = np.ones((len(x), 1))
    for d, (c, p) in enumerate(zip(cores, periodic, strict=True)):
        m = reference_dim_memberships(x[:, d], c, p)
        dense = (dense[:, :, None] * m[:, None, :]).reshape(len(x), -1)
    return dense


def dense_from_sparse(idx: torch.Tensor, w: torch.Tensor, num: int) -> np.ndarray:
    dense = torch.zeros(idx.shape[0], num, dtype=w.dtype)
    dense.scatter_add_(1, idx, w)
    return dense.numpy()


# -------------------------------------------------------------- properties
@settings(max_examples=150, deadline=None)
@given(partition_and_states())
def test_memberships_partition_of_unity(data):
    part, _, _, x = data
    idx, w = part.memberships(x)
    assert idx.shape == w.shape == (x.shape[0], 2**part.ndim)
    assert idx.dtype == torch.long
    assert (w >= 0).all()
    assert torch.allclose(w.sum(1), torch.ones(x.shape[0], dtype=F64), atol=1e-12)
    assert (idx >= 0).all() and (idx < part.num_cores).all()
    # at most 2^n distinct cores carry weight
    for row_i, row_w in zip(idx, w, strict=True):
        assert len(set(row_i[row_w > 0].tolist())) <= 2**part.ndim


@settings(max_examples=150, deadline=None)
@given(partition_and_states())
def test_memberships_match_numpy_reference(data):
    part, cores, periodic, x = data
    idx, w = part.memberships(x)
    ours = dense_from_sparse(idx, w, part.num_cores)
    ref = reference_dense(x.numpy(), cores, periodic)
    np.testing.assert_allclose(ours, ref, atol=1e-9)


def test_memberships_small_hand_case():
    # 1-D non-periodic cores [0, 1, 3]: x = 2 is halfway between cores 1 and 2
    part = FuzzyPartition([torch.tensor([0.0, 1.0, 3.0])], [False])
    idx, w = part.memberships(torch.tensor([[2.0], [0.25], [-5.0], [9.0]], dtype=F64))
    dense = dense_from_sparse(idx, w, 3)
    np.testing.assert_allclose(
        dense, [[0, 0.5, 0.5], [0.75, 0.25, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15
    )
    # 1-D periodic cores [-pi/2, 0, pi/2]: the last cell [pi/2, 3pi/2] wraps to -pi/2
    part = FuzzyPartition([torch.tensor([-math.pi / 2, 0.0, math.pi / 2])], [True])
    idx, w = part.memberships(torch.tensor([[math.pi], [-math.pi], [-3 * math.pi / 4]], dtype=F64))
    dense = dense_from_sparse(idx, w, 3)
    np.testing.assert_allclose(dense, [[0.5, 0, 0.5], [0.5, 0, 0.5], [0.75, 0, 0.25]], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(partition_and_states(), st.integers(0, 2**31 - 1))
def test_interpolation_exact_at_cores(data, seed):
    part, _, _, _ = data
    values = torch.tensor(np.random.default_rng(seed).normal(size=part.num_cores), dtype=F64)
    got = part.interpolate(values, part.core_states())
    assert torch.allclose(got, values, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(partition_and_states(allow_periodic=False, far=False), st.integers(0, 2**31 - 1))
def test_interpolation_exact_for_multilinear_functions(data, seed):
    part, _, _, x = data
    n = part.ndim
    coef = np.random.default_rng(seed).normal(size=2**n)

    def f(z: torch.Tensor) -> torch.Tensor:
        # sum over subsets S of coef_S * prod_{d in S} z_d: the general multilinear function
        out = torch.zeros(z.shape[0], dtype=F64)
        for s, bits in enumerate(itertools.product([0, 1], repeat=n)):
            term = torch.full((z.shape[0],), coef[s], dtype=F64)
            for d, b in enumerate(bits):
                if b:
                    term = term * z[:, d]
            out = out + term
        return out

    values = f(part.core_states())
    scale = 1.0 + float(f(x).abs().max())
    assert torch.allclose(part.interpolate(values, x), f(x), atol=1e-9 * scale)


@settings(max_examples=100, deadline=None)
@given(partition_and_states())
def test_saturation_outside_the_grid(data):
    part, cores, periodic, x = data
    clamped = x.clone()
    for d, (c, p) in enumerate(zip(cores, periodic, strict=True)):
        if not p:
            clamped[:, d] = x[:, d].clamp(float(c[0]), float(c[-1]))
    i1, w1 = part.memberships(x)
    i2, w2 = part.memberships(clamped)
    np.testing.assert_allclose(
        dense_from_sparse(i1, w1, part.num_cores),
        dense_from_sparse(i2, w2, part.num_cores),
        atol=1e-12,
    )


@settings(max_examples=100, deadline=None)
@given(partition_and_states(), st.integers(0, 2**31 - 1), st.integers(-3, 3))
def test_periodic_dimensions_are_2pi_periodic(data, seed, turns):
    part, _, periodic, x = data
    values = torch.tensor(np.random.default_rng(seed).normal(size=part.num_cores), dtype=F64)
    shifted = x.clone()
    for d, p in enumerate(periodic):
        if p:
            shifted[:, d] = x[:, d] + turns * TWO_PI
    assert torch.allclose(part.interpolate(values, shifted), part.interpolate(values, x), atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(partition_and_states(), st.integers(0, 2**31 - 1))
def test_wrap_around_continuity_across_pi(data, seed):
    part, _, periodic, x = data
    if not any(periodic):
        return
    values = torch.tensor(np.random.default_rng(seed).normal(size=part.num_cores), dtype=F64)
    d = periodic.index(True)
    below, above = x.clone(), x.clone()
    below[:, d] = math.pi - 1e-9
    above[:, d] = -math.pi + 1e-9
    # the cells have width >= 0.01 and |values| < ~6: the jump over 2e-9 rad is < 2e-6
    diff = (part.interpolate(values, below) - part.interpolate(values, above)).abs()
    assert float(diff.max()) < 1e-5
    exact_pi, minus_pi = x.clone(), x.clone()
    exact_pi[:, d], minus_pi[:, d] = math.pi, -math.pi
    assert torch.allclose(part.interpolate(values, exact_pi), part.interpolate(values, minus_pi))


def test_memberships_are_differentiable():
    part = FuzzyPartition([torch.linspace(-1, 1, 5, dtype=F64)], [False])
    x = torch.tensor([[0.3]], dtype=F64, requires_grad=True)
    values = torch.tensor([0.0, 1.0, 4.0, 9.0, 16.0], dtype=F64)
    part.interpolate(values, x).sum().backward()
    # slope of the linear piece between cores 0.0 (value 4) and 0.5 (value 9)
    assert float(x.grad) == pytest.approx(10.0)


def test_core_states_c_order():
    part = FuzzyPartition([torch.tensor([0.0, 1.0]), torch.tensor([5.0, 6.0, 7.0])], [False, False])
    assert part.core_states().tolist() == [[0, 5], [0, 6], [0, 7], [1, 5], [1, 6], [1, 7]]
    assert part.shape == (2, 3) and part.num_cores == 6 and part.num_memberships == 4


def test_partition_rejects_bad_cores():
    with pytest.raises(ValueError, match="strictly increasing"):
        FuzzyPartition([torch.tensor([0.0, 0.0, 1.0])], [False])
    with pytest.raises(ValueError, match="at least 2 cores"):
        FuzzyPartition([torch.tensor([0.0])], [False])
    with pytest.raises(ValueError, match=r"\[-pi, pi\)"):
        FuzzyPartition([torch.tensor([0.0, math.pi])], [True])
    with pytest.raises(ValueError, match="periodic flags"):
        FuzzyPartition([torch.tensor([0.0, 1.0])], [False, True])
    part = FuzzyPartition([torch.tensor([0.0, 1.0])], [False])
    with pytest.raises(ValueError, match=r"shape \(B, 1\)"):
        part.memberships(torch.zeros(3, 2, dtype=F64))


# -------------------------------------------------------------- make_cores
@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 30),
    st.floats(1.0, 3.0),
    st.floats(0.1, 100.0),
    st.booleans(),
)
def test_make_cores_properties(half, exponent, width, periodic):
    if periodic:
        low, high, count = -math.pi, math.pi, 2 * half + 2
    else:
        low, high, count = -width, width, 2 * half + 1
    cores = make_cores(low, high, count, center=0.0, exponent=exponent, periodic=periodic)
    assert cores.shape == (count,)
    assert (cores[1:] > cores[:-1]).all()
    assert (cores == 0.0).sum() == 1  # the center is a core
    assert float(cores[0]) == low
    if periodic:
        assert float(cores[-1]) < math.pi
        # symmetric on the circle: -pi is its own mirror image, the rest mirror pairwise
        assert torch.allclose(cores[1:], -cores[1:].flip(0), atol=1e-12)
    else:
        assert float(cores[-1]) == high
        assert torch.allclose(cores, -cores.flip(0), atol=1e-12 * width)
    if exponent > 1.05 and count >= 5:
        # denser near the center than at the ends
        gaps = cores.diff()
        assert float(gaps.min()) < float(gaps.max())
        assert float(gaps[count // 2]) < float(gaps[0])


def test_make_cores_off_center_keeps_center_on_a_core():
    cores = make_cores(-1.2, 0.6, 13, center=0.5, exponent=1.5)
    assert (cores == 0.5).sum() == 1 and float(cores[0]) == -1.2 and float(cores[-1]) == 0.6
    assert (cores.diff() > 0).all()
    assert torch.equal(
        make_cores(0.0, 1.0, 5), torch.tensor([0.0, 0.25, 0.5, 0.75, 1.0], dtype=F64)
    )
    # a uniform grid of an odd count on a symmetric range has 0 exactly on its middle core
    for count in (7, 9, 13, 41):
        assert float(make_cores(-2 * math.pi, 2 * math.pi, count)[count // 2]) == 0.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"low": 0.0, "high": 1.0, "count": 1}, "at least 2 cores"),
        ({"low": 0.0, "high": 1.0, "count": 2.5}, "integer"),
        ({"low": 1.0, "high": 0.0, "count": 3}, "low < high"),
        ({"low": -1.0, "high": 1.0, "count": 5, "center": 0.0, "exponent": 0.5}, "exponent"),
        ({"low": -1.0, "high": 1.0, "count": 5, "center": 0.0, "exponent": math.nan}, "exponent"),
        ({"low": -1.0, "high": 1.0, "count": 4, "center": 0.0}, "odd core count"),
        ({"low": -1.0, "high": 1.0, "count": 5, "exponent": 2.0}, "needs a center"),
        ({"low": -1.0, "high": 1.0, "count": 5, "center": 2.0}, "center 2.0"),
        ({"low": -1.0, "high": 1.0, "count": 5, "center": 1.0}, "center 1.0"),
        ({"low": -math.pi, "high": math.pi, "count": 5, "periodic": True}, "even core count"),
        ({"low": 0.0, "high": math.pi, "count": 4, "periodic": True}, r"\[-pi, pi\)"),
        ({"low": 0.0, "high": 1.0, "count": 41, "center": 0.5, "exponent": 200.0}, "strictly"),
    ],
)
def test_make_cores_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_cores(**kwargs)


# ------------------------------------------------------------------ make_cores edge cases
def test_make_cores_edge_cases_by_hand():
    from pdtorch.fuzzy import make_cores

    f64 = torch.float64
    assert torch.equal(make_cores(0.0, 1.0, 2), torch.tensor([0.0, 1.0], dtype=f64))
    assert make_cores(0.0, 1.0, 2).dtype == f64
    with pytest.raises(ValueError, match="at least 2 cores, got count=1"):
        make_cores(0.0, 1.0, 1)
    with pytest.raises(ValueError, match="low < high"):
        make_cores(1.0, 1.0, 3)
    # periodic: [-pi, pi), centred on 0 unless told
    two = make_cores(-math.pi, math.pi, 2, periodic=True)
    assert torch.equal(two, torch.tensor([-math.pi, 0.0], dtype=f64))
    six = make_cores(-math.pi, math.pi, 6, periodic=True)
    assert torch.allclose(six, torch.tensor([-3, -2, -1, 0, 1, 2], dtype=f64) * math.pi / 3)
    with pytest.raises(ValueError, match=r"inside \[-3.14159"):
        make_cores(-math.pi, math.pi, 4, periodic=True, center=math.pi)
    # non-periodic: the centre must lie strictly inside (low, high)
    for bad in (0.0, 4.0):
        with pytest.raises(ValueError, match=r"must lie inside \(0.0, 4.0\)"):
            make_cores(0.0, 4.0, 5, center=bad)
    # an off-centre non-uniform grid: 3 cores left of the centre 1, 3 right, squared spacing
    cores = make_cores(0.0, 4.0, 7, center=1.0, exponent=2.0)
    s = torch.tensor([-1, -2 / 3, -1 / 3, 0, 1 / 3, 2 / 3, 1], dtype=f64)
    w = torch.sign(s) * s**2
    expected = torch.where(w < 0, 1.0 + w * 1.0, 1.0 + w * 3.0)
    assert torch.allclose(cores, expected, atol=1e-15) and cores[3] == 1.0
    with pytest.raises(ValueError, match="needs a center"):
        make_cores(0.0, 4.0, 7, exponent=2.0)


def test_core_states_and_interpolate_shapes():
    p = FuzzyPartition(
        [torch.tensor([0.0, 1.0, 2.0], dtype=F64), torch.tensor([-1.0, 1.0], dtype=F64)],
        [False, False],
    )
    states = p.core_states()
    # "ij" order: the last dimension fastest
    assert states.tolist() == [[0, -1], [0, 1], [1, -1], [1, 1], [2, -1], [2, 1]]
    values = torch.arange(6, dtype=torch.float64)
    x = states.view(2, 3, 2)  # any leading shape
    assert torch.equal(p.interpolate(values, x), values.view(2, 3))
    with pytest.raises(ValueError, match=r"values must have shape \(6,\), got \(5,\)"):
        p.interpolate(values[:5], x)
