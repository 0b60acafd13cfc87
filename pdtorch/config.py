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

One owner: :func:`validate` checks a config against the JSON schema shipped with the package
(``pdtorch/schemas/config.schema.yaml``: structure, types, ranges), fills the schema's
defaults, then checks what only the library knows (system names and parameters, method names
and parameters, from their dataclasses) and names the offending key. :func:`load` reads a
file and calls it; every ``pdtorch`` command and the Snakefile go through it, so a bad
config gives the same one line (``invalid config: ...``) everywhere.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any

import torch
import yaml

from . import systems
from .errors import ConfigError
from .fuzzy import FuzzyPartition, make_cores
from .sampling import action_grid
from .systems.base import DTYPE, System

__all__ = ["ConfigError", "load", "validate"]


def load(path: str | Path) -> dict[str, Any]:
    """Read the YAML config at ``path`` and :func:`validate` it (defaults filled in)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file {path} does not exist")
    if not path.is_file():
        raise ConfigError(f"config file {path} is not a file")
    try:
        config = yaml.safe_load(path.read_text())
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        raise ConfigError(f"{where}: YAML syntax error: {exc.problem or exc.context}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not a YAML file: {exc}") from None
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: a config must be a mapping, got {type(config).__name__}")
    return validate(config)


def validate(config: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``config``, checked, with every default filled in; else :class:`ConfigError`.

    The schema first (its first error, explained in one line naming the key), then
    :func:`check`. Validating an already validated config returns an equal one.
    """
    config = copy.deepcopy(config)
    error = next(iter(_validator().iter_errors(config)), None)
    if error is not None:
        raise ConfigError(_explain(error))
    gym = config.get("gym_eval")
    if gym is not None:
        gym.setdefault("seed", config["seed"])  # a default the schema cannot state
    check(config)
    return config


@functools.cache
def schema() -> dict[str, Any]:
    """The JSON schema of a run config (package data)."""
    text = resources.files("pdtorch").joinpath("schemas/config.schema.yaml").read_text()
    return yaml.safe_load(text)


@functools.cache
def _validator_class():
    from jsonschema import Draft202012Validator, validators  # late: only where configs load

    properties = Draft202012Validator.VALIDATORS["properties"]

    def set_defaults(validator, props, instance, sub):
        # fill a missing key with (a copy of) its default, then descend: nested defaults too
        if isinstance(instance, dict):
            for name, prop in props.items():
                if "default" in prop and name not in instance:
                    instance[name] = copy.deepcopy(prop["default"])
        yield from properties(validator, props, instance, sub)

    return validators.extend(Draft202012Validator, {"properties": set_defaults})


def _validator():
    return _validator_class()(schema())


def _config_key(error) -> str:
    """The dotted key of a jsonschema error, e.g. ``systems.pendulum.grid[0].count``."""
    parts = [f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path]
    return "".join(parts).lstrip(".") or "(top level)"


def _explain(error) -> str:
    """One line naming the bad key for a (possibly nested oneOf) schema error."""
    from jsonschema.exceptions import best_match

    while error.context:  # oneOf/anyOf: the schema's own explanation, else the closest branch
        if "x-message" in error.schema:
            return f"config key {_config_key(error)}: {error.schema['x-message']}"
        error = best_match(error.context)
    key = _config_key(error)
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(allowed))
        where = f"{key}." if key != "(top level)" else ""
        return (
            f"unknown config key {', '.join(where + u for u in unknown)}; "
            f"allowed keys{' in ' + key if where else ''}: {', '.join(allowed) or '(none)'}"
        )
    return f"config key {key}: {error.message}"


def system_config(config: dict[str, Any], name: str) -> dict[str, Any]:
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


def build_system(config: dict[str, Any], name: str) -> System:
    params = system_config(config, name).get("params") or {}  # outside the try: its own key
    try:
        return systems.make(model_name(config, name), **params)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"systems.{name}.params: {exc}") from exc


def method_spec(config: dict[str, Any], name: str) -> tuple[str, dict[str, Any]]:
    """The registered method and its parameters of ``methods.<name>``.

    ``methods.<name>.method`` names the registered method (default: ``name`` itself), so that
    one method can run under several names with other parameters, e.g.
    ``chebyshev_refined: {method: chebyshev, refine_steps: 10}`` beside ``chebyshev``.
    """
    methods = config.get("methods") or {}
    if name not in methods:
        raise ConfigError(
            f"methods.{name}: not in this config; it has: {', '.join(methods) or '(none)'}"
        )
    return split_method(name, methods[name])


def split_method(name: str, params: dict[str, Any] | None) -> tuple[str, dict[str, Any]]:
    """``(registered method, parameters)`` of a method entry ``name: params``."""
    params = dict(params or {})
    return params.pop("method", None) or name, params


