"""A run's regret against the reference optimum, and the reference's cost, as data files.

Reads ``results/<run>/regret_summary.csv`` and every ``<system>/reference.json`` (rules
``regret`` and ``reference``) and the reference jobs' Snakemake benchmarks, and writes two
``pdtorch.measured`` data files for the docs: the regret of every method per system and
representation (mean with CI, share of |J_ref|, share of discrete's regret closed,
evaluations per decision), and per referenced system the two resolutions, their difference and
the stage's cost::

    nice python benchmarks/regret_table.py --results results/paper \\
        --out-regret docs/data/regret_paper.json --out-cost docs/data/reference_paper.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from pdtorch import measured

REGRET_COLUMNS = [
    "system",
    "vfunction",
    "method",
    "mean regret",
    "CI low",
    "CI high",
    "regret % of J_ref",
    "discrete's regret closed %",
    "evals / decision",
    "resolved",
]
REGRET_FORMATS = {
    "mean regret": ".3f",
    "CI low": ".3f",
    "CI high": ".3f",
    "regret % of J_ref": ".2f",
    "discrete's regret closed %": ".1f",
}


def regret_table(summary: pd.DataFrame) -> tuple[list[str], list[list], dict[str, str]]:
    """The docs' regret table of a run's ``regret_summary.csv``: one row per system,
    V-function and method, in the table's order (shares in %)."""
    rows = [
        [r.system, r.vfunction, r.method, r.mean_regret, r.regret_ci_low, r.regret_ci_high,
         100 * r.relative_regret, 100 * r.closed_fraction, int(r.evals_per_decision),
         "yes" if r.resolved else "no"]
        for r in summary.itertuples()
    ]  # fmt: skip
    return list(REGRET_COLUMNS), rows, dict(REGRET_FORMATS)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", required=True, help="a run's results directory")
    p.add_argument("--out-regret", required=True, help="data file of the regret table")
    p.add_argument("--out-cost", required=True, help="data file of the reference's cost")
    args = p.parse_args(argv)
    load = measured.loadavg()
    results = Path(args.results)
    command = (
        f"python benchmarks/regret_table.py --results {args.results} "
        f"--out-regret {args.out_regret} --out-cost {args.out_cost}"
    )
    summary = pd.read_csv(results / "regret_summary.csv")
    columns, rows, formats = regret_table(summary)
    measured.write(
        args.out_regret,
        title=f"regret against the reference optimum ({results.name} run)",
        command=command,
        columns=columns,
        rows=rows,
        load_before=load,
        formats=formats,
    )
    cost = []
    for system in sorted(summary["system"].unique()):
        info = json.loads((results / system / "reference.json").read_text())
        bench = results / "benchmarks" / "reference" / f"{system}.tsv"
        cpu = float(pd.read_csv(bench, sep="\t")["cpu_time"].iloc[0]) if bench.exists() else None
        a, b = info["resolutions"]
        cost.append(
            [system, f"x{a['factor']}, {a['action_points']}: {a['mean_discounted_return']:.6g}",
             f"x{b['factor']}, {b['action_points']}: {b['mean_discounted_return']:.6g}",
             100 * info["relative_difference"], 100 * info["tolerance"], info["seconds"], cpu,
             info["peak_rss_bytes"] / 2**30]
        )  # fmt: skip
    measured.write(
        args.out_cost,
        title=f"the reference optimum's resolutions and cost ({results.name} run)",
        command=command,
        columns=[
            "system",
            "check: mean return",
            "reference: mean return",
            "difference %",
            "tolerance %",
            "wall s",
            "CPU s",
            "peak RSS GiB",
        ],  # fmt: skip
        rows=cost,
        load_before=load,
        formats={
            "difference %": ".3f",
            "tolerance %": ".2f",
            "wall s": ".0f",
            "CPU s": ".0f",
            "peak RSS GiB": ".2f",
        },  # fmt: skip
    )


if __name__ == "__main__":
    main()
