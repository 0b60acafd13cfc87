"""Chebyshev machinery (pdtorch.derivation.chebyshev_poly) and the ``chebyshev`` method."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pdtorch.derivation import chebyshev_poly as cp
from pdtorch.derivation import make
from pdtorch.derivation.chebyshev import Chebyshev
from pdtorch.testing import BoxObjective, CountingObjective

DT = torch.float64


def fake_objective(f, low, high) -> CountingObjective:
    """G = ``f(x (B, n), u (B, K, m)) -> (B, K)`` over the box [low, high], counted."""
    return CountingObjective(BoxObjective(f, low, high))


def test_basis_is_cosine_of_multiple_angles_and_t0_is_one():
    theta = torch.linspace(0.0, math.pi, 17, dtype=DT)
    t = cp.basis(torch.cos(theta), 7)
    assert torch.equal(t[:, 0], torch.ones_like(theta))  # T0 = 1, not the paper's 0
    for n in range(8):
        assert torch.allclose(t[:, n], torch.cos(n * theta), atol=1e-13)


def test_lobatto_nodes_include_the_bounds():
    nodes = cp.lobatto_nodes(6)
    assert nodes[0] == 1.0 and nodes[-1] == -1.0 and nodes[3] == 0.0
    assert torch.allclose(nodes, torch.cos(torch.arange(7, dtype=DT) * math.pi / 6))


@pytest.mark.parametrize("degrees", [[5], [8], [4, 6], [7, 7]])
def test_interpolant_reproduces_polynomials_of_degree_at_most_d(degrees):
    """A random monomial polynomial of per-dimension degree <= d is reproduced everywhere."""
    gen = torch.Generator().manual_seed(1)
    b, m = 3, len(degrees)
    mono = torch.randn(b, *[d + 1 for d in degrees], generator=gen, dtype=DT)

    def poly(ubar):  # (B, K, m) -> (B, K), sum_{j} a_j prod_i ubar_i^{j_i}
        out = mono
        for i, d in enumerate(degrees):
            powers = ubar[..., i, None] ** torch.arange(d + 1, dtype=DT)  # (B, K, d+1)
            out = torch.einsum("bj...,bkj->bk..." if i == 0 else "bkj...,bkj->bk...", out, powers)
        return out

    nodes = cp.node_grid(degrees)
    values = poly(nodes.expand(b, *nodes.shape)).view(b, *[d + 1 for d in degrees])
    coeffs = cp.coefficients(values)
    pts = torch.rand(b, 200, m, generator=gen, dtype=DT) * 2 - 1
    assert torch.allclose(cp.evaluate(coeffs, pts), poly(pts), atol=1e-10, rtol=0)
    # and the grid evaluation agrees with the pointwise one
    axes = [torch.linspace(-1, 1, 5, dtype=DT)] * m
    grid_pts = torch.stack(
        [g.reshape(-1) for g in torch.meshgrid(*axes, indexing="ij")], dim=1
    ).expand(b, -1, -1)
    assert torch.allclose(
        cp.evaluate_grid(coeffs, axes).reshape(b, -1), poly(grid_pts), atol=1e-10, rtol=0
    )


def test_a_lower_degree_interpolant_is_not_exact():
    """The exactness test above can fail: degree d+1 is not reproduced by d nodes + 1."""
    d = 4
    nodes = cp.lobatto_nodes(d)
    f = nodes ** (d + 1)
    coeffs = cp.coefficients(f.view(1, -1))
    u = torch.tensor([[[0.3]]], dtype=DT)
    assert abs(cp.evaluate(coeffs, u).item() - 0.3 ** (d + 1)) > 1e-3


def test_analytic_derivatives_match_autograd():
    gen = torch.Generator().manual_seed(2)
    for shape in [(4, 7), (4, 5, 6), (2, 4, 5, 3)]:
        coeffs = torch.randn(*shape, generator=gen, dtype=DT)
        u = torch.rand(shape[0], 6, len(shape) - 1, generator=gen, dtype=DT) * 2 - 1
        auto, analytic = cp.gradient_hessian(coeffs, u), cp.gradient_hessian_analytic(coeffs, u)
        pairs = zip(auto, analytic, strict=True)
        for a, b in pairs:
            assert torch.allclose(a, b, atol=1e-9, rtol=1e-9)


def quadratic(centre, low, high):
    """Negative quadratic with its (unconstrained) peak at ``centre`` (in action units)."""
    c = torch.tensor(centre, dtype=DT)
    width = torch.tensor(high, dtype=DT) - torch.tensor(low, dtype=DT)

    def f(x, u):
        return -((((u - c) / width) ** 2) * torch.arange(1, c.numel() + 1, dtype=DT)).sum(-1)

    return f


@pytest.mark.parametrize(
    "centre, expected",
    [
        ([0.37], [0.37]),  # interior
        ([4.0], [3.0]),  # beyond the upper bound: on it
        ([0.5, -0.77], [0.5, -0.77]),  # interior, 2-D
        ([-5.0, 0.31], [-3.0, 0.31]),  # one coordinate on a bound
        ([5.0, -2.0], [3.0, -1.0]),  # corner
    ],
)
def test_chebyshev_finds_the_maximiser(centre, expected):
    low, high = [-3.0, -1.0][: len(centre)], [3.0, 1.0][: len(centre)]
    obj = fake_objective(quadratic(centre, low, high), low, high)
    x = torch.zeros(2, 1, dtype=DT)
    res = make("chebyshev", degree=4).derive(obj, x)
    assert torch.allclose(res.actions, torch.tensor([expected] * 2, dtype=DT), atol=1e-7)


def test_chebyshev_on_a_non_polynomial_smooth_function_beats_the_nodes():
    """sin-shaped G: the refined maximiser is better than the best node, close to the truth."""
    obj = fake_objective(lambda x, u: torch.sin(2.0 * u[..., 0] + x[:, :1]), [-1.0], [1.0])
    x = torch.tensor([[0.1], [0.4], [-0.2]], dtype=DT)
    res = make("chebyshev", degree=8).derive(obj, x)
    truth = (math.pi / 2 - x[:, 0]) / 2.0
    # a flat peak: G is within interpolation error of its maximum 1, the argmax within its sqrt
    g = obj.f(x, res.actions.unsqueeze(1)).squeeze(1)
    assert (1.0 - g < 1e-9).all()
    assert torch.allclose(res.actions[:, 0], truth, atol=1e-4)
    nodes = cp.lobatto_nodes(8)
    best_node = obj.f(x, nodes.view(1, -1, 1).expand(3, -1, -1)).max(1).values
    assert (obj.f(x, res.actions.unsqueeze(1)).squeeze(1) > best_node + 1e-6).all()


def test_safeguard_returns_the_best_node_when_the_polynomial_misleads():
    """G equals a polynomial at the nodes (peak between nodes) but is -10 off the nodes."""
    d = 4
    nodes = cp.lobatto_nodes(d)

    def f(x, u):
        q = -((u[..., 0] - 0.4) ** 2)  # the interpolant is exactly q, max at 0.4
        on_node = (u[..., 0, None] - nodes).abs().min(-1).values < 1e-12
        return torch.where(on_node, q, torch.full_like(q, -10.0))

    obj = fake_objective(f, [-1.0], [1.0])
    x = torch.zeros(1, 1, dtype=DT)
    res = make("chebyshev", degree=d).derive(obj, x)
    best = nodes[torch.argmax(-((nodes - 0.4) ** 2))]
    assert res.actions.item() == pytest.approx(best.item(), abs=1e-12)
    assert res.evaluations == d + 2 == obj.total


def test_chebyshev_three_action_dimensions_and_evaluation_count():
    low, high = [-3.0, -1.0, -2.0], [3.0, 1.0, 2.0]
    centre = [1.0, 2.0, -0.5]  # second coordinate beyond its bound
    obj = fake_objective(quadratic(centre, low, high), low, high)
    x = torch.zeros(5, 1, dtype=DT)
    res = make("chebyshev", degree=[3, 4, 5]).derive(obj, x)
    assert res.actions.shape == (5, 3)
    assert torch.allclose(res.actions, torch.tensor([[1.0, 1.0, -0.5]] * 5, dtype=DT), atol=1e-7)
    assert res.evaluations == 4 * 5 * 6 + 1
    assert obj.total / x.shape[0] == res.evaluations


def test_chebyshev_parameters_are_validated():
    with pytest.raises(ValueError, match="degree"):
        Chebyshev(degree=0)
    with pytest.raises(ValueError, match="degree"):
        Chebyshev(degree=[2, 0])
    with pytest.raises(ValueError, match="starts"):
        Chebyshev(starts=0)
    assert Chebyshev(degree=[3, 4]).degree == (3, 4)  # YAML lists become tuples
    obj = fake_objective(quadratic([0.0], [-1.0], [1.0]), [-1.0], [1.0])
    with pytest.raises(ValueError, match="2 entries but the action space has 1"):
        Chebyshev(degree=[3, 4]).derive(obj, torch.zeros(1, 1, dtype=DT))


def test_autograd_refinement_gives_the_same_actions():
    """Newton refinement with torch.autograd derivatives equals the analytic-derivative one."""
    from pdtorch.testing import Landscape

    land = Landscape(2)
    x = land.states(16, "interior", 3)
    a = make("chebyshev", degree=6).derive(land, x).actions
    b = make("chebyshev", degree=6, autograd=True).derive(land, x).actions
    torch.testing.assert_close(a, b, rtol=0, atol=1e-8)


# ------------------------------------------------------------------ two peaks (start selection)
def two_peaks(u: torch.Tensor) -> torch.Tensor:
    """A broad peak near the centre and a higher narrow one at 0.79, between Lobatto nodes."""
    return torch.exp(-(((u + 0.05) / 0.35) ** 2)) + 1.15 * torch.exp(-(((u - 0.79) / 0.1) ** 2))


def _two_peak_interpolant(m: int, degree: int = 16):
    """Coefficients of the degree-16 interpolant of sum_i w_i two_peaks(u_i) over [-1, 1]^m,
    the best node, and the polynomial's brute-force maximum (value, argmax) on a fine grid."""
    weights = [1.0, 0.8][:m]
    nodes = cp.node_grid([degree] * m)
    values = sum(w * two_peaks(nodes[:, i]) for i, w in enumerate(weights))
    coeffs = cp.coefficients(values.view(1, *[degree + 1] * m))
    fine = torch.linspace(-1.0, 1.0, 200_001 if m == 1 else 2001, dtype=DT)
    dense = cp.evaluate_grid(coeffs, [fine] * m).reshape(-1)
    flat = int(dense.argmax())
    idx = [(flat // len(fine) ** (m - 1 - i)) % len(fine) for i in range(m)]
    return coeffs, nodes[values.argmax()], float(dense[flat]), fine[idx]


@pytest.mark.parametrize("m", [1, 2])
def test_maximise_finds_the_global_peak_away_from_the_centre_and_the_best_node(m):
    """Two peaks: a start at the box centre or at the best node climbs the lower one; only
    the dense-grid starts find the global maximum (checked against brute force)."""
    coeffs, best_node, brute_value, brute_u = _two_peak_interpolant(m)
    assert (best_node.abs() < 0.1).all()  # the best node sits on the lower, central peak
    assert (brute_u > 0.7).all()  # the global maximum is the narrow peak
    u, value = cp.maximise(coeffs, extra_starts=best_node.view(1, 1, m))
    assert value.item() >= brute_value - 1e-9
    assert torch.allclose(u[0], brute_u, atol=2e-3)
    # the refined value is the polynomial's at the returned point
    assert value.item() == pytest.approx(cp.evaluate(coeffs, u.view(1, 1, m)).item(), abs=1e-12)
    # a local ascent from the centre alone would stop at the lower peak
    centre_value = cp.evaluate(coeffs, torch.zeros(1, 1, m, dtype=DT)).item()
    assert centre_value < brute_value - 0.02


def test_chebyshev_method_takes_the_higher_peak_between_nodes():
    obj = fake_objective(lambda x, u: two_peaks(u[..., 0]).expand(x.shape[0], -1), [-1.0], [1.0])
    x = torch.zeros(2, 1, dtype=DT)
    res = make("chebyshev", degree=16).derive(obj, x)
    nodes = cp.lobatto_nodes(16)
    best_node = two_peaks(nodes).max()
    g = two_peaks(res.actions[:, 0])
    assert (res.actions[:, 0] > 0.75).all() and (res.actions[:, 0] < 0.85).all()
    assert (g > best_node + 0.1).all()


# ------------------------------------------------------------------ start-grid helpers
@pytest.mark.parametrize("shape", [(3, 2), (2, 7), (4, 3, 5), (2, 2, 2), (1, 6, 1), (3, 4, 4, 3)])
def test_local_maxima_equals_a_maximum_filter(shape):
    """A grid point is a local maximum iff it is >= every neighbour in the action dims (not
    across the batch dim): scipy's 3-wide maximum filter with edge replication."""
    from scipy.ndimage import maximum_filter

    gen = torch.Generator().manual_seed(sum(shape))
    for values in (
        torch.randn(shape, generator=gen, dtype=DT),
        torch.randint(0, 3, shape, generator=gen).to(DT),  # plateaus: ties count as maxima
    ):
        size = (1,) + (3,) * (len(shape) - 1)
        expected = values.numpy() >= maximum_filter(values.numpy(), size=size, mode="nearest")
        assert torch.equal(cp._local_maxima(values), torch.from_numpy(expected))


def test_default_grid_sizes():
    assert [cp.default_grid(m) for m in (1, 2, 3, 4, 5)] == [201, 41, 15, 7, 7]


def test_maximise_uses_the_default_grid_when_none_is_given():
    """grid = 0 means default_grid(m): the same starts, hence the same result, as asking for
    it; a many-peaked polynomial needs it (7 points miss the global peak)."""
    nodes = cp.lobatto_nodes(40)
    values = torch.cos(15 * nodes) + 0.3 * nodes  # 7 peaks, the highest near u = 0.84
    coeffs = cp.coefficients(values.view(1, -1))
    u0, v0 = cp.maximise(coeffs)
    u1, v1 = cp.maximise(coeffs, grid=cp.default_grid(1))
    assert torch.equal(u0, u1) and torch.equal(v0, v1)
    fine = torch.linspace(-1, 1, 200_001, dtype=DT)
    assert v0.item() >= cp.evaluate_grid(coeffs, [fine]).max().item() - 1e-9
    _, v7 = cp.maximise(coeffs, grid=7, starts=1)
    assert v7.item() < v0.item() - 0.05


def test_autograd_hessian_with_a_linear_dimension():
    """Degree 1 in one dimension: its second derivative has no graph; the Hessian row is 0."""
    gen = torch.Generator().manual_seed(3)
    coeffs = torch.randn(2, 2, 4, generator=gen, dtype=DT)  # degrees (1, 3)
    u = torch.rand(2, 5, 2, generator=gen, dtype=DT) * 2 - 1
    p, g, h = cp.gradient_hessian(coeffs, u)
    pa, ga, ha = cp.gradient_hessian_analytic(coeffs, u)
    assert h.shape == (2, 5, 2, 2)
    assert torch.allclose(p, pa, atol=1e-12) and torch.allclose(g, ga, atol=1e-10)
    assert torch.allclose(h, ha, atol=1e-9)
    assert torch.equal(h[..., 0, 0], torch.zeros_like(h[..., 0, 0]))


def test_refinement_on_g_counts_its_evaluations_and_is_never_worse():
    """refine_steps: 2 evaluations per gradient step on G, never below the paper variant."""
    from pdtorch.testing import Landscape, true_maximum

    land = Landscape(2)
    x = land.states(16, "mixed", 4)
    plain = make("chebyshev", degree=3).derive(land, x)
    counting = CountingObjective(land)
    refined = make("chebyshev", degree=3, refine_steps=6).derive(counting, x)
    assert refined.evaluations == 4 * 4 + 1 + 2 * 6 == plain.evaluations + 12
    assert counting.total == refined.evaluations * x.shape[0]
    g_plain = land(x, plain.actions.unsqueeze(1)).squeeze(1)
    g_ref = land(x, refined.actions.unsqueeze(1)).squeeze(1)
    assert (g_ref >= g_plain).all()
    # degree 3 misses the true argmax of this landscape; refinement on G closes most of the gap
    _, g_true = true_maximum(land, x)
    gap_plain, gap_ref = (g_true - g_plain).mean(), (g_true - g_ref).mean()
    assert gap_ref < 0.2 * gap_plain, (gap_plain, gap_ref)
    assert make("chebyshev", refine_steps=0).derive(land, x).evaluations == 82


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"refine_steps": -1}, "refine_steps"),
        ({"refine_steps": 1.5}, "refine_steps"),
        ({"refine_radius": 0.0}, "refine_radius"),
        ({"refine_expand": 0.5}, "refine_expand"),
    ],
)
def test_refinement_parameters_are_validated(bad, match):
    with pytest.raises(ValueError, match=match):
        Chebyshev(**bad)


