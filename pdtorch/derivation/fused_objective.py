"""The fused objective: G and its gradient in u from one compiled loop per call.

:class:`FusedObjective` is an :class:`~pdtorch.derivation.base.Objective` with the same
interface and, within rounding, the same values and gradients (tested against it on every
system). It removes the per-op cost of the eager path, which on these batches is Python and
autograd dispatch, not arithmetic:

- on the multilinear V-function (:class:`~pdtorch.vfunction.VFunction` on a
  :class:`~pdtorch.fuzzy.FuzzyPartition`) one kernel call computes, per (state, candidate),
  the model step, the reward, the interpolated value of the next state and, when autograd
  asks for it, dG/du (forward-mode tangents through the model times the interpolant's
  gradient), wrapped in one :class:`torch.autograd.Function`;
- on any other V-function the model step and the reward come from the kernel (an autograd
  node whose backward is ``J^T`` times the incoming gradient), and V_hat is the
  V-function's own ``compiled_interpolant()`` where it has one (PCHIP and B-spline: values
  and dV/dx from one kernel call, an autograd node whose backward is ``dV/dx`` times the
  incoming gradient), else torch code.

A system without a kernel (:func:`pdtorch.systems.fused.fused_model` is ``None``) is
evaluated by the eager path. What reorders: the C library's ``sin``/``cos`` against torch's
(an ulp), the sum of the 2^n interpolation terms, and derivatives summed in forward order.
"""

from __future__ import annotations

import torch

from .. import kernels
from ..fuzzy import FuzzyPartition
from ..systems.base import DTYPE
from ..systems.fused import FusedModel, fused_model
from ..vfunction import ValueFunction, VFunction
from .base import Objective


class _Grid:
    """The multilinear V-function's tables as the kernel reads them."""

    def __init__(self, vf: VFunction):
        part = vf.partition
        ext = [e.to(DTYPE) for e in part._ext]
        self.shape = torch.tensor(part.shape, dtype=torch.int64)
        self.offsets = torch.tensor(
            [sum(e.numel() for e in ext[:d]) for d in range(len(ext))], dtype=torch.int64
        )
        self.ext = torch.cat(ext).contiguous()
        self.periodic = torch.tensor(part.periodic, dtype=torch.uint8)
        self.values = vf.values.detach().to(DTYPE).contiguous()

    def args(self) -> tuple:
        p = kernels.pointer
        return tuple(p(t) for t in (self.shape, self.offsets, self.ext, self.periodic, self.values))


class _InterpolantFn(torch.autograd.Function):
    """A compiled V_hat at next states, differentiable by its gradient from the forward pass."""

    @staticmethod
    def forward(ctx, x, interpolant):
        v, dv = interpolant(x, gradient=True)
        ctx.save_for_backward(dv)
        return v

    @staticmethod
    def backward(ctx, grad_v):
        (dv,) = ctx.saved_tensors
        return grad_v.unsqueeze(1) * dv, None


class _ObjectiveFn(torch.autograd.Function):
    """G of the multilinear V-function, its gradient in u saved by the forward."""

    @staticmethod
    def forward(ctx, u, objective, x, k):
        g, dg = objective._kernel_objective(x, u, k, gradient=True)
        ctx.save_for_backward(dg)
        return g

    @staticmethod
    def backward(ctx, grad_g):
        (dg,) = ctx.saved_tensors
        return grad_g.unsqueeze(1) * dg, None, None, None


class _TransitionFn(torch.autograd.Function):
    """Next state and reward from the kernel, differentiable in u by their Jacobians."""

    @staticmethod
    def forward(ctx, u, model, x):
        x_next, r, done, jac, dr = model.transitions(x, u, gradient=True)
        ctx.save_for_backward(jac, dr)
        ctx.mark_non_differentiable(done)
        return x_next, r, done

    @staticmethod
    def backward(ctx, grad_x, grad_r, _grad_done):
        jac, dr = ctx.saved_tensors
        grad_u = torch.einsum("bnm,bn->bm", jac, grad_x) + grad_r.unsqueeze(1) * dr
        return grad_u, None, None


