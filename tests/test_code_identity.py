"""Code identity (pdtorch.identity): a class's code hash follows its own source and nothing
else; every artifact and table records the hashes of the classes that made it, a command run
by hand on a stale one names the class that changed, and `snakemake -n` after an edit of the
example plugin lists exactly the jobs that edit touches."""

from __future__ import annotations

import base64
import importlib
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml
from conftest import QUICK, ROOT, snakemake_env, write_code_sidecars

from pdtorch import cli, derivation, identity, plan, representations, systems
from pdtorch import config as cfg
from pdtorch.io import ArtifactError, save_code_sidecar
from pdtorch.sampling import Transitions

EXAMPLE = ROOT / "examples" / "cartpole_swingup"

# a plugin system made of two modules (the class and a constants module it uses by name),
# and a module of the same package that the class does not use
SERVO = """
import dataclasses
import torch
from pdtorch.systems.base import System
from . import constants


@dataclasses.dataclass(frozen=True)
class Servo(System):
    name = "servo_{tag}"
    state_names = ("theta", "omega")
    action_names = ("voltage",)
    periodic = (False, False)
    goal = (0.0, 0.0)

    dt: float = 0.05
    gamma: float = 0.95
    max_voltage: float = 2.0

    def state_bounds(self):
        return torch.tensor([-1.0, -2.0]), torch.tensor([1.0, 2.0])

    def action_bounds(self):
        return torch.tensor([-self.max_voltage]), torch.tensor([self.max_voltage])

    def discrete_actions(self):
        return [[-self.max_voltage, 0.0, self.max_voltage]]

    def derivative(self, x, u):
        return torch.stack([x[..., 1], constants.GAIN * u[..., 0] - x[..., 1]], -1)

    def reward(self, x, u, x_next):
        return -(x_next[..., 0] ** 2)
"""


def make_package(root: Path, tag: str) -> str:
    """A plugin package ``servo_<tag>`` under ``root`` (on sys.path): its name."""
    name = f"servo_{tag}"
    pkg = root / name
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "system.py").write_text(SERVO.replace("{tag}", tag))
    (pkg / "constants.py").write_text("GAIN = 10.0\n")
    (pkg / "unrelated.py").write_text("def helper():\n    return 1\n")
    return name


def load(name: str, module: str = "system"):
    """The freshly imported module ``name.module`` (its edits seen)."""
    for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
        del sys.modules[key]
    importlib.invalidate_caches()
    return importlib.import_module(f"{name}.{module}")


@pytest.fixture
def servo(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    tag = re.sub(r"\W", "_", tmp_path.name)[-20:]
    name = make_package(tmp_path, tag)
    yield tmp_path / name, name
    for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
        del sys.modules[key]


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new))


def test_the_hash_follows_a_constant_and_a_dynamics_edit(servo):
    pkg, name = servo
    first = identity.code_hash(load(name).Servo)
    assert identity.code_hash(load(name).Servo) == first  # deterministic, per content
    assert re.fullmatch(r"[0-9a-f]{64}", first)
    edit(pkg / "system.py", "max_voltage: float = 2.0", "max_voltage: float = 2.5")
    constant = identity.code_hash(load(name).Servo)
    assert constant != first
    edit(pkg / "system.py", "- x[..., 1]], -1)", "+ x[..., 1]], -1)")  # a sign in the dynamics
    dynamics = identity.code_hash(load(name).Servo)
    assert dynamics not in (first, constant)
    edit(pkg / "system.py", "+ x[..., 1]], -1)", "- x[..., 1]], -1)")
    edit(pkg / "system.py", "max_voltage: float = 2.5", "max_voltage: float = 2.0")
    assert identity.code_hash(load(name).Servo) == first  # the same source, the same hash


def test_a_module_the_class_uses_counts_an_unrelated_one_does_not(servo):
    pkg, name = servo
    cls = load(name).Servo
    assert identity.class_modules(cls) == sorted(
        [f"{name}.constants", f"{name}.system", "pdtorch.systems.base"]
    )
    first = identity.code_hash(cls)
    (pkg / "unrelated.py").write_text("def helper():\n    return 2  # changed\n")
    assert identity.code_hash(load(name).Servo) == first
    (pkg / "constants.py").write_text("GAIN = 11.0\n")
    assert identity.code_hash(load(name).Servo) != first


