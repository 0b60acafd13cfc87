"""Action-dimension studies: the config's ``action_scaling`` block.

A study is a list of system entries of one model whose action dimension grows (magman with
``n_coils`` = 1, 2, 3, 4), each an ordinary system entry (``model:``), so Snakemake caches
each level on its own. The report's "Scaling with action dimension" section
(:mod:`pdtorch.report.action_scaling`) reads every method's cost and results against m.
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError


def action_studies(config: dict[str, Any]) -> dict[str, list[str]]:
    """The ``action_scaling`` block: study name -> its system entries, fewest actions first."""
    return {k: list(v) for k, v in (config.get("action_scaling") or {}).items()}


def check_action_studies(config: dict[str, Any]) -> None:
    """Each study: entries that exist, are evaluated, run one model from the same seeded
    initial states (the same count and horizon), with strictly increasing action dimensions."""
    from . import builders as cfg

    for study, levels in action_studies(config).items():
        key = f"action_scaling.{study}"
        cfg.check_study_levels(config, key, levels)
        cfg.check_same_episodes(config, key, levels, "levels")
        built = [cfg.build_system(config, e) for e in levels]
        boxes = {
            e: [t.tolist() for t in s.initial_state_box()]
            for e, s in zip(levels, built, strict=True)
        }
        if len({str(b) for b in boxes.values()}) > 1:
            raise ConfigError(
                f"{key}: the levels' initial-state boxes differ (not the same seeded states): "
                + ", ".join(f"{e}: {b}" for e, b in boxes.items())
            )
        dims = [s.action_dim for s in built]
        if any(b <= a for a, b in zip(dims, dims[1:], strict=False)):
            raise ConfigError(
                f"{key}: levels must be ordered by strictly increasing action dimension, got "
                + ", ".join(f"{e}: {m}" for e, m in zip(levels, dims, strict=True))
            )
