"""Local optimality against the LQR at the goal: the gain stage (``pdtorch gain``).

On a system whose goal has an LQR anchor (:meth:`pdtorch.systems.base.System.lqr_anchor`:
an equilibrium under ``u = 0`` with a smooth reward), the discounted LQR of the linearised
step (:func:`pdtorch.lqr.system_lqr`) is the optimal local feedback ``u = -K* dx``. Per
representation of a system, this stage draws a small seeded ball of states around the goal
(:func:`pdtorch.lqr.ball_states`) and, for every method evaluated on that representation,
fits the derived policy's local gain ``K_hat`` by least squares on the ball's unsaturated
states (:func:`pdtorch.lqr.fit_gain`), with a bootstrap CI of the gain error
``||K_hat - K*|| / ||K*||`` over resamples of those states; beside it, the representation's
V_hat on the ball against the LQR cost-to-go ``-dx^T P* dx``.

The ball (config ``systems.<s>.gain``): by default its half-axes are proportional to the
grid's core spacing at the goal (the same number of cells along every state dimension),
scaled so that the LQR action reaches at most ``action_fraction`` of the action bound on it
(there the optimal policy is linear and unsaturated); ``ball`` gives the half-axes instead.

Which systems and representations run this stage is :mod:`pdtorch.plan`'s answer
(:func:`pdtorch.plan.gains`); the heavy parts are imported inside the functions.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import config as cfg
from . import plan

log = logging.getLogger("pdtorch.gain")

# Radii (fractions of the ball's half-axes) at which V_hat is compared with the LQR value.
RADII = (0.25, 0.5, 1.0)
CHUNK = 64  # ball states per derive call


# Which systems run this stage, and the key of its tables, are the plan's and the config's:
# pdtorch.plan.gain_systems, gain_skipped and gains; pdtorch.config.gain_key.


# ---------------------------------------------------------------------------- the ball
def goal_spacing(system, cores: Sequence) -> np.ndarray:
    """Per state dimension, the distance from the goal to its nearest other core (angles
    wrapped): what the grid resolves at the goal."""
    out = []
    for d, c in enumerate(cores):
        dist = np.asarray(c, dtype=float) - system.goal[d]
        if system.periodic[d]:
            dist = (dist + math.pi) % (2 * math.pi) - math.pi
        dist = np.abs(dist)
        positive = dist[dist > 1e-12]
        out.append(float(positive.min()) if positive.size else float("nan"))
    return np.array(out)


def choose_ball(
    system, k_star: np.ndarray, spacing: np.ndarray, action_fraction: float
) -> np.ndarray:
    """Half-axes ``c * spacing`` with the largest ``c`` at which ``max |K* dx|`` over the
    ellipsoid (``||K*_a o half_axes||_2`` for action ``a``) is ``action_fraction`` of the bound."""
    low, high = (t.numpy() for t in system.action_bounds())
    half = 0.5 * (high - low)
    reach = np.linalg.norm(k_star * spacing[None, :], axis=1)
    return action_fraction * float(np.min(half / reach)) * spacing


# ---------------------------------------------------------------------------- the table
def resample_counts(rows: int, resamples: int, seed: int) -> np.ndarray:
    """``(resamples, rows)``: how often each row is drawn in each bootstrap resample (seeded)."""
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, rows, (resamples, rows)) + rows * np.arange(resamples)[:, None]
    counts = np.bincount(picks.ravel(), minlength=resamples * rows)
    return counts.reshape(resamples, rows).astype(float)


def _bootstrap_gain_errors(
    dx: np.ndarray, u: np.ndarray, k_star: np.ndarray, resamples: int, seed: int
) -> np.ndarray:
    """Gain errors of the least-squares fit ``u ~ -K dx + c`` refitted on ``resamples``
    resamples (with replacement) of the rows: weighted normal equations, batched."""
    rows, n = dx.shape
    m = u.shape[1]
    design = np.hstack([-dx, np.ones((rows, 1))])
    p = n + 1
    counts = resample_counts(rows, resamples, seed)
    # one matrix product each: sum_k c_bk x_k x_k^T and sum_k c_bk x_k u_k^T
    gram = (counts @ (design[:, :, None] * design[:, None, :]).reshape(rows, p * p)).reshape(
        resamples, p, p
    )
    rhs = (counts @ (design[:, :, None] * u[:, None, :]).reshape(rows, p * m)).reshape(
        resamples, p, m
    )
    try:
        coef = np.linalg.solve(gram, rhs)  # (B, n + 1, m)
    except np.linalg.LinAlgError:  # a degenerate resample (few states): least norm
        coef = np.linalg.pinv(gram) @ rhs
    k = np.swapaxes(coef[:, :n, :], 1, 2)
    return np.linalg.norm(k - k_star, axis=(1, 2)) / np.linalg.norm(k_star)


def gain_table(
    value_function,
    methods: Mapping[str, Any],
    *,
    system_label: str,
    representation: str,
    cores: Sequence | None = None,
    ball: Sequence[float] | None = None,
    states: int = 200,
    action_fraction: float = 0.5,
    seed: int = 0,
    resamples: int = 9999,
    confidence: float = 0.95,
):
    """One row per method: the fitted local gain on the ball against the LQR gain K*.

    ``value_function``: a :class:`pdtorch.vfunction.ValueFunction`; ``methods``: name ->
    :class:`pdtorch.derivation.Method`; ``cores``: the grid's cores per dimension (for the
    spacing at the goal; needed when ``ball`` is None). Columns: see the README (``gain/``).
    """
    import pandas as pd
    import torch

    from . import lqr
    from .derivation.base import make_objective

    system = value_function.system
    solution, history = lqr.system_lqr(system)
    k_star = solution.K
    spacing = (
        goal_spacing(system, cores) if cores is not None else np.full(system.state_dim, np.nan)
    )
    if ball is None:
        if cores is None:
            raise ValueError("gain_table needs the grid's cores or an explicit ball")
        half_axes = choose_ball(system, k_star, spacing, action_fraction)
    else:
        half_axes = np.asarray(ball, dtype=float)
    x = lqr.ball_states(system, half_axes.tolist(), states, seed)
    dx = lqr.state_deviation(system, x).numpy()
    low, high = (t.numpy() for t in system.action_bounds())
    bound = 0.5 * (high - low)
    lqr_fraction = float(np.max(np.abs(dx @ k_star.T) / bound))

    # V_hat on the ball and along its directions at a few radii, against -dx^T P* dx
    with torch.no_grad():
        v_hat = value_function(x).double().numpy()
        v_goal = float(value_function(lqr.goal_state(system)[None]).double()[0])
    v_lqr = solution.value(dx)
    rho = np.sqrt(((dx / half_axes) ** 2).sum(axis=1))
    direction = dx[rho > 0] / rho[rho > 0, None]
    value_cols: dict[str, float] = {
        "v_goal": v_goal,
        "v_hat_mean": float(v_hat.mean()),
        "v_lqr_mean": float(v_lqr.mean()),
        "v_mean_abs_diff": float(np.abs(v_hat - v_lqr).mean()),
    }
    # v_excess: the ratio with V_hat's own value at the goal taken off (columns after the raw
    # ratios), what the derivations see: G depends on V_hat's differences only. A B-spline
    # V_hat, a quasi-interpolant, is offset at the goal by its neighbours' values, which the
    # raw ratio divides by the LQR value, tiny near the goal
    excess: dict[str, float] = {}
    for r in RADII:
        dxr = r * direction
        xr = lqr.goal_state(system) + torch.from_numpy(dxr)
        with torch.no_grad():
            vr = value_function(xr).double().numpy()
        v_lqr_r = solution.value(dxr).mean()
        value_cols[f"v_ratio_r{r:g}"] = float(vr.mean() / v_lqr_r)
        excess[f"v_excess_r{r:g}"] = float((vr.mean() - v_goal) / v_lqr_r)
    value_cols.update(excess)

    objective = make_objective(value_function)
    level = (1 - confidence) / 2
    a_names, s_names = system.action_names, system.state_names
    rows = []
    for name, method in methods.items():

        def policy(xs, method=method):
            parts = [method.derive(objective, xs[i : i + CHUNK]) for i in range(0, len(xs), CHUNK)]
            return torch.cat([p.actions for p in parts]).detach()

        row: dict[str, Any] = {
            "system": system_label,
            "vfunction": representation,
            "method": name,
            "ball_states": states,
        }
        u = policy(x).to(torch.float64)
        try:
            fit = lqr.fit_gain(lambda _, u=u: u, system, x)
        except ValueError as exc:
            row.update(fitted_states=0, gain_error=np.nan, gain_error_ci_low=np.nan)
            row.update(gain_error_ci_high=np.nan, residual=np.nan, relative_residual=np.nan)
            row["note"] = str(exc)
            k_hat = np.full_like(k_star, np.nan)
        else:
            u_kept = u.numpy()[fit.kept]
            boot = _bootstrap_gain_errors(dx[fit.kept], u_kept, k_star, resamples, seed)
            spread = float(np.sqrt(((u_kept - u_kept.mean(0)) ** 2).mean()))
            k_hat = fit.K
            row.update(
                fitted_states=fit.states,
                gain_error=lqr.gain_error(fit.K, k_star),
                gain_error_ci_low=float(np.quantile(boot, level)),
                gain_error_ci_high=float(np.quantile(boot, 1 - level)),
                residual=fit.residual,
                relative_residual=fit.residual / spread if spread > 0 else np.nan,
                note="",
            )
        for i, a in enumerate(a_names):
            for j, s in enumerate(s_names):
                row[f"khat_{a}_{s}"] = float(k_hat[i, j])
        for i, a in enumerate(a_names):
            for j, s in enumerate(s_names):
                row[f"kstar_{a}_{s}"] = float(k_star[i, j])
        row["lqr_r"] = history[-1][0] if history else np.nan
        row["lqr_r_change"] = history[-1][1] if history else np.nan
        row["lqr_max_action_fraction"] = lqr_fraction
        for j, s in enumerate(s_names):
            row[f"ball_{s}"] = float(half_axes[j])
        for j, s in enumerate(s_names):
            row[f"spacing_{s}"] = float(spacing[j])
        row.update(value_cols)
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------- CLI
def cmd_gain(args: argparse.Namespace) -> None:
    from .errors import ConfigError
    from .io import atomic_write, save_code_sidecar
    from .represent import load_value_function

    config = cfg.load(args.config)
    system = cfg.build_system(config, args.system)
    reason = system.lqr_anchor()
    if reason is not None:
        raise ConfigError(f"systems.{args.system}: no LQR anchor at the goal ({reason})")
    settings = config["systems"][args.system]["gain"]
    names = plan.methods(config, args.system, args.representation)
    methods = {m: cfg.build_method(config, m, args.system) for m in names}
    vf = load_value_function(config, args.system, args.representation, args.vfunction)
    partition = cfg.build_partition(config, args.system, system)
    table = gain_table(
        vf,
        methods,
        system_label=args.system,
        representation=args.representation,
        cores=[c.numpy() for c in partition.cores],
        ball=settings["ball"],
        states=int(settings["states"]),
        action_fraction=float(settings["action_fraction"]),
        seed=int(config["seed"]),
        resamples=int(config["stats"]["resamples"]),
        confidence=float(config["stats"]["confidence"]),
    )
    atomic_write(args.out, lambda tmp: table.to_csv(tmp, index=False))
    save_code_sidecar(args.out, cfg.gain_code(config, args.system, args.representation))
    for _, r in table.iterrows():
        log.info(
            "%s/%s/%s: gain error %.3g [%.3g, %.3g] on %d of %d states, rms residual %.3g",
            args.system,
            args.representation,
            r["method"],
            r["gain_error"],
            r["gain_error_ci_low"],
            r["gain_error_ci_high"],
            r["fitted_states"],
            r["ball_states"],
            r["residual"],
        )


def register_cli(sub, stage) -> None:
    """Add ``pdtorch gain`` to the command line."""
    p = stage(
        "gain",
        cmd_gain,
        "fit every method's local gain at the goal against the LQR gain K* (one representation)",
    )
    p.add_argument("--system", required=True)
    p.add_argument(
        "--representation", default=plan.DEFAULT, help="the representation of --vfunction"
    )
    p.add_argument("--vfunction", required=True, help="its V-function artifact")
    p.add_argument("--out", required=True, help="gain table (.csv) to write")
