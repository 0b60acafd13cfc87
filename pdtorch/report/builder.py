"""Build the self-contained HTML report of a run from its tables and artifacts.

Inputs follow the workflow layout (``results/<run>/``): ``summary.csv``, ``tests.csv``,
``episodes.csv``, ``<system>/vfunction.pt``, ``<system>/viteration.json``,
``<system>/eval/<method>.npz``, optionally ``gym_eval.csv``, and the Snakemake benchmark
files under ``benchmarks/``. The output is one HTML file: CSS inline, figures embedded
as base64 PNG, no external ``src``/``href`` - it opens offline in any browser.
"""

from __future__ import annotations

import base64
import dataclasses
import datetime as dt
import logging
import math
import time
from pathlib import Path
from typing import Any

import jinja2
import numpy as np
import pandas as pd
import torch
import yaml

from .. import config as cfg
from ..derivation.base import Objective
from ..io import ArtifactError, atomic_write_text
from ..systems.base import DTYPE
from ..vfunction import VFunction
from . import action_scaling, convergence, figures
from . import claims as claims_mod
from . import local_optimality as lqr_report
from .provenance import git_commit, load_benchmarks, package_versions, runtime_tables
from .tables import (
    TEST_TABLE_COLUMNS,
    paired_test_tables,
    representation_tables,
    results_tables,
    significance_floors,
)

log = logging.getLogger("pdtorch.report")


# The state of the paper's Fig. 2, per system with a 2-D action box (a named choice):
# near the upright unstable equilibrium, where the derived actions decide balancing.
FIG2_STATES: dict[str, tuple[str, tuple[float, ...]]] = {
    "double_pendulum": (
        "near upright: θ1 = 0.2 rad, θ̇1 = −0.5 rad/s, θ2 = −0.3 rad, θ̇2 = 0.5 rad/s",
        (0.2, -0.5, -0.3, 0.5),
    ),
}


@dataclasses.dataclass
class Figure:
    """An embedded figure: file stem, caption, base64 PNG."""

    name: str
    caption: str
    data: str
    title: str = ""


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
    trajectories: dict[str, dict[str, dict[str, np.ndarray]]]
    gym: pd.DataFrame | None
    benchmarks: pd.DataFrame
    # summaries and tests on the representations other than multilinear (the rows the other
    # fields leave out: they hold multilinear, the paper's V-function, only)
    representation_summary: pd.DataFrame | None = None
    representation_tests: pd.DataFrame | None = None
    representation_episodes: pd.DataFrame | None = None
    # per system: representation -> method -> trajectory arrays (multilinear included)
    representation_trajectories: dict[str, dict[str, dict[str, dict[str, np.ndarray]]]] = (
        dataclasses.field(default_factory=dict)
    )
    # the gain tables (rule gain) of the evaluated systems with an LQR anchor, and the
    # evaluated systems without one -> why
    gains: pd.DataFrame | None = None
    gain_systems: list[str] = dataclasses.field(default_factory=list)
    gain_skipped: dict[str, str] = dataclasses.field(default_factory=dict)


# ---------------------------------------------------------------------------- loading
def _read_csv(path: Path) -> pd.DataFrame:
    if not path.exists():
        raise ArtifactError(f"report input {path} does not exist (run `pdtorch stats` first)")
    return pd.read_csv(path)


