# Helpers of the Snakefile (no rules here), and the config check that runs before any rule.

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import yaml
from snakemake.exceptions import WorkflowError


def use_this_environment() -> None:
    """Make the rules run the `pdtorch` of the environment Snakemake runs in, activated or not."""
    path = os.environ.get("PATH", "")
    os.environ.update(PATH=os.pathsep.join([str(Path(sys.executable).parent), path]))


def reject_noop_overrides() -> None:
    """Refuse ``--config key={}``: Snakemake merges nested mappings, so it would change nothing."""
    for key, value in (workflow.config_settings.config or {}).items():
        if isinstance(value, dict) and not value:
            raise WorkflowError(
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
    here = (Path(workflow.basedir) / "pdtorch").resolve()
    exe = shutil.which("pdtorch")
    if exe is None:
        raise WorkflowError(
            f"no `pdtorch` command on PATH for the jobs to run: install this checkout "
            f"(pip install -e {workflow.basedir}) in the environment Snakemake runs in"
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
        raise WorkflowError(
            f"the jobs' `pdtorch` ({exe}) runs pdtorch from {there or 'nowhere (not importable)'}, "
            f"but this workflow validates the config with {here}: install this checkout "
            f"(pip install -e {workflow.basedir}) or run the installed copy's Snakefile"
        )


def validated(config: dict) -> dict:
    """The config checked and with its defaults filled in by pdtorch.config (one line if bad)."""
    try:
        return pdtorch.config.validate(config)
    except pdtorch.config.ConfigError as exc:
        raise WorkflowError(exc.one_line()) from None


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
    """Before the first job: write the effective config."""
    write_effective_config(path)


def as_key(obj) -> str:
    """A canonical JSON string of what a rule depends on, for Snakemake's params trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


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
sys.path.insert(0, workflow.basedir)  # validate with this checkout's pdtorch ...
import pdtorch.config  # noqa: E402
import pdtorch.plan  # noqa: E402

check_jobs_run_this_checkout()  # ... which must be the one the jobs run
_config = validated(config)
config.clear()
config.update(_config)


def warn_unconverged() -> None:
    """On the terminal: every system whose V-iteration stopped at max_iterations."""
    from pdtorch.viteration import unconverged_warnings

    summaries = {s: LAYOUT.viteration_summary(s) for s in SYSTEMS}
    for line in unconverged_warnings(summaries):
        print(line, file=sys.stderr)
