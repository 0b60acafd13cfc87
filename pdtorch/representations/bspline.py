"""``bspline``: fuzzy V-iteration whose memberships are quadratic B-splines over the cores.

Per state dimension, core ``k`` owns the quadratic B-spline with knots at the midpoints
``mu_{k-2}, mu_{k-1}, mu_k, mu_{k+1}`` of neighbouring cores (``mu_j = (c_j + c_{j+1}) / 2``),
so non-uniform grids keep their density. A state has 3 non-zero memberships per
dimension (those of its nearest core and the two neighbours), 3^n in all; they are
non-negative and sum to 1, so the fuzzy Bellman operator with these memberships is an
averager and still a gamma-contraction. ``V_hat = sum_k phi_k(x) V_k`` is C1 everywhere
(the B-splines are) and, being a positive linear combination of the core values, keeps
any monotonicity the values have along an axis; it does not interpolate them.

Ends: a periodic dimension wraps. A non-periodic one is mirrored at its end cores (ghost
cores ``2 c_0 - c_j`` carrying ``V_j``), so ``V_hat`` is symmetric about ``c_0``, its
slope there is 0 and the constant extension beyond the box (states are clamped, like the
fuzzy partition saturates) is C1.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from typing import ClassVar

import torch

from .. import kernels
from ..fuzzy import TensorPartition
from ..sampling import append_dense_columns, sample_dense_core_actions, sample_dense_transitions
from ..systems.base import DTYPE
from ..vfunction import VFunction
from ..viteration import check_parameters, fuzzy_v_iteration
from .base import TWO_PI, CoreValueFunction, Representation, base_info, wrap

log = logging.getLogger("pdtorch.representations.bspline")

_PAD = 3  # ghost cores on each side of a dimension


def _extended(c: torch.Tensor, periodic: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """Cores with ``_PAD`` ghosts per side and, per extended index, the core it carries."""
    k = c.numel()
    i = torch.arange(-_PAD, k + _PAD)
    if periodic:
        fold = i % k
        pos = c[fold] + TWO_PI * torch.div(i, k, rounding_mode="floor").to(c.dtype)
    else:
        # mirror about the end cores: i < 0 carries -i, i > k-1 carries 2(k-1) - i
        fold = torch.where(i < 0, -i, torch.where(i > k - 1, 2 * (k - 1) - i, i))
        if int(fold.max()) >= k or int(fold.min()) < 0:
            raise ValueError(f"a non-periodic B-spline dimension needs >= {_PAD + 1} cores")
        pos = torch.where(
            i < 0, 2 * c[0] - c[fold], torch.where(i > k - 1, 2 * c[-1] - c[fold], c[fold])
        )
    return pos, fold


class BSplinePartition(TensorPartition):
    """Quadratic B-spline memberships on the tensor grid of per-dimension ``cores``.

    Same interface as :class:`~pdtorch.fuzzy.FuzzyPartition` where sampling and
    V-iteration use it (``memberships``, ``interpolate``, ``core_states``,
    ``num_memberships``, ``ndim``, ``shape``, ``num_cores``). A state has ``3^n``
    memberships; an index may repeat at a mirrored end (its weights add up, as the sparse
    sweep does).
    """

    support = 3

    def __init__(self, cores: Sequence[torch.Tensor], periodic: Sequence[bool]):
        super().__init__(cores, periodic, min_cores=_PAD + 1)
        self._tables = []
        for c, per in zip(self.cores, self.periodic, strict=True):
            pos, fold = _extended(c, per)
            self._tables.append((pos, (pos[1:] + pos[:-1]) / 2, fold))

    def _dim_weights(self, x: torch.Tensor, d: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Core indices ``(3, B)`` and B-spline weights ``(3, B)`` along dimension ``d``."""
        e, w = self._block(x, d)
        fold = self._tables[d][2]
        return torch.stack([fold.index_select(0, e + s) for s in (-1, 0, 1)]), w

    def _block(self, x: torch.Tensor, d: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Padded index of the nearest core ``(B,)`` and the weights ``(3, B)`` of it and its
        two neighbours along dimension ``d``."""
        pos, mids, fold = self._tables[d]
        pos, mids = pos.to(x.dtype), mids.to(x.dtype)
        c, k = self.cores[d], self.shape[d]
        if self.periodic[d]:
            xd = wrap(x)
            xd = torch.where(xd < float(c[0]), xd + TWO_PI, xd)
        else:
            xd = torch.clamp(x, float(c[0]), float(c[-1]))
        # mids[e] lies between extended cores e and e+1; the nearest core j (extended index
        # e = j + _PAD) has mids[e-1] <= x < mids[e]
        e = torch.searchsorted(mids, xd.detach(), right=True)
        e = e.clamp(_PAD, k - 1 + _PAD + (1 if self.periodic[d] else 0))
        a, b, cc, dd = (mids.index_select(0, e + s) for s in (-2, -1, 0, 1))
        n1a = (cc - xd) / (cc - b)
        n1b = (xd - b) / (cc - b)
        w = torch.stack(
            [
                (cc - xd) / (cc - a) * n1a,
                (xd - a) / (cc - a) * n1a + (dd - xd) / (dd - b) * n1b,
                (xd - b) / (dd - b) * n1b,
            ]
        ).clamp_min(0.0)  # rounding at a knot: tiny negatives
        return e, w


@dataclasses.dataclass
class BSplineVFunction(CoreValueFunction):
    """``V_hat(x) = sum_k phi_k(x) values[k]`` with quadratic B-spline memberships."""

    representation = "bspline"
    chunk_size: int = 1 << 15  # bounds the 3^n memberships per point

    def make_grid(self, cores, periodic) -> BSplinePartition:
        return BSplinePartition(cores, periodic)

    def _evaluate(self, x: torch.Tensor) -> torch.Tensor:
        return self.grid.interpolate(self.values, x)

    def compiled_interpolant(self) -> BSplineKernel | None:
        """This V_hat by the compiled kernel (the fused objective's), if it has the dimensions."""
        return BSplineKernel(self) if self.ndim <= BSplineKernel.MAX_DIM else None


class BSplineKernel:
    """:meth:`BSplinePartition.interpolate` by the compiled kernel (``pdtorch_bspline`` in
    ``pdtorch/kernels/fused.cpp``): the same weights and corner products in the same order,
    the 3^n terms summed in row order (within 1e-13 of torch's sum, tested), and with
    ``gradient`` also dV/dx by forward-mode tangents."""

    MAX_DIM = 4  # the kernel's gradient is instantiated for n <= 4

    def __init__(self, vf: BSplineVFunction):
        part = vf.grid
        mids, fold = [], []
        for pos_mids_fold in part._tables:
            pos, m, f = pos_mids_fold
            mids.append(torch.cat([m.to(DTYPE), torch.tensor([math.inf], dtype=DTYPE)]))
            fold.append(f.to(torch.int64))  # one longer than mids: padded to the same length
        self.n = part.ndim
        self.shape = torch.tensor(part.shape, dtype=torch.int64)
        self.first = torch.tensor([float(c[0]) for c in part.cores], dtype=DTYPE)
        self.last = torch.tensor([float(c[-1]) for c in part.cores], dtype=DTYPE)
        self.offsets = torch.tensor([sum(f.numel() for f in fold[:d]) for d in range(self.n)])
        self.mids = torch.cat(mids).contiguous()
        self.fold = torch.cat(fold).contiguous()
        self.periodic = torch.tensor(part.periodic, dtype=torch.uint8)
        self.values = vf.values.detach().to(DTYPE).contiguous()

    def __call__(
        self, x: torch.Tensor, *, gradient: bool
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Values ``(B,)`` at states ``x`` ``(B, n)`` and, with ``gradient``, dV/dx ``(B, n)``."""
        tables = (
            self.shape,
            self.first,
            self.last,
            self.offsets,
            self.mids,
            self.fold,
            self.periodic,
            self.values,
        )
        return kernels.interpolate("pdtorch_bspline", tables, x, gradient=gradient)


@dataclasses.dataclass(frozen=True)
class BSpline(Representation):
    """Own sampling (3^n memberships per next state) and V-iteration on the base's grid.

    ``epsilon`` (None: the base's) and ``max_iterations`` of the V-iteration, which
    starts from the base's core values (``warm_start``; the fixed point is the same).
    From an improved critic (:mod:`pdtorch.improvement`) the per-core actions it found
    join U at every core, as in its own iteration. ``layout``: ``dense`` (3^n stored
    memberships per pair, a CSR sweep) or ``lean`` (:mod:`.bspline_lean`: 1-D weights,
    the 3^n formed in the sweep; 9x less memory for n = 4, slower per sweep);
    ``algorithm``/``evaluation_sweeps`` as in :func:`pdtorch.viteration.fuzzy_v_iteration`.
    """

    name = "bspline"
    value_type = BSplineVFunction
    # imported inside build (layout "lean"): part of this class's code hash all the same
    code_modules: ClassVar[tuple[str, ...]] = ("pdtorch.representations.bspline_lean",)
    epsilon: float | None = None
    max_iterations: int = 10_000
    warm_start: bool = True
    chunk_size: int = 2048
    layout: str = "dense"
    algorithm: str = "plain"
    evaluation_sweeps: int = 40

    def __post_init__(self):
        if self.layout not in ("dense", "lean"):
            raise ValueError(f"layout must be 'dense' or 'lean', got {self.layout!r}")
        check_parameters(0.5, 1.0, 1, self.algorithm, self.evaluation_sweeps)
        if self.epsilon is not None and not self.epsilon > 0:
            raise ValueError(f"epsilon must be > 0 or null (the base's), got {self.epsilon}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {self.max_iterations}")
        if self.chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {self.chunk_size}")

    def build(self, base: VFunction, *, progress: bool = False) -> BSplineVFunction:
        partition = BSplinePartition(base.partition.cores, base.partition.periodic)
        start = time.perf_counter()
        core_actions = base.info.get("core_actions")  # an improved critic's: they join U
        if self.layout == "lean":
            from .bspline_lean import append_lean_columns, sample_lean_bspline_transitions

            transitions = sample_lean_bspline_transitions(
                base.system, partition, base.actions, chunk_size=self.chunk_size
            )
            if core_actions is not None:
                extra = sample_lean_bspline_transitions(base.system, partition, core_actions)
                transitions = append_lean_columns(transitions, extra)
        else:
            transitions = sample_dense_transitions(
                base.system, partition, base.actions, chunk_size=self.chunk_size, progress=progress
            )
            if core_actions is not None:
                extra = sample_dense_core_actions(base.system, partition, core_actions)
                transitions = append_dense_columns(transitions, extra)
        sampling_time = time.perf_counter() - start
        epsilon = float(base.epsilon if self.epsilon is None else self.epsilon)
        result = fuzzy_v_iteration(
            transitions,
            float(base.gamma),
            epsilon,
            max_iterations=self.max_iterations,
            initial=base.values.clone() if self.warm_start else None,
            progress=progress,
            algorithm=self.algorithm,
            evaluation_sweeps=self.evaluation_sweeps,
        )
        info = {
            **base_info(base),
            "epsilon": epsilon,
            "iterations": result.iterations,
            "residuals": [float(r) for r in result.residuals],
            "converged": bool(result.converged),
            "transition_bytes": transitions.nbytes(),
        }
        # timings go to the log, not into the artifact: its bytes depend on its content only
        log.info(
            "B-spline memberships sampled in %.2f s, V-iterated in %.2f s",
            sampling_time,
            result.wall_time,
        )
        return BSplineVFunction(
            system=base.system,
            cores=base.partition.cores,
            periodic=base.partition.periodic,
            values=result.values,
            actions=base.actions.clone(),
            gamma=float(base.gamma),
            params=self.params(),
            info=info,
            config_hash=base.config_hash,
        )
