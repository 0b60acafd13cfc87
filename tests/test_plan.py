"""The run plan (pdtorch.plan): what runs, where it lands, and that the workflow agrees."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import ROOT, snakemake

from pdtorch import config as cfg
from pdtorch import plan
from pdtorch.representations import DEFAULT

CONFIGS = sorted((ROOT / "workflow" / "config").glob("*.yaml"))


@pytest.fixture(params=CONFIGS, ids=lambda p: p.stem)
def config(request) -> dict:
    return cfg.load(request.param)


def test_evaluations_cover_every_evaluated_system_representation_and_method(config):
    got = plan.evaluations(config)
    assert len(got) == len(set(got))
    for s in plan.evaluated_systems(config):
        reps = config["systems"][s]["representations"]
        assert DEFAULT in reps
        for r in reps:
            chosen = reps[r].get("methods") if reps[r] else None
            expected = list(config["methods"]) if chosen is None else chosen
            assert [m for s2, r2, m in got if (s2, r2) == (s, r)] == expected
    assert {s for s, _, _ in got} == set(plan.evaluated_systems(config))
    assert not set(plan.evaluated_systems(config)) - set(plan.systems(config))


def test_represented_and_gains(config):
    assert DEFAULT not in {r for _, r in plan.represented(config)}
    evaluated = {(s, r) for s, r, _ in plan.evaluations(config)}
    assert set(plan.represented(config)) == {(s, r) for s, r in evaluated if r != DEFAULT}
    anchored, skipped = plan.gain_systems(config), plan.gain_skipped(config)
    assert sorted([*anchored, *skipped]) == sorted(plan.evaluated_systems(config))
    assert all(cfg.build_system(config, s).lqr_anchor() is None for s in anchored)
    assert all(reason for reason in skipped.values())
    assert set(plan.gains(config)) == {(s, r) for s, r in evaluated if s in anchored}


def every_path(config: dict, layout: plan.Layout) -> list[Path]:
    paths = [layout.config(), layout.episodes(), layout.summary(), layout.tests()]
    paths += [layout.gym_table(), layout.gym_episodes(), layout.benchmarks()]
    for s in plan.systems(config):
        paths += [layout.transitions(s), layout.vfunction(s), layout.viteration_summary(s)]
        paths += [layout.log("viterate", s), layout.benchmark("sample", s)]
    for s, r in plan.represented(config):
        paths.append(layout.vfunction(s, r))
    for s, r, m in plan.evaluations(config):
        paths += [layout.evaluation(s, r, m, "csv"), layout.evaluation(s, r, m, "npz")]
        paths.append(layout.log("evaluate", s, plan.evaluation_name(r, m)))
    paths += [layout.gain(s, r) for s, r in plan.gains(config)]
    return paths


def test_every_result_path_is_under_results_run_and_distinct(config, tmp_path):
    layout = plan.Layout.of(config, tmp_path)
    results = tmp_path / "results" / config["run"]
    paths = every_path(config, layout)
    assert all(p.is_relative_to(results) for p in paths)
    assert len(paths) == len(set(paths))
    assert layout.report() == tmp_path / "reports" / config["run"] / "report.html"
    assert layout.figures().parent == layout.report().parent
    assert plan.Layout.at(results) == layout


def test_default_keeps_the_papers_paths():
    layout = plan.Layout(Path("r"), Path("p"))
    assert layout.evaluation("s", DEFAULT, "m") == Path("r/s/eval/m.csv")
    assert layout.evaluation("s", "pchip", "m", "npz") == Path("r/s/eval/pchip/m.npz")
    assert layout.vfunction("s") == Path("r/s/vfunction.pt")
    assert layout.vfunction("s", "pchip") == Path("r/s/vfunction.pchip.pt")
    assert layout.log("evaluate", "s", "pchip/m") == Path("r/logs/evaluate/s/pchip/m.log")
    assert layout.log("stats") == Path("r/logs/stats.log")
    for rep, method in [(DEFAULT, "chebyshev"), ("pchip", "cem")]:
        assert plan.parse_evaluation(plan.evaluation_name(rep, method)) == (rep, method)


def test_priorities_name_every_rule():
    assert set(plan.PRIORITY) == set(plan.RULES)
    rules = re.findall(r"^rule (\w+):", _rule_text(), flags=re.M)
    assert sorted(set(rules) - {"all"}) == sorted(plan.RULES)


def _rule_text() -> str:
    return "\n".join(p.read_text() for p in sorted((ROOT / "workflow" / "rules").glob("*.smk")))


@pytest.mark.parametrize("name", ["quick", "resolution"])
def test_the_workflow_schedules_the_plans_jobs(name, tmp_path):
    """A dry run's jobs are the plan's: one evaluate job per evaluation, and so on."""
    path = ROOT / "workflow" / "config" / f"{name}.yaml"
    config = cfg.load(path)
    from test_workflow import job_counts

    out = snakemake(tmp_path, "-n", "--cores", "1", configfile=path).stdout
    scheduled = {
        plan.Evaluation(system, *plan.parse_evaluation(name))
        for system, name in re.findall(r"wildcards: system=(\w+), evaluation=([\w/]+)", out)
    }
    assert scheduled == set(plan.evaluations(config))
    layout = plan.Layout.of(config)
    for s, r, m in plan.evaluations(config):
        assert str(layout.evaluation(s, r, m, "csv")) in out
    gains = set(re.findall(r"wildcards: system=(\w+), vfunction=(\w+)", out))
    assert gains == set(plan.gains(config))
    expected = {
        "sample": len(plan.systems(config)),
        "viterate": len(plan.systems(config)),
        "represent": len(plan.represented(config)),
        "evaluate": len(plan.evaluations(config)),
        "gain": len(plan.gains(config)),
        "gym_eval": int(plan.has_gym(config)),
        "reference": len(plan.referenced(config)),
        "regret": int(bool(plan.referenced(config))),
        "stats": 1,
        "report": 1,
        "all": 1,
    }
    assert job_counts(out) == {k: v for k, v in expected.items() if v}


def test_profiles_tune_only_rules_and_slurm_covers_every_rule():
    import yaml

    profiles = ROOT / "workflow" / "profiles"
    slurm = yaml.safe_load((profiles / "slurm" / "config.yaml").read_text())
    assert set(slurm["set-threads"]) == set(plan.RULES)
    assert set(slurm["set-resources"]) == set(plan.RULES)
    local = yaml.safe_load((profiles / "default" / "config.yaml").read_text())
    assert set(local.get("set-threads", {})) <= set(plan.RULES)


def test_viterate_threads_two_on_a_large_grid_only():
    config = cfg.load(ROOT / "workflow" / "config" / "default.yaml")
    threads = {s: plan.viterate_threads(config, s) for s in plan.systems(config)}
    assert threads["mountain_car_3d"] == 2  # 275,625 cores
    assert threads["pendulum"] == 1  # 10,100 cores
