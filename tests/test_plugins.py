"""Plugins: systems, methods and representations from other installed packages (entry points)
or named by a config (``plugins: [module:Class]``); a broken or clashing one is one line."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from conftest import QUICK, ROOT, snakemake_env

from pdtorch import config as cfg
from pdtorch import derivation, representations, systems
from pdtorch.plugins import PluginError, Registry, entry_points, register_config
from pdtorch.registry import build
from pdtorch.systems.base import System

EXAMPLE = ROOT / "examples" / "cartpole_swingup"


def fake_distribution(root: Path, name: str, entry_points: dict[str, dict[str, str]]) -> Path:
    """A minimal installed distribution ``name`` 1.0 under ``root`` (a ``sys.path`` entry):
    its ``.dist-info`` with METADATA and ``entry_points.txt``."""
    info = root / f"{name.replace('-', '_')}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n")
    lines = []
    for group, eps in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{n} = {v}" for n, v in eps.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return root


MODULE = """
import dataclasses
from pdtorch.systems.pendulum import Pendulum
from pdtorch.derivation.discrete import Discrete


@dataclasses.dataclass(frozen=True)
class Slow(Pendulum):
    name = "slow_pendulum"
    max_voltage: float = 1.0


@dataclasses.dataclass(frozen=True)
class Slow2(Pendulum):
    name = "slow_pendulum"


@dataclasses.dataclass(frozen=True)
class Imposter(Pendulum):
    name = "pendulum"


@dataclasses.dataclass(frozen=True)
class Misnamed(Pendulum):
    name = "something_else"


@dataclasses.dataclass(frozen=True)
class Greedy(Discrete):
    name = "greedy"


