"""Regret against the reference (pdtorch.regret) and its place in the claims."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pdtorch.regret import regret_episodes, summarize_regret
from pdtorch.report.claims import Claim, _with_regret


def episodes(returns: dict[str, list[float]], system: str = "pendulum") -> pd.DataFrame:
    rows = []
    for method, values in returns.items():
        for i, v in enumerate(values):
            rows.append(
                {"system": system, "method": method, "vfunction": "multilinear",
                 "initial_state": i, "discounted_return": v, "evals_per_decision": 5}
            )  # fmt: skip
    return pd.DataFrame(rows)


def reference(values: list[float], system: str = "pendulum") -> pd.DataFrame:
    return pd.DataFrame(
        {"system": system, "initial_state": range(len(values)), "discounted_return": values}
    )


def test_regret_is_reference_minus_method_per_initial_state():
    ep = episodes({"discrete": [-12.0, -20.0, -9.0], "chebyshev": [-11.0, -19.0, -8.5]})
    ref = reference([-10.0, -18.0, -8.0])
    out = regret_episodes(ep, ref)
    assert out["regret"].tolist() == [2.0, 2.0, 1.0, 1.0, 1.0, 0.5]
    assert out["reference_return"].tolist() == [-10.0, -18.0, -8.0] * 2
    # an episode from an initial state the reference does not have is an error, not a NaN
    with pytest.raises(ValueError, match="no reference row"):
        regret_episodes(ep, reference([-10.0, -18.0]))
    # systems without a reference are left out
    other = pd.concat([ep, episodes({"discrete": [-1.0]}, system="magman")])
    assert set(regret_episodes(other, ref)["system"]) == {"pendulum"}


def test_summary_mean_ci_closed_fraction_and_resolution():
    rng = np.random.default_rng(0)
    ref = rng.uniform(-100, -50, 30)
    disc = ref - rng.uniform(2, 4, 30)  # mean regret ~3
    cheb = ref - rng.uniform(0.5, 1.5, 30)  # ~1: closes ~2/3
    near = ref - rng.uniform(0, 0.01, 30)  # within 0.1 % of |J_ref| ~ 0.075
    ep = episodes({"discrete": list(disc), "chebyshev": list(cheb), "fine_grid": list(near)})
    reg = regret_episodes(ep, reference(list(ref)))
    s = summarize_regret(reg, ep, {"pendulum": 1e-3}, seed=1, n_resamples=999).set_index("method")
    for method, values in [("discrete", disc), ("chebyshev", cheb)]:
        mean = float(np.mean(ref - values))
        assert s.loc[method, "mean_regret"] == pytest.approx(mean, rel=1e-12)
        assert s.loc[method, "regret_ci_low"] < mean < s.loc[method, "regret_ci_high"]
    closed = 1 - s.loc["chebyshev", "mean_regret"] / s.loc["discrete", "mean_regret"]
    assert s.loc["chebyshev", "closed_fraction"] == pytest.approx(closed, rel=1e-12)
    assert 0.5 < closed < 0.8
    assert s.loc["discrete", "closed_fraction"] == pytest.approx(0.0, abs=1e-15)
    tol = 1e-3 * abs(float(np.mean(ref)))
    assert s.loc["discrete", "tolerance"] == pytest.approx(tol, rel=1e-12)
    assert bool(s.loc["discrete", "resolved"]) and bool(s.loc["chebyshev", "resolved"])
    assert not bool(s.loc["fine_grid", "resolved"])
    rel = s.loc["discrete", "mean_regret"] / abs(float(np.mean(ref)))
    assert s.loc["discrete", "relative_regret"] == pytest.approx(rel, rel=1e-12)


def regret_summary(values: dict[str, float], resolved: dict[str, bool]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {"system": "magman_1", "vfunction": "multilinear", "method": m, "mean_regret": v,
             "resolved": resolved[m], "tolerance": 0.001}
            for m, v in values.items()
        ]
    )  # fmt: skip


def claim_with(holds: bool) -> Claim:
    claim = Claim(1, "s", "c", verdict="reproduced" if holds else "not reproduced")
    for m in ("fine_grid", "chebyshev"):
        claim.rows.append(
            {"system": "magman_1", "method": m, "baseline": "discrete", "holds": holds,
             "decides": True}
        )  # fmt: skip
    return claim


def test_a_claim_holding_within_the_certified_tolerance_is_vacuous_here():
    values = {"discrete": 0.0004, "fine_grid": 0.0001, "chebyshev": 0.0002}
    within = regret_summary(values, dict.fromkeys(values, False))
    claim = claim_with(True)
    _with_regret(claim, within, "multilinear")
    assert claim.verdict == "vacuous here" and claim.vacuous == ["magman_1"]
    assert "Vacuous here on magman_1" in claim.note
    assert claim.rows[0]["regret"] == 0.0001 and claim.rows[0]["baseline_regret"] == 0.0004
    # the same claim with discrete's regret resolved (above the tolerance) keeps its verdict
    resolved = regret_summary(values, {"discrete": True, "fine_grid": False, "chebyshev": False})
    claim = claim_with(True)
    _with_regret(claim, resolved, "multilinear")
    assert claim.verdict == "reproduced" and not claim.vacuous
    # a claim that does not hold is not vacuous, whatever the regret
    claim = claim_with(False)
    _with_regret(claim, within, "multilinear")
    assert claim.verdict == "not reproduced" and not claim.vacuous
    # no regret table: nothing changes
    claim = claim_with(True)
    _with_regret(claim, None, "multilinear")
    assert claim.verdict == "reproduced" and "regret" not in claim.rows[0]
