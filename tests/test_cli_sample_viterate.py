"""`pdtorch sample` and `pdtorch viterate` on the quick config."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import torch
import yaml

from pdtorch import config as cfg
from pdtorch.cli import main
from pdtorch.sampling import Transitions
from pdtorch.vfunction import VFunction

QUICK = Path(__file__).resolve().parents[1] / "workflow" / "config" / "quick.yaml"


def test_sample_and_viterate_produce_loadable_artifacts(tmp_path):
    conf = cfg.load(QUICK)
    tr_path, vf_path, summary = tmp_path / "t.pt", tmp_path / "v.pt", tmp_path / "vi.json"
    args = ["--config", str(QUICK), "--system", "pendulum", "--threads", "1"]
    assert main(["sample", *args, "--out", str(tr_path)]) == 0
    tr = Transitions.load(tr_path, config_hash=cfg.sampling_hash(conf, "pendulum"))
    partition = cfg.build_partition(conf, "pendulum")
    assert tr.num_states == partition.num_cores
    assert torch.equal(tr.actions, cfg.build_actions(conf, "pendulum"))
    viterate = ["viterate", *args, "--transitions", str(tr_path), "--out", str(vf_path)]
    assert main([*viterate, "--summary", str(summary)]) == 0
    vf = VFunction.load(
        vf_path, config_hash=cfg.viteration_hash(conf, "pendulum"), system="pendulum"
    )
    assert vf.values.shape == (partition.num_cores,) and vf.converged
    assert vf.epsilon == float(conf["systems"]["pendulum"]["viteration"]["epsilon"])
    assert vf.residuals[-1] <= vf.epsilon and len(vf.residuals) == vf.iterations
    info = json.loads(summary.read_text())
    assert info["iterations"] == vf.iterations and info["num_cores"] == partition.num_cores
    # the upright state is worth more than the hanging one
    assert float(vf.values.max()) <= 0.0
    assert (
        vf.partition.interpolate(vf.values, vf.system.canonical_start()[None])[0] < vf.values.max()
    )
    upright, hanging = vf.partition.interpolate(
        vf.values, torch.tensor([[0.0, 0.0], [math.pi, 0.0]], dtype=vf.values.dtype)
    )
    assert upright > hanging  # V(0, 0) > V(pi, 0)


def test_viterate_refuses_transitions_of_another_config(tmp_path, caplog):
    tr_path = tmp_path / "t.pt"
    args = ["--config", str(QUICK), "--system", "pendulum", "--threads", "1"]
    assert main(["sample", *args, "--out", str(tr_path)]) == 0
    conf = yaml.safe_load(QUICK.read_text())
    conf["systems"]["pendulum"]["grid"][1]["count"] = 21  # another grid, another hash
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(conf))
    out = tmp_path / "v.pt"
    with caplog.at_level(logging.ERROR, logger="pdtorch"):
        code = main(
            [
                "viterate",
                "--config",
                str(other),
                "--system",
                "pendulum",
                "--transitions",
                str(tr_path),
                "--out",
                str(out),
            ]
        )
    assert code == 2
    assert "config hash" in caplog.text and "remake it with rule sample" in caplog.text
    assert not out.exists()


def test_unknown_system_exit_code(tmp_path, caplog):
    with caplog.at_level(logging.ERROR, logger="pdtorch"):
        code = main(
            ["sample", "--config", str(QUICK), "--system", "nope", "--out", str(tmp_path / "t.pt")]
        )
    assert code == 2 and "systems.nope" in caplog.text
