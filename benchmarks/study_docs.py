"""A study's page material from its finished run: one data file and down-sized figures.

Reads a run's tables (``results/<run>/summary.csv``, ``regret_summary.csv``,
``episodes.csv``, ``gym_eval.csv``) and its report's figures (``reports/<run>/figures/``),
and writes, for the study's page under ``docs/studies/``:

- ``docs/data/study_<study>.json``: a :mod:`pdtorch.measured` data file of the study's
  table, computed from the run's tables (the page renders it between its table markers);
- ``docs/studies/figures/<study>_<figure>.png``: the report's figures, down-sized (at most
  900 px wide, 256 colours) so that the repository stays small.

::

    python benchmarks/study_docs.py resolution          # results/resolution, reports/resolution
    python benchmarks/study_docs.py gymnasium --run paper
    python benchmarks/study_docs.py critic-improvement  # the smoothness run's pendulum entries

The machine recorded is the one this script runs on; run it on the machine that made the run
(the data file's note names the run's own start and end from its ``environment.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import pandas as pd
import yaml
from PIL import Image
from regret_table import regret_table  # benchmarks/, the script's own directory

from pdtorch import measured
from pdtorch.config import critic_label
from pdtorch.io import atomic_write
from pdtorch.report import action_scaling

ROOT = Path(__file__).resolve().parent.parent
MAX_WIDTH = 900
SUMMARY_COLUMNS = [
    "system",
    "vfunction",
    "method",
    "mean avg reward",
    "CI low",
    "CI high",
    "ss error",
    "chattering",
    "success",
    "evals / decision",
]
SUMMARY_FORMATS = {
    "mean avg reward": ".4f",
    "CI low": ".4f",
    "CI high": ".4f",
    "ss error": ".4f",
    "chattering": ".4f",
    "success": ".2f",
    "evals / decision": ".0f",
}


@dataclasses.dataclass
class Study:
    """What a study's page shows: the run it reads, its table and the report figures."""

    run: str
    title: str
    table: Callable[[Path, dict], tuple[list[str], list[list], dict[str, str]]]
    figures: list[str]  # stems of reports/<run>/figures/<stem>.png
    # figures the report does not draw: (results, config) -> {stem: matplotlib figure}
    draw: Callable[[Path, dict], dict] | None = None


def summary_rows(
    results: Path,
    *,
    systems: list[str] | None = None,
    vfunctions: list[str] | None = None,
    methods: list[str] | None = None,
) -> tuple[list[str], list[list], dict[str, str]]:
    """summary.csv's rows (in its order), filtered: the metrics every study page compares."""
    s = pd.read_csv(results / "summary.csv")
    if systems is not None:
        s = s[s["system"].isin(systems)]
    if vfunctions is not None:
        s = s[s["vfunction"].isin(vfunctions)]
    if methods is not None:
        s = s[s["method"].isin(methods)]
    if s.empty:
        raise SystemExit(f"{results / 'summary.csv'}: no rows for the study's systems {systems}")
    rows = [
        [r.system, r.vfunction, r.method, r.mean_avg_reward, r.mean_ci_low, r.mean_ci_high,
         r.mean_ss_error, r.mean_chattering, r.success_rate, r.evals_per_decision]
        for r in s.itertuples()
    ]  # fmt: skip
    return SUMMARY_COLUMNS, rows, SUMMARY_FORMATS


def block_entries(config: dict, block: str, study: str | None = None) -> list[str]:
    """The system entries a config's study block (``resolution``, ``smoothness``,
    ``action_scaling``) names, in its order: of every study, or of ``study`` alone."""
    out: list[str] = []
    for name, entries in (config.get(block) or {}).items():
        if study is None or name == study:
            out += list(entries)  # a list of entries, or a mapping entry -> label
    return out


def resolution_table(results: Path, config: dict):
    from pdtorch import config as cfg

    levels = block_entries(config, "resolution")
    cores = {e: cfg.build_partition(config, e).num_cores for e in levels}
    study = {e: i for i, entries in enumerate(config["resolution"].values()) for e in entries}
    columns, rows, formats = summary_rows(results, systems=levels, vfunctions=["multilinear"])
    rows = sorted(rows, key=lambda r: (study[r[0]], r[2], cores[r[0]]))
    return (
        ["system", "cores", *columns[2:]],
        [[r[0], cores[r[0]], *r[2:]] for r in rows],
        formats,
    )