def build_method(config: dict[str, Any], name: str):
    """The method of ``methods.<name>`` (see :func:`method_spec`), named ``name``."""
    registered, params = method_spec(config, name)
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
    low, high = system.state_bounds()
    cores = []
    for d, spec in enumerate(grid):
        key = f"systems.{name}.grid[{d}] ({system.state_names[d]})"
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
    model = model_name(config, name)
    return {
        "system": name,
        **({"model": model} if model != name else {}),  # the paper's entries keep their hash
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


def improvement_block(config: dict[str, Any], name: str) -> dict[str, Any] | None:
    """``systems.<name>.improvement`` (defaults filled) or None: the critic improvement."""
    return system_config(config, name).get("improvement")


def improvement_method(config: dict[str, Any], name: str):
    """(config name, method) of the improvement's ``method``: an entry of the methods block
    (its parameters) or a registered method, with the block's ``params`` on top."""
    block = improvement_block(config, name) or {}
    label = block.get("method", "chebyshev_refined")
    key = f"systems.{name}.improvement"
    top = config.get("methods") or {}
    registered, params = split_method(label, top.get(label))
    params.update(block.get("params") or {})
    from . import derivation

    if label not in top and registered not in derivation.REGISTRY:
        raise ConfigError(
            f"{key}.method: unknown method {label!r}; give an entry of the methods block "
            f"({', '.join(top) or 'none'}) or a registered method ({', '.join(derivation.names())})"
        )
    return label, check_method(key, registered, params, label=label)


def improvement_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the improved critic of ``name`` depends on: the V-function's key, the resolved
    method and the block (rounds, tolerance, epsilon, chunk size)."""
    block = dict(improvement_block(config, name) or {})
    label, method = improvement_method(config, name)
    block.pop("params", None)
    return {
        **viteration_key(config, name),
        "improvement": {**block, "method": label, "method_params": method.params()},
    }


def improvement_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(improvement_key(config, name))


def critic_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """The key of the V-function that feeds ``name``'s representations, evaluations and
    gains: the improved critic's when the system has an improvement block, else V-iteration's."""
    if improvement_block(config, name) is not None:
        return improvement_key(config, name)
    return viteration_key(config, name)


def critic_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(critic_key(config, name))


def representation_params(config: dict[str, Any], name: str, representation: str) -> dict:
    """The parameters of ``systems.<name>.representations.<representation>`` (no ``methods``)."""
    reps = system_config(config, name).get("representations") or {"multilinear": {}}
    if representation not in reps:
        raise ConfigError(
            f"systems.{name}.representations.{representation}: not in this config; it has: "
            f"{', '.join(reps)}"
        )
    return {k: v for k, v in (reps[representation] or {}).items() if k != "methods"}


# The methods every evaluated system runs on its multilinear V-function: the statistics'
# baselines (pdtorch.stats.BASELINES) and the paper's methods (pdtorch.report.claims).
MULTILINEAR_METHODS = ("discrete", "fine_grid", "chebyshev")


def representation_methods(config: dict[str, Any], name: str, representation: str) -> list[str]:
    """The methods evaluated on ``representation`` of system ``name`` (null: all, config order)."""
    reps = system_config(config, name).get("representations") or {"multilinear": {}}
    chosen = (reps.get(representation) or {}).get("methods")
    return list(config.get("methods") or {}) if chosen is None else list(chosen)


def representation_key(config: dict[str, Any], name: str, representation: str) -> dict:
    """What a representation's artifact of ``name`` depends on: the V-function's key + params."""
    return {
        **critic_key(config, name),
        "representation": representation,
        "representation_params": representation_params(config, name, representation),
    }


def representation_hash(config: dict[str, Any], name: str, representation: str) -> str:
    return stable_hash(representation_key(config, name, representation))


def gym_eval_key(config: dict[str, Any]) -> dict[str, Any]:
    """The resolved ``gym_eval`` block of a validated config: what the gym-eval stage reads.

    ``{"envs": {id: {"system", "episodes"}}, "methods": {name: params}, "seed", "batch",
    "ci"}``; a method given as a name or as null takes its parameters from the ``methods``
    block; ``ci`` holds the ``stats`` block's ``confidence`` and ``n_resamples`` (the
    returns' bootstrap CIs are :func:`pdtorch.stats.bootstrap_ci`, as every other CI).
    """
    block = config["gym_eval"]
    methods = block["methods"]
    if not isinstance(methods, dict):
        methods = dict.fromkeys(methods)
    top = config.get("methods") or {}
    return {
        "envs": {
            eid: {"system": env["system"], "episodes": env["episodes"]}
            for eid, env in block["envs"].items()
        },
        "methods": {
            name: dict((top.get(name) or {}) if params is None else params)
            for name, params in methods.items()
        },
        "seed": block["seed"],
        "batch": block["batch"],
        "ci": {
            "confidence": config["stats"]["confidence"],
            "n_resamples": config["stats"]["resamples"],
        },
    }


def check(config: dict[str, Any]) -> None:
    """Semantic checks of a (schema-valid) config; raises :class:`ConfigError` naming the key."""
    if not config.get("systems"):
        raise ConfigError("systems: at least one system is needed")
    for name in config["systems"]:
        model = model_name(config, name)
        if model not in systems.REGISTRY:
            key = f"systems.{name}" + (".model" if model != name else "")
            hint = "" if model != name else " (or give its model: a registered system)"
            raise ConfigError(
                f"{key}: unknown system {model!r}{hint}; valid systems: "
                f"{', '.join(systems.names())}"
            )
        system = build_system(config, name)
        build_partition(config, name, system)
        build_actions(config, name, system)
        from .gain import check_gain_config  # the gain block's ball needs the state dimension

        check_gain_config(config, name, system)
        if improvement_block(config, name) is not None:
            improvement_method(config, name)
    evaluated = [s for s, c in config["systems"].items() if c.get("evaluation")]
    for name in evaluated:
        # the report's tables, figures and claims are about the paper's V-function
        reps = config["systems"][name].get("representations") or {"multilinear": {}}
        if "multilinear" not in reps:
            raise ConfigError(
                f"systems.{name}.representations: multilinear (the paper's V-function) must be "
                f"one of them, got {', '.join(reps)}"
            )
        chosen = representation_methods(config, name, "multilinear")
        needed = [m for m in MULTILINEAR_METHODS if m in (config.get("methods") or {})]
        missing = [m for m in needed if m not in chosen]
        if missing:
            raise ConfigError(
                f"systems.{name}.representations.multilinear.methods: needs "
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
    for method in config.get("methods") or {}:
        built = build_method(config, method)
        _check_fits_systems(f"methods.{method}", built, config, evaluated)
    check_studies(config)
    gym = config.get("gym_eval") or {}
    from .gym import lookup_env  # the gym catalog (light: no gymnasium)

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


def studies(config: dict[str, Any]) -> dict[str, list[str]]:
    """The ``resolution`` block: study name -> its system entries, coarse to fine (or ``{}``)."""
    return {k: list(v) for k, v in (config.get("resolution") or {}).items()}


def check_studies(config: dict[str, Any]) -> None:
    """Each resolution study: entries that exist, are evaluated, run one model, and are
    ordered by strictly increasing cores (the convergence section's x axis)."""
    for study, levels in studies(config).items():
        key = f"resolution.{study}"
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


def check_method(key: str, name: str, params: dict[str, Any] | None, label: str | None = None):
    """Check the parameters of method ``name`` against its dataclass; the error names ``key``.

    The dataclass is the one source of truth: its fields are the parameter names, their type
    hints the types, and its own ``__post_init__`` checks the values. Returns the method,
    named ``label`` (its config name) if given.
    """
    from . import derivation  # late: derivation imports the heavy parts

    if label not in (None, name) and name not in derivation.REGISTRY:
        raise ConfigError(
            f"{key}.method: unknown derivation method {name!r}; valid derivation methods: "
            f"{', '.join(derivation.names())}"
        )
    method = _check_params(key, derivation.REGISTRY, derivation.make, name, params)
    if label is not None and label != name:
        method = dataclasses.replace(method)
        object.__setattr__(method, "name", label)
    return method


def check_representation(key: str, name: str, params: dict[str, Any] | None):
    """As :func:`check_method`, for V-function representation ``name``; returns the recipe."""
    from . import representations

    return _check_params(key, representations.REGISTRY, representations.make, name, params)


def _check_params(key: str, registry: dict, make, name: str, params: dict[str, Any] | None):
    params = params or {}
    cls = registry.get(name)
    if cls is not None:
        hints = typing.get_type_hints(cls)
        for field in dataclasses.fields(cls):
            if field.name in params and not _fits(params[field.name], hints[field.name]):
                raise ConfigError(
                    f"{key}.{field.name}: expected {_describe(hints[field.name])}, "
                    f"got {params[field.name]!r}"
                )
    try:
        return make(name, **params)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{key}: {exc}") from exc


def _fits(value: Any, hint: Any) -> bool:
    """Whether a YAML value fits a dataclass field's type hint (a YAML list fits a tuple)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_fits(value, a) for a in args)
    if origin is typing.Literal:
        return value in args
    if origin in (tuple, list):
        if not isinstance(value, list | tuple) or not value:
            return False
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            return len(value) == len(args) and all(map(_fits, value, args))
        return all(_fits(v, args[0]) for v in value) if args else True
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    return True  # any other hint: the class's own checks decide


def _describe(hint: Any) -> str:
    """A type hint in config words: ``int | tuple[int, ...]`` -> "an integer or a list of ..."."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is typing.Literal:
        return "one of " + ", ".join(map(repr, args))
    if origin in (tuple, list):
        return f"a non-empty list of {_describe(args[0]).removeprefix('a ').removeprefix('an ')}s"
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}
    return names.get(hint, getattr(hint, "__name__", str(hint)))
