"""``pdtorch verify``: re-execute a sample of a finished run's jobs and compare their outputs.

The jobs come from Snakemake's own plan of the run (a forced dry run of the workflow on the
run's config in an empty directory): every rule with a shell command is a stage, so a new
rule is verified without a line here. Each sampled job runs again in its own temporary
directory on copies of the run's recorded inputs and config, by the shell command Snakemake
gives it; its outputs are compared with the run's (:mod:`pdtorch.compare`).

Before any job runs, the run is checked against the running code (:func:`drift`): its
recorded code hash (``environment.json``), its lock and its config as this pdtorch validates
it. A run given as an archive (:mod:`pdtorch.archive`) is unpacked into a temporary directory
and its manifest checked first. Nothing is ever written under the run's directory; the
verification's stamp goes beside the run's report (``reports/<run>/verification.json``).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from . import archive as archive_mod
from . import compare, environment, identity
from . import config as cfg
from .errors import InputError, UserError
from .io import MOVE_WRONG_ASIDE, atomic_write_text
from .plan import RULES, Layout

# Rules that are not re-executed: the report shows dates, runtimes and the machine (its
# provenance), which differ by design; its inputs are the tables verified here.
NOT_REEXECUTED = {"report"}


class DriftError(UserError):
    """The run was made by other code, another lock or another reading of its config."""

    prefix = "verify refused"


@dataclasses.dataclass(frozen=True)
class Job:
    """One job of the run's plan, as Snakemake's dry run states it."""

    rule: str
    wildcards: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    logs: tuple[str, ...]
    shell: str

    def name(self) -> str:
        return f"{self.rule} ({self.wildcards})" if self.wildcards else self.rule


@dataclasses.dataclass
class Run:
    """A finished run: its results directory and where its report lives."""

    results: Path
    reports: Path
    name: str
    source: Path  # what the user named: the results directory or the archive
    manifest_problems: list[str] = dataclasses.field(default_factory=list)

    @property
    def config(self) -> Path:
        return self.results / "config.yaml"

    def locate(self, rel: str) -> Path:
        """The run's copy of a path of the plan (``results/<run>/...``, ``reports/<run>/...``)."""
        parts = Path(rel).parts
        if parts[:2] == ("results", self.name):
            return self.results.joinpath(*parts[2:])
        if parts[:2] == ("reports", self.name):
            return self.reports.joinpath(*parts[2:])
        return self.results.parent.parent / rel

    def environment(self) -> dict[str, Any] | None:
        path = self.results / archive_mod.ENVIRONMENT_NAME
        return json.loads(path.read_text()) if path.is_file() else None


def open_run(path: Path, scratch: Path) -> Run:
    """The run at ``path``: a results directory, or an archive unpacked into ``scratch``."""
    if path.is_dir():
        results = path
        manifest_problems: list[str] = []
    elif path.is_file():
        root = archive_mod.unpack(path, scratch / "archive")
        manifest_problems = archive_mod.check_manifest(root)
        found = sorted(root.glob("results/*/config.yaml"))
        if len(found) != 1:
            raise InputError(f"{path}: the archive holds no run (no results/<run>/config.yaml)")
        results = found[0].parent
    else:
        raise InputError(f"{path}: no such results directory or archive")
    if not (results / "config.yaml").is_file():
        raise InputError(
            f"{path}: no config.yaml here; expected a run's results directory (results/<run>, "
            "which holds its config.yaml) or an archive written by `pdtorch archive`"
        )
    name = yaml.safe_load((results / "config.yaml").read_text()).get("run", results.name)
    layout = Layout.at(results)
    return Run(layout.results, layout.reports, str(name), path, manifest_problems)


