"""The public API of ``import pdtorch`` and what a fresh process imports at start-up."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pytest
import torch

import pdtorch
from pdtorch import api, derivation, systems
from pdtorch.errors import UserError

HEAVY = ("matplotlib", "seaborn", "scipy", "scipy.stats", "pandas", "jinja2", "snakemake")
HEAVY += ("jsonschema", "gymnasium")


def imported_by(code: str) -> set[str]:
    """The modules a fresh interpreter has imported after running ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(json.loads(proc.stdout.splitlines()[-1]))


def test_import_pdtorch_imports_no_torch():
    modules = imported_by("import pdtorch")
    assert "torch" not in modules and "pdtorch.api" not in modules


def test_the_evaluate_command_starts_without_the_heavy_libraries():
    """An evaluate job imports torch and its own stage, not the plotting, statistics, table,
    template or workflow libraries (the evaluate path at start-up: its parser, its module)."""
    modules = imported_by(
        "import contextlib, io, sys\n"
        "from pdtorch import cli\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    cli.main(['evaluate', '--help'])\n"
    )
    assert "pdtorch.evaluation" in modules and "torch" in modules  # the probe did run it
    assert not modules & set(HEAVY), sorted(modules & set(HEAVY))


def test_the_public_names_are_few_and_resolve():
    assert len(pdtorch.PUBLIC) <= 12
    assert set(pdtorch.PUBLIC) == set(api.__all__)
    for name in pdtorch.PUBLIC:
        assert getattr(pdtorch, name) is getattr(api, name)
    importlib.import_module("pdtorch.solver")  # the stage's module does not shadow the function
    assert pdtorch.solve is api.solve and callable(pdtorch.solve)
    assert set(pdtorch.PUBLIC) <= set(dir(pdtorch))
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        pdtorch.nope  # noqa: B018


def test_make_grid_matches_the_config_grid():
    """make_grid(system, counts, exponents) is the config's {count, exponent} grid."""
    from pdtorch import config as cfg

    system = pdtorch.make_system("pendulum")
    grid = pdtorch.make_grid(system, [10, 11], [1.0, 1.5])
    entry = {"grid": [{"count": 10}, {"count": 11, "exponent": 1.5}]}
    reference = cfg.build_partition({"systems": {"pendulum": entry}}, "pendulum", system)
    assert grid.num_cores == 110
    for ours, theirs in zip(grid.cores, reference.cores, strict=True):
        assert torch.equal(ours, theirs)
    # the goal (0, 0) is a core of both axes; speeds are denser near it
    assert any(abs(float(c)) < 1e-12 for c in grid.cores[0])
    speeds = grid.cores[1]
    assert speeds[6] - speeds[5] < speeds[-1] - speeds[-2]


def test_make_grid_bad_counts_are_one_line():
    system = pdtorch.make_system("pendulum")
    with pytest.raises(UserError, match=r"counts \[10\] has 1 entries, expected one per state"):
        pdtorch.make_grid(system, [10])
    with pytest.raises(UserError, match=r"exponents \[1.0\] has 1 entries, expected 2"):
        pdtorch.make_grid(system, [10, 11], [1.0])
    with pytest.raises(UserError, match=r"make_grid\[0\] \(theta\)"):
        pdtorch.make_grid(system, [1, 11])


def test_the_names_are_the_modules_functions():
    assert pdtorch.make_system("pendulum", gamma=0.9) == systems.make("pendulum", gamma=0.9)
    assert pdtorch.make_method("chebyshev", degree=6) == derivation.make("chebyshev", degree=6)


def test_solve_defaults_to_the_systems_action_set():
    from pdtorch.sampling import action_grid

    system = pdtorch.make_system("pendulum")
    grid = pdtorch.make_grid(system, [8, 9])
    vf = pdtorch.solve(system, grid, epsilon=1e-3)
    explicit = pdtorch.solve(system, grid, action_grid(system.discrete_actions()), epsilon=1e-3)
    assert torch.equal(vf.actions, explicit.actions) and torch.equal(vf.values, explicit.values)


def test_load_vfunction_reads_any_representation(tmp_path):
    system = pdtorch.make_system("pendulum")
    vf = pdtorch.solve(system, pdtorch.make_grid(system, [8, 9]), epsilon=1e-3)
    vf.save(tmp_path / "vfunction.pt")
    loaded = pdtorch.load_vfunction(tmp_path / "vfunction.pt")
    assert torch.equal(loaded.values, vf.values)
    from pdtorch import representations

    pchip = representations.make("pchip").build(vf)
    pchip.save(tmp_path / "vfunction.pchip.pt")
    again = pdtorch.load_vfunction(tmp_path / "vfunction.pchip.pt")
    x = torch.tensor([[0.3, -1.0], [2.0, 4.0]], dtype=torch.float64)
    assert type(again) is type(pchip) and torch.equal(again(x), pchip(x))
    (tmp_path / "bad.pt").write_bytes(b"not a torch file")
    with pytest.raises(UserError, match="is corrupt"):
        pdtorch.load_vfunction(tmp_path / "bad.pt")


def test_read_run_missing_is_one_line(tmp_path):
    with pytest.raises(UserError, match="is not a directory"):
        pdtorch.read_run(tmp_path / "nope")
    with pytest.raises(UserError, match="episodes.csv does not exist; rule stats"):
        pdtorch.read_run(tmp_path)