class FusedObjective(Objective):
    """``G(x, u) = r(x, u) + gamma V_hat(f(x, u))`` by the compiled kernels (module docstring).

    ``model`` is the system's kernel (``None``: eager); ``grid`` the multilinear tables
    (``None``: V_hat by torch), which hold the V-function's core values tensor as it was at
    construction: build a new objective after assigning new values (in-place updates show).
    """

    compiled = True  # the derivation methods' own kernels too (the Chebyshev maximiser)

    def __init__(self, vfunction: ValueFunction, *, chunk_size: int = 1 << 18):
        super().__init__(vfunction, chunk_size=chunk_size)
        self.model: FusedModel | None = fused_model(self.system)
        multilinear = isinstance(vfunction, VFunction) and (
            type(vfunction.partition) is FuzzyPartition
        )
        self.grid = _Grid(vfunction) if self.model is not None and multilinear else None
        # a representation's own compiled V_hat (PCHIP, B-spline), else V_hat by torch
        compiled = getattr(vfunction, "compiled_interpolant", None)
        self.interpolant = compiled() if self.model is not None and compiled else None
        if self.model is not None:
            kernels.library()  # built (or loaded) now: a build failure is reported up front

    def route(self) -> tuple[str, str]:
        """``(kind, why)``: ``fused/compiled`` (the model step and V_hat compiled), ``fused``
        (the model step compiled, V_hat by torch) or ``eager`` (the system has no kernel)."""
        name = self.system.name
        if self.model is None:
            from ..systems import REGISTRY
            from ..systems.fused import KERNELS

            if name in KERNELS and type(self.system) is not REGISTRY.get(name):
                cls = type(self.system).__qualname__
                why = f"{cls} is not the class that the kernel of {name} mirrors"
            else:
                why = f"system {name} has no compiled step (pdtorch/systems/fused.py)"
            return "eager", f"{why}: model step and V̂ by torch ops"
        if self.grid is not None:
            return "fused/compiled", "model step, reward and the multilinear V̂ in one compiled call"
        representation = getattr(self.vfunction, "representation", type(self.vfunction).__name__)
        if self.interpolant is not None:
            return "fused/compiled", f"compiled model step and {representation} V̂"
        return (
            "fused",
            f"compiled model step; {representation} V̂ by torch (it has no compiled interpolant "
            f"for {self.system.state_dim} state dimensions)",
        )

    def _kernel_objective(self, x, u, k, *, gradient):
        u = u.detach().contiguous()
        rows, m = u.shape
        g = torch.empty(rows, dtype=DTYPE)
        dg = torch.empty(rows, m, dtype=DTYPE) if gradient else None
        p = kernels.pointer
        status = kernels.library().pdtorch_objective(
            *self.model.args,
            *self.grid.args(),
            self.gamma,
            x.shape[0],
            k,
            p(x),
            p(u),
            p(g),
            p(dg),
        )
        if status != 0:
            raise RuntimeError(f"fused objective of {self.system.name} failed ({status})")
        return g, dg

    def __call__(self, x: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """G ``(B, K)`` for states ``x`` ``(B, n)`` and candidates ``u`` ``(B, K, m)``;
        differentiable with respect to ``u``."""
        grad_x = x.requires_grad and torch.is_grad_enabled()
        if self.model is None or grad_x or x.dtype != DTYPE or u.dtype != DTYPE:
            return super().__call__(x, u)
        b, k, m = u.shape
        xs = x.detach().contiguous()
        us = u.reshape(b * k, m)
        gradient = us.requires_grad and torch.is_grad_enabled()
        if self.grid is not None:
            if gradient:
                g = _ObjectiveFn.apply(us, self, xs, k)
            else:
                g, _ = self._kernel_objective(xs, us, k, gradient=False)
        else:
            if gradient:
                x_next, r, done = _TransitionFn.apply(us, self.model, xs)
            else:
                x_next, r, done = self.model.transitions(xs, us)
            if self.interpolant is None:
                v = self.vfunction(x_next)
            elif gradient:
                v = _InterpolantFn.apply(x_next, self.interpolant)
            else:
                v, _ = self.interpolant(x_next, gradient=False)
            g = r + self.gamma * torch.where(done, torch.zeros_like(v), v)
        return g.view(b, k)

    def transition(self, x: torch.Tensor, u: torch.Tensor):
        """(next state, reward, terminal) of one action per state, by the kernel."""
        if self.model is None:
            return super().transition(x, u)
        return self.model.transitions(x, u)
