"""Artifact I/O: atomic writes, versioned formats, and checks that an artifact fits its use.

Artifacts are ``torch.save`` dictionaries with a ``format`` tag (``pdtorch.<kind>/<version>``),
the ``system`` they belong to, the ``config_hash`` of the configuration that produced them and
the ``code`` record of the classes that did (:mod:`pdtorch.identity`). Loading checks, in this
order, so that the first failure names the true cause: the file exists; it is readable (else
it is *corrupt*: moved aside to ``<name>.corrupt`` so that a rerun of Snakemake remakes it);
its kind and version; its system; its config hash; its code record. Every failure is one line
naming the path and the rule that remakes the artifact.

An artifact's bytes depend on its content only: the zip archive inside has a fixed name (not
the temporary file's), and no timing is stored in it (timings go beside it, in the stage's
summary or log), so two identical runs write identical files.

A readable artifact that fails a later check is *wrong* for its place. A workflow job (the
environment variable :data:`MOVE_WRONG_ASIDE` is set by the Snakefile) moves it aside to
``<name>.rejected`` as well, so that the next run remakes it instead of failing the same way;
a command run by hand or a library call leaves it where it is (it may be a good file handed to
the wrong use).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import torch

from . import identity
from .errors import UserError

FORMAT_VERSION = 1

# The stage (Snakemake rule and `pdtorch` command) that makes each kind of artifact, where one
# stage makes every artifact of the kind; a caller names it otherwise (``stage=``: the
# V-function of a representation is made by its own stage, see pdtorch.vfunction).
STAGE = {"transitions": "sample", "vfunction": "viterate"}

# Set (to 1) in the environment of the workflow's jobs: a wrong artifact or table at a path of
# the run's layout is moved aside, so that rerunning Snakemake remakes it.
MOVE_WRONG_ASIDE = "PDTORCH_MOVE_WRONG_ASIDE"


class ArtifactError(UserError, RuntimeError):
    """An artifact is missing, corrupt, of the wrong kind or version, or does not fit its use."""


class CorruptArtifactError(ArtifactError):
    """An artifact file that cannot be read (truncated, overwritten, not a torch file)."""


class WriteError(UserError, RuntimeError):
    """Writing an output failed (disk full, no permission ...); nothing partial is left.

    ``errno`` is the cause's error number (``errno.ENOSPC`` for a full disk).
    """

    def __init__(self, message: str, errno_: int):
        super().__init__(message)
        self.errno = errno_


def remade_by(kind: str, stage: str | None = None) -> str:
    """``rule <stage> (`pdtorch <stage>`)``: what remakes an artifact of ``kind``."""
    stage = stage or STAGE.get(kind)
    return f"rule {stage} (`pdtorch {stage}`)" if stage else "the stage that writes it"


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(tmp_path)`` and move the result to ``path`` in one rename.

    A killed process leaves either the old file or none, never a truncated one. A failed
    write (e.g. a full disk) removes the temporary file and raises :class:`WriteError`
    naming ``path`` and the cause.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _write_error(path, exc) from None
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file ordinary permissions
    try:
        write(tmp)
        with open(tmp, "rb+") as f:  # data on disk before the rename: a full disk shows here
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, Exception) and _is_write_failure(exc):
            raise _write_error(path, exc) from None
        raise


def _is_write_failure(exc: Exception) -> bool:
    """An OS-level write failure, also when torch wraps it in a RuntimeError."""
    if isinstance(exc, OSError):
        return True
    text = str(exc)
    # torch.save reports a failed write as "[enforce fail at inline_container.cc:...]"
    return isinstance(exc, RuntimeError) and (
        "inline_container" in text or "No space left" in text or "file write failed" in text
    )


def _write_error(path: Path, exc: Exception) -> WriteError:
    code = getattr(exc, "errno", None)
    if code is None and _disk_full(path.parent):
        code = errno.ENOSPC
    if code == errno.ENOSPC:
        cause = "no space left on device (ENOSPC)"
    elif code == errno.EDQUOT:
        cause = "disk quota exceeded (EDQUOT)"
    elif code is not None:
        cause = f"{os.strerror(code)} ({errno.errorcode.get(code, code)})"
    else:
        cause = f"the write failed ({' '.join(str(exc).split())[:200]})"
    return WriteError(f"cannot write {path}: {cause}; nothing was written", code or errno.EIO)


def _disk_full(directory: Path) -> bool:
    try:
        st = os.statvfs(directory)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 1 << 20  # under 1 MiB left


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


@contextlib.contextmanager
def staged_directory(path: str | os.PathLike) -> Iterator[Path]:
    """A fresh directory to fill; on success it replaces ``path``, on failure it is removed.

    The previous ``path`` stays whole until the new one is complete (a failed report keeps
    the last good figures). The swap is two renames: a crash between them leaves the old
    directory as ``.<name>.old-*`` beside it and no ``path``.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    except OSError as exc:
        raise _write_error(path, exc) from None
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    try:
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes 0700
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
            os.replace(path, old / path.name)
        os.replace(staging, path)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise _write_error(path, exc) from None
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def save_artifact(
    path: str | os.PathLike, kind: str, payload: dict[str, Any], *, version: int = FORMAT_VERSION
) -> None:
    """Save ``payload`` as an artifact of ``kind`` (format ``version``, atomically).

    Saved through a file object, so that the archive inside is named ``archive`` whatever
    the (random) temporary file's name: the same payload gives the same bytes."""
    data = {"format": f"pdtorch.{kind}/{version}", **payload}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            torch.save(data, f)

    atomic_write(path, write)


