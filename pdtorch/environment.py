"""What a run's results depend on besides its config: the code and the installed packages.

- :func:`code_hash` -- SHA-256 of the installed ``pdtorch`` package's Python, C++, schema and
  template files: it identifies the code without git (a wheel, a source tarball, an archive).
- :func:`lock_comparison` -- the running environment against the lock file
  (``requirements.lock``, beside the package in a checkout): equal, or each package that
  differs with both versions.
- :func:`stamp` -- both, with the version and the git commit, as one JSON-ready dict (the run's
  ``environment.json``, written by the workflow; the archive and ``pdtorch verify`` read it).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import platform
import re
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from .errors import InputError

LOCK_NAME = "requirements.lock"
PACKAGE_DIR = Path(__file__).resolve().parent

# The files whose bytes are the code: Python, the compiled kernels' C++ sources, the config
# schemas and the report's templates (never caches, build products or data files).
CODE_SUFFIXES = frozenset({".py", ".cpp", ".h", ".hpp", ".yaml", ".html", ".css"})

# Never in the lock and never compared: the installer itself (a venv brings its own pip).
NOT_LOCKED = frozenset({"pip"})

# requirements.lock's pins: `name==version` at the start of a line (pip-compile's format).
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def canonical(name: str) -> str:
    """A distribution's name as the package index compares it (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def code_files(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """The files :func:`code_hash` covers, by sorted relative path."""
    files = [
        p
        for p in package_dir.rglob("*")
        if p.suffix in CODE_SUFFIXES and p.is_file() and "__pycache__" not in p.parts
    ]
    return sorted(files, key=lambda p: p.relative_to(package_dir).as_posix())


def code_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 (hex) over the code files' sorted relative paths and bytes.

    Each file enters as its path, its length and its bytes, so that moving bytes from one
    file to the next, or renaming a file, changes the hash.
    """
    if package_dir == PACKAGE_DIR:
        return _own_code_hash()
    return _code_hash(package_dir)


@functools.cache
def _own_code_hash() -> str:
    return _code_hash(PACKAGE_DIR)


def _code_hash(package_dir: Path) -> str:
    digest = hashlib.sha256()
    for path in code_files(package_dir):
        data = path.read_bytes()
        rel = path.relative_to(package_dir).as_posix().encode()
        digest.update(b"%d:%s\n%d:" % (len(rel), rel, len(data)))
        digest.update(data)
    return digest.hexdigest()


def lock_path() -> Path | None:
    """The lock file of this pdtorch: the checkout's ``requirements.lock`` (None if absent,
    as in a wheel install)."""
    path = PACKAGE_DIR.parent / LOCK_NAME
    return path if path.is_file() else None


def read_lock(text: str, source: str = LOCK_NAME) -> dict[str, str]:
    """The pins of a lock file's text: canonical name -> exact version."""
    pins = {canonical(m[1]): m[2] for line in text.splitlines() if (m := _PIN.match(line))}
    if not pins:
        raise InputError(f"{source}: no `name==version` pins found; not a lock file")
    return pins


def installed_versions() -> dict[str, str]:
    """Every installed distribution but pdtorch itself and pdtorch plugins: name -> version.

    Plugins (distributions with a ``pdtorch.*`` entry point) are the user's own code, not
    the locked environment (the report lists them apart). Copies vendored inside another
    package are not installed distributions: setuptools puts its ``_vendor`` directory on
    ``sys.path`` when it is imported (``torch.utils.cpp_extension`` does), and counting
    them would make the comparison depend on what the process imported before.
    """
    out = {}
    for dist in importlib.metadata.distributions():
        if _vendored(dist):
            continue
        name = dist.metadata["Name"]
        if not name or canonical(name) == "pdtorch":
            continue
        if any(ep.group.startswith("pdtorch.") for ep in dist.entry_points):
            continue
        out[canonical(name)] = dist.version
    return out


def _vendored(dist: importlib.metadata.Distribution) -> bool:
    """Whether ``dist`` lives in a package's ``_vendor`` directory (pip's, setuptools'): the
    ``sys.path`` entry holding it is that directory (a venv under a ``_vendor`` path is not)."""
    return Path(str(dist.locate_file(""))).name == "_vendor"


class Difference(NamedTuple):
    """A package whose installed version is not the locked one (None: absent)."""

    name: str
    locked: str | None
    installed: str | None

    def line(self) -> str:
        locked = self.locked or "not in the lock"
        installed = self.installed or "not installed"
        return f"{self.name} {installed} (lock: {locked})"


def differences(locked: Mapping[str, str], installed: Mapping[str, str]) -> list[Difference]:
    """Each package whose version differs between the lock and the environment, by name."""
    names = sorted((set(locked) | set(installed)) - NOT_LOCKED)
    return [
        Difference(n, locked.get(n), installed.get(n))
        for n in names
        if locked.get(n) != installed.get(n)
    ]


class LockComparison(NamedTuple):
    """The running environment against a lock file."""

    lock: Path | None
    packages: int  # pins in the lock
    differences: list[Difference]

    @property
    def equal(self) -> bool:
        return self.lock is not None and not self.differences

    def line(self) -> str:
        """One line: equal, the differing packages with both versions, or no lock found."""
        if self.lock is None:
            return (
                f"no {LOCK_NAME} beside this pdtorch ({PACKAGE_DIR.parent}): "
                "the environment is not compared"
            )
        if not self.differences:
            return f"the environment is {self.lock.name}'s ({self.packages} packages)"
        return (
            f"the environment differs from {self.lock.name} in {len(self.differences)} "
            f"of its {self.packages} packages: " + ", ".join(d.line() for d in self.differences)
        )


def lock_comparison(lock: Path | None = None) -> LockComparison:
    """Compare the running environment with ``lock`` (default: :func:`lock_path`)."""
    lock = lock or lock_path()
    if lock is None:
        return LockComparison(None, 0, [])
    pins = read_lock(lock.read_text(), str(lock))
    return LockComparison(lock, len(pins), differences(pins, installed_versions()))


def git_commit(path: Path = PACKAGE_DIR) -> str | None:
    """The commit of the checkout pdtorch runs from (``+ uncommitted changes`` if dirty),
    None outside a git checkout."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(path), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(  # --no-optional-locks: never touch the repository's index
            ["git", "--no-optional-locks", "-C", str(path), "status", "--porcelain"]
            + ["--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    if not commit:
        return None
    return f"{commit} + uncommitted changes" if dirty else commit


def stamp(extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What identifies the running code and environment (a run's ``environment.json``)."""
    lock = lock_path()
    comparison = lock_comparison(lock)
    return {
        "pdtorch_version": importlib.metadata.version("pdtorch"),
        "code_hash": code_hash(),
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "lock_differences": [d._asdict() for d in comparison.differences],
        **(extra or {}),
    }