def test_the_distribution_is_part_of_a_plugins_hash(servo):
    _, name = servo
    cls = load(name).Servo
    assert identity.code_hash(cls, "servo 1.0") != identity.code_hash(cls, "servo 1.1")
    assert identity.code_hash(cls, "servo 1.0") != identity.code_hash(cls)
    assert identity.identity(cls, "servo 1.0")["distribution"] == "servo 1.0"


def test_built_in_classes_hash_their_own_modules_only():
    assert identity.class_modules(systems.REGISTRY["pendulum"]) == [
        "pdtorch.systems.base",
        "pdtorch.systems.pendulum",
    ]
    # chebyshev's polynomial maximiser and gradient steps are its code too
    assert identity.class_modules(derivation.REGISTRY["chebyshev"]) == [
        "pdtorch.derivation.base",
        "pdtorch.derivation.chebyshev",
        "pdtorch.derivation.chebyshev_poly",
        "pdtorch.derivation.gradient",
    ]
    assert identity.class_modules(derivation.REGISTRY["discrete"]) == [
        "pdtorch.derivation.base",
        "pdtorch.derivation.discrete",
    ]
    # the B-spline's lean layout is imported inside build: named in code_modules
    assert "pdtorch.representations.bspline_lean" in identity.class_modules(
        representations.REGISTRY["bspline"]
    )
    registries = (systems.REGISTRY, derivation.REGISTRY, representations.REGISTRY)
    hashes = {identity.code_hash(reg[n]) for reg in registries for n in reg}
    assert len(hashes) == sum(len(reg) for reg in registries)  # no two classes share one


def test_each_stage_records_the_classes_that_make_it():
    config = cfg.load(QUICK)
    system = next(s for s in config["systems"] if s == "pendulum")
    pend = systems.REGISTRY.identity("pendulum")
    assert cfg.sampling_code(config, system) == {"system": {"pendulum": pend}}
    assert cfg.viteration_code(config, system) == cfg.sampling_code(config, system)
    code = cfg.evaluation_code(config, system, "multilinear", "chebyshev")
    assert code == {
        "method": {"chebyshev": derivation.REGISTRY.identity("chebyshev")},
        "system": {"pendulum": pend},
    }
    pchip = cfg.representation_code(config, system, "pchip")
    assert pchip["representation"] == {"pchip": representations.REGISTRY.identity("pchip")}
    assert "method" not in pchip
    # a representation's code is in its own jobs' records only: a pchip edit leaves the
    # multilinear evaluations alone, a chebyshev edit the discrete ones
    on_pchip = cfg.evaluation_code(config, system, "pchip", "chebyshev")
    assert on_pchip["representation"] == pchip["representation"]
    assert "representation" not in code
    assert (
        "chebyshev" not in cfg.evaluation_code(config, system, "multilinear", "discrete")["method"]
    )
    run = cfg.run_code(config, plan.evaluations(config))
    assert set(run["method"]) == {cfg.method_class(config, system, m) for m in config["methods"]}


# ------------------------------------------------------------ the stale check, by hand
def stale_message(caplog, argv) -> str:
    """The one ERROR line of a `pdtorch` command that exits 2."""
    caplog.clear()
    assert cli.main(argv) == 2
    (line,) = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    return line


