#!/usr/bin/env python
"""Mutation testing of the core numerical modules with mutmut (not part of CI; slow).

For each target module, a scratch copy of the repository (its git-tracked files) gets a
``setup.cfg`` that tells mutmut to mutate only that module and to run only its unit tests
(``-m "not slow"``); ``mutmut run`` then applies every mutant and ``mutmut results`` lists
the survivors. A per-module kill rate is printed and written as JSON.

    pip install mutmut                       # from the package index; not a dependency
    nice python scripts/mutation.py                         # every module
    nice python scripts/mutation.py stats fuzzy --budget 600 --out mutation.json

``--budget`` seconds per module: mutants not run by then count as *not checked* (listed, never
as killed). Killed = a test failed or timed out; survived = every selected test passed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

TARGETS: dict[str, tuple[str, list[str]]] = {
    "stats": ("pdtorch/stats.py", ["tests/test_stats.py"]),
    "estimators": ("pdtorch/estimators.py", ["tests/test_stats.py"]),
    "chebyshev_poly": ("pdtorch/derivation/chebyshev_poly.py", ["tests/test_chebyshev.py"]),
    "evaluation": ("pdtorch/evaluation.py", ["tests/test_evaluation.py"]),
    "fuzzy": ("pdtorch/fuzzy.py", ["tests/test_fuzzy.py"]),
    "viteration": ("pdtorch/viteration.py", ["tests/test_viteration.py"]),
}

SETUP_CFG = """[mutmut]
source_paths = pdtorch/
only_mutate = {module}
pytest_add_cli_args_test_selection = {tests}
pytest_add_cli_args = -m
    not slow
    -p
    no:cacheprovider
also_copy = workflow/
    Snakefile
use_git_change_detection = false
"""


def _scratch_copy(dest: Path) -> None:
    files = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True
    ).stdout.split()
    for name in files:
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)


def _results(workdir: Path, env: dict) -> dict[str, str]:
    """mutant name -> status, from ``mutmut results --all true``."""
    out = subprocess.run(
        [sys.executable, "-m", "mutmut", "results", "--all", "true"],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
    ).stdout
    status = {}
    for line in out.splitlines():
        m = re.match(r"\s*(\S+): (.+)$", line)
        if m:
            status[m.group(1)] = m.group(2).strip()
    return status


_DIFFS = """
import json, sys
from mutmut.__main__ import find_mutant
from mutmut.mutation.diff_apply import get_diff_for_mutant
out = {}
for name in json.load(sys.stdin):
    out[name] = get_diff_for_mutant(name, path=find_mutant(name).path)
print(json.dumps(out))
"""


def _diffs(workdir: Path, env: dict, mutants: list[str]) -> dict[str, str]:
    """The diff of every given mutant, in one process (``mutmut show`` per mutant is slow)."""
    if not mutants:
        return {}
    proc = subprocess.run(
        [sys.executable, "-c", _DIFFS],
        cwd=workdir,
        env=env,
        input=json.dumps(mutants),
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        return {m: f"(diff unavailable: {proc.stderr[-300:]})" for m in mutants}
    return json.loads(proc.stdout)


def run_target(name: str, budget: float, children: int) -> dict:
    module, tests = TARGETS[name]
    with tempfile.TemporaryDirectory(prefix=f"mutmut-{name}-") as tmp:
        work = Path(tmp)
        _scratch_copy(work)
        (work / "setup.cfg").write_text(SETUP_CFG.format(module=module, tests="\n    ".join(tests)))
        env = dict(os.environ, OMP_NUM_THREADS="1")
        start = time.monotonic()
        proc = subprocess.Popen(
            [sys.executable, "-m", "mutmut", "run", "--max-children", str(children)],
            cwd=work,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            _, err = proc.communicate(timeout=budget)
            timed_out = False
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGTERM)
            _, err = proc.communicate()
            timed_out = True
        seconds = time.monotonic() - start
        status = _results(work, env)
        diffs = _diffs(work, env, [m for m, st in status.items() if st == "survived"])
    counts: dict[str, int] = {}
    for s in status.values():
        counts[s] = counts.get(s, 0) + 1
    killed = counts.get("killed", 0) + counts.get("timeout", 0)
    checked = killed + counts.get("survived", 0)
    return {
        "module": module,
        "tests": tests,
        "seconds": round(seconds, 1),
        "budget_exhausted": timed_out,
        "counts": counts,
        "kill_rate": killed / checked if checked else None,
        "survivors": diffs,
        "stderr_tail": (err or "")[-2000:] if not status else "",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("targets", nargs="*", help=f"modules (default: all of {list(TARGETS)})")
    parser.add_argument("--budget", type=float, default=600.0, help="seconds per module")
    parser.add_argument("--children", type=int, default=1, help="parallel mutant runs")
    parser.add_argument("--out", type=Path, default=Path("mutation.json"))
    args = parser.parse_args(argv)
    unknown = sorted(set(args.targets) - set(TARGETS))
    if unknown:
        parser.error(f"unknown target(s) {unknown}; expected some of {list(TARGETS)}")
    report = {}
    for name in args.targets or list(TARGETS):
        res = run_target(name, args.budget, args.children)
        report[name] = res
        rate = "n/a" if res["kill_rate"] is None else f"{100 * res['kill_rate']:.1f} %"
        print(
            f"{name:15s} {res['module']:40s} kill rate {rate:>8s}  {res['counts']}"
            f"  ({res['seconds']:.0f} s{', budget exhausted' if res['budget_exhausted'] else ''})",
            flush=True,
        )
        args.out.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
