# Helpers of the Snakefile (no rules here), and the config check that runs before any rule.

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

# The pdtorch checkout of this workflow: two levels above this file (workflow/rules/), wherever
# the main Snakefile is (`snakemake -s <checkout>/Snakefile --directory myproject`, or a user's
# Snakefile that uses this one as a module: then workflow.basedir is the user's directory).
CHECKOUT = Path(str(workflow.current_basedir)).resolve().parents[1]


def stop(message: str) -> None:
    """Stop the workflow with ``message``: one line on stderr, exit status 2 (pdtorch's for a
    user error). Not a WorkflowError: Snakemake prints that after a "WorkflowError in file
    ..., line ...:" header and with the file's frames below it."""
    print(" ".join(message.split()), file=sys.stderr)
    sys.exit(2)


def use_this_environment() -> None:
    """Make the rules run the `pdtorch` of the environment Snakemake runs in, activated or not."""
    path = os.environ.get("PATH", "")
    os.environ.update(PATH=os.pathsep.join([str(Path(sys.executable).parent), path]))


def reject_noop_overrides() -> None:
    """Refuse ``--config key={}``: Snakemake merges nested mappings, so it would change nothing."""
    for key, value in (workflow.config_settings.config or {}).items():
        if isinstance(value, dict) and not value:
            stop(
                f"invalid config: --config {key}={{}} changes nothing (--config merges "
                f"mappings into the config's {key} block, it does not replace it); to run with "
                f"another {key} block, write a config file and pass it with --configfile"
            )


def check_jobs_run_this_checkout() -> None:
    """Stop if the `pdtorch` the jobs run is not this checkout's: validation would disagree.

    The Snakefile validates the config with this checkout's pdtorch; the jobs run the
    `pdtorch` command on PATH. A non-editable install of another clone would accept a
    config here (say, with a newly added method) and then fail in every job.
    """
    if (
        workflow.deployment_settings
        and "conda" in str(workflow.deployment_settings.deployment_method).lower()
    ):
        return  # --sdm conda: the jobs' pdtorch is workflow/envs/pdtorch.yaml's editable install
    here = CHECKOUT / "pdtorch"
    exe = shutil.which("pdtorch")
    if exe is None:
        stop(
            f"no `pdtorch` command on PATH for the jobs to run: install this checkout "
            f"(pip install -e {CHECKOUT}) in the environment Snakemake runs in"
        )
    first = Path(exe).read_bytes()[:512].split(b"\n", 1)[0].decode(errors="replace")
    interpreter = first[2:].strip() if first.startswith("#!") else sys.executable
    if Path(interpreter.split()[0]).resolve() == Path(sys.executable).resolve():
        interpreter = sys.executable
    # find_spec does not import pdtorch: one interpreter start (~20 ms), run outside the
    # checkout so that its directory does not shadow what is installed
    probe = "import importlib.util as u; s = u.find_spec('pdtorch'); print(s.origin if s else '')"
    proc = subprocess.run(
        [*interpreter.split(), "-c", probe], capture_output=True, text=True, cwd="/"
    )
    origin = proc.stdout.strip()
    there = Path(origin).resolve().parent if origin else None
    if there != here:
        stop(
            f"the jobs' `pdtorch` ({exe}) runs pdtorch from {there or 'nowhere (not importable)'}, "
            f"but this workflow validates the config with {here}: install this checkout "
            f"(pip install -e {CHECKOUT}) or run the installed copy's Snakefile"
        )


def validated(config: dict) -> dict:
    """The config checked and with its defaults filled in by pdtorch.config (one line if bad)."""
    try:
        return pdtorch.config.validate(config)
    except pdtorch.errors.UserError as exc:  # a bad key, or a broken plugin it names
        stop(exc.one_line())


def write_effective_config(path: Path) -> None:
    """Write the validated, defaulted config that the `pdtorch` commands read.

    Rewritten only when its content changes, and not an input of any job (its mtime would
    re-run everything): what a change re-runs is decided by each job's params, the part of
    the config that job depends on.
    """
    text = yaml.safe_dump(config, sort_keys=False, default_flow_style=None)
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".yaml.tmp")
        tmp.write_text(text)
        tmp.replace(path)


def on_start(path: Path) -> None:
    """Before the first job: check that the run's directories can be written (else no job
    starts, and none deletes an output it cannot replace), then write the effective config."""
    for directory in (LAYOUT.results, LAYOUT.reports):
        check_writable(directory)
    write_effective_config(path)
    # the code hash, the lock and the start (pdtorch archive and verify read them)
    pdtorch.archive.record_run(LAYOUT.results, "start")


def check_writable(directory: Path) -> None:
    """Stop with one line if ``directory`` (or, before the first run, its nearest existing
    parent) cannot be written: a read-only mount, or no permission."""
    existing = next(d for d in (directory, *directory.parents) if d.exists())
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        stop(
            f"cannot write to {existing}: {exc.strerror or exc}; nothing was run and nothing "
            f"was removed (make {existing} writable, or run elsewhere with --directory)"
        )


# An output flagged `update` (Snakemake >= 9, which the Snakefile requires) is not deleted
# when its job starts, and a failed job's is restored from Snakemake's backup, so a failure
# never costs the last good report, figure or table (pdtorch writes every output atomically,
# so a job leaves old or new). The onerror hook then marks the restored files out of date, so
# that the next run remakes them.
keep_last_good = update


