"""pdtorch: continuous-action policies derived from a discrete-action fuzzy V-function.

The stages, each a module: :mod:`pdtorch.systems` (models), :mod:`pdtorch.fuzzy`
(partition), :mod:`pdtorch.sampling` (transitions), :mod:`pdtorch.viteration`
(fuzzy V-iteration), :mod:`pdtorch.vfunction` (the V-function interface and the
fuzzy V-function artifact), :mod:`pdtorch.solve` (sampling then V-iteration in one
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
