"""Provenance of a run for its report: package versions, the git commit, the code hash and
the environment against the lock, the last verification, the plugin distributions and the
code hashes of the classes the run used, per-rule runtimes."""

from __future__ import annotations

import importlib.metadata
import platform
from pathlib import Path
from typing import Any

import pandas as pd

from .. import environment, identity
from ..plan import RULES

PACKAGES = (
    "pdtorch",
    "torch",
    "numpy",
    "scipy",
    "pandas",
    "matplotlib",
    "seaborn",
    "jinja2",
    "pyyaml",
    "jsonschema",
    "snakemake",
    "gymnasium",
)


def load_benchmarks(directory: Path) -> pd.DataFrame:
    """Snakemake benchmark files ``<rule>/<job>.tsv`` (or ``<rule>.tsv``): one row per job."""
    rows = []
    for path in sorted(directory.rglob("*.tsv")) if directory.is_dir() else []:
        rel = path.relative_to(directory).with_suffix("")
        parts = rel.parts
        try:
            bench = pd.read_csv(path, sep="\t")
        except (pd.errors.ParserError, pd.errors.EmptyDataError):
            continue
        if bench.empty or "s" not in bench:
            continue
        last = bench.iloc[-1]
        rows.append(
            {
                "rule": parts[0],
                "job": "/".join(parts[1:]) or "-",
                "seconds": float(last["s"]),
                "max_rss_mb": float(last.get("max_rss", float("nan"))),
                "cpu_seconds": float(last.get("cpu_time", float("nan"))),
            }
        )
    return pd.DataFrame(rows, columns=["rule", "job", "seconds", "max_rss_mb", "cpu_seconds"])


def package_versions() -> list[tuple[str, str]]:
    out = [("python", platform.python_version())]
    for name in PACKAGES:
        try:
            out.append((name, importlib.metadata.version(name)))
        except importlib.metadata.PackageNotFoundError:
            out.append((name, "not installed"))
    return out


def environment_rows(verification: dict | None = None) -> list[tuple[str, str]]:
    """(label, value): the code hash, the environment against the lock and, if ``pdtorch
    verify`` has run on these results, its last stamp."""
    rows = [
        ("pdtorch code hash (SHA-256)", environment.code_hash()),
        ("environment against the lock", environment.lock_comparison().line()),
    ]
    if verification:
        rows.append(
            (
                "last verification",
                f"{verification.get('date')}: {verification.get('verdict')} "
                f"({len(verification.get('jobs') or [])} jobs re-executed in "
                f"{verification.get('seconds')} s by pdtorch code hash "
                f"{str((verification.get('environment') or {}).get('code_hash'))[:12]})",
            )
        )
    return rows


ROLE_REGISTRY = {"system": "systems", "method": "derivation", "representation": "representations"}


def code_rows(code: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per class of the run's code record (:mod:`pdtorch.identity`): role, name,
    class, distribution (``pdtorch`` for a built-in) and code hash."""
    return [
        {
            "role": role,
            "name": name,
            "class": ident.get("class", "?"),
            "distribution": ident.get("distribution") or "pdtorch (built in)",
            "hash": ident.get("hash", "?"),
        }
        for role in identity.ROLES
        for name, ident in sorted((code.get(role) or {}).items())
    ]


def plugin_distributions() -> list[dict[str, Any]]:
    """Every installed distribution that registers a pdtorch plugin (entry points): its name,
    version, the SHA-256 of its packages' source files and the classes it registers."""
    from .. import derivation, representations, systems

    found: dict[str, dict[str, Any]] = {}
    for reg in (systems.REGISTRY, derivation.REGISTRY, representations.REGISTRY):
        for name in sorted(reg):
            dist = reg.distributions.get(name)
            if dist is None or name in reg.builtins:
                continue
            entry = found.setdefault(dist, {"classes": [], "packages": set()})
            entry["classes"].append(f"{reg.kind} {name}")
            entry["packages"].add(reg[name].__module__.split(".")[0])
    rows = []
    for dist, entry in sorted(found.items()):
        dist_name, _, version = dist.rpartition(" ")
        rows.append(
            {
                "distribution": dist_name,
                "version": version,
                "hash": identity.package_hash(sorted(entry["packages"])),
                "classes": ", ".join(entry["classes"]),
            }
        )
    return rows


def git_commit(path: Path | None = None) -> str:
    """The commit of the pdtorch checkout (``+ uncommitted changes`` if dirty), else ``unknown``."""
    return environment.git_commit(path or Path(__file__).resolve().parent) or "unknown"


def runtime_tables(bench: pd.DataFrame) -> tuple[list[dict], list[dict]]:
    """(per rule: jobs, total and max seconds; per job rows) from the benchmark files."""
    if bench.empty:
        return [], []
    per_rule = (
        bench.groupby("rule", sort=False)
        .agg(
            jobs=("seconds", "size"),
            total=("seconds", "sum"),
            longest=("seconds", "max"),
            rss=("max_rss_mb", "max"),
        )
        .reset_index()
    )
    order = list(RULES)  # pipeline order, from the run plan
    per_rule["key"] = per_rule["rule"].map(lambda r: order.index(r) if r in order else len(order))
    per_rule = per_rule.sort_values(["key", "rule"]).drop(columns="key")
    return per_rule.to_dict("records"), bench.to_dict("records")
