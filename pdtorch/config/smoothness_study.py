"""Smoothness studies: the config's ``smoothness`` block.

A study is a set of system entries of one model that differ in their grid and their critic:
each entry is an ordinary system entry (``model:``), so Snakemake caches it on its own, and the
block labels its grid (``paper``, ``goal_refined``, ...). Its critic is read off the entry:
``improved`` with an ``improvement`` block (:mod:`pdtorch.improvement`), else ``discrete``
(V-iteration's fixed point for the discrete actions). The first entry is the study's
reference configuration (the paper's: discrete critic), against which the report's
"Smoothness study" section (:mod:`pdtorch.report.smoothness`) sets its targets.
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError

DISCRETE, IMPROVED = "discrete", "improved"


def smoothness_studies(config: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The ``smoothness`` block: study name -> {system entry: its grid's label}, config order."""
    return {k: dict(v) for k, v in (config.get("smoothness") or {}).items()}


def critic_label(config: dict[str, Any], entry: str) -> str:
    """``improved`` for an entry with an ``improvement`` block, else ``discrete``."""
    from .builders import improvement_block

    return IMPROVED if improvement_block(config, entry) is not None else DISCRETE


def check_smoothness_studies(config: dict[str, Any]) -> None:
    """Each study: entries that exist, are evaluated, run one model from the same seeded
    initial states, differ in (grid, critic), and start with a discrete-critic reference."""
    from . import builders as cfg

    for study, entries in smoothness_studies(config).items():
        key = f"smoothness.{study}"
        names = list(entries)
        cfg.check_study_levels(config, key, names)
        cfg.check_same_episodes(config, key, names, "entries")
        factors = {e: (entries[e], critic_label(config, e)) for e in names}
        seen: dict[tuple[str, str], str] = {}
        for e, pair in factors.items():
            if pair in seen:
                raise ConfigError(
                    f"{key}: {seen[pair]} and {e} are both grid {pair[0]!r} with a {pair[1]} "
                    "critic (each (grid, critic) pair once)"
                )
            seen[pair] = e
        if factors[names[0]][1] != DISCRETE:
            raise ConfigError(
                f"{key}: the first entry is the reference configuration and must have the "
                f"discrete critic (no improvement block), got {names[0]} (improved)"
            )