def _smoothness_rows(results: Path, config: dict, model: str, methods: list[str]):
    """The report's smoothness-study table of ``model``'s entries (pdtorch.report.smoothness):
    per configuration and method the results, the gain error with its CI, V̂ / LQR at the
    gain ball's edge."""
    from pdtorch.report import smoothness
    from pdtorch.report.inputs import every_representation, load_inputs

    inputs = load_inputs(results / "config.yaml", results)
    summary = every_representation(inputs, "summary")
    table = smoothness.study_table(inputs, summary, config["smoothness"][model])
    table = table[table["method"].isin(methods)]
    rows = [
        [r.grid, r.critic, r.representation, r.method, r.success_rate, r.ss_error,
         r.chattering, r.gain_error, r.gain_ci_low, r.gain_ci_high, r.v_ratio_edge,
         r.evals_per_decision]
        for r in table.itertuples()
    ]  # fmt: skip
    columns = [
        "grid",
        "critic",
        "vfunction",
        "method",
        "success",
        "ss error",
        "chattering",
        "gain error",
        "CI low",
        "CI high",
        "V̂ / LQR at edge",
        "evals / decision",
    ]
    formats = {c: ".4f" for c in ("ss error", "chattering")}
    formats |= {c: ".3f" for c in ("gain error", "CI low", "CI high")}
    formats |= {"success": ".2f", "V̂ / LQR at edge": ".1f", "evals / decision": ".0f"}
    return columns, [[None if pd.isna(v) else v for v in row] for row in rows], formats


def resolution_cost_table(results: Path, config: dict):
    """Per level: the sample and viterate jobs' wall time, CPU time and peak RSS (their
    Snakemake benchmark files), the V-iteration's backups and sweeps (viteration.json)."""
    from pdtorch import config as cfg

    rows = []
    for entry in block_entries(config, "resolution"):
        row = [entry, cfg.build_partition(config, entry).num_cores]
        for stage in ("sample", "viterate"):
            bench = pd.read_csv(results / "benchmarks" / stage / f"{entry}.tsv", sep="\t")
            row += [float(bench["s"].iloc[0]), float(bench["max_rss"].iloc[0]) / 1024]
        info = json.loads((results / entry / "viteration.json").read_text())
        row += [info["iterations"], info.get("evaluation_sweeps", 0)]
        rows.append(row)
    columns = [
        "system",
        "cores",
        "sample s",
        "sample peak RSS GiB",
        "viterate s",
        "viterate peak RSS GiB",
        "full backups",
        "evaluation sweeps",
    ]
    formats = {c: ".1f" for c in ("sample s", "viterate s")}
    formats |= {c: ".2f" for c in ("sample peak RSS GiB", "viterate peak RSS GiB")}
    return columns, rows, formats


def smoothness_table(results: Path, config: dict):
    methods = ["discrete", "fine_grid", "chebyshev", "chebyshev_refined"]
    return _smoothness_rows(results, config, "double_pendulum", methods)


def critic_table(results: Path, config: dict):
    methods = ["discrete", "fine_grid", "chebyshev", "chebyshev_refined", "gradient"]
    columns, rows, formats = _smoothness_rows(results, config, "pendulum", methods)
    return columns, [r for r in rows if r[0] == "paper"], formats


def gym_table(results: Path, config: dict):
    g = pd.read_csv(results / "gym_eval.csv")
    rows = [
        [r.env_id, r.method, r.episodes, r.mean_return, r.ci_low, r.ci_high, r.std_return]
        for r in g.itertuples()
    ]  # fmt: skip
    columns = ["environment", "method", "episodes", "mean return", "CI low", "CI high", "std"]
    return columns, rows, {c: ".2f" for c in columns[3:]}


def action_metric_table(results: Path, config: dict):
    """Per m and method: summary.csv's metrics on the multilinear V̂ (actions.yaml has no
    reference, and its regret against the best method is vacuous: see the optimality page)."""
    levels = block_entries(config, "action_scaling")
    dims = action_scaling.level_dims(config, levels)
    columns, rows, formats = summary_rows(results, systems=levels, vfunctions=["multilinear"])
    rows = sorted(rows, key=lambda r: (dims[r[0]], levels.index(r[0])))
    return (
        ["m", *columns[2:]],
        [[dims[r[0]], *r[2:]] for r in rows],
        formats
        | {
            "mean avg reward": ".3e",
            "CI low": ".3e",
            "CI high": ".3e",
        },
    )