MODULE_CONSTANT = 3
"""


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    """A sys.path entry holding module ``fakeplug`` (see MODULE)."""
    (tmp_path / "fakeplug.py").write_text(textwrap.dedent(MODULE))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "fakeplug", raising=False)  # each test imports its own
    yield tmp_path
    sys.modules.pop("fakeplug", None)


def systems_registry() -> Registry:
    """A fresh system registry (the built-ins), loading the entry points visible now."""
    return Registry("system", System, dict(systems.REGISTRY.builtins))


def test_an_entry_point_joins_the_registry_naming_its_package(plugin_path):
    fake_distribution(
        plugin_path, "fake-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow"}}
    )
    reg = systems_registry()
    assert "slow_pendulum" in reg and reg["slow_pendulum"].__name__ == "Slow"
    assert {"pendulum", "double_pendulum"} <= set(reg)  # the built-ins stay
    assert reg.origins["slow_pendulum"] == "fake-plug 1.0"
    # and through the library's own path: make() with a parameter of the plugin's class
    built = reg["slow_pendulum"](max_voltage=0.5)
    assert built.name == "slow_pendulum" and built.max_voltage == 0.5


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("fakeplug:Missing", "failed to load: AttributeError"),
        ("nosuchmodule:Thing", "failed to load: ModuleNotFoundError"),
        ("fakeplug:Greedy", "not a subclass of pdtorch.systems.base.System"),
        ("fakeplug:Misnamed", "is named 'something_else'"),
    ],
)
def test_a_broken_entry_point_is_left_out_in_one_line_naming_it_and_its_package(
    plugin_path, value, expected, caplog
):
    name = "something" if "Misnamed" not in value else "bad_name"
    fake_distribution(plugin_path, "broken-plug", {"pdtorch.systems": {name: value}})
    reg = systems_registry()
    with caplog.at_level("WARNING", logger="pdtorch.plugins"):
        names = set(reg)  # loading does not raise: the built-ins and good plugins stay usable
    assert name not in names and {"pendulum", "double_pendulum"} <= names
    (record,) = caplog.records
    line = record.getMessage()
    assert "\n" not in line and line.startswith("plugin error: system plugin")
    assert f"{name!r}" in line and "broken-plug 1.0" in line and value in line
    assert expected in line and line.endswith(f"left out: a config that names {name!r} fails")
    # naming it fails in that line (the registry's builder, which every config check uses)
    with pytest.raises(ValueError, match="cannot be used: plugin error: system plugin") as err:
        build(reg, "system", name, {})
    assert expected in str(err.value) and "broken-plug 1.0" in str(err.value)
    assert reg.unusable("pendulum") is None and build(reg, "system", "pendulum", {}).name


def test_a_name_clash_names_both_sides_and_makes_the_name_unusable(plugin_path, caplog):
    fake_distribution(
        plugin_path, "clash-plug", {"pdtorch.systems": {"pendulum": "fakeplug:Imposter"}}
    )
    reg = systems_registry()
    with caplog.at_level("WARNING", logger="pdtorch.plugins"):
        assert reg["pendulum"] is systems.REGISTRY.builtins["pendulum"]  # never replaced
    line = reg.unusable("pendulum")
    assert "system plugin 'pendulum' (fakeplug:Imposter" in line and "clash-plug 1.0" in line
    assert "clashes with the system 'pendulum' of pdtorch (built in)" in line
    assert caplog.records[0].getMessage().startswith(line)
    # which of the two a config means is unknown: it fails, naming the clash
    with pytest.raises(ValueError, match="system 'pendulum' cannot be used: .*clashes"):
        build(reg, "system", "pendulum", {})
    assert reg.unusable("double_pendulum") is None  # the other built-ins run


def test_a_clash_between_two_plugins_names_both_packages_and_leaves_both_out(plugin_path):
    fake_distribution(
        plugin_path / "a", "first-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow"}}
    )
    fake_distribution(
        plugin_path / "b", "second-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow2"}}
    )
    sys.path[:0] = [str(plugin_path / "a"), str(plugin_path / "b")]
    try:
        reg = systems_registry()
        assert "slow_pendulum" not in reg
    finally:
        del sys.path[:2]
    line = reg.unusable("slow_pendulum")
    assert "first-plug 1.0" in line and "second-plug 1.0" in line and "clashes" in line


def test_the_same_distribution_twice_on_the_path_loads_once(plugin_path):
    fake_distribution(
        plugin_path, "twice-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow"}}
    )
    fake_distribution(
        plugin_path / "copy", "twice-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow"}}
    )
    sys.path.insert(0, str(plugin_path / "copy"))
    try:
        assert [ep.name for ep in entry_points("pdtorch.systems")].count("slow_pendulum") == 1
        assert "slow_pendulum" in systems_registry()
    finally:
        sys.path.remove(str(plugin_path / "copy"))


@pytest.fixture
def restored_registries(monkeypatch):
    """The global registries as they were, after the test (config plugins register globally)."""
    for reg in (systems.REGISTRY, derivation.REGISTRY, representations.REGISTRY):
        monkeypatch.setattr(reg, "_data", dict(reg.data))
        monkeypatch.setattr(reg, "origins", dict(reg.origins))


def quick_pendulum_config(**extra) -> dict:
    config = yaml.safe_load(QUICK.read_text())
    config["systems"] = {"pendulum": config["systems"]["pendulum"]}
    config["systems"]["pendulum"]["representations"] = {"multilinear": {}}
    config["methods"] = {k: config["methods"][k] for k in ("discrete", "fine_grid", "chebyshev")}
    del config["gym_eval"]
    config.update(extra)
    return config


def test_a_config_names_its_own_classes(plugin_path, restored_registries):
    config = quick_pendulum_config(plugins=["fakeplug:Slow", "fakeplug:Greedy"])
    config["systems"]["slow"] = {**config["systems"]["pendulum"], "model": "slow_pendulum"}
    config["methods"]["greedy"] = {}
    checked = cfg.validate(config)
    assert cfg.build_system(checked, "slow").max_voltage == 1.0
    assert cfg.build_method(checked, "greedy").name == "greedy"
    assert systems.REGISTRY.origins["slow_pendulum"] == "the config's plugins (fakeplug:Slow)"
    cfg.validate(checked)  # validating twice registers the same class again: no clash


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("fakeplug:Imposter", "clashes with the system 'pendulum' of pdtorch (built in)"),
        ("fakeplug:Nope", "module fakeplug has no 'Nope'"),
        ("nosuch.module:Thing", "nosuch.module:Thing failed to import: ModuleNotFoundError"),
        ("fakeplug:MODULE_CONSTANT", "not a pdtorch System, derivation Method or Representation"),
    ],
)
def test_a_bad_config_plugin_is_one_line(plugin_path, restored_registries, spec, expected):
    with pytest.raises(PluginError) as err:
        register_config([spec], [systems.REGISTRY, derivation.REGISTRY, representations.REGISTRY])
    assert expected in err.value.one_line() and "\n" not in err.value.one_line()


def test_a_malformed_plugin_spec_is_a_schema_error():
    with pytest.raises(
        cfg.ConfigError, match=r"config key plugins\[0\]: 'not a spec' does not match"
    ):
        cfg.validate(quick_pendulum_config(plugins=["not a spec"]))


def test_a_config_plugin_in_the_working_directory_reaches_every_command(tmp_path):
    """`pdtorch sample` in a fresh process finds a module beside the config (the job's cwd)."""
    (tmp_path / "fakeplug.py").write_text(textwrap.dedent(MODULE))
    config = quick_pendulum_config(plugins=["fakeplug:Slow"])
    config["systems"] = {"slow": {**config["systems"]["pendulum"], "model": "slow_pendulum"}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    proc = subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", "check", "--config", "c.yaml"],
        cwd=tmp_path,
        env=snakemake_env(),
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "a valid config" in proc.stderr


def _pdtorch(args: list[str], pythonpath: Path, cwd: Path | None = None):
    env = snakemake_env()
    env["PYTHONPATH"] = str(pythonpath)
    return subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        cwd=cwd,
    )


BROKEN_METHOD = "derivation method plugin 'oops' (nosuchmodule:Thing, entry point pdtorch.methods"


def test_a_broken_installed_plugin_warns_in_one_line_and_other_configs_run(tmp_path):
    """Before, a broken entry point stopped every config, quick.yaml too, with exit 2."""
    fake_distribution(tmp_path, "broken-plug", {"pdtorch.methods": {"oops": "nosuchmodule:Thing"}})
    proc = _pdtorch(["check", "--config", str(QUICK)], tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    (warning,) = [line for line in proc.stderr.splitlines() if "WARNING" in line]
    assert f"plugin error: {BROKEN_METHOD} of broken-plug 1.0) failed to load" in warning
    assert "ModuleNotFoundError" in warning and "left out" in warning
    assert "a valid config" in proc.stderr


def test_pdtorch_plugins_lists_a_broken_plugin_with_its_reason(tmp_path):
    fake_distribution(tmp_path, "broken-plug", {"pdtorch.methods": {"oops": "nosuchmodule:Thing"}})
    proc = _pdtorch(["plugins"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "system\tpendulum\tpdtorch (built in)" in lines
    (broken,) = [line for line in lines if "\toops\t" in line]
    kind, name, origin = broken.split("\t")
    assert (kind, name) == ("derivation method", "oops")
    assert origin.startswith(f"broken: plugin error: {BROKEN_METHOD} of broken-plug 1.0)")
    assert "ModuleNotFoundError" in origin


def test_a_config_naming_a_broken_plugin_fails_in_one_line_naming_it(tmp_path):
    fake_distribution(tmp_path, "broken-plug", {"pdtorch.methods": {"oops": "nosuchmodule:Thing"}})
    config = quick_pendulum_config()
    config["methods"]["oops"] = {}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    proc = _pdtorch(["check", "--config", "c.yaml"], tmp_path, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    (error,) = [line for line in proc.stderr.splitlines() if " ERROR " in line]
    assert "invalid config: methods.oops: derivation method 'oops' cannot be used:" in error
    assert f"{BROKEN_METHOD} of broken-plug 1.0) failed to load" in error


@pytest.mark.slow  # two Snakemake start-ups
def test_the_snakefile_runs_other_configs_and_names_the_broken_plugin_of_one(tmp_path):
    """The Snakefile's own validation: quick.yaml plans its jobs (one warning line); a config
    naming the broken method stops in one line, before any job."""
    from conftest import snakemake_command

    plug = tmp_path / "plug"
    fake_distribution(plug, "broken-plug", {"pdtorch.methods": {"oops": "nosuchmodule:Thing"}})
    env = snakemake_env()
    env["PYTHONPATH"] = str(plug)
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.run(
        snakemake_command(work, "-n", "--cores", "1"), env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"plugin error: {BROKEN_METHOD} of broken-plug 1.0) failed" in proc.stderr
    config = yaml.safe_load(QUICK.read_text())
    config["methods"]["oops"] = {}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    proc = subprocess.run(
        snakemake_command(work, "-n", "--cores", "1", configfile=tmp_path / "c.yaml"),
        env=env,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr[-3000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("invalid config: methods.oops: derivation method 'oops' cannot be used")
    assert "broken-plug 1.0" in last and "Traceback" not in proc.stderr
