"""The report's "Local optimality (LQR)" section and claim 5, from the gain tables.

Inputs: ``results/<run>/<system>/gain/<representation>.csv`` of rule ``gain``
(:mod:`pdtorch.gain`), one per evaluated system with an LQR anchor and representation.

Claim 5 ("on a smooth V_hat the continuous methods approach the LQR gain") is decided per
system with an anchor, on chebyshev (the paper's smooth derivation), by the criterion in
:func:`lqr_claim`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import plan
from ..stats import REFERENCE
from ..tables import read_table
from .claims import Claim, verdict

GAIN_TOLERANCE = 0.10  # chebyshev's gain error on the best smooth V_hat: at most this
LINEARITY = 0.25  # and its policy linear on the ball: RMS residual / RMS spread of u at most this
CLAIM_METHOD = "chebyshev"
NUMBER = 5


def load_gains(results: Path, pairs: Sequence[tuple[str, str]], code=None) -> pd.DataFrame | None:
    """The gain tables of ``pairs`` (system, representation) concatenated (None: no pairs);
    ``code``: a function of (system, representation) giving the code record each must have."""
    frames = []
    for system, rep in pairs:
        expected = code(system, rep) if code is not None else None
        path = plan.Layout.at(results).gain(system, rep)
        frames.append(read_table(path, "gain", code=expected))
    return pd.concat(frames, ignore_index=True) if frames else None


def _matrix(row: pd.Series, prefix: str, actions: Sequence[str], states: Sequence[str]):
    return np.array([[float(row[f"{prefix}_{a}_{s}"]) for s in states] for a in actions])


def lqr_claim(gains: pd.DataFrame | None, systems: Sequence[str], skipped: dict[str, str]) -> Claim:
    """Claim 5, per system of ``systems`` (evaluated, with an LQR anchor).

    Holds on a system when, on the smooth representation (any but multilinear) where
    chebyshev's gain error is lowest, (a) the upper end of its bootstrap CI is at most
    :data:`GAIN_TOLERANCE`, (b) its relative fit residual is at most :data:`LINEARITY` (a
    staircase policy can have a small fitted gain error), and (c) that upper end lies below
    the lower end of chebyshev's CI on multilinear (or chebyshev's multilinear policy
    saturates on the whole ball: no gain to fit). Not testable on a system where no smooth
    representation runs chebyshev.
    """
    claim = Claim(
        NUMBER,
        "On a smooth V̂ the continuous methods approach the LQR gain: the policy derived by "
        "chebyshev near the goal is the optimal linear feedback u = −K*x of the linearised "
        "system, and closer to it than on the multilinear V̂.",
        f"on a system with an LQR anchor: on the smooth representation where chebyshev's gain "
        f"error ‖K̂ − K*‖/‖K*‖ is lowest, the upper end of its bootstrap CI (resampling the ball "
        f"states) is ≤ {GAIN_TOLERANCE:g}, its relative fit residual is ≤ {LINEARITY:g}, and "
        f"that upper end is below the lower end of chebyshev's CI on the multilinear V̂",
        columns=[
            ("gain error", "value"),
            ("CI low", "ci_low"),
            ("CI high", "ci_high"),
            ("relative residual", "relative_residual"),
            ("multilinear gain error", "baseline_value"),
            ("multilinear CI low", "baseline_ci_low"),
        ],
    )
    per_system: dict[str, bool | None] = {}
    for system in systems:
        sel = (
            gains[(gains["system"] == system) & (gains["method"] == CLAIM_METHOD)]
            if gains is not None
            else pd.DataFrame()
        )
        ml = sel[sel["vfunction"] == REFERENCE] if not sel.empty else sel
        smooth = sel[sel["vfunction"] != REFERENCE] if not sel.empty else sel
        if ml.empty or smooth.empty:
            per_system[system] = None
            claim.untestable.append(system)
            where = "a smooth representation" if smooth.empty else REFERENCE
            claim.missing[system] = [f"{CLAIM_METHOD} on {where}"]
            continue
        ml_row = ml.iloc[0]
        fitted = smooth[np.isfinite(smooth["gain_error"].to_numpy(float))]
        best = fitted.loc[fitted["gain_error"].idxmin()] if not fitted.empty else None
        ml_low = float(ml_row["gain_error_ci_low"])
        for _, r in smooth.iterrows():
            decides = best is not None and r["vfunction"] == best["vfunction"]
            high = float(r["gain_error_ci_high"])
            holds = bool(
                np.isfinite(high)
                and high <= GAIN_TOLERANCE
                and float(r["relative_residual"]) <= LINEARITY
                and (not np.isfinite(ml_low) or high < ml_low)
            )
            if decides:
                per_system[system] = holds
            claim.rows.append(
                {
                    "system": system,
                    "method": f"{CLAIM_METHOD} on {r['vfunction']}",
                    "baseline": f"{CLAIM_METHOD} on {REFERENCE}",
                    "vfunction": r["vfunction"],
                    "value": float(r["gain_error"]),
                    "ci_low": float(r["gain_error_ci_low"]),
                    "ci_high": high,
                    "relative_residual": float(r["relative_residual"]),
                    "baseline_value": float(ml_row["gain_error"]),
                    "baseline_ci_low": ml_low,
                    "holds": holds,
                    "decides": decides,
                }
            )
        if best is None:  # chebyshev saturates on the ball on every smooth representation
            per_system[system] = False
    claim.verdict = verdict(per_system)
    notes = []
    if claim.untestable:
        notes.append(
            f"Not testable on {', '.join(claim.untestable)}: no smooth representation there "
            f"evaluates {CLAIM_METHOD} (add one to systems.<system>.representations); counted "
            f"as not holding."
        )
    if skipped:
        notes.append(
            "Not applicable (no LQR anchor at the goal) on "
            + "; ".join(f"{s}: {why}" for s, why in skipped.items())
            + "."
        )
    if not systems:
        notes.insert(0, "No evaluated system has an LQR anchor at its goal.")
    claim.note = " ".join(notes)
    return claim


def section(
    gains: pd.DataFrame | None,
    systems: Sequence[str],
    skipped: dict[str, str],
    vfunctions: dict[str, Any],
) -> dict[str, Any]:
    """The section's content: per system K*, the ball, the gain rows, the V_hat comparison."""
    out: dict[str, Any] = {"systems": [], "skipped": skipped}
    for system in systems:
        sel = gains[gains["system"] == system] if gains is not None else pd.DataFrame()
        if sel.empty:
            continue
        model = vfunctions[system].system
        first = sel.iloc[0]
        states, actions = model.state_names, model.action_names
        k_star = _matrix(first, "kstar", actions, states)
        ball = [
            {
                "state": s,
                "half_axis": float(first[f"ball_{s}"]),
                "spacing": float(first[f"spacing_{s}"]),
                "cells": float(first[f"ball_{s}"]) / float(first[f"spacing_{s}"]),
            }
            for s in states
        ]
        rows = []
        for _, r in sel.iterrows():
            rows.append(
                {
                    "vfunction": r["vfunction"],
                    "method": r["method"],
                    "gain_error": float(r["gain_error"]),
                    "ci_low": float(r["gain_error_ci_low"]),
                    "ci_high": float(r["gain_error_ci_high"]),
                    "fitted": int(r["fitted_states"]),
                    "states": int(r["ball_states"]),
                    "residual": float(r["residual"]),
                    "relative_residual": float(r["relative_residual"]),
                    "k_hat": _matrix(r, "khat", actions, states).round(3).tolist(),
                    "note": r["note"] if isinstance(r["note"], str) else "",
                }
            )
        values = []
        radius_cols = [c for c in sel.columns if c.startswith("v_ratio_r")]
        for rep, g in sel.groupby("vfunction", sort=False):
            v = g.iloc[0]
            values.append(
                {
                    "vfunction": rep,
                    "v_goal": float(v["v_goal"]),
                    "v_hat_mean": float(v["v_hat_mean"]),
                    "v_lqr_mean": float(v["v_lqr_mean"]),
                    "v_mean_abs_diff": float(v["v_mean_abs_diff"]),
                    "ratios": [float(v[c]) for c in radius_cols],
                }
            )
        out["systems"].append(
            {
                "name": system,
                "k_star": k_star.round(3).tolist(),
                "lqr_r": float(first["lqr_r"]),
                "lqr_r_change": float(first["lqr_r_change"]),
                "lqr_fraction": float(first["lqr_max_action_fraction"]),
                "ball": ball,
                "states": int(first["ball_states"]),
                "rows": rows,
                "values": values,
                "radii": [c.removeprefix("v_ratio_r") for c in radius_cols],
            }
        )
    return out


