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

    check_episodes_plan(args.config, args.results)
    out = build(args.config, args.results, args.out, args.figures)
    log.info("wrote %s", out)


def check_episodes_plan(config_path: str, results: str) -> None:
    """Refuse an ``episodes.csv`` that is not the config's plan (see :mod:`pdtorch.coverage`);
    a missing one is left to the builder's own message."""
    from pathlib import Path

    import pandas as pd

    from .. import config as cfg
    from ..coverage import check_plan
    from ..errors import InputError
    from ..io import remade_by, wrong

    path = Path(results) / "episodes.csv"
    if not path.is_file() or not path.read_bytes().endswith(b"\n"):
        return  # missing or cut off: the builder's table check names it (and moves it aside)
    columns = ["system", "vfunction", "method", "initial_state"]
    try:
        episodes = pd.read_csv(path, usecols=columns)
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return  # not an episode table at all: the builder names what is wrong with it
    try:
        check_plan(
            cfg.load(config_path),
            episodes,
            what=f"the episodes of {path}",
            remedy="it is remade from every table of the run by rule stats",
        )
    except InputError as exc:
        # in a workflow job the table is moved aside (<path>.rejected), so that a plain rerun
        # remakes it from the evaluate tables instead of failing the same way
        raise wrong(path, str(exc), remade_by("episodes", "stats")) from None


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
