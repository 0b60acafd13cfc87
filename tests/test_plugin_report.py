"""The report for a system the paper never studied: its comparison leads (the user's methods
first, no claim badges), and the figures show a user's method clearly (cost versus return:
no marker hidden behind another, labelled ticks; trajectories: the user's method bold)."""

from __future__ import annotations

import sys
import types

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from conftest import ROOT

from pdtorch import derivation, systems
from pdtorch.report import comparison, plots
from pdtorch.stats import compare, summarize

sys.path.insert(0, str(ROOT / "examples" / "cartpole_swingup"))
from cartpole_swingup.local_grid import LocalGrid  # noqa: E402
from cartpole_swingup.system import CartPoleSwingUp  # noqa: E402


@pytest.fixture
def registered(monkeypatch):
    for reg, extra in (
        (systems.REGISTRY, {"cartpole_swingup": CartPoleSwingUp}),
        (derivation.REGISTRY, {"local_grid": LocalGrid}),
    ):
        monkeypatch.setattr(reg, "_data", {**reg.data, **extra})


def summary_row(system, method, evals, mean):
    return {
        "system": system, "method": method, "vfunction": "multilinear", "n": 8,
        "mean_avg_reward": mean, "mean_ci_low": mean - 0.1, "mean_ci_high": mean + 0.1,
        "evals_per_decision": evals,
    }  # fmt: skip


def test_markers_of_equal_evaluations_are_side_by_side_and_the_axis_is_labelled():
    summary = pd.DataFrame(
        [summary_row("s", m, e, -1.0 - 0.01 * i)
         for i, (m, e) in enumerate([("discrete", 3), ("golden", 6), ("chebyshev", 6),
                                     ("mine", 6), ("fine_grid", 11)])]
    )  # fmt: skip
    methods = list(summary["method"])
    fig = plots.cost_vs_return(summary, ["s"], methods, plots.palette(methods))
    ax = fig.axes[0]
    x = {c.get_label(): float(c.lines[0].get_xdata()[0]) for c in ax.containers}
    same = [x["golden"], x["chebyshev"], x["mine"]]
    assert len(set(same)) == 3 and sorted(same) == same  # dodged, in legend order
    assert np.exp(np.mean(np.log(same))) == pytest.approx(6.0)  # around their common value
    assert x["discrete"] == 3.0 and x["fine_grid"] == 11.0  # a lone marker stays put
    fig.canvas.draw()
    low, high = ax.get_xlim()
    labelled = [
        t for t in ax.get_xticklabels() if t.get_text() and low <= t.get_position()[0] <= high
    ]
    assert len(labelled) >= 4, [t.get_text() for t in labelled]
    assert {"2", "5", "10"} <= {t.get_text() for t in labelled}
    plt.close(fig)


def test_dodge_and_ticks_by_hand():
    assert plots.dodge(np.array([5.0, 7.0])).tolist() == [5.0, 7.0]
    out = plots.dodge(np.array([10.0, 10.0, 3.0]), step=0.1)
    assert out[0] == pytest.approx(10 * 10**-0.05) and out[1] == pytest.approx(10 * 10**0.05)
    fig, ax = plt.subplots()
    ax.set_xscale("log")
    ax.set_xlim(1, 1e5)
    plots.log_ticks(ax.xaxis, 1, 1e5)  # five decades: powers of ten only
    fig.canvas.draw()
    shown = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    assert "100" in shown and "100000" in shown and "2" not in shown
    plt.close(fig)


def test_a_users_method_is_drawn_bold_on_top_and_first_in_the_legend():
    s = CartPoleSwingUp()
    methods = ["discrete", "fine_grid", "chebyshev", "cem", "local_grid"]
    runs = {m: {"states": np.zeros((11, 4)), "actions": np.zeros((10, 1))} for m in methods}
    fig = plots.trajectories(
        s.name, s.state_names, s.periodic, s.action_names, s.dt, runs, plots.palette(methods),
        mine=["local_grid"],
    )  # fmt: skip
    lines = fig.axes[0].get_lines()
    width = {ln.get_label(): ln.get_linewidth() for ln in lines}
    alpha = {ln.get_label(): ln.get_alpha() for ln in lines}
    assert width["local_grid"] > max(width[m] for m in methods if m != "local_grid")
    assert alpha["local_grid"] == 1.0 and lines[-1].get_label() == "local_grid"
    assert [t.get_text() for t in fig.legends[0].get_texts()][0] == "local_grid"
    plt.close(fig)


def episodes(system, shifts):
    rows = []
    rng = np.random.default_rng(1)
    base = -2.0 - rng.random(8)
    for method, shift in shifts.items():
        for i in range(8):
            rows.append(
                {"system": system, "method": method, "vfunction": "multilinear",
                 "initial_state": i, "avg_reward": base[i] + shift + 1e-3 * i * (shift != 0),
                 "ss_error": 0.1, "chattering": 0.0, "success": True,
                 "evals_per_decision": 3, "ms_per_decision": 1.0}
            )  # fmt: skip
    return pd.DataFrame(rows)


def test_a_plugin_system_leads_with_its_comparison_the_users_methods_first(registered):
    config = {
        "systems": {"cart": {"model": "cartpole_swingup"}, "pendulum": {}},
        "methods": {"discrete": {}, "fine_grid": {}, "mine": {"method": "local_grid"}},
    }
    assert comparison.paper_systems(config, ["cart", "pendulum"]) == ["pendulum"]
    assert comparison.user_methods(config) == ["mine"]
    eps = episodes("cart", {"discrete": 0.0, "fine_grid": 0.3, "mine": 0.5})
    inputs = types.SimpleNamespace(
        config=config,
        eval_systems=["cart"],
        summary=summarize(eps, 0, n_resamples=999),
        tests=compare(eps, seed=0, n_resamples=999),
    )
    (section,) = comparison.section(inputs)
    assert section["system"] == "cart" and section["mine"] == ["mine"]
    pairs = [(r["method"], r["baseline"]) for r in section["rows"]]
    assert pairs == [("mine", "discrete"), ("mine", "fine_grid"), ("fine_grid", "discrete")]
    first = section["rows"][0]["cells"]
    assert first["avg_reward"]["word"] == "better"  # +0.5 on all 8 states, Holm p < 0.05
    assert first["chattering"]["word"] == "equal"  # 0 against 0
    assert first["ss_error"]["word"] == "equal"


def test_a_subclass_or_plugin_model_is_not_a_paper_system(registered, monkeypatch):
    import dataclasses

    from pdtorch.systems.pendulum import Pendulum

    @dataclasses.dataclass(frozen=True)
    class Mine(Pendulum):
        pass

    config = {"systems": {"p": {"model": "pendulum"}, "c": {"model": "cartpole_swingup"}}}
    assert comparison.paper_systems(config, ["p", "c"]) == ["p"]
    monkeypatch.setattr(systems.REGISTRY, "_data", {**systems.REGISTRY.data, "pendulum": Mine})
    assert comparison.paper_systems(config, ["p", "c"]) == []
