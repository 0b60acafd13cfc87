"""What a derivation method may cost on a system: per-system parameters and the candidate cap.

A method's parameters come from the config's ``methods.<name>`` entry, the same on every
system. Where one of them is infeasible on a system (a fine grid of 31 points per axis is
31^4 = 923,521 candidates per decision on a 4-D action box), that system overrides it:
``systems.<s>.method_params.<name>`` is merged over ``methods.<name>`` for the evaluations of
``<s>`` only, so the method keeps its name (its rows, tests and claims) with other
parameters there. The top-level ``max_candidates`` caps the model evaluations of G one
decision may make (``Method.evaluations_per_decision``): a method whose parameters would need
more on some evaluated system is a config error naming the parameters, the system and the
count, before any job runs.
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError

DEFAULT_MAX_CANDIDATES = 100_000


def overrides(config: dict[str, Any], system: str) -> dict[str, dict[str, Any]]:
    """``systems.<system>.method_params``: method name -> its parameter overrides there."""
    block = config["systems"][system].get("method_params") or {}
    return {name: dict(params or {}) for name, params in block.items()}


def method_entry(config: dict[str, Any], system: str, method: str) -> dict[str, Any] | None:
    """The entry of ``method`` on ``system``: ``methods.<method>`` with the system's overrides
    on top (what the evaluate jobs of ``system`` run, and their rerun trigger). Without
    overrides it is the methods block's entry itself (``null`` stays ``null``), so the rerun
    trigger of a system without ``method_params`` is what it was before they existed."""
    base = config["methods"].get(method)
    extra = overrides(config, system).get(method)
    if not extra:
        return base
    return {**(base or {}), **extra}


def params_key(config: dict[str, Any], system: str, method: str) -> str:
    """The config key that sets the parameters of ``method`` on ``system``."""
    if method in overrides(config, system):
        return f"systems.{system}.method_params.{method}"
    return f"methods.{method}"


def max_candidates(config: dict[str, Any]) -> int:
    return int(config.get("max_candidates", DEFAULT_MAX_CANDIDATES))


def check(config: dict[str, Any]) -> list[str]:
    """Every system's method overrides and every evaluated method's candidates per decision.

    Returns one warning line per method that does not declare its cost on a system
    (``evaluations_per_decision`` is ``None``), where the cap cannot be checked:
    ``pdtorch check`` and the workflow's validation print them (:func:`undeclared_costs`)."""
    undeclared: list[str] = []
    from . import builders, keys
    from .params import check_method

    methods = config.get("methods") or {}
    cap = max_candidates(config)
    for system, sc in config["systems"].items():
        for method, params in overrides(config, system).items():
            key = f"systems.{system}.method_params.{method}"
            if method not in methods:
                raise ConfigError(
                    f"{key}: {method} is not in the methods block (it has: {', '.join(methods)})"
                )
            if "method" in params:
                raise ConfigError(
                    f"{key}.method: a system may set a method's parameters, not which method "
                    f"runs (that is methods.{method}.method)"
                )
        if not sc.get("evaluation"):
            continue
        model = builders.build_system(config, system)
        discrete = int(builders.build_actions(config, system, model).shape[0])
        evaluated = {
            m
            for rep in sc["representations"]
            for m in keys.representation_methods(config, system, rep)
        }
        for method in [m for m in methods if m in evaluated or m in overrides(config, system)]:
            key = params_key(config, system, method)
            registered, params = builders.split_method(method, method_entry(config, system, method))
            built = check_method(key, registered, params, label=method)
            check_dim = getattr(built, "check_action_dim", None)
            if check_dim is not None:
                try:
                    check_dim(model.action_dim)
                except ValueError as exc:
                    raise ConfigError(f"{key}: {exc} (system {system})") from exc
            need = built.evaluations_per_decision(model.action_dim, discrete)
            if need is None:
                undeclared.append(
                    f"{key}: {registered} does not declare its model evaluations per decision "
                    f"(Method.evaluations_per_decision returns None), so max_candidates = "
                    f"{cap:,} is not checked for it on {system}"
                )
            if need is not None and need > cap:
                shown = ", ".join(f"{k}: {v}" for k, v in params.items()) or "defaults"
                raise ConfigError(
                    f"{key} ({shown}) needs {need:,} candidates per decision on {system} "
                    f"({model.action_dim} action dimensions, {discrete} discrete actions), more "
                    f"than max_candidates = {cap:,}: set smaller ones for it in "
                    f"systems.{system}.method_params.{method} or raise max_candidates"
                )
    return undeclared


def undeclared_costs(config: dict[str, Any]) -> list[str]:
    """The warning lines of :func:`check` for a validated config (one per method and system
    where the method does not declare its cost)."""
    return check(config)
