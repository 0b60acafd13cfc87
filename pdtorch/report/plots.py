"""The report's plots (matplotlib/seaborn, Agg backend), each returned as a Figure.

Every function takes already-loaded data (tables, V-functions, trajectory arrays) and
draws one figure; :func:`png_bytes` turns it into the PNG embedded in the HTML
(:mod:`pdtorch.report.figures` chooses the figures and writes their captions).
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")  # no display, no GUI toolkit: figures are rendered to PNG only

import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402
import torch  # noqa: E402

from ..derivation.base import Objective  # noqa: E402
from ..systems.base import DTYPE  # noqa: E402
from ..vfunction import VFunction  # noqa: E402

DPI = 110
STYLE = {
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "legend.frameon": False,
}
MARKERS = ["o", "s", "D", "^", "v", "P", "X", "*", "h", "<", ">"]


def palette(methods: Sequence[str]) -> dict[str, tuple]:
    """One colour per method, the same in every figure (config order)."""
    colors = sns.color_palette("colorblind", max(len(methods), 1))
    return {m: colors[i % len(colors)] for i, m in enumerate(methods)}


def png_bytes(fig: plt.Figure) -> bytes:
    """The figure as PNG bytes (the figure is closed)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _label(name: str) -> str:
    """``theta1_dot`` -> ``θ̇1``, ``tau2`` -> ``τ2``, ``x_dot`` -> ``ẋ``, ``a_x`` -> ``a_x``;
    other names unchanged."""
    dot = name.endswith("_dot")
    base = name.removesuffix("_dot")
    for word, sym in {"theta": "θ", "omega": "ω", "tau": "τ"}.items():
        if base.startswith(word):
            return sym + ("\u0307" if dot else "") + base[len(word) :]
    if dot and len(base) == 1:
        return base + "\u0307"
    return name


def objective_landscape(
    objective: Objective,
    state: torch.Tensor,
    chosen: Mapping[str, np.ndarray],
    colors: Mapping[str, tuple],
    *,
    points: int = 161,
    title: str = "",
) -> plt.Figure:
    """The paper's Fig. 2: G(x, u) over the 2-D action box for one state, chosen actions marked."""
    low, high = (t.double() for t in (objective.low, objective.high))
    a0 = torch.linspace(float(low[0]), float(high[0]), points, dtype=DTYPE)
    a1 = torch.linspace(float(low[1]), float(high[1]), points, dtype=DTYPE)
    g0, g1 = torch.meshgrid(a0, a1, indexing="ij")
    u = torch.stack([g0.reshape(-1), g1.reshape(-1)], dim=1).unsqueeze(0)
    with torch.no_grad():
        g = objective(state.double().unsqueeze(0), u).view(points, points).numpy()
    names = objective.system.action_names
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        ax.grid(False)
        mesh = ax.pcolormesh(a0.numpy(), a1.numpy(), g.T, shading="auto", cmap="viridis")
        ax.contour(
            a0.numpy(),
            a1.numpy(),
            g.T,
            levels=14,
            colors="white",
            linewidths=0.5,
            linestyles="solid",
            alpha=0.45,
        )
        fig.colorbar(mesh, ax=ax, label="G(x, u) = r(x, u) + γ V̂(f(x, u))")
        i, j = np.unravel_index(np.argmax(g), g.shape)
        ax.plot(
            a0[i],
            a1[j],
            marker="X",
            color="white",
            mec="black",
            mew=0.8,
            ms=11,
            ls="none",
            clip_on=False,
            zorder=4,
            label=f"max of the {points}×{points} grid",
        )
        for k, (method, action) in enumerate(chosen.items()):
            ax.plot(
                action[0],
                action[1],
                marker=MARKERS[k % len(MARKERS)],
                ms=8,
                ls="none",
                mec="black",
                mew=0.8,
                color=colors.get(method, "grey"),
                label=method,
                clip_on=False,
                zorder=5,
            )
        ax.set_xlabel(f"{_label(names[0])} (action 1)")
        ax.set_ylabel(f"{_label(names[1])} (action 2)")
        ax.set_xlim(float(low[0]), float(high[0]))
        ax.set_ylim(float(low[1]), float(high[1]))
        ax.set_title(title)
        ax.legend(loc="upper center", bbox_to_anchor=(0.55, -0.14), ncol=min(len(chosen) + 1, 5))
    return fig


