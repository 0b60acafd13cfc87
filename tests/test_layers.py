"""The import-layer contract in pyproject.toml names every module of pdtorch (a new module
that is in no layer would escape `lint-imports`)."""

from __future__ import annotations

import pkgutil
import tomllib

from conftest import ROOT

import pdtorch


def test_every_pdtorch_module_is_in_a_layer():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    (contract,) = pyproject["tool"]["importlinter"]["contracts"]
    named = {m.strip() for layer in contract["layers"] for m in layer.split("|")}
    modules = {f"pdtorch.{m.name}" for m in pkgutil.iter_modules(pdtorch.__path__)}
    assert modules - named == set(), "add these to [tool.importlinter] layers"
    assert named - modules == set(), "layers name modules that do not exist"


def test_design_doc_lists_the_same_layers():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    (contract,) = pyproject["tool"]["importlinter"]["contracts"]
    design = (ROOT / "docs" / "design.md").read_text()
    for layer in contract["layers"]:
        short = " | ".join(m.strip().removeprefix("pdtorch.") for m in layer.split("|"))
        assert f"\n{short} " in design or f"\n{short}\n" in design, short