def test_a_stale_artifact_names_the_class_whose_code_changed(tmp_path, caplog):
    config = cfg.load(QUICK)
    path = tmp_path / "transitions.pt"
    argv = ["sample", "--config", str(QUICK), "--system", "pendulum", "--out", str(path)]
    assert cli.main(argv) == 0
    installed = cfg.sampling_code(config, "pendulum")
    assert Transitions.load(path, code=installed).reward.numel() > 0
    # as if pendulum.py had been edited since: its recorded hash is another
    data = torch.load(path, weights_only=True)
    old = "ab12" * 16
    data["code"]["system"]["pendulum"]["hash"] = old
    torch.save(data, path)
    out = tmp_path / "v.pt"
    line = stale_message(
        caplog,
        ["viterate", "--config", str(QUICK), "--system", "pendulum", "--transitions", str(path),
         "--out", str(out)],
    )  # fmt: skip
    new = installed["system"]["pendulum"]["hash"]
    assert (
        f"transitions artifact {path} was made by system class pendulum with code hash "
        f"{old[:12]}… but the installed code gives {new[:12]}…: the system's code changed; "
        "remake it with rule sample (`pdtorch sample`)"
    ) in line
    assert path.exists() and not out.exists()  # by hand: left where it is
    # an artifact of before code hashes: stale too
    del data["code"]
    torch.save(data, path)
    with pytest.raises(ArtifactError, match="records no code hash of system class pendulum"):
        Transitions.load(path, code=installed)


def test_a_stale_table_names_the_method_whose_code_changed(tmp_path, caplog):
    quick = yaml.safe_load(QUICK.read_text())
    conf = {"run": "t", "seed": 3, "methods": {"discrete": {}, "cem": {}}}
    conf["systems"] = {"pendulum": quick["systems"]["pendulum"]}
    conf["systems"]["pendulum"].pop("representations", None)
    conf["systems"]["pendulum"]["evaluation"]["initial_states"] = 3
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(conf))
    tables = []
    for method in ("discrete", "cem"):
        rows = pd.DataFrame(
            {"system": "pendulum", "method": method, "vfunction": "multilinear",
             "initial_state": range(3), "avg_reward": [-1.0, -2.0, -3.0],
             "discounted_return": -1.0, "ss_error": 0.1, "chattering": 0.0, "success": True,
             "evals_per_decision": 3, "ms_per_decision": 0.1}
        )  # fmt: skip
        rows.to_csv(tmp_path / f"{method}.csv", index=False)
        tables.append(tmp_path / f"{method}.csv")
    write_code_sidecars(config, tables)
    out = ["--out-episodes", str(tmp_path / "e.csv"), "--out-summary", str(tmp_path / "s.csv"),
           "--out-tests", str(tmp_path / "x.csv"), "--resamples", "99"]  # fmt: skip
    args = ["stats", "--config", str(config), "--tables", *map(str, tables), *out]
    assert cli.main(args) == 0
    record = json.loads(identity.sidecar(tmp_path / "e.csv").read_text())["code"]
    assert set(record["method"]) == {"discrete", "cem"} and set(record["system"]) == {"pendulum"}
    # cem.py edited since its table was made
    sidecar = identity.sidecar(tables[1])
    code = json.loads(sidecar.read_text())["code"]
    code["method"]["cem"]["hash"] = "cd34" * 16
    save_code_sidecar(tables[1], code)
    line = stale_message(caplog, args)
    assert (
        f"episode table {tables[1]} was made by method class cem with code hash cd34cd34cd34… "
        "but the installed code gives"
    ) in line
    assert "the method's code changed; remake it with rule evaluate (`pdtorch evaluate`)" in line
    sidecar.unlink()
    assert "records no code hash of" in stale_message(caplog, args)


