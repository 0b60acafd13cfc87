"""Method and representation parameters, checked against their dataclasses.

The dataclass is the one source of truth: its fields are the parameter names, their type
hints the types, and its own ``__post_init__`` checks the values.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any

from ..errors import ConfigError


def check_method(key: str, name: str, params: dict[str, Any] | None, label: str | None = None):
    """Check the parameters of method ``name`` against its dataclass; the error names ``key``.

    The dataclass is the one source of truth: its fields are the parameter names, their type
    hints the types, and its own ``__post_init__`` checks the values. Returns the method,
    named ``label`` (its config name) if given.
    """
    from .. import derivation  # late: derivation imports the heavy parts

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
    from .. import representations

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
