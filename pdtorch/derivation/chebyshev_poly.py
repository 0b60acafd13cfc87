"""Tensor-product Chebyshev interpolation on Chebyshev-Lobatto points, batched over states.

Conventions: action coordinates are mapped to ``ubar`` in [-1, 1] per dimension;
``T_0 = 1`` (the paper's ``T_0 = 0`` is a typo: with it the recurrence gives
``T_2 = 2 ubar^2`` and no constant term exists), ``T_1 = ubar``,
``T_{n+1} = 2 ubar T_n - T_{n-1}``. Degree ``d`` uses the ``d + 1`` Lobatto points
``cos(k pi / d)``, ``k = 0..d`` (descending from 1 to -1, so both bounds are nodes).

A batch of interpolants is a coefficient tensor ``(B, d_1 + 1, ..., d_m + 1)``; all
operations are small matrix products applied along one axis at a time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from .. import kernels


def lobatto_nodes(degree: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """The ``degree + 1`` Chebyshev-Lobatto points ``cos(k pi / degree)``, ``k = 0..degree``."""
    if degree < 1:
        raise ValueError(f"Chebyshev degree must be at least 1, got {degree}")
    k = torch.arange(degree + 1, dtype=dtype)
    nodes = torch.cos(k * math.pi / degree)
    nodes[0], nodes[-1] = 1.0, -1.0  # exact bounds, not 6e-17 off
    if degree % 2 == 0:
        nodes[degree // 2] = 0.0
    return nodes


def transform_matrix(degree: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """``(d + 1, d + 1)`` matrix C with ``coeffs = C @ values_at_lobatto_nodes`` (DCT-I).

    ``c_j = (2 / d) sum_k'' f_k cos(j k pi / d)``, where ``''`` halves the ``k = 0`` and
    ``k = d`` terms, and ``c_0``, ``c_d`` are halved as well: the unique polynomial of
    degree ``<= d`` through the ``d + 1`` nodes.
    """
    if degree < 1:
        raise ValueError(f"Chebyshev degree must be at least 1, got {degree}")
    j = torch.arange(degree + 1, dtype=dtype)
    c = (2.0 / degree) * torch.cos(torch.outer(j, j) * math.pi / degree)
    c[:, 0] *= 0.5
    c[:, -1] *= 0.5
    c[0, :] *= 0.5
    c[-1, :] *= 0.5
    return c


def basis(ubar: torch.Tensor, degree: int, derivative: int = 0) -> torch.Tensor:
    """``T_0..T_degree`` (or their 1st/2nd derivatives) at ``ubar``: ``(..., degree + 1)``.

    Derivatives by differentiating the recurrence: ``T'_{n+1} = 2 T_n + 2 u T'_n - T'_{n-1}``,
    ``T''_{n+1} = 4 T'_n + 2 u T''_n - T''_{n-1}``.
    """
    if derivative not in (0, 1, 2):
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")
    t = [torch.ones_like(ubar), ubar]
    dt = [torch.zeros_like(ubar), torch.ones_like(ubar)]
    ddt = [torch.zeros_like(ubar), torch.zeros_like(ubar)]
    two_u = 2 * ubar  # exact, and 2 * u * t is evaluated as (2 * u) * t: the same bits, fewer ops
    for n in range(1, degree):  # loop over the degree only
        t.append(two_u * t[n] - t[n - 1])
        if derivative >= 1:
            dt.append(2 * t[n] + two_u * dt[n] - dt[n - 1])
        if derivative == 2:
            ddt.append(4 * dt[n] + two_u * ddt[n] - ddt[n - 1])
    out = (t, dt, ddt)[derivative]
    return torch.stack(out[: degree + 1], dim=-1)


def _per_dimension(ubar: torch.Tensor, degrees: Sequence[int], stacked) -> list[torch.Tensor]:
    """``stacked(ubar, max degree)`` once for all dimensions (one recurrence on the whole
    ``(..., m)`` tensor instead of one per dimension), then each dimension's slice."""
    full = stacked(ubar, max(degrees))  # (..., m, [3,] J_max)
    return [full.select(ubar.ndim - 1, i)[..., : d + 1] for i, d in enumerate(degrees)]


