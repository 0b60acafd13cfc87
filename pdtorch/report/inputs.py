"""The report's inputs: a run's tables and artifacts, loaded and checked.

The paths come from the run's :class:`pdtorch.plan.Layout` (``summary.csv``, ``tests.csv``,
``episodes.csv``, ``<system>/vfunction.pt``, ``<system>/viteration.json``, the evaluations'
``.npz`` trajectories, the gain tables, optionally ``gym_eval.csv``, and the Snakemake
benchmark files); what was run (systems, representations, methods, gains) from
:mod:`pdtorch.plan`. Every V-function is read by the one checked loader.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from .. import config as cfg
from .. import plan
from ..evaluation import TABLE_COLUMNS
from ..regret import SUMMARY_COLUMNS as REGRET_COLUMNS
from ..represent import load_value_function
from ..representations import DEFAULT
from ..stats import SUMMARY_COLUMNS, TEST_COLUMNS
from ..tables import read_table, read_trajectories
from ..vfunction import VFunction
from . import local_optimality as lqr_report
from .provenance import load_benchmarks

Arrays = dict[str, np.ndarray]


@dataclasses.dataclass
class Inputs:
    """Everything the report is made of, loaded."""

    config: dict[str, Any]
    config_text: str
    summary: pd.DataFrame
    tests: pd.DataFrame
    episodes: pd.DataFrame
    systems: list[str]
    eval_systems: list[str]
    methods: list[str]
    vfunctions: dict[str, VFunction]
    viteration: dict[str, dict]
    trajectories: dict[str, dict[str, Arrays]]
    gym: pd.DataFrame | None
    benchmarks: pd.DataFrame
    # the code record of every class the run's evaluations used (pdtorch.identity)
    code: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    # summaries and tests on the representations other than multilinear (the rows the other
    # fields leave out: they hold multilinear, the paper's V-function, only)
    representation_summary: pd.DataFrame | None = None
    representation_tests: pd.DataFrame | None = None
    representation_episodes: pd.DataFrame | None = None
    # per system: representation -> method -> trajectory arrays (multilinear included)
    representation_trajectories: dict[str, dict[str, dict[str, Arrays]]] = dataclasses.field(
        default_factory=dict
    )
    # the gain tables (rule gain) of the evaluated systems with an LQR anchor, and the
    # evaluated systems without one -> why
    gains: pd.DataFrame | None = None
    gain_systems: list[str] = dataclasses.field(default_factory=list)
    gain_skipped: dict[str, str] = dataclasses.field(default_factory=dict)
    # the last `pdtorch verify` of these results (its stamp beside the report), if any
    verification: dict | None = None
    # the regret summary (rule regret) and, per system with a reference, its JSON summary
    regret: pd.DataFrame | None = None
    references: dict[str, dict] = dataclasses.field(default_factory=dict)


def every_representation(inputs: Inputs, name: str) -> pd.DataFrame:
    """``name``'s table (``summary``, ``tests``, ``episodes``) of every representation:
    multilinear's rows (``inputs.<name>``) and the others' (``representation_<name>``)."""
    frames = [getattr(inputs, name), getattr(inputs, f"representation_{name}")]
    return pd.concat([f for f in frames if f is not None and not f.empty], ignore_index=True)


def _trajectories(
    config: dict, layout: plan.Layout, system: str, representation: str, methods
) -> dict:
    """Method -> the arrays of its evaluation's ``.npz`` on ``representation`` of ``system``
    (each checked by :func:`pdtorch.tables.read_trajectories`, its code record included)."""
    return {
        method: read_trajectories(
            layout.evaluation(system, representation, method, ext="npz"),
            code=cfg.evaluation_code(config, system, representation, method),
        )
        for method in methods
    }


def load_inputs(config_path: str | Path, results: str | Path) -> Inputs:
    """Load the config, tables and artifacts of the run in ``results``."""
    layout = plan.Layout.at(results)
    config = cfg.load(config_path)
    # every table checked like an artifact: missing, cut off, another version's, made by
    # other code (pdtorch.tables)
    code = cfg.run_code(config, plan.evaluations(config))
    summary = read_table(layout.summary(), "summary", SUMMARY_COLUMNS, code=code)
    tests = read_table(layout.tests(), "tests", TEST_COLUMNS, code=code)
    episodes = read_table(layout.episodes(), "episodes", TABLE_COLUMNS, code=code)
    reference = summary["vfunction"] == DEFAULT
    reference_tests = (tests["vfunction"] == DEFAULT) & (tests["baseline_vfunction"] == DEFAULT)
    rep_summary, rep_tests = summary[~reference], tests[~reference_tests]
    summary, tests = summary[reference], tests[reference_tests]
    rep_episodes = episodes[episodes["vfunction"] != DEFAULT]
    episodes = episodes[episodes["vfunction"] == DEFAULT]
    systems = plan.systems(config)
    eval_systems = plan.evaluated_systems(config)
    vfunctions, viteration = {}, {}
    for system in systems:
        path = plan.critic(config, layout, system)  # the improved critic where there is one
        vfunctions[system] = load_value_function(config, system, DEFAULT, path)
        summary_path = layout.viteration_summary(system)
        viteration[system] = (
            yaml.safe_load(summary_path.read_text()) if summary_path.exists() else {}
        )
    rep_trajectories = {}
    for system in eval_systems:  # multilinear first: the paper's figures lead
        reps = [DEFAULT, *(r for r in plan.representations(config, system) if r != DEFAULT)]
        rep_trajectories[system] = {
            rep: _trajectories(config, layout, system, rep, plan.methods(config, system, rep))
            for rep in reps
        }
    gym_path = layout.gym_table()
    referenced = plan.referenced(config)
    regret = (
        read_table(layout.regret_summary(), "regret_summary", REGRET_COLUMNS)
        if referenced
        else None
    )
    references = {s: json.loads(layout.reference(s, "json").read_text()) for s in referenced}
    return Inputs(
        config=config,
        config_text=Path(config_path).read_text(),
        summary=summary,
        tests=tests,
        episodes=episodes,
        systems=systems,
        eval_systems=eval_systems,
        methods=list(config.get("methods") or {}),
        vfunctions=vfunctions,
        viteration=viteration,
        trajectories={s: per_rep[DEFAULT] for s, per_rep in rep_trajectories.items()},
        representation_summary=rep_summary,
        representation_tests=rep_tests,
        representation_episodes=rep_episodes,
        representation_trajectories=rep_trajectories,
        gains=lqr_report.load_gains(
            layout.results,
            plan.gains(config),
            code=lambda system, rep: cfg.gain_code(config, system, rep),
        ),
        gain_systems=plan.gain_systems(config),
        gain_skipped=plan.gain_skipped(config),
        gym=_gym_table(gym_path, cfg.gym_code(config)) if plan.has_gym(config) else None,
        benchmarks=load_benchmarks(layout.benchmarks()),
        verification=_verification(layout.verification()),
        regret=regret,
        references=references,
        code=code,
    )


def _verification(path: Path) -> dict | None:
    """The stamp ``pdtorch verify`` left beside the report (None: none, or unreadable)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _gym_table(path: Path, code: dict) -> pd.DataFrame:
    """The gym_eval table, checked (gymnasium is imported only for a run that has one)."""
    from ..gym.evaluate import GYM_EVAL_COLUMNS

    return read_table(path, "gym", GYM_EVAL_COLUMNS, code=code)