# The methods drawn in front of the others in the trajectory figures: the paper's.
FRONT = ("discrete", "fine_grid", "chebyshev")


def trajectories(
    system_name: str,
    state_names: Sequence[str],
    periodic: Sequence[bool],
    action_names: Sequence[str],
    dt: float,
    runs: Mapping[str, Mapping[str, np.ndarray]],
    colors: Mapping[str, tuple],
    *,
    state_units: Sequence[str] = (),
    action_units: Sequence[str] = (),
    time_unit: str = "s",
    front: Sequence[str] = FRONT,
    mine: Sequence[str] = (),
) -> plt.Figure:
    """States and actions vs time from the canonical start, one line per method.

    Labels carry the units (``state_units``/``action_units``, as the system gives them);
    angles (``periodic``) are drawn on [-π, π] without the vertical jump where they wrap; the
    time axis is in seconds, or in steps for a map (``time_unit="step"``). The ``front``
    methods are drawn bold, the others thin behind them, so that nine lines stay legible;
    the user's own methods (``mine``) are drawn boldest, on top and first in the legend.
    """
    n, m = len(state_names), len(action_names)
    rows = n + m
    front = [k for k in front if k not in mine]
    order = [k for k in runs if k not in front and k not in mine]
    order += [k for k in front if k in runs] + [k for k in mine if k in runs]
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(
            rows, 1, figsize=(7.6, 1.3 * rows + 0.9), sharex=True, layout="constrained"
        )
        axes = np.atleast_1d(axes)
        for method in order:
            run = runs[method]
            states, actions = run["states"], run["actions"]
            scale = dt if time_unit == "s" else 1.0
            t_x = np.arange(states.shape[0]) * scale
            t_u = np.arange(actions.shape[0]) * scale
            style = {"color": colors.get(method), "label": method, "lw": 0.8, "alpha": 0.55}
            if method in front:
                style.update(lw=1.5, alpha=1.0, zorder=3)
            if method in mine:
                style.update(lw=2.2, alpha=1.0, zorder=4)
            for d in range(n):
                y, t = states[:, d], t_x
                if periodic[d]:
                    jumps = np.flatnonzero(np.abs(np.diff(y)) > np.pi) + 1
                    y, t = np.insert(y.astype(float), jumps, np.nan), np.insert(t_x, jumps, np.nan)
                axes[d].plot(t, y, **style)
            for d in range(m):
                axes[n + d].step(t_u, actions[:, d], where="post", **style)
        for d, name in enumerate(state_names):
            axes[d].set_ylabel(_with_unit(name, state_units, d))
            if periodic[d]:
                axes[d].set_ylim(-np.pi * 1.05, np.pi * 1.05)
                axes[d].set_yticks([-np.pi, 0.0, np.pi], ["−π", "0", "π"])
        for d, name in enumerate(action_names):
            axes[n + d].set_ylabel(_with_unit(name, action_units, d))
        axes[-1].set_xlabel("time (s)" if time_unit == "s" else f"time ({time_unit}s)")
        handles, labels = axes[0].get_legend_handles_labels()
        by_label = dict(zip(labels, handles, strict=True))
        first = [k for k in mine if k in by_label] + [k for k in front if k in by_label]
        shown = first + [k for k in runs if k not in first]
        fig.legend(
            [by_label[k] for k in shown], shown, loc="outside upper center", ncol=min(len(runs), 5)
        )
        fig.align_ylabels(axes)
    return fig


def _with_unit(name: str, units: Sequence[str], d: int) -> str:
    unit = units[d] if d < len(units) else ""
    return f"{_label(name)} ({unit})" if unit else _label(name)


def slice_dims(vfunction: VFunction) -> tuple[int, int]:
    """The two state dimensions shown in a V-function slice: the error dims when there are two."""
    system = vfunction.system
    if system.state_dim == 2:
        return 0, 1
    if len(system.error_dims) == 2:
        return tuple(system.error_dims)  # type: ignore[return-value]
    return 0, 1


