"""``pchip``: a shape-preserving C1 interpolant of the V-iteration's core values.

Successive 1-D monotone cubic Hermite interpolation (PCHIP) along every state
dimension, last dimension first: on the cell ``[c_i, c_{i+1}]`` of a dimension the
interpolant is the cubic Hermite polynomial through the two end values with the
Fritsch–Butland slopes (a weighted harmonic mean of the neighbouring secants, 0 where
they differ in sign or one is 0; scipy's ``PchipInterpolator`` uses the same formula).
Those slopes keep every cell monotone between its end values, so

- along every grid line the interpolant has exactly the extrema of the data, and
- everywhere, ``V_hat`` lies between the smallest and largest of its cell's 2^n corner
  values: it creates no value outside what V-iteration computed (the same bound as the
  multilinear interpolant).

Ends: a periodic (angle) dimension wraps (the slope at the first core uses the last);
a non-periodic one has slope 0 at its end cores and is constant beyond them, like the
fuzzy partition saturates, so the extension is C1. A point reads 2 x 4^(n-1) core values
and as many slopes: the first stage's (last axis) slopes depend on the data only and are
computed once per V-function.

Smoothness: C1 across every cell face; inside a cell, the slopes of a later stage
depend on values interpolated in earlier ones, and where one of those secants crosses 0
the slope has a kink, so ``V_hat`` is continuous everywhere and C1 away from those sets.
"""

from __future__ import annotations

import dataclasses

import torch

from .. import kernels
from ..systems.base import DTYPE
from ..vfunction import VFunction
from .base import TWO_PI, CoreValueFunction, Representation, wrap

OFFSETS = torch.arange(-1, 3)  # the 4-core stencil of a cell: i-1, i, i+1, i+2


def fritsch_butland(m_left, m_right, h_left, h_right):
    """Slope at a node between secants ``m_left``, ``m_right`` of intervals ``h_left``, ``h_right``.

    ``(w1 + w2) / (w1 / m_left + w2 / m_right)`` with ``w1 = 2 h_right + h_left``,
    ``w2 = h_right + 2 h_left`` if the secants have the same strict sign, else 0
    (written without division by a secant, so autograd stays finite).
    """
    w1 = 2 * h_right + h_left
    w2 = h_right + 2 * h_left
    same = m_left * m_right > 0
    den = torch.where(same, w1 * m_right + w2 * m_left, torch.ones_like(m_left))
    return torch.where(same, (w1 + w2) * m_left * m_right / den, torch.zeros_like(m_left))


def hermite(y0, y1, d0, d1, h, t):
    """Cubic Hermite on a cell of width ``h`` at fraction ``t`` in [0, 1]."""
    t2 = t * t
    t3 = t2 * t
    return (
        (2 * t3 - 3 * t2 + 1) * y0
        + (t3 - 2 * t2 + t) * h * d0
        + (-2 * t3 + 3 * t2) * y1
        + (t3 - t2) * h * d1
    )


