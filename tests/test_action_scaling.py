"""The action-dimension study: actions.yaml, the action_scaling block's checks, per-system method
parameters in the evaluate jobs' keys, and the report's section on synthetic tables (the study
itself is far too long for the test suite)."""

from __future__ import annotations

import copy
import functools
import types

import numpy as np
import pytest
from conftest import ROOT
from test_report import CLAIM_SETTINGS, _tables

from pdtorch import config as cfg
from pdtorch.config import action_studies, method_budget
from pdtorch.errors import ConfigError
from pdtorch.report import action_scaling, render

ACTIONS = ROOT / "workflow" / "config" / "actions.yaml"
DEFAULT = ROOT / "workflow" / "config" / "default.yaml"
LEVELS = ["magman_1", "magman_2", "magman_3", "magman_4"]


def test_actions_config_runs_every_method_on_one_to_four_coils():
    config = cfg.load(ACTIONS)
    default = cfg.load(DEFAULT)
    assert config["run"] == "actions"
    assert action_studies(config) == {"magman": LEVELS}
    for m, e in enumerate(LEVELS, start=1):
        sc = config["systems"][e]
        assert cfg.model_name(config, e) == "magman" and cfg.build_system(config, e).action_dim == m
        assert sc["evaluation"]["initial_states"] >= 50
        assert sc["evaluation"] == config["systems"]["magman_1"]["evaluation"]
        assert cfg.representation_methods(config, e, "multilinear") == list(config["methods"])
    # every method, with the default run's parameters
    assert config["methods"] == default["methods"]
    # 31^4 fine-grid points are over the cap: magman_4 sets a grid under it, and magman_3 a
    # smaller one than 31^3 (the run's time); odd counts keep the coarse currents on them
    fine = cfg.build_method(config, "fine_grid", "magman_4")
    assert fine.points**4 <= config["max_candidates"] < 31**4
    assert cfg.build_method(config, "fine_grid", "magman_3").points == 21
    assert cfg.build_method(config, "fine_grid", "magman_2").points == 31
    for e in ("magman_3", "magman_4"):
        assert cfg.build_method(config, "fine_grid", e).points % 2 == 1


def test_per_system_parameters_change_only_that_systems_evaluate_key():
    config = cfg.load(ACTIONS)
    keys = {e: method_budget.method_entry(config, e, "fine_grid") for e in LEVELS}
    assert keys["magman_1"] == keys["magman_2"] == config["methods"]["fine_grid"]
    assert keys["magman_3"] == {**config["methods"]["fine_grid"], "points": 21}
    assert keys["magman_4"] == {**config["methods"]["fine_grid"], "points": 15}
    # a system without method_params: the entry is the methods block's, as before
    default = cfg.load(DEFAULT)
    for system in default["systems"]:
        for method in default["methods"]:
            entry = method_budget.method_entry(default, system, method)
            assert entry is default["methods"][method]
    # a null entry stays null (its evaluate jobs' key as before method_params existed)
    nulls = cfg.validate({**_config(), "methods": {"discrete": None, "fine_grid": None}})
    assert method_budget.method_entry(nulls, "magman_1", "discrete") is None
    assert method_budget.method_entry(nulls, "magman_4", "fine_grid") == {"points": 17}


def _config(**change) -> dict:
    systems = {
        e: {
            "model": "magman",
            "params": {"n_coils": m},
            "grid": [{"count": 9}, {"count": 9}],
            "evaluation": {"horizon": 10, "initial_states": 4},
        }
        for m, e in enumerate(LEVELS, start=1)
    }
    systems["magman_4"]["method_params"] = {"fine_grid": {"points": 17}}
    config = {
        "run": "t",
        "systems": systems,
        "methods": {"discrete": {}, "fine_grid": {}, "chebyshev": {}, "chebyshev_separable": {}},
        "action_scaling": {"magman": list(LEVELS)},
    }
    for key, value in change.items():
        config[key] = value
    return config


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda c: c["action_scaling"].update(magman=["magman_1", "nope"]), "nope not under"),
        (lambda c: c["systems"]["magman_2"].pop("evaluation"), "magman_2 has no evaluation"),
        (
            lambda c: c["systems"]["magman_2"].update(model="gym_mountain_car", params={}),
            "must run one model",
        ),
        (
            lambda c: c["systems"]["magman_3"]["evaluation"].update(initial_states=5),
            "must share evaluation.initial_states",
        ),
        (
            lambda c: c["systems"]["magman_3"]["params"].update(x_max=0.2),
            "initial-state boxes differ",
        ),
        (
            lambda c: c["action_scaling"].update(magman=["magman_2", "magman_1"]),
            "strictly increasing action dimension, got magman_2: 2, magman_1: 1",
        ),
        (
            lambda c: c["systems"]["magman_1"].update(method_params={"cem": {}}),
            r"systems.magman_1.method_params.cem: cem is not in the methods block",
        ),
        (
            lambda c: c["systems"]["magman_1"].update(
                method_params={"fine_grid": {"method": "discrete"}}
            ),
            "a system may set a method's parameters, not which method runs",
        ),
        (
            lambda c: c["systems"]["magman_1"].update(method_params={"fine_grid": {"points": 1}}),
            r"systems.magman_1.method_params.fine_grid: points must be at least 2, got 1",
        ),
        (
            lambda c: c["systems"]["magman_4"].pop("method_params"),
            r"methods.fine_grid \(defaults\) needs 194,481 candidates per decision on magman_4",
        ),
    ],
)
def test_study_and_method_params_errors_name_the_key(mutate, message):
    config = _config()
    cfg.validate(config)  # the unmutated config is valid
    mutate(config)
    with pytest.raises(ConfigError, match=message):
        cfg.validate(config)


