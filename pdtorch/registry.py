"""Building a registered dataclass (a system or a derivation method) by name."""

from __future__ import annotations

import dataclasses
from typing import Any


def build(registry: dict[str, type], kind: str, name: str, params: dict[str, Any]) -> Any:
    """``registry[name](**params)``, with errors that list the valid names and parameters."""
    unusable = getattr(registry, "unusable", None)  # a plugin registry's broken entry points
    reason = unusable(name) if unusable else None
    if reason:
        raise ValueError(f"{kind} {name!r} cannot be used: {reason}")
    if name not in registry:
        raise ValueError(f"unknown {kind} {name!r}; valid {kind}s: {', '.join(sorted(registry))}")
    cls = registry[name]
    valid = [f.name for f in dataclasses.fields(cls)]
    bad = sorted(set(params) - set(valid))
    if bad:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, bad))} for {kind} {name!r}; "
            f"valid parameters: {', '.join(valid) or '(none)'}"
        )
    return cls(**params)
