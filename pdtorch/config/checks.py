"""Semantic checks of a schema-valid config: what only the library knows.

System names and parameters (from the registry and the system's dataclass), grid sizes,
action sets, representations, methods (from their dataclasses, :mod:`.params`), the
resolution studies, the gain ball and the Gymnasium environments; each error names the key.
"""

from __future__ import annotations

from typing import Any

from .. import systems
from ..errors import ConfigError
from ..representations import DEFAULT
from ..systems.base import System
from ..systems.gym_catalog import lookup_env
from .builders import (
    build_actions,
    build_method,
    build_partition,
    build_system,
    check_study_levels,
    improvement_block,
    improvement_method,
    model_name,
    reference_block,
    split_method,
)
from .keys import MULTILINEAR_METHODS, representation_methods, representation_params, studies
from .params import check_method, check_representation


def check(config: dict[str, Any]) -> None:
    """Semantic checks of a (schema-valid) config; raises :class:`ConfigError` naming the key."""
    from .. import derivation, representations  # late: derivation imports the heavy parts
    from ..plugins import register_config

    # first: the config's own classes (plugins: [module:Class]) join the registries
    register_config(
        config.get("plugins"), [systems.REGISTRY, derivation.REGISTRY, representations.REGISTRY]
    )
    if not config.get("systems"):
        raise ConfigError("systems: at least one system is needed")
    for name in config["systems"]:
        model = model_name(config, name)
        key = f"systems.{name}" + (".model" if model != name else "")
        reason = systems.REGISTRY.unusable(model)
        if reason:
            raise ConfigError(f"{key}: system {model!r} cannot be used: {reason}")
        if model not in systems.REGISTRY:
            hint = "" if model != name else " (or give its model: a registered system)"
            raise ConfigError(
                f"{key}: unknown system {model!r}{hint}; valid systems: "
                f"{', '.join(systems.names())}"
            )
        system = build_system(config, name)
        build_partition(config, name, system)
        build_actions(config, name, system)
        check_gain_config(config, name, system)
        if improvement_block(config, name) is not None:
            improvement_method(config, name)  # the method and its parameters, named by key
        check_reference(config, name, system)
    evaluated = [s for s, c in config["systems"].items() if c.get("evaluation")]
    for name in evaluated:
        # the report's tables, figures and claims are about the paper's V-function
        reps = config["systems"][name].get("representations") or {DEFAULT: {}}
        if DEFAULT not in reps:
            raise ConfigError(
                f"systems.{name}.representations: {DEFAULT} (the paper's V-function) must be "
                f"one of them, got {', '.join(reps)}"
            )
        chosen = representation_methods(config, name, DEFAULT)
        needed = [m for m in MULTILINEAR_METHODS if m in (config.get("methods") or {})]
        missing = [m for m in needed if m not in chosen]
        if missing:
            raise ConfigError(
                f"systems.{name}.representations.{DEFAULT}.methods: needs "
                f"{', '.join(missing)} (the statistics' baselines and the paper's methods, "
                f"which the claims compare), got {chosen}"
            )
    for name in config["systems"]:
        for rep in config["systems"][name].get("representations") or {}:
            key = f"systems.{name}.representations.{rep}"
            check_representation(key, rep, representation_params(config, name, rep))
            unknown = [
                m
                for m in representation_methods(config, name, rep)
                if m not in (config.get("methods") or {})
            ]
            if unknown:
                raise ConfigError(
                    f"{key}.methods: {', '.join(unknown)} not in the methods block (it has: "
                    f"{', '.join(config.get('methods') or {})})"
                )
    from . import method_budget

    for method in config.get("methods") or {}:
        built = build_method(config, method)
        plain = [s for s in evaluated if method not in method_budget.overrides(config, s)]
        _check_fits_systems(f"methods.{method}", built, config, plain)
    method_budget.check(config)
    check_studies(config)
    from .action_study import check_action_studies

    check_action_studies(config)
    from .smoothness_study import check_smoothness_studies

    check_smoothness_studies(config)
    gym = config.get("gym_eval") or {}
    for eid, env in (gym.get("envs") or {}).items():
        try:
            record = lookup_env(eid)
        except ValueError as exc:
            raise ConfigError(f"gym_eval.envs.{eid}: {exc}") from None
        if env["system"] != record.system:
            raise ConfigError(
                f"gym_eval.envs.{eid}.system: {eid} is driven by {record.system!r}, "
                f"not {env['system']!r}"
            )
        if env["system"] not in config["systems"]:
            raise ConfigError(
                f"gym_eval.envs.{eid}.system: {env['system']!r} is not under systems: (it has "
                f"{', '.join(config['systems'])}); its V-function is needed"
            )
    gym_methods = gym.get("methods") or {}
    if not isinstance(gym_methods, dict):
        gym_methods = dict.fromkeys(gym_methods)  # names: the methods block's parameters
    top = config.get("methods") or {}
    for method, params in gym_methods.items():
        params = top.get(method) if params is None else params
        registered, params = split_method(method, params)
        built = check_method(f"gym_eval.methods.{method}", registered, params, label=method)
        gym_systems = [env["system"] for env in gym["envs"].values()]
        _check_fits_systems(f"gym_eval.methods.{method}", built, config, gym_systems)