def action_regret_table(results: Path, config: dict):
    """Per m and method: regret against the reference optimum (m <= 2) or the best method,
    as the report's action-dimension section computes it (one seeded bootstrap)."""
    levels = block_entries(config, "action_scaling")
    episodes = pd.read_csv(results / "episodes.csv")
    episodes = episodes[episodes["vfunction"] == "multilinear"]
    regret_path = results / "regret_summary.csv"
    regret = pd.read_csv(regret_path) if regret_path.is_file() else None
    dims = action_scaling.level_dims(config, levels)
    stats = config.get("stats") or {}
    rows = action_scaling.regret_rows(
        regret,
        episodes,
        levels,
        dims,
        seed=int(config["seed"]),
        confidence=float(stats.get("confidence", 0.95)),
        resamples=int(stats.get("resamples", 2000)),
    )
    reward = episodes.groupby(["system", "method"])["avg_reward"].mean()
    out = [
        [r["m"], r["method"], r["yardstick"], r["regret"], r["ci_low"], r["ci_high"],
         100 * r["relative"], 100 * r["closed"], r["evals"], reward[(r["level"], r["method"])]]
        for r in rows
    ]  # fmt: skip
    columns = [
        "m",
        "method",
        "yardstick",
        "mean regret",
        "CI low",
        "CI high",
        "regret % of |J|",
        "discrete's regret closed %",
        "evals / decision",
        "mean avg reward",
    ]
    formats = {c: ".4f" for c in ("mean regret", "CI low", "CI high", "mean avg reward")}
    formats |= {"regret % of |J|": ".2f", "discrete's regret closed %": ".1f"}
    formats["evals / decision"] = ".0f"
    return columns, out, formats


def levers_table(results: Path, config: dict):
    """The pendulum's regret per lever, best first: critic (the V-iteration fixed point, or
    improved by rounds of per-core continuous actions), V-function representation and method
    (regret_table.py's table with the critic in place of the system)."""
    columns, rows, formats = regret_table(pd.read_csv(results / "regret_summary.csv"))
    rows = sorted(
        ([critic_label(config, r[0]), *r[1:]] for r in rows), key=lambda r: r[6]
    )  # regret % of J_ref
    return ["critic", *columns[1:]], rows, formats