def vfunction_slice(
    vfunction: VFunction, *, points: int = 151, title: str | None = None
) -> plt.Figure:
    """V̂ over two state dimensions, the others at the goal; black dots: the fuzzy cores.

    ``title``: the config entry's name (default: the system's).
    """
    system = vfunction.system
    d0, d1 = slice_dims(vfunction)
    low, high = system.state_bounds()
    a = torch.linspace(float(low[d0]), float(high[d0]), points, dtype=DTYPE)
    b = torch.linspace(float(low[d1]), float(high[d1]), points, dtype=DTYPE)
    ga, gb = torch.meshgrid(a, b, indexing="ij")
    x = torch.tensor(system.goal, dtype=DTYPE).repeat(points * points, 1)
    x[:, d0], x[:, d1] = ga.reshape(-1), gb.reshape(-1)
    with torch.no_grad():
        v = vfunction(x).view(points, points).numpy()
    names = system.state_names
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(4.6, 3.6))
        ax.grid(False)
        mesh = ax.pcolormesh(a.numpy(), b.numpy(), v.T, shading="auto", cmap="magma")
        fig.colorbar(mesh, ax=ax, label="V̂(x)")
        c0, c1 = vfunction.partition.cores[d0].numpy(), vfunction.partition.cores[d1].numpy()
        cc0, cc1 = np.meshgrid(c0, c1, indexing="ij")
        ax.plot(cc0.ravel(), cc1.ravel(), ",", color="white", alpha=0.5)
        ax.plot(system.goal[d0], system.goal[d1], marker="*", color="cyan", ms=10, ls="none")
        ax.set_xlabel(_label(names[d0]))
        ax.set_ylabel(_label(names[d1]))
        others = [names[d] for d in range(system.state_dim) if d not in (d0, d1)]
        ax.set_title(
            (title or system.name)
            + (f" ({', '.join(map(_label, others))} at the goal)" if others else "")
        )
    return fig


def convergence(vfunctions: Mapping[str, VFunction]) -> plt.Figure:
    """V-iteration residual ‖V_{l+1} − V_l‖∞ per sweep (log scale), ε dashed, per system."""
    colors = sns.color_palette("dark", max(len(vfunctions), 1))
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        for k, (name, vf) in enumerate(vfunctions.items()):
            res = np.asarray(vf.residuals, dtype=float)
            ax.semilogy(
                np.arange(1, len(res) + 1),
                res,
                color=colors[k],
                lw=1.2,
                label=f"{name} ({vf.iterations} sweeps)",
            )
            ax.axhline(vf.epsilon, color=colors[k], ls="--", lw=0.8, alpha=0.7)
        ax.set_xlabel("sweep l")
        ax.set_ylabel(r"$\|V_{l+1} - V_l\|_\infty$")
        ax.set_title("Fuzzy V-iteration convergence (dashed: ε)")
        ax.legend()
    return fig


def _panels(systems: Sequence[str], width: float, height: float):
    """A row of one panel per system (``width`` each): the figure and (axis, system) pairs."""
    k = len(systems)
    fig, axes = plt.subplots(1, k, figsize=(width * k, height), squeeze=False)
    return fig, zip(axes[0], systems, strict=True)


@contextlib.contextmanager
def _seeded_global_rng(seed: int):
    """np.random's global state seeded inside the block and restored after it: a figure
    drawn with global randomness is the same in every render."""
    # the legacy global API on purpose: it is what seaborn draws from
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def distributions(
    episodes: pd.DataFrame, systems: Sequence[str], methods: Sequence[str], colors
) -> plt.Figure:
    """Average reward per episode, per method: box plots with the episodes as points."""
    with plt.rc_context(STYLE):
        fig, panels = _panels(systems, 3.6, 0.42 * len(methods) + 1.4)
        for ax, system in panels:
            data = episodes[episodes["system"] == system]
            order = [m for m in methods if m in set(data["method"])]
            pal = {m: colors[m] for m in order}
            common = {"data": data, "x": "avg_reward", "y": "method", "order": order}
            common |= {"hue": "method", "palette": pal, "ax": ax, "legend": False}
            sns.boxplot(**common, fliersize=0, width=0.6, boxprops={"alpha": 0.45})
            with _seeded_global_rng(0):  # seaborn jitters with np.random's global state
                sns.stripplot(**common, size=3, jitter=0.2, alpha=0.8)
            ax.set_title(system)
            ax.set_xlabel("average reward per episode")
            ax.set_ylabel("")
        fig.tight_layout()
    return fig