# ------------------------------------------------------------ the done-when dry runs
def plugin_site(site: Path) -> Path:
    """A copy of the example plugin's package and a ``.dist-info`` with its entry points in
    ``site`` (on PYTHONPATH first: what an install of the copy gives); the copy's package."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n"
    )
    lines = []
    for group, eps in project["entry-points"].items():
        lines += [f"[{group}]", *(f"{n} = {v}" for n, v in eps.items())]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    shutil.copytree(EXAMPLE / "cartpole_swingup", site / "cartpole_swingup")
    return site / "cartpole_swingup"


def dry_run_jobs(stdout: str) -> list[tuple[str, str]]:
    """(rule, wildcards) of every job a dry run lists."""
    jobs = []
    for block in re.split(r"\n(?=(?:local)?rule \w+:)", stdout):
        head = re.match(r"(?:local)?rule (\w+):", block.strip())
        if head:
            wildcards = re.search(r"^\s*wildcards: (.*)$", block, re.M)
            jobs.append((head.group(1), wildcards.group(1) if wildcards else ""))
    return sorted(jobs)


def test_an_edit_of_the_plugin_reruns_exactly_the_jobs_it_touches(tmp_path):
    """The example plugin's system constant edited: its sample, viterate and everything
    downstream rerun, the built-in system beside it does not; its method edited: only that
    method's evaluations (and the gain, stats and report that read them); its representation
    edited: only that representation's jobs."""
    site = tmp_path / "site"
    pkg = plugin_site(site)
    env = snakemake_env()
    env["PYTHONPATH"] = str(site)
    config = yaml.safe_load((EXAMPLE / "config.yaml").read_text())
    pendulum = yaml.safe_load(QUICK.read_text())["systems"]["pendulum"]
    pendulum.pop("representations", None)
    pendulum.pop("gain", None)
    config["systems"]["pendulum"] = pendulum
    project = tmp_path / "p"
    project.mkdir()
    (project / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    base = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "--directory",
            str(project), "--configfile", str(project / "config.yaml"), "--cores", "1"]  # fmt: skip

    def snakemake(*args: str) -> str:
        proc = subprocess.run([*base, *args], env=env, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        return proc.stdout

    # a finished run without running it: the outputs as files, recorded by --touch
    snakemake("--touch")
    for encoded in os.listdir(project / ".snakemake" / "metadata"):
        out = project / base64.b64decode(encoded).decode()
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.name == "figures":
            out.mkdir()
        else:  # the end-of-run hook reads the V-iteration summaries
            out.write_text("{}" if out.suffix == ".json" else "")
    snakemake("--touch")

    edit(pkg / "system.py", "max_force: float = 10.0", "max_force: float = 12.0")
    cart = "system=cartpole_swingup"
    jobs = dry_run_jobs(snakemake("-n"))
    evaluations = [("evaluate", f"{cart}, evaluation={m}") for m in config["methods"]]
    crisp = config["systems"]["cartpole_swingup"]["representations"]["nearest_core"]["methods"]
    evaluations += [("evaluate", f"{cart}, evaluation=nearest_core/{m}") for m in crisp]
    assert jobs == sorted(
        [("all", ""), ("gain", f"{cart}, vfunction=multilinear"),
         ("gain", f"{cart}, vfunction=nearest_core"), ("report", ""),
         ("represent", f"{cart}, representation=nearest_core"),
         ("sample", cart), ("stats", ""), ("viterate", cart), *evaluations]
    )  # fmt: skip

    edit(pkg / "system.py", "max_force: float = 12.0", "max_force: float = 10.0")
    text = (pkg / "local_grid.py").read_text()
    (pkg / "local_grid.py").write_text(text + "\n# an edit of the method's module\n")
    jobs = dry_run_jobs(snakemake("-n"))
    assert jobs == sorted(
        [("all", ""), ("evaluate", f"{cart}, evaluation=local_grid"),
         ("evaluate", f"{cart}, evaluation=nearest_core/local_grid"),
         ("evaluate", "system=pendulum, evaluation=local_grid"),
         ("gain", f"{cart}, vfunction=multilinear"),
         ("gain", f"{cart}, vfunction=nearest_core"),
         ("gain", "system=pendulum, vfunction=multilinear"), ("report", ""), ("stats", ""),
         ("regret", "")]  # the pendulum's regret against its reference reads its evaluations
    )  # fmt: skip

    (pkg / "local_grid.py").write_text(text)
    edit(pkg / "nearest_core.py", "argmin_k |x_d - c_k|", "argmin_k |x_d - c_k| (edited)")
    jobs = dry_run_jobs(snakemake("-n"))
    assert jobs == sorted(
        [("all", ""), ("represent", f"{cart}, representation=nearest_core"),
         *[("evaluate", f"{cart}, evaluation=nearest_core/{m}") for m in crisp],
         ("gain", f"{cart}, vfunction=nearest_core"), ("report", ""), ("stats", "")]
    )  # fmt: skip  # the representation plugin edited: its own jobs and what reads them


# ------------------------------------------------------------ byte-identical artifacts
def test_two_identical_runs_write_identical_artifacts(tmp_path):
    """sample, viterate, improve and represent (pchip, bspline dense and lean) twice: the
    same bytes (no temporary file name in the archive, no timing in the payload)."""
    grid = [{"count": 16}, {"count": 15}]
    entry = {"grid": grid, "viteration": {"epsilon": 1.0e-3, "max_iterations": 5000}}
    conf = {
        "run": "bytes",
        "seed": 1,
        "methods": {"discrete": {}, "fine_grid": {"points": 5}},
        "systems": {
            "pendulum": {
                **entry,
                "representations": {"multilinear": {}, "pchip": {}, "bspline": {}},
            },
            "pendulum_lean": {
                **entry,
                "model": "pendulum",
                "representations": {"multilinear": {}, "bspline": {"layout": "lean"}},
            },
            "pendulum_improved": {
                **entry,
                "model": "pendulum",
                "improvement": {"rounds": 1, "method": "fine_grid"},
            },
        },
    }
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(conf))
    written = {}
    for run in ("a", "b"):
        d = tmp_path / run
        d.mkdir()

        def pdtorch(*argv: str) -> None:
            assert cli.main([argv[0], "--config", str(config), *argv[1:]]) == 0

        for system in conf["systems"]:
            t, v = str(d / f"{system}.t.pt"), str(d / f"{system}.v.pt")
            pdtorch("sample", "--system", system, "--out", t)
            summary = str(d / f"{system}.json")
            pdtorch(
                "viterate", "--system", system, "--transitions", t, "--out", v, "--summary", summary
            )
        base = {
            "--vfunction": d / "pendulum_improved.v.pt",
            "--transitions": d / "pendulum_improved.t.pt",
        }
        improve = [x for kv in base.items() for x in map(str, kv)]
        pdtorch(
            "improve",
            "--system",
            "pendulum_improved",
            *improve,
            "--out",
            str(d / "improved.pt"),
            "--summary",
            str(d / "improved.json"),
        )
        for system, rep in (
            ("pendulum", "pchip"),
            ("pendulum", "bspline"),
            ("pendulum_lean", "bspline"),
        ):
            v, out = str(d / f"{system}.v.pt"), str(d / f"{system}.{rep}.pt")
            pdtorch(
                "represent",
                "--system",
                system,
                "--representation",
                rep,
                "--vfunction",
                v,
                "--out",
                out,
            )
        written[run] = {p.name: p.read_bytes() for p in sorted(d.glob("*.pt"))}
    assert len(written["a"]) == 3 * 2 + 1 + 3
    for name, data in written["a"].items():
        assert data == written["b"][name], name
    # the timings went beside the artifacts
    assert json.loads((tmp_path / "a" / "pendulum.json").read_text())["wall_time_s"] > 0
    assert len(json.loads((tmp_path / "a" / "improved.json").read_text())["iteration_seconds"]) == 1


