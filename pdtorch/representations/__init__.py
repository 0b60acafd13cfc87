"""V-function representations and their registry.

``make(name, **params)`` builds a representation (a recipe); ``names()`` lists them.
``make(name).build(base)`` turns the multilinear V-iteration result ``base`` into that
representation's value function, whose artifact ``save``/``load`` validate like the
V-function's. A new representation is one module plus one line in ``REGISTRY``.
Other installed packages add theirs through entry points (:mod:`pdtorch.plugins`).
"""

from __future__ import annotations

from ..plugins import Registry
from ..registry import build
from .base import CoreValueFunction, Representation
from .bspline import BSpline, BSplinePartition, BSplineVFunction
from .multilinear import Multilinear
from .pchip import Pchip, PchipVFunction

# the built-ins; installed plugins (entry-point group pdtorch.representations) join on first use
REGISTRY: Registry = Registry(
    "representation",
    Representation,
    {
        "multilinear": Multilinear,
        "pchip": Pchip,
        "bspline": BSpline,
    },
)

DEFAULT = "multilinear"


def names() -> list[str]:
    """Registered representation names."""
    return sorted(REGISTRY)


def make(name: str, **params) -> Representation:
    """Build the representation ``name``, e.g. ``make("bspline", max_iterations=500)``."""
    return build(REGISTRY, "representation", name, params)


__all__ = [
    "DEFAULT",
    "REGISTRY",
    "BSpline",
    "BSplinePartition",
    "BSplineVFunction",
    "CoreValueFunction",
    "Multilinear",
    "Pchip",
    "PchipVFunction",
    "Representation",
    "make",
    "names",
]
