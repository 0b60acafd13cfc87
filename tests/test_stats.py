"""Statistics: IQM, bootstrap CIs, Holm, Wilcoxon, probability of improvement, `pdtorch stats`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import write_code_sidecars
from scipy import stats as sps

from pdtorch import cli
from pdtorch.evaluation import TABLE_COLUMNS
from pdtorch.stats import (
    OUTCOMES,
    SUMMARY_COLUMNS,
    TEST_COLUMNS,
    bootstrap_ci,
    compare,
    comparisons,
    find_test,
    hodges_lehmann,
    holm,
    iqm,
    prob_improvement,
    signed_rank_p,
    sort_episodes,
    summarize,
    tost_paired,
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


def _brute_force_p(d: np.ndarray, alternative: str) -> float:
    """Exact signed-rank p by enumerating all 2^n sign flips (zeros dropped, midranks)."""
    d = d[d != 0]
    r = sps.rankdata(np.abs(d))
    w = r[d > 0].sum()
    signs = ((np.arange(2**d.size)[:, None] >> np.arange(d.size)) & 1).astype(bool)
    null = (signs * r).sum(axis=1)
    le, ge = np.mean(null <= w + 1e-9), np.mean(null >= w - 1e-9)
    return {"greater": ge, "less": le, "two-sided": min(1.0, 2 * min(le, ge))}[alternative]


@pytest.mark.parametrize("alternative", ["two-sided", "greater", "less"])
def test_signed_rank_p_equals_scipy_exact_without_ties(alternative):
    rng = np.random.default_rng(3)
    for n in (1, 5, 13, 30, 50):
        d = rng.normal(0.3, 1, n)
        res = sps.wilcoxon(d, method="exact", alternative=alternative)
        stat, p = signed_rank_p(d, alternative)
        assert stat == float(res.statistic)
        assert p == pytest.approx(float(res.pvalue), rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("alternative", ["two-sided", "greater", "less"])
def test_signed_rank_p_with_ties_and_zeros_equals_enumeration(alternative):
    rng = np.random.default_rng(4)
    for n in (4, 9, 12):
        for _ in range(5):
            d = rng.integers(-3, 4, n).astype(float)  # many ties and zeros
            if not d.any():
                continue
            assert signed_rank_p(d, alternative)[1] == pytest.approx(
                _brute_force_p(d, alternative), rel=1e-12
            )


def test_signed_rank_p_below_the_normal_approximations_floor():
    # every difference positive: exactly one of the 2^n sign patterns is as extreme per side
    for n in (20, 100, 300):
        d = np.linspace(0.1, 1.0, n)
        stat, p = signed_rank_p(d)
        assert stat == 0.0 and p == 2.0 ** (1 - n)
        assert signed_rank_p(d, "greater")[1] == 2.0**-n and signed_rank_p(d, "less")[1] == 1.0
    # where the normal approximation is good (large n, moderate p), it agrees
    rng = np.random.default_rng(5)
    d = rng.normal(0.15, 1.0, 400)
    approx = sps.wilcoxon(d, method="approx", correction=False).pvalue
    assert 1e-3 < approx < 0.5
    assert signed_rank_p(d)[1] == pytest.approx(approx, rel=0.05)


def test_wilcoxon_paired_degenerate_cases():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert wilcoxon_paired(x, x.copy()) == (0.0, 1.0)
    y = x + np.array([0, 0, 1, 2, -0.5, 3.0])  # some zero differences, dropped as scipy does
    res = sps.wilcoxon(x, y, method="exact")
    assert wilcoxon_paired(x, y) == (float(res.statistic), pytest.approx(float(res.pvalue)))
    with pytest.raises(ValueError, match="equal length"):
        wilcoxon_paired(x, x[:3])
    with pytest.raises(ValueError, match="alternative"):
        signed_rank_p(x, "bigger")


def test_hodges_lehmann_by_hand_and_brute_force():
    # Walsh averages of (1, 2, 9): 1, 1.5, 5, 2, 5.5, 9 -> median of 6 values = (2 + 5) / 2
    assert hodges_lehmann([1.0, 2.0, 9.0]) == 3.5
    assert hodges_lehmann([4.0]) == 4.0
    rng = np.random.default_rng(6)
    d = rng.standard_normal(25)
    walsh = [(d[i] + d[j]) / 2 for i in range(25) for j in range(i, 25)]
    assert hodges_lehmann(d) == pytest.approx(np.median(walsh))
    assert hodges_lehmann(-d) == pytest.approx(-hodges_lehmann(d))  # antisymmetric
    assert hodges_lehmann(d + 2.5) == pytest.approx(hodges_lehmann(d) + 2.5)  # equivariant
    with pytest.raises(ValueError):
        hodges_lehmann([])


def test_tost_is_two_one_sided_shifted_tests():
    rng = np.random.default_rng(7)
    d = rng.normal(0.0, 0.1, 40)
    p_low, p_high, p = tost_paired(d, 0.2)
    assert p_low == signed_rank_p(d + 0.2, "greater")[1]
    assert p_high == signed_rank_p(d - 0.2, "less")[1]
    assert p == max(p_low, p_high) and p < 1e-6  # well inside the margin: equivalent
    assert tost_paired(d, 0.001)[2] > 0.05  # margin far below the noise: not shown
    assert tost_paired(d + 0.5, 0.2)[2] > 0.5  # shifted outside the margin: not equivalent
    assert tost_paired(d - 0.5, 0.2)[2] > 0.5
    with pytest.raises(ValueError, match="margin"):
        tost_paired(d, 0.0)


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
                rows.append(
                    [
                        system,
                        method,
                        "multilinear",
                        i,
                        v[i],
                        10 * v[i],
                        0.1,
                        0.2,
                        i % 2 == 0,
                        3,
                        0.5,
                    ]
                )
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


@pytest.mark.parametrize("confidence", [0.5, 0.95])
def test_summary_ci_columns_are_exactly_their_bootstrap(confidence):
    """Each CI column is bootstrap_ci of its own statistic at the asked confidence (not swapped)."""
    episodes = sort_episodes(_episodes(n=20), None, ["discrete", "fine_grid", "other"])
    # a skewed sample, so that the mean's and the IQM's intervals differ
    episodes["avg_reward"] = np.exp(episodes["avg_reward"] + 5) * (1 + episodes["initial_state"])
    summary = summarize(episodes, seed=11, confidence=confidence, n_resamples=999)
    for _, row in summary.iterrows():
        x = episodes.query(f"system == '{row.system}' and method == '{row.method}'")
        x = x["avg_reward"].to_numpy()
        mean_ci = bootstrap_ci(x, np.mean, 11, confidence=confidence, n_resamples=999)
        iqm_ci = bootstrap_ci(x, iqm, 11, confidence=confidence, n_resamples=999)
        assert (row["mean_ci_low"], row["mean_ci_high"]) == mean_ci
        assert (row["iqm_ci_low"], row["iqm_ci_high"]) == iqm_ci
        assert mean_ci != iqm_ci
    if confidence == 0.5:  # a lower level gives narrower intervals than the default
        wide = summarize(episodes, seed=11, n_resamples=999)
        narrow = summary["mean_ci_high"] - summary["mean_ci_low"]
        assert (narrow < wide["mean_ci_high"] - wide["mean_ci_low"]).all()
        assert (
            summary["iqm_ci_high"] - summary["iqm_ci_low"]
            < wide["iqm_ci_high"] - wide["iqm_ci_low"]
        ).all()


def test_comparisons_count_each_pair_once():
    methods = ["discrete", "fine_grid", "a", "b", "c", "d", "e", "f"]
    pairs = comparisons(methods)
    assert len(pairs) == 7 + 6  # fine_grid vs discrete once, not also discrete vs fine_grid
    assert ("fine_grid", "discrete") in pairs and ("discrete", "fine_grid") not in pairs
    assert len({frozenset(p) for p in pairs}) == len(pairs)
    assert comparisons(["fine_grid", "a"]) == [("a", "fine_grid")]
    assert comparisons(["a", "b"]) == []


def test_compare_pairs_by_initial_state_and_holm_per_system_and_outcome():
    episodes = _episodes()
    shuffled = episodes.sample(frac=1.0, random_state=4).reset_index(drop=True)
    tests = compare(
        sort_episodes(shuffled, None, ["discrete", "fine_grid", "other"]), seed=2, n_resamples=999
    )
    assert list(tests.columns) == TEST_COLUMNS
    # per system and outcome: fine_grid and other vs discrete, other vs fine_grid
    assert len(tests) == 2 * len(OUTCOMES) * 3
    assert set(tests["outcome"]) == set(OUTCOMES)
    assert not (tests["method"] == tests["baseline"]).any()
    avg = tests[tests["outcome"] == "avg_reward"]
    pair = avg.query("system == 'pendulum' and method == 'fine_grid' and baseline == 'discrete'")
    assert pair["prob_improvement"].item() == 1.0  # +1 for every paired initial state
    assert pair["n"].item() == 14
    assert pair["mean_diff"].item() == pytest.approx(1.0) and pair["hl_shift"].item() == 1.0
    assert avg.query("method == 'discrete' and baseline == 'fine_grid'").empty
    back = find_test(tests, "pendulum", "discrete", "fine_grid")
    assert back["mirrored"] and back["prob_improvement"] == 0.0 and back["hl_shift"] == -1.0
    assert back["p_holm"] == pair["p_holm"].item()
    e = episodes.query("system == 'mountain_car_3d'")
    x = e.query("method == 'other'")["avg_reward"].to_numpy()
    y = e.query("method == 'discrete'")["avg_reward"].to_numpy()
    row = find_test(tests, "mountain_car_3d", "other", "discrete")
    res = sps.wilcoxon(x, y, method="exact")  # n = 14, no ties: scipy's exact test
    assert row["p_value"] == pytest.approx(res.pvalue, rel=1e-12)
    assert row["statistic"] == pytest.approx(res.statistic)
    assert row["prob_improvement"] == pytest.approx(prob_improvement(x, y))
    assert row["mean_diff"] == pytest.approx(np.mean(x - y))
    assert (row["mean_diff_ci_low"], row["mean_diff_ci_high"]) == bootstrap_ci(
        x - y, np.mean, 2, n_resamples=999
    )
    assert row["hl_shift"] == pytest.approx(hodges_lehmann(x - y))
    assert row["mean_diff_ci_low"] < row["mean_diff"] < row["mean_diff_ci_high"]
    for _, group in tests.groupby(["system", "outcome"]):
        assert len(group) == 3
        np.testing.assert_allclose(group["p_holm"], holm(group["p_value"]))
        assert (group["p_holm"] >= group["p_value"]).all()


def test_compare_identical_methods_and_missing_baselines():
    episodes = _episodes().query("method != 'discrete'").copy()
    # 'other' identical to fine_grid: all-zero differences -> p = 1, P(improvement) = 1/2
    fg = episodes["method"] == "fine_grid"
    episodes.loc[episodes["method"] == "other", "avg_reward"] = episodes.loc[
        fg, "avg_reward"
    ].values
    tests = compare(sort_episodes(episodes), n_resamples=999)
    tests = tests[tests["outcome"] == "avg_reward"]
    assert set(tests["baseline"]) == {"fine_grid"} and set(tests["method"]) == {"other"}
    assert (tests["p_value"] == 1.0).all() and (tests["p_holm"] == 1.0).all()
    assert (tests["prob_improvement"] == 0.5).all() and (tests["statistic"] == 0).all()
    assert (tests["mean_diff"] == 0).all() and (tests["hl_shift"] == 0).all()
    assert (tests["mean_diff_ci_low"] == 0).all() and (tests["mean_diff_ci_high"] == 0).all()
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
    for system in conf["systems"].values():  # multilinear only, with every method
        system.pop("representations", None)
        system["evaluation"]["initial_states"] = 14  # _episodes()'s: the tables are the plan
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(conf, sort_keys=False))
    episodes = _episodes().replace({"method": {"other": "cem"}})
    tables = []
    for (system, method), group in episodes.groupby(["system", "method"]):
        path = tmp_path / f"{system}_{method}.csv"
        group.to_csv(path, index=False)
        tables.append(str(path))
    write_code_sidecars(config, tables)
    outputs = {}
    for run, order in (("a", tables), ("b", tables[::-1]), ("c", tables)):
        out = [tmp_path / f"{run}_{name}.csv" for name in ("episodes", "summary", "tests")]
        args = ["stats", "--config", str(config), "--tables", *order, "--resamples", "999"]
        if run == "c":
            args += ["--confidence", "0.8"]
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
    assert list(tests.columns) == TEST_COLUMNS and len(tests) == 2 * len(OUTCOMES) * 3
    # --confidence reaches every interval; the default is the config's (absent: 0.95)
    x = episodes.query("system == 'pendulum' and method == 'cem'")["avg_reward"].to_numpy()
    for run, level in (("a", 0.95), ("c", 0.8)):
        s = pd.read_csv(tmp_path / f"{run}_summary.csv").query(
            "system == 'pendulum' and method == 'cem'"
        )
        for stat, col in ((np.mean, "mean"), (iqm, "iqm")):
            ci = bootstrap_ci(x, stat, 3, confidence=level, n_resamples=999)
            np.testing.assert_allclose(
                [s[f"{col}_ci_low"].item(), s[f"{col}_ci_high"].item()], ci, rtol=1e-15
            )
    narrow = pd.read_csv(tmp_path / "c_tests.csv")
    assert (narrow["mean_diff_ci_high"] - narrow["mean_diff_ci_low"]).sum() < (
        tests["mean_diff_ci_high"] - tests["mean_diff_ci_low"]
    ).sum()
    eps = pd.read_csv(tmp_path / "a_episodes.csv")
    assert list(eps.columns) == TABLE_COLUMNS and len(eps) == len(episodes)

    bad = tmp_path / "bad.csv"
    episodes.drop(columns="chattering").to_csv(bad, index=False)
    args = ["stats", "--config", str(config), "--tables", str(bad)]
    args += ["--out-episodes", str(tmp_path / "e.csv"), "--out-summary", str(tmp_path / "s.csv")]
    assert cli.main([*args, "--out-tests", str(tmp_path / "x.csv")]) == 2


def test_cli_stats_reads_the_config_stats_block_seed_and_method_order(tmp_path):
    """Without --resamples/--confidence the config's stats block decides; the config seed
    seeds every bootstrap (summary and tests); methods come in the config's order; a config
    without a seed uses seed 0."""
    episodes = _episodes().replace({"method": {"other": "cem"}})  # a registered method
    tables = []
    for (system, method), group in episodes.groupby(["system", "method"]):
        path = tmp_path / f"{system}_{method}.csv"
        group.to_csv(path, index=False)
        tables.append(str(path))
    methods = {"cem": {}, "fine_grid": {}, "discrete": {}}  # not alphabetical
    x = episodes.query("system == 'pendulum' and method == 'cem'")["avg_reward"].to_numpy()
    y = episodes.query("system == 'pendulum' and method == 'discrete'")["avg_reward"].to_numpy()
    for name, seed in (("seeded", 5), ("unseeded", None)):
        quick = yaml.safe_load(
            (Path(__file__).parents[1] / "workflow/config/quick.yaml").read_text()
        )
        systems_block = {s: quick["systems"][s] for s in ("pendulum", "mountain_car_3d")}
        for system in systems_block.values():  # multilinear only, with every method
            system.pop("representations", None)
            system["evaluation"]["initial_states"] = 14  # _episodes()'s
        conf = {"run": "t", "methods": methods, "stats": {"resamples": 999, "confidence": 0.8},
                "systems": systems_block}  # fmt: skip
        if seed is not None:
            conf["seed"] = seed
        config = tmp_path / f"{name}.yaml"
        config.write_text(yaml.safe_dump(conf, sort_keys=False))
        write_code_sidecars(config, tables)
        out = [tmp_path / f"{name}_{n}.csv" for n in ("episodes", "summary", "tests")]
        args = ["stats", "--config", str(config), "--tables", *tables]
        args += ["--out-episodes", str(out[0]), "--out-summary", str(out[1])]
        assert cli.main([*args, "--out-tests", str(out[2])]) == 0
        summary, tests = pd.read_csv(out[1]), pd.read_csv(out[2])
        assert summary["method"].tolist()[:3] == ["cem", "fine_grid", "discrete"]
        row = summary.query("system == 'pendulum' and method == 'cem'")
        expected = bootstrap_ci(x, np.mean, seed or 0, confidence=0.8, n_resamples=999)
        np.testing.assert_allclose(
            [row["mean_ci_low"].item(), row["mean_ci_high"].item()], expected, rtol=1e-15
        )
        t = find_test(tests, "pendulum", "cem", "discrete")
        expected = bootstrap_ci(x - y, np.mean, seed or 0, confidence=0.8, n_resamples=999)
        np.testing.assert_allclose(
            [t["mean_diff_ci_low"], t["mean_diff_ci_high"]], expected, rtol=1e-15
        )


def test_find_test_reads_both_directions_and_only_its_outcome():
    tests = pd.DataFrame(
        [
            # a decoy first: same system, another outcome, the same pair
            [
                "s",
                "ss_error",
                "fine_grid",
                "discrete",
                "multilinear",
                "multilinear",
                5,
                1.0,
                0.5,
                0.6,
                9.0,
                8.0,
                10.0,
                7.0,
                0.9,
            ],
            [
                "s",
                "avg_reward",
                "other",
                "fine_grid",
                "multilinear",
                "multilinear",
                5,
                2.0,
                0.1,
                0.2,
                5.0,
                4.0,
                6.0,
                3.0,
                0.8,
            ],
            [
                "s",
                "avg_reward",
                "fine_grid",
                "discrete",
                "multilinear",
                "multilinear",
                5,
                3.0,
                0.02,
                0.04,
                1.0,
                0.5,
                1.5,
                0.7,
                0.6,
            ],
            [
                "t",
                "avg_reward",
                "fine_grid",
                "discrete",
                "multilinear",
                "multilinear",
                5,
                4.0,
                0.3,
                0.3,
                2.0,
                1.0,
                3.0,
                2.5,
                0.4,
            ],
        ],
        columns=TEST_COLUMNS[: TEST_COLUMNS.index("floor")],  # find_test needs no floor
    )
    direct = find_test(tests, "s", "fine_grid", "discrete")
    assert direct["mirrored"] is False and direct["outcome"] == "avg_reward"
    assert (direct["p_holm"], direct["mean_diff"], direct["hl_shift"]) == (0.04, 1.0, 0.7)
    back = find_test(tests, "s", "discrete", "fine_grid")
    assert back["mirrored"] is True and back["outcome"] == "avg_reward"
    assert (back["method"], back["baseline"]) == ("discrete", "fine_grid")
    assert (back["mean_diff"], back["mean_diff_ci_low"], back["mean_diff_ci_high"]) == (
        -1.0,
        -1.5,
        -0.5,
    )
    assert back["hl_shift"] == -0.7 and back["prob_improvement"] == pytest.approx(0.4)
    assert (back["p_value"], back["p_holm"], back["statistic"]) == (0.02, 0.04, 3.0)
    ss = find_test(tests, "s", "discrete", "fine_grid", "ss_error")
    assert ss["mean_diff"] == -9.0 and ss["p_holm"] == 0.6
    assert find_test(tests, "s", "other", "discrete") is None
    assert find_test(tests, "t", "other", "fine_grid") is None


def test_tost_and_load_tables_refuse_bad_input(tmp_path):
    assert tost_paired([0.0], 1.0) == (0.5, 0.5, 0.5)  # one pair: the smallest p is 1/2
    with pytest.raises(ValueError, match="non-empty 1-D"):
        tost_paired([], 1.0)
    with pytest.raises(ValueError, match="non-empty 1-D"):
        tost_paired([[0.1, 0.2]], 1.0)
    with pytest.raises(ValueError, match="margin must be positive"):
        tost_paired([0.1], -1.0)
    from pdtorch.stats import load_tables

    with pytest.raises(ValueError, match="no episode tables"):
        load_tables([])
    bad = tmp_path / "bad.csv"
    _episodes().drop(columns="chattering").to_csv(bad, index=False)
    from pdtorch.errors import UserError

    with pytest.raises(UserError, match="are not the episode table's"):
        load_tables([str(bad)])
    good = tmp_path / "good.csv"
    _episodes().to_csv(good, index=False)
    loaded = load_tables([str(good)], method_order=["other", "discrete"])
    assert list(dict.fromkeys(loaded["method"])) == ["other", "discrete", "fine_grid"]


def test_cli_stats_refuses_tables_that_are_not_the_plan(tmp_path, caplog):
    """A glob that misses eval/<rep>/*.csv, a missing method, a truncated table or one of
    another config: one line naming what is missing, nothing written."""
    quick = yaml.safe_load((Path(__file__).parents[1] / "workflow/config/quick.yaml").read_text())
    conf = {"run": "t", "seed": 3, "methods": {"discrete": {}, "fine_grid": {}, "cem": {}}}
    conf["systems"] = {s: quick["systems"][s] for s in ("pendulum", "mountain_car_3d")}
    for system in conf["systems"].values():
        system["representations"] = {"multilinear": {}}
        system["evaluation"]["initial_states"] = 14
    conf["systems"]["pendulum"]["representations"]["pchip"] = {"methods": ["discrete"]}
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(conf, sort_keys=False))
    episodes = _episodes().replace({"method": {"other": "cem"}})
    pchip = episodes.query("system == 'pendulum' and method == 'discrete'")
    pchip = pchip.assign(vfunction="pchip")
    tables = {}
    for (system, rep, method), group in pd.concat([episodes, pchip]).groupby(
        ["system", "vfunction", "method"]
    ):
        tables[(system, rep, method)] = path = tmp_path / f"{system}_{rep}_{method}.csv"
        group.to_csv(path, index=False)
    out = ["--out-episodes", str(tmp_path / "e.csv"), "--out-summary", str(tmp_path / "s.csv")]
    out += ["--out-tests", str(tmp_path / "x.csv")]

    def stats(paths) -> str:
        caplog.clear()
        args = ["stats", "--config", str(config), "--tables", *map(str, paths), *out]
        assert cli.main(args) == 2
        assert not (tmp_path / "e.csv").exists()
        (line,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
        return line

    every = list(tables.values())
    write_code_sidecars(config, every)
    assert cli.main(["stats", "--config", str(config), "--tables", *map(str, every), *out]) == 0
    (tmp_path / "e.csv").unlink()
    # the README's old glob: the pchip table is missing
    line = stats([p for k, p in tables.items() if k[1] == "multilinear"])
    assert "1 of the config's 7 evaluations are missing: pendulum/pchip/discrete" in line
    assert "results/t/pendulum/eval/pchip/discrete.csv" in line
    assert "results/t/*/eval/*.csv results/t/*/eval/*/*.csv" in line
    # a table of a method the config does not run
    extra = episodes.query("method == 'cem'").replace({"method": {"cem": "gradient"}})
    extra.to_csv(tmp_path / "gradient.csv", index=False)
    line = stats([*every, tmp_path / "gradient.csv"])
    assert "not in the config's plan: pendulum/multilinear/gradient" in line
    # a truncated table: 10 of its 14 episodes
    key = ("mountain_car_3d", "multilinear", "cem")
    pd.read_csv(tables[key]).iloc[:10].to_csv(tables[key], index=False)
    line = stats(every)
    assert "wrong episode counts: mountain_car_3d/multilinear/cem has 10 of 14" in line
