"""The self-contained HTML report of a run (``pdtorch report``).

:func:`pdtorch.report.render.build` loads a run's tables and artifacts
(:mod:`pdtorch.report.inputs`) and renders ``templates/report.html`` with jinja2
(:mod:`pdtorch.report.render`); the figures (:mod:`pdtorch.report.figures`, drawn by
:mod:`pdtorch.report.plots`) are embedded as base64 PNG, the tables are made by
:mod:`pdtorch.report.tables` and the claims of the paper checked in
:mod:`pdtorch.report.claims`.
"""

from __future__ import annotations

import argparse
import logging

log = logging.getLogger("pdtorch.report")


def cmd_report(args: argparse.Namespace) -> None:
    from .render import build

    out = build(args.config, args.results, args.out, args.figures)
    log.info("wrote %s", out)


def register_cli(sub, stage) -> None:
    """Add ``pdtorch report`` to the command line."""
    p = stage("report", cmd_report, "render the self-contained HTML report of a run")
    p.add_argument(
        "--results",
        required=True,
        help="the run's results directory (results/<run>: summary.csv, tests.csv, episodes.csv, "
        "<system>/vfunction.pt, <system>/eval/<method>.npz, benchmarks/)",
    )
    p.add_argument("--out", required=True, help="HTML file to write (reports/<run>/report.html)")
    p.add_argument("--figures", help="also write every figure as a PNG into this directory")
