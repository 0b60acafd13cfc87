"""Run configuration: loading, builders, what each stage depends on, and the checks.

A config (YAML) names a run, the systems with their grids, and the derivation methods::

    run: quick
    seed: 2016
    systems:
      pendulum:
        params: {}                      # overrides of the system's constants
        grid:                           # one entry per state dimension
          - {count: 40}                 # cores; periodic dims span [-pi, pi)
          - {count: 41, exponent: 1.5}  # denser near the goal
        actions: null                   # null: the system's coarse set U
        viteration: {epsilon: 1.0e-6, max_iterations: 5000}
        evaluation: {horizon: 200, initial_states: 100}
    methods:
      discrete: {}
      fine_grid: {points: 21}

One owner: :func:`validate` checks a config against the JSON schema shipped with the package
(``pdtorch/schemas/config.schema.yaml``: structure, types, ranges), fills the schema's
defaults, then checks what only the library knows (system names and parameters, method names
and parameters, from their dataclasses) and names the offending key. :func:`load` reads a
file and calls it; every ``pdtorch`` command and the Snakefile go through it, so a bad
config gives the same one line (``invalid config: ...``) everywhere.

The package: :mod:`.loading` (:func:`load`, :func:`validate`, the schema), :mod:`.builders`
(the system, partition, action set and method of an entry), :mod:`.keys` (what each
artifact depends on, and its hash), :mod:`.code` (the classes that make each artifact, as
code records of :mod:`pdtorch.identity`), :mod:`.checks` (the semantic checks) and :mod:`.params`
(method and representation parameters against their dataclasses). Every name is importable
from ``pdtorch.config`` itself. What a run computes, and where, is :mod:`pdtorch.plan`'s.
"""

from __future__ import annotations

from ..errors import ConfigError
from .action_study import action_studies, check_action_studies
from .builders import (
    build_actions,
    build_method,
    build_partition,
    build_system,
    improvement_block,
    improvement_method,
    method_spec,
    model_name,
    reference_block,
    split_method,
    system_config,
)
from .checks import check, check_gain_config, check_studies
from .code import (
    critic_code,
    evaluation_code,
    gain_code,
    gym_code,
    improvement_code,
    method_class,
    reference_code,
    regret_code,
    representation_code,
    run_code,
    sampling_code,
    viteration_code,
)
from .keys import (
    MULTILINEAR_METHODS,
    critic_hash,
    critic_key,
    gain_key,
    gym_eval_key,
    improvement_hash,
    improvement_key,
    reference_hash,
    reference_key,
    representation_hash,
    representation_key,
    representation_methods,
    representation_params,
    sampling_hash,
    sampling_key,
    stable_hash,
    studies,
    viteration_hash,
    viteration_key,
)
from .loading import load, schema, validate
from .method_budget import max_candidates, method_entry
from .params import check_method, check_representation
from .smoothness_study import check_smoothness_studies, critic_label, smoothness_studies

__all__ = [
    "MULTILINEAR_METHODS",
    "ConfigError",
    "action_studies",
    "build_actions",
    "build_method",
    "build_partition",
    "build_system",
    "check",
    "check_action_studies",
    "check_smoothness_studies",
    "critic_label",
    "smoothness_studies",
    "check_gain_config",
    "check_method",
    "check_representation",
    "check_studies",
    "critic_code",
    "critic_hash",
    "evaluation_code",
    "gain_code",
    "gym_code",
    "improvement_code",
    "method_class",
    "representation_code",
    "reference_code",
    "regret_code",
    "run_code",
    "sampling_code",
    "viteration_code",
    "critic_key",
    "gain_key",
    "gym_eval_key",
    "improvement_block",
    "improvement_hash",
    "improvement_key",
    "improvement_method",
    "load",
    "max_candidates",
    "method_entry",
    "method_spec",
    "model_name",
    "reference_block",
    "reference_hash",
    "reference_key",
    "representation_hash",
    "representation_key",
    "representation_methods",
    "representation_params",
    "sampling_hash",
    "sampling_key",
    "schema",
    "split_method",
    "stable_hash",
    "studies",
    "system_config",
    "validate",
    "viteration_hash",
    "viteration_key",
]
