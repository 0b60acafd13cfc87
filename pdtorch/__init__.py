"""pdtorch: continuous-action policies derived from a discrete-action fuzzy V-function.

The stages, each a module: :mod:`pdtorch.systems` (models), :mod:`pdtorch.fuzzy`
(partition), :mod:`pdtorch.sampling` (transitions), :mod:`pdtorch.viteration`
(fuzzy V-iteration), :mod:`pdtorch.vfunction` (the V-function artifact),
:mod:`pdtorch.derivation` (policy derivation methods), :mod:`pdtorch.evaluation`
(closed-loop rollouts and metrics), :mod:`pdtorch.stats`, :mod:`pdtorch.report`.
"""

__version__ = "0.1.0"
