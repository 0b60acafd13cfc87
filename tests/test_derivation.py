"""Every derivation method: bounds, shapes, honest evaluation counts, seeds, registry errors."""

from __future__ import annotations

import pytest
import torch

from pdtorch import derivation, systems
from pdtorch.derivation import ActionObjective, Objective, make
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import action_grid
from pdtorch.solver import solve
from pdtorch.testing import CountingObjective, Landscape, true_maximum
from pdtorch.vfunction import ValueFunction, VFunction

DT = torch.float64

# cheap settings, every method; the evaluation count each must report for m action dims
# and #U = nu discrete actions
CASES = {
    "discrete": ({}, lambda m, nu: nu),
    "fine_grid": ({"points": 5}, lambda m, nu: 5**m),
    "chebyshev": ({"degree": 3}, lambda m, nu: 4**m + 1),
    "chebyshev_separable": ({"degree": 4, "sweeps": 2}, lambda m, nu: nu + 2 * m * 5 + 1),
    "gradient": ({"steps": 4}, lambda m, nu: nu + 2 * 4),
    "monte_carlo": ({"samples": 17, "seed": 3}, lambda m, nu: 17),
    "binary_search": ({"levels": 6}, lambda m, nu: 2 * 6 * m),
    "cem": ({"population": 8, "iterations": 3, "elites": 2, "seed": 3}, lambda m, nu: 24),
}


@pytest.fixture(scope="module")
def pendulum_vfunction() -> VFunction:
    """A tiny pendulum V-function: 12 x 11 cores, 3 actions, a few hundred sweeps (~1 s)."""
    system = systems.make("pendulum")
    low, high = system.state_bounds()
    partition = FuzzyPartition(
        [
            make_cores(-torch.pi, torch.pi, 12, periodic=True),
            make_cores(float(low[1]), float(high[1]), 11, center=0.0, exponent=1.5),
        ],
        system.periodic,
    )
    actions = action_grid(system.discrete_actions())
    return solve(system, partition, actions, epsilon=1e-3, max_iterations=2000)


