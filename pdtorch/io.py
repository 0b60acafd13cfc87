"""Artifact I/O: atomic writes, versioned formats, and checks that an artifact fits its use.

Artifacts are ``torch.save`` dictionaries with a ``format`` tag (``pdtorch.<kind>/<version>``)
and the ``config_hash`` of the configuration that produced them. Loading refuses an
artifact of another kind or version, and (when asked) one made from another config.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from .errors import UserError

FORMAT_VERSION = 1


class ArtifactError(UserError, RuntimeError):
    """An artifact is missing, of the wrong kind or version, or does not match its config."""


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(tmp_path)`` and move the result to ``path`` in one rename.

    A killed process leaves either the old file or none, never a truncated one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file ordinary permissions
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))


def save_artifact(
    path: str | os.PathLike, kind: str, payload: dict[str, Any], *, version: int = FORMAT_VERSION
) -> None:
    """Save ``payload`` as an artifact of ``kind`` (format ``version``, atomically)."""
    data = {"format": f"pdtorch.{kind}/{version}", **payload}
    atomic_write(path, lambda tmp: torch.save(data, tmp))


def load_artifact(
    path: str | os.PathLike,
    kind: str,
    *,
    config_hash: str | None = None,
    version: int = FORMAT_VERSION,
) -> dict[str, Any]:
    """Load an artifact of ``kind`` and format ``version``; with ``config_hash``, insist it
    was made from that config."""
    path = Path(path)
    if not path.exists():
        raise ArtifactError(f"{kind} artifact {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means a bad file
        raise ArtifactError(f"{path} is not a readable pdtorch artifact: {exc}") from exc
    expected = f"pdtorch.{kind}/{version}"
    found = data.get("format") if isinstance(data, dict) else None
    if found != expected:
        raise ArtifactError(
            f"{path} has format {found!r}, expected {expected!r}: rerun the stage that makes it"
        )
    if config_hash is not None and data.get("config_hash") != config_hash:
        raise ArtifactError(
            f"{path} was made from config hash {data.get('config_hash')!r} but the current "
            f"config gives {config_hash!r}: rerun the stage that makes it"
        )
    return data