def failed_jobs() -> list:
    """The jobs of this run that failed (Snakemake's scheduler; [] if it cannot tell)."""
    scheduler = getattr(workflow, "scheduler", None)
    return sorted(getattr(scheduler, "failed", ()) or (), key=str)


def on_error() -> None:
    """After a failed run: each failed job's error in one line (its log's first ERROR line,
    else its last line), and its restored outputs marked out of date."""
    from snakemake.io import is_flagged

    for job in failed_jobs():
        for sub in getattr(job, "jobs", None) or [job]:  # a group job's members
            print(f"{job_name(sub)}: {log_error(sub.log)}", file=sys.stderr)
            for out in sub.output:
                if is_flagged(out, "update"):
                    mark_out_of_date(out)


def job_name(job) -> str:
    wildcards = ", ".join(f"{k}={v}" for k, v in dict(job.wildcards_dict).items())
    return f"rule {job.rule.name}" + (f" ({wildcards})" if wildcards else "")


def log_error(logs) -> str:
    """The first ``ERROR`` line of a job's logs (pdtorch's one-line message), else the last line
    (a traceback's exception, or the shell's own complaint), and where the log is."""
    for log in map(Path, logs):
        try:
            lines = [line.strip() for line in log.read_text(errors="replace").splitlines()]
        except OSError as exc:
            return f"no log ({log}: {exc.strerror or exc})"
        lines = [line for line in lines if line]
        errors = [line for line in lines if " ERROR " in line]
        if errors:
            return f"{errors[0].split(': ', 1)[-1]} (log: {log})"
        if lines:
            return f"{lines[-1]} (log: {log})"
    return "no log; see the messages above"


def mark_out_of_date(out) -> None:
    """Make Snakemake remake a restored output: the oldest modification time, and no metadata
    record (Snakemake recorded the failed job as finished; without the record it cannot tell
    that the inputs' checksums are unchanged, so every input counts as newer)."""
    path = Path(out)
    if not path.exists():
        return
    for target in (path, path / ".snakemake_timestamp"):
        try:
            os.utime(target, (1, 1))  # 0 would read as "no time" to Snakemake
        except OSError:
            pass  # absent (a file output has no timestamp inside), or not ours to touch
    try:
        workflow.persistence.cleanup_metadata(out)
    except Exception:  # noqa: BLE001 - another Snakemake's persistence: the mtime must do
        pass


def as_key(obj) -> str:
    """A canonical JSON string of what a rule depends on, for Snakemake's params trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def code_sidecar(table) -> Path:
    """Where the code record of ``table`` lives (pdtorch.identity.sidecar)."""
    return pdtorch.identity.sidecar(table)


def evaluation_outputs(ext: str) -> list[Path]:
    """The ``.csv`` or ``.npz`` of every evaluate job."""
    return [LAYOUT.evaluation(s, r, m, ext) for s, r, m in EVALUATIONS]


def gain_outputs() -> list[Path]:
    """The table of every gain job (rule gain)."""
    return [LAYOUT.gain(s, r) for s, r in GAINS]


def evaluation_part(index: int):
    """The representation (0) or the method (1) of an evaluate job's wildcards."""
    return lambda wc: pdtorch.plan.parse_evaluation(wc.evaluation)[index]


def evaluation_priority(wildcards) -> int:
    """The priority of an evaluate job (pdtorch.plan.evaluation_priority)."""
    representation, _ = pdtorch.plan.parse_evaluation(wildcards.evaluation)
    return pdtorch.plan.evaluation_priority(config, wildcards.system, representation)


def alternation(names) -> str:
    return "|".join(re.escape(n) for n in names) or "(?!)"


# Where each report item's caption lives and which category it is shown under.
REPORT_ITEMS = {
    "report": ("../report/report.rst", "Report"),
    "figures": ("../report/figures.rst", "Figures"),
    "summary": ("../report/summary.rst", "Tables"),
    "tests": ("../report/tests.rst", "Tables"),
}


def in_report(path, item: str, **kwargs):
    """``path`` flagged for `snakemake --report` with the caption and category of ``item``."""
    caption, category = REPORT_ITEMS[item]
    return report(path, caption=caption, category=category, **kwargs)


# The config: checked before any rule is defined, by the same function as every command.
reject_noop_overrides()
use_this_environment()  # the rules run the `pdtorch` of the environment Snakemake runs in
sys.path.insert(0, str(CHECKOUT))  # validate with this checkout's pdtorch ...
import pdtorch.archive  # noqa: E402
import pdtorch.config  # noqa: E402
import pdtorch.errors  # noqa: E402
import pdtorch.identity  # noqa: E402
import pdtorch.io  # noqa: E402
import pdtorch.plan  # noqa: E402

check_jobs_run_this_checkout()  # ... which must be the one the jobs run
# the jobs move a wrong artifact or table of the run's layout aside (pdtorch.io), so that the
# next run remakes it instead of failing the same way
os.environ[pdtorch.io.MOVE_WRONG_ASIDE] = "1"
_config = validated(config)
config.clear()
config.update(_config)
# on the terminal: a method that does not declare its cost escapes the max_candidates check
for _line in pdtorch.config.method_budget.undeclared_costs(config):
    print(f"warning: {_line}", file=sys.stderr)


def warn_unconverged() -> None:
    """On the terminal: every system whose V-iteration stopped at max_iterations."""
    from pdtorch.viteration import unconverged_warnings

    summaries = {s: LAYOUT.viteration_summary(s) for s in SYSTEMS}
    for line in unconverged_warnings(summaries):
        print(line, file=sys.stderr)