# ---------------------------------------------------------------------------- drift
def drift(run: Run) -> list[str]:
    """What differs between the run and the running pdtorch: code hash, lock, config."""
    found = []
    env = run.environment()
    here = environment.code_hash()
    if env is None:
        found.append(f"the run records no code hash (no {archive_mod.ENVIRONMENT_NAME})")
    elif env.get("code_hash") != here:
        found.append(
            f"code hash: the run's {str(env.get('code_hash'))[:12]} (pdtorch "
            f"{env.get('pdtorch_version')}) is not this pdtorch's {here[:12]}"
        )
    run_lock = run.results / environment.LOCK_NAME
    lock = environment.lock_path()
    if not run_lock.is_file():
        found.append(f"the run records no lock ({environment.LOCK_NAME})")
    elif lock is None:
        found.append(f"this pdtorch has no {environment.LOCK_NAME} to compare the run's with")
    else:
        pins_run = environment.read_lock(run_lock.read_text(), str(run_lock))
        pins_here = environment.read_lock(lock.read_text(), str(lock))
        diffs = environment.differences(pins_run, pins_here)
        if diffs:
            found.append(
                f"lock: the run's differs from this pdtorch's in {len(diffs)} packages: "
                + ", ".join(
                    f"{d.name} {d.locked or 'absent'} (run) / {d.installed or 'absent'} (here)"
                    for d in diffs
                )
            )
    recorded = yaml.safe_load(run.config.read_text())
    try:
        validated = cfg.load(run.config)
    except UserError as exc:
        found.append(f"config: this pdtorch rejects the run's config: {exc.one_line()}")
    else:
        diff = _first_key_difference(recorded, validated)
        if diff:
            found.append(f"config: this pdtorch reads the run's config otherwise ({diff})")
    return found


