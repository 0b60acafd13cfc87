# Helpers of the Snakefile (no rules here).

import json
import os
import re
import sys
from pathlib import Path

import yaml


def use_this_environment() -> None:
    """Make the rules run the `pdtorch` of the environment Snakemake runs in, activated or not."""
    path = os.environ.get("PATH", "")
    os.environ.update(PATH=os.pathsep.join([str(Path(sys.executable).parent), path]))


def _config_key(error) -> str:
    """The dotted key of a jsonschema error, e.g. ``systems.pendulum.grid[0].count``."""
    parts = [f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path]
    return "".join(parts).lstrip(".") or "(top level)"


def _explain(error) -> str:
    """One line naming the bad key for a (possibly nested oneOf) schema error."""
    from jsonschema.exceptions import best_match

    while error.context:  # oneOf/anyOf: the schema's own explanation, else the closest branch
        if "x-message" in error.schema:
            return f"config key {_config_key(error)}: {error.schema['x-message']}"
        error = best_match(error.context)
    key = _config_key(error)
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(allowed))
        where = f"{key}." if key != "(top level)" else ""
        return (
            f"unknown config key {', '.join(where + u for u in unknown)}; "
            f"allowed keys{' in ' + key if where else ''}: {', '.join(allowed) or '(none)'}"
        )
    return f"config key {key}: {error.message}"


def write_effective_config(path: Path) -> None:
    """Write the validated, defaulted config that the `pdtorch` commands read.

    Rewritten only when its content changes, and not an input of any job (its mtime would
    re-run everything): what a change re-runs is decided by each job's params, the part of
    the config that job depends on.
    """
    text = yaml.safe_dump(config, sort_keys=False, default_flow_style=None)
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".yaml.tmp")
        tmp.write_text(text)
        tmp.replace(path)


def as_key(obj) -> str:
    """A canonical JSON string of what a rule depends on, for Snakemake's params trigger."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def alternation(names) -> str:
    return "|".join(re.escape(n) for n in names) or "(?!)"


def warn_unconverged(results: Path, systems) -> None:
    """On the terminal: every system whose V-iteration stopped at max_iterations."""
    for system in systems:
        path = results / system / "viteration.json"
        if path.exists():
            info = json.loads(path.read_text())
            if not info.get("converged", True):
                print(
                    f"WARNING: V-iteration of {system} did not converge: stopped at "
                    f"{info['iterations']} sweeps, residual {info['final_residual']:.3g} "
                    f"(set systems.{system}.viteration.max_iterations higher, or "
                    "require_convergence: true to make this an error)",
                    file=sys.stderr,
                )
