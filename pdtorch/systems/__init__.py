"""Benchmark systems and their registry.

``make(name, **overrides)`` builds a system; ``names()`` lists the registered ones.
A new system is one module with a :class:`System` subclass plus one line in ``REGISTRY``.
Other installed packages add theirs through entry points (:mod:`pdtorch.plugins`).
"""

from __future__ import annotations

from ..plugins import Registry
from ..registry import build
from .base import DTYPE, System, wrap_angle
from .double_pendulum import DoublePendulum
from .gym_mountain_car import GymMountainCar
from .gym_pendulum import GymPendulum
from .magman import Magman
from .mountain_car_3d import MountainCar3D
from .pendulum import Pendulum

# the built-ins; installed plugins (entry-point group pdtorch.systems) join on first use
REGISTRY: Registry = Registry(
    "system",
    System,
    {
        "pendulum": Pendulum,
        "double_pendulum": DoublePendulum,
        "mountain_car_3d": MountainCar3D,
        "gym_pendulum": GymPendulum,
        "gym_mountain_car": GymMountainCar,
        "magman": Magman,
    },
)


def names() -> list[str]:
    """Registered system names."""
    return sorted(REGISTRY)


def make(name: str, **overrides) -> System:
    """Build the system ``name`` with some constants overridden, e.g. ``make("pendulum", b=0)``."""
    return build(REGISTRY, "system", name, overrides)


__all__ = ["DTYPE", "REGISTRY", "System", "make", "names", "wrap_angle"]
