"""The reference optimum (pdtorch.reference) against exact answers, and its refinement check."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg
import torch

from pdtorch import config as cfg
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.lqr import discounted_lqr
from pdtorch.reference import (
    Reference,
    ReferenceNotCertified,
    Resolution,
    check_certified,
    refine_partition,
    solve_reference,
    solve_resolution,
)
from pdtorch.systems.base import DTYPE, initial_states
from pdtorch.testing.systems import MinimumTimeDoubleIntegrator, ScalarLinearPlanar


def uniform_partition(system, count: int) -> FuzzyPartition:
    low, high = system.state_bounds()
    cores = [make_cores(float(low[d]), float(high[d]), count, center=0.0) for d in range(2)]
    return FuzzyPartition(cores, system.periodic)


# ---------------------------------------------------------------------------- refinement
def test_refine_partition_keeps_the_cores_and_splits_every_cell():
    theta = make_cores(-math.pi, math.pi, 10, periodic=True)
    speed = make_cores(-5.0, 5.0, 7, center=0.0, exponent=1.5)
    coarse = FuzzyPartition([theta, speed], (True, False))
    fine = refine_partition(coarse, 4)
    assert fine.shape == (40, 25)  # periodic: 4 x 10; bounded: 4 x 6 cells + 1
    for c, f in zip(coarse.cores, fine.cores, strict=True):
        assert torch.equal(f[::4], c)  # nested: the run's cores are cores
    # the periodic axis splits its wrap-around cell too, equally
    gaps = torch.diff(torch.cat([fine.cores[0], fine.cores[0][:1] + 2 * math.pi]))
    assert torch.allclose(gaps, torch.full_like(gaps, 2 * math.pi / 40))
    # each bounded cell in four equal parts
    d = torch.diff(fine.cores[1]).view(6, 4)
    assert torch.allclose(d, d[:, :1].expand(6, 4))
    with pytest.raises(ValueError, match="factor"):
        refine_partition(coarse, 0)


# ---------------------------------------------------------------------------- exact: LQR
def scalar_riccati(a, b, q, r, gamma):
    """The scalar discounted Riccati fixed point, by the quadratic formula."""
    # P = q + g a^2 P - (g a b P)^2 / (r + g b^2 P)  <=>  A2 P^2 + A1 P + A0 = 0
    g = gamma
    a2 = g * b * b
    a1 = r - g * a * a * r - q * g * b * b
    a0 = -q * r
    p = (-a1 + math.sqrt(a1 * a1 - 4 * a2 * a0)) / (2 * a2)
    return p, g * a * b * p / (r + g * b * b * p)


def test_scalar_riccati_agrees_with_scipy():
    s = ScalarLinearPlanar()
    p, k = scalar_riccati(s.a, s.b, s.q, s.rho, s.gamma)
    sol = discounted_lqr(
        np.array([[s.a]]), np.array([[s.b]]), np.array([[s.q]]), np.array([[s.rho]]), s.gamma
    )
    g = math.sqrt(s.gamma)
    p_scipy = scipy.linalg.solve_discrete_are(
        np.array([[g * s.a]]), np.array([[g * s.b]]), np.array([[s.q]]), np.array([[s.rho]])
    )
    assert p == pytest.approx(float(sol.P[0, 0]), rel=1e-12)
    assert p == pytest.approx(float(p_scipy[0, 0]), rel=1e-12)
    assert k == pytest.approx(float(sol.K[0, 0]), rel=1e-12)


@pytest.fixture(scope="module")
def lq_reference():
    s = ScalarLinearPlanar()
    x0 = initial_states(s, 20, seed=3)
    ref = solve_reference(
        s,
        uniform_partition(s, 21),
        [Resolution(4, 41), Resolution(6, 61)],
        x0,
        60,
        epsilon=1e-9,
        objective="eager",
    )
    return s, x0, ref


def test_lq_reference_value_and_gain_are_the_discounted_lqr(lq_reference):
    s, _, ref = lq_reference
    p, k = scalar_riccati(s.a, s.b, s.q, s.rho, s.gamma)
    p_y = s.q_y / (1 - s.gamma * s.c**2)
    vf = ref.solutions[1].vfunction
    assert vf.converged
    # inside the box the controlled trajectories stay in (|x| <= 1): V = -(P x^2 + P_y y^2)
    xs = torch.linspace(-1, 1, 9, dtype=DTYPE)
    grid = torch.cartesian_prod(xs, xs)
    exact = -(p * grid[:, 0] ** 2 + p_y * grid[:, 1] ** 2)
    # multilinear interpolation of a quadratic: an error of order h^2 (h = 0.05 here)
    assert torch.allclose(vf(grid), exact, atol=0.02 * p + 1e-3)
    # the greedy action at x is -K x, to the fine action grid's spacing (0.1)
    from pdtorch.derivation.base import make_objective
    from pdtorch.derivation.fine_grid import FineGrid

    u = FineGrid(points=61).derive(make_objective(vf, "eager"), grid).actions[:, 0]
    assert torch.allclose(u, -k * grid[:, 0], atol=0.1 + 1e-9)
    # a wrong sign of the gain would be off by 2 K |x| >= 1 at |x| = 1
    assert not torch.allclose(u, k * grid[:, 0], atol=0.5)


def test_lq_reference_returns_are_the_lqr_policy_returns(lq_reference):
    s, x0, ref = lq_reference
    _, k = scalar_riccati(s.a, s.b, s.q, s.rho, s.gamma)
    # the exact optimal policy u = -K x rolled out over the same 60 steps, in numpy
    x, y = x0[:, 0].numpy().copy(), x0[:, 1].numpy().copy()
    ret = np.zeros_like(x)
    for t in range(60):
        u = -k * x
        ret += s.gamma**t * -(s.q * x**2 + s.q_y * y**2 + s.rho * u**2)
        x, y = s.a * x + s.b * u, s.c * y
    got = ref.returns.numpy()
    assert np.all(got <= ret + 1e-9 * np.abs(ret))  # nothing beats the optimum
    # within the fine action grid's quantisation: 61 actions 0.1 apart, so near x = 0 the
    # greedy action is up to 0.05 from -K x; (rho + gamma b^2 P) 0.05^2 per step over the
    # 1 / (1 - gamma) = 10 steps of the discount is below 0.01
    assert np.allclose(got, ret, rtol=2e-3, atol=0.01)
    assert np.abs(got - ret).mean() < 0.01
    # refinement: the finer resolution is the closer to the exact optimum, and the check
    # reports the two resolutions' difference as it is
    check = ref.metrics[0]["discounted_return"].numpy()
    assert np.abs(got - ret).mean() < np.abs(check - ret).mean()
    diff = got.mean() - check.mean()
    assert ref.difference() == pytest.approx(diff, rel=1e-12)
    assert ref.relative_difference() == pytest.approx(abs(diff) / abs(got.mean()), rel=1e-12)
    assert ref.certified() == (abs(diff) <= 1e-3 * abs(got.mean()))


# ---------------------------------------------------------------------------- exact: bang-bang
def test_minimum_time_reference_is_bang_bang_on_the_switching_curve():
    s = MinimumTimeDoubleIntegrator()
    sol = solve_resolution(
        s, uniform_partition(s, 31), Resolution(4, 21), epsilon=1e-8, max_iterations=20_000
    )
    assert sol.converged
    from pdtorch.derivation.base import make_objective
    from pdtorch.derivation.fine_grid import FineGrid

    xs = torch.linspace(-0.6, 0.6, 25, dtype=DTYPE)
    states = torch.cartesian_prod(xs, xs)
    sw = s.switching(states)
    away = (sw.abs() > 0.1) & ~s.terminal(states)  # clear of the switching curve and target
    assert int(away.sum()) > 300
    u = FineGrid(points=21).derive(make_objective(sol.vfunction, "eager"), states).actions[:, 0]
    expected = -torch.sign(sw)
    # bang-bang: every action away from the curve is at a bound, the closed form's one
    assert torch.equal(u[away], expected[away])
    # and a policy of the opposite sign would be caught
    assert not torch.equal(-u[away], expected[away])


# ---------------------------------------------------------------------------- certification
def fake_reference(check_mean: float, ref_mean: float, tolerance: float = 1e-3) -> Reference:
    def metrics(mean):
        return {"discounted_return": torch.full((4,), mean, dtype=DTYPE)}

    class Sol:
        def __init__(self, res):
            self.resolution = res

    return Reference(
        "pendulum",
        [Sol(Resolution(4, 41)), Sol(Resolution(6, 61))],
        [metrics(check_mean), metrics(ref_mean)],
        tolerance,
        0.0,
    )


def test_refinement_check_passes_within_and_fails_beyond_the_tolerance():
    check_certified(fake_reference(-100.05, -100.0))  # 0.05 % < 0.1 %
    ref = fake_reference(-100.2, -100.0)  # 0.2 %
    assert ref.relative_difference() == pytest.approx(0.002)
    assert ref.difference() == pytest.approx(0.2)
    with pytest.raises(ReferenceNotCertified) as err:
        check_certified(ref)
    line = str(err.value)
    assert "\n" not in line
    assert "-100" in line and "0.2 %" in line and "0.1 %" in line


# ---------------------------------------------------------------------------- config
BASE = {
    "run": "t",
    "systems": {
        "pendulum": {
            "grid": [{"count": 20}, {"count": 21}],
            "evaluation": {"horizon": 20, "initial_states": 4},
            "reference": {},
        }
    },
    "methods": {"discrete": {}},
}


def test_reference_block_defaults_and_checks():
    config = cfg.validate(BASE)
    block = cfg.reference_block(config, "pendulum")
    assert block == {
        "factors": [4, 6],
        "action_points": [41, 61],
        "tolerance": 0.001,
        "layout": "csr",
        "epsilon": None,
    }
    bad = {
        **BASE,
        "systems": {"pendulum": {**BASE["systems"]["pendulum"], "reference": {"factors": [6, 4]}}},
    }
    with pytest.raises(cfg.ConfigError, match="second resolution must be finer"):
        cfg.validate(bad)
    no_eval = {
        **BASE,
        "systems": {"pendulum": {"grid": [{"count": 20}, {"count": 21}], "reference": {}}},
    }
    with pytest.raises(cfg.ConfigError, match="evaluation block"):
        cfg.validate(no_eval)
    four = {
        **BASE,
        "systems": {
            "double_pendulum": {
                "grid": [{"count": 8}, {"count": 7}, {"count": 8}, {"count": 7}],
                "evaluation": {"horizon": 20, "initial_states": 4},
                "reference": {},
            }
        },
    }
    with pytest.raises(cfg.ConfigError, match="needs a 2-D state"):
        cfg.validate(four)


# ---------------------------------------------------------------------------- stages
def test_reference_and_regret_stages_end_to_end(tmp_path, caplog):
    """sample -> viterate -> evaluate (two methods) -> reference -> regret by the command
    line: the regret table is the reference's return minus each episode's."""
    import pandas as pd
    import yaml

    from pdtorch.cli import main

    config = {
        "run": "t",
        "seed": 5,
        "systems": {
            "pendulum": {
                "grid": [{"count": 20}, {"count": 21, "exponent": 1.5}],
                "viteration": {"epsilon": 1e-4},
                "evaluation": {"horizon": 30, "initial_states": 4, "trajectories": 1},
                "reference": {"factors": [4, 5], "action_points": [11, 21], "tolerance": 0.5},
            }
        },
        "methods": {"discrete": {}, "fine_grid": {"points": 11}, "chebyshev": {}},
    }
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    args = ["--config", str(path), "--system", "pendulum", "--threads", "1"]
    tr, vf = tmp_path / "t.pt", tmp_path / "v.pt"
    assert main(["sample", *args, "--out", str(tr)]) == 0
    assert main(["viterate", *args, "--transitions", str(tr), "--out", str(vf)]) == 0
    tables = []
    for method in config["methods"]:
        out = tmp_path / f"{method}.csv"
        evaluate = ["evaluate", *args, "--method", method, "--vfunction", str(vf)]
        assert main([*evaluate, "--out-table", str(out),
                     "--out-trajectories", str(tmp_path / f"{method}.npz")]) == 0  # fmt: skip
        tables.append(str(out))
    ref, ref_json = tmp_path / "reference.csv", tmp_path / "reference.json"
    assert main(["reference", *args, "--out-table", str(ref), "--out-summary", str(ref_json)]) == 0
    info = json.loads(ref_json.read_text())
    assert [r["grid"] for r in info["resolutions"]] == [
        [80, 81],
        [100, 101],
    ]  # 20 x f; 20 cells x f + 1
    assert [r["actions"] for r in info["resolutions"]] == [11, 21]
    assert info["certified"] and info["peak_rss_bytes"] > 0
    reg, summ = tmp_path / "regret.csv", tmp_path / "regret_summary.csv"
    regret = ["regret", "--config", str(path), "--tables", *tables, "--references", str(ref)]
    assert main([*regret, "--out-episodes", str(reg), "--out-summary", str(summ)]) == 0
    r = pd.read_csv(reg)
    j_ref = pd.read_csv(ref).set_index("initial_state")["discounted_return"]
    for method in config["methods"]:
        ep = pd.read_csv(tmp_path / f"{method}.csv").set_index("initial_state")
        got = r[r["method"] == method].set_index("initial_state")["regret"]
        assert np.allclose(got, j_ref - ep["discounted_return"], rtol=0, atol=1e-12)
    s = pd.read_csv(summ).set_index("method")
    assert s.loc["discrete", "mean_regret"] == pytest.approx(
        float(r[r["method"] == "discrete"]["regret"].mean()), rel=1e-12
    )
    # a reference that the tolerance does not certify fails in one line and writes no table
    config["systems"]["pendulum"]["reference"]["tolerance"] = 1e-9
    path.write_text(yaml.safe_dump(config))
    ref.unlink()
    caplog.clear()
    assert main(["reference", *args, "--out-table", str(ref), "--out-summary", str(ref_json)]) == 2
    assert "not certified" in caplog.text and not ref.exists()
