"""The one V-function artifact path: every representation saves and loads through
:func:`pdtorch.vfunction.save_vfunction` / :func:`~pdtorch.vfunction.load_vfunction`.

Per representation: the round trip (same payload keys for all, same values at any state),
and every fault of the documented check order (missing, corrupt, kind or version, system,
stale config hash, invalid contents) as one line naming the path and the rule that remakes
it; where several faults meet, the first in that order is the one reported.
"""

from __future__ import annotations

import math

import pytest
import torch
from conftest import QUICK

from pdtorch import config as cfg
from pdtorch import representations, systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.io import ArtifactError, CorruptArtifactError, save_artifact
from pdtorch.represent import load_value_function
from pdtorch.vfunction import KIND, VFUNCTION_VERSION, VFunction

F64 = torch.float64
PENDULUM = systems.make("pendulum", max_voltage=2.0)
CORES = [make_cores(-math.pi, math.pi, 6, periodic=True), make_cores(-20.0, 20.0, 5, center=0.0)]
VALUES = torch.randn(30, generator=torch.Generator().manual_seed(1), dtype=F64)
ACTIONS = torch.tensor([[-2.0], [0.0], [2.0]], dtype=F64)
# the rule that remakes each representation's artifact
STAGES = {"multilinear": "viterate", "pchip": "represent", "bspline": "represent"}


def make(name: str, config_hash: str = "cafe", system=PENDULUM, code=None):
    """A small V-function of representation ``name`` (its values given, nothing iterated)."""
    if name == "multilinear":
        part = FuzzyPartition(CORES, system.periodic)
        return VFunction(
            system,
            part,
            VALUES,
            ACTIONS,
            0.98,
            1e-5,
            17,
            [1.0, 1e-6],
            True,
            0.25,
            config_hash,
            code=dict(code or {}),
        )
    cls = representations.make(name).value_type
    return cls(
        system=system,
        cores=CORES,
        periodic=system.periodic,
        values=VALUES,
        actions=ACTIONS,
        gamma=0.98,
        params=representations.make(name).params(),
        info={"base_iterations": 17},
        config_hash=config_hash,
        code=dict(code or {}),
    )


def load(name: str, path, **checks):
    return representations.make(name).load(path, **checks)


def one_line(exc: pytest.ExceptionInfo, path, name: str) -> str:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    assert str(path) in msg, msg
    assert f"rule {STAGES[name]} (`pdtorch {STAGES[name]}`)" in msg, msg
    return msg


@pytest.fixture(params=sorted(STAGES))
def name(request) -> str:
    return request.param


def test_round_trip_with_one_payload(name, tmp_path):
    vf = make(name)
    path = tmp_path / "v.pt"
    vf.save(path)
    back = load(name, path, config_hash="cafe", system="pendulum")
    assert type(back) is type(vf) and back.system == vf.system and back.system.max_voltage == 2.0
    assert back.grid.periodic == vf.grid.periodic
    for a, b in zip(back.grid.cores, vf.grid.cores, strict=True):
        assert torch.equal(a, b)
    assert torch.equal(back.values, vf.values) and torch.equal(back.actions, vf.actions)
    assert back.gamma == vf.gamma and back.config_hash == "cafe"
    assert back.artifact_params() == vf.artifact_params()
    assert back.artifact_info() == vf.artifact_info()
    x = torch.tensor([[0.3, 1.0], [-3.0, -25.0], [3.1, 19.0]], dtype=F64)
    assert torch.equal(back(x), vf(x))
    assert torch.equal(back.core_states(), vf.grid.core_states())
    data = torch.load(path, weights_only=True)
    assert data["format"] == f"pdtorch.{KIND}/{VFUNCTION_VERSION}"
    assert data["representation"] == name
    # the same keys for every representation
    assert sorted(data) == sorted(
        [
            "format",
            "representation",
            "system",
            "system_params",
            "cores",
            "periodic",
            "values",
            "actions",
            "gamma",
            "params",
            "info",
            "config_hash",
            "code",
        ]
    )


def test_the_multilinear_provenance_round_trips(tmp_path):
    vf = make("multilinear")
    vf.save(tmp_path / "v.pt")
    back = VFunction.load(tmp_path / "v.pt")
    for field in ("epsilon", "iterations", "residuals", "converged"):
        assert getattr(back, field) == getattr(vf, field), field