def critic_figure(results: Path, config: dict) -> dict:
    """V̂ of the pendulum's two paper-grid critics through the goal (θ̇ = 0 and θ = 0),
    against the discounted LQR value −dxᵀ P dx: where the improvement moves V̂."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import torch

    import pdtorch
    from pdtorch import lqr, plan

    entries = [e for e in block_entries(config, "smoothness", "pendulum") if "paper" in e]
    # the critic each entry's multilinear jobs read: the improved one where it has one
    layout = plan.Layout(results, results.parent.parent / "reports" / results.name)
    critics = {e: pdtorch.load_vfunction(plan.critic(config, layout, e)) for e in entries}
    system = critics[entries[0]].system
    solution, _ = lqr.system_lqr(system)
    ball = config["systems"][entries[0]]["gain"]["ball"]  # the same ball on every entry
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for d, ax in enumerate(axes):
        x = lqr.goal_state(system).repeat(201, 1)
        x[:, d] = x[:, d] + torch.linspace(-3 * ball[d], 3 * ball[d], 201, dtype=x.dtype)
        for entry, vf in critics.items():
            with torch.no_grad():
                v = vf(x).double().numpy()
            ax.plot(x[:, d].numpy(), v, label=f"{entry} ({critic_label(config, entry)})")
        dx = lqr.state_deviation(system, x).double().numpy()
        ax.plot(x[:, d].numpy(), solution.value(dx), "k--", label="discounted LQR")
        for edge in (-ball[d], ball[d]):
            ax.axvline(edge, color="0.8", lw=0.8)
        ax.set_xlabel(system.state_names[d] + " (the other state at the goal)")
        ax.set_ylabel("V̂")
    axes[0].legend(fontsize=7, loc="lower center")
    fig.suptitle("pendulum: V̂ through the goal; grey lines: the gain ball", fontsize=9)
    fig.tight_layout()
    return {"vhat_through_goal": fig}


STUDIES = {
    "resolution": Study(
        "resolution",
        "the resolution study: every metric per level (multilinear V̂)",
        resolution_table,
        ["convergence_pendulum", "convergence_double_pendulum"],
    ),
    "resolution-cost": Study(
        "resolution",
        "the resolution study: each level's sampling and V-iteration cost",
        resolution_cost_table,
        [],
    ),
    "smoothness": Study(
        "smoothness",
        "the smoothness study: the double pendulum's configurations",
        smoothness_table,
        ["lqr_gain_error"],
    ),
    "critic-improvement": Study(
        "smoothness",
        "the discrete-action V̂ against the improved one (the smoothness run's pendulum)",
        critic_table,
        [],
        critic_figure,
    ),
    "actions": Study(
        "actions",
        "the action-dimension study on actions.yaml's magman task",
        action_metric_table,
        ["action_scaling_results_magman", "action_scaling_cost_magman"],
    ),
    "magman": Study(
        "magman",
        "the action-dimension study on magman.yaml's task (absolute reward, action cost)",
        action_regret_table,
        ["action_scaling_results_magman", "action_scaling_cost_magman"],
    ),
    "levers": Study(
        "smoothness",
        "the pendulum's regret per lever, best first (the smoothness run's paper-grid entries)",
        levers_table,
        [],
    ),
    "gymnasium": Study(
        "paper",
        "the derived policies in Gymnasium's own environments (the paper run)",
        gym_table,
        ["vslice_gym_pendulum", "vslice_gym_mountain_car"],
    ),
}


def downsize(source: Path | BinaryIO, target: Path) -> Path:
    """A smaller copy of a figure (a PNG file or stream): at most MAX_WIDTH px wide, a
    256-colour palette, written atomically."""
    with Image.open(source) as image:
        image = image.convert("RGB")
        if image.width > MAX_WIDTH:
            height = round(image.height * MAX_WIDTH / image.width)
            image = image.resize((MAX_WIDTH, height), Image.Resampling.LANCZOS)
        image = image.quantize(colors=256, method=Image.Quantize.MEDIANCUT)
        target.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(target, lambda tmp: image.save(tmp, format="PNG", optimize=True))
    return target


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", choices=sorted(STUDIES))
    p.add_argument("--run", help="the run's name (default: the study's own run)")
    p.add_argument("--root", type=Path, default=Path("."), help="where results/ and reports/ are")
    p.add_argument("--docs", type=Path, default=ROOT / "docs", help="the docs directory")
    args = p.parse_args(argv)
    load = measured.loadavg()
    study = STUDIES[args.study]
    run = args.run or study.run
    results, reports = args.root / "results" / run, args.root / "reports" / run
    config = yaml.safe_load((results / "config.yaml").read_text())
    columns, rows, formats = study.table(results, config)
    figures = []
    for stem in study.figures:
        source = reports / "figures" / f"{stem}.png"
        if not source.is_file():
            raise SystemExit(f"{source} does not exist: run the study's report first")
        target = args.docs / "studies" / "figures" / f"{args.study}_{stem}.png"
        figures.append(downsize(source, target).relative_to(args.docs).as_posix())
    for stem, fig in (study.draw(results, config) if study.draw else {}).items():
        import matplotlib.pyplot as plt

        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=110)
        plt.close(fig)
        target = args.docs / "studies" / "figures" / f"{args.study}_{stem}.png"
        figures.append(downsize(png, target).relative_to(args.docs).as_posix())
    environment = json.loads((results / "environment.json").read_text())
    note = (
        f"From the run `{run}` (code {environment['code_hash'][:12]}, started "
        f"{environment['started']}, finished {environment.get('finished')})"
        + ("; figures: " + ", ".join(f"`{f}`" for f in figures) if figures else "")
        + "."
    )
    out = args.docs / "data" / f"study_{args.study}.json"
    command = f"python benchmarks/study_docs.py {args.study}" + (
        f" --run {args.run}" if args.run else ""
    )
    measured.write(
        out,
        title=study.title,
        command=command,
        columns=columns,
        rows=[[_plain(v) for v in row] for row in rows],
        load_before=load,
        formats=formats,
        notes=note,
    )
    print(f"wrote {out} ({len(rows)} rows) and {len(figures)} figures")


def _plain(value):
    """A JSON-able cell: numpy scalars as Python numbers."""
    return value.item() if hasattr(value, "item") else value


if __name__ == "__main__":
    main()
