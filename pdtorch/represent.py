"""``pdtorch represent``: a V-function representation built from the multilinear V-function,
and the one checked loader of any representation's V-function from a run config.

A stage module (above :mod:`pdtorch.config`, like :mod:`pdtorch.evaluation`): the
representations themselves (:mod:`pdtorch.representations`) know no config.
"""

from __future__ import annotations

import argparse
import logging
import time

log = logging.getLogger("pdtorch.represent")


def load_value_function(config: dict, system: str | None, representation: str, path):
    """The value function of ``representation`` at ``path``, checked against the run config.

    The one checked loader of every stage (represent, evaluate, gain, gym-eval, report): the
    artifact's system must be the registered model of ``systems.<system>``, its code record
    the installed classes' (:func:`pdtorch.config.representation_code`) and its config
    hash the one the config gives — ``multilinear`` is the V-iteration artifact itself (the
    V-function's hash; on a system with an ``improvement`` block the improved critic,
    :func:`pdtorch.config.critic_hash`), every other representation a ``pdtorch represent`` artifact
    (:func:`pdtorch.config.representation_hash`). ``system=None`` (multilinear only): the
    system the artifact names, checked against its own entry of the config (a caller that
    is given V-function files without their systems).
    """
    from . import config as cfg
    from .representations import DEFAULT, make

    if system is None:
        if representation != DEFAULT:
            raise ValueError(f"a {representation} V-function is loaded for a named system")

        def expected_hash(name: str) -> str | None:
            return cfg.viteration_hash(config, name) if name in config["systems"] else None

        def expected_code(name: str) -> dict | None:
            return cfg.viteration_code(config, name) if name in config["systems"] else None

        return make(DEFAULT).load(path, config_hash=expected_hash, code=expected_code)
    recipe = make(representation, **cfg.representation_params(config, system, representation))
    stage = None  # the rule that remakes the artifact: None is the representation's own
    if representation == DEFAULT:  # the improved critic's hash on a system with one
        expected = cfg.critic_hash(config, system)
        if cfg.improvement_block(config, system) is not None:
            stage = "improve"
    else:
        expected = cfg.representation_hash(config, system, representation)
    # the artifact names its registered system
    model = cfg.model_name(config, system)
    code = cfg.representation_code(config, system, representation)
    return recipe.load(path, config_hash=expected, system=model, stage=stage, code=code)


def cmd_represent(args: argparse.Namespace) -> None:
    from . import config as cfg
    from .errors import ConfigError
    from .representations import DEFAULT

    config = cfg.load(args.config)
    if args.representation == DEFAULT:
        raise ConfigError(
            f"representation {DEFAULT!r} is the V-iteration artifact itself: nothing to build"
        )
    params = cfg.representation_params(config, args.system, args.representation)
    recipe = cfg.check_representation(
        f"systems.{args.system}.representations.{args.representation}", args.representation, params
    )
    base = load_value_function(config, args.system, DEFAULT, args.vfunction)
    start = time.perf_counter()
    value = recipe.build(base, progress=args.progress)
    value.config_hash = cfg.representation_hash(config, args.system, args.representation)
    value.code = cfg.representation_code(config, args.system, args.representation)
    value.save(args.out)
    log.info(
        "%s: %s V-function built in %.2f s (%d cores)",
        args.system,
        args.representation,
        time.perf_counter() - start,
        value.num_cores,
    )


def register_cli(sub, stage) -> None:
    """Add ``pdtorch represent`` to the command line."""
    p = stage(
        "represent", cmd_represent, "build a V-function representation from the V-iteration result"
    )
    p.add_argument("--system", required=True)
    p.add_argument("--representation", required=True, help="a name of pdtorch.representations")
    p.add_argument("--vfunction", required=True, help="V-function artifact from `pdtorch viterate`")
    p.add_argument("--out", required=True, help="representation artifact (.pt) to write")
