"""The fused objective against the eager one (the reference), on every registered system.

Tolerance: "equal within 1e-12 relative" means ``|fused - eager| <= 1e-12 * (|eager| + s)``
with ``s`` the largest ``|eager|`` of that quantity over the batch, so that a derivative which
cancels to ~0 at one point is judged on the batch's scale. What reorders between the two:
``sin``/``cos`` (C library against torch's vectorised ones, at most an ulp), the sum of the
2^n interpolation terms, and the chain rule (forward-mode tangents against autograd's reverse
order). Anything else (a wrong sign, a missing term, a mask at the wrong side of a clamp)
shows as an O(1) relative error.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import QUICK
from hypothesis import given, settings
from hypothesis import strategies as st

from pdtorch import kernels, systems
from pdtorch import representations as reps
from pdtorch.derivation import make
from pdtorch.derivation.base import Objective, make_objective
from pdtorch.derivation.fused_objective import FusedObjective
from pdtorch.evaluation import evaluate_columns, initial_states
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.systems.base import DTYPE
from pdtorch.systems.fused import KERNELS, fused_model
from pdtorch.testing.systems import ScalarLinear
from pdtorch.vfunction import VFunction

RTOL = 1e-12
# every registered system with a kernel, and the variants of the default config's systems
SYSTEMS = (
    [systems.make(name) for name in systems.REGISTRY.builtins]
    + [
        systems.make("double_pendulum", action_cost=0.05),
        systems.make("mountain_car_3d", distance="quadratic"),
        systems.make("mountain_car_3d", distance="huber", huber_width=0.05),
    ]
    + [systems.make("magman", n_coils=k) for k in (1, 2, 3) if "magman" in systems.names()]
    + [
        systems.make("magman", n_coils=2, distance="absolute"),
        systems.make("magman", n_coils=3, distance="absolute", action_cost=0.02),
        systems.make("magman", n_coils=1, action_cost=0.5),
    ]
)
IDS = [f"{s.name}-{i}" for i, s in enumerate(SYSTEMS)]


def assert_equal_rel(fused: torch.Tensor, eager: torch.Tensor, what: str) -> None:
    assert fused.shape == eager.shape, what
    fused, eager = fused.detach(), eager.detach()
    scale = float(eager.abs().max()) if eager.numel() else 0.0
    err = (fused - eager).abs()
    bound = RTOL * (eager.abs() + scale)
    worst = float((err - bound).max()) if err.numel() else -1.0
    assert worst <= 0.0, f"{what}: max error {float(err.max()):.3e} (scale {scale:.3e})"


def random_batch(system, b: int, k: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """States 10 % beyond the state box (saturating interpolation, position bounds),
    candidates 20 % beyond the action box on both sides (the clip's zero gradient) and on it."""
    gen = torch.Generator().manual_seed(seed)
    lo, hi = (t.to(DTYPE) for t in system.state_bounds())
    ulo, uhi = (t.to(DTYPE) for t in system.action_bounds())
    x = (
        lo
        - 0.1 * (hi - lo)
        + 1.2 * (hi - lo) * torch.rand(b, lo.numel(), generator=gen, dtype=DTYPE)
    )
    span = uhi - ulo
    u = ulo - 0.2 * span + 1.4 * span * torch.rand(b, k, ulo.numel(), generator=gen, dtype=DTYPE)
    u[0::7, 0] = ulo  # exactly on the bounds, as Chebyshev nodes and grids are: the clip's
    u[3::7, 0] = uhi  # gradient passes there (lo <= u <= hi)
    return x, u


def small_vfunction(system, seed: int = 0) -> VFunction:
    lo, hi = system.state_bounds()
    counts = [8 if system.state_dim <= 2 else 5] * system.state_dim
    cores = [
        make_cores(
            float(lo[d]),
            float(hi[d]),
            c + (c % 2 if system.periodic[d] else 0),
            periodic=system.periodic[d],
        )
        for d, c in enumerate(counts)
    ]
    part = FuzzyPartition(cores, system.periodic)
    gen = torch.Generator().manual_seed(seed)
    values = -10 * torch.rand(part.num_cores, generator=gen, dtype=DTYPE)
    actions = torch.cartesian_prod(
        *[torch.tensor(v, dtype=DTYPE) for v in system.discrete_actions()]
    ).reshape(-1, system.action_dim)
    return VFunction(system, part, values, actions, system.gamma, 1e-3, 1, [], True, 0.0)


def autograd_jacobians(system, x, u):
    """d step / du ``(B, n, m)`` and d reward / du ``(B, m)`` of the eager model, by autograd."""
    u = u.clone().requires_grad_(True)
    x_next = system.step(x, u)
    r = system.reward(x, u, x_next)

    def grad(y):
        if not y.requires_grad:  # e.g. a reward of the state only
            return torch.zeros_like(u)
        (g,) = torch.autograd.grad(y.sum(), u, retain_graph=True, materialize_grads=True)
        return g

    jac = torch.stack([grad(x_next[:, i]) for i in range(x_next.shape[1])], dim=1)
    return jac, grad(r)


def test_every_registered_system_has_a_kernel():
    # a system without one is evaluated eagerly (see test_no_kernel_falls_back); this
    # names the built-in ones that would silently lose the fused path (a plugin's runs eager)
    builtins = systems.REGISTRY.builtins
    missing = [n for n in builtins if fused_model(systems.make(n)) is None]
    assert not missing, f"no fused kernel for {missing} (pdtorch/systems/fused.py KERNELS)"
    assert set(builtins) <= set(KERNELS)


@pytest.mark.parametrize("system", SYSTEMS, ids=IDS)
def test_transitions_match_eager(system):
    x, u = random_batch(system, 400, 1, seed=1)
    u = u[:, 0]
    model = fused_model(system)
    x_next, r, done, jac, dr = model.transitions(x, u, gradient=True)
    ex, er, ed = system.transition(x, u)
    assert_equal_rel(x_next, ex, "next state")
    assert_equal_rel(r, er, "reward")
    assert torch.equal(done, ed)
    ejac, edr = autograd_jacobians(system, x, u)
    assert_equal_rel(jac, ejac, "d next state / du")
    assert_equal_rel(dr, edr, "d reward / du")
    # the value-only path gives the same bits as the one with tangents
    v_next, v_r, v_done = model.transitions(x, u)
    assert torch.equal(v_next, x_next) and torch.equal(v_r, r) and torch.equal(v_done, done)


def test_jacobian_is_not_trivial():
    # guard against a test that passes on zeros: the pendulum's Jacobian is far from 0 and
    # of the sign of the motor torque (more voltage: faster), and clipped actions have none
    system = systems.make("pendulum")
    x = torch.zeros(3, 2, dtype=DTYPE)
    u = torch.tensor([[0.0], [1.0], [5.0]], dtype=DTYPE)
    _, _, _, jac, dr = fused_model(system).transitions(x, u, gradient=True)
    assert (jac[:2, 1, 0] > 0.1).all() and jac[2].abs().max() == 0
    assert dr[1, 0] == -2.0 and dr[2, 0] == 0.0


def value_functions(system):
    base = small_vfunction(system)
    return {"multilinear": base, "pchip": reps.make("pchip").build(base)}


@pytest.mark.parametrize("system", SYSTEMS, ids=IDS)
@pytest.mark.parametrize("representation", ["multilinear", "pchip"])
def test_objective_and_gradient_match_eager(system, representation):
    vf = value_functions(system)[representation]
    eager, fused = Objective(vf), FusedObjective(vf)
    assert (fused.grid is not None) == (representation == "multilinear")
    assert (fused.interpolant is not None) == (representation == "pchip")
    x, u = random_batch(system, 120, 5, seed=2)
    ue, uf = u.clone().requires_grad_(True), u.clone().requires_grad_(True)
    ge, gf = eager(x, ue), fused(x, uf)
    assert_equal_rel(gf, ge, "G")
    (de,) = torch.autograd.grad(ge.sum(), ue)
    (df,) = torch.autograd.grad(gf.sum(), uf)
    assert_equal_rel(df, de, "dG/du")
    with torch.no_grad():
        assert torch.equal(fused(x, u), gf.detach())  # no-grad path: the same numbers
    xe, re, de_ = eager.transition(x, u[:, 0])
    xf, rf, df_ = fused.transition(x, u[:, 0])
    assert_equal_rel(xf, xe, "closed-loop step")
    assert_equal_rel(rf, re, "closed-loop reward")
    assert torch.equal(df_, de_)


def pchip_points(vf, b: int, seed: int) -> torch.Tensor:
    """States 20 % beyond the cores' span, then rows exactly on cores and on the span's ends
    (the stencil's edges, the clamps' inclusive bounds)."""
    gen = torch.Generator().manual_seed(seed)
    lo = torch.stack([c[0] for c in vf.cores]).to(DTYPE)
    hi = torch.stack([c[-1] for c in vf.cores]).to(DTYPE)
    x = lo - 0.2 * (hi - lo) + 1.4 * (hi - lo) * torch.rand(b, vf.ndim, generator=gen, dtype=DTYPE)
    for d, c in enumerate(vf.cores):
        x[: b // 4, d] = c[torch.randint(len(c), (b // 4,), generator=gen)]
    x[b // 4 : b // 4 + 5] = lo
    x[b // 4 + 5 : b // 4 + 10] = hi
    return x


@pytest.mark.parametrize("system", SYSTEMS, ids=IDS)
def test_pchip_kernel_matches_the_torch_interpolant(system):
    """The kernel's PCHIP: the same bits as PchipVFunction (the same operations in the same
    order), its gradient in x within 1e-12 relative of autograd's, with and without it."""
    vf = value_functions(system)["pchip"]
    kernel = FusedObjective(vf).interpolant
    x = pchip_points(vf, 400, seed=5)
    value, _ = kernel(x, gradient=False)
    assert torch.equal(value, vf(x))
    value_too, grad = kernel(x, gradient=True)
    assert torch.equal(value_too, value)
    xr = x.clone().requires_grad_(True)
    (expected,) = torch.autograd.grad(vf(xr).sum(), xr)
    assert_equal_rel(grad, expected, "dV/dx")


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(sorted(systems.REGISTRY.builtins)),
    fractions=st.lists(st.floats(-0.3, 1.3), min_size=8, max_size=8),
)
def test_property_pchip_kernel_single_points(name, fractions):
    system = systems.make(name)
    vf = value_functions(system)["pchip"]
    kernel = FusedObjective(vf).interpolant
    lo = torch.stack([c[0] for c in vf.cores]).to(DTYPE)
    hi = torch.stack([c[-1] for c in vf.cores]).to(DTYPE)
    x = (lo + torch.tensor(fractions[: vf.ndim], dtype=DTYPE) * (hi - lo)).view(1, -1)
    value, grad = kernel(x, gradient=True)
    assert torch.equal(value, vf(x))
    xr = x.clone().requires_grad_(True)
    (expected,) = torch.autograd.grad(vf(xr).sum(), xr)
    # at one point the gradient may be ~0 by cancellation: scale by the values' slopes
    widths = min(float((c[1:] - c[:-1]).min()) for c in vf.cores)
    slope = float(vf.values.abs().max()) / widths
    assert float((grad - expected).abs().max()) <= RTOL * slope


@pytest.mark.parametrize("name", ["pendulum", "double_pendulum", "mountain_car_3d"])
def test_bspline_kernel_matches_the_torch_interpolant(name):
    """The kernel's B-spline: the torch interpolant's values within 1e-12 relative (the same
    weights and products; the 3^n-term sum in the same order) and its gradient in x."""
    system = systems.make(name)
    vf = reps.make("bspline", max_iterations=2).build(small_vfunction(system))
    kernel = FusedObjective(vf).interpolant
    x = pchip_points(vf, 300, seed=7)
    value, _ = kernel(x, gradient=False)
    assert_equal_rel(value, vf(x), "V")
    value_too, grad = kernel(x, gradient=True)
    assert torch.equal(value_too, value)
    xr = x.clone().requires_grad_(True)
    (expected,) = torch.autograd.grad(vf(xr).sum(), xr)
    assert_equal_rel(grad, expected, "dV/dx")


def test_pchip_beyond_the_kernels_dimensions_stays_torch(monkeypatch):
    from pdtorch.representations.pchip import PchipKernel

    monkeypatch.setattr(PchipKernel, "MAX_DIM", 1)
    system = systems.make("pendulum")  # 2 state dimensions: now beyond the kernel's
    vf = value_functions(system)["pchip"]
    fused = FusedObjective(vf)
    assert fused.interpolant is None and fused.model is not None
    x, u = random_batch(system, 30, 4, seed=6)
    assert_equal_rel(fused(x, u), Objective(vf)(x, u), "G")


def test_bspline_objective_matches_eager():
    system = systems.make("pendulum")
    vf = reps.make("bspline", max_iterations=5).build(small_vfunction(system))
    x, u = random_batch(system, 100, 4, seed=3)
    ue, uf = u.clone().requires_grad_(True), u.clone().requires_grad_(True)
    fused = FusedObjective(vf)
    assert fused.interpolant is not None
    ge, gf = Objective(vf)(x, ue), fused(x, uf)
    assert_equal_rel(gf, ge, "G")
    (de,) = torch.autograd.grad(ge.sum(), ue)
    (df,) = torch.autograd.grad(gf.sum(), uf)
    assert_equal_rel(df, de, "dG/du")


def test_no_kernel_falls_back_to_eager():
    system = ScalarLinear()
    part = FuzzyPartition([make_cores(-10.0, 10.0, 11)], [False])
    vf = VFunction(
        system,
        part,
        torch.linspace(-5, 0, 11, dtype=DTYPE),
        torch.tensor([[-5.0], [0.0], [5.0]], dtype=DTYPE),
        0.9,
        1e-3,
        1,
        [],
        True,
        0.0,
    )
    fused = FusedObjective(vf)
    assert fused.model is None and fused.grid is None
    x = torch.linspace(-3, 3, 7, dtype=DTYPE)[:, None]
    u = torch.linspace(-6, 6, 21, dtype=DTYPE).expand(7, 21)[..., None]
    assert torch.equal(fused(x, u), Objective(vf)(x, u))


def test_gradient_wrt_states_uses_eager():
    # the kernels differentiate in u only; a caller asking for dG/dx gets the eager graph
    system = systems.make("pendulum")
    vf = small_vfunction(system)
    x, u = random_batch(system, 10, 3, seed=4)
    x = x.requires_grad_(True)
    (gx,) = torch.autograd.grad(FusedObjective(vf)(x, u).sum(), x)
    (ex,) = torch.autograd.grad(Objective(vf)(x, u).sum(), x)
    assert torch.equal(gx, ex)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=60, deadline=None)
@given(
    name=st.sampled_from(sorted(systems.REGISTRY.builtins)),
    xs=st.lists(st.floats(-1.2, 1.2), min_size=8, max_size=8),
    us=st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4),
)
def test_property_single_points(name, xs, us):
    """At any state and action (fractions of the boxes, beyond them too): same G and dG/du."""
    system = systems.make(name)
    lo, hi = (t.to(DTYPE) for t in system.state_bounds())
    ulo, uhi = (t.to(DTYPE) for t in system.action_bounds())
    n, m = system.state_dim, system.action_dim
    x = (0.5 * (lo + hi) + 0.5 * (hi - lo) * torch.tensor(xs[:n], dtype=DTYPE))[None]
    u = (0.5 * (ulo + uhi) + 0.5 * (uhi - ulo) * torch.tensor(us[:m], dtype=DTYPE))[None, None]
    vf = small_vfunction(system)
    ue, uf = u.clone().requires_grad_(True), u.clone().requires_grad_(True)
    ge, gf = Objective(vf)(x, ue), FusedObjective(vf)(x, uf)
    (de,) = torch.autograd.grad(ge.sum(), ue)
    (df,) = torch.autograd.grad(gf.sum(), uf)
    assert math.isclose(float(gf), float(ge), rel_tol=RTOL, abs_tol=RTOL)
    scale = max(1.0, float(de.abs().max()))
    assert float((df - de).abs().max()) <= RTOL * scale


@pytest.mark.parametrize("method", ["gradient", "chebyshev", "chebyshev_separable", "cem"])
def test_closed_loop_matches_eager(method):
    """Fused against eager in closed loop: within 1e-9 relative; 1e-6 for the Chebyshev
    methods, whose compiled maximiser (fused) reorders the polynomial's sums. The polynomial's
    argmax is pinned only to about sqrt(eps): measured on this pendulum, the two maximisers'
    actions differ by up to 1e-8 of the box, and G there by 4e-11 relative, so the episodes'
    metrics by about 1e-9 (chattering, a sum of small steps, by 4e-7)."""
    rel = 1e-6 if method.startswith("chebyshev") else 1e-9
    system = systems.make("pendulum")
    vf = small_vfunction(system)
    x0 = initial_states(system, 4, seed=0)
    params = {
        "gradient": {"steps": 3},
        "chebyshev": {"degree": 4},
        "chebyshev_separable": {"degree": 6},
        "cem": {},
    }[method]
    tables = {
        kind: evaluate_columns(vf, make(method, **params), x0, 15, [0], objective=kind)[0]
        for kind in ("eager", "fused")
    }
    for col in ("avg_reward", "discounted_return", "ss_error", "chattering"):
        for a, b in zip(tables["fused"][col], tables["eager"][col], strict=True):
            assert math.isclose(a, b, rel_tol=rel, abs_tol=1e-12), col
    assert tables["fused"]["evals_per_decision"] == tables["eager"]["evals_per_decision"]


def test_make_objective_kinds():
    vf = small_vfunction(systems.make("pendulum"))
    assert type(make_objective(vf, "eager")) is Objective
    assert type(make_objective(vf)) is FusedObjective
    with pytest.raises(ValueError, match="'fused' or 'eager'"):
        make_objective(vf, "compiled")


def test_build_failure_is_one_line(monkeypatch, tmp_path):
    from torch.utils import cpp_extension

    def fail(**_):
        raise RuntimeError("Error building extension 'x'\nlong compiler output")

    monkeypatch.setattr(kernels, "_LIB", None)
    monkeypatch.setenv("PDTORCH_KERNEL_CACHE", str(tmp_path))
    monkeypatch.setattr(cpp_extension, "load", fail)
    with pytest.raises(kernels.KernelBuildError) as info:
        kernels.library()
    line = info.value.one_line()
    assert "objective: eager" in line and "long compiler output" not in line


def test_config_key():
    import yaml

    from pdtorch import config as cfg
    from pdtorch.evaluation import evaluation_settings

    quick = yaml.safe_load(QUICK.read_text())
    assert evaluation_settings(cfg.validate(quick), "pendulum")["objective"] == "fused"
    quick["systems"]["pendulum"]["evaluation"]["objective"] = "eager"
    assert evaluation_settings(cfg.validate(quick), "pendulum")["objective"] == "eager"
    quick["systems"]["pendulum"]["evaluation"]["objective"] = "compiled"
    with pytest.raises(cfg.ConfigError, match="systems.pendulum.evaluation.objective"):
        cfg.validate(quick)


def test_stale_build_lock_is_removed(monkeypatch, tmp_path):
    # a build killed while holding torch's lock file would make every later job wait on it
    import os
    import time

    from torch.utils import cpp_extension

    directory = tmp_path / kernels.library_name()
    directory.mkdir()
    lock = directory / "lock"
    lock.write_text("")
    old = time.time() - 2 * kernels.STALE_LOCK_SECONDS
    os.utime(lock, (old, old))
    seen = []

    def load(**_):
        seen.append(lock.exists())
        raise RuntimeError("no compiler")

    monkeypatch.setattr(kernels, "_LIB", None)
    monkeypatch.setenv("PDTORCH_KERNEL_CACHE", str(tmp_path))
    monkeypatch.setattr(cpp_extension, "load", load)
    with pytest.raises(kernels.KernelBuildError):
        kernels.library()
    assert seen == [False]


def test_flop_count_by_hand():
    # pendulum, per RK4 sub-step: 4 derivatives of 6 flops and a sin each, 3 stage inputs of
    # 2 flops per component, the update of 7 per component: 50 flops; x 20 sub-steps, plus
    # the step's wrap (3) and the reward's wrap (3) and 8 flops
    s = systems.make("pendulum")
    x, u = torch.tensor([0.3, -1.0], dtype=DTYPE), torch.tensor([1.0], dtype=DTYPE)
    assert fused_model(s).flops(x, u) == (20 * 50 + 3 + 3 + 8, 20 * 4)
    from pdtorch.derivation.objective_benchmark import interpolation_flops

    # 2 dimensions, one periodic: 4 * 2 + 3, a corner tree of 2 + 4, a sum of 2 * 4, r + g v
    assert interpolation_flops(2, (True, False)) == 8 + 3 + 6 + 8 + 2


def test_objective_costs_table():
    from pdtorch.derivation.objective_benchmark import COLUMNS, objective_costs

    vf = small_vfunction(systems.make("double_pendulum"))
    rows = objective_costs(
        [vf], {"double_pendulum": [3]}, states=4, repeats=1, first_call=False, log=lambda _: None
    )
    assert len(rows) == 1 and set(rows[0]) == set(COLUMNS)
    row = rows[0]
    assert row["batch"] == 12 and row["flops"] > 1000 and row["transcendental"] == 80
    assert all(row[k] > 0 for k in ("eager_us", "fused_us", "eager_grad_us", "bound_us"))
