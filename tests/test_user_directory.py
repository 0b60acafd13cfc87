"""The workflow run from a user's own directory, both ways, with the example plugin package:
`snakemake -s <pdtorch>/Snakefile --directory myproject`, and a user's Snakefile that uses
pdtorch's as a Snakemake module. The plugin's rows reach episodes.csv and the report."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pandas as pd
import pytest
import yaml
from conftest import ROOT, snakemake_env

pytestmark = pytest.mark.slow

EXAMPLE = ROOT / "examples" / "cartpole_swingup"


def plugin_env(site: Path) -> dict[str, str]:
    """The environment of a run that sees the example plugin as an installed distribution: its
    package and a ``.dist-info`` with the entry points of its pyproject.toml on PYTHONPATH (what
    ``pip install -e examples/cartpole_swingup`` gives, without changing this venv)."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n"
    )
    lines = []
    for group, eps in project["entry-points"].items():
        lines += [f"[{group}]", *(f"{n} = {v}" for n, v in eps.items())]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    env = snakemake_env()
    env["PYTHONPATH"] = os.pathsep.join([str(site), str(EXAMPLE)])
    return env


def run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc


def check_plugin_rows(project: Path) -> pd.DataFrame:
    config = yaml.safe_load((EXAMPLE / "config.yaml").read_text())
    results = project / "results" / config["run"]
    episodes = pd.read_csv(results / "episodes.csv")
    per_method = episodes.groupby(["vfunction", "method"]).size().to_dict()
    entry = config["systems"]["cartpole_swingup"]
    n = entry["evaluation"]["initial_states"]
    expected = {("multilinear", m): n for m in config["methods"]}  # local_grid: the plugin's
    # the plugin's representation, loaded by entry point, with the methods its entry names
    expected |= {
        ("nearest_core", m): n for m in entry["representations"]["nearest_core"]["methods"]
    }
    assert per_method == expected
    assert set(episodes["system"]) == {"cartpole_swingup"}
    local = episodes[episodes["method"] == "local_grid"]
    assert (local["evals_per_decision"] == 3 + 5 + 4).all()  # #U + points^m + samples
    html = (project / "reports" / config["run"] / "report.html").read_text()
    assert "cartpole_swingup" in html and "local_grid" in html
    # not a paper system: its comparison leads, the user's method first, and no claim verdicts
    assert html.index('id="own-systems"') < html.index('id="claims"')
    assert 'id="no-claims"' in html and 'class="verdict"' not in html
    table = html[html.index('class="own-comparison"') :]
    assert table.index('data-method="local_grid"') < table.index('data-method="fine_grid"')
    # the objective each evaluation ran as, and why
    assert "system cartpole_swingup has no compiled step" in html
    return episodes.drop(columns="ms_per_decision")


def test_the_example_plugin_from_its_own_directory_both_ways(tmp_path):
    env = plugin_env(tmp_path / "site")
    # 1. pdtorch's Snakefile run in the user's directory, which holds only the config
    direct = tmp_path / "direct"
    direct.mkdir()
    shutil.copy(EXAMPLE / "config.yaml", direct)
    run(
        [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "--directory",
         "direct", "--configfile", "direct/config.yaml", "--cores", "2"],
        tmp_path, env,
    )  # fmt: skip
    first = check_plugin_rows(direct)
    # 2. the user's own Snakefile using pdtorch's as a module (the example's, pointed at this
    # checkout), run with plain `snakemake` in that directory
    module = tmp_path / "module"
    module.mkdir()
    shutil.copy(EXAMPLE / "config.yaml", module)
    snakefile = (EXAMPLE / "Snakefile").read_text()
    assert '"../../Snakefile"' in snakefile
    (module / "Snakefile").write_text(snakefile.replace("../../Snakefile", str(ROOT / "Snakefile")))
    run([sys.executable, "-m", "snakemake", "--cores", "2"], module, env)
    second = check_plugin_rows(module)
    pd.testing.assert_frame_equal(first, second)  # the same rows either way
    # nothing of the workflow was written outside the user's directories
    assert not (ROOT / "results" / "cartpole_quick").exists()


def test_the_module_way_checks_the_included_checkout(tmp_path):
    """The checkout check names pdtorch's own directory, not the user's: a user directory
    without pdtorch in it plans fine (a dry run), and `--config` overrides still apply."""
    env = plugin_env(tmp_path / "site")
    project = tmp_path / "myproject"
    project.mkdir()
    shutil.copy(EXAMPLE / "config.yaml", project)
    (project / "Snakefile").write_text(
        (EXAMPLE / "Snakefile").read_text().replace("../../Snakefile", str(ROOT / "Snakefile"))
    )
    proc = run([sys.executable, "-m", "snakemake", "-n", "--cores", "2"], project, env)
    assert "evaluate" in proc.stdout and "pip install -e" not in proc.stderr
    assert not (project / "results").exists()  # a dry run writes nothing


def test_a_broken_plugin_is_one_line_and_snakemake_plans_the_rest(tmp_path):
    """A broken entry point is reported in one line and left out: a config that does not name
    it (quick.yaml) is planned as usual."""
    site = tmp_path / "site"
    info = site / "broken_plug-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plug\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[pdtorch.methods]\noops = nosuchmodule:Thing\n")
    env = snakemake_env()
    env["PYTHONPATH"] = str(site)
    (tmp_path / "w").mkdir()
    cmd = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "--directory", "w",
           "--configfile", str(ROOT / "workflow/config/quick.yaml"), "-n"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout + proc.stderr
    (line,) = [x for x in out.splitlines() if "plugin error" in x]
    assert (
        "plugin error: derivation method plugin 'oops' (nosuchmodule:Thing, entry point "
        "pdtorch.methods of broken-plug 1.0) failed to load: ModuleNotFoundError" in line
    ), out[-2000:]
    assert "left out" in line and "rule evaluate:" in out
