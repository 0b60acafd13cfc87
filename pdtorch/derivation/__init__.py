"""Policy derivation methods and their registry.

``make(name, **params)`` builds a method; ``names()`` lists them. A new method is one
module with a :class:`Method` subclass plus one line in ``REGISTRY``.
"""

from __future__ import annotations

import dataclasses

from .base import Derivation, Method, Objective
from .binary_search import BinarySearch
from .cem import CEM
from .chebyshev import Chebyshev
from .chebyshev_separable import ChebyshevSeparable
from .discrete import Discrete
from .fine_grid import FineGrid
from .gradient import Gradient
from .monte_carlo import MonteCarlo

REGISTRY: dict[str, type[Method]] = {
    "discrete": Discrete,
    "fine_grid": FineGrid,
    "chebyshev": Chebyshev,
    "chebyshev_separable": ChebyshevSeparable,
    "gradient": Gradient,
    "monte_carlo": MonteCarlo,
    "binary_search": BinarySearch,
    "cem": CEM,
}


def names() -> list[str]:
    """Registered method names."""
    return sorted(REGISTRY)


def make(name: str, **params) -> Method:
    """Build the derivation method ``name``, e.g. ``make("fine_grid", points=41)``."""
    if name not in REGISTRY:
        raise ValueError(f"unknown derivation method {name!r}; valid methods: {', '.join(names())}")
    cls = REGISTRY[name]
    valid = [f.name for f in dataclasses.fields(cls)]
    bad = sorted(set(params) - set(valid))
    if bad:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, bad))} for method {name!r}; "
            f"valid parameters: {', '.join(valid) or '(none)'}"
        )
    return cls(**params)


__all__ = ["REGISTRY", "Derivation", "Method", "Objective", "make", "names"]
