"""Code identity: what made an artifact, as a hash of the source of the classes behind it.

A result is stale when the code that made it changed, not only its config. The *code hash*
of a registered class (a system, a derivation method, a representation; built in or from a
plugin) is a SHA-256 over

- the source files of the module defining the class and of the modules defining every class
  of its MRO that is pdtorch's or the class's own package's (``pdtorch/systems/pendulum.py``
  and ``pdtorch/systems/base.py`` for the pendulum; a plugin system's module and
  ``pdtorch/systems/base.py``), whatever their path on disk (the module name and the bytes);
- and, transitively, the modules of the same family that those modules use by name (their
  module globals): the same sub-package of pdtorch (``pdtorch.derivation.chebyshev`` uses
  ``chebyshev_poly`` and ``gradient``), or the same top-level package for a plugin;
- the modules a class names in its ``code_modules`` class attribute (a module it imports
  only inside a function, e.g. the B-spline's lean layout);
- for a plugin, its distribution's name and version.

Not hashed: pdtorch's stage machinery outside the class's sub-package (sampling, V-iteration,
the fuzzy grid, evaluation, the compiled kernels) and every third-party package: those are
the installed pdtorch and its dependencies, whose versions and commit the report's provenance
records. Editing them reruns nothing by itself; that is the choice that keeps a change there
from rerunning every job of every run (rerun with ``snakemake --forcerun <rule>``).

A comment or docstring edit in a hashed file changes the hash (it may rerun); an edit
anywhere else in pdtorch does not.

A *code record* (stored in every artifact and beside every table) maps a role to the
classes of that role that made the result: ``{"system": {"pendulum": identity}, "method":
{...}, "representation": {...}}``; an identity is ``{"class": "module.Qualname", "hash":
<64 hex digits>, "distribution": "name version" or None}``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import os
import sys
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any

ROLES = ("system", "method", "representation")
SHOWN = 12  # hex digits of a hash in a message


def family(module: str) -> str:
    """The modules a class's code may use and still belong to it: pdtorch's sub-package
    (``pdtorch.systems``), else the top-level package (a plugin's)."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "pdtorch" else parts[0]


def _owned(module: str, home: str) -> bool:
    """Whether ``module`` is code of a class of top-level package ``home``: pdtorch's or the
    class's own package's (not the standard library, torch or another third party)."""
    top = module.split(".")[0]
    return top in ("pdtorch", home) and top not in sys.stdlib_module_names


def class_modules(cls: type) -> list[str]:
    """The names of the modules whose source makes up ``cls``'s code hash (sorted)."""
    home = cls.__module__.split(".")[0]
    todo = [k.__module__ for k in cls.__mro__ if _owned(k.__module__, home)]
    for extra in getattr(cls, "code_modules", ()):
        importlib.import_module(extra)
        todo.append(extra)
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen or name not in sys.modules:
            continue
        seen.add(name)
        own = family(name)
        for value in vars(sys.modules[name]).values():
            used = value.__name__ if isinstance(value, types.ModuleType) else None
            if used is None:
                used = getattr(value, "__module__", None) if callable(value) else None
            if isinstance(used, str) and used not in seen and family(used) == own:
                todo.append(used)
    return sorted(seen)


def _source(name: str) -> bytes:
    """A module's source bytes (its name only for a module without a file)."""
    module = sys.modules[name]
    try:
        path = inspect.getsourcefile(module)
    except TypeError:  # a built-in module
        path = None
    if not path or not os.path.exists(path):
        return b"<no source file>"
    return Path(path).read_bytes()


def code_hash(cls: type, distribution: str | None = None) -> str:
    """The SHA-256 (hex) of ``cls``'s code: see the module docstring."""
    digest = hashlib.sha256(b"pdtorch code identity 1\n")
    if distribution:
        digest.update(f"distribution {distribution}\n".encode())
    for name in class_modules(cls):
        source = _source(name)
        digest.update(f"module {name} {len(source)}\n".encode())
        digest.update(source)
    return digest.hexdigest()


def identity(cls: type, distribution: str | None = None) -> dict[str, Any]:
    """The identity of ``cls`` as a code record stores it (``distribution``: a plugin's
    ``"name version"``, None for pdtorch's own classes)."""
    return {
        "class": f"{cls.__module__}.{cls.__qualname__}",
        "hash": code_hash(cls, distribution),
        "distribution": distribution,
    }


def merge(*records: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """The union of code records (a later record's entry wins; they agree in a run)."""
    out: dict[str, dict[str, Any]] = {}
    for record in records:
        for role, classes in record.items():
            out.setdefault(role, {}).update(classes)
    return {role: dict(sorted(classes.items())) for role, classes in sorted(out.items())}


def short(digest: str | None) -> str:
    return f"{digest[:SHOWN]}…" if digest else "none"


def stale_code(found: Any, expected: Mapping[str, Mapping[str, Any]]) -> str | None:
    """Why a result whose code record is ``found`` was not made by the ``expected`` classes,
    naming the first class that differs, or None if it was. ``found`` may be anything an old
    or foreign file holds."""
    found = found if isinstance(found, Mapping) else {}

    def order(role: str) -> tuple[int, str]:
        return (ROLES.index(role) if role in ROLES else len(ROLES), role)

    for role in sorted(expected, key=order):
        classes = found.get(role)
        for name, want in sorted(expected[role].items()):
            got = classes.get(name) if isinstance(classes, Mapping) else None
            got_hash = got.get("hash") if isinstance(got, Mapping) else None
            if got_hash == want["hash"]:
                continue
            if got_hash is None:
                return (
                    f"records no code hash of {role} class {name} (made before code hashes "
                    f"were recorded, or by another class): it may be stale"
                )
            what = f"{role} class {name}"
            if got.get("distribution") != want.get("distribution"):
                change = (
                    f"the {role}'s distribution changed ({got.get('distribution') or 'pdtorch'}"
                    f" -> {want.get('distribution') or 'pdtorch'})"
                )
            else:
                change = f"the {role}'s code changed"
            return (
                f"was made by {what} with code hash {short(got_hash)} but the installed code "
                f"gives {short(want['hash'])}: {change}"
            )
    return None


def sidecar(table: str | os.PathLike) -> Path:
    """Where a table's code record lives: ``<name>.code.json`` beside ``<name>.csv``."""
    return Path(table).with_suffix(".code.json")


def package_hash(packages: list[str]) -> str:
    """The SHA-256 of the source files (``*.py``, by path relative to the package) of the
    importable top-level ``packages`` (a plugin distribution's content)."""
    digest = hashlib.sha256(b"pdtorch package content 1\n")
    for top in sorted(packages):
        spec = importlib.util.find_spec(top)
        if spec is None:
            digest.update(f"missing {top}\n".encode())
            continue
        if spec.submodule_search_locations:
            roots = [Path(p) for p in spec.submodule_search_locations]
            files = sorted(
                (f.relative_to(root.parent).as_posix(), f)
                for root in roots
                for f in root.rglob("*.py")
            )
        else:
            files = [(Path(spec.origin).name, Path(spec.origin))] if spec.origin else []
        for rel, path in files:
            data = path.read_bytes()
            digest.update(f"file {rel} {len(data)}\n".encode())
            digest.update(data)
    return digest.hexdigest()
