"""Config entries that run a variant of a registered system or method under their own name."""

from __future__ import annotations

import copy
from pathlib import Path

import pandas as pd
import pytest
import yaml

from pdtorch import config as cfg
from pdtorch.cli import main
from pdtorch.errors import ConfigError
from pdtorch.vfunction import VFunction

QUICK = Path(__file__).resolve().parents[1] / "workflow" / "config" / "quick.yaml"


def _quick() -> dict:
    return yaml.safe_load(QUICK.read_text())


def _with_variant(**entry) -> dict:
    raw = _quick()
    variant = copy.deepcopy(raw["systems"]["pendulum"])
    variant.update(entry)
    raw["systems"]["pendulum_heavy"] = variant
    return raw


def test_model_key_builds_the_registered_system_with_the_entry_params():
    config = cfg.validate(_with_variant(model="pendulum", params={"m": 0.1}))
    base, heavy = cfg.build_system(config, "pendulum"), cfg.build_system(config, "pendulum_heavy")
    assert type(heavy) is type(base) and heavy.name == "pendulum"
    assert heavy.m == 0.1 and base.m != 0.1
    assert cfg.model_name(config, "pendulum_heavy") == "pendulum"
    assert cfg.model_name(config, "pendulum") == "pendulum"


def test_model_key_gives_its_own_hash_and_keeps_the_paper_entries_hash():
    raw = _quick()
    before = cfg.sampling_hash(cfg.validate(raw), "pendulum")
    raw["systems"]["pendulum"]["model"] = "pendulum"  # explicit default: the same artifact
    assert cfg.sampling_hash(cfg.validate(raw), "pendulum") == before
    # the same model and constants under another name: another artifact, never confused
    config = cfg.validate(_with_variant(model="pendulum"))
    assert cfg.sampling_hash(config, "pendulum_heavy") != before
    assert cfg.viteration_hash(config, "pendulum_heavy") != cfg.viteration_hash(config, "pendulum")


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"model": "nosuch"}, "systems.pendulum_heavy.model: unknown system 'nosuch'"),
        ({}, "systems.pendulum_heavy: unknown system 'pendulum_heavy' (or give its model"),
        ({"model": "Pendulum"}, "systems.pendulum_heavy.model"),
    ],
)
def test_bad_model_is_named(entry, message):
    with pytest.raises(ConfigError) as err:
        cfg.validate(_with_variant(**entry))
    assert message in str(err.value)


def test_method_key_runs_a_registered_method_under_another_name():
    raw = _quick()
    raw["methods"]["chebyshev_refined"] = {"method": "chebyshev", "refine_steps": 3}
    config = cfg.validate(raw)
    plain, refined = (
        cfg.build_method(config, "chebyshev"),
        cfg.build_method(config, "chebyshev_refined"),
    )
    assert type(refined) is type(plain)
    assert refined.name == "chebyshev_refined" and plain.name == "chebyshev"
    assert refined.refine_steps == 3 and plain.refine_steps != 3
    assert "method" not in refined.params()


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"method": "nosuch"}, "methods.alias.method: unknown derivation method 'nosuch'"),
        ({"method": "chebyshev", "refine_steps": "ten"}, "methods.alias.refine_steps: expected"),
        ({"method": "chebyshev", "points": 3}, "methods.alias: unknown parameter(s) 'points'"),
        ({}, "methods.alias: unknown derivation method 'alias'"),
    ],
)
def test_bad_method_alias_is_named(params, message):
    raw = _quick()
    raw["methods"]["alias"] = params
    with pytest.raises(ConfigError) as err:
        cfg.validate(raw)
    assert message in str(err.value)


def test_variant_entry_runs_through_sample_viterate_evaluate(tmp_path):
    raw = _with_variant(model="pendulum", params={"m": 0.1})
    raw["systems"] = {"pendulum_heavy": raw["systems"]["pendulum_heavy"]}
    raw["systems"]["pendulum_heavy"]["grid"] = [{"count": 12}, {"count": 13}]
    raw["systems"]["pendulum_heavy"]["evaluation"] = {
        "horizon": 5,
        "initial_states": 3,
        "trajectories": 1,
    }
    raw["systems"]["pendulum_heavy"]["representations"] = {"multilinear": {}}
    raw.pop("gym_eval", None)
    raw["methods"] = {"discrete": {}, "fine_alias": {"method": "fine_grid", "points": 5}}
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(raw))
    args = ["--config", str(path), "--system", "pendulum_heavy", "--threads", "1"]
    tr, vf = tmp_path / "t.pt", tmp_path / "v.pt"
    assert main(["sample", *args, "--out", str(tr)]) == 0
    assert main(["viterate", *args, "--transitions", str(tr), "--out", str(vf)]) == 0
    config = cfg.load(path)
    loaded = VFunction.load(
        vf, config_hash=cfg.viteration_hash(config, "pendulum_heavy"), system="pendulum"
    )
    assert loaded.system.m == 0.1
    table, npz = tmp_path / "e.csv", tmp_path / "e.npz"
    evaluate = ["evaluate", *args, "--method", "fine_alias", "--vfunction", str(vf)]
    assert main([*evaluate, "--out-table", str(table), "--out-trajectories", str(npz)]) == 0
    episodes = pd.read_csv(table)
    assert set(episodes["system"]) == {"pendulum_heavy"}
    assert set(episodes["method"]) == {"fine_alias"}
    assert (episodes["evals_per_decision"] == 5).all()  # the alias's own points
