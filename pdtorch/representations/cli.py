"""``pdtorch represent``: a V-function representation built from the multilinear V-function."""

from __future__ import annotations

import argparse
import logging
import time

log = logging.getLogger("pdtorch.representations")


def load_value_function(config: dict, system: str, representation: str, path):
    """The value function of ``representation`` at ``path``, its config hash checked.

    ``multilinear`` is the V-iteration artifact itself (the V-function's hash; the improved
    critic's, :func:`pdtorch.config.critic_hash`, when the system has one); every other
    representation is a ``pdtorch represent`` artifact (:func:`pdtorch.config.representation_hash`).
    """
    from .. import config as cfg
    from . import DEFAULT, make

    params = cfg.representation_params(config, system, representation)
    recipe = make(representation, **params)
    model = cfg.model_name(config, system)  # the artifact names its registered system
    if representation == DEFAULT:
        return recipe.load(path, config_hash=cfg.critic_hash(config, system), system=model)
    return recipe.load(
        path, config_hash=cfg.representation_hash(config, system, representation), system=model
    )


def cmd_represent(args: argparse.Namespace) -> None:
    from .. import config as cfg
    from ..errors import ConfigError
    from ..vfunction import VFunction
    from . import DEFAULT

    config = cfg.load(args.config)
    if args.representation == DEFAULT:
        raise ConfigError(
            f"representation {DEFAULT!r} is the V-iteration artifact itself: nothing to build"
        )
    params = cfg.representation_params(config, args.system, args.representation)
    recipe = cfg.check_representation(
        f"systems.{args.system}.representations.{args.representation}", args.representation, params
    )
    base = VFunction.load(
        args.vfunction,
        config_hash=cfg.critic_hash(config, args.system),
        system=cfg.model_name(config, args.system),
    )
    start = time.perf_counter()
    value = recipe.build(base, progress=args.progress)
    value.config_hash = cfg.representation_hash(config, args.system, args.representation)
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