def gain_figure(gains: pd.DataFrame, systems: Sequence[str], colors):
    """Gain error per representation x method with its bootstrap CI, one panel per system."""
    from .plots import STYLE, plt

    systems = [s for s in systems if (gains["system"] == s).any()]
    k = len(systems)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, k, figsize=(4.4 * k, 3.4), squeeze=False)
        for ax, system in zip(axes[0], systems, strict=True):
            sel = gains[gains["system"] == system]
            reps = list(dict.fromkeys(sel["vfunction"]))
            shown = set()
            for i, rep in enumerate(reps):
                on_rep = sel[sel["vfunction"] == rep]
                width = 0.8 / max(len(on_rep), 1)
                for j, (_, r) in enumerate(on_rep.iterrows()):
                    y = float(r["gain_error"])
                    if not np.isfinite(y):
                        continue
                    lo, hi = float(r["gain_error_ci_low"]), float(r["gain_error_ci_high"])
                    method = r["method"]
                    ax.errorbar(
                        i - 0.4 + width * (j + 0.5),
                        y,
                        yerr=[[max(y - lo, 0)], [max(hi - y, 0)]],
                        fmt="o",
                        color=colors.get(method),
                        ms=5,
                        capsize=2,
                        mec="black",
                        mew=0.4,
                        label=None if method in shown else method,
                    )
                    shown.add(method)
            ax.set_xlim(-0.5, len(reps) - 0.5)
            ax.axhline(GAIN_TOLERANCE, color="grey", ls="--", lw=0.8)
            ax.set_yscale("log")
            ax.set_xticks(range(len(reps)), reps)
            ax.set_title(system)
            ax.set_ylabel("gain error ‖K̂ − K*‖ / ‖K*‖")
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 8),
                   bbox_to_anchor=(0.5, -0.08))  # fmt: skip
        fig.tight_layout()
    return fig
