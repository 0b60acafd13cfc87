"""The report's figures: which are shown, their captions, embedded as base64 PNG.

The plots themselves are drawn by :mod:`pdtorch.report.plots`; this module picks the data
from the :class:`~pdtorch.report.inputs.Inputs` and writes every caption.
"""

from __future__ import annotations

import base64
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import config as cfg
from .. import plan
from ..derivation.base import Objective
from ..representations import DEFAULT
from ..systems.base import DTYPE
from . import comparison, plots
from . import local_optimality as lqr_report
from .inputs import Inputs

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


def embed(fig, name: str, caption: str, figures_dir: Path | None, title: str = "") -> Figure:
    png = plots.png_bytes(fig)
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
    for method in plan.methods(inputs.config, system, DEFAULT):
        m = cfg.build_method(inputs.config, method, system)
        with torch.enable_grad():
            chosen[method] = m.derive(objective, state.unsqueeze(0)).actions[0].detach().numpy()
    fig = plots.objective_landscape(
        objective, state, chosen, colors, title=f"{system}, x = {description.split(':')[0]}"
    )
    caption = (
        f"The paper's Fig. 2 re-made: G(x, u) = r(x, u) + γ V̂(f(x, u)) over the action box of "
        f"{system} for one state x ({description}), evaluated on a dense 161 × 161 grid of the "
        f"objective; each marker is the action the method chooses at x, the white cross the "
        f"grid's maximum."
    )
    return embed(fig, "fig2_objective", caption, figures_dir, "Fig. 2: G over the action box")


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
        f"{plots._label(n)} = {v:.3g}"
        for n, v in zip(s.state_names, s.canonical_start().tolist(), strict=True)
    )
    fig = plots.trajectories(
        system,
        s.state_names,
        s.periodic,
        s.action_names,
        s.dt,
        runs,
        colors,
        state_units=s.state_units,
        action_units=s.action_units,
        time_unit=s.time_unit,
        mine=comparison.user_methods(inputs.config),
    )
    reference = rep == "multilinear"
    on = "" if reference else f" on the {rep} V̂"
    return embed(
        fig,
        f"trajectories_{system}" + ("" if reference else f"_{rep}"),
        f"{system}{on}: states and actions from the canonical start ({start}) under every "
        f"method{' evaluated on it' if not reference else ''}.",
        figures_dir,
        system if reference else f"{system} on {rep}",
    )


def all_figures(inputs: Inputs, figures_dir: Path | None) -> dict[str, Any]:
    """Every figure of the report, keyed by section."""
    colors = plots.palette(inputs.methods)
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
        d0, d1 = plots.slice_dims(vf)
        names = vf.system.state_names
        out["slices"].append(
            embed(
                plots.vfunction_slice(vf, title=system),
                f"vslice_{system}",
                f"{system}: V̂ over ({names[d0]}, {names[d1]}), the other state variables at the "
                f"goal; star: the goal, dots: the fuzzy cores.",
                figures_dir,
                system,
            )
        )
    out["convergence"] = embed(
        plots.convergence(inputs.vfunctions),
        "viteration_convergence",
        "Residual of every V-iteration sweep (log scale); the dashed lines are the stopping "
        "thresholds ε, below which ‖V − V*‖∞ ≤ γε/(1 − γ).",
        figures_dir,
    )
    per_method = {  # section -> (plot, its data, file stem, caption)
        "distributions": (
            plots.distributions,
            inputs.episodes,
            "avg_reward_distributions",
            "Average reward of every episode (one point per initial state; the same states for "
            "every method) with box plots per method.",
        ),
        "cost": (
            plots.cost_vs_return,
            inputs.summary,
            "cost_vs_return",
            "Mean average reward (bars: 95 % bootstrap CI) against model evaluations of G per "
            "decision (log scale): up and to the left is better. Methods with the same "
            "evaluations per decision are set side by side around their common value.",
        ),
    }
    for section, (plot, data, name, caption) in per_method.items() if inputs.eval_systems else ():
        fig = plot(data, inputs.eval_systems, inputs.methods, colors)
        out[section] = embed(fig, name, caption, figures_dir)
    if inputs.gains is not None and not inputs.gains.empty:
        out["gains"] = embed(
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
