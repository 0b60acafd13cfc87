"""MkDocs hooks (``hooks:`` in mkdocs.yml): the pages generated from the code, and the
measured tables rendered from their data files.

A page asks for generated content with a marker on a line of its own:

- ``<!-- generated: cli -->``: every ``pdtorch`` subcommand's ``--help``, from the parsers;
- ``<!-- generated: config -->``: every config key of ``pdtorch/schemas/config.schema.yaml``;
- ``<!-- generated: systems -->``: every registered system from its class (docstring,
  constants with units, state and action spaces, discrete actions, goal).

Measured tables (``<!-- table: data/x.json -->`` ... ``<!-- end table -->``) are committed
rendered; the build renders them again from the data files (``pdtorch.measured``), so the
site shows the data even if a page was not re-rendered (the docs' test catches that).
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import re
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parent.parent
GENERATED = re.compile(r"^<!-- generated: (?P<name>[a-z-]+) -->$", flags=re.M)


def cli_reference() -> str:
    """Every subcommand's help, as argparse prints it (80 columns)."""
    from pdtorch import cli

    os.environ["COLUMNS"] = "88"  # argparse wraps at the terminal's width: fix it
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    parts = ["### `pdtorch --help`", "", "```text", parser.format_help().rstrip(), "```", ""]
    for name, p in sub.choices.items():
        parts += [f"### `pdtorch {name} --help`", "", "```text", p.format_help().rstrip()]
        parts += ["```", ""]
        nested = [a for a in p._actions if a.__class__.__name__ == "_SubParsersAction"]
        for action in nested:
            for inner, q in action.choices.items():
                parts += [f"### `pdtorch {name} {inner} --help`", "", "```text"]
                parts += [q.format_help().rstrip(), "```", ""]
    return "\n".join(parts)


def _resolve(node: dict, defs: dict) -> dict:
    ref = node.get("$ref")
    if ref:
        return {**defs[ref.rsplit("/", 1)[1]], **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def _type(node: dict) -> str:
    if "enum" in node:
        return " \\| ".join(f"`{v}`" for v in node["enum"])
    kind = node.get("type")
    if isinstance(kind, list):
        return " or ".join(kind)
    if kind:
        return str(kind)
    for key in ("oneOf", "anyOf"):
        if key in node:
            return " or ".join(_type(n) or "?" for n in node[key])
    return ""


def _keys(node: dict, path: str, defs: dict, seen: tuple[str, ...] = ()) -> list[list[str]]:
    node = _resolve(node, defs)
    rows = []
    if path:
        default = node.get("default")
        described = " ".join(str(node.get("description", "")).split())
        default_cell = "" if "default" not in node else f"`{yaml.safe_dump(default).strip()}`"
        default_cell = default_cell.replace("\n...", "").replace("|", "\\|")
        rows.append([f"`{path}`", _type(node), default_cell, described.replace("|", "\\|")])
    for name, child in node.get("properties", {}).items():
        rows += _keys(child, f"{path}.{name}" if path else name, defs, seen)
    extra = node.get("additionalProperties")
    if isinstance(extra, dict):
        ref = extra.get("$ref", "")
        if ref not in seen:
            rows += _keys(extra, f"{path}.<name>", defs, (*seen, ref))
    items = node.get("items")
    if isinstance(items, dict):
        ref = items.get("$ref", "")
        if ref not in seen:
            rows += _keys(items, f"{path}[]", defs, (*seen, ref))
    return rows


def config_reference() -> str:
    """A table of every key of the config schema: path, type, default, description."""
    schema = yaml.safe_load((ROOT / "pdtorch/schemas/config.schema.yaml").read_text())
    rows = _keys(schema, "", schema.get("$defs", {}))
    lines = ["| key | type | default | what |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


FIELD = re.compile(r"^\s+(?P<name>\w+): [\w\[\], |]+ = (?P<value>.+?)(?:\s+# (?P<note>.*))?$")


def _constants(cls: type) -> list[list[str]]:
    """The dataclass fields (the overridable constants), their defaults and the source's
    comment on their line (units and meaning)."""
    notes: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass.__module__.startswith("pdtorch.systems"):
            for line in inspect.getsource(klass).splitlines():
                m = FIELD.match(line)
                if m and m["note"]:
                    notes[m["name"]] = m["note"]
    rows = []
    for field in dataclasses.fields(cls):
        value = field.default if field.default is not dataclasses.MISSING else ""
        rows.append([f"`{field.name}`", f"`{value}`", notes.get(field.name, "")])
    return rows


def _fmt(values: Any) -> str:
    return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)


def systems_reference() -> str:
    """One section per registered system, from its class."""
    from pdtorch import systems

    parts = []
    for name in systems.names():
        system = systems.make(name)
        cls = type(system)
        low, high = system.state_bounds()
        alow, ahigh = system.action_bounds()
        units = system.state_units or ("not given",) * system.state_dim
        aunits = system.action_units or ("not given",) * system.action_dim
        doc = inspect.getdoc(cls) or ""
        parts += [f"## `{name}`", "", f"`{cls.__module__}.{cls.__qualname__}`", "", doc, ""]
        parts += ["| state | unit | low | high | periodic |", "|---|---|---|---|---|"]
        for i, state in enumerate(system.state_names):
            parts.append(
                f"| `{state}` | {units[i]} | {low[i].item():g} | {high[i].item():g} "
                f"| {'yes' if system.periodic[i] else 'no'} |"
            )
        parts += ["", "| action | unit | low | high | discrete set U |", "|---|---|---|---|---|"]
        for i, action in enumerate(system.action_names):
            parts.append(
                f"| `{action}` | {aunits[i]} | {alow[i].item():g} | {ahigh[i].item():g} "
                f"| {_fmt(system.discrete_actions()[i])} |"
            )
        anchor = system.lqr_anchor()
        parts += [
            "",
            f"Goal `{_fmt(system.goal)}`; success within {system.success_tolerance:g} on the "
            f"error dimensions {list(system.error_dims)}; canonical start "
            f"`{_fmt(system.canonical_start().tolist())}`; "
            + ("an LQR anchor at the goal." if anchor is None else f"no LQR anchor: {anchor}."),
            "",
            "| constant (`params`) | default | unit, meaning |",
            "|---|---|---|",
        ]
        parts += ["| " + " | ".join(row) + " |" for row in _constants(cls)]
        parts.append("")
    return "\n".join(parts)


GENERATORS = {"cli": cli_reference, "config": config_reference, "systems": systems_reference}


def generate(markdown: str) -> str:
    """``markdown`` with every generated marker replaced by its content."""

    def replace(match: re.Match) -> str:
        name = match["name"]
        if name not in GENERATORS:
            known = ", ".join(GENERATORS)
            raise ValueError(f"unknown generated block {name!r}: expected one of {known}")
        return GENERATORS[name]()

    return GENERATED.sub(replace, markdown)


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ARG001 (mkdocs API)
    from pdtorch import measured

    docs = Path(config["docs_dir"])
    return generate(measured.render_page(markdown, docs))
