"""The systems' models as compiled kernels: one scalar loop per batch, with exact Jacobians.

:func:`fused_model` gives the kernel form of a registered system (``None`` for a system it does
not know, e.g. a subclass or a test system: those keep their torch ``step``). The kernels in
``pdtorch/kernels/fused.cpp`` follow each system's torch code operation by operation; their
parameters are packed here from the dataclass fields with the same Python expressions the
torch code uses, so every constant has the same bits. The Jacobian in the action is forward-mode
(dual numbers carried through every RK4 sub-step): exact, and with autograd's conventions at
clamps (gradient passes where ``lo <= x <= hi``), wraps (slope 1) and ``where``.

What reorders against the torch code: nothing in the arithmetic of a step or a reward; ``sin``
and ``cos`` come from the C library instead of torch's vectorised ones (they differ by at
most an ulp), and the derivatives are summed in forward order instead of backward order.
"""

from __future__ import annotations

import dataclasses

import torch

from .. import kernels
from .base import DTYPE, System
from .double_pendulum import DoublePendulum
from .gym_mountain_car import GymMountainCar
from .gym_pendulum import GymPendulum
from .magman import DISTANCES as MAGMAN_DISTANCES
from .mountain_car_3d import DISTANCES, MountainCar3D
from .pendulum import Pendulum


def _rk4(dt: float, substeps: int) -> list[float]:
    h = dt / substeps  # as pdtorch.systems.base.rk4
    return [0.5 * h, h, h / 6.0, float(substeps)]


def _pendulum(s: Pendulum) -> list[float]:
    return _rk4(s.dt, s.substeps) + [
        s.m * s.g * s.l,
        s.b + s.K**2 / s.R,
        s.K / s.R,
        s.J,
        s.max_speed,
    ]


def _double_pendulum(s: DoublePendulum) -> list[float]:
    p1, p2, p3, g1, g2 = s.coefficients
    return _rk4(s.dt, s.substeps) + [
        p1 + p2,
        2 * p3,
        p2,
        p3,
        s.b1,
        s.b2,
        -g1,
        g2,
        -g2,
        s.max_speed,
        s.action_cost,
    ]


def _mountain_car_3d(s: MountainCar3D) -> list[float]:
    return [
        s.power,
        s.gravity,
        s.min_position,
        s.max_position,
        s.max_speed,
        s.goal_position,
        float(DISTANCES.index(s.distance)),
        s.huber_width,
        s.huber_width**2,
    ]


def _gym_pendulum(s: GymPendulum) -> list[float]:
    return [3.0 * s.g / (2.0 * s.l), 3.0 / (s.m * s.l**2), s.dt, s.max_speed]


def _gym_mountain_car(s: GymMountainCar) -> list[float]:
    return [
        s.power,
        s.gravity,
        s.min_position,
        s.max_position,
        s.max_speed,
        s.goal_position,
        s.goal_velocity,
        s.goal_reward,
        s.action_cost,
    ]


def _magman(s) -> list[float]:
    coils = [float(c) for c in s.coil_positions]  # coil_spacing * i, as the torch model
    return _rk4(s.dt, s.substeps) + [
        float(s.n_coils),
        -s.alpha,
        s.beta,
        s.b,
        s.mass,
        s.x_min,
        s.x_max,
        s.max_speed,
        s.goal_position,
        float(MAGMAN_DISTANCES.index(s.distance)),
        s.action_cost,
        *coils,
    ]


# registry name -> (kernel id of fused.cpp's SystemId, parameter packing); a kernel applies
# to the registered class itself only, never to a subclass (which may change the model)
KERNELS = {
    "pendulum": (0, _pendulum),
    "double_pendulum": (1, _double_pendulum),
    "mountain_car_3d": (2, _mountain_car_3d),
    "gym_pendulum": (3, _gym_pendulum),
    "gym_mountain_car": (4, _gym_mountain_car),
    "magman": (5, _magman),
}


@dataclasses.dataclass
class FusedModel:
    """A system's kernel: ``transitions`` of a batch, optionally with Jacobians in ``u``."""

    system: System
    kernel: int
    params: torch.Tensor
    low: torch.Tensor
    high: torch.Tensor

    @property
    def args(self) -> tuple:
        """The kernel's leading arguments: system id, n, m, parameters, action bounds."""
        s = self.system
        return (
            self.kernel,
            s.state_dim,
            s.action_dim,
            self.params.data_ptr(),
            self.low.data_ptr(),
            self.high.data_ptr(),
        )

    def transitions(
        self, x: torch.Tensor, u: torch.Tensor, *, gradient: bool = False
    ) -> tuple[torch.Tensor, ...]:
        """``(x_next, reward, terminal[, jacobian, reward_gradient])`` of states ``x`` ``(S, n)``
        each with ``K`` candidates ``u`` ``(S K, m)`` (state ``i // K`` for row ``i``).

        ``jacobian`` ``(S K, n, m)`` is ``d x_next / d u``, ``reward_gradient`` ``(S K, m)``.
        """
        n, m = self.system.state_dim, self.system.action_dim
        x = x.detach().to(DTYPE).contiguous()
        u = u.detach().to(DTYPE).contiguous()
        rows, states = u.shape[0], x.shape[0]
        if u.shape != (rows, m) or x.shape != (states, n) or (states and rows % states):
            raise ValueError(f"states {tuple(x.shape)} and candidates {tuple(u.shape)} do not fit")
        x_next = torch.empty(rows, n, dtype=DTYPE)
        reward = torch.empty(rows, dtype=DTYPE)
        done = torch.empty(rows, dtype=torch.bool)
        jac = torch.empty(rows, n, m, dtype=DTYPE) if gradient else None
        dr = torch.empty(rows, m, dtype=DTYPE) if gradient else None
        p = kernels.pointer
        status = kernels.library().pdtorch_transitions(
            *self.args,
            states,
            rows // states if states else 0,
            p(x),
            p(u),
            p(x_next),
            p(reward),
            p(done),
            p(jac),
            p(dr),
        )
        if status != 0:
            raise RuntimeError(f"fused transitions of {self.system.name} failed ({status})")
        return (x_next, reward, done) + ((jac, dr) if gradient else ())

    def flops(self, x: torch.Tensor, u: torch.Tensor) -> tuple[int, int]:
        """(arithmetic flops, transcendental calls) of one transition at ``x`` ``(n,)``, ``u``."""
        counts = torch.zeros(2, dtype=torch.int64)
        x, u = x.to(DTYPE).contiguous(), u.to(DTYPE).contiguous()
        p = kernels.pointer
        kernels.library().pdtorch_count_flops(*self.args, p(x), p(u), p(counts))
        return int(counts[0]), int(counts[1])


def fused_model(system: System) -> FusedModel | None:
    """The kernel form of ``system``, or ``None`` if no kernel mirrors its class exactly."""
    from . import REGISTRY

    entry = KERNELS.get(system.name)
    if entry is None or type(system) is not REGISTRY.get(system.name):
        return None
    kernel, pack = entry
    low, high = (b.to(DTYPE).contiguous() for b in system.action_bounds())
    params = torch.tensor(pack(system), dtype=DTYPE)
    return FusedModel(system, kernel, params, low, high)
