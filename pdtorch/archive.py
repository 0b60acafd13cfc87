"""``pdtorch archive``: one file that carries a finished run, and its checks on unpacking.

The archive (``.tar.gz`` or ``.zip``) holds one directory::

    <name>/results/<run>/   config.yaml, environment.json (code hash, version, lock
                            comparison, the run's start and end), requirements.lock, the
                            tables, JSON summaries, logs, Snakemake benchmark files
                            (+ V-functions, transitions and trajectories: --with-artifacts)
    <name>/reports/<run>/   report.html, figures/
    <name>/Snakefile, workflow/   the workflow that ran (rules, envs, configs)
    <name>/ro-crate-metadata.json  Workflow Run RO-Crate metadata (the rocrate library)
    <name>/MANIFEST.sha256  SHA-256 of every other file (``sha256sum -c`` reads it)

:func:`unpack` and :func:`check_manifest` are what ``pdtorch verify ARCHIVE`` runs first.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import shutil
import tarfile
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any

from . import environment
from .errors import InputError
from .io import atomic_write, atomic_write_text
from .plan import Layout

MANIFEST_NAME = "MANIFEST.sha256"
CRATE_NAME = "ro-crate-metadata.json"
ENVIRONMENT_NAME = "environment.json"
ARTIFACT_SUFFIXES = frozenset({".pt", ".npz"})  # V-functions, transitions, trajectories
# Files a failed or repaired run leaves aside (pdtorch.io), Snakemake's marks: not results.
LEFT_ASIDE = (".corrupt", ".rejected", ".tmp", ".snakemake_timestamp")
FORMATS = (".tar.gz", ".tgz", ".zip")

# The profiles the metadata follow (Workflow Run Crate 0.5 and what it builds on).
PROFILES = {
    "https://w3id.org/ro/wfrun/process/0.5": "Process Run Crate",
    "https://w3id.org/ro/wfrun/workflow/0.5": "Workflow Run Crate",
}  # and Workflow RO-Crate 1.1, which the rocrate library adds with the workflow
SOFTWARE = ("pdtorch", "snakemake", "torch", "numpy", "scipy", "pandas")


def record_run(results: Path, event: str) -> None:
    """The run's ``environment.json`` (and a copy of the lock), written by the workflow:
    ``start`` before the first job, ``finish`` after the last."""
    path = results / ENVIRONMENT_NAME
    now = _now()
    if event == "start":
        results.mkdir(parents=True, exist_ok=True)
        lock = environment.lock_path()
        if lock is not None:
            atomic_write_text(results / environment.LOCK_NAME, lock.read_text())
        atomic_write_text(path, json.dumps(environment.stamp({"started": now}), indent=2) + "\n")
    elif path.is_file():
        record = json.loads(path.read_text())
        record["finished"] = now
        atomic_write_text(path, json.dumps(record, indent=2) + "\n")


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


# ---------------------------------------------------------------------------- writing
def archive_name(out: Path) -> str:
    """The archive's directory name: OUT's name without its format's suffix."""
    name = out.name
    for suffix in FORMATS:
        if name.endswith(suffix):
            return name[: -len(suffix)] or "run"
    raise InputError(f"{out}: the archive's name must end in .tar.gz, .tgz or .zip")


def run_files(results: Path, with_artifacts: bool) -> list[Path]:
    """The files of a results directory that the archive carries."""
    files = []
    for path in sorted(results.rglob("*")):
        if not path.is_file() or path.name.endswith(LEFT_ASIDE) or ".snakemake" in path.parts:
            continue
        if path.suffix in ARTIFACT_SUFFIXES and not with_artifacts:
            continue
        files.append(path)
    return files


