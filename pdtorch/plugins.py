"""Systems, derivation methods and V-function representations from other packages.

pdtorch's three registries (``pdtorch.systems.REGISTRY``, ``pdtorch.derivation.REGISTRY``,
``pdtorch.representations.REGISTRY``) hold the built-in classes and, on first use, every
class that an installed distribution declares under the entry-point group of its kind:

======================  ============================================
group                   the class subclasses
======================  ============================================
``pdtorch.systems``     :class:`pdtorch.systems.base.System`
``pdtorch.methods``     :class:`pdtorch.derivation.base.Method`
``pdtorch.representations``  :class:`pdtorch.representations.base.Representation`
======================  ============================================

e.g. in a plugin's ``pyproject.toml``::

    [project.entry-points."pdtorch.systems"]
    cartpole_swingup = "cartpole_swingup.system:CartPoleSwingUp"

The entry point's name is the registry name and must equal the class's ``name``. A config may
also name classes itself, ``plugins: [my_module:MyMethod]`` (see :func:`register_config`).
Every ``pdtorch`` process finds the same entry points, so the Snakefile's validation, every
job and the report see the same registry. A broken plugin (it does not import, is not a
subclass of its kind, or its name clashes with a built-in or another plugin) is left out with a
warning, one line naming the entry point and its package: configs that do not name it run, and
``pdtorch plugins`` lists it as broken with the reason. A config that names it (or the name it
clashes over: which class was meant is unknown) fails in that one line.
"""

from __future__ import annotations

import collections
import importlib
import importlib.metadata
import logging
import os
import sys
from collections.abc import Iterable
from typing import Any

from . import identity
from .errors import ConfigError

log = logging.getLogger("pdtorch.plugins")

# registry kind -> entry-point group
GROUPS = {
    "system": "pdtorch.systems",
    "derivation method": "pdtorch.methods",
    "representation": "pdtorch.representations",
}


class PluginError(ConfigError):
    """A plugin that cannot be used: it does not load, is of the wrong kind, or clashes."""

    prefix = "plugin error"


class Registry(collections.UserDict):
    """A name -> class mapping: the built-ins, plus the entry points of ``group`` on first use.

    Loading is deferred until the registry is first read, so that ``import pdtorch`` stays cheap
    and a broken plugin is reported where pdtorch reports user errors (one line), not as an
    import-time traceback.
    """

    def __init__(self, kind: str, base: type, builtins: dict[str, type]):
        self.kind = kind
        self.base = base
        self.builtins = dict(builtins)
        self.origins: dict[str, str] = dict.fromkeys(builtins, "pdtorch (built in)")
        self.broken: dict[str, str] = {}  # name -> why its entry point was left out (one line)
        # name -> "distribution version" of a plugin's class (None: pdtorch's, or a module
        # that no installed distribution holds)
        self.distributions: dict[str, str | None] = {}
        self._identities: dict[str, tuple[type, dict[str, Any]]] = {}
        self._data: dict[str, type] | None = None

    @property
    def data(self) -> dict[str, type]:  # UserDict's storage, filled on first access
        if self._data is None:
            data = dict(self.builtins)
            self._data = data  # before loading: a plugin that imports pdtorch sees the built-ins
            try:
                for ep in entry_points(GROUPS[self.kind]):
                    try:
                        self._add_entry_point(data, ep)
                    except PluginError as exc:
                        self._leave_out(data, ep.name, exc.one_line())
            except BaseException:
                self._data = None  # report it again on the next access
                raise
        return self._data

    def _leave_out(self, data: dict[str, type], name: str, reason: str) -> None:
        """Record a broken entry point (and warn, one line); a plugin it clashed with goes
        too, since which of the two a config means is unknown."""
        if name in data and name not in self.builtins:
            del data[name]
            self.distributions.pop(name, None)
        self.broken[name] = reason
        log.warning("%s; left out: a config that names %r fails", reason, name)

    def unusable(self, name: str) -> str | None:
        """Why ``name`` cannot be used (its plugin is broken, or clashes), else None."""
        self.data  # noqa: B018 - load the entry points first
        return self.broken.get(name)

    @data.setter
    def data(self, value: dict[str, type]) -> None:  # UserDict.__init__ is not called
        self._data = dict(value)

    def _add_entry_point(self, data: dict[str, type], ep: importlib.metadata.EntryPoint) -> None:
        dist = ep.dist
        package = f"{dist.name} {dist.version}" if dist is not None else "an unknown package"
        what = f"{self.kind} plugin {ep.name!r} ({ep.value}, entry point {ep.group} of {package})"
        try:
            cls = ep.load()
        except Exception as exc:
            raise PluginError(f"{what} failed to load: {type(exc).__name__}: {exc}") from exc
        self._check(cls, ep.name, what)
        self.add(data, ep.name, cls, package, what)
        if dist is not None:
            self.distributions.setdefault(ep.name, f"{dist.name} {dist.version}")

    def _check(self, cls: Any, name: str, what: str) -> None:
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise PluginError(
                f"{what} is {cls!r}, not a subclass of {self.base.__module__}.{self.base.__name__}"
            )
        if getattr(cls, "name", None) != name:
            raise PluginError(
                f"{what}: its class {cls.__name__} is named {getattr(cls, 'name', None)!r}; the "
                f"entry point's name must be the class's name attribute"
            )

    def add(self, data: dict[str, type], name: str, cls: type, origin: str, what: str) -> None:
        """Add ``cls`` under ``name`` unless another class has that name already."""
        if name in data and data[name] is not cls:
            raise PluginError(
                f"{what} clashes with the {self.kind} {name!r} of {self.origins.get(name, '?')} "
                f"({data[name].__module__}.{data[name].__qualname__}); rename one of them"
            )
        data[name] = cls
        self.origins.setdefault(name, origin)

    def identity(self, name: str) -> dict[str, Any]:
        """The code identity of the class registered as ``name`` (:mod:`pdtorch.identity`),
        with its plugin distribution; computed once per class and process."""
        cls = self[name]
        cached = self._identities.get(name)
        if cached is None or cached[0] is not cls:
            if name not in self.distributions and name not in self.builtins:
                self.distributions[name] = distribution_of(cls)
            cached = (cls, identity.identity(cls, self.distributions.get(name)))
            self._identities[name] = cached
        return cached[1]


