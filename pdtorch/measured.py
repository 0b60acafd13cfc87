"""Measured numbers as data: the files a measuring script writes, and the tables made from them.

A script that measures something writes one JSON data file with :func:`write` — its columns
and rows, and what they were measured on (the machine's CPU model and cores, its load before
and after, the date, the code's commit and whether the tree was dirty). A documentation page
shows it between two markers::

    <!-- table: data/startup.json -->
    ...the table, written by `python -m pdtorch.measured docs`...
    <!-- end table -->

:func:`render_page` rewrites every such block from its data file, so the page and the data
cannot disagree (``python -m pdtorch.measured --check docs`` fails when they do; the docs'
test runs it, and the site's build renders the same blocks).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import InputError
from .io import atomic_write_text

FORMAT = "pdtorch.measured/1"
# a marker on a line of its own, indented as the table goes (e.g. inside a list item)
MARKER = re.compile(
    r"^(?P<indent>[ \t]*)(?P<open><!-- table: (?P<path>[^ ]+?) -->\n)(?P<body>.*?)"
    r"(?P<close>^(?P=indent)<!-- end table -->)",
    flags=re.S | re.M,
)


def machine() -> dict[str, Any]:
    """The CPU model, logical cores and physical memory of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory_gib = None
    if hasattr(os, "sysconf") and "SC_PHYS_PAGES" in os.sysconf_names:
        memory_gib = round(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**30, 1)
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": memory_gib}


def code_version(root: Path | None = None) -> dict[str, Any]:
    """The git commit of ``root`` (default: this checkout) and whether its tree is dirty."""
    root = root or Path(__file__).resolve().parent.parent

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "--short=12", "HEAD")
        # the docs are not code: the data files a script writes must not make it "dirty"
        dirty = bool(git("status", "--porcelain", "--untracked-files=no", "--", ":!docs"))
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": dirty}


def loadavg() -> list[float]:
    """The 1-, 5- and 15-minute load averages."""
    return [round(x, 2) for x in os.getloadavg()]


def write(
    path: str | Path,
    *,
    title: str,
    command: str,
    columns: Sequence[str],
    rows: Sequence[Sequence[Any]],
    load_before: Sequence[float],
    formats: dict[str, str] | None = None,
    notes: str = "",
) -> Path:
    """Write one data file (atomically): the rows measured by ``command``, and where.

    ``formats`` maps a column to a format spec (``".2f"``) used when the table is rendered;
    ``load_before`` is :func:`loadavg` taken before measuring (the load after is taken here).
    """
    for row in rows:
        if len(row) != len(columns):
            raise ValueError(f"row {list(row)} has {len(row)} cells for {len(columns)} columns")
    unknown = set(formats or {}) - set(columns)
    if unknown:
        raise ValueError(f"formats name columns that do not exist: {sorted(unknown)}")
    data = {
        "format": FORMAT,
        "title": title,
        "command": command,
        "machine": machine(),
        "load": {"before": list(load_before), "after": loadavg()},
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "code": code_version(),
        "columns": list(columns),
        "formats": dict(formats or {}),
        "rows": [list(row) for row in rows],
        "notes": notes,
    }
    path = Path(path)
    atomic_write_text(path, json.dumps(data, indent=1, ensure_ascii=False) + "\n")
    return path


def read(path: str | Path) -> dict[str, Any]:
    """A data file, checked: one line naming the file and what is wrong otherwise."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"measured data file {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"measured data file {path} is not JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(f"measured data file {path} is not a {FORMAT} file")
    return data


def cells(data: dict[str, Any]) -> list[list[str]]:
    """The table's cells as the page shows them (each column in its format)."""
    formats = data.get("formats", {})
    specs = [formats.get(column, "") for column in data["columns"]]
    return [
        [_cell(value, spec) for value, spec in zip(row, specs, strict=True)] for row in data["rows"]
    ]


def _cell(value: Any, spec: str) -> str:
    if value is None:
        return "—"
    if spec and isinstance(value, int | float) and not isinstance(value, bool):
        return format(value, spec)
    return str(value).replace("|", "\\|")


def provenance(data: dict[str, Any]) -> str:
    """One line: the command, the machine, its load, the date and the code."""
    m, load, code = data["machine"], data["load"], data["code"]
    commit = code.get("commit") or "unknown"
    if code.get("dirty"):
        commit += " (uncommitted changes)"
    memory = f", {m['memory_gib']} GiB" if m.get("memory_gib") else ""
    return (
        f"Measured by `{data['command']}` on {m['cpu']} ({m['cores']} cores{memory}), "
        f"load {load['before'][0]} before and {load['after'][0]} after, "
        f"{data['date'][:10]}, code {commit}."
    )


def table(data: dict[str, Any]) -> str:
    """The Markdown table of a data file, with its provenance line below it."""
    header = "| " + " | ".join(c.replace("|", "\\|") for c in data["columns"]) + " |"
    rule = "|" + "---|" * len(data["columns"])
    body = ["| " + " | ".join(row) + " |" for row in cells(data)]
    lines = [header, rule, *body, "", provenance(data)]
    if data.get("notes"):
        lines += ["", data["notes"]]
    return "\n".join(lines) + "\n"


def render_page(text: str, base: Path) -> str:
    """``text`` with every marked table re-rendered from its data file (relative to ``base``)."""

    def block(match: re.Match) -> str:
        data = read(base / match["path"])
        indent = match["indent"]
        body = "".join(
            indent + line if line.strip() else line for line in table(data).splitlines(True)
        )
        return indent + match["open"] + body + match["close"]

    return MARKER.sub(block, text)


def marked_paths(text: str) -> list[str]:
    """The data files a page's markers name."""
    return [m["path"] for m in MARKER.finditer(text)]


def render_tree(docs: Path, check: bool = False) -> list[Path]:
    """Re-render every page under ``docs``; with ``check``, only list the stale pages."""
    stale = []
    for page in sorted(docs.rglob("*.md")):
        text = page.read_text()
        rendered = render_page(text, docs)
        if rendered != text:
            stale.append(page)
            if not check:
                atomic_write_text(page, rendered)
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pdtorch.measured",
        description="re-render the measured tables of the Markdown pages from their data files",
    )
    parser.add_argument("docs", type=Path, help="the docs directory (markers are relative to it)")
    parser.add_argument("--check", action="store_true", help="only list stale pages (exit 1)")
    args = parser.parse_args(argv)
    try:
        stale = render_tree(args.docs, check=args.check)
    except InputError as exc:
        print(exc.one_line(), file=sys.stderr)
        return 2
    for page in stale:
        print(f"{page}: {'stale' if args.check else 'rewritten'}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
