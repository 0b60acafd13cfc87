"""Artifact I/O: atomic writes, format/version/config checks, V-function round trip."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from pdtorch import systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.io import (
    FORMAT_VERSION,
    ArtifactError,
    atomic_write,
    atomic_write_text,
    load_artifact,
    save_artifact,
)
from pdtorch.vfunction import VFunction

F64 = torch.float64


def test_atomic_write_success_leaves_only_the_target(tmp_path):
    target = tmp_path / "sub" / "out.txt"
    atomic_write_text(target, "hello")
    assert target.read_text() == "hello"
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.txt"]


@pytest.mark.parametrize("existing", [None, "old contents"])
def test_atomic_write_failure_keeps_old_target_and_no_temp_files(tmp_path, existing):
    target = tmp_path / "out.bin"
    if existing is not None:
        target.write_text(existing)

    def writer(tmp):
        Path(tmp).write_text("partial")  # half-written, then the writer dies
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, writer)
    if existing is None:
        assert not target.exists()
    else:
        assert target.read_text() == existing
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "out.bin"]
    assert leftovers == []


def test_artifact_round_trip_and_format_tag(tmp_path):
    path = tmp_path / "a.pt"
    save_artifact(path, "thing", {"x": torch.arange(3), "config_hash": "h1"})
    data = load_artifact(path, "thing", config_hash="h1")
    assert data["format"] == f"pdtorch.thing/{FORMAT_VERSION}"
    assert torch.equal(data["x"], torch.arange(3))


def test_load_refuses_wrong_kind(tmp_path):
    save_artifact(tmp_path / "a.pt", "vfunction", {"config_hash": ""})
    with pytest.raises(
        ArtifactError, match=r"format 'pdtorch.vfunction/1', expected 'pdtorch.transitions/1'"
    ):
        load_artifact(tmp_path / "a.pt", "transitions")


def test_load_refuses_wrong_version(tmp_path):
    torch.save({"format": f"pdtorch.transitions/{FORMAT_VERSION + 1}"}, tmp_path / "a.pt")
    with pytest.raises(ArtifactError, match=f"transitions/{FORMAT_VERSION + 1}"):
        load_artifact(tmp_path / "a.pt", "transitions")


@pytest.mark.parametrize("payload", [torch.zeros(3), {"no": "format"}, [1, 2]])
def test_load_refuses_untagged_payloads(tmp_path, payload):
    torch.save(payload, tmp_path / "a.pt")
    with pytest.raises(ArtifactError, match="expected 'pdtorch.transitions/1'"):
        load_artifact(tmp_path / "a.pt", "transitions")


def test_load_refuses_garbage_and_missing_files(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(ArtifactError, match="junk.pt is corrupt: not a torch file"):
        load_artifact(tmp_path / "junk.pt", "transitions")
    with pytest.raises(ArtifactError, match="does not exist"):
        load_artifact(tmp_path / "missing.pt", "transitions")


def test_load_refuses_mismatched_config_hash(tmp_path):
    save_artifact(tmp_path / "a.pt", "transitions", {"config_hash": "aaaa"})
    with pytest.raises(ArtifactError, match="config hash 'aaaa'.*'bbbb'.*stale; remake it"):
        load_artifact(tmp_path / "a.pt", "transitions", config_hash="bbbb")
    load_artifact(tmp_path / "a.pt", "transitions")  # no hash asked: accepted


def make_vfunction() -> VFunction:
    system = systems.make("pendulum", b=1e-5, max_voltage=2.0)
    part = FuzzyPartition(
        [make_cores(-math.pi, math.pi, 6, periodic=True), make_cores(-20.0, 20.0, 5, center=0.0)],
        system.periodic,
    )
    values = torch.randn(part.num_cores, generator=torch.Generator().manual_seed(0), dtype=F64)
    return VFunction(
        system=system,
        partition=part,
        values=values,
        actions=torch.tensor([[-2.0], [0.0], [2.0]], dtype=F64),
        gamma=0.98,
        epsilon=1e-5,
        iterations=17,
        residuals=[1.0, 0.5, 1e-6],
        converged=True,
        wall_time=0.25,
        config_hash="cafe",
    )


def test_vfunction_round_trip(tmp_path):
    vf = make_vfunction()
    vf.save(tmp_path / "v.pt")
    back = VFunction.load(tmp_path / "v.pt", config_hash="cafe", system="pendulum")
    assert back.system == vf.system and back.system.max_voltage == 2.0
    assert back.partition.periodic == vf.partition.periodic
    for a, b in zip(back.partition.cores, vf.partition.cores, strict=True):
        assert torch.equal(a, b)
    assert torch.equal(back.values, vf.values) and torch.equal(back.actions, vf.actions)
    for name in (
        "gamma",
        "epsilon",
        "iterations",
        "residuals",
        "converged",
        "config_hash",
    ):
        assert getattr(back, name) == getattr(vf, name), name
    # the timing is the summary's, not the artifact's: its bytes depend on its content only
    assert vf.wall_time == 0.25 and math.isnan(back.wall_time)
    x = torch.tensor([[0.3, 1.0], [-3.0, -25.0]], dtype=F64)
    assert torch.equal(back(x), vf(x))


def test_vfunction_load_checks(tmp_path):
    vf = make_vfunction()
    vf.save(tmp_path / "v.pt")
    with pytest.raises(ArtifactError, match="not 'double_pendulum'"):
        VFunction.load(tmp_path / "v.pt", system="double_pendulum")
    with pytest.raises(ArtifactError, match="config hash"):
        VFunction.load(tmp_path / "v.pt", config_hash="beef")
    data = torch.load(tmp_path / "v.pt", weights_only=True)
    data["values"] = data["values"][:-1]
    torch.save(data, tmp_path / "bad.pt")
    with pytest.raises(ArtifactError, match=r"bad.pt: .*values must have shape \(30,\)"):
        VFunction.load(tmp_path / "bad.pt")
