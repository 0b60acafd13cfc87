"""One markdown table of a finished run: system x representation x method.

``python benchmarks/results_table.py results/paper [--methods discrete,fine_grid,...]``
joins ``summary.csv`` (mean average reward with its CI, success, ss error, chattering,
evaluations per decision) with the gain tables ``<system>/gain/<rep>.csv`` (the gain error
against the LQR optimum, where the system has an anchor) and prints it, rows in the run's
order. Nothing is computed here that the run did not write.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def results_table(results: Path, methods: list[str] | None = None) -> pd.DataFrame:
    summary = pd.read_csv(results / "summary.csv")
    gains = [pd.read_csv(p) for p in sorted(results.glob("*/gain/*.csv"))]
    if gains:
        gain = pd.concat(gains)[["system", "vfunction", "method", "gain_error"]]
        summary = summary.merge(gain, on=["system", "vfunction", "method"], how="left")
    else:
        summary["gain_error"] = float("nan")
    if methods:
        summary = summary[summary["method"].isin(methods)]
    return pd.DataFrame(
        {
            "system": summary["system"],
            "V̂": summary["vfunction"],
            "method": summary["method"],
            "mean avg reward [95 % CI]": [
                f"{m:.4f} [{lo:.4f}, {hi:.4f}]"
                for m, lo, hi in zip(
                    summary["mean_avg_reward"],
                    summary["mean_ci_low"],
                    summary["mean_ci_high"],
                    strict=True,
                )
            ],
            "success": (100 * summary["success_rate"]).map("{:.0f} %".format),
            "ss error": summary["mean_ss_error"].map("{:.3g}".format),
            "chattering": summary["mean_chattering"].map("{:.3g}".format),
            "evals": summary["evals_per_decision"].map("{:.0f}".format),
            "gain error": summary["gain_error"].map(lambda v: "–" if pd.isna(v) else f"{v:.3f}"),
        }
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("results", type=Path)
    parser.add_argument("--methods", default=None, help="comma-separated; default: all")
    args = parser.parse_args()
    methods = args.methods.split(",") if args.methods else None
    print(results_table(args.results, methods).to_markdown(index=False))


if __name__ == "__main__":
    main()
