"""Run configuration: loading, semantic checks, and what each stage depends on.

A config (YAML) names a run, the systems with their grids, and the derivation methods::

    run: quick
    seed: 2016
    systems:
      pendulum:
        params: {}                      # overrides of the system's constants
        grid:                           # one entry per state dimension
          - {count: 40}                 # cores; periodic dims span [-pi, pi)
          - {count: 41, exponent: 1.5}  # denser near the goal
        actions: null                   # null: the system's coarse set U
        viteration: {epsilon: 1.0e-6, max_iterations: 5000}
        evaluation: {horizon: 200, initial_states: 100}
    methods:
      discrete: {}
      fine_grid: {points: 21}

The JSON schema in ``workflow/schemas/config.schema.yaml`` checks structure and types;
:func:`check` here checks what only the library knows (system names and parameters,
method names and parameters) and names the offending key.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch
import yaml

from . import systems
from .fuzzy import FuzzyPartition, make_cores
from .sampling import action_grid
from .systems.base import System


class ConfigError(ValueError):
    """A config key has a bad value; the message names the key."""


def load(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file {path} does not exist")
    with path.open() as f:
        config = yaml.safe_load(f)
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: a config must be a mapping, got {type(config).__name__}")
    return config


def system_config(config: dict[str, Any], name: str) -> dict[str, Any]:
    try:
        return config["systems"][name]
    except KeyError:
        valid = ", ".join(sorted(config.get("systems", {})))
        raise ConfigError(f"systems.{name}: not in this config; it has: {valid}") from None


def build_system(config: dict[str, Any], name: str) -> System:
    try:
        return systems.make(name, **system_config(config, name).get("params", {}))
    except ValueError as exc:
        raise ConfigError(f"systems.{name}.params: {exc}") from exc


def build_partition(
    config: dict[str, Any], name: str, system: System | None = None
) -> FuzzyPartition:
    """The fuzzy partition of ``systems.<name>.grid``, centred on the system's goal."""
    system = system or build_system(config, name)
    grid = system_config(config, name).get("grid")
    if grid is None or len(grid) != system.state_dim:
        raise ConfigError(
            f"systems.{name}.grid: needs one entry per state dimension "
            f"({', '.join(system.state_names)}), got {grid!r}"
        )
    low, high = system.state_bounds()
    cores = []
    for d, spec in enumerate(grid):
        key = f"systems.{name}.grid[{d}] ({system.state_names[d]})"
        if "cores" in spec:
            cores.append(torch.tensor(spec["cores"], dtype=torch.float64))
            continue
        periodic = system.periodic[d]
        exponent = float(spec.get("exponent", 1.0))
        center = spec.get("center", system.goal[d])
        if not periodic and exponent == 1.0 and "center" not in spec:
            center = None  # plain linspace
        try:
            cores.append(
                make_cores(
                    float(low[d]),
                    float(high[d]),
                    int(spec["count"]),
                    center=center,
                    exponent=exponent,
                    periodic=periodic,
                )
            )
        except (ValueError, KeyError) as exc:
            raise ConfigError(f"{key}: {exc}") from exc
    try:
        return FuzzyPartition(cores, system.periodic)
    except ValueError as exc:
        raise ConfigError(f"systems.{name}.grid: {exc}") from exc


def build_actions(config: dict[str, Any], name: str, system: System | None = None) -> torch.Tensor:
    """The discrete action set U ``(M, m)`` of ``systems.<name>.actions`` (default: system's)."""
    system = system or build_system(config, name)
    values = system_config(config, name).get("actions") or system.discrete_actions()
    if len(values) != system.action_dim:
        raise ConfigError(
            f"systems.{name}.actions: needs one list per action dimension "
            f"({', '.join(system.action_names)}), got {values!r}"
        )
    low, high = system.action_bounds()
    for d, vals in enumerate(values):
        bad = [v for v in vals if not float(low[d]) <= v <= float(high[d])]
        if bad:
            raise ConfigError(
                f"systems.{name}.actions[{d}]: {bad} outside the bounds "
                f"[{float(low[d])}, {float(high[d])}] of {system.action_names[d]}"
            )
    return action_grid(values)


def stable_hash(obj: Any) -> str:
    """A short content hash of a JSON-able object (key order does not matter)."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def sampling_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the transition artifact of ``name`` depends on."""
    sc = system_config(config, name)
    return {
        "system": name,
        "params": sc.get("params", {}),
        "grid": sc.get("grid"),
        "actions": sc.get("actions"),
    }


def viteration_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the V-function artifact of ``name`` depends on."""
    return {
        **sampling_key(config, name),
        "viteration": system_config(config, name).get("viteration", {}),
    }


def sampling_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(sampling_key(config, name))


def viteration_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(viteration_key(config, name))


def check(config: dict[str, Any]) -> None:
    """Semantic checks of a (schema-valid) config; raises :class:`ConfigError` naming the key."""
    from . import derivation  # late: derivation imports the heavy parts

    if not config.get("systems"):
        raise ConfigError("systems: at least one system is needed")
    for name in config["systems"]:
        if name not in systems.REGISTRY:
            raise ConfigError(
                f"systems.{name}: unknown system; valid systems: {', '.join(systems.names())}"
            )
        system = build_system(config, name)
        build_partition(config, name, system)
        build_actions(config, name, system)
    for method, params in (config.get("methods") or {}).items():
        try:
            derivation.make(method, **(params or {}))
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"methods.{method}: {exc}") from exc
    from .gym import lookup_env  # the gym catalog (light: no gymnasium)

    for env_id in ((config.get("gym_eval") or {}).get("envs")) or {}:
        try:
            lookup_env(env_id)
        except ValueError as exc:
            raise ConfigError(f"gym_eval.envs.{env_id}: {exc}") from None