def test_missing(name, tmp_path):
    path = tmp_path / "nothing.pt"
    with pytest.raises(ArtifactError) as exc:
        load(name, path)
    assert "does not exist" in one_line(exc, path, name)


def test_corrupt_is_moved_aside(name, tmp_path):
    path = tmp_path / "v.pt"
    make(name).save(path)
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(CorruptArtifactError) as exc:
        load(name, path, config_hash="cafe", system="pendulum")
    assert "is corrupt" in one_line(exc, path, name)
    assert not path.exists() and (tmp_path / "v.pt.corrupt").exists()


def test_older_version(name, tmp_path):
    path = tmp_path / "v.pt"
    make(name).save(path)
    data = torch.load(path, weights_only=True)
    data["format"] = f"pdtorch.{KIND}/1"  # and otherwise wrong too: the version is named first
    data["system"], data["config_hash"] = "double_pendulum", "old"
    torch.save(data, path)
    with pytest.raises(ArtifactError) as exc:
        load(name, path, config_hash="cafe", system="pendulum")
    msg = one_line(exc, path, name)
    assert f"'pdtorch.vfunction/1', expected 'pdtorch.vfunction/{VFUNCTION_VERSION}'" in msg
    assert "another pdtorch version" in msg


def test_wrong_kind(name, tmp_path):
    path = tmp_path / "t.pt"
    save_artifact(path, "transitions", {"system": "pendulum", "config_hash": "cafe"})
    with pytest.raises(ArtifactError) as exc:
        load(name, path)
    assert "it is not a vfunction artifact" in one_line(exc, path, name)


def test_wrong_representation(name, tmp_path):
    other = next(o for o in sorted(STAGES) if o != name)
    path = tmp_path / "v.pt"
    make(other, config_hash="old").save(path)  # also stale: the kind is named first
    with pytest.raises(ArtifactError) as exc:
        load(name, path, config_hash="cafe", system="pendulum")
    assert f"representation '{other}', not '{name}'" in one_line(exc, path, name)


def test_wrong_system_before_stale(name, tmp_path):
    path = tmp_path / "v.pt"
    make(name, config_hash="old").save(path)
    with pytest.raises(ArtifactError) as exc:
        load(name, path, config_hash="cafe", system="double_pendulum")
    msg = one_line(exc, path, name)
    assert "system 'pendulum', not 'double_pendulum'" in msg and "it is stale" not in msg


def test_stale(name, tmp_path):
    path = tmp_path / "v.pt"
    make(name, config_hash="old").save(path)
    with pytest.raises(ArtifactError) as exc:
        load(name, path, config_hash="cafe", system="pendulum")
    msg = one_line(exc, path, name)
    assert "config hash 'old'" in msg and "'cafe'" in msg and "stale" in msg


def test_invalid_contents(name, tmp_path):
    path = tmp_path / "v.pt"
    make(name).save(path)
    data = torch.load(path, weights_only=True)
    data["values"] = data["values"][:-1]
    torch.save(data, path)
    with pytest.raises(ArtifactError) as exc:
        load(name, path, config_hash="cafe", system="pendulum")
    msg = one_line(exc, path, name)
    assert f"not a valid {name} V-function" in msg and "values must have shape (30,)" in msg


def test_checked_loader_reads_the_system_from_the_file(tmp_path):
    """gym-eval's case: files without their systems, each read once and checked."""
    config = cfg.load(QUICK)
    path = tmp_path / "v.pt"
    vf = make(
        "multilinear",
        config_hash=cfg.viteration_hash(config, "pendulum"),
        code=cfg.viteration_code(config, "pendulum"),
    )
    vf.save(path)
    assert load_value_function(config, None, "multilinear", path).system == PENDULUM
    make("multilinear", config_hash="old").save(path)
    with pytest.raises(ArtifactError, match="stale; remake it with rule viterate"):
        load_value_function(config, None, "multilinear", path)
    with pytest.raises(ArtifactError, match="system 'pendulum', not 'double_pendulum'"):
        load_value_function(config, "double_pendulum", "multilinear", path)