# ------------------------------------------------------------------ the compiled refinement
def _random_interpolants(seed: int, degrees: list[int], batch: int) -> torch.Tensor:
    """Coefficients of smooth random interpolants: decaying random Chebyshev coefficients."""
    gen = torch.Generator().manual_seed(seed)
    coeffs = torch.randn(batch, *[d + 1 for d in degrees], generator=gen, dtype=DT)
    for i, d in enumerate(degrees):
        decay = 1.0 / (1.0 + torch.arange(d + 1, dtype=DT)) ** 2
        coeffs = coeffs * decay.view(*([1] * (i + 1)), d + 1, *([1] * (len(degrees) - i - 1)))
    return coeffs


def _starts(seed: int, batch: int, s: int, m: int) -> torch.Tensor:
    """Starting points in the box, some of them on its faces (where projection matters)."""
    gen = torch.Generator().manual_seed(seed + 1)
    u = torch.rand(batch, s, m, generator=gen, dtype=DT) * 2.4 - 1.2
    return u.clamp(-1.0, 1.0)


def _steps():
    return 0.5 ** torch.arange(8, dtype=DT), 2.0 * 0.5 ** torch.arange(16, dtype=DT)


@given(
    seed=st.integers(0, 10_000),
    degrees=st.lists(st.integers(1, 9), min_size=1, max_size=3),
)
@settings(max_examples=60, deadline=None)
def test_compiled_refinement_step_matches_the_torch_loop(seed, degrees):
    """One iteration from generic starts: the kernel takes the torch loop's step (values within
    1e-12 relative, points within 1e-9), its values are the polynomial's own at its points,
    and no start gets worse. (Later steps are compared on concave interpolants below: at a
    converged point the gradient is rounding noise, and a gradient step along it may land in
    either implementation's better basin; seen: a jump of 0.2 in value from one ulp.)"""
    m, batch, s = len(degrees), 6, 3
    coeffs = _random_interpolants(seed, degrees, batch)
    u0 = _starts(seed, batch, s, m)
    tn, tg = _steps()
    u_t, p_t = cp._refine(coeffs, u0, 1, tn, tg, autograd=False)
    u_c, p_c = cp._refine_compiled(coeffs, u0, 1, tn, tg)
    scale = 1.0 + p_t.abs()
    assert float(((p_c - p_t).abs() / scale).max()) <= 1e-12
    assert float((u_c - u_t).abs().max()) <= 1e-9
    assert float(((cp.evaluate(coeffs, u_c) - p_c).abs() / scale).max()) <= 1e-13
    assert bool((p_c >= cp.evaluate(coeffs, u0) - 1e-15 * scale).all())
    assert bool((u_c.abs() <= 1.0).all())


