"""``nearest_core``: the crisp counterpart of the fuzzy V-function, V̂ constant around each core.

V̂(x) is the V-iteration's value at the core nearest to ``x`` along every dimension (a
tensor-product Voronoi cell): what a plain state aggregation would give with the same cores
and values. Next to ``multilinear`` it shows what the paper's interpolation buys the
derivation methods: G = r + γ V̂(f(x, u)) is piecewise constant in ``u`` here, so a method
can only tell candidates apart by their reward and by which cell they reach.

- Nearest per dimension: ``argmin_k |x_d - c_k|``, the lower core on a tie (at a midpoint).
  A periodic (angle) dimension measures the wrapped distance, so the last core is a
  neighbour of the first; beyond the end cores of another dimension the end core is the
  nearest (constant extension, as the fuzzy partition saturates).
- Its values are the V-iteration's core values unchanged (no new iteration): at a core it
  equals the multilinear V̂ exactly.
- Its gradient in ``x`` is 0 (it is piecewise constant).
"""

from __future__ import annotations

import dataclasses

import torch

from pdtorch.representations.base import CoreValueFunction, Representation, base_info, wrap
from pdtorch.vfunction import VFunction


@dataclasses.dataclass
class NearestCoreVFunction(CoreValueFunction):
    """The value of the nearest core; see the module docstring."""

    representation = "nearest_core"

    def nearest(self, x: torch.Tensor) -> torch.Tensor:
        """Flat C-order index ``(B,)`` of the nearest core of each state ``x`` ``(B, n)``."""
        index = torch.zeros(x.shape[0], dtype=torch.long)
        for d, (c, per) in enumerate(zip(self.cores, self.periodic, strict=True)):
            gap = x[:, d : d + 1].detach() - c.to(x.dtype)[None]  # (B, K_d): a loop over dims
            if per:
                gap = wrap(gap)
            index += gap.abs().argmin(dim=1) * self._strides[d]  # argmin: the first on a tie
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
        return NearestCoreVFunction(
            system=base.system,
            cores=base.partition.cores,
            periodic=base.partition.periodic,
            values=base.values.clone(),
            actions=base.actions.clone(),
            gamma=float(base.gamma),
            params=self.params(),
            info=base_info(base),
            config_hash=base.config_hash,
        )
