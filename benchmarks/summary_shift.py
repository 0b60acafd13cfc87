"""How far two runs' summary means moved, in units of their confidence intervals.

    python benchmarks/summary_shift.py results/paper /tmp/before/results/paper \
        [--reports reports/paper/report.html /tmp/before/reports/paper/report.html]

For every (system, method, vfunction) row of both ``summary.csv`` tables: the change of
``mean_avg_reward`` divided by the half-width of the second run's bootstrap CI, and the same
for the IQM; rows above ``--limit`` (default 0.1) are listed. With ``--reports`` the claims'
verdicts of the two reports are compared too (in order). Exit status 0 when no row moved by
more than the limit and every verdict agrees, 1 otherwise.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import pandas as pd

KEY = ["system", "method", "vfunction"]
VERDICT = re.compile(r'class="verdict">([^<]*)<')


def shifts(a: Path, b: Path) -> pd.DataFrame:
    """Per row: the means of both runs and their shift in half-widths of ``b``'s CI."""
    sa, sb = (pd.read_csv(p / "summary.csv") for p in (a, b))
    both = sa.merge(sb, on=KEY, suffixes=("", "_ref"), how="outer", indicator=True)
    missing = both[both["_merge"] != "both"]
    if len(missing):
        raise SystemExit(f"rows in one summary only: {missing[KEY].to_dict('records')}")
    out = both[KEY].copy()
    for stat, low, high in [
        ("mean_avg_reward", "mean_ci_low", "mean_ci_high"),
        ("iqm_avg_reward", "iqm_ci_low", "iqm_ci_high"),
    ]:
        half = (both[f"{high}_ref"] - both[f"{low}_ref"]) / 2
        out[stat] = both[stat]
        out[f"{stat}_ref"] = both[f"{stat}_ref"]
        out[f"{stat}_shift"] = (both[stat] - both[f"{stat}_ref"]).abs() / half
    return out


def verdicts(report: Path) -> list[str]:
    """The claims' verdicts of a report, in the order they appear."""
    return VERDICT.findall(report.read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="a results directory, e.g. results/paper")
    parser.add_argument("b", type=Path, help="the reference results directory")
    parser.add_argument("--limit", type=float, default=0.1, help="in CI half-widths")
    parser.add_argument("--reports", type=Path, nargs=2, metavar=("A", "B"))
    args = parser.parse_args(argv)
    table = shifts(args.a, args.b)
    worst = table[["mean_avg_reward_shift", "iqm_avg_reward_shift"]].max(axis=1)
    order = worst.sort_values(ascending=False).index
    print(f"{len(table)} rows; largest shifts (in half-widths of the reference's CI):")
    cols = KEY + ["mean_avg_reward", "mean_avg_reward_ref", "mean_avg_reward_shift"]
    print(table.loc[order[:10], cols + ["iqm_avg_reward_shift"]].to_string(index=False))
    moved = table.loc[worst > args.limit, KEY]
    ok = moved.empty
    print(f"rows above {args.limit}: {len(moved)}" + ("" if ok else f"\n{moved.to_string()}"))
    print(
        f"unchanged means: {(table['mean_avg_reward'] == table['mean_avg_reward_ref']).sum()}"
        f" of {len(table)} bit for bit"
    )
    if args.reports:
        va, vb = (verdicts(r) for r in args.reports)
        same = va == vb
        ok = ok and same
        print(f"verdicts: {len(va)} and {len(vb)}, " + ("all equal" if same else "DIFFER"))
        if not same:
            for i, (x, y) in enumerate(zip(va, vb, strict=False)):
                if x != y:
                    print(f"  #{i}: {x!r} vs {y!r}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
