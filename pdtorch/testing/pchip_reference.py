"""The straightforward successive PCHIP, for tests and benchmarks of the fast one.

:class:`~pdtorch.representations.pchip.PchipVFunction` computes the first stage's slopes once
per V-function; this evaluates every point from its whole ``4^n`` stencil, with every stage's
slopes computed at the point, as the module docstring defines the interpolant.
"""

from __future__ import annotations

import torch

from ..representations.pchip import PchipVFunction, fritsch_butland, hermite


def full_stencil_pchip(f: PchipVFunction, x: torch.Tensor) -> torch.Tensor:
    """``f(x)`` ``(B,)`` for states ``x`` ``(B, n)`` from all ``4^n`` stencil values."""
    b, n = x.shape
    flat = torch.zeros(b, *([1] * n), dtype=torch.long)
    stencils = []
    for d in range(n):
        idx, widths, lo_end, hi_end, t = f._dim_stencil(x[:, d], d)
        shape = [b] + [1] * n
        shape[d + 1] = 4
        flat = flat + (idx * f._strides[d]).view(shape)
        stencils.append((widths, lo_end, hi_end, t))
    vals = f.values.to(x.dtype).index_select(0, flat.reshape(-1)).view(flat.shape)
    for d in range(n - 1, -1, -1):  # reduce the last axis first
        widths, lo_end, hi_end, t = stencils[d]
        bshape = [b] + [1] * d
        h0, h1, h2 = (widths[:, i].view(bshape) for i in range(3))
        y0, y1, y2, y3 = vals.unbind(-1)
        m0, m1, m2 = (y1 - y0) / h0, (y2 - y1) / h1, (y3 - y2) / h2
        d1 = torch.where(lo_end.view(bshape), 0.0, fritsch_butland(m0, m1, h0, h1))
        d2 = torch.where(hi_end.view(bshape), 0.0, fritsch_butland(m1, m2, h1, h2))
        vals = hermite(y1, y2, d1, d2, h1, t.view(bshape))
    return vals
