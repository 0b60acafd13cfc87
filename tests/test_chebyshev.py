"""Chebyshev machinery (pdtorch.derivation.chebyshev_poly) and the ``chebyshev`` method."""

from __future__ import annotations

import itertools
import math
import types

import pytest
import torch

from pdtorch.derivation import chebyshev_poly as cp
from pdtorch.derivation import make
from pdtorch.derivation.chebyshev import Chebyshev

DT = torch.float64


class FakeObjective:
    """Objective interface around ``f(x (B, n), u (B, K, m)) -> (B, K)``; counts evaluations."""

    def __init__(self, f, low, high):
        self.f = f
        self.low = torch.tensor(low, dtype=DT)
        self.high = torch.tensor(high, dtype=DT)
        self.gamma = 1.0
        grid = [[lo, 0.5 * (lo + hi), hi] for lo, hi in zip(low, high, strict=True)]
        self.vfunction = types.SimpleNamespace(
            actions=torch.tensor(list(itertools.product(*grid)), dtype=DT)
        )
        self.total = 0
        self.calls = 0

    @property
    def action_dim(self) -> int:
        return self.low.numel()

    def __call__(self, x, u):
        self.total += u.shape[0] * u.shape[1] * (2 if u.requires_grad else 1)
        self.calls += 1
        return self.f(x, u)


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
    obj = FakeObjective(quadratic(centre, low, high), low, high)
    x = torch.zeros(2, 1, dtype=DT)
    res = make("chebyshev", degree=4).derive(obj, x)
    assert torch.allclose(res.actions, torch.tensor([expected] * 2, dtype=DT), atol=1e-7)


def test_chebyshev_on_a_non_polynomial_smooth_function_beats_the_nodes():
    """sin-shaped G: the refined maximiser is better than the best node, close to the truth."""
    obj = FakeObjective(lambda x, u: torch.sin(2.0 * u[..., 0] + x[:, :1]), [-1.0], [1.0])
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

    obj = FakeObjective(f, [-1.0], [1.0])
    x = torch.zeros(1, 1, dtype=DT)
    res = make("chebyshev", degree=d).derive(obj, x)
    best = nodes[torch.argmax(-((nodes - 0.4) ** 2))]
    assert res.actions.item() == pytest.approx(best.item(), abs=1e-12)
    assert res.evaluations == d + 2 == obj.total


def test_chebyshev_three_action_dimensions_and_evaluation_count():
    low, high = [-3.0, -1.0, -2.0], [3.0, 1.0, 2.0]
    centre = [1.0, 2.0, -0.5]  # second coordinate beyond its bound
    obj = FakeObjective(quadratic(centre, low, high), low, high)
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
    obj = FakeObjective(quadratic([0.0], [-1.0], [1.0]), [-1.0], [1.0])
    with pytest.raises(ValueError, match="2 entries but the action space has 1"):
        Chebyshev(degree=[3, 4]).derive(obj, torch.zeros(1, 1, dtype=DT))


def test_autograd_refinement_gives_the_same_actions():
    """Newton refinement with torch.autograd derivatives equals the analytic-derivative one."""
    from pdtorch.derivation import make
    from pdtorch.derivation.landscapes import Landscape

    land = Landscape(2)
    x = land.states(16, "interior", 3)
    a = make("chebyshev", degree=6).derive(land, x).actions
    b = make("chebyshev", degree=6, autograd=True).derive(land, x).actions
    torch.testing.assert_close(a, b, rtol=0, atol=1e-8)


def test_refinement_on_g_counts_its_evaluations_and_is_never_worse():
    """refine_steps: 2 evaluations per gradient step on G, never below the paper variant."""
    from pdtorch.derivation.landscapes import Landscape, true_maximum

    land = Landscape(2)
    x = land.states(16, "mixed", 4)
    plain = make("chebyshev", degree=3).derive(land, x)
    counting = FakeObjective(lambda xs, u: land(xs, u), land.low.tolist(), land.high.tolist())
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