def distribution_of(cls: type) -> str | None:
    """``"name version"`` of the installed distribution holding ``cls``'s top-level package,
    or None (a module beside the config)."""
    top = cls.__module__.split(".")[0]
    names = importlib.metadata.packages_distributions().get(top) or []
    for name in names:
        try:
            return f"{name} {importlib.metadata.version(name)}"
        except importlib.metadata.PackageNotFoundError:
            continue
    return None


def entry_points(group: str) -> list[importlib.metadata.EntryPoint]:
    """The installed entry points of ``group``, each once (a distribution found twice on
    ``sys.path``, e.g. an editable install, declares its entry points once)."""
    seen: dict[tuple[str, str], importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=group):
        seen.setdefault((ep.name, ep.value), ep)
    return sorted(seen.values(), key=lambda ep: ep.name)


def import_class(spec: str) -> type:
    """The class named ``module.path:Class``. The working directory is searched too (after
    the installed packages), so a module beside the workflow's config works in every job."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise PluginError(f"plugins: {spec!r} is not of the form module.path:Class")
    cwd = os.getcwd()
    added = cwd not in sys.path
    if added:
        sys.path.append(cwd)
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise PluginError(f"plugins: {spec} failed to import: {type(exc).__name__}: {exc}") from exc
    finally:
        if added:
            sys.path.remove(cwd)
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PluginError(f"plugins: module {module_name} has no {attr!r} (from {spec!r})")
        obj = getattr(obj, part)
    return obj


def register_config(specs: Iterable[str] | None, registries: Iterable[Registry]) -> None:
    """Register the classes a config names under ``plugins:`` (``module.path:Class``) in the
    one of ``registries`` (pdtorch's three) whose base class they subclass, under their
    ``name`` attribute. Registering the same class again is a no-op, so validating a config
    twice is."""
    if not specs:
        return
    registries = list(registries)
    for spec in specs:
        cls = import_class(spec)
        fits = [r for r in registries if isinstance(cls, type) and issubclass(cls, r.base)]
        if not fits:
            raise PluginError(
                f"plugins: {spec} is {cls!r}, not a pdtorch System, derivation Method or "
                f"Representation subclass"
            )
        reg = fits[0]
        name = getattr(cls, "name", None)
        what = f"{reg.kind} plugin {name!r} ({spec}, from the config's plugins)"
        reg._check(cls, name, what)
        reg.add(reg.data, name, cls, f"the config's plugins ({spec})", what)


def describe(registries: Iterable[Registry]) -> list[str]:
    """One line per registered class: kind, name, where it comes from (``pdtorch plugins``);
    then one per broken entry point: kind, name, ``broken:`` and the reason."""
    lines = []
    for reg in registries:
        for name in sorted(reg):
            lines.append(f"{reg.kind}\t{name}\t{reg.origins.get(name, '?')}")
        for name in sorted(reg.broken):
            lines.append(f"{reg.kind}\t{name}\tbroken: {reg.broken[name]}")
    return lines