def load_inputs(config_path: str | Path, results: str | Path) -> Inputs:
    """Load the config, tables and artifacts of the run in ``results``."""
    results = Path(results)
    config = cfg.load(config_path)
    summary = _read_csv(results / "summary.csv")
    tests = _read_csv(results / "tests.csv")
    episodes = _read_csv(results / "episodes.csv")
    reference = summary["vfunction"] == "multilinear"
    reference_tests = (tests["vfunction"] == "multilinear") & (
        tests["baseline_vfunction"] == "multilinear"
    )
    rep_summary, rep_tests = summary[~reference], tests[~reference_tests]
    summary, tests = summary[reference], tests[reference_tests]
    rep_episodes = episodes[episodes["vfunction"] != "multilinear"]
    episodes = episodes[episodes["vfunction"] == "multilinear"]
    systems = list(config["systems"])
    eval_systems = [s for s in systems if config["systems"][s].get("evaluation")]
    methods = list(config.get("methods") or {})
    vfunctions, viteration, trajectories = {}, {}, {}
    for system in systems:
        vfunctions[system] = VFunction.load(
            results / system / "vfunction.pt",
            config_hash=cfg.viteration_hash(config, system),
            system=cfg.model_name(config, system),
        )
        summary_path = results / system / "viteration.json"
        viteration[system] = (
            yaml.safe_load(summary_path.read_text()) if summary_path.exists() else {}
        )
    for system in eval_systems:
        trajectories[system] = {}
        for method in cfg.representation_methods(config, system, "multilinear"):
            path = results / system / "eval" / f"{method}.npz"
            if not path.exists():
                raise ArtifactError(f"report input {path} does not exist (run `pdtorch evaluate`)")
            with np.load(path) as data:
                trajectories[system][method] = {k: data[k] for k in data.files}
    rep_trajectories: dict[str, dict[str, dict[str, dict[str, np.ndarray]]]] = {}
    for system in eval_systems:
        rep_trajectories[system] = {"multilinear": trajectories[system]}
        for rep in config["systems"][system]["representations"]:
            if rep == "multilinear":
                continue
            rep_trajectories[system][rep] = {}
            for method in cfg.representation_methods(config, system, rep):
                path = results / system / "eval" / rep / f"{method}.npz"
                if not path.exists():
                    raise ArtifactError(
                        f"report input {path} does not exist (run `pdtorch evaluate`)"
                    )
                with np.load(path) as data:
                    rep_trajectories[system][rep][method] = {k: data[k] for k in data.files}
    from ..gain import gain_systems, skipped_systems

    anchored = gain_systems(config)
    gains = lqr_report.load_gains(
        results, [(s, r) for s in anchored for r in config["systems"][s]["representations"]]
    )
    gym_path = results / "gym_eval.csv"
    gym = pd.read_csv(gym_path) if config.get("gym_eval") and gym_path.exists() else None
    return Inputs(
        config=config,
        config_text=Path(config_path).read_text(),
        summary=summary,
        tests=tests,
        episodes=episodes,
        systems=systems,
        eval_systems=eval_systems,
        methods=methods,
        vfunctions=vfunctions,
        viteration=viteration,
        trajectories=trajectories,
        representation_summary=rep_summary,
        representation_tests=rep_tests,
        representation_episodes=rep_episodes,
        representation_trajectories=rep_trajectories,
        gains=gains,
        gain_systems=anchored,
        gain_skipped=skipped_systems(config),
        gym=gym,
        benchmarks=load_benchmarks(results / "benchmarks"),
    )


# ---------------------------------------------------------------------------- figures
def _embed(fig, name: str, caption: str, figures_dir: Path | None, title: str = "") -> Figure:
    png = figures.png_bytes(fig)
    if figures_dir is not None:
        (figures_dir / f"{name}.png").write_bytes(png)
    return Figure(name, caption, base64.b64encode(png).decode("ascii"), title)


def fig2(inputs: Inputs, colors, figures_dir: Path | None) -> Figure | None:
    """The paper's Fig. 2 for the first evaluated system with a 2-D action box."""
    candidates = [s for s in inputs.eval_systems if inputs.vfunctions[s].system.action_dim == 2]
    if not candidates:
        return None
    system = next((s for s in candidates if s in FIG2_STATES), candidates[0])
    vf = inputs.vfunctions[system]
    if system in FIG2_STATES:
        description, values = FIG2_STATES[system]
        state = torch.tensor(values, dtype=DTYPE)
    else:
        description, state = "the canonical start", vf.system.canonical_start().to(DTYPE)
    objective = Objective(vf)
    chosen = {}
    for method in cfg.representation_methods(inputs.config, system, "multilinear"):
        m = cfg.build_method(inputs.config, method, system)
        with torch.enable_grad():
            chosen[method] = m.derive(objective, state.unsqueeze(0)).actions[0].detach().numpy()
    fig = figures.objective_landscape(
        objective, state, chosen, colors, title=f"{system}, x = {description.split(':')[0]}"
    )
    caption = (
        f"The paper's Fig. 2 re-made: G(x, u) = r(x, u) + γ V̂(f(x, u)) over the action box of "
        f"{system} for one state x ({description}), evaluated on a dense 161 × 161 grid of the "
        f"objective; each marker is the action the method chooses at x, the white cross the "
        f"grid's maximum."
    )
    return _embed(fig, "fig2_objective", caption, figures_dir, "Fig. 2: G over the action box")