# ------------------------------------------------------------ the report's provenance
def test_the_provenance_lists_plugin_distributions_and_code_hashes(servo, monkeypatch):
    from pdtorch.report.provenance import code_rows, plugin_distributions

    pkg, name = servo
    cls = load(name).Servo
    reg = systems.REGISTRY
    monkeypatch.setitem(reg.data, cls.name, cls)
    monkeypatch.setitem(reg.distributions, cls.name, "servo-dist 1.5")
    rows = {r["distribution"]: r for r in plugin_distributions()}
    row = rows["servo-dist"]
    assert row["version"] == "1.5" and row["classes"] == f"system {cls.name}"
    assert row["hash"] == identity.package_hash([name])
    # the distribution's content: any of its files, used by a class or not
    (pkg / "unrelated.py").write_text("def helper():\n    return 3\n")
    assert identity.package_hash([name]) != row["hash"]
    code = identity.merge(
        {"system": {cls.name: reg.identity(cls.name)}},
        {"method": {"discrete": derivation.REGISTRY.identity("discrete")}},
    )
    listed = code_rows(code)
    assert [(r["role"], r["name"]) for r in listed] == [
        ("system", cls.name),
        ("method", "discrete"),
    ]
    assert listed[0]["distribution"] == "servo-dist 1.5"
    assert listed[0]["hash"] == identity.code_hash(cls, "servo-dist 1.5")
    assert listed[1]["distribution"] == "pdtorch (built in)"
