"""Multilinear V-functions on the full-config grids, cached for the smooth-V-function study.

``python benchmarks/smooth_base.py SYSTEM [KEY=VALUE ...] --out PATH`` samples and
V-iterates ``SYSTEM`` with the grid, actions and tolerance of ``workflow/config/default.yaml``
(system constants overridden by ``KEY=VALUE``) and writes the V-function artifact.
"""

from __future__ import annotations

import argparse
import copy
import time
from pathlib import Path

import torch
import yaml

from pdtorch import config as cfg
from pdtorch.sampling import sample_transitions
from pdtorch.vfunction import VFunction
from pdtorch.viteration import fuzzy_v_iteration

DEFAULT = Path(__file__).resolve().parents[1] / "workflow/config/default.yaml"


def full_config(system: str, overrides: dict) -> dict:
    config = copy.deepcopy(cfg.load(DEFAULT))
    config["systems"][system]["params"] = {
        **config["systems"][system].get("params", {}),
        **overrides,
    }
    return config


def base_vfunction(system_name: str, overrides: dict, progress: bool = False) -> VFunction:
    config = full_config(system_name, overrides)
    system = cfg.build_system(config, system_name)
    partition = cfg.build_partition(config, system_name, system)
    actions = cfg.build_actions(config, system_name, system)
    vconf = cfg.system_config(config, system_name)["viteration"]
    start = time.perf_counter()
    transitions = sample_transitions(system, partition, actions, progress=progress)
    sampling = time.perf_counter() - start
    result = fuzzy_v_iteration(
        transitions,
        system.gamma,
        float(vconf["epsilon"]),
        max_iterations=int(vconf["max_iterations"]),
        progress=progress,
    )
    print(
        f"{system_name} {overrides}: {partition.num_cores} cores, sampling {sampling:.1f} s, "
        f"{result.iterations} sweeps in {result.wall_time:.1f} s, converged={result.converged}"
    )
    return VFunction(
        system=system,
        partition=partition,
        values=result.values,
        actions=actions,
        gamma=system.gamma,
        epsilon=float(vconf["epsilon"]),
        iterations=result.iterations,
        residuals=result.residuals,
        converged=result.converged,
        wall_time=result.wall_time,
        config_hash=cfg.viteration_hash(config, system_name),
        code=cfg.viteration_code(config, system_name),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("system")
    parser.add_argument("overrides", nargs="*", help="KEY=VALUE system constants")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    overrides = {k: yaml.safe_load(v) for k, v in (o.split("=", 1) for o in args.overrides)}
    base_vfunction(args.system, overrides).save(args.out)


if __name__ == "__main__":
    main()