def workflow_files() -> list[tuple[Path, str]]:
    """The workflow beside this pdtorch (source, path in the archive); [] outside a checkout."""
    root = environment.PACKAGE_DIR.parent
    snakefile = root / "Snakefile"
    if not snakefile.is_file():
        return []
    found = [(snakefile, "Snakefile")]
    for path in sorted((root / "workflow").rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            found.append((path, path.relative_to(root).as_posix()))
    return found


def write(results: str | Path, out: str | Path, with_artifacts: bool = False) -> Path:
    """Archive the run whose results directory is ``results`` into ``out``."""
    results, out = Path(results), Path(out)
    name = archive_name(out)
    if not (results / "config.yaml").is_file():
        raise InputError(
            f"{results}: no config.yaml; expected a run's results directory (results/<run>)"
        )
    import yaml

    run = str(yaml.safe_load((results / "config.yaml").read_text()).get("run", results.name))
    layout = Layout.at(results)
    entries: list[tuple[Path, str]] = [
        (p, f"results/{run}/{p.relative_to(results).as_posix()}")
        for p in run_files(results, with_artifacts)
    ]
    if layout.reports.is_dir():
        entries += [
            (p, f"reports/{run}/{p.relative_to(layout.reports).as_posix()}")
            for p in sorted(layout.reports.rglob("*"))
            if p.is_file() and not p.name.endswith(LEFT_ASIDE)
        ]
    entries += workflow_files()
    with tempfile.TemporaryDirectory(prefix="pdtorch-archive-") as tmp:
        staging = Path(tmp) / name
        _crate(entries, results, run).write(staging)
        for source, rel in entries:  # the crate copies what it describes; the rest here
            target = staging / rel
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target)
        write_manifest(staging)
        atomic_write(out, lambda tmp_path: _pack(staging, Path(tmp_path), out))
    return out


def write_manifest(root: Path) -> None:
    lines = [f"{sha256(p)}  {p.relative_to(root).as_posix()}" for p in _files(root)]
    (root / MANIFEST_NAME).write_text("\n".join(lines) + "\n")


def _files(root: Path) -> list[Path]:
    return sorted(
        (p for p in root.rglob("*") if p.is_file() and p.name != MANIFEST_NAME),
        key=lambda p: p.relative_to(root).as_posix(),
    )


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _pack(staging: Path, tmp: Path, out: Path) -> None:
    if out.name.endswith(".zip"):
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for path in [staging / MANIFEST_NAME, *_files(staging)]:
                z.write(path, f"{staging.name}/{path.relative_to(staging).as_posix()}")
    else:
        with tarfile.open(tmp, "w:gz", compresslevel=6) as t:
            t.add(staging, arcname=staging.name)


def _crate(entries: list[tuple[Path, str]], results: Path, run: str):
    """The Workflow Run RO-Crate metadata of the archive's files."""
    from rocrate.model.contextentity import ContextEntity
    from rocrate.rocrate import ROCrate

    record: dict[str, Any] = {}
    env_path = results / ENVIRONMENT_NAME
    if env_path.is_file():
        record = json.loads(env_path.read_text())
    crate = ROCrate()
    crate.name = f"pdtorch run {run}"
    crate.description = (
        f"The results, report and environment of the pdtorch run {run!r}, with the workflow "
        "that made them."
    )
    crate.root_dataset["conformsTo"] = [{"@id": url} for url in PROFILES]
    for url, title in PROFILES.items():
        crate.add(ContextEntity(crate, url, {"@type": "CreativeWork", "name": title}))
    software = []
    for package in SOFTWARE:
        version = _version(package)
        props = {"@type": "SoftwareApplication", "name": package, "softwareVersion": version}
        if package == "pdtorch" and record.get("code_hash"):
            props["identifier"] = f"sha256:{record['code_hash']}"
            props["softwareVersion"] = record.get("pdtorch_version", version)
        software.append(crate.add(ContextEntity(crate, f"#software-{package}", props)))
    workflow = None
    inputs, outputs = [], []
    for source, rel in entries:
        if rel == "Snakefile":
            workflow = crate.add_workflow(
                source,
                rel,
                main=True,
                lang="snakemake",
                properties={"name": "pdtorch workflow", "softwareRequirements": software},
            )
            continue
        props = {"name": Path(rel).name, "contentSize": str(source.stat().st_size)}
        entity = crate.add_file(source, rel, properties=props)
        if rel == f"results/{run}/config.yaml":
            inputs.append(entity)
        elif rel.startswith(("results/", "reports/")) and not _bookkeeping(rel, run):
            outputs.append(entity)
    action_props = {
        "name": f"pdtorch run {run}",
        "actionStatus": "http://schema.org/CompletedActionStatus",
    }
    if record.get("started"):
        action_props["startTime"] = record["started"]
    if record.get("finished"):
        action_props["endTime"] = record["finished"]
    if workflow is not None:
        crate.add_action(workflow, "#run", object=inputs, result=outputs, properties=action_props)
    return crate


