"""Loading a run config: YAML in, the schema checked and its defaults filled, then the checks.

:func:`validate` checks a config against the JSON schema shipped with the package
(``pdtorch/schemas/config.schema.yaml``: structure, types, ranges), fills the schema's
defaults, then runs :func:`pdtorch.config.checks.check` (what only the library knows) and
names the offending key. :func:`load` reads a file and calls it.
"""

from __future__ import annotations

import copy
import functools
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ..errors import ConfigError
from .checks import check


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
