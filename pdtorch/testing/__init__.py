"""Instruments for testing and benchmarking the derivation methods; the pipeline never uses them.

- :mod:`pdtorch.testing.landscapes`: synthetic objectives with a known shape
  (:class:`~pdtorch.testing.landscapes.BoxObjective`,
  :class:`~pdtorch.testing.landscapes.Landscape`) and the reference maximum of any
  objective (:func:`~pdtorch.testing.landscapes.true_maximum`);
- :mod:`pdtorch.testing.counting`: :class:`~pdtorch.testing.counting.CountingObjective`,
  which counts the model evaluations a method really makes;
- :mod:`pdtorch.testing.systems`: :class:`~pdtorch.testing.systems.ScalarLinear`, a linear
  system whose discounted LQR has a closed form;
- :mod:`pdtorch.testing.pchip_reference`: the straightforward successive PCHIP
  (:func:`~pdtorch.testing.pchip_reference.full_stencil_pchip`), the reference of the fast one.
"""

from .counting import CountingObjective
from .landscapes import BoxObjective, Landscape, true_maximum
from .systems import ScalarLinear

__all__ = ["BoxObjective", "CountingObjective", "Landscape", "ScalarLinear", "true_maximum"]