def dodge(x: np.ndarray, step: float = 0.07) -> np.ndarray:
    """Positive ``x`` with each group of equal values spread side by side on a log axis:
    ``k`` equal values move to ``x * 10**(step * (i - (k - 1) / 2))``, ``i = 0 .. k-1``."""
    x = np.asarray(x, dtype=float)
    out = x.copy()
    for value in np.unique(x):
        idx = np.flatnonzero(x == value)
        if idx.size > 1 and value > 0:
            out[idx] = value * 10.0 ** (step * (np.arange(idx.size) - (idx.size - 1) / 2))
    return out


def log_ticks(axis, low: float, high: float) -> None:
    """Labelled ticks of a log axis over [low, high]: at 1, 2, 5 x 10^k - or finer (1, 1.5, 2,
    3, 5, 7) over less than 1.5 decades, only powers of 10 over more than 3 - as plain numbers
    (``20``, ``100000``)."""
    decades = np.log10(high / low)
    subs = (1.0,) if decades > 3 else (1.0, 2.0, 5.0) if decades >= 1.5 else (1, 1.5, 2, 3, 5, 7)
    axis.set_major_locator(matplotlib.ticker.LogLocator(base=10, subs=subs))
    axis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def cost_vs_return(
    summary: pd.DataFrame, systems: Sequence[str], methods: Sequence[str], colors
) -> plt.Figure:
    """Mean average reward (95 % CI) against model evaluations per decision (log x).

    Methods with the same evaluations per decision are dodged side by side (:func:`dodge`), each
    with its own marker, so that none hides another; the x axis is labelled with several
    ticks however narrow its range (:func:`log_ticks`)."""
    with plt.rc_context(STYLE):
        fig, panels = _panels(systems, 3.8, 3.3)
        for ax, system in panels:
            rows = summary[summary["system"] == system].set_index("method")
            shown = [m for m in methods if m in rows.index]
            xs = dodge(rows.loc[shown, "evals_per_decision"].to_numpy(float))
            for j, method in enumerate(shown):
                r = rows.loc[method]
                y = r["mean_avg_reward"]
                err = [[y - r["mean_ci_low"]], [r["mean_ci_high"] - y]]
                ax.errorbar(
                    xs[j],
                    y,
                    yerr=np.abs(err),
                    fmt=MARKERS[j % len(MARKERS)],
                    color=colors[method],
                    ms=6,
                    capsize=2,
                    mec="black",
                    mew=0.5,
                    label=method,
                )
            ax.set_xscale("log")
            evals = rows["evals_per_decision"].to_numpy(float)
            if evals.size and np.all(evals > 0):
                ax.set_xlim(evals.min() / 2, evals.max() * 2)
                log_ticks(ax.xaxis, evals.min() / 2, evals.max() * 2)
            ax.set_title(system)
            ax.set_xlabel("model evaluations per decision")
            ax.set_ylabel("mean average reward")
        handles, labels = fig.axes[0].get_legend_handles_labels()
        ncol = max(min(len(labels), 8), 1)
        fig.legend(handles, labels, loc="lower center", ncol=ncol, bbox_to_anchor=(0.5, 0.0))
        # the legend's rows get their own band below the axes (about 0.25 in a row at
        # fontsize 8), so that it never covers the x labels
        rows = -(-len(labels) // ncol)
        band = min(0.5, (0.25 * rows + 0.1) / fig.get_figheight())
        fig.tight_layout(rect=(0.0, band, 1.0, 1.0))
    return fig