def _bookkeeping(rel: str, run: str) -> bool:
    """Files about the run rather than its results: logs, benchmarks, the environment."""
    inside = rel.removeprefix(f"results/{run}/")
    return inside.startswith(("logs/", "benchmarks/")) or inside in (
        ENVIRONMENT_NAME,
        environment.LOCK_NAME,
    )


def _version(package: str) -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


# ---------------------------------------------------------------------------- reading
def unpack(path: Path, dest: Path) -> Path:
    """Unpack the archive ``path`` into ``dest``; its one directory (with the manifest)."""
    dest.mkdir(parents=True, exist_ok=True)
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as z:
                z.extractall(dest)  # zipfile drops absolute paths and ".." itself
        elif tarfile.is_tarfile(path):
            with tarfile.open(path, "r:*") as t:
                t.extractall(dest, filter="data")
        else:
            raise InputError(
                f"{path}: not an archive (neither .tar.gz nor .zip) and not a results directory"
            )
    except (tarfile.TarError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
        raise InputError(f"{path}: a truncated or damaged archive ({exc})") from None
    found = [p.parent for p in dest.glob(f"*/{MANIFEST_NAME}")]
    if len(found) != 1:
        raise InputError(f"{path}: not an archive of `pdtorch archive` (no {MANIFEST_NAME})")
    return found[0]


def check_manifest(root: Path) -> list[str]:
    """Every file that does not match the manifest, ``path: what`` (manifest order)."""
    listed: dict[str, str] = {}
    for line in (root / MANIFEST_NAME).read_text().splitlines():
        digest, sep, rel = line.partition("  ")
        if sep:
            listed[rel] = digest
    problems = []
    for rel, digest in listed.items():
        path = root / rel
        if not path.is_file():
            problems.append(f"{rel}: missing (listed in the manifest)")
        elif sha256(path) != digest:
            problems.append(f"{rel}: changed since archiving (its SHA-256 is not the manifest's)")
    for path in _files(root):
        rel = path.relative_to(root).as_posix()
        if rel not in listed:
            problems.append(f"{rel}: not in the manifest")
    return problems


def register_cli(sub, stage) -> None:
    """``pdtorch archive RUN_DIR OUT [--with-artifacts]``."""
    p = sub.add_parser(
        "archive",
        help="write one .tar.gz or .zip that carries a finished run (with RO-Crate metadata)",
        description="archive a run: its config, lock, code hash and version, tables, report "
        "and figures, logs and Snakemake benchmark files, the workflow, Workflow Run RO-Crate "
        "metadata and a SHA-256 manifest of every file; `pdtorch verify OUT` checks it",
    )
    p.add_argument("run_dir", help="the run's results directory (results/<run>)")
    p.add_argument("out", help="the archive to write (.tar.gz, .tgz or .zip)")
    p.add_argument(
        "--with-artifacts",
        action="store_true",
        help="add the V-functions, transitions and trajectories (.pt, .npz)",
    )

    def run(args) -> None:
        out = write(args.run_dir, args.out, args.with_artifacts)
        print(f"{out}: {out.stat().st_size / 1e6:.1f} MB")

    p.set_defaults(func=run)
