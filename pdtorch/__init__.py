"""pdtorch: continuous-action policies derived from a discrete-action fuzzy V-function.

The public API (:mod:`pdtorch.api`) is available here, imported on first use so that
``import pdtorch`` stays fast: ``make_system``, ``make_grid``, ``solve``, ``make_method``,
``initial_states``, ``evaluate``, ``load_vfunction``, ``read_run``, ``Run`` and ``UserError``.

The stages, each a module: :mod:`pdtorch.systems` (models), :mod:`pdtorch.fuzzy`
(partition), :mod:`pdtorch.sampling` (transitions), :mod:`pdtorch.viteration`
(fuzzy V-iteration), :mod:`pdtorch.vfunction` (the V-function interface and the
fuzzy V-function artifact), :mod:`pdtorch.solver` (sampling then V-iteration in one
call), :mod:`pdtorch.derivation` (policy derivation methods), :mod:`pdtorch.evaluation`
(closed-loop rollouts and metrics), :mod:`pdtorch.stats`, :mod:`pdtorch.report`.
:mod:`pdtorch.testing` holds synthetic objectives for tests and benchmarks.
"""

import os

__version__ = "0.1.0"

# Bitwise-reproducible maths: torch computes float64 sin/cos/exp/... of large tensors with
# MKL's vector library, whose result (in the last bit) depends on the code path MKL picks at
# run time (CPU dispatch, alignment). Conditional numerical reproducibility pins one path on
# every x86 CPU. MKL reads this at its first call, so it is set before any torch work.
os.environ.setdefault("MKL_CBWR", "COMPATIBLE")


# PEP 562: the public names load pdtorch.api (and torch) on first access only, so a job that
# needs one stage does not import the others, and `import pdtorch` costs no torch import.
PUBLIC = (
    "make_system",
    "make_grid",
    "solve",
    "make_method",
    "initial_states",
    "evaluate",
    "load_vfunction",
    "read_run",
    "Run",
    "UserError",
)
__all__ = ["__version__", *PUBLIC]


def __getattr__(name: str):
    if name in PUBLIC:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'pdtorch' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *PUBLIC})