def _apply_along(tensor: torch.Tensor, matrix: torch.Tensor, axis: int) -> torch.Tensor:
    """Multiply ``matrix`` ``(P, J)`` into axis ``axis`` (of length J) of ``tensor``."""
    moved = tensor.movedim(axis, -1)
    return (moved @ matrix.T).movedim(-1, axis)


def degrees_of(coeffs: torch.Tensor) -> list[int]:
    """Per-dimension degrees of a coefficient tensor ``(B, d_1 + 1, ...)``."""
    return [s - 1 for s in coeffs.shape[1:]]


def node_grid(degrees: Sequence[int], dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """The tensor grid of Lobatto nodes, ``(prod(d_i + 1), m)``, last dimension fastest."""
    axes = [lobatto_nodes(d, dtype) for d in degrees]
    mesh = torch.meshgrid(*axes, indexing="ij")
    return torch.stack([g.reshape(-1) for g in mesh], dim=1)


def coefficients(values: torch.Tensor) -> torch.Tensor:
    """Chebyshev coefficients from values ``(B, d_1 + 1, ..., d_m + 1)`` at the node grid."""
    coeffs = values
    for i, d in enumerate(degrees_of(values)):
        coeffs = _apply_along(coeffs, transform_matrix(d, values.dtype), i + 1)
    return coeffs


def evaluate_grid(coeffs: torch.Tensor, axes: Sequence[torch.Tensor]) -> torch.Tensor:
    """The interpolants on the tensor grid of ``axes`` (1-D ubar points): ``(B, len(a_1), ...)``."""
    out = coeffs
    for i, (d, a) in enumerate(zip(degrees_of(coeffs), axes, strict=True)):
        out = _apply_along(out, basis(a.to(coeffs.dtype), d), i + 1)
    return out


def evaluate(coeffs: torch.Tensor, ubar: torch.Tensor) -> torch.Tensor:
    """The interpolants at per-state points ``ubar`` ``(B, K, m)``: ``(B, K)``, differentiable."""
    degrees = degrees_of(coeffs)
    if ubar.shape[-1] != len(degrees) or ubar.shape[0] != coeffs.shape[0]:
        raise ValueError(
            f"points must have shape ({coeffs.shape[0]}, K, {len(degrees)}), "
            f"got {tuple(ubar.shape)}"
        )
    # contract one dimension at a time: (B, J1, ..., Jm) -> (B, K, J2, ..., Jm) -> ... -> (B, K)
    bases = _per_dimension(ubar, degrees, basis)
    out = torch.einsum("bj...,bkj->bk...", coeffs, bases[0])
    for ti in bases[1:]:
        out = torch.einsum("bkj...,bkj->bk...", out, ti)
    return out


def basis_stack(ubar: torch.Tensor, degree: int) -> torch.Tensor:
    """``T``, ``T'`` and ``T''`` at ``ubar`` stacked: ``(..., 3, degree + 1)``."""
    t = [torch.ones_like(ubar), ubar]
    dt = [torch.zeros_like(ubar), torch.ones_like(ubar)]
    ddt = [torch.zeros_like(ubar), torch.zeros_like(ubar)]
    two_u = 2 * ubar  # as in basis(): the same bits, fewer ops
    for n in range(1, degree):  # loop over the degree only
        t.append(two_u * t[n] - t[n - 1])
        dt.append(2 * t[n] + two_u * dt[n] - dt[n - 1])
        ddt.append(4 * dt[n] + two_u * ddt[n] - ddt[n - 1])
    return torch.stack([torch.stack(a[: degree + 1], dim=-1) for a in (t, dt, ddt)], dim=-2)


def derivatives(coeffs: torch.Tensor, ubar: torch.Tensor) -> torch.Tensor:
    """All partial derivatives of order <= 2 per dimension: ``(B, K, 3, ..., 3)``.

    Entry ``[b, k, o_1, ..., o_m]`` is ``d^{o_1} ... d^{o_m} p / du_1^{o_1} ... du_m^{o_m}``
    at ``ubar[b, k]`` (in ubar units), from the differentiated recurrence: one contraction
    per dimension, like :func:`evaluate`.
    """
    degrees = degrees_of(coeffs)
    stacks = _per_dimension(ubar, degrees, basis_stack)  # each (B, K, 3, J_i)
    out = torch.einsum("bj...,bkoj->bko...", coeffs, stacks[0])
    for i in range(1, len(degrees)):
        bi = stacks[i]
        # out: (B, K, 3^i as o..., J_i, ...) -> contract J_i, append a new order axis
        out = out.movedim(2 + i, -1)  # (B, K, o_1..o_i, rest..., J_i)
        out = torch.einsum("bk...j,bkpj->bk...p", out, bi)  # (B, K, o_1..o_i, rest..., p)
        out = out.movedim(-1, 2 + i)
    return out


def gradient_hessian_analytic(
    coeffs: torch.Tensor, ubar: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Value, gradient ``(B, K, m)`` and Hessian ``(B, K, m, m)`` from :func:`derivatives`."""
    m = ubar.shape[-1]
    d = derivatives(coeffs, ubar)
    b, k = d.shape[:2]
    flat = d.reshape(b, k, -1)

    def at(orders: list[int]) -> torch.Tensor:
        idx = 0
        for o in orders:
            idx = idx * 3 + o
        return flat[..., idx]

    zero = [0] * m
    grad = torch.stack([at([1 if j == i else 0 for j in range(m)]) for i in range(m)], dim=-1)
    rows = []
    for i in range(m):
        row = []
        for j in range(m):
            orders = list(zero)
            orders[i] += 1
            orders[j] += 1
            row.append(at(orders))
        rows.append(torch.stack(row, dim=-1))
    return at(zero), grad, torch.stack(rows, dim=-2)


def gradient_hessian(
    coeffs: torch.Tensor, ubar: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Value ``(B, K)``, gradient ``(B, K, m)`` and Hessian ``(B, K, m, m)`` by torch.autograd.

    Each point's value depends only on its own coordinates, so gradients of the summed
    values are the per-point gradients; the Hessian takes one more backward per dimension.
    """
    m = ubar.shape[-1]
    with torch.enable_grad():
        u = ubar.detach().clone().requires_grad_(True)
        p = evaluate(coeffs.detach(), u)
        (g,) = torch.autograd.grad(p.sum(), u, create_graph=True)
        rows = []
        for i in range(m):  # loop over action dimensions
            if g.requires_grad:
                (h,) = torch.autograd.grad(
                    g[..., i].sum(), u, retain_graph=True, allow_unused=True, materialize_grads=True
                )
            else:  # an affine polynomial: g does not depend on u
                h = torch.zeros_like(u)
            rows.append(h)
    return p.detach(), g.detach(), torch.stack(rows, dim=-2).detach()


def _local_maxima(values: torch.Tensor) -> torch.Tensor:
    """Mask of grid points ``(B, G_1, ..., G_m)`` that are >= all their 3^m - 1 grid neighbours.

    The 3x...x3 window maximum is separable: a 3-point running max along each axis in turn.
    """
    pooled = values
    for axis in range(1, values.ndim):  # loop over action dimensions
        n = pooled.shape[axis]
        if n < 2:
            continue
        left = pooled.narrow(axis, 0, n - 1)
        right = pooled.narrow(axis, 1, n - 1)
        pair = torch.maximum(left, right)  # max of points i, i+1
        first = pooled.narrow(axis, 0, 1)
        last = pooled.narrow(axis, n - 1, 1)
        # window max of i-1, i, i+1 = max(pair[i-1], pair[i]) inside, pairs at the ends
        inner = torch.maximum(pair.narrow(axis, 0, n - 2), pair.narrow(axis, 1, n - 2))
        pooled = torch.cat(
            [
                torch.maximum(first, pair.narrow(axis, 0, 1)),
                inner,
                torch.maximum(last, pair.narrow(axis, n - 2, 1)),
            ],
            dim=axis,
        )
    return values >= pooled


def default_grid(m: int) -> int:
    """Points per dimension of the dense start grid: 201, 41^2 and 15^3 points for m = 1, 2, 3."""
    return {1: 201, 2: 41, 3: 15}.get(m, 7)


def maximise(
    coeffs: torch.Tensor,
    *,
    grid: int = 0,
    starts: int = 4,
    steps: int = 25,
    line_search: int = 16,
    extra_starts: torch.Tensor | None = None,
    autograd: bool = False,
    compiled: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Maximise each interpolant over [-1, 1]^m without model calls: (ubar (B, m), value (B,)).

    1. Evaluate on a dense tensor grid (``grid`` points per dimension, 0 = auto) and take
       the ``starts`` best local maxima of the grid as starting points (plus
       ``extra_starts`` ``(B, S, m)``, e.g. the best sampled node).
    2. Refine every start by ``steps`` projected Newton iterations inside the box: the
       Newton step on the free coordinates when the free Hessian is negative definite,
       a projected gradient step otherwise; both with a batched backtracking line search
       (``line_search`` halvings tried at once), accepting only improvements, so the
       refined value never falls below the start's. Gradient and Hessian come from
       differentiating the recurrence (default) or, with ``autograd``, from torch.autograd;
       the two agree to 1e-9 (tested) and the analytic one was 4-14x faster here. With
       ``compiled`` both steps run in the compiled kernels (:func:`_grid_starts_compiled`,
       :func:`_refine_compiled`), one scalar loop per state or start.
    """
    b = coeffs.shape[0]
    m = len(degrees_of(coeffs))
    dtype = coeffs.dtype
    g_pts = grid or default_grid(m)
    axis = torch.linspace(-1.0, 1.0, g_pts, dtype=dtype)
    k = min(starts, g_pts**m)
    compiled = compiled and not autograd and dtype == torch.float64
    u = (_grid_starts_compiled if compiled else _grid_starts)(coeffs, axis, k)  # (B, k, m)
    if extra_starts is not None:
        u = torch.cat([u, extra_starts.to(dtype)], dim=1)
    # Newton: full step and halvings; gradient: from the box width down to ~1e-5 of it
    ts_newton = 0.5 ** torch.arange(8, dtype=dtype)
    ts_grad = 2.0 * 0.5 ** torch.arange(line_search, dtype=dtype)
    if compiled:
        u, p = _refine_compiled(coeffs, u, steps, ts_newton, ts_grad)
    else:
        u, p = _refine(coeffs, u, steps, ts_newton, ts_grad, autograd)
    best, arg = p.max(dim=1)
    return u[torch.arange(b), arg], best


def _grid_starts(coeffs: torch.Tensor, axis: torch.Tensor, k: int) -> torch.Tensor:
    """The ``k`` best local maxima of the interpolants on the grid of ``axis``: ``(B, k, m)``."""
    b, m, g_pts = coeffs.shape[0], coeffs.ndim - 1, axis.numel()
    dense = evaluate_grid(coeffs, [axis] * m)  # (B, G, ..., G)
    masked = torch.where(_local_maxima(dense), dense, torch.full_like(dense, -math.inf))
    flat = masked.reshape(b, -1)
    top_val, top_idx = flat.topk(k, dim=1)
    # unravel flat grid indices (last dimension fastest) into ubar coordinates
    coords = []
    rem = top_idx
    for _ in range(m):
        coords.append(axis[rem % g_pts])
        rem = rem // g_pts
    # a start may be a -inf placeholder when there are fewer local maxima than k: it is
    # still a valid point in the box, its polynomial value is recomputed by the refinement.
    return torch.stack(coords[::-1], dim=-1)


def _grid_starts_compiled(coeffs: torch.Tensor, axis: torch.Tensor, k: int) -> torch.Tensor:
    """:func:`_grid_starts` by the compiled kernel: the grid's values summed in another order,
    ties between equal maxima (and the placeholders) by the lowest flat index."""
    b, m = coeffs.shape[0], coeffs.ndim - 1
    coeffs = coeffs.detach().contiguous()
    axis = axis.contiguous()
    degrees = torch.tensor(degrees_of(coeffs), dtype=torch.int32)
    u = torch.empty(b, k, m, dtype=torch.float64)
    ptr = kernels.pointer
    status = kernels.library().pdtorch_chebyshev_starts(
        b, m, ptr(degrees), ptr(coeffs), axis.numel(), ptr(axis), k, ptr(u)
    )
    if status != 0:
        raise ValueError(f"the Chebyshev kernel rejected degrees {degrees.tolist()} (m = {m})")
    return u


def _refine(
    coeffs: torch.Tensor,
    u: torch.Tensor,
    steps: int,
    ts_newton: torch.Tensor,
    ts_grad: torch.Tensor,
    autograd: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The projected Newton iterations of :func:`maximise` in torch ops: (u, p) ``(B, S[, m])``."""
    b, s, m = u.shape
    dtype = coeffs.dtype
    p = evaluate(coeffs, u)
    eye = torch.eye(m, dtype=dtype)
    n_cand = ts_newton.numel() + ts_grad.numel()
    for _ in range(steps):  # loop over iterations
        _, g, h = (gradient_hessian if autograd else gradient_hessian_analytic)(coeffs, u)
        at_low, at_high = u <= -1.0, u >= 1.0
        free = ~((at_low & (g < 0)) | (at_high & (g > 0)))
        gf = torch.where(free, g, torch.zeros_like(g))
        ff = free.unsqueeze(-1) & free.unsqueeze(-2)
        neg_h = torch.where(ff, -h, eye.expand_as(h))
        chol, info = torch.linalg.cholesky_ex(neg_h)
        newton_ok = info == 0
        safe = torch.where(newton_ok[..., None, None], chol, eye.expand_as(h))
        newton = torch.cholesky_solve(gf.unsqueeze(-1), safe).squeeze(-1)
        newton = torch.where(newton_ok[..., None], newton, torch.zeros_like(newton))
        # gradient direction of unit length, so the step lengths are in box units
        norm = gf.norm(dim=-1, keepdim=True)
        grad_dir = torch.where(norm > 0, gf / norm.clamp_min(1e-300), torch.zeros_like(gf))
        cand = torch.cat(
            [
                u[:, :, None, :] + ts_newton[:, None] * newton[:, :, None, :],
                u[:, :, None, :] + ts_grad[:, None] * grad_dir[:, :, None, :],
            ],
            dim=2,
        ).clamp(-1.0, 1.0)  # (B, S, n_cand, m): the projection onto the box
        pc = evaluate(coeffs, cand.reshape(b, s * n_cand, m)).view(b, s, n_cand)
        best_pc, arg = pc.max(dim=2)
        gain = best_pc - p
        better = gain > 0
        if not bool((gain > 1e-13 * (1.0 + p.abs())).any()):
            break  # converged to rounding everywhere: further steps cannot change the argmax
        new_u = cand.gather(2, arg[:, :, None, None].expand(b, s, 1, m)).squeeze(2)
        u = torch.where(better[..., None], new_u, u)
        p = torch.where(better, best_pc, p)
    return u, p


def _refine_compiled(
    coeffs: torch.Tensor,
    u: torch.Tensor,
    steps: int,
    ts_newton: torch.Tensor,
    ts_grad: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`_refine` by the compiled kernel (``pdtorch/kernels/chebyshev.cpp``): the same
    steps, acceptance rule and stop, with sums in another order (equal within rounding)."""
    b, s, m = u.shape
    coeffs = coeffs.detach().to(torch.float64).contiguous()
    u = u.detach().to(torch.float64).contiguous().clone()
    p = torch.empty(b, s, dtype=torch.float64)
    degrees = torch.tensor(degrees_of(coeffs), dtype=torch.int32)
    ts_newton = ts_newton.to(torch.float64).contiguous()
    ts_grad = ts_grad.to(torch.float64).contiguous()
    ptr = kernels.pointer
    taken = kernels.library().pdtorch_chebyshev_refine(
        b,
        s,
        m,
        ptr(degrees),
        ptr(coeffs),
        ptr(u),
        ptr(p),
        steps,
        ts_newton.numel(),
        ptr(ts_newton),
        ts_grad.numel(),
        ptr(ts_grad),
    )
    if taken < 0:
        raise ValueError(f"the Chebyshev kernel rejected degrees {degrees.tolist()} (m = {m})")
    return u, p


def to_unit(u: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Map actions in [low, high] to ubar in [-1, 1] (per dimension)."""
    return (2.0 * (u - low) / (high - low) - 1.0).clamp(-1.0, 1.0)


def from_unit(ubar: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Map ubar in [-1, 1] to actions in [low, high], exactly onto the bounds at +-1."""
    u = low + (ubar + 1.0) * (0.5 * (high - low))
    return torch.minimum(torch.maximum(u, low), high)
