"""Every command in the README's bash blocks, run as written (or accounted for).

The quick-run commands run in a copy of the quick workflow's directory; commands of the
paper run are dry-run (`-n` appended: they would take minutes); the rest are run by
.ci/run or other tests (ELSEWHERE), or not at all (NOT_RUN, with the reason).
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from conftest import ROOT, snakemake_env

pytestmark = pytest.mark.slow

# commands that this test does not run, and where they are run instead
ELSEWHERE = {
    "pip install -r requirements.lock && pip install --no-deps -e . && snakemake --cores 2": (
        ".ci/run (the full reproduction)"
    ),
    "pytest": ".ci/run",
    'pip install -e ".[slurm]"': ".ci/run",
    "ruff check . && ruff format --check .": ".ci/run",
    "lint-imports": ".ci/run",
    "snakefmt --check Snakefile workflow/rules/": ".ci/run",
    "snakemake --workflow-profile workflow/profiles/slurm": "tests/test_slurm.py",
    'apt-get install slurm-wlm && pip install -e ".[slurm]"': ".ci/run",
    "scripts/slurm-cluster.sh up": "tests/test_slurm.py",
    "scripts/slurm-cluster.sh down": "tests/test_slurm.py",
    "snakemake --profile workflow/profiles/slurm --slurm-status-command squeue "
    "--configfile workflow/config/quick.yaml": "tests/test_slurm.py",
    "tail -f results/quick/logs/viterate/double_pendulum.log": "never ends (follows a log)",
    "pip install -e examples/cartpole_swingup": ".ci/run (tests/test_user_directory.py puts "
    "the example on PYTHONPATH instead)",
    "cd examples/cartpole_swingup && snakemake --cores 2": ".ci/run and "
    "tests/test_user_directory.py",
}


# commands not run anywhere, and why
NOT_RUN = {
    "pdtorch gym-eval": "needs the paper run's gym V-functions (minutes); its quick-config "
    "twin runs in every workflow test as rule gym_eval",
}


def readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        joined = re.sub(r"\\\n\s*", "", block)
        for line in joined.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()  # trailing comments
            if line and not line.startswith("#"):
                commands.append(line)
    return commands


def inline_commands() -> list[str]:
    """The commands quoted inline (`...`) in the README's prose, outside the code blocks."""
    prose = re.sub(r"```.*?```", "", (ROOT / "README.md").read_text(), flags=re.S)
    spans = re.findall(r"`([^`]+)`", prose)
    return [s for s in spans if re.match(r"(pdtorch|python|snakemake|nice python) ", s)]


def test_inline_commands_carry_no_placeholders_to_copy():
    """Optional arguments in brackets (`[--system ...]`) and path placeholders
    (`results/<run>/...`) fail when copied: the runnable form goes in a bash block (run by
    the test below), the prose names the options."""
    bad = [c for c in inline_commands() if "[--" in c or re.search(r"results/<\w+>", c)]
    assert not bad, bad


def is_paper_run(command: str) -> bool:
    return command.startswith("snakemake") and "quick.yaml" not in command


def test_the_readme_lists_the_commands_this_test_knows():
    commands = readme_commands()
    assert len(commands) >= 15
    missing = set(ELSEWHERE) - set(commands)
    assert not missing, f"ELSEWHERE names commands no longer in the README: {missing}"


def test_every_readme_command_runs_as_written(quick_run, tmp_path):
    work = tmp_path / "readme"
    shutil.copytree(quick_run.workdir, work, symlinks=True)
    # the checkout as a user has it (the Snakefile checks that its pdtorch is the jobs' one)
    for name in ("Snakefile", "workflow", "pdtorch", "benchmarks"):
        (work / name).symlink_to(ROOT / name)
    ran = []
    for command in readme_commands():
        if command in ELSEWHERE:
            continue
        if any(command.startswith(prefix) for prefix in NOT_RUN):
            continue
        run = command + " -n" if is_paper_run(command) else command
        proc = subprocess.run(
            ["bash", "-c", run], cwd=work, env=snakemake_env(), capture_output=True, text=True
        )
        assert proc.returncode == 0, f"{run}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        if "--configfile workflow/config/quick.yaml" in command and "-n" not in run:
            assert "run=paper" not in proc.stderr
        ran.append(run)
    assert any("--report report.zip" in c for c in ran) and (work / "report.zip").exists()
    assert any(c.startswith("pdtorch evaluate") for c in ran)
    assert sum(c.endswith(" -n") for c in ran) >= 2  # the paper-run commands were planned
