"""The gain stage: K_hat of a known linear policy, the exact LQR greedy policy, the ball, the
cheap-control K* of the double pendulum, config keys, the CLI, and claim 5."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from conftest import QUICK

from pdtorch import config as cfg
from pdtorch import derivation, gain, lqr, plan, systems
from pdtorch.cli import main
from pdtorch.derivation.base import Derivation, Method
from pdtorch.report import local_optimality as lo
from pdtorch.systems.base import DTYPE
from pdtorch.testing import ScalarLinear


class FixedValue:
    """A ValueFunction: ``V(x) = -dx^T P dx`` (P = 0: zero) for a system (angles wrapped)."""

    def __init__(self, system, p=None):
        self.system, self.gamma = system, system.gamma
        self.actions = torch.zeros(1, system.action_dim, dtype=DTYPE)
        self.p = torch.zeros(system.state_dim, system.state_dim, dtype=DTYPE) if p is None else p

    def __call__(self, x):
        dx = x - torch.tensor(self.system.goal, dtype=x.dtype)
        return -torch.einsum("...i,ij,...j->...", dx, self.p.to(x.dtype), dx)


@dataclasses.dataclass(frozen=True)
class Linear(Method):
    """A fake method whose derived policy is exactly ``u = clip(-K dx + c)``."""

    name = "linear"
    k: tuple = ()
    c: tuple = ()

    def derive(self, objective, x):
        s = objective.system
        k = torch.tensor(self.k, dtype=DTYPE)
        u = -lqr.state_deviation(s, x) @ k.T + torch.tensor(self.c, dtype=DTYPE)
        return Derivation(s.clip_action(u), 1)


def _k_hat(table: pd.DataFrame, row: int, system) -> np.ndarray:
    r = table.iloc[row]
    return np.array([[r[f"khat_{a}_{s}"] for s in system.state_names] for a in system.action_names])


def test_gain_table_recovers_a_known_linear_policy_exactly():
    s = systems.make("double_pendulum")
    k = ((30.0, 8.0, 10.0, 2.0), (10.0, 2.5, 6.0, 1.5))
    methods = {"linear": Linear(k=k, c=(0.1, -0.05)), "zero": Linear(k=((0.0,) * 4,) * 2, c=(0, 0))}
    table = gain.gain_table(
        FixedValue(s),
        methods,
        system_label="dp_entry",
        representation="multilinear",
        ball=(0.02, 0.05, 0.02, 0.05),
        states=100,
        seed=3,
        resamples=500,
    )
    assert list(table["method"]) == ["linear", "zero"]
    assert (table["system"] == "dp_entry").all() and (table["vfunction"] == "multilinear").all()
    assert np.allclose(_k_hat(table, 0, s), k, atol=1e-9)  # the sign and the column order
    k_star, _ = lqr.system_lqr(s)
    expected = lqr.gain_error(np.array(k), k_star.K)
    r = table.iloc[0]
    assert r["gain_error"] == pytest.approx(expected, rel=1e-9)
    # an exactly linear policy: every resample gives the same gain, the residual is zero
    assert r["gain_error_ci_low"] == pytest.approx(expected, rel=1e-9)
    assert r["gain_error_ci_high"] == pytest.approx(expected, rel=1e-9)
    assert r["residual"] < 1e-10 and r["relative_residual"] < 1e-9
    assert r["fitted_states"] == 100
    assert table.iloc[1]["gain_error"] == pytest.approx(1.0)  # K_hat = 0
    kstar_cols = [f"kstar_{a}_{x}" for a in s.action_names for x in s.state_names]
    assert np.allclose(r[kstar_cols].to_numpy(float), k_star.K.ravel())


def test_on_the_lqr_value_chebyshev_finds_k_star_and_discrete_does_not():
    """G = r + gamma V_LQR(f(x, u)) is quadratic in u with its argmax at -K* x: chebyshev
    (exact on a quadratic) recovers K*, and V_hat = V_LQR gives ratio 1 and no difference."""
    s = ScalarLinear()
    sol, _ = lqr.system_lqr(s)
    vf = FixedValue(s, torch.from_numpy(sol.P))
    methods = {
        "chebyshev": derivation.make("chebyshev", degree=4),
        "discrete": derivation.make("discrete"),
    }
    vf.actions = torch.tensor([[-1.0], [0.0], [1.0]], dtype=DTYPE)
    table = gain.gain_table(
        vf, methods, system_label="s", representation="r", cores=[np.linspace(-10, 10, 21)]
    )
    cheb, disc = table.iloc[0], table.iloc[1]
    assert cheb["gain_error"] < 1e-6 and cheb["relative_residual"] < 1e-5
    assert disc["gain_error"] > 0.1 and disc["relative_residual"] > 0.2  # a staircase
    assert cheb["v_mean_abs_diff"] < 1e-12 and cheb["v_goal"] == 0
    for r in gain.RADII:
        assert cheb[f"v_ratio_r{r:g}"] == pytest.approx(1.0, rel=1e-12)
        assert cheb[f"v_excess_r{r:g}"] == pytest.approx(1.0, rel=1e-12)
    # the automatic ball: the core spacing (1.0) scaled so that the LQR action reaches half
    # of the bound 5 on the ball's edge
    assert cheb["spacing_x"] == pytest.approx(1.0)
    assert cheb["ball_x"] == pytest.approx(0.5 * 5.0 / sol.K[0, 0])
    assert 0.45 < cheb["lqr_max_action_fraction"] <= 0.5


def test_the_excess_ratio_takes_off_the_value_at_the_goal():
    """V_hat = V_LQR + c: the raw ratio at radius r is 1 + c / V_LQR(r), the excess ratio 1."""
    s = ScalarLinear()
    sol, _ = lqr.system_lqr(s)
    offset = -2.0

    class Offset(FixedValue):
        def __call__(self, x):
            return super().__call__(x) + offset

    vf = Offset(s, torch.from_numpy(sol.P))
    vf.actions = torch.tensor([[-1.0], [0.0], [1.0]], dtype=DTYPE)
    table = gain.gain_table(
        vf, {"chebyshev": derivation.make("chebyshev", degree=4)}, system_label="s",
        representation="r", cores=[np.linspace(-10, 10, 21)],
    )  # fmt: skip
    row = table.iloc[0]
    assert row["v_goal"] == pytest.approx(offset)
    ball = row["ball_x"]
    for r in gain.RADII:
        v_lqr = sol.value(np.array([[r * ball]])).mean()  # 1-D: both directions alike
        assert row[f"v_ratio_r{r:g}"] == pytest.approx(1.0 + offset / v_lqr, rel=1e-9)
        assert row[f"v_excess_r{r:g}"] == pytest.approx(1.0, rel=1e-12)
    assert row["gain_error"] < 1e-6  # an offset changes no derivation


def test_choose_ball_and_goal_spacing():
    s = systems.make("double_pendulum")
    k_star, _ = lqr.system_lqr(s)
    cores = [np.linspace(-np.pi, np.pi, 12, endpoint=False), np.linspace(-4, 4, 9)] * 2
    spacing = gain.goal_spacing(s, cores)
    assert np.allclose(spacing, [2 * np.pi / 12, 1.0, 2 * np.pi / 12, 1.0])
    half = gain.choose_ball(s, k_star.K, spacing, 0.4)
    assert np.allclose(half / spacing, (half / spacing)[0])  # the same cells along every axis
    reach = np.linalg.norm(k_star.K * half, axis=1) / np.array([3.0, 1.0])
    assert reach.max() == pytest.approx(0.4) and (reach <= 0.4 + 1e-12).all()
    # periodic spacing wraps: a core at -pi + tiny is next to one at pi - tiny
    p = systems.make("pendulum")
    wrapped = gain.goal_spacing(p, [np.array([-3.0, 0.0, 3.0]), np.array([-1.0, 0.0, 2.0])])
    assert np.allclose(wrapped, [3.0, 1.0])


def test_double_pendulum_k_star_is_the_converged_cheap_control_limit():
    s = systems.make("double_pendulum")
    table = gain.gain_table(
        FixedValue(s),
        {"zero": Linear(k=((0.0,) * 4,) * 2, c=(0, 0))},
        system_label="double_pendulum",
        representation="multilinear",
        ball=(0.02, 0.05, 0.02, 0.05),
        states=20,
        resamples=100,
    )
    r = table.iloc[0]
    assert r["lqr_r"] <= 1e-6 and r["lqr_r_change"] <= 1e-3
    k_star = np.array([[r[f"kstar_{a}_{x}"] for x in s.state_names] for a in s.action_names])
    # independently of the stopping rule: r a thousand times smaller moves K* by < 1e-3
    a, b = lqr.linearize(s)
    q, _, _ = lqr.reward_weights(s)
    smaller = lqr.discounted_lqr(a, b, q, r["lqr_r"] * 1e-3 * np.eye(2), s.gamma)
    assert np.linalg.norm(smaller.K - k_star) / np.linalg.norm(k_star) < 1e-3
    # and the pendulum, with an action cost, needs no limit
    pendulum = gain.gain_table(
        FixedValue(systems.make("pendulum")),
        {"zero": Linear(k=((0.0, 0.0),), c=(0.0,))},
        system_label="p",
        representation="m",
        ball=(0.1, 0.5),
        states=20,
        resamples=100,
    )
    assert len(pendulum) == 1 and np.isnan(pendulum["lqr_r"].iloc[0])


def test_bootstrap_ci_brackets_a_noisy_fit_and_is_seeded():
    s = systems.make("pendulum")
    rng = np.random.default_rng(0)
    dx = rng.uniform(-0.1, 0.1, (200, 2))
    k_true = np.array([[6.0, 0.6]])
    u = -dx @ k_true.T + 0.05 * rng.normal(size=(200, 1))
    k_star, _ = lqr.system_lqr(s)
    boot = gain._bootstrap_gain_errors(dx, u, k_star.K, 999, seed=1)
    assert boot.shape == (999,)
    point = lqr.gain_error(k_true, k_star.K)
    assert np.quantile(boot, 0.025) < point < np.quantile(boot, 0.975)
    assert np.array_equal(boot, gain._bootstrap_gain_errors(dx, u, k_star.K, 999, seed=1))
    # the batched weighted normal equations = lstsq on each resample's repeated rows
    counts = gain.resample_counts(200, 999, seed=1)
    assert (counts.sum(axis=1) == 200).all()
    for b in (0, 1, 500, 998):
        rows = np.repeat(np.arange(200), counts[b].astype(int))
        design = np.hstack([-dx[rows], np.ones((200, 1))])
        coef = np.linalg.lstsq(design, u[rows], rcond=None)[0]
        assert boot[b] == pytest.approx(lqr.gain_error(coef[:2].T, k_star.K), rel=1e-9)


# ---------------------------------------------------------------------------- systems, config
def test_systems_declare_their_lqr_anchor():
    assert systems.make("pendulum").lqr_anchor() is None
    assert systems.make("double_pendulum", action_cost=0.05).lqr_anchor() is None
    assert "kink" in systems.make("mountain_car_3d").lqr_anchor()
    assert "slope" in systems.make("mountain_car_3d", distance="quadratic").lqr_anchor()
    conf = cfg.validate(yaml.safe_load(QUICK.read_text()))
    assert plan.gain_systems(conf) == ["pendulum", "double_pendulum"]
    assert list(plan.gain_skipped(conf)) == ["mountain_car_3d"]


def test_gain_config_defaults_and_errors():
    quick = yaml.safe_load(QUICK.read_text())
    conf = cfg.validate(quick)
    assert conf["systems"]["pendulum"]["gain"] == {
        "ball": None,
        "states": 200,
        "action_fraction": 0.5,
    }
    bad = yaml.safe_load(QUICK.read_text())
    bad["systems"]["pendulum"]["gain"] = {"ball": [0.1, 0.2, 0.3]}
    with pytest.raises(cfg.ConfigError, match=r"systems.pendulum.gain.ball: needs 2 positive"):
        cfg.validate(bad)
    for block, message in [
        ({"ball": [0.1, -1.0]}, "gain.ball"),
        ({"states": 3}, "gain.states: 3 is less than the minimum of 10"),
        ({"action_fraction": 1.5}, "gain.action_fraction"),
        ({"radius": 1}, "unknown config key systems.pendulum.gain.radius"),
    ]:
        bad["systems"]["pendulum"]["gain"] = block
        with pytest.raises(cfg.ConfigError, match=message):
            cfg.validate(bad)
    # a gain change re-keys the gain jobs only
    other = yaml.safe_load(QUICK.read_text())
    other["systems"]["pendulum"]["gain"] = {"states": 50}
    other = cfg.validate(other)
    assert cfg.gain_key(other, "pendulum", "pchip") != cfg.gain_key(conf, "pendulum", "pchip")
    assert cfg.representation_key(other, "pendulum", "pchip") == cfg.representation_key(
        conf, "pendulum", "pchip"
    )
    assert cfg.gain_key(other, "double_pendulum", "multilinear") == cfg.gain_key(
        conf, "double_pendulum", "multilinear"
    )


def test_gain_cli_refuses_a_system_without_anchor_in_one_line(tmp_path, caplog):
    with caplog.at_level(logging.ERROR):
        status = main(
            [
                "gain",
                "--config",
                str(QUICK),
                "--system",
                "mountain_car_3d",
                "--vfunction",
                str(tmp_path / "v.pt"),
                "--out",
                str(tmp_path / "g.csv"),
            ]
        )
    assert status == 2
    lines = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(lines) == 1 and "systems.mountain_car_3d: no LQR anchor" in lines[0]
    assert not (tmp_path / "g.csv").exists()


# ---------------------------------------------------------------------------- claim 5
def _gains(rows: list[tuple[str, str, float, float, float, float]]) -> pd.DataFrame:
    """(system, vfunction, gain_error, ci_low, ci_high, relative_residual) of chebyshev."""
    return pd.DataFrame(
        [
            {
                "system": s,
                "vfunction": v,
                "method": "chebyshev",
                "gain_error": g,
                "gain_error_ci_low": lo_,
                "gain_error_ci_high": hi,
                "relative_residual": rr,
            }
            for s, v, g, lo_, hi, rr in rows
        ]
    )


def test_claim_5_reproduced_and_not_reproduced():
    good = [
        ("p", "multilinear", 0.3, 0.2, 0.4, 0.5),
        ("p", "pchip", 0.05, 0.03, 0.08, 0.1),
        ("p", "bspline", 0.2, 0.1, 0.3, 0.2),
    ]
    claim = lo.lqr_claim(_gains(good), ["p"], {})
    assert claim.verdict == "reproduced"
    deciding = [r for r in claim.rows if r["decides"]]
    assert [r["vfunction"] for r in deciding] == ["pchip"] and deciding[0]["holds"]
    # each part of the criterion can fail it
    for change in [
        ("p", "pchip", 0.05, 0.03, 0.12, 0.1),  # CI reaches above 0.10
        ("p", "pchip", 0.05, 0.03, 0.08, 0.4),  # a staircase, not a linear policy
    ]:
        claim = lo.lqr_claim(_gains([good[0], change]), ["p"], {})
        assert claim.verdict == "not reproduced", change
    close = [("p", "multilinear", 0.09, 0.07, 0.12, 0.1), ("p", "pchip", 0.06, 0.04, 0.08, 0.1)]
    assert lo.lqr_claim(_gains(close), ["p"], {}).verdict == "not reproduced"  # CIs overlap
    # two systems, one holds; a third without a smooth chebyshev is not testable
    two = good + [("d", "multilinear", 0.9, 0.8, 1.0, 0.4), ("d", "pchip", 0.5, 0.4, 0.6, 0.3)]
    claim = lo.lqr_claim(_gains(two + [("e", "multilinear", 0.9, 0.8, 1.0, 0.4)]), list("pde"), {})
    assert claim.verdict == "partly reproduced (1 of 3 systems)"
    assert claim.untestable == ["e"] and "Not testable on e" in claim.note
    claim = lo.lqr_claim(
        _gains([("e", "multilinear", 0.9, 0.8, 1.0, 0.4)]), ["e"], {"car": "a kink"}
    )
    assert claim.verdict == "not testable" and "car: a kink" in claim.note
    # chebyshev saturating on the whole multilinear ball counts as far from K*
    sat = [("p", "multilinear", np.nan, np.nan, np.nan, np.nan), good[1]]
    assert lo.lqr_claim(_gains(sat), ["p"], {}).verdict == "reproduced"


# ---------------------------------------------------------------------------- report partials
def test_local_optimality_and_claim_5_render(tmp_path):
    """The section shows K*, the cheap-control r, the ball, every gain row and the V_hat
    comparison of the gain table; claim 5 its verdict and the reason a system is skipped."""
    from pdtorch.report.render import environment

    s = systems.make("double_pendulum")
    k = ((30.0, 8.0, 10.0, 2.0), (10.0, 2.5, 6.0, 1.5))
    tables = [
        gain.gain_table(
            FixedValue(s),
            {"chebyshev": Linear(k=k, c=(0.0, 0.0))},
            system_label="double_pendulum",
            representation=rep,
            ball=(0.02, 0.05, 0.02, 0.05),
            states=50,
            resamples=200,
        )
        for rep in ("multilinear", "pchip")
    ]
    gains = pd.concat(tables, ignore_index=True)
    skipped = {"mountain_car_3d": "a kink at the goal"}
    vfs = {"double_pendulum": FixedValue(s)}
    claim = lo.lqr_claim(gains, ["double_pendulum"], skipped)
    assert claim.verdict == "not reproduced"  # the same gain on both: not below multilinear
    env = environment()
    html = env.get_template("local_optimality.html").render(
        lqr=lo.section(gains, ["double_pendulum"], skipped, vfs),
        figs={"gains": None},
        confidence=0.95,
    )
    r = gains.iloc[0]
    assert f"{r['gain_error']:.4g}" in html and f"r = {r['lqr_r']:.4g}".replace("-", "−") in html
    assert html.count('<tr data-vfunction="pchip" data-method="chebyshev">') == 1
    assert "[41.65, 9.884, 12.272, 3.066]" in html  # K*
    assert "mountain_car_3d — a kink at the goal" in html
    html = env.get_template("claims_representations.html").render(
        representation_claims=[], lqr_claim=claim, claims=[], eval_systems=[]
    )
    assert 'id="claim5"' in html and "not reproduced" in html
    assert "mountain_car_3d: a kink at the goal" in html


def test_a_system_entry_of_another_name_has_its_models_anchor():
    """``double_pendulum_action_cost: {model: double_pendulum, ...}`` has the double pendulum's
    anchor; its K* has the action cost (no cheap-control limit) and its rows its own name."""
    raw = yaml.safe_load(QUICK.read_text())
    variant = {**raw["systems"]["double_pendulum"], "model": "double_pendulum"}
    variant["params"] = {"action_cost": 0.05}
    raw["systems"]["double_pendulum_action_cost"] = variant
    conf = cfg.validate(raw)
    assert plan.gain_systems(conf) == ["pendulum", "double_pendulum", "double_pendulum_action_cost"]
    model = cfg.build_system(conf, "double_pendulum_action_cost")
    table = gain.gain_table(
        FixedValue(model),
        {"zero": Linear(k=((0.0,) * 4,) * 2, c=(0, 0))},
        system_label="double_pendulum_action_cost",
        representation="multilinear",
        ball=(0.02, 0.05, 0.02, 0.05),
        states=20,
        resamples=100,
    )
    assert table["system"].iloc[0] == "double_pendulum_action_cost"
    assert np.isnan(table["lqr_r"].iloc[0])  # R = 0.05 I: no limit needed
    paper = lqr.system_lqr(systems.make("double_pendulum"))[0].K
    k = np.array(
        [[table[f"kstar_{a}_{s}"].iloc[0] for s in model.state_names] for a in model.action_names]
    )
    assert lqr.gain_error(k, paper) > 0.05  # the action cost lowers the gain