@given(
    seed=st.integers(0, 10_000),
    m=st.integers(1, 3),
    degree=st.integers(2, 8),
)
@settings(max_examples=40, deadline=None)
def test_compiled_refinement_converges_with_the_torch_loop_on_concave_interpolants(seed, m, degree):
    """A strictly concave interpolant has one maximiser in the box: both loops, run to their
    stop, reach it (values within 1e-12 relative, points within 1e-6)."""
    gen = torch.Generator().manual_seed(seed)
    centre = torch.rand(m, generator=gen, dtype=DT) * 3.0 - 1.5  # inside the box or beyond
    curv = torch.rand(m, generator=gen, dtype=DT) + 0.5
    nodes = cp.node_grid([degree] * m)
    wiggle = 0.01 * torch.cos(3 * nodes + torch.rand(m, generator=gen, dtype=DT)).sum(-1)
    values = -(curv * (nodes - centre) ** 2).sum(-1) + wiggle  # Hessian <= -1 + 0.18
    coeffs = cp.coefficients(values.view(1, *[degree + 1] * m))
    u0 = _starts(seed, 1, 3, m)
    tn, tg = _steps()
    u_t, p_t = cp._refine(coeffs, u0, 200, tn, tg, autograd=False)
    u_c, p_c = cp._refine_compiled(coeffs, u0, 200, tn, tg)
    assert float(((p_c - p_t).abs() / (1.0 + p_t.abs())).max()) <= 1e-12
    assert float((u_c - u_t).abs().max()) <= 1e-6
    assert float((u_c - u_c[:, :1]).abs().max()) <= 1e-6  # every start: the one maximiser


