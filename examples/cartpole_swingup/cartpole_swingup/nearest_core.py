"""``nearest_core``: the crisp counterpart of the fuzzy V-function, V̂ constant around each core.

V̂(x) is the V-iteration's value at the core nearest to ``x`` along every dimension (a
tensor-product Voronoi cell): what a plain state aggregation would give with the same cores
and values. Next to ``multilinear`` it shows what the paper's interpolation buys the
derivation methods: G = r + γ V̂(f(x, u)) is piecewise constant in ``u`` here, so a method
can only tell candidates apart by their reward and by which cell they reach.

- Nearest per dimension: ``argmin_k |x_d - c_k|``, found by bisection among the midpoints
  between neighbouring cores (computed once, in ``_setup``); on a midpoint, the core below
  it. A periodic (angle) dimension measures the wrapped distance, so the last core is a
  neighbour of the first; beyond the end cores of another dimension the end core is the
  nearest (constant extension, as the fuzzy partition saturates).
- Two cores per dimension suffice (``make_grid``), as for the multilinear V̂.
- Its values are the V-iteration's core values unchanged (no new iteration): at a core it
  equals the multilinear V̂ exactly.
- Its gradient in ``x`` is 0 (it is piecewise constant).
"""

from __future__ import annotations

import dataclasses

import torch

from pdtorch.fuzzy import CoreGrid
from pdtorch.representations.base import (
    TWO_PI,
    CoreValueFunction,
    Representation,
    wrap,
)
from pdtorch.vfunction import VFunction


@dataclasses.dataclass
class NearestCoreVFunction(CoreValueFunction):
    """The value of the nearest core; see the module docstring."""

    representation = "nearest_core"

    def make_grid(self, cores, periodic) -> CoreGrid:
        """Two cores per dimension suffice (the base class asks three, for its interpolants)."""
        return CoreGrid(cores, periodic, min_cores=2)

    def _setup(self) -> None:
        # per dimension, the midpoints between neighbouring cores: the cells' boundaries;
        # an angle's last midpoint is the one across the wrap, between c[-1] and c[0] + 2 pi
        self._midpoints = []
        for c, per in zip(self.cores, self.periodic, strict=True):
            mids = 0.5 * (c[1:] + c[:-1])
            if per:
                mids = torch.cat([mids, 0.5 * (c[-1:] + c[:1] + TWO_PI)])
            self._midpoints.append(mids)

    def nearest(self, x: torch.Tensor) -> torch.Tensor:
        """Flat C-order index ``(B,)`` of the nearest core of each state ``x`` ``(B, n)``."""
        index = torch.zeros(x.shape[0], dtype=torch.long)
        for d, (c, per) in enumerate(zip(self.cores, self.periodic, strict=True)):
            xd = x[:, d].detach()
            if per:  # into [c[0], c[0] + 2 pi), where the midpoints are
                xd = wrap(xd)
                xd = torch.where(xd < c[0], xd + TWO_PI, xd)
            # midpoints strictly below xd: on a midpoint, the core below it
            k = torch.searchsorted(self._midpoints[d].to(xd.dtype), xd.contiguous())
            index += (k % c.numel() if per else k) * self._strides[d]
        return index

    def _evaluate(self, x: torch.Tensor) -> torch.Tensor:
        values = self.values.to(x.dtype)[self.nearest(x)]
        # zero times x keeps V̂ in x's autograd graph: its gradient is 0, not an error
        return values + 0.0 * x.sum(dim=1)


@dataclasses.dataclass(frozen=True)
class NearestCore(Representation):
    """The multilinear V-function's core values, read at the nearest core (no new V-iteration)."""

    name = "nearest_core"
    value_type = NearestCoreVFunction

    def build(self, base: VFunction, *, progress: bool = False) -> NearestCoreVFunction:
        return self.on_cores(base)