def _trajectory_figure(
    inputs: Inputs, system: str, rep: str, arrays_by_method, colors, figures_dir: Path | None
) -> Figure | None:
    """States and actions from the canonical start on one representation (multilinear keeps
    the paper's figure name and title)."""
    runs = {}
    for method, arrays in arrays_by_method.items():
        rows = np.flatnonzero(arrays["initial_state"] == 0)
        if rows.size:
            runs[method] = {
                "states": arrays["states"][rows[0]],
                "actions": arrays["actions"][rows[0]],
            }
    if not runs:
        return None
    s = inputs.vfunctions[system].system
    start = ", ".join(
        f"{figures._label(n)} = {v:.3g}"
        for n, v in zip(s.state_names, s.canonical_start().tolist(), strict=True)
    )
    fig = figures.trajectories(
        system, s.state_names, s.periodic, s.action_names, s.dt, runs, colors
    )
    reference = rep == "multilinear"
    on = "" if reference else f" on the {rep} V̂"
    return _embed(
        fig,
        f"trajectories_{system}" + ("" if reference else f"_{rep}"),
        f"{system}{on}: states and actions from the canonical start ({start}) under every "
        f"method{' evaluated on it' if not reference else ''}.",
        figures_dir,
        system if reference else f"{system} on {rep}",
    )


def all_figures(inputs: Inputs, figures_dir: Path | None) -> dict[str, Any]:
    """Every figure of the report, keyed by section."""
    colors = figures.palette(inputs.methods)
    out: dict[str, Any] = {
        "fig2": fig2(inputs, colors, figures_dir),
        "trajectories": [],
        "slices": [],
        "gains": None,
    }
    for system in inputs.eval_systems:
        per_rep = inputs.representation_trajectories.get(system) or {
            "multilinear": inputs.trajectories[system]
        }
        for rep, arrays_by_method in per_rep.items():
            fig = _trajectory_figure(inputs, system, rep, arrays_by_method, colors, figures_dir)
            if fig is not None:
                out["trajectories"].append(fig)
    for system in inputs.systems:
        vf = inputs.vfunctions[system]
        d0, d1 = figures.slice_dims(vf)
        names = vf.system.state_names
        out["slices"].append(
            _embed(
                figures.vfunction_slice(vf, title=system),
                f"vslice_{system}",
                f"{system}: V̂ over ({names[d0]}, {names[d1]}), the other state variables at the "
                f"goal; star: the goal, dots: the fuzzy cores.",
                figures_dir,
                system,
            )
        )
    out["convergence"] = _embed(
        figures.convergence(inputs.vfunctions),
        "viteration_convergence",
        "Residual of every V-iteration sweep (log scale); the dashed lines are the stopping "
        "thresholds ε, below which ‖V − V*‖∞ ≤ γε/(1 − γ).",
        figures_dir,
    )
    if inputs.eval_systems:
        out["distributions"] = _embed(
            figures.distributions(inputs.episodes, inputs.eval_systems, inputs.methods, colors),
            "avg_reward_distributions",
            "Average reward of every episode (one point per initial state; the same states for "
            "every method) with box plots per method.",
            figures_dir,
        )
        out["cost"] = _embed(
            figures.cost_vs_return(inputs.summary, inputs.eval_systems, inputs.methods, colors),
            "cost_vs_return",
            "Mean average reward (bars: 95 % bootstrap CI) against model evaluations of G per "
            "decision (log scale): up and to the left is better.",
            figures_dir,
        )
    if inputs.gains is not None and not inputs.gains.empty:
        out["gains"] = _embed(
            lqr_report.gain_figure(inputs.gains, inputs.gain_systems, colors),
            "lqr_gain_error",
            "Gain error ‖K̂ − K*‖/‖K*‖ of every method's local gain (least squares on the "
            "unsaturated ball states) against the discounted LQR gain K*, per representation "
            "(log scale; bars: bootstrap CI over resamples of the ball states; dashed: "
            f"{lqr_report.GAIN_TOLERANCE:g}, claim 5's bound).",
            figures_dir,
            "LQR gain error",
        )
    return out


# ---------------------------------------------------------------------------- render
def _gym_section(inputs: Inputs) -> dict | None:
    if inputs.gym is None:
        return None
    from ..gym import reference_returns  # the gym catalog: no gymnasium import

    references = reference_returns()
    return {
        "table": inputs.gym.to_dict("records"),
        "columns": list(inputs.gym.columns),
        "references": references.to_dict("records"),
        "ref_columns": list(references.columns),
    }


def _fmt(value: Any) -> str:
    if isinstance(value, float | np.floating):
        return "–" if not math.isfinite(value) else f"{value:.4g}".replace("-", "−")
    return str(value)