# ------------------------------------------------------------------ the section, synthetic
# per level: (avg-reward shift from discrete, ss error, chattering, evals per decision); the
# tensor chebyshev's reward is fine_grid's (tiny paired noise), the separable one's is lower
def _spec(m: int, chebyshev_evals: float) -> dict:
    return {
        "discrete": (0.0, 0.5, 0.4, 3.0**m),
        "fine_grid": (0.5, 0.2, 0.3, 31.0**m if m < 4 else 17.0**4),
        "chebyshev": (0.5, 0.1, 0.05, chebyshev_evals if m == 4 else 9.0**m + 1),
        "chebyshev_separable": (0.1, 0.3, 0.05, 18.0 * m + 3.0**m + 1),
        "other": None,
    }


@functools.cache
def _synthetic(chebyshev_evals: float):
    spec = {e: _spec(m, chebyshev_evals) for m, e in enumerate(LEVELS, start=1)}
    summary, tests, episodes = _tables(spec)
    inputs = types.SimpleNamespace(
        config=cfg.validate(_config()),
        summary=summary,
        tests=tests,
        episodes=episodes,
        regret=None,  # no reference in this run: the section shows no regret
    )
    return inputs


def _section(chebyshev_evals: float):
    inputs = copy.copy(_synthetic(chebyshev_evals))
    embedded = []

    def embed(fig, name, caption):
        embedded.append(name)
        return types.SimpleNamespace(data="", caption=caption)

    (s,) = action_scaling.section(inputs, embed, **CLAIM_SETTINGS)
    assert embedded == ["action_scaling_cost_magman", "action_scaling_results_magman"]
    return inputs, s


def test_section_tables_growth_and_the_answer_at_m4():
    inputs, s = _section(9.0**4 + 1)
    assert [lv["m"] for lv in s["levels"]] == [1, 2, 3, 4] and s["top"]["m"] == 4
    # the rows hold the episodes' means, and CIs that bracket them
    for r in s["rows"]:
        eps = inputs.episodes[
            (inputs.episodes["system"] == r["level"]) & (inputs.episodes["method"] == r["method"])
        ]
        assert r["ss_error"] == pytest.approx(float(eps["ss_error"].mean()))
        assert r["chattering_ci_low"] <= r["chattering"] <= r["chattering_ci_high"]
        assert r["avg_reward"] == pytest.approx(float(eps["avg_reward"].mean()))
    # growth per added dimension: exactly 3 for discrete's 3^m; the power-law exponent of m
    # (linear in m plus a constant) for the separable one lies between 1 and 3^m's
    evals = s["growth"]["evals"]
    assert evals["discrete"]["ratio"] == pytest.approx(3.0)
    m = np.arange(1, 5)
    assert evals["chebyshev"]["ratio"] == pytest.approx(
        np.exp(np.polyfit(m, np.log(9.0**m + 1), 1)[0])
    )
    assert 8.5 < evals["chebyshev"]["ratio"] < 9.0
    assert 1.0 < evals["chebyshev_separable"]["ratio"] < evals["discrete"]["ratio"]
    assert evals["discrete"]["exponent"] == pytest.approx(
        np.polyfit(np.log([1, 2, 3, 4]), np.log([3, 9, 27, 81]), 1)[0]
    )
    # at m = 4: chebyshev is equivalent to fine_grid and within 1/10 of its evaluations;
    # the separable one is cheap but 0.4 below it
    a = s["answer"]
    assert a["reference"]["points"] == 17 and a["reference"]["evals"] == 17.0**4
    assert a["reference"]["key"] == "systems.magman_4.method_params.fine_grid"
    variants = {v["method"]: v for v in a["variants"]}
    assert set(variants) == {"chebyshev", "chebyshev_separable"}
    assert variants["chebyshev"]["equivalent"] and variants["chebyshev"]["reaches"]
    assert not variants["chebyshev_separable"]["equivalent"]
    assert a["reached"] == ["chebyshev"]
    verdicts = {r["level"]: r["verdicts"] for r in s["claims"]}
    assert set(verdicts) == set(LEVELS) and verdicts["magman_4"][4] == "reproduced"
    assert s["overridden"] == [
        {"level": "magman_4", "method": "fine_grid", "params": {"points": 17}}
    ]
    html = (
        render.environment()
        .get_template("action_scaling.html")
        .render(action_studies=[s], alpha=0.05, fewer=10.0, confidence=0.95)
    )
    assert 'data-answer="yes"' in html and "chebyshev reaches" in html
    # no reference here: each level's regret is against its best method, one row per method
    for r in s["regret"]:
        assert r["yardstick"].startswith("best method (")
        if r["yardstick"] == f"best method ({r['method']})":
            assert r["regret"] == 0.0  # the yardstick's own regret
    assert len(s["regret"]) == len(s["rows"])
    assert html.count('<tr data-level="magman_') == 2 * len(s["rows"]) + len(LEVELS)


def test_the_answer_is_no_when_chebyshev_needs_more_than_a_tenth():
    _, s = _section(0.2 * 17.0**4)  # equivalent, but a fifth of the fine grid's evaluations
    variants = {v["method"]: v for v in s["answer"]["variants"]}
    assert variants["chebyshev"]["equivalent"] and not variants["chebyshev"]["reaches"]
    assert s["answer"]["reached"] == []
    html = (
        render.environment()
        .get_template("action_scaling.html")
        .render(action_studies=[s], alpha=0.05, fewer=10.0, confidence=0.95)
    )
    assert 'data-answer="no"' in html


def test_no_study_no_section():
    inputs = copy.copy(_synthetic(9.0**4 + 1))
    inputs.config = {**inputs.config, "action_scaling": None}
    assert action_scaling.section(inputs, lambda *a: None, **CLAIM_SETTINGS) is None