def check_studies(config: dict[str, Any]) -> None:
    """Each resolution study: entries that exist, are evaluated, run one model, and are
    ordered by strictly increasing cores (the convergence section's x axis)."""
    for study, levels in studies(config).items():
        key = f"resolution.{study}"
        check_study_levels(config, key, levels)
        cores = [build_partition(config, e).num_cores for e in levels]
        if any(b <= a for a, b in zip(cores, cores[1:], strict=False)):
            raise ConfigError(
                f"{key}: levels must be ordered coarse to fine (strictly increasing cores), got "
                + ", ".join(f"{e}: {c}" for e, c in zip(levels, cores, strict=True))
            )


def _check_fits_systems(key: str, method, config: dict[str, Any], names: list[str]) -> None:
    """A method with per-action-dimension parameters must fit every system it runs on."""
    check = getattr(method, "check_action_dim", None)
    for name in names if check else []:
        try:
            check(build_system(config, name).action_dim)
        except ValueError as exc:
            raise ConfigError(f"{key}: {exc} (system {name})") from exc


def check_gain_config(config: dict[str, Any], name: str, system: System) -> None:
    """``systems.<name>.gain.ball``: one positive half-axis per state dimension (or null)."""
    ball = (config["systems"][name].get("gain") or {}).get("ball")
    if ball is not None and (len(ball) != system.state_dim or min(ball) <= 0):
        raise ConfigError(
            f"systems.{name}.gain.ball: needs {system.state_dim} positive half-axes "
            f"({', '.join(system.state_names)}), got {ball!r}"
        )


def check_reference(config: dict[str, Any], name: str, system: System) -> None:
    """``systems.<name>.reference``: a 2-D state, at most 2 action dimensions (a fine
    tensor grid of actions beyond that is intractable), an evaluation block (the reference
    is rolled out from its initial states) and strictly finer second resolution."""
    block = reference_block(config, name)
    if block is None:
        return
    key = f"systems.{name}.reference"
    if system.state_dim != 2:
        raise ConfigError(f"{key}: needs a 2-D state, {name} has {system.state_dim}")
    if system.action_dim > 2:
        raise ConfigError(
            f"{key}: at most 2 action dimensions (a fine action grid), {name} has "
            f"{system.action_dim}; compare with the best method's return instead"
        )
    if not config["systems"][name].get("evaluation"):
        raise ConfigError(f"{key}: needs the entry's evaluation block (its initial states)")
    (f1, f2), (p1, p2) = block["factors"], block["action_points"]
    if not (f2 >= f1 and p2 >= p1 and (f2, p2) != (f1, p1)):
        raise ConfigError(
            f"{key}: the second resolution must be finer, got factors {[f1, f2]} and "
            f"action_points {[p1, p2]}"
        )
