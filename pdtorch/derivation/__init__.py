"""Policy derivation methods and their registry.

``make(name, **params)`` builds a method; ``names()`` lists them. A new method is one
module with a :class:`Method` subclass plus one line in ``REGISTRY``.
Other installed packages add theirs through entry points (:mod:`pdtorch.plugins`).
"""

from __future__ import annotations

from ..plugins import Registry
from ..registry import build
from .base import ActionObjective, Derivation, Method, Objective
from .binary_search import BinarySearch
from .cem import CEM
from .chebyshev import Chebyshev
from .chebyshev_separable import ChebyshevSeparable
from .discrete import Discrete
from .fine_grid import FineGrid
from .gradient import Gradient
from .monte_carlo import MonteCarlo

# the built-ins; installed plugins (entry-point group pdtorch.methods) join on first use
REGISTRY: Registry = Registry(
    "derivation method",
    Method,
    {
        "discrete": Discrete,
        "fine_grid": FineGrid,
        "chebyshev": Chebyshev,
        "chebyshev_separable": ChebyshevSeparable,
        "gradient": Gradient,
        "monte_carlo": MonteCarlo,
        "binary_search": BinarySearch,
        "cem": CEM,
    },
)


def names() -> list[str]:
    """Registered method names."""
    return sorted(REGISTRY)


def make(name: str, **params) -> Method:
    """Build the derivation method ``name``, e.g. ``make("fine_grid", points=41)``."""
    return build(REGISTRY, "derivation method", name, params)


__all__ = ["REGISTRY", "ActionObjective", "Derivation", "Method", "Objective", "make", "names"]