def test_compiled_refinement_solves_a_concave_quadratic_in_one_newton_step():
    """p(u) = -(u - a)^T A (u - a) is degree 2: the first Newton step lands on a exactly (to
    rounding), and a maximiser outside the box ends on the box's face at the projection."""
    a_inside = torch.tensor([0.3, -0.45], dtype=DT)
    a_outside = torch.tensor([1.7, -0.2], dtype=DT)  # maximiser beyond u_1 = 1
    mat = torch.tensor([[2.0, 0.3], [0.3, 1.0]], dtype=DT)
    nodes = cp.node_grid([2, 2])
    coeffs = torch.cat(
        [
            cp.coefficients((-(((nodes - a) @ mat) * (nodes - a)).sum(-1)).view(1, 3, 3))
            for a in (a_inside, a_outside)
        ]
    )
    u0 = torch.zeros(2, 1, 2, dtype=DT)
    tn, tg = _steps()
    u, p = cp._refine_compiled(coeffs, u0, 1, tn, tg)
    torch.testing.assert_close(u[0, 0], a_inside, rtol=0, atol=1e-14)
    assert abs(float(p[0, 0])) < 1e-14
    u, _ = cp._refine_compiled(coeffs, u0, 25, tn, tg)
    # on the face u_1 = 1 the best u_2 maximises -(A_22 (u_2 - a_2)^2 + 2 A_12 (1 - a_1)(u_2 - a_2))
    face = float(a_outside[1] - mat[0, 1] * (1.0 - a_outside[0]) / mat[1, 1])
    torch.testing.assert_close(u[1, 0], torch.tensor([1.0, face], dtype=DT), rtol=0, atol=1e-9)


