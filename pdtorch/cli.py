"""The ``pdtorch`` command line: one subcommand per pipeline stage.

Each subcommand reads a config and artifacts, calls the library, and writes its
artifacts atomically; the Snakemake rules call these.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import subprocess
import sys
import time

import torch

from . import config as cfg
from .errors import InputError, UserError

log = logging.getLogger("pdtorch")


def _set_threads(threads: int | None) -> None:
    if threads:
        torch.set_num_threads(threads)


def cmd_sample(args: argparse.Namespace) -> None:
    from .sampling import sample_transitions

    config = cfg.load(args.config)
    system = cfg.build_system(config, args.system)
    partition = cfg.build_partition(config, args.system, system)
    actions = cfg.build_actions(config, args.system, system)
    log.info(
        "sampling %s: %d cores x %d actions (grid %s)",
        system.name,
        partition.num_cores,
        actions.shape[0],
        "x".join(map(str, partition.shape)),
    )
    start = time.perf_counter()
    transitions = sample_transitions(system, partition, actions, progress=args.progress)
    log.info(
        "sampled %d transitions in %.2f s (%.0f MB)",
        transitions.reward.numel(),
        time.perf_counter() - start,
        transitions.nbytes() / 1e6,
    )
    transitions.save(
        args.out,
        system=system,
        config_hash=cfg.sampling_hash(config, args.system),
        code=cfg.sampling_code(config, args.system),
    )


def cmd_viterate(args: argparse.Namespace) -> None:
    from .sampling import Transitions
    from .vfunction import VFunction
    from .viteration import fuzzy_v_iteration

    config = cfg.load(args.config)
    system = cfg.build_system(config, args.system)
    partition = cfg.build_partition(config, args.system, system)
    vconf = cfg.system_config(config, args.system)["viteration"]
    transitions = Transitions.load(
        args.transitions,
        config_hash=cfg.sampling_hash(config, args.system),
        system=cfg.model_name(config, args.system),
        code=cfg.sampling_code(config, args.system),
    )
    epsilon = float(vconf["epsilon"])
    result = fuzzy_v_iteration(
        transitions,
        system.gamma,
        epsilon,
        max_iterations=int(vconf["max_iterations"]),
        progress=args.progress,
        algorithm=str(vconf["algorithm"]),
        evaluation_sweeps=int(vconf["evaluation_sweeps"]),
        layout=str(vconf["layout"]),
    )
    log.info(
        "V-iteration %s (%s): %d full backups + %d evaluation sweeps, final residual %.3g, "
        "converged=%s, %.2f s",
        system.name,
        result.algorithm,
        result.iterations,
        result.evaluation_sweeps,
        result.residuals[-1],
        result.converged,
        result.wall_time,
    )
    if not result.converged:
        message = (
            f"V-iteration of {system.name} stopped at max_iterations={result.iterations} with "
            f"residual {result.residuals[-1]:.3g} > epsilon={epsilon:g}"
        )
        if vconf["require_convergence"]:
            raise InputError(
                f"{message}; systems.{args.system}.viteration.require_convergence is true: "
                "raise max_iterations or epsilon"
            )
        log.warning("%s (not converged)", message)
    VFunction.from_iteration(
        system,
        partition,
        transitions.actions,
        result,
        epsilon,
        config_hash=cfg.viteration_hash(config, args.system),
        code=cfg.viteration_code(config, args.system),
    ).save(args.out)
    if args.summary:
        from .io import atomic_write_text

        atomic_write_text(
            args.summary,
            json.dumps(
                {
                    "system": system.name,
                    "algorithm": result.algorithm,
                    "iterations": result.iterations,
                    "evaluation_sweeps": result.evaluation_sweeps,
                    "converged": result.converged,
                    "final_residual": result.residuals[-1],
                    "wall_time_s": result.wall_time,
                    "num_cores": partition.num_cores,
                },
                indent=2,
            ),
        )


def cmd_check(args: argparse.Namespace) -> None:
    from . import __version__, environment, memory

    config = cfg.load(args.config)
    log.info(
        "%s: a valid config (run %s: %d systems, %d methods)",
        args.config,
        config["run"],
        len(config["systems"]),
        len(config["methods"]),
    )
    from .config.method_budget import undeclared_costs

    for line in undeclared_costs(config):
        log.warning("%s", line)
    try:
        limit = memory.parse_limit(args.memory_limit) if args.memory_limit else None
    except ValueError as exc:
        raise InputError(str(exc)) from None
    limit = limit or memory.physical_memory()
    # the environment against the lock: a warning, never an error (the run still runs)
    comparison = environment.lock_comparison()
    (log.info if comparison.equal else log.warning)("%s", comparison.line())
    log.info("pdtorch %s, code hash %s", __version__, environment.code_hash())
    found = memory.estimates(config)
    for estimate in found:
        log.info("peak memory of %s", estimate.line())
    for estimate in found:
        if estimate.bytes > limit:
            log.warning(
                "%s needs about %s, above the memory limit of %s (--memory-limit%s)",
                f"{estimate.stage} {estimate.target}",
                memory.format_bytes(estimate.bytes),
                memory.format_bytes(limit),
                "" if args.memory_limit else "; default: this machine's memory",
            )


def cmd_plugins(args: argparse.Namespace) -> None:
    from . import derivation, representations, systems
    from .plugins import describe

    if args.config:
        cfg.load(args.config)  # validation registers the config's plugins
    for line in describe([systems.REGISTRY, derivation.REGISTRY, representations.REGISTRY]):
        print(line)


def cmd_run(args: argparse.Namespace) -> int:
    """Validate the config, then run Snakemake on it: ``snakemake ... --configfile FILE``.

    Snakemake reads ``--configfile`` itself before the workflow's own validation runs, so a
    missing file or a YAML syntax error there is a Snakemake traceback; through this
    command it is the same one line as from every other command. Returns Snakemake's exit
    status.
    """
    config = cfg.load(args.config)
    log.info("%s: a valid config (run %s); starting snakemake", args.config, config["run"])
    # targets and options first: --configfile takes every value that follows it
    cmd = [sys.executable, "-m", "snakemake", *args.snakemake_args, "--configfile", args.config]
    return subprocess.call(cmd)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``command``, only that subcommand's module is imported (fast start)."""
    parser = argparse.ArgumentParser(prog="pdtorch", description=__doc__.splitlines()[0])
    parser.add_argument(
        "-v", "--verbose", action="store_true", help="debug logging; tracebacks for every error"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def stage(name: str, func, help: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help)
        p.add_argument("--config", required=True, help="run config (YAML)")
        p.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
        p.add_argument("--progress", action="store_true", help="show progress bars")
        p.set_defaults(func=func)
        return p

    p = sub.add_parser(
        "check",
        help="validate a config (schema, defaults, systems, methods) as every command does",
        description="validate a config (schema, defaults, systems, methods) as every command "
        "does; a bad one gives the same one line as snakemake, naming the file and line of a "
        "YAML syntax error",
    )
    p.add_argument("--config", required=True, help="run config (YAML)")
    p.add_argument(
        "--memory-limit",
        help="warn about every stage whose estimated peak memory is above this many GiB "
        "(default: this machine's physical memory)",
    )
    p.set_defaults(func=cmd_check)

    p = sub.add_parser(
        "plugins",
        help="list every registered system, method and representation and where it comes from",
        description="list every registered system, derivation method and representation (the "
        "built-ins, installed plugins' entry points and, with --config, the config's plugins), "
        "one per line: kind, name, origin",
    )
    p.add_argument("--config", help="also register this config's plugins: list")
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser(
        "run",
        help="validate a config, then run the workflow on it (snakemake --configfile FILE)",
        description="validate a config as `pdtorch check` does (one line for a missing file "
        "or a YAML syntax error, which Snakemake itself reports as a traceback), then run "
        "snakemake with every other argument and --configfile FILE; exits with Snakemake's "
        "status. Example: pdtorch run --config workflow/config/quick.yaml --cores 2",
    )
    p.add_argument("--config", required=True, help="run config (YAML)")
    p.set_defaults(func=cmd_run, snakemake_args=[])

    p = stage("sample", cmd_sample, "sample transitions on the fuzzy grid for the discrete actions")
    p.add_argument("--system", required=True)
    p.add_argument("--out", required=True, help="transition artifact (.pt) to write")

    p = stage("viterate", cmd_viterate, "fuzzy V-iteration on sampled transitions")
    p.add_argument("--system", required=True)
    p.add_argument("--transitions", required=True, help="transition artifact from `pdtorch sample`")
    p.add_argument("--out", required=True, help="V-function artifact (.pt) to write")
    p.add_argument("--summary", help="optional JSON summary (iterations, residual, time)")

    for register in _extra_commands(command):
        register(sub, stage)
    return parser


# Subcommands that live with their stage's module. A job imports only its own module, so
# that an `evaluate` job does not pay for scipy, matplotlib or gymnasium at start-up.
COMMAND_MODULES = {
    "represent": "pdtorch.represent",
    "improve": "pdtorch.improvement",
    "evaluate": "pdtorch.evaluation",
    "reference": "pdtorch.reference",
    "regret": "pdtorch.regret",
    "gain": "pdtorch.gain",
    "stats": "pdtorch.stats",
    "report": "pdtorch.report",
    "gym-eval": "pdtorch.gym",
    "bench": "pdtorch.bench",
    "verify": "pdtorch.verify",
    "archive": "pdtorch.archive",
}


def _extra_commands(command: str | None = None):
    if command in ("check", "plugins", "sample", "viterate"):
        return []
    modules = [COMMAND_MODULES[command]] if command in COMMAND_MODULES else COMMAND_MODULES.values()
    return [importlib.import_module(module).register_cli for module in dict.fromkeys(modules)]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command)
    if command == "run":  # every argument pdtorch does not know goes to snakemake
        args, args.snakemake_args = parser.parse_known_args(argv)
    else:
        args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    if hasattr(args, "threads"):
        _set_threads(args.threads)
    try:
        status = args.func(args)
    except (UserError, OSError) as exc:
        # what the user can fix: one line, exit 2 (with -v, the traceback too); anything
        # else is a bug and keeps its traceback
        if isinstance(exc, OSError) and exc.filename is None:
            raise  # not about a file the user named
        log.error("%s", one_line(exc), exc_info=args.verbose)
        return 2
    except (MemoryError, RuntimeError) as exc:
        from .memory import allocation_failure_line, is_allocation_failure

        if not is_allocation_failure(exc):
            raise
        line = allocation_failure_line(
            args.command,
            getattr(args, "config", None),
            getattr(args, "system", None),
            getattr(args, "representation", None),
        )
        log.error("%s", line, exc_info=args.verbose)
        return 2
    return status or 0


def one_line(exc: BaseException) -> str:
    """The one-line message of a user error (a file that cannot be read or written included)."""
    if isinstance(exc, UserError):
        return exc.one_line()
    if isinstance(exc, OSError):
        return f"{exc.filename}: {exc.strerror or exc}"
    return str(exc)


if __name__ == "__main__":
    sys.exit(main())
