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
def test_a_broken_entry_point_is_one_line_naming_it_and_its_package(plugin_path, value, expected):
    name = "something" if "Misnamed" not in value else "bad_name"
    fake_distribution(plugin_path, "broken-plug", {"pdtorch.systems": {name: value}})
    with pytest.raises(PluginError) as err:
        dict(systems_registry())
    line = err.value.one_line()
    assert "\n" not in line and line.startswith("plugin error: system plugin")
    assert f"{name!r}" in line and "broken-plug 1.0" in line and value in line
    assert expected in line


def test_a_name_clash_names_both_sides(plugin_path):
    fake_distribution(
        plugin_path, "clash-plug", {"pdtorch.systems": {"pendulum": "fakeplug:Imposter"}}
    )
    with pytest.raises(PluginError) as err:
        dict(systems_registry())
    line = err.value.one_line()
    assert "system plugin 'pendulum' (fakeplug:Imposter" in line and "clash-plug 1.0" in line
    assert "clashes with the system 'pendulum' of pdtorch (built in)" in line


def test_a_clash_between_two_plugins_names_both_packages(plugin_path):
    fake_distribution(
        plugin_path / "a", "first-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow"}}
    )
    fake_distribution(
        plugin_path / "b", "second-plug", {"pdtorch.systems": {"slow_pendulum": "fakeplug:Slow2"}}
    )
    sys.path[:0] = [str(plugin_path / "a"), str(plugin_path / "b")]
    try:
        with pytest.raises(PluginError) as err:
            dict(systems_registry())
    finally:
        del sys.path[:2]
    line = err.value.one_line()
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


def test_a_broken_installed_plugin_is_one_line_from_the_command_line(tmp_path):
    fake_distribution(tmp_path, "broken-plug", {"pdtorch.methods": {"oops": "nosuchmodule:Thing"}})
    env = snakemake_env()
    env["PYTHONPATH"] = str(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "pdtorch.cli", "check", "--config", str(QUICK)],
        env=env,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert "plugin error: derivation method plugin 'oops'" in line and "broken-plug 1.0" in line
    assert "ModuleNotFoundError" in line
