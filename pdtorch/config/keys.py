"""What each stage depends on: the parts of a config that make an artifact, and their hashes.

Every artifact carries the hash of its key (:func:`sampling_hash`, :func:`viteration_hash`,
:func:`improvement_hash`, :func:`representation_hash`; :func:`critic_hash` is the key of the
V-function that feeds a system's representations: the improved critic's or V-iteration's),
and each rule passes its key as Snakemake ``params``, so a change re-runs exactly the stages
downstream of it.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from ..errors import ConfigError
from ..representations import DEFAULT
from .builders import (
    improvement_block,
    improvement_method,
    model_name,
    reference_block,
    system_config,
)


def stable_hash(obj: Any) -> str:
    """A short content hash of a JSON-able object (key order does not matter)."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def sampling_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the transition artifact of ``name`` depends on."""
    sc = system_config(config, name)
    model = model_name(config, name)
    return {
        "system": name,
        **({"model": model} if model != name else {}),  # the paper's entries keep their hash
        "params": sc.get("params", {}),
        "grid": sc.get("grid"),
        "actions": sc.get("actions"),
    }


def viteration_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the V-function artifact of ``name`` depends on."""
    return {
        **sampling_key(config, name),
        "viteration": system_config(config, name).get("viteration", {}),
    }


def sampling_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(sampling_key(config, name))


def viteration_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(viteration_key(config, name))


def improvement_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the improved critic of ``name`` depends on: the V-function's key, the resolved
    method and the block (rounds, tolerance, epsilon, chunk size)."""
    block = dict(improvement_block(config, name) or {})
    label, method = improvement_method(config, name)
    block.pop("params", None)
    return {
        **viteration_key(config, name),
        "improvement": {**block, "method": label, "method_params": method.params()},
    }


def improvement_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(improvement_key(config, name))


def critic_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """The key of the V-function that feeds ``name``'s representations, evaluations and
    gains: the improved critic's when the system has an improvement block, else V-iteration's."""
    if improvement_block(config, name) is not None:
        return improvement_key(config, name)
    return viteration_key(config, name)


def critic_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(critic_key(config, name))


def reference_key(config: dict[str, Any], name: str) -> dict[str, Any]:
    """What the reference of ``name`` depends on: the system and grid it refines (not the
    run's action set or V-iteration), its block, the evaluation block and the seed."""
    sk = sampling_key(config, name)
    sc = system_config(config, name)
    return {
        **{k: v for k, v in sk.items() if k != "actions"},
        "reference": reference_block(config, name),
        "epsilon": sc.get("viteration", {}).get("epsilon"),
        "evaluation": sc.get("evaluation"),
        "seed": config.get("seed"),
    }


def reference_hash(config: dict[str, Any], name: str) -> str:
    return stable_hash(reference_key(config, name))


def representation_params(config: dict[str, Any], name: str, representation: str) -> dict:
    """The parameters of ``systems.<name>.representations.<representation>`` (no ``methods``)."""
    reps = system_config(config, name).get("representations") or {DEFAULT: {}}
    if representation not in reps:
        raise ConfigError(
            f"systems.{name}.representations.{representation}: not in this config; it has: "
            f"{', '.join(reps)}"
        )
    return {k: v for k, v in (reps[representation] or {}).items() if k != "methods"}


# The methods every evaluated system runs on its default (multilinear) V-function: the
# statistics' baselines (pdtorch.stats.BASELINES) and the paper's methods
# (pdtorch.report.claims), which the claims compare.
MULTILINEAR_METHODS = ("discrete", "fine_grid", "chebyshev")


def representation_methods(config: dict[str, Any], name: str, representation: str) -> list[str]:
    """The methods evaluated on ``representation`` of system ``name`` (null: all, config order)."""
    reps = system_config(config, name).get("representations") or {DEFAULT: {}}
    chosen = (reps.get(representation) or {}).get("methods")
    return list(config.get("methods") or {}) if chosen is None else list(chosen)


def representation_key(config: dict[str, Any], name: str, representation: str) -> dict:
    """What a representation's artifact of ``name`` depends on: the V-function's key + params."""
    return {
        **critic_key(config, name),
        "representation": representation,
        "representation_params": representation_params(config, name, representation),
    }


def representation_hash(config: dict[str, Any], name: str, representation: str) -> str:
    return stable_hash(representation_key(config, name, representation))


def gym_eval_key(config: dict[str, Any]) -> dict[str, Any]:
    """The resolved ``gym_eval`` block of a validated config: what the gym-eval stage reads.

    ``{"envs": {id: {"system", "episodes"}}, "methods": {name: params}, "seed", "batch",
    "ci"}``; a method given as a name or as null takes its parameters from the ``methods``
    block; ``ci`` holds the ``stats`` block's ``confidence`` and ``n_resamples`` (the
    returns' bootstrap CIs are :func:`pdtorch.stats.bootstrap_ci`, as every other CI).
    """
    block = config["gym_eval"]
    methods = block["methods"]
    if not isinstance(methods, dict):
        methods = dict.fromkeys(methods)
    top = config.get("methods") or {}
    return {
        "envs": {
            eid: {"system": env["system"], "episodes": env["episodes"]}
            for eid, env in block["envs"].items()
        },
        "methods": {
            name: dict((top.get(name) or {}) if params is None else params)
            for name, params in methods.items()
        },
        "seed": block["seed"],
        "batch": block["batch"],
        "ci": {
            "confidence": config["stats"]["confidence"],
            "n_resamples": config["stats"]["resamples"],
        },
    }


def gain_key(config: dict[str, Any], name: str, representation: str) -> dict[str, Any]:
    """What the gain table of (``name``, ``representation``) depends on besides its V-function."""
    methods = config.get("methods") or {}
    return {
        "gain": config["systems"][name].get("gain"),
        "methods": {
            m: methods.get(m) for m in representation_methods(config, name, representation)
        },
        "seed": config["seed"],
        "resamples": config["stats"]["resamples"],
        "confidence": config["stats"]["confidence"],
    }


def studies(config: dict[str, Any]) -> dict[str, list[str]]:
    """The ``resolution`` block: study name -> its system entries, coarse to fine (or ``{}``)."""
    return {k: list(v) for k, v in (config.get("resolution") or {}).items()}