@dataclasses.dataclass
class PchipVFunction(CoreValueFunction):
    """Tensor-product (successive) PCHIP of core values; see the module docstring."""

    representation = "pchip"

    def _setup(self) -> None:
        # per dimension, core positions padded so that index lo + 0..3 is the stencil of
        # cell lo: periodic dims wrap one turn, others get dummy ends (their slopes are 0)
        self._ext = []
        for c, per in zip(self.cores, self.periodic, strict=True):
            if per:
                self._ext.append(torch.cat([c[-1:] - TWO_PI, c, c[:2] + TWO_PI]))
            else:
                self._ext.append(torch.cat([c[:1] - 1.0, c, c[-1:] + 1.0]))
        self._cell_slopes = self._last_axis_cell_slopes()

    def _last_axis_cell_slopes(self) -> torch.Tensor:
        """The first (last-axis) stage's end slopes of every cell, ``(num_cores, 2)``.

        Row ``i * K + lo`` holds the slopes at both ends of cell ``lo`` of line ``i``. They
        depend on the data only, so they are computed once instead of at every point, by
        the same formula on the same numbers (the cell's own widths): the same bits.
        """
        k, ext, per = self.shape[-1], self._ext[-1], self.periodic[-1]
        v = self.values.view(-1, k)
        cells = torch.arange(k if per else k - 1)
        stencil = cells[:, None] + OFFSETS
        idx = stencil % k if per else stencil.clamp(0, k - 1)
        pos = ext[stencil + 1]
        h0, h1, h2 = (pos[:, i + 1] - pos[:, i] for i in range(3))
        y0, y1, y2, y3 = (v[:, idx[:, i]] for i in range(4))
        m0, m1, m2 = (y1 - y0) / h0, (y2 - y1) / h1, (y3 - y2) / h2
        slopes = torch.zeros(v.shape[0], k, 2, dtype=v.dtype)
        slopes[:, : len(cells), 0] = fritsch_butland(m0, m1, h0, h1)
        slopes[:, : len(cells), 1] = fritsch_butland(m1, m2, h1, h2)
        if not per:  # slope 0 at the end cores
            slopes[:, 0, 0] = 0.0
            slopes[:, k - 2, 1] = 0.0
        return slopes.reshape(-1, 2)

    def _dim_stencil(self, x: torch.Tensor, d: int):
        """Stencil core indices ``(B, 4)``, widths ``(B, 3)``, end flags, fraction t ``(B,)``."""
        c, k = self.cores[d].to(x.dtype), self.shape[d]
        ext = self._ext[d].to(x.dtype)
        if self.periodic[d]:
            xd = wrap(x)
            xd = torch.where(xd < c[0], xd + TWO_PI, xd)
            lo = (torch.searchsorted(c, xd.detach(), right=True) - 1).clamp(0, k - 1)
            idx = (lo[:, None] + OFFSETS) % k
            lo_end = hi_end = torch.zeros_like(lo, dtype=torch.bool)
        else:
            xd = torch.clamp(x, c[0], c[-1])
            lo = (torch.searchsorted(c, xd.detach(), right=True) - 1).clamp(0, k - 2)
            idx = (lo[:, None] + OFFSETS).clamp(0, k - 1)
            lo_end, hi_end = lo == 0, lo == k - 2
        pos = ext[lo[:, None] + OFFSETS + 1]  # (B, 4)
        widths = pos[:, 1:] - pos[:, :-1]
        t = ((xd - pos[:, 1]) / widths[:, 1]).clamp(0.0, 1.0)
        return idx, widths, lo_end, hi_end, t

    def _evaluate(self, x: torch.Tensor) -> torch.Tensor:
        b, n = x.shape
        k = self.shape[-1]
        line = torch.zeros(b, *([1] * (n - 1)), dtype=torch.long)  # flat index of the line
        stencils = []
        for d in range(n):
            idx, widths, lo_end, hi_end, t = self._dim_stencil(x[:, d], d)
            if d < n - 1:
                shape = [b] + [1] * (n - 1)
                shape[d + 1] = 4
                line = line + (idx * (self._strides[d] // k)).view(shape)
            stencils.append((idx, widths, lo_end, hi_end, t))
        # the first stage (last axis): the cell's two end values and its precomputed slopes
        idx, widths, _, _, t = stencils[-1]
        bshape = [b] + [1] * (n - 1)
        row = (line * k).unsqueeze(-1)
        ends = (row + idx[:, 1:3].view(*bshape, 2)).reshape(-1)
        y1, y2 = self.values.to(x.dtype).index_select(0, ends).view(*line.shape, 2).unbind(-1)
        cell = (line * k + idx[:, 1].view(bshape)).reshape(-1)
        slopes = self._cell_slopes.to(x.dtype).index_select(0, cell)
        d1, d2 = slopes.view(*line.shape, 2).unbind(-1)
        vals = hermite(y1, y2, d1, d2, widths[:, 1].view(bshape), t.view(bshape))
        for d in range(n - 2, -1, -1):  # then the other axes, last first
            _, widths, lo_end, hi_end, t = stencils[d]
            bshape = [b] + [1] * d  # broadcast per-point quantities over the remaining axes
            h0, h1, h2 = (widths[:, i].view(bshape) for i in range(3))
            y0, y1, y2, y3 = vals.unbind(-1)
            m0, m1, m2 = (y1 - y0) / h0, (y2 - y1) / h1, (y3 - y2) / h2
            d1 = fritsch_butland(m0, m1, h0, h1)
            d2 = fritsch_butland(m1, m2, h1, h2)
            d1 = torch.where(lo_end.view(bshape), torch.zeros_like(d1), d1)
            d2 = torch.where(hi_end.view(bshape), torch.zeros_like(d2), d2)
            vals = hermite(y1, y2, d1, d2, h1, t.view(bshape))
        return vals

    def compiled_interpolant(self) -> PchipKernel | None:
        """This V_hat by the compiled kernel (the fused objective's), if it has the dimensions."""
        return PchipKernel(self) if self.ndim <= PchipKernel.MAX_DIM else None


class PchipKernel:
    """:meth:`PchipVFunction._evaluate` by the compiled kernel (``pdtorch_pchip`` in
    ``pdtorch/kernels/fused.cpp``): the same operations in the same order, so the same values
    bit for bit, and with ``gradient`` also dV/dx by forward-mode tangents (autograd's
    conventions at the clamps and where()s; the sums of the chain rule in another order)."""

    MAX_DIM = 4  # the kernel's gradient is instantiated for n <= 4

    def __init__(self, vf: PchipVFunction):
        cores = [c.to(DTYPE) for c in vf.cores]
        ext = [e.to(DTYPE) for e in vf._ext]

        def offsets(parts):
            return torch.tensor([sum(p.numel() for p in parts[:d]) for d in range(len(parts))])

        self.n = len(cores)
        self.shape = torch.tensor(vf.shape, dtype=torch.int64)
        self.core_offsets, self.cores = offsets(cores), torch.cat(cores).contiguous()
        self.ext_offsets, self.ext = offsets(ext), torch.cat(ext).contiguous()
        self.periodic = torch.tensor(vf.periodic, dtype=torch.uint8)
        self.values = vf.values.detach().to(DTYPE).contiguous()
        self.cell_slopes = vf._cell_slopes.detach().to(DTYPE).contiguous()

    def __call__(
        self, x: torch.Tensor, *, gradient: bool
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Values ``(B,)`` at states ``x`` ``(B, n)`` and, with ``gradient``, dV/dx ``(B, n)``."""
        tables = (
            self.shape,
            self.core_offsets,
            self.cores,
            self.ext_offsets,
            self.ext,
            self.periodic,
            self.values,
            self.cell_slopes,
        )
        return kernels.interpolate("pdtorch_pchip", tables, x, gradient=gradient)


@dataclasses.dataclass(frozen=True)
class Pchip(Representation):
    """The PCHIP interpolant of the multilinear V-function's core values (no new V-iteration)."""

    name = "pchip"
    value_type = PchipVFunction

    def build(self, base: VFunction, *, progress: bool = False) -> PchipVFunction:
        return self.on_cores(base)