def environment() -> jinja2.Environment:
    """The jinja2 environment of the report's templates (``templates/``)."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("pdtorch.report", "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["fmt"] = _fmt
    return env


def render(inputs: Inputs, figures_dir: Path | None = None) -> str:
    """The report's HTML."""
    start = time.perf_counter()
    if figures_dir is not None:
        figures_dir.mkdir(parents=True, exist_ok=True)
    env = environment()
    figs = all_figures(inputs, figures_dir)
    per_rule, per_job = runtime_tables(inputs.benchmarks)
    settings = inputs.config["stats"]
    margin = float(settings["equivalence_margin"])
    confidence = float(settings["confidence"])
    claim_list = claims_mod.check_claims(
        inputs.summary,
        inputs.tests,
        inputs.episodes,
        inputs.eval_systems,
        margin=margin,
        confidence=confidence,
    )
    studies = convergence.section(
        inputs,
        lambda fig, name, caption: _embed(fig, name, caption, figures_dir),
        margin=margin,
        confidence=confidence,
    )
    action_studies = action_scaling.section(
        inputs,
        lambda fig, name, caption: _embed(fig, name, caption, figures_dir),
        margin=margin,
        confidence=confidence,
    )
    representation_claims = []
    rep_summary = inputs.representation_summary
    for rep in dict.fromkeys(rep_summary["vfunction"]) if rep_summary is not None else []:
        rep_systems = [
            s for s in inputs.eval_systems if rep in inputs.config["systems"][s]["representations"]
        ]
        representation_claims.append(
            {
                "vfunction": rep,
                "systems": rep_systems,
                "claims": claims_mod.check_claims(
                    rep_summary,
                    inputs.representation_tests,
                    inputs.representation_episodes,
                    rep_systems,
                    margin=margin,
                    confidence=confidence,
                    vfunction=rep,
                ),
            }
        )
    lqr_claim = lqr_report.lqr_claim(inputs.gains, inputs.gain_systems, inputs.gain_skipped)
    lqr_section = lqr_report.section(
        inputs.gains, inputs.gain_systems, inputs.gain_skipped, inputs.vfunctions
    )
    system_info = []
    for system in inputs.systems:
        vf = inputs.vfunctions[system]
        sc = inputs.config["systems"][system]
        system_info.append(
            {
                "name": system,
                "states": ", ".join(vf.system.state_names),
                "actions": ", ".join(vf.system.action_names),
                "grid": " × ".join(str(len(c)) for c in vf.partition.cores),
                "cores": vf.partition.num_cores,
                "discrete_actions": int(vf.actions.shape[0]),
                "gamma": vf.gamma,
                "epsilon": vf.epsilon,
                "iterations": vf.iterations,
                "residual": vf.residuals[-1] if vf.residuals else float("nan"),
                "converged": vf.converged,
                "vi_seconds": vf.wall_time,
                "evaluation": sc.get("evaluation"),
            }
        )
    html = env.get_template("report.html").render(
        run=inputs.config["run"],
        generated=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        systems=inputs.systems,
        eval_systems=inputs.eval_systems,
        methods=inputs.methods,
        system_info=system_info,
        tables=results_tables(inputs),
        representation_tables=representation_tables(inputs),
        test_tables=paired_test_tables(inputs),
        floors=significance_floors(inputs.tests, claims_mod.ALPHA),
        test_columns=TEST_TABLE_COLUMNS,
        margin=margin,
        confidence=confidence,
        fewer=claims_mod.FEWER_FACTOR,
        figs=figs,
        claims=claim_list,
        studies=studies,
        action_studies=action_studies,
        representation_claims=representation_claims,
        lqr_claim=lqr_claim,
        lqr=lqr_section,
        gain_tolerance=lqr_report.GAIN_TOLERANCE,
        alpha=claims_mod.ALPHA,
        gym=_gym_section(inputs),
        config_text=inputs.config_text,
        versions=package_versions(),
        commit=git_commit(),
        per_rule=per_rule,
        per_job=per_job,
        n_episodes=len(inputs.episodes),
    )
    log.info("report rendered in %.1f s (%d kB)", time.perf_counter() - start, len(html) // 1024)
    return html


def build(
    config_path: str | Path,
    results: str | Path,
    out: str | Path,
    figures_dir: str | Path | None = None,
) -> Path:
    """Load a run's outputs and write its report to ``out`` (and the PNGs to ``figures_dir``)."""
    inputs = load_inputs(config_path, results)
    html = render(inputs, Path(figures_dir) if figures_dir else None)
    atomic_write_text(out, html)  # with ordinary (umask) permissions, as every artifact
    return Path(out)


__all__ = [
    "FIG2_STATES",
    "Inputs",
    "build",
    "load_inputs",
    "render",
    "results_tables",
    "paired_test_tables",
]