def pendulum_states(count: int, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    low, high = systems.make("pendulum").state_bounds()
    return low + torch.rand(count, 2, generator=gen, dtype=DT) * (high - low) * 0.3


def objectives(vfunction):
    yield "landscape1", Landscape(1), Landscape(1).states(6, "mixed", 0)
    yield "landscape2", Landscape(2), Landscape(2).states(6, "mixed", 0)
    yield "landscape3", Landscape(3), Landscape(3).states(4, "mixed", 0)
    yield "pendulum", Objective(vfunction), pendulum_states(6)


@pytest.mark.parametrize("name", sorted(CASES))
def test_in_bounds_shape_and_honest_count(name, pendulum_vfunction):
    params, count = CASES[name]
    for label, objective, x in objectives(pendulum_vfunction):
        counting = CountingObjective(objective)
        res = make(name, **params).derive(counting, x)
        m = objective.action_dim
        assert res.actions.shape == (x.shape[0], m), label
        assert isinstance(res.evaluations, int)
        assert res.evaluations == count(m, objective.actions.shape[0]), label
        # the count the config's candidate cap is checked with, before any run
        method = make(name, **params)
        assert method.evaluations_per_decision(m, objective.actions.shape[0]) == res.evaluations
        assert counting.total == res.evaluations * x.shape[0], (label, counting.total)
        low, high = objective.low.to(DT), objective.high.to(DT)
        assert ((res.actions >= low) & (res.actions <= high)).all(), label
        assert torch.isfinite(res.actions).all()
        assert not res.actions.requires_grad


def test_separable_from_the_box_centre_counts_no_discrete_search(pendulum_vfunction):
    for label, objective, x in objectives(pendulum_vfunction):
        counting = CountingObjective(objective)
        res = make("chebyshev_separable", degree=4, sweeps=2, start="center").derive(counting, x)
        m = objective.action_dim
        assert res.evaluations == 2 * m * 5 + 1, label
        assert counting.total == res.evaluations * x.shape[0], label


def test_separable_from_discrete_is_never_worse_than_discrete(pendulum_vfunction):
    for label, objective, x in objectives(pendulum_vfunction):
        u_sep = make("chebyshev_separable", degree=4, sweeps=1).derive(objective, x).actions
        u_dis = make("discrete").derive(objective, x).actions
        g_sep = objective(x, u_sep.unsqueeze(1)).squeeze(1)
        g_dis = objective(x, u_dis.unsqueeze(1)).squeeze(1)
        assert (g_sep >= g_dis - 1e-12).all(), label


@pytest.mark.parametrize("name", sorted(CASES))
def test_deterministic_and_seeded(name):
    params, _ = CASES[name]
    land = Landscape(2)
    x = land.states(8, "interior", 1)
    a = make(name, **params).derive(land, x).actions
    b = make(name, **params).derive(land, x).actions
    assert torch.equal(a, b)
    if "seed" in params:
        c = make(name, **{**params, "seed": params["seed"] + 1}).derive(land, x).actions
        assert not torch.equal(a, c)


@pytest.mark.parametrize("name", ["monte_carlo", "cem"])
def test_random_methods_draw_fresh_samples_per_call(name):
    """The generator advances: a second decision with the same state uses new samples."""
    params, _ = CASES[name]
    land = Landscape(2)
    x = land.states(4, "interior", 1)
    method = make(name, **params)
    assert not torch.equal(method.derive(land, x).actions, method.derive(land, x).actions)


@pytest.mark.parametrize("name", [n for n in CASES if n != "discrete"])
def test_methods_improve_on_the_discrete_argmax(name):
    """On smooth landscapes with interior maxima every continuous method beats eq. (4)."""
    land = Landscape(2)
    x = land.states(32, "interior", 2)
    _, g_true = true_maximum(land, x)

    def gap(method):
        u = method.derive(land, x).actions
        return (g_true - land(x, u.unsqueeze(1)).squeeze(1)).mean()

    params = dict(CASES[name][0])
    if name == "fine_grid":
        params["points"] = 11
    if name == "monte_carlo":
        params["samples"] = 100
    assert gap(make(name, **params)) < 0.5 * gap(make("discrete"))


def test_fine_grid_returns_the_exact_maximiser_on_the_grid():
    land = Landscape(2, beta=0.0, coupling=0.0)
    # normalised centres -0.6 and 0.4 are nodes of an 11-point grid: actions -1.8 and 0.4
    x = torch.tensor([[-0.6, 0.4, 0.0, 0.0]], dtype=DT)
    res = make("fine_grid", points=11).derive(land, x)
    assert torch.allclose(res.actions, torch.tensor([[-1.8, 0.4]], dtype=DT), atol=1e-14, rtol=0)
    assert res.evaluations == 121


def test_discrete_equals_eq4_by_explicit_loops(pendulum_vfunction):
    vf = pendulum_vfunction
    system = vf.system
    x = pendulum_states(7, seed=5)
    res = make("discrete").derive(Objective(vf), x)
    expected = []
    for i in range(x.shape[0]):  # the reference: plain loops over states and actions
        best, best_u = -float("inf"), None
        for j in range(vf.actions.shape[0]):
            xi, uj = x[i : i + 1], vf.actions[j : j + 1]
            x_next = system.step(xi, uj)
            r = system.reward(xi, uj, x_next)
            v = 0.0 if bool(system.terminal(x_next)) else float(vf(x_next))
            g = float(r) + vf.gamma * v
            if g > best:
                best, best_u = g, uj[0]
        expected.append(best_u)
    assert torch.equal(res.actions, torch.stack(expected))
    assert res.evaluations == vf.actions.shape[0]


def test_binary_search_converges_to_the_resolution():
    land = Landscape(1, beta=0.0)
    x = torch.tensor([[0.123, 0.0], [1.7, 0.0]], dtype=DT)  # interior, and beyond the bound
    res = make("binary_search", levels=12).derive(land, x)
    resolution = 6.0 / 2**12
    assert abs(res.actions[0, 0] - 0.123 * 3) <= resolution
    assert 3.0 - res.actions[1, 0] <= resolution


def test_gradient_climbs_from_the_discrete_argmax():
    land = Landscape(1, beta=0.0)
    x = torch.tensor([[0.3, 0.0], [-0.9, 0.0]], dtype=DT)  # maximisers 0.9 and -2.7
    res = make("gradient", steps=25).derive(land, x)
    assert torch.allclose(res.actions[:, 0], torch.tensor([0.9, -2.7], dtype=DT), atol=1e-3)


def test_gradient_through_the_real_objective(pendulum_vfunction):
    """Autograd through the model and the fuzzy interpolation: never worse than discrete."""
    obj = Objective(pendulum_vfunction)
    x = pendulum_states(16, seed=3)
    g_disc = obj(x, make("discrete").derive(obj, x).actions.unsqueeze(1))
    g_grad = obj(x, make("gradient", steps=6).derive(obj, x).actions.unsqueeze(1))
    assert (g_grad >= g_disc).all()
    assert (g_grad > g_disc + 1e-9).any()


def test_chebyshev_never_worse_than_its_best_node_on_the_pendulum(pendulum_vfunction):
    from pdtorch.derivation import chebyshev_poly as cp

    obj = Objective(pendulum_vfunction)
    x = pendulum_states(32, seed=4)
    res = make("chebyshev", degree=6).derive(obj, x)
    nodes = cp.from_unit(cp.lobatto_nodes(6).view(-1, 1), obj.low, obj.high)
    g_nodes = obj(x, nodes.expand(32, -1, -1)).max(1).values
    g = obj(x, res.actions.unsqueeze(1)).squeeze(1)
    assert (g >= g_nodes).all()


def test_registry_errors_name_the_valid_choices():
    with pytest.raises(ValueError, match="valid derivation methods: .*chebyshev.*monte_carlo"):
        make("chebychev")
    with pytest.raises(ValueError, match="valid parameters: population, iterations, elites, seed"):
        make("cem", popsize=3)
    assert set(derivation.REGISTRY.builtins) == set(CASES)  # installed plugins may add more


@pytest.mark.parametrize(
    "name, params, match",
    [
        ("chebyshev_separable", {"sweeps": 0}, "sweeps"),
        ("gradient", {"radius": 0.0}, "radius"),
        ("monte_carlo", {"samples": 0}, "samples"),
        ("monte_carlo", {"seed": 1.5}, "seed"),
        ("binary_search", {"levels": 0}, "levels"),
        ("cem", {"elites": 9, "population": 8}, "elites"),
    ],
)
def test_bad_parameters_are_rejected_with_the_value(name, params, match):
    with pytest.raises(ValueError, match=match):
        make(name, **params)


# ------------------------------------------------------------------ interfaces
def test_the_protocols_are_what_the_pipeline_and_the_fixtures_implement(pendulum_vfunction):
    assert isinstance(pendulum_vfunction, ValueFunction)
    objective = Objective(pendulum_vfunction)
    for obj in (objective, Landscape(2), CountingObjective(objective)):
        assert isinstance(obj, ActionObjective), obj
    assert torch.equal(objective.actions, pendulum_vfunction.actions)
    # a table of values is not a V-function: it has no system, gamma or action set
    assert not isinstance(pendulum_vfunction.values, ValueFunction)
    assert not isinstance(lambda x, u: x, ActionObjective)


def test_objective_needs_only_the_value_function_protocol(pendulum_vfunction):
    """G of any ValueFunction, e.g. a closed-form V, equals r + gamma V(f(x, u))."""

    class Quadratic:  # V(x) = -|x|^2, not a fuzzy VFunction
        system, gamma = pendulum_vfunction.system, 0.5
        actions = pendulum_vfunction.actions

        def __call__(self, x):
            return -(x**2).sum(-1)

    v = Quadratic()
    assert isinstance(v, ValueFunction) and not isinstance(v, VFunction)
    x, k = pendulum_states(5), v.actions.shape[0]
    u = v.actions.unsqueeze(0).expand(5, -1, -1)
    x_next = v.system.step(x.repeat_interleave(k, 0), u.reshape(-1, 1))
    r = v.system.reward(x.repeat_interleave(k, 0), u.reshape(-1, 1), x_next)
    expected = (r + 0.5 * v(x_next)).view(5, k)
    torch.testing.assert_close(Objective(v)(x, u), expected, rtol=0, atol=1e-12)
    assert make("discrete").derive(Objective(v), x).actions.shape == (5, 1)


def test_counting_objective_counts_and_forwards():
    land = Landscape(2)
    counting = CountingObjective(land)
    x = land.states(3, "interior", 0)
    u = torch.zeros(3, 4, 2, dtype=DT)
    assert torch.equal(counting(x, u), land(x, u))
    counting(x, u.clone().requires_grad_(True))
    assert counting.total == 3 * 4 + 2 * 3 * 4 and counting.calls == 2
    assert counting.low is land.low and counting.actions is land.actions
    assert counting.action_dim == 2 and counting.omega == land.omega
    with pytest.raises(ValueError, match=r"shape \(3, K, m\)"):
        counting(x, u[0])
    with pytest.raises(AttributeError):
        counting.no_such_attribute  # noqa: B018


def test_a_method_must_implement_derive():
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Idle(derivation.Method):
        name = "idle"

    with pytest.raises(TypeError, match="abstract method '?derive"):
        Idle()