def _first_key_difference(a: Any, b: Any, path: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            sub = f"{path}.{key}" if path else str(key)
            if key not in a or key not in b:
                return f"{sub}: only {'in the run' if key in a else 'here'}"
            diff = _first_key_difference(a[key], b[key], sub)
            if diff:
                return diff
        return None
    return None if a == b else f"{path}: {a!r} (run) / {b!r} (here)"


# ---------------------------------------------------------------------------- the plan
_FLAG = re.compile(r" \([a-z_, ]+\)$")


def snakefile() -> Path:
    """The workflow of this pdtorch: the checkout's Snakefile beside the package."""
    path = environment.PACKAGE_DIR.parent / "Snakefile"
    if not path.is_file():
        raise InputError(
            f"no Snakefile beside this pdtorch ({path.parent}): verify needs the workflow "
            "of a pdtorch checkout (pip install -e <checkout>)"
        )
    return path


def plan(run: Run, scratch: Path) -> list[Job]:
    """Every job of the run's workflow (Snakemake's forced dry run on its config)."""
    workdir = scratch / "plan"
    config = workdir / "results" / run.name / "config.yaml"
    config.parent.mkdir(parents=True)
    shutil.copyfile(run.config, config)
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(snakefile())]
    cmd += ["--directory", str(workdir), "--configfile", str(config)]
    cmd += ["--dry-run", "--printshellcmds", "--forceall", "--cores", "1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_job_env())
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise InputError(f"{run.source}: Snakemake cannot plan the run's config: {last}")
    return parse_dry_run(proc.stdout)


def parse_dry_run(text: str) -> list[Job]:
    """The jobs of ``snakemake --dry-run --printshellcmds`` output, in its order."""
    jobs = []
    for block in re.split(r"\n(?=(?:local)?rule \S+:\n)", text):
        head, _, body = block.partition("\n")
        match = re.fullmatch(r"(?:local)?rule (\S+):", head.strip())
        if not match:
            continue
        fields: dict[str, str] = {}
        shell = ""
        for line in body.splitlines():
            if line.startswith("Shell command: "):
                shell = line.removeprefix("Shell command: ").strip()
            elif line.startswith("    ") and ": " in line:
                key, _, value = line.strip().partition(": ")
                fields[key] = value
        if shell in ("", "None"):
            continue
        jobs.append(
            Job(
                rule=match[1],
                wildcards=fields.get("wildcards", ""),
                inputs=_files(fields.get("input", "")),
                outputs=_files(fields.get("output", "")),
                logs=_files(fields.get("log", "")),
                shell=shell,
            )
        )
    return jobs


def _files(value: str) -> tuple[str, ...]:
    return tuple(_FLAG.sub("", f.strip()) for f in value.split(", ") if f.strip())


def stage_order(jobs: list[Job]) -> list[str]:
    """The stages of ``jobs``: pipeline order (pdtorch.plan.RULES), then any other rule."""
    rules = list(dict.fromkeys(j.rule for j in jobs))
    return sorted(rules, key=lambda r: (RULES.index(r) if r in RULES else len(RULES), r))


def missing_inputs(job: Job, run: Run) -> list[str]:
    """The job's inputs and outputs that the run does not hold (an archive without artifacts)."""
    return [f for f in (*job.inputs, *job.outputs) if not run.locate(f).exists()]


def sample(
    jobs: list[Job], run: Run, count: int | None, seed: int, everything: bool
) -> tuple[list[Job], dict[str, str]]:
    """The jobs to re-execute (plan order) and the stages none of whose jobs can be.

    One job of every stage first, then more at random up to ``count``; ``everything``:
    every job. Only jobs whose inputs and outputs the run holds can be re-executed.
    """
    jobs = [j for j in jobs if j.rule not in NOT_REEXECUTED]
    runnable = [j for j in jobs if not missing_inputs(j, run)]
    stages = stage_order(jobs)
    unverifiable = {}
    for stage in stages:
        if not any(j.rule == stage for j in runnable):
            first = next(j for j in jobs if j.rule == stage)
            unverifiable[stage] = missing_inputs(first, run)[0]
    if everything:
        return runnable, unverifiable
    rng = random.Random(seed)
    picked = []
    for stage in stages:
        candidates = [j for j in runnable if j.rule == stage]
        if candidates:
            picked.append(rng.choice(candidates))
    rest = [j for j in runnable if j not in picked]
    extra = max(0, (count or 0) - len(picked))
    picked += rng.sample(rest, min(extra, len(rest)))
    return [j for j in runnable if j in picked], unverifiable


# ---------------------------------------------------------------------------- running
def _job_env() -> dict[str, str]:
    """The jobs' environment: this interpreter's `pdtorch` first on PATH, as in the workflow."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    env.pop(MOVE_WRONG_ASIDE, None)  # a re-execution never moves the run's files
    return env


def reexecute(job: Job, run: Run, workdir: Path) -> list[str]:
    """Run ``job`` in ``workdir`` on copies of the run's inputs; the outputs' differences
    (``path: where``), [] when every output is the same."""
    config = workdir / "results" / run.name / "config.yaml"
    config.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(run.config, config)
    for rel in job.inputs:
        src, dst = run.locate(rel), workdir / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst)
            continue
        shutil.copyfile(src, dst)
        # a table's code record beside it is read with it, not declared as an input
        if identity.sidecar(src).is_file():
            shutil.copyfile(identity.sidecar(src), identity.sidecar(dst))
    for rel in (*job.outputs, *job.logs):
        (workdir / rel).parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        ["bash", "-c", f"set -euo pipefail; {job.shell}"],
        cwd=workdir,
        env=_job_env(),
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        return [f"the re-execution failed (exit {proc.returncode}): {_last_line(job, workdir)}"]
    diffs = []
    for rel in job.outputs:
        diff = compare.first_difference(run.locate(rel), workdir / rel)
        if diff:
            diffs.append(f"{rel}: {diff}")
    return diffs


def _last_line(job: Job, workdir: Path) -> str:
    for rel in job.logs:
        path = workdir / rel
        lines = path.read_text(errors="replace").strip().splitlines() if path.exists() else []
        if lines:
            return lines[-1]
    return "no log"


# ---------------------------------------------------------------------------- verify
def verify(
    path: str | Path,
    jobs: int | None = None,
    seed: int = 0,
    everything: bool = False,
    allow_drift: bool = False,
    echo: Callable[[str], None] = print,
) -> int:
    """Verify the run at ``path``; prints one line per job and a verdict. 0: all the same."""
    path = Path(path)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pdtorch-verify-") as tmp:
        scratch = Path(tmp)
        run = open_run(path, scratch)
        for problem in run.manifest_problems:
            echo(f"manifest  {problem}")
        drifted = drift(run)
        if drifted and not allow_drift:
            raise DriftError(
                f"{path}: " + "; ".join(drifted) + " (--allow-drift re-executes it anyway)"
            )
        for line in drifted:
            echo(f"drift     {line}")
        planned = plan(run, scratch)
        chosen, unverifiable = sample(planned, run, jobs, seed, everything)
        changed = _changed_outputs(run, planned)
        chosen += [j for j in changed if j not in chosen]  # locate what the manifest named
        same = 0
        for k, job in enumerate(chosen):
            diffs = reexecute(job, run, scratch / f"job{k}")
            if diffs:
                for diff in diffs:
                    echo(f"DIFFERS   {job.name()}: {diff}")
            else:
                same += 1
                echo(f"same      {job.name()}")
        for stage, missing in unverifiable.items():
            echo(f"NOT RUN   {stage}: no job can be re-executed ({missing} is not in the run)")
        ok = same == len(chosen) and not unverifiable and not run.manifest_problems
        verdict = _verdict(ok, same, chosen, unverifiable, run, drifted)
        echo(verdict)
        elapsed = time.perf_counter() - start
        _stamp(run, path, verdict, ok, chosen, elapsed, drifted, echo)
    return 0 if ok else 1


def _changed_outputs(run: Run, planned: list[Job]) -> list[Job]:
    """The jobs that write a file the manifest found changed (re-executed to say where)."""
    named = {p.split(":", 1)[0] for p in run.manifest_problems}
    return [
        j
        for j in planned
        if j.rule not in NOT_REEXECUTED
        and any(o in named for o in j.outputs)
        and not missing_inputs(j, run)
    ]


def _verdict(ok, same, chosen, unverifiable, run, drifted) -> str:
    stages = ", ".join(stage_order(chosen))
    label = f" [DRIFT: {'; '.join(drifted)}]" if drifted else ""
    if ok:
        return f"verified: {same} of {len(chosen)} jobs the same (stages {stages}){label}"
    parts = [f"{len(chosen) - same} of {len(chosen)} jobs differ"]
    if unverifiable:
        parts.append(f"stages {', '.join(unverifiable)} not re-executable here")
    if run.manifest_problems:
        parts.append(f"{len(run.manifest_problems)} files do not match the manifest")
    return "NOT VERIFIED: " + "; ".join(parts) + label


def _stamp(run, path, verdict, ok, chosen, elapsed, drifted, echo) -> None:
    """The last verification beside the run's report (a results directory only: an archive's
    report is inside the archive)."""
    if not path.is_dir() or not run.reports.is_dir():
        return
    stamp = {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "verified": ok,
        "verdict": verdict,
        "jobs": [j.name() for j in chosen],
        "seconds": round(elapsed, 1),
        "drift": drifted,
        "environment": environment.stamp(),
    }
    target = Layout.at(run.results).verification()
    try:
        atomic_write_text(target, json.dumps(stamp, indent=2) + "\n")
    except UserError as exc:  # a read-only reports directory: the verdict stands
        echo(f"(no stamp written: {exc.one_line()})")


def register_cli(sub, stage) -> None:
    """``pdtorch verify PATH [--jobs N] [--seed S] [--all] [--allow-drift]``."""
    p = sub.add_parser(
        "verify",
        help="re-execute a sample of a finished run's jobs and compare their outputs",
        description="re-execute a sample of the jobs of a finished run (its results directory "
        "results/<run>, or an archive from `pdtorch archive`) from the run's own inputs and "
        "config, and compare the outputs: tables cell for cell (timing columns aside), "
        "artifacts tensor for tensor. One line per job and a verdict; exit 0 only when every "
        "sampled job is the same. Refuses a run of other code, another lock or config.",
    )
    p.add_argument("path", help="results/<run> or an archive (.tar.gz, .zip)")
    p.add_argument(
        "--jobs", type=int, default=None, help="jobs to sample (default and least: one a stage)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    p.add_argument("--all", action="store_true", help="re-execute every job")
    p.add_argument(
        "--allow-drift",
        action="store_true",
        help="re-execute a run of other code, lock or config anyway (the verdict says so)",
    )
    p.set_defaults(
        func=lambda a: verify(a.path, a.jobs, a.seed, a.all, a.allow_drift),
    )
