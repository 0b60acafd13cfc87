"""Fuzzy partition of the state space: triangular membership functions on a grid of cores.

Per state dimension a strictly increasing vector of cores; the membership of a state
in core ``k`` is the product over dimensions of 1-D triangles (hat functions). Beyond
the end cores a non-periodic dimension saturates; a periodic (angle) dimension covers
[-pi, pi) and its last cell wraps around to the first core. The memberships are a
partition of unity and interpolate multilinearly; a state has at most 2^n non-zero
memberships, which :meth:`FuzzyPartition.memberships` returns as (indices, weights).
Core indices are in C order over the grid (last dimension fastest).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from .systems.base import DTYPE, wrap_angle

TWO_PI = 2 * math.pi


def make_cores(
    low: float,
    high: float,
    count: int,
    *,
    center: float | None = None,
    exponent: float = 1.0,
    periodic: bool = False,
) -> torch.Tensor:
    """Cores on [low, high] (periodic: [-pi, pi)), denser near ``center`` for exponent > 1.

    Uniform points s on [-1, 1] are mapped to ``sign(s) |s|^exponent`` and scaled to
    [low, center] on the left and [center, high] on the right, so ``center`` is always a
    core. A non-periodic dimension needs an odd ``count`` when a center is given; a
    periodic one an even ``count`` (its grid excludes ``high``, the image of ``low``).
    """
    if isinstance(count, bool) or int(count) != count:
        raise ValueError(f"the core count must be an integer, got count={count!r}")
    count = int(count)
    if count < 2:
        raise ValueError(f"a grid dimension needs at least 2 cores, got count={count}")
    if not (math.isfinite(low) and math.isfinite(high) and high > low):
        raise ValueError(f"grid bounds must be finite with low < high, got low={low}, high={high}")
    if not (math.isfinite(exponent) and exponent >= 1.0):
        raise ValueError(
            f"exponent must be finite and >= 1 (densify toward the center), got {exponent}"
        )
    if periodic:
        if (low, high) != (-math.pi, math.pi):
            raise ValueError(f"a periodic dimension spans [-pi, pi), got [{low}, {high})")
        if count % 2:
            raise ValueError(f"a periodic dimension needs an even core count, got {count}")
        # (i - h) / h with integer h: exactly -1 at i = 0 and exactly 0 at the center index
        half = count // 2
        s = (torch.arange(count, dtype=DTYPE) - half) / half
        center = 0.0 if center is None else center
    else:
        if center is None:
            if exponent != 1.0:
                raise ValueError("a non-uniform grid (exponent > 1) needs a center")
            # not torch.linspace: its midpoint of a symmetric range can be 4e-16 instead of 0
            frac = torch.arange(count, dtype=DTYPE) / (count - 1)
            cores = low + (high - low) * frac
            cores[-1] = high
            return cores
        if count % 2 == 0:
            raise ValueError(f"a grid centred on {center} needs an odd core count, got {count}")
        half = (count - 1) // 2
        s = (torch.arange(count, dtype=DTYPE) - half) / half  # exact -1, 0, 1
    # A center on a bound would collapse half of the cores onto it.
    lo_ok = low <= center if periodic else low < center
    if not (lo_ok and center < high):
        side = "[" if periodic else "("
        raise ValueError(f"center {center} must lie inside {side}{low}, {high})")
    warped = torch.sign(s) * s.abs() ** exponent
    cores = torch.where(
        warped < 0, center + warped * (center - low), center + warped * (high - center)
    )
    cores[0] = low  # exact end points despite rounding in the rescaling
    if not periodic:
        cores[-1] = high
    if not (cores[1:] > cores[:-1]).all():
        # a large exponent can push cores next to the center below float resolution
        raise ValueError(
            f"exponent {exponent} with {count} cores gives cores that are not strictly "
            f"increasing in float64 near center {center}; use a smaller exponent or count"
        )
    return cores


class CoreGrid:
    """The tensor grid of per-dimension ``cores`` (C order: the last dimension fastest).

    What every partition and every V-function on a grid shares: the checks of the cores
    (at least ``min_cores`` per dimension, finite, strictly increasing, periodic ones in
    [-pi, pi)), the grid's shape and strides, and its cores as states.
    """

    def __init__(
        self, cores: Sequence[torch.Tensor], periodic: Sequence[bool], *, min_cores: int = 2
    ):
        if len(cores) != len(periodic):
            raise ValueError(f"{len(cores)} core vectors but {len(periodic)} periodic flags")
        self.cores = [torch.as_tensor(c, dtype=DTYPE).flatten() for c in cores]
        self.periodic = tuple(bool(p) for p in periodic)
        for d, (c, per) in enumerate(zip(self.cores, self.periodic, strict=True)):
            if c.numel() < min_cores:
                raise ValueError(
                    f"dimension {d}: needs at least {min_cores} cores, got {c.numel()}"
                )
            if not torch.isfinite(c).all():
                raise ValueError(f"dimension {d}: cores must be finite, got {c.tolist()}")
            if not (c[1:] > c[:-1]).all():
                raise ValueError(
                    f"dimension {d}: cores must be strictly increasing, got {c.tolist()}"
                )
            if per and (c[0] < -math.pi or c[-1] >= math.pi):
                raise ValueError(
                    f"dimension {d} is periodic: cores must lie in [-pi, pi), "
                    f"got [{c[0].item()}, {c[-1].item()}]"
                )
        self.shape = tuple(c.numel() for c in self.cores)
        self.ndim = len(self.cores)
        self.num_cores = math.prod(self.shape)
        self.strides = [math.prod(self.shape[d + 1 :]) for d in range(self.ndim)]

    def core_states(self) -> torch.Tensor:
        """All cores as states, ``(num_cores, n)`` in C order."""
        mesh = torch.meshgrid(*self.cores, indexing="ij")
        return torch.stack([m.reshape(-1) for m in mesh], dim=1)

    def check_values(self, values: torch.Tensor) -> None:
        """Raise ``ValueError`` unless ``values`` holds one value per core ``(num_cores,)``."""
        if values.shape != (self.num_cores,):
            raise ValueError(
                f"values must have shape ({self.num_cores},), got {tuple(values.shape)}"
            )


class TensorPartition(CoreGrid):
    """Memberships that are products of 1-D memberships, ``support`` non-zero per dimension.

    A subclass gives :meth:`_dim_weights` (the 1-D core indices and weights along one
    dimension); the products over dimensions, the memberships and the interpolation are here.
    """

    support: int = 2

    @property
    def num_memberships(self) -> int:
        """Non-zero memberships a state can have (``support ** n``)."""
        return self.support**self.ndim

    def _dim_weights(self, x: torch.Tensor, d: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Core indices ``(support, B)`` (long) and weights ``(support, B)`` along ``d``."""
        raise NotImplementedError

    def _corners(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Core indices and memberships laid out ``(support^n, B)``: the fast layout for torch."""
        if x.ndim != 2 or x.shape[1] != self.ndim:
            raise ValueError(f"states must have shape (B, {self.ndim}), got {tuple(x.shape)}")
        b = x.shape[0]
        idx = torch.zeros(1, b, dtype=torch.long)
        w = torch.ones(1, b, dtype=x.dtype)
        # Grow the corners one dimension at a time (C order, dim 0 most significant):
        # s + s^2 + ... + s^n rows instead of n * s^n, each a contiguous run over the states.
        for d in range(self.ndim):  # loop over dimensions only, never over states
            di, dw = self._dim_weights(x[:, d], d)
            idx = (idx.unsqueeze(1) * self.shape[d] + di.unsqueeze(0)).view(-1, b)
            w = (w.unsqueeze(1) * dw.unsqueeze(0)).view(-1, b)
        return idx, w

    def memberships(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Core indices ``(B, s^n)`` (long) and memberships ``(B, s^n)`` of states ``x`` ``(B, n)``.

        Differentiable with respect to ``x`` (through the weights).
        """
        idx, w = self._corners(x)
        return idx.T.contiguous(), w.T.contiguous()

    def interpolate(self, values: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Value ``sum_k phi_k(x) values[k]`` at states ``x`` of shape ``(..., n)``."""
        self.check_values(values)
        lead = x.shape[:-1]
        idx, w = self._corners(x.reshape(-1, self.ndim))
        # index_select: ~8x faster than values[idx] for this gather (measured, torch 2.13 CPU)
        gathered = values.to(w.dtype).index_select(0, idx.view(-1)).view_as(idx)
        return (gathered * w).sum(0).reshape(lead)


class FuzzyPartition(TensorPartition):
    """Triangular fuzzy partition on the tensor grid of per-dimension ``cores``.

    ``periodic[d]`` marks angle dimensions; their cores must lie in [-pi, pi).
    """

    def __init__(self, cores: Sequence[torch.Tensor], periodic: Sequence[bool]):
        super().__init__(cores, periodic)
        # periodic dims get the first core repeated one turn up, closing the last cell
        self._ext = [
            torch.cat([c, c[:1] + TWO_PI]) if per else c
            for c, per in zip(self.cores, self.periodic, strict=True)
        ]

    def _dim_cell(self, x: torch.Tensor, d: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Lower core index, upper core index and fraction t in [0, 1] along dimension d."""
        ext = self._ext[d].to(x.dtype)
        k = self.shape[d]
        if self.periodic[d]:
            xd = wrap_angle(x)
            xd = torch.where(xd < ext[0], xd + TWO_PI, xd)
            lo = (torch.searchsorted(ext, xd.detach(), right=True) - 1).clamp(0, k - 1)
            hi = (lo + 1) % k
            left, right = ext.index_select(0, lo), ext.index_select(0, lo + 1)
        else:
            xd = torch.clamp(x, ext[0], ext[-1])
            lo = (torch.searchsorted(ext, xd.detach(), right=True) - 1).clamp(0, k - 2)
            hi = lo + 1
            left, right = ext.index_select(0, lo), ext.index_select(0, hi)
        t = ((xd - left) / (right - left)).clamp(0.0, 1.0)
        return lo, hi, t

    def cells(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per dimension the lower core index ``(n, B)`` (long) and the fraction ``(n, B)``.

        What :meth:`memberships` is made of (the same arithmetic): along dimension d a
        state lies between core ``lo[d]`` and the next one (periodic: core 0 after the
        last), with membership ``1 - t[d]`` in the lower and ``t[d]`` in the upper core.
        """
        if x.ndim != 2 or x.shape[1] != self.ndim:
            raise ValueError(f"states must have shape (B, {self.ndim}), got {tuple(x.shape)}")
        cells = [self._dim_cell(x[:, d], d) for d in range(self.ndim)]
        return torch.stack([c[0] for c in cells]), torch.stack([c[2] for c in cells])

    def _dim_weights(self, x: torch.Tensor, d: int) -> tuple[torch.Tensor, torch.Tensor]:
        lo, hi, t = self._dim_cell(x, d)
        return torch.stack([lo, hi]), torch.stack([1.0 - t, t])
