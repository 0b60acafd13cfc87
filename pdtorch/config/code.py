"""Which classes make each artifact and table of a run, as code records (:mod:`pdtorch.identity`).

The code counterpart of :mod:`.keys`: every artifact and table stores the record of the
classes that produced it, each rule passes it as Snakemake ``params`` (a rerun trigger), and
every loader compares it with the record of the installed code, naming the class that changed.

- transitions and the V-iteration V-function: the system's class;
- the improved critic: the system's and the improvement method's;
- a representation's V-function: the critic's, plus the representation's (the multilinear
  V-function is the critic itself);
- an evaluation table: its V-function's, plus the method's;
- a gain table: its V-function's, plus every method evaluated on that representation;
- the reference table: the system's and the fine grid's (its greedy policy);
- the stats tables and the report: every evaluation's (the regret tables: also the
  references');
- the Gymnasium table: the systems and methods of the ``gym_eval`` block.
"""

from __future__ import annotations

from typing import Any

from .. import identity
from ..representations import DEFAULT
from .builders import improvement_block, method_spec, model_name, split_method
from .keys import representation_methods

Record = dict[str, dict[str, Any]]


def _system(name: str) -> Record:
    from .. import systems

    return {"system": {name: systems.REGISTRY.identity(name)}}


def _method(registered: str) -> Record:
    from .. import derivation

    return {"method": {registered: derivation.REGISTRY.identity(registered)}}


def _representation(name: str) -> Record:
    from .. import representations

    return {"representation": {name: representations.REGISTRY.identity(name)}}


def method_class(config: dict[str, Any], system: str, method: str) -> str:
    """The registered method that ``methods.<method>`` runs on ``system``."""
    return method_spec(config, method, system)[0]


def sampling_code(config: dict[str, Any], system: str) -> Record:
    """The classes that make the transitions (and the V-iteration V-function) of ``system``."""
    return _system(model_name(config, system))


viteration_code = sampling_code


def improvement_code(config: dict[str, Any], system: str) -> Record:
    """The classes that make ``system``'s improved critic: its system and improvement method."""
    block = improvement_block(config, system) or {}
    label = block.get("method", "chebyshev_refined")
    top = config.get("methods") or {}
    registered = split_method(label, top.get(label))[0] if label in top else label
    return identity.merge(sampling_code(config, system), _method(registered))


def critic_code(config: dict[str, Any], system: str) -> Record:
    """The classes of the V-function that feeds ``system``'s representations and evaluations."""
    if improvement_block(config, system) is not None:
        return improvement_code(config, system)
    return viteration_code(config, system)


def representation_code(config: dict[str, Any], system: str, representation: str) -> Record:
    """The classes that make ``system``'s V-function of ``representation``."""
    if representation == DEFAULT:  # the critic itself
        return critic_code(config, system)
    return identity.merge(critic_code(config, system), _representation(representation))


def evaluation_code(
    config: dict[str, Any], system: str, representation: str, method: str
) -> Record:
    """The classes that make the evaluate job's table of (system, representation, method)."""
    return identity.merge(
        representation_code(config, system, representation),
        _method(method_class(config, system, method)),
    )


def gain_code(config: dict[str, Any], system: str, representation: str) -> Record:
    """The classes that make the gain table of (system, representation)."""
    methods = representation_methods(config, system, representation)
    return identity.merge(
        representation_code(config, system, representation),
        *(_method(method_class(config, system, m)) for m in methods),
    )


def reference_code(config: dict[str, Any], system: str) -> Record:
    """The classes that make ``system``'s reference optimum: its system and the fine grid
    its greedy policy maximises over (:mod:`pdtorch.reference`)."""
    return identity.merge(sampling_code(config, system), _method("fine_grid"))


def run_code(config: dict[str, Any], evaluations) -> Record:
    """Every class that the ``evaluations`` ((system, representation, method) of every
    evaluate job, :func:`pdtorch.plan.evaluations`) use: the stats tables' record."""
    return identity.merge({}, *(evaluation_code(config, s, r, m) for s, r, m in evaluations))


def regret_code(config: dict[str, Any], evaluations, referenced) -> Record:
    """The regret tables' record: the evaluations of the ``referenced`` systems and their
    references."""
    return identity.merge(
        run_code(config, [e for e in evaluations if e[0] in referenced]),
        *(reference_code(config, s) for s in referenced),
    )


def gym_code(config: dict[str, Any]) -> Record:
    """The classes that make the ``gym_eval`` table: its systems' and methods'."""
    from .keys import gym_eval_key

    key = gym_eval_key(config)
    return identity.merge(
        {},
        *(sampling_code(config, env["system"]) for env in key["envs"].values()),
        *(_method(split_method(name, params)[0]) for name, params in key["methods"].items()),
    )