def test_compiled_maximise_equals_torch_on_two_peaks():
    coeffs, best_node, brute_value, _ = _two_peak_interpolant(2)
    u_t, v_t = cp.maximise(coeffs, extra_starts=best_node.view(1, 1, 2))
    u_c, v_c = cp.maximise(coeffs, extra_starts=best_node.view(1, 1, 2), compiled=True)
    assert v_c.item() >= brute_value - 1e-9
    assert abs(v_c.item() - v_t.item()) <= 1e-12 * (1 + abs(v_t.item()))
    torch.testing.assert_close(u_c, u_t, rtol=0, atol=1e-7)


def test_compiled_refinement_rejects_degrees_beyond_its_limit():
    coeffs = torch.zeros(1, 70, dtype=DT)
    tn, tg = _steps()
    with pytest.raises(ValueError, match="rejected degrees \\[69\\]"):
        cp._refine_compiled(coeffs, torch.zeros(1, 1, 1, dtype=DT), 3, tn, tg)


@given(
    seed=st.integers(0, 10_000),
    m=st.integers(1, 3),
    degree=st.integers(1, 9),
    starts=st.integers(1, 6),
)
@settings(max_examples=60, deadline=None)
def test_compiled_grid_starts_are_the_torch_starts(seed, m, degree, starts):
    """The kernel's start points are local maxima of the dense grid (by the torch mask), in
    the order of the torch ones' values (equal within 1e-12; ties may pick other points)."""
    coeffs = _random_interpolants(seed, [degree] * m, 5)
    axis = torch.linspace(-1.0, 1.0, {1: 41, 2: 11, 3: 7}[m], dtype=DT)
    k = min(starts, axis.numel() ** m)
    u_t = cp._grid_starts(coeffs, axis, k)
    u_c = cp._grid_starts_compiled(coeffs, axis, k)
    v_t, v_c = cp.evaluate(coeffs, u_t), cp.evaluate(coeffs, u_c)
    dense = cp.evaluate_grid(coeffs, [axis] * m)
    is_max = cp._local_maxima(dense).reshape(5, -1)
    n = axis.numel()
    idx = ((u_c + 1) / 2 * (n - 1)).round().long()  # grid indices of the compiled starts
    flat = sum(idx[..., i] * n ** (m - 1 - i) for i in range(m))
    n_max = is_max.sum(1)
    for row in range(5):  # the first min(k, #maxima) starts are maxima, the rest fill in
        real = min(k, int(n_max[row]))
        assert real >= 1  # a grid always has a maximum
        assert bool(is_max[row, flat[row, :real]].all())
        torch.testing.assert_close(v_c[row, :real], v_t[row, :real], rtol=0, atol=1e-12)


def test_compiled_maximise_matches_torch_on_real_degrees():
    """maximise end to end, compiled against torch: the same maxima on smooth interpolants."""
    for m, degree in [(1, 8), (2, 8), (3, 4)]:
        coeffs = _random_interpolants(7, [degree] * m, 40)
        u_t, v_t = cp.maximise(coeffs)
        u_c, v_c = cp.maximise(coeffs, compiled=True)
        assert float(((v_c - v_t).abs() / (1 + v_t.abs())).max()) <= 1e-12, m
        assert float((cp.evaluate(coeffs, u_c.unsqueeze(1)).squeeze(1) - v_c).abs().max()) < 1e-13
