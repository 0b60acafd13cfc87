"""Builders: the system, method, fuzzy partition and action set a config entry names."""

from __future__ import annotations

from typing import Any

import torch

from .. import systems
from ..errors import ConfigError
from ..fuzzy import FuzzyPartition, make_cores
from ..sampling import action_grid
from ..systems.base import DTYPE, System
from .params import check_method


def system_config(config: dict[str, Any], name: str) -> dict[str, Any]:
    """The block ``systems.<name>`` of a config (one line naming the entries if missing)."""
    try:
        return config["systems"][name]
    except KeyError:
        valid = ", ".join(sorted(config.get("systems", {})))
        raise ConfigError(f"systems.{name}: not in this config; it has: {valid}") from None


def model_name(config: dict[str, Any], name: str) -> str:
    """The registered system that config entry ``name`` runs: ``systems.<name>.model``.

    Default: the entry's own name. An entry with another name runs a variant of a registered
    system (other constants, grid or reward) side by side with it, e.g.
    ``double_pendulum_action_cost: {model: double_pendulum, params: {action_cost: 0.05}}``.
    """
    return system_config(config, name).get("model") or name


def check_study_levels(config: dict[str, Any], key: str, levels: list[str]) -> None:
    """A study's levels (``key``: its config key) are entries under ``systems:`` that have an
    evaluation block (a level's metrics are its evaluations) and run one model."""
    missing = [e for e in levels if e not in config["systems"]]
    if missing:
        raise ConfigError(
            f"{key}: {', '.join(missing)} not under systems: (it has: "
            f"{', '.join(config['systems'])})"
        )
    unevaluated = [e for e in levels if not config["systems"][e].get("evaluation")]
    if unevaluated:
        raise ConfigError(
            f"{key}: {', '.join(unevaluated)} has no evaluation block (a level's metrics "
            "are its evaluations)"
        )
    models = {e: model_name(config, e) for e in levels}
    if len(set(models.values())) > 1:
        raise ConfigError(
            f"{key}: the levels of a study must run one model, got "
            + ", ".join(f"{e}: {m}" for e, m in models.items())
        )


def check_same_episodes(config: dict[str, Any], key: str, entries: list[str], noun: str) -> None:
    """A study's ``entries`` (its ``noun``: levels, entries) share the evaluation's initial
    states and horizon: the same seeded episodes, so that their rows compare paired."""
    for setting in ("initial_states", "horizon"):
        values = {e: config["systems"][e]["evaluation"][setting] for e in entries}
        if len(set(values.values())) > 1:
            raise ConfigError(
                f"{key}: the {noun} must share evaluation.{setting} (the same seeded "
                "episodes), got " + ", ".join(f"{e}: {v}" for e, v in values.items())
            )


def build_system(config: dict[str, Any], name: str) -> System:
    """The system of entry ``name``: its model with ``systems.<name>.params``."""
    params = system_config(config, name).get("params") or {}  # outside the try: its own key
    try:
        return systems.make(model_name(config, name), **params)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"systems.{name}.params: {exc}") from exc


def method_spec(
    config: dict[str, Any], name: str, system: str | None = None
) -> tuple[str, dict[str, Any]]:
    """The registered method and its parameters of ``methods.<name>`` (on ``system``: with
    its ``systems.<system>.method_params.<name>`` on top, :mod:`pdtorch.config.method_budget`).

    ``methods.<name>.method`` names the registered method (default: ``name`` itself), so that
    one method can run under several names with other parameters, e.g.
    ``chebyshev_refined: {method: chebyshev, refine_steps: 10}`` beside ``chebyshev``.
    """
    methods = config.get("methods") or {}
    if name not in methods:
        raise ConfigError(
            f"methods.{name}: not in this config; it has: {', '.join(methods) or '(none)'}"
        )
    if system is not None:
        from .method_budget import method_entry

        return split_method(name, method_entry(config, system, name))
    return split_method(name, methods[name])


def split_method(name: str, params: dict[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """``(registered method, parameters)`` of a method entry ``name: params``."""
    params = dict(params or {})
    return params.pop("method", None) or name, params


def build_method(config: dict[str, Any], name: str, system: str | None = None):
    """The method of ``methods.<name>`` (on ``system``, see :func:`method_spec`), named ``name``."""
    registered, params = method_spec(config, name, system)
    return check_method(f"methods.{name}", registered, params, label=name)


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
    return partition_from_grid(system, grid, f"systems.{name}.grid")


def partition_from_grid(system: System, grid: list[dict[str, Any]], key: str) -> FuzzyPartition:
    """The fuzzy partition of a grid spec (per state dimension ``{count, exponent?, center?}``
    or ``{cores: [...]}``), centred on the system's goal; errors name ``key``."""
    low, high = system.state_bounds()
    cores = []
    for d, spec in enumerate(grid):
        axis = f"{key}[{d}] ({system.state_names[d]})"
        if "cores" in spec:
            cores.append(torch.tensor(spec["cores"], dtype=DTYPE))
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
            raise ConfigError(f"{axis}: {exc}") from exc
    try:
        return FuzzyPartition(cores, system.periodic)
    except ValueError as exc:
        raise ConfigError(f"{key}: {exc}") from exc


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


def reference_block(config: dict[str, Any], name: str) -> dict[str, Any] | None:
    """``systems.<name>.reference`` (defaults filled) or None: the reference optimum."""
    return system_config(config, name).get("reference")


def improvement_block(config: dict[str, Any], name: str) -> dict[str, Any] | None:
    """``systems.<name>.improvement`` (defaults filled) or None: the critic improvement."""
    return system_config(config, name).get("improvement")


def improvement_method(config: dict[str, Any], name: str):
    """(config name, method) of the improvement's ``method``: an entry of the methods block
    (its parameters) or a registered method, with the block's ``params`` on top."""
    from .. import derivation

    block = improvement_block(config, name) or {}
    label = block.get("method", "chebyshev_refined")
    key = f"systems.{name}.improvement"
    top = config.get("methods") or {}
    entry = top.get(label)
    if label in top:  # with this system's method_params on top, as its evaluations have
        from .method_budget import method_entry

        entry = method_entry(config, name, label)
    registered, params = split_method(label, entry)
    params.update(block.get("params") or {})
    if label not in top and registered not in derivation.REGISTRY:
        raise ConfigError(
            f"{key}.method: unknown method {label!r}; give an entry of the methods block "
            f"({', '.join(top) or 'none'}) or a registered method ({', '.join(derivation.names())})"
        )
    return label, check_method(key, registered, params, label=label)