CodeRecord = Mapping[str, Mapping[str, Any]]


def save_code_sidecar(table: str | os.PathLike, code: CodeRecord) -> None:
    """Write a table's code record beside it (:func:`pdtorch.identity.sidecar`), atomically;
    after the table, so that a crash between the two leaves a table that fails the check."""
    text = json.dumps({"code": identity.merge(code)}, indent=1, sort_keys=True) + "\n"
    atomic_write_text(identity.sidecar(table), text)


def check_code(path: Path, found: Any, expected: CodeRecord | None, what: str, remade: str) -> None:
    """Raise the :func:`wrong` error for ``path`` (a ``what``) unless its code record
    ``found`` is the ``expected`` one (None: no check)."""
    if expected is None:
        return
    problem = identity.stale_code(found, expected)
    if problem is not None:
        raise wrong(path, f"{what} {path} {problem}", remade)


def table_code(table: str | os.PathLike) -> Any:
    """The code record stored beside ``table`` (None if there is none or it is unreadable)."""
    try:
        return json.loads(identity.sidecar(table).read_text()).get("code")
    except (OSError, ValueError, AttributeError):
        return None


def load_artifact(
    path: str | os.PathLike,
    kind: str,
    *,
    config_hash: str | Callable[[str], str | None] | None = None,
    version: int = FORMAT_VERSION,
    system: str | None = None,
    stage: str | None = None,
    expect: Mapping[str, Any] | None = None,
    code: CodeRecord | Callable[[str], CodeRecord | None] | None = None,
) -> dict[str, Any]:
    """Load an artifact of ``kind`` and format ``version``; with ``system``/``config_hash``,
    insist it matches them.

    ``expect``: payload entries that are part of the kind (e.g. the representation of a
    V-function), checked with the format. ``config_hash`` may be a function of the
    artifact's system name (for a caller that learns the system from the file). ``stage``:
    the rule that remakes it (default: ``STAGE[kind]``), named in every message. ``code``:
    the code record of the classes that make it with the installed code (or a function of
    the artifact's system name giving it), compared with the artifact's own
    (:func:`pdtorch.identity.stale_code`): a changed class is named.

    A file that cannot be read is corrupt: it is renamed to ``<path>.corrupt`` (kept for
    inspection, out of the way so that rerunning Snakemake remakes ``path``) and a
    :class:`CorruptArtifactError` names it and the stage that remakes it.
    """
    path = Path(path)
    remake = remade_by(kind, stage)
    if not path.exists():
        raise ArtifactError(f"{kind} artifact {path} does not exist; {remake} makes it")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except OSError as exc:
        # torch reports many a cut file as OSError(EINVAL); an I/O error is not corruption
        # (leave the file alone), and it shows when the bytes are read again
        failed = read_error(path)
        if failed is None:
            raise _corrupt(path, kind, remake) from None
        raise ArtifactError(
            f"cannot read {kind} artifact {path}: {failed.strerror or exc.strerror or exc}"
        ) from None
    except Exception:  # noqa: BLE001 - any unpickling failure means a corrupt file
        raise _corrupt(path, kind, remake) from None
    expected = f"pdtorch.{kind}/{version}"
    found = data.get("format") if isinstance(data, dict) else None
    if found != expected:
        older = isinstance(found, str) and found.startswith(f"pdtorch.{kind}/")
        why = (
            "it was written by another pdtorch version"
            if older
            else f"it is not a {kind} artifact of this pdtorch version"
        )
        raise wrong(path, f"{path} has format {found!r}, expected {expected!r}: {why}", remake)
    for key, want in (expect or {}).items():
        if data.get(key) != want:
            raise wrong(
                path,
                f"{path} holds a {kind} of {key} {data.get(key)!r}, not {want!r}: wrong file "
                f"for this use",
                remake,
            )
    if system is not None and data.get("system") != system:
        raise wrong(
            path,
            f"{path} holds a {kind} of system {data.get('system')!r}, not {system!r}: "
            f"wrong file for this system",
            remake,
        )
    if callable(config_hash):
        config_hash = config_hash(data.get("system"))
    if config_hash is not None and data.get("config_hash") != config_hash:
        raise wrong(
            path,
            f"{path} was made from config hash {data.get('config_hash')!r} but the current "
            f"config gives {config_hash!r}: it is stale",
            remake,
        )
    if callable(code):
        code = code(data.get("system"))
    check_code(path, data.get("code"), code, f"{kind} artifact", remake)
    return data


