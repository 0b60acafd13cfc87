"""Every command and code block of the README and of every page under docs/, run as written
(or accounted for).

Bash blocks: the quick-run commands run in a copy of the quick workflow's directory; commands
of the paper run are dry-run (`-n` appended: they would take minutes); the rest are run by
.ci/run or other tests (ELSEWHERE), or not at all (NOT_RUN, with the reason).
Python blocks: each page's blocks run in order in one process (a page is a notebook), in the
same directory; a block whose title says "not run" is skipped (few: FEW_NOT_RUN).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import ROOT, snakemake_env

pytestmark = pytest.mark.slow

# commands that this test does not run, and where they are run instead
ELSEWHERE = {
    "pip install -r requirements.lock && pip install --no-deps -e . && snakemake --cores 2": (
        ".ci/run (the full reproduction)"
    ),
    "pytest": ".ci/run",
    # docs/reproducibility.md: minutes each on the quick run (a sample of its jobs re-executed)
    "pdtorch verify results/quick": ".ci/run (on the archived quick run, unpacked)",
    "pdtorch verify results/quick --jobs 10 --seed 3": "tests/test_verify.py (--jobs, a tiny run)",
    "pdtorch verify results/quick --all": "tests/test_verify.py (every job of a tiny run)",
    "pdtorch verify quick.tar.gz": "tests/test_verify.py (a tiny run's archive)",
    "pdtorch archive results/quick quick.tar.gz": ".ci/run and tests/test_verify.py",
    "pdtorch archive results/quick quick.zip --with-artifacts": ".ci/run, tests/test_verify.py",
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


def _nav_pages(nav) -> list[str]:
    pages = []
    for entry in nav:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        pages += _nav_pages(value) if isinstance(value, list) else [value]
    return pages


# the README, then the site's pages in the order of its navigation
PAGES = [
    ROOT / "README.md",
    *(
        ROOT / "docs" / page
        for page in _nav_pages(yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"])
    ),
]
FEW_NOT_RUN = 4  # python blocks marked not run, at most
BLOCK = re.compile(
    r"^[ \t]*```(?P<lang>\w+)(?P<info>[^\n]*)\n(?P<code>.*?)^[ \t]*```", flags=re.S | re.M
)


def blocks(page: Path, lang: str) -> list[tuple[str, str]]:
    """The (info string, code) of the page's fenced blocks in ``lang``."""
    return [(m["info"], m["code"]) for m in BLOCK.finditer(page.read_text()) if m["lang"] == lang]


def not_run(info: str) -> bool:
    return "not run" in info


def readme_commands() -> list[str]:
    """The commands of every bash block of the README and the docs pages, in page order."""
    commands = []
    for block in [
        code for page in PAGES for info, code in blocks(page, "bash") if not not_run(info)
    ]:
        joined = re.sub(r"\\\n\s*", "", block)
        for line in joined.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()  # trailing comments
            if line and not line.startswith("#"):
                commands.append(line)
    return commands


def inline_commands() -> list[str]:
    """The commands quoted inline (`...`) in the pages' prose, outside the code blocks."""
    spans = []
    for page in PAGES:
        prose = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        spans += re.findall(r"`([^`]+)`", prose)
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
    assert not missing, f"ELSEWHERE names commands no longer in the docs: {missing}"


def test_few_blocks_are_marked_not_run():
    marked = [(p.name, info) for p in PAGES for info, _ in blocks(p, "python") if not_run(info)]
    marked += [(p.name, info) for p in PAGES for info, _ in blocks(p, "bash") if not_run(info)]
    assert len(marked) <= FEW_NOT_RUN, marked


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


def test_every_python_block_runs(quick_run, tmp_path):
    """Each page's python blocks, in order, in one fresh process per page, in a copy of the
    quick run's directory; the tutorial within two minutes."""
    work = tmp_path / "pages"
    shutil.copytree(quick_run.workdir, work, symlinks=True)
    pages = {p: [code for info, code in blocks(p, "python") if not not_run(info)] for p in PAGES}
    pages = {p: codes for p, codes in pages.items() if codes}
    assert ROOT / "docs" / "library" / "tutorial.md" in pages
    for page, codes in pages.items():
        script = work / f"{page.stem}_blocks.py"
        script.write_text("\n\n".join(codes))
        start = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, str(script)],
            cwd=work,
            env=snakemake_env(),
            capture_output=True,
            text=True,
        )
        elapsed = time.perf_counter() - start
        assert proc.returncode == 0, f"{page}:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
        if page.name == "tutorial.md":
            assert elapsed < 120, f"the tutorial took {elapsed:.0f} s"
