"""Render the self-contained HTML report of a run: :func:`build` = load, render, write.

The output is one HTML file (``templates/report.html``): CSS inline, figures embedded as
base64 PNG, no external ``src``/``href`` - it opens offline in any browser. The inputs are
loaded by :mod:`pdtorch.report.inputs`, the figures made by :mod:`pdtorch.report.figures`,
the claims checked by :mod:`pdtorch.report.claims`, the tables by
:mod:`pdtorch.report.tables`.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import time
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from ..io import atomic_write_text, staged_directory
from . import action_scaling, comparison, convergence, smoothness
from . import claims as claims_mod
from . import local_optimality as lqr_report
from .figures import all_figures, embed
from .inputs import Inputs, load_inputs
from .provenance import (
    code_rows,
    environment_rows,
    git_commit,
    package_versions,
    plugin_distributions,
    runtime_tables,
)
from .tables import (
    TEST_TABLE_COLUMNS,
    objective_rows,
    paired_test_tables,
    regret_tables,
    representation_tables,
    results_tables,
    significance_floors,
)

log = logging.getLogger("pdtorch.report")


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


def gym_section(inputs: Inputs) -> dict | None:
    """The Gymnasium table and the published references beside it (None: no gym_eval)."""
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


def system_info(inputs: Inputs) -> list[dict]:
    """The set-up table: per system its grid, V-iteration and evaluation settings."""
    out = []
    for system in inputs.systems:
        vf = inputs.vfunctions[system]
        out.append(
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
                # the V-iteration's summary (timings are not stored in the artifact)
                "vi_seconds": float(
                    inputs.viteration.get(system, {}).get("wall_time_s", float("nan"))
                ),
                "evaluation": inputs.config["systems"][system].get("evaluation"),
            }
        )
    return out


def render(inputs: Inputs, figures_dir: Path | None = None) -> str:
    """The report's HTML."""
    start = time.perf_counter()
    if figures_dir is not None:
        figures_dir.mkdir(parents=True, exist_ok=True)
    per_rule, per_job = runtime_tables(inputs.benchmarks)
    settings = inputs.config["stats"]
    stats = {
        "margin": float(settings["equivalence_margin"]),
        "confidence": float(settings["confidence"]),
    }
    # the paper's claims are about the paper's systems; the others lead with their comparison
    claim_systems = comparison.paper_systems(inputs.config, inputs.eval_systems)
    html = (
        environment()
        .get_template("report.html")
        .render(
            run=inputs.config["run"],
            generated=dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            systems=inputs.systems,
            eval_systems=inputs.eval_systems,
            methods=inputs.methods,
            system_info=system_info(inputs),
            objectives=objective_rows(inputs),
            objective_setting={
                s: (inputs.config["systems"][s].get("evaluation") or {}).get("objective")
                for s in inputs.eval_systems
            },
            tables=results_tables(inputs),
            regret=regret_tables(inputs),
            representation_tables=representation_tables(inputs),
            test_tables=paired_test_tables(inputs),
            floors=significance_floors(inputs.tests, claims_mod.ALPHA),
            test_columns=TEST_TABLE_COLUMNS,
            fewer=claims_mod.FEWER_FACTOR,
            figs=all_figures(inputs, figures_dir),
            claim_systems=claim_systems,
            own_systems=comparison.section(inputs),
            outcome_labels=comparison.LABEL,
            claims=claims_mod.check_claims(
                inputs.summary,
                inputs.tests,
                inputs.episodes,
                claim_systems,
                regret=inputs.regret,
                **stats,
            )
            if claim_systems
            else [],
            studies=convergence.section(
                inputs,
                lambda fig, name, caption: embed(fig, name, caption, figures_dir),
                **stats,
            ),
            action_studies=action_scaling.section(
                inputs,
                lambda fig, name, caption: embed(fig, name, caption, figures_dir),
                **stats,
            ),
            smoothness_studies=smoothness.section(inputs, **stats),
            representation_claims=[]
            if not claim_systems
            else claims_mod.representation_claims(
                inputs.config,
                claim_systems,
                inputs.representation_summary,
                inputs.representation_tests,
                inputs.representation_episodes,
                **stats,
            ),
            lqr_claim=lqr_report.lqr_claim(
                inputs.gains,
                comparison.paper_systems(inputs.config, inputs.gain_systems),
                inputs.gain_skipped,
            ),
            lqr=lqr_report.section(
                inputs.gains, inputs.gain_systems, inputs.gain_skipped, inputs.vfunctions
            ),
            gain_tolerance=lqr_report.GAIN_TOLERANCE,
            alpha=claims_mod.ALPHA,
            gym=gym_section(inputs),
            config_text=inputs.config_text,
            versions=package_versions(),
            commit=git_commit(),
            environment_rows=environment_rows(inputs.verification),
            plugins=plugin_distributions(),
            code_rows=code_rows(inputs.code),
            per_rule=per_rule,
            per_job=per_job,
            n_episodes=len(inputs.episodes),
            equivalence_floors=settings["floors"],
            **stats,
        )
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
    if figures_dir is None:
        atomic_write_text(out, render(inputs))  # with ordinary (umask) permissions
        return Path(out)
    # the figures go to a fresh directory that replaces the old one once the report is
    # written: a failure anywhere leaves the last good report and figures as they were
    with staged_directory(figures_dir) as staging:
        atomic_write_text(out, render(inputs, staging))
    return Path(out)
