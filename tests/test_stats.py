"""Statistics: IQM, bootstrap CIs, Holm, Wilcoxon, probability of improvement, `pdtorch stats`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from scipy import stats as sps

from pdtorch import cli
from pdtorch.evaluation import TABLE_COLUMNS
from pdtorch.stats import (
    SUMMARY_COLUMNS,
    TEST_COLUMNS,
    bootstrap_ci,
    compare,
    holm,
    iqm,
    prob_improvement,
    sort_episodes,
    summarize,
    wilcoxon_paired,
)


# ------------------------------------------------------------------ IQM and CIs
def test_iqm_known_values_and_direct_numpy():
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm(np.array([100.0, 1, 2, 3, -50, 4, 5, 6])) == pytest.approx(3.5)  # outliers cut
    rng = np.random.default_rng(0)
    for n in (4, 10, 13, 100):
        x = rng.standard_normal(n)
        cut = int(0.25 * n)
        direct = np.sort(x)[cut : n - cut].mean()
        assert iqm(x) == pytest.approx(direct)


@pytest.mark.parametrize("statistic", [np.mean, iqm])
def test_bootstrap_ci_contains_estimate_and_matches_numpy(statistic):
    rng = np.random.default_rng(1)
    x = rng.normal(2.0, 1.0, 60)
    low, high = bootstrap_ci(x, statistic, seed=5, n_resamples=4000)
    point = float(statistic(x))
    assert low < point < high
    # a direct numpy percentile bootstrap agrees to well within the CI width
    idx = np.random.default_rng(9).integers(0, x.size, (20000, x.size))
    ref = np.percentile(statistic(x[idx], axis=-1), [2.5, 97.5])
    width = high - low
    assert abs(low - ref[0]) < 0.15 * width and abs(high - ref[1]) < 0.15 * width
    if statistic is np.mean:  # and the normal-theory interval for the mean
        half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
        assert width == pytest.approx(2 * half, rel=0.15)
    # seeded: same seed, same interval; another seed, a (slightly) different one
    assert bootstrap_ci(x, statistic, seed=5, n_resamples=4000) == (low, high)
    assert bootstrap_ci(x, statistic, seed=6, n_resamples=4000) != (low, high)


def test_bootstrap_ci_degenerate_inputs():
    assert bootstrap_ci(np.full(10, -3.25), np.mean, seed=0) == (-3.25, -3.25)
    assert bootstrap_ci(np.full(10, -3.25), iqm, seed=0) == (-3.25, -3.25)
    assert bootstrap_ci([7.0], iqm, seed=0) == (7.0, 7.0)
    # heavily tied data: BCa is undefined for the IQM (every jackknife value equal)
    x = np.array([0.0] * 19 + [1.0])
    for statistic in (np.mean, iqm):
        low, high = bootstrap_ci(x, statistic, seed=0, n_resamples=2000)
        assert np.isfinite([low, high]).all() and low <= float(statistic(x)) <= high
    with pytest.raises(ValueError, match="non-empty"):
        bootstrap_ci([], np.mean, seed=0)
    with pytest.raises(ValueError, match="non-finite"):
        bootstrap_ci([1.0, np.nan], np.mean, seed=0)


# ------------------------------------------------------------------ tests
def test_holm_hand_worked():
    # sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> running max 0.06
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm([np.nan, 0.2, 0.6]), [np.nan, 0.4, 0.6])
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])
    np.testing.assert_allclose(holm([0.02]), [0.02])
    assert holm([]).shape == (0,)


def test_wilcoxon_equals_scipy_and_degenerate_cases():
    rng = np.random.default_rng(3)
    for n in (8, 30, 80):
        x = rng.normal(0, 1, n)
        y = x + rng.normal(0.3, 1, n)
        res = sps.wilcoxon(x, y)
        assert wilcoxon_paired(x, y) == (float(res.statistic), float(res.pvalue))
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert wilcoxon_paired(x, x.copy()) == (0.0, 1.0)
    y = x + np.array([0, 0, 1, 2, -0.5, 3.0])  # some zero differences
    res = sps.wilcoxon(x, y)
    assert wilcoxon_paired(x, y) == (float(res.statistic), float(res.pvalue))


def test_probability_of_improvement_by_hand():
    assert prob_improvement([1, 2, 3, 4], [0, 2, 5, 4]) == pytest.approx((1 + 0.5 + 0 + 0.5) / 4)
    assert prob_improvement([3, 3, 3], [1, 2, 5]) == pytest.approx(2 / 3)
    assert prob_improvement([1, 1], [1, 1]) == 0.5
    with pytest.raises(ValueError):
        prob_improvement([1.0], [1.0, 2.0])


# ------------------------------------------------------------------ tables
def _episodes(seed: int = 0, n: int = 14) -> pd.DataFrame:
    """Two systems, three methods; fine_grid = discrete + 1 everywhere, 'other' noisy.

    n = 14: scipy's wilcoxon enumerates all 2^n sign flips for tied data with n <= 13 (slow).
    """
    rng = np.random.default_rng(seed)
    rows = []
    for system in ("pendulum", "mountain_car_3d"):
        base = rng.normal(-5, 1, n)
        values = {"discrete": base, "fine_grid": base + 1.0, "other": base + rng.normal(0, 1, n)}
        for method, v in values.items():
            for i in range(n):
                rows.append([system, method, i, v[i], 10 * v[i], 0.1, 0.2, i % 2 == 0, 3, 0.5])
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def test_summary_one_row_per_system_and_method():
    episodes = sort_episodes(
        _episodes(), ["pendulum", "mountain_car_3d"], ["discrete", "fine_grid"]
    )
    summary = summarize(episodes, seed=1, n_resamples=999)
    assert list(summary.columns) == SUMMARY_COLUMNS
    assert list(zip(summary["system"], summary["method"], strict=True)) == [
        (s, m) for s in ("pendulum", "mountain_car_3d") for m in ("discrete", "fine_grid", "other")
    ]
    row = summary.iloc[1]  # pendulum, fine_grid
    x = episodes.query("system == 'pendulum' and method == 'fine_grid'")["avg_reward"].to_numpy()
    assert row["n"] == 14
    assert row["mean_avg_reward"] == pytest.approx(x.mean())
    assert row["iqm_avg_reward"] == pytest.approx(np.sort(x)[3:11].mean())
    assert row["median_avg_reward"] == pytest.approx(np.median(x))
    assert row["mean_ci_low"] < x.mean() < row["mean_ci_high"]
    assert row["iqm_ci_low"] < row["iqm_avg_reward"] < row["iqm_ci_high"]
    assert row["success_rate"] == 0.5
    assert row["mean_ss_error"] == pytest.approx(0.1) and row["mean_chattering"] == pytest.approx(
        0.2
    )
    assert row["evals_per_decision"] == 3 and row["ms_per_decision"] == pytest.approx(0.5)
    pd.testing.assert_frame_equal(summary, summarize(episodes, seed=1, n_resamples=999))


def test_compare_pairs_by_initial_state_and_holm_within_system():
    episodes = _episodes()
    shuffled = episodes.sample(frac=1.0, random_state=4).reset_index(drop=True)
    tests = compare(sort_episodes(shuffled, None, ["discrete", "fine_grid", "other"]))
    assert list(tests.columns) == TEST_COLUMNS
    assert len(tests) == 2 * 4  # per system: 2 vs discrete + 2 vs fine_grid, never vs itself
    assert not (tests["method"] == tests["baseline"]).any()
    pair = tests.query("system == 'pendulum' and method == 'fine_grid' and baseline == 'discrete'")
    assert pair["prob_improvement"].item() == 1.0  # +1 for every paired initial state
    assert pair["n"].item() == 14
    back = tests.query("system == 'pendulum' and method == 'discrete' and baseline == 'fine_grid'")
    assert back["prob_improvement"].item() == 0.0
    e = episodes.query("system == 'mountain_car_3d'")
    x = e.query("method == 'other'")["avg_reward"].to_numpy()
    y = e.query("method == 'discrete'")["avg_reward"].to_numpy()
    row = tests.query(
        "system == 'mountain_car_3d' and method == 'other' and baseline == 'discrete'"
    )
    res = sps.wilcoxon(x, y)
    assert row["p_value"].item() == pytest.approx(res.pvalue)
    assert row["statistic"].item() == pytest.approx(res.statistic)
    assert row["prob_improvement"].item() == pytest.approx(prob_improvement(x, y))
    for _, group in tests.groupby("system"):
        np.testing.assert_allclose(group["p_holm"], holm(group["p_value"]))
        assert (group["p_holm"] >= group["p_value"]).all()


def test_compare_identical_methods_and_missing_baselines():
    episodes = _episodes().query("method != 'discrete'").copy()
    # 'other' identical to fine_grid: all-zero differences -> p = 1, P(improvement) = 1/2
    fg = episodes["method"] == "fine_grid"
    episodes.loc[episodes["method"] == "other", "avg_reward"] = episodes.loc[
        fg, "avg_reward"
    ].values
    tests = compare(sort_episodes(episodes))
    assert set(tests["baseline"]) == {"fine_grid"} and set(tests["method"]) == {"other"}
    assert (tests["p_value"] == 1.0).all() and (tests["p_holm"] == 1.0).all()
    assert (tests["prob_improvement"] == 0.5).all() and (tests["statistic"] == 0).all()
    assert compare(sort_episodes(_episodes().query("method == 'other'"))).empty


def test_duplicate_episodes_are_refused():
    episodes = _episodes()
    with pytest.raises(ValueError, match="more than once"):
        sort_episodes(pd.concat([episodes, episodes.iloc[:1]]))


# ------------------------------------------------------------------ CLI
def test_cli_stats_deterministic_bytes(tmp_path):
    # a valid config (every command validates it): two systems, three methods
    quick = yaml.safe_load((Path(__file__).parents[1] / "workflow/config/quick.yaml").read_text())
    conf = {"run": "t", "seed": 3, "methods": {"discrete": {}, "fine_grid": {}, "cem": {}}}
    conf["systems"] = {s: quick["systems"][s] for s in ("pendulum", "mountain_car_3d")}
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(conf, sort_keys=False))
    episodes = _episodes().replace({"method": {"other": "cem"}})
    tables = []
    for (system, method), group in episodes.groupby(["system", "method"]):
        path = tmp_path / f"{system}_{method}.csv"
        group.to_csv(path, index=False)
        tables.append(str(path))
    outputs = {}
    for run, order in (("a", tables), ("b", tables[::-1])):
        out = [tmp_path / f"{run}_{name}.csv" for name in ("episodes", "summary", "tests")]
        args = ["stats", "--config", str(config), "--tables", *order, "--resamples", "999"]
        args += [
            "--out-episodes",
            str(out[0]),
            "--out-summary",
            str(out[1]),
            "--out-tests",
            str(out[2]),
        ]
        assert cli.main(args) == 0
        outputs[run] = [p.read_bytes() for p in out]
    assert outputs["a"] == outputs["b"]  # the order of the tables does not matter
    summary = pd.read_csv(tmp_path / "a_summary.csv")
    assert list(summary.columns) == SUMMARY_COLUMNS and len(summary) == 6
    assert summary["system"].tolist()[:3] == ["pendulum"] * 3  # config order, not alphabetical
    tests = pd.read_csv(tmp_path / "a_tests.csv")
    assert list(tests.columns) == TEST_COLUMNS and len(tests) == 8
    eps = pd.read_csv(tmp_path / "a_episodes.csv")
    assert list(eps.columns) == TABLE_COLUMNS and len(eps) == len(episodes)

    bad = tmp_path / "bad.csv"
    episodes.drop(columns="chattering").to_csv(bad, index=False)
    args = ["stats", "--config", str(config), "--tables", str(bad)]
    args += ["--out-episodes", str(tmp_path / "e.csv"), "--out-summary", str(tmp_path / "s.csv")]
    assert cli.main([*args, "--out-tests", str(tmp_path / "x.csv")]) == 2