def read_error(path: str | os.PathLike) -> OSError | None:
    """The error of reading every byte of ``path``, or None: whether a reader's OSError was
    the disk's (it recurs) or the content's (a cut file that the reader seeks beyond)."""
    try:
        with open(path, "rb") as f:
            while f.read(1 << 20):
                pass
    except OSError as exc:
        return exc
    return None


def moving_wrong_aside() -> bool:
    """Whether this process is a workflow job, which moves a wrong artifact aside."""
    return os.environ.get(MOVE_WRONG_ASIDE, "") not in ("", "0")


def wrong(path: Path, problem: str, remade: str) -> ArtifactError:
    """The error for the readable but wrong ``path``: ``problem``, then what remakes it. In a
    workflow job the file is moved aside to ``<path>.rejected`` first (and the message says
    so), so that the next run remakes it instead of failing the same way."""
    if not moving_wrong_aside():
        return ArtifactError(f"{problem}; remake it with {remade}")
    return ArtifactError(f"{problem}; {move_aside(path, '.rejected', remade)}")


def move_aside(path: Path, suffix: str, remade: str) -> str:
    """Rename ``path`` to ``<path><suffix>`` (kept for inspection, out of the way so that
    rerunning Snakemake remakes ``path``); what happened, as the end of a message."""
    aside = path.with_name(path.name + suffix)
    remake = f"rerun snakemake to remake it with {remade}"
    try:
        os.replace(path, aside)
        return f"moved it to {aside.name}; {remake}"
    except FileNotFoundError:  # a concurrent job moved it first
        return f"moved to {aside.name}; {remake}"
    except OSError:  # e.g. a read-only directory
        return f"delete it and {remake}"


def _corrupt(path: Path, kind: str, remade: str) -> CorruptArtifactError:
    """Move the unreadable ``path`` aside and describe it (never torch's own advice)."""
    size = path.stat().st_size
    if size == 0:
        what = "the file is empty"
    elif not zipfile.is_zipfile(path):
        what = f"not a torch file, {size} bytes (truncated or overwritten)"
    else:
        what = f"a damaged torch file, {size} bytes"
    moved = move_aside(path, ".corrupt", remade)
    return CorruptArtifactError(f"{kind} artifact {path} is corrupt: {what}; {moved}")
