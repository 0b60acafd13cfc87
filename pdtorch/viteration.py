"""Synchronous, tensorised fuzzy V-iteration: plain (the paper's) or modified policy iteration.

The fuzzy Bellman operator is
``(T V)[i] = max_j ( r_ij + gamma * (1 - terminal_ij) * sum_k phi_k(x'_ij) V[k] )``,
a gamma-contraction in the sup-norm with the unique fixed point V*. Two algorithms:

- ``plain``: ``V_{l+1} = T V_l`` until ``||V_{l+1} - V_l||_inf <= epsilon``.
- ``mpi`` (modified policy iteration): a full backup ``T V`` that also picks the greedy
  actions ``pi``, then ``evaluation_sweeps`` cheap sweeps ``V <- T_pi V`` of the chosen
  action only (1/M of a full backup's work), repeated. Same fixed point: at V* the greedy
  policy's operator leaves V* unchanged.

Both stop on the residual of a *full* backup, ``||T V - V||_inf <= epsilon``, and return
``T V``. For any V, ``||T V - V*|| <= gamma ||V - V*|| <= gamma (||V - T V|| + ||T V - V*||)``,
hence the guarantee of both: ``||V_returned - V*||_inf <= gamma * epsilon / (1 - gamma)``.

Two transition layouts: the reference CSR matrix ``P`` of shape ``(N*M, N)`` with 2^n
entries per row (:class:`~pdtorch.sampling.DenseTransitions`), and the lean layout
(:class:`~pdtorch.sampling.Transitions`: base cell + per-dimension fractions) whose 2^n
weights are formed inside the sweep by a multilinear ``lerp`` tree over state chunks.
By measurement (``pdtorch bench viter``; one backup on an 11,664-core double pendulum,
1 thread: CSR ``addmv`` 18.6 ms, lean torch ops 52.7 ms, lean under ``torch.compile``
24.9 ms after 67 s of compiling) the CSR kernel is the default and lean the memory saver.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import torch

from .progress import ResidualBar
from .sampling import DenseTransitions, Transitions

ALGORITHMS = ("plain", "mpi")
LAYOUTS = ("csr", "lean")


@dataclasses.dataclass
class VIResult:
    """Outcome of V-iteration: the values at the cores and how they were reached.

    ``residuals``: ``||T V - V||_inf`` of every full backup; ``iterations``: the number of
    full backups; ``evaluation_sweeps``: the number of single-action sweeps (mpi only).
    """

    values: torch.Tensor
    residuals: list[float]
    iterations: int
    converged: bool
    wall_time: float
    algorithm: str = "plain"
    evaluation_sweeps: int = 0


def transition_matrix(
    transitions: DenseTransitions, dtype: torch.dtype | None = None
) -> torch.Tensor:
    """The CSR matrix ``P`` (rows: state-action pairs, columns: cores), terminal rows zero.

    ``dtype`` of the weights defaults to that of ``transitions.next_w``; float32 reads a
    third fewer bytes per sweep but then the values must be float32 too (torch's sparse
    mat-vec does not mix dtypes), which limits the reachable epsilon.
    """
    n, m, k = transitions.next_idx.shape
    return _csr(transitions.next_idx, transitions.next_w, transitions.terminal, n, dtype)


def _csr(idx: torch.Tensor, w: torch.Tensor, terminal: torch.Tensor, columns: int, dtype):
    k = idx.shape[-1]
    rows = idx.numel() // k
    if rows * k >= 2**31:
        raise ValueError(f"{rows} x {k} memberships exceed the int32 index range of the kernel")
    weights = w.to(dtype or w.dtype)
    if terminal.any():  # no future value after an absorbing state
        weights = weights * (~terminal).unsqueeze(-1).to(weights)
    crow = torch.arange(0, rows * k + 1, k, dtype=torch.int32)
    cols = idx.reshape(-1)
    if cols.dtype != torch.int32:
        cols = cols.to(torch.int32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
        return torch.sparse_csr_tensor(
            crow, cols, weights.reshape(-1), size=(rows, columns), check_invariants=False
        )


def bellman_sweep(
    matrix: torch.Tensor,
    reward: torch.Tensor,
    values: torch.Tensor,
    gamma: float,
    *,
    out: torch.Tensor | None = None,
    q_buffer: torch.Tensor | None = None,
    greedy: bool = True,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """One synchronous Bellman backup on the CSR matrix: (values ``(N,)``, greedy ``(N,)``).

    ``q = r + gamma P V`` in one fused sparse ``addmv``, then the max over actions.
    ``out`` ``(N,)`` and ``q_buffer`` ``(N*M,)`` are reused when given (a large fresh
    allocation is slow: the OS maps and zeroes new pages for it; ``pdtorch bench viter``
    times both calls side by side); ``out`` must not alias ``values``. With
    ``greedy=False`` the argmax is skipped (None): a max that also returns indices costs
    ~20x more than ``amax`` over 9 actions, measured.
    """
    n, m = reward.shape
    if q_buffer is None:
        q_buffer = torch.empty(n * m, dtype=values.dtype)
    q = torch.addmv(reward.reshape(-1), matrix, values, alpha=gamma, out=q_buffer).view(n, m)
    if greedy:
        best, index = q.max(dim=1)
        if out is not None:
            best = out.copy_(best)
        return best, index
    if out is None:
        return torch.amax(q, dim=1), None
    return torch.amax(q, dim=1, out=out), None


class CSROperator:
    """The Bellman operator on the reference CSR layout (one sparse ``addmv`` per sweep)."""

    def __init__(self, transitions: DenseTransitions, dtype: torch.dtype = torch.float64):
        self.dense, self.dtype = transitions, dtype
        self.matrix = transition_matrix(transitions, dtype=dtype)
        self.reward = transitions.reward.to(dtype)
        self.num_states, self.num_actions = self.reward.shape
        self._q = torch.empty(self.reward.numel(), dtype=dtype)

    def nbytes(self) -> int:
        """Bytes a full backup reads: CSR columns, weights, row pointers and rewards."""
        m = self.matrix
        parts = (m.col_indices(), m.values(), m.crow_indices(), self.reward)
        return sum(t.numel() * t.element_size() for t in parts)

    def backup(self, values, gamma, out, greedy):
        return bellman_sweep(
            self.matrix, self.reward, values, gamma, out=out, q_buffer=self._q, greedy=greedy
        )

    def policy(self, index: torch.Tensor):
        """``V -> r_pi + gamma P_pi V`` for the actions ``index`` ``(N,)``."""
        # the chosen rows of the full matrix, whose columns are int32 and whose weights are
        # already zero after a terminal transition: two row gathers (measured 4x faster
        # than gathering the memberships and rebuilding from them)
        n, k = self.num_states, self.matrix.values().numel() // self.reward.numel()
        rows = torch.arange(n) * self.num_actions + index
        cols = self.matrix.col_indices().view(-1, k).index_select(0, rows).view(-1)
        weights = self.matrix.values().view(-1, k).index_select(0, rows).view(-1)
        crow = torch.arange(0, n * k + 1, k, dtype=torch.int32)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
            matrix = torch.sparse_csr_tensor(
                crow, cols, weights, size=(n, n), check_invariants=False
            )
        reward = self.reward.view(-1).index_select(0, rows)

        def evaluate(values, gamma, out):
            return torch.addmv(reward, matrix, values, alpha=gamma, out=out)

        return evaluate


class LeanOperator:
    """The Bellman operator on lean transitions: the 2^n memberships formed in the sweep.

    Per chunk of states: gather the 2^n corner values ``V_ext[base + offset]`` (one
    ``index_select``), then interpolate one dimension at a time with ``torch.lerp`` by the
    stored fractions (2^n - 1 lerps): the multilinear interpolation that the memberships'
    weighted sum computes, equal to it up to rounding (~1e-16 relative). ``V_ext`` is V on
    the extended grid (each periodic dimension closed by a copy of its first slice), so a
    cell never wraps and periodic dims wrap, saturating dims clamp, as in
    :class:`~pdtorch.fuzzy.FuzzyPartition`.
    """

    def __init__(self, transitions: Transitions, *, chunk_rows: int = 1 << 15):
        tr = transitions
        self.tr = tr
        self.num_states, self.num_actions = tr.reward.shape
        self.ndim = len(tr.grid_shape)
        ext = tr.ext_shape
        strides = [math.prod(ext[d + 1 :]) for d in range(self.ndim)]
        k = torch.arange(2**self.ndim)
        bits = (k[:, None] >> torch.arange(self.ndim - 1, -1, -1)) & 1  # C order corners
        self.offsets = (bits * torch.tensor(strides)).sum(1)  # (2^n,) long
        self.chunk_states = max(1, chunk_rows // self.num_actions)
        self._periodic_dims = [d for d, p in enumerate(tr.periodic) if p]

    def nbytes(self) -> int:
        return self.tr.nbytes()

    def extend(self, values: torch.Tensor) -> torch.Tensor:
        """V on the extended grid, flat: periodic dimensions closed by their first slice."""
        v = values.view(self.tr.grid_shape)
        for d in self._periodic_dims:
            v = torch.cat([v, v.narrow(d, 0, 1)], dim=d)
        return v.reshape(-1)

    def _future(self, v_ext, base, frac):
        """``sum_k phi_k V[k]`` for rows with base cells ``base`` ``(B,)``, fractions ``(n, B)``."""
        b = base.numel()
        idx = base.long().unsqueeze(0) + self.offsets.unsqueeze(1)  # (2^n, B)
        vals = v_ext.index_select(0, idx.view(-1)).view(-1, b)
        for d in range(self.ndim - 1, -1, -1):  # the last dimension is the fastest bit
            vals = vals.view(-1, 2, b)
            vals = torch.lerp(vals[:, 0], vals[:, 1], frac[d])
        return vals.view(b)

    def _q(self, v_ext, gamma, base, frac, reward, terminal):
        future = self._future(v_ext, base, frac).masked_fill_(terminal, 0.0)
        return torch.add(reward, future, alpha=gamma)

    @property
    def memberships(self) -> torch.Tensor:
        """What ``_future`` forms the memberships from, ``(..., states, actions)``: here the
        fractions ``(n, N, m)`` (a subclass's own, e.g. the lean B-spline's 1-D weights)."""
        return self.tr.frac

    def backup(self, values, gamma, out, greedy):
        tr, m, mem = self.tr, self.num_actions, self.memberships
        v_ext = self.extend(values)
        out = torch.empty_like(values) if out is None else out
        index = torch.empty(self.num_states, dtype=torch.long) if greedy else None
        for s in range(0, self.num_states, self.chunk_states):
            e = min(s + self.chunk_states, self.num_states)
            q = self._q(
                v_ext,
                gamma,
                tr.base[s:e].reshape(-1),
                mem[..., s:e, :].reshape(*mem.shape[:-2], -1),
                tr.reward[s:e].reshape(-1),
                tr.terminal[s:e].reshape(-1),
            ).view(e - s, m)
            if greedy:
                torch.max(q, dim=1, out=(out[s:e], index[s:e]))
            else:
                torch.amax(q, dim=1, out=out[s:e])
        return out, index

    def policy(self, index: torch.Tensor):
        """``V -> r_pi + gamma P_pi V`` for the actions ``index`` ``(N,)``."""
        tr, col, mem = self.tr, index.unsqueeze(1), self.memberships
        base = tr.base.gather(1, col).view(-1)
        chosen = mem.gather(mem.dim() - 1, col.expand(*mem.shape[:-1], 1))
        chosen = chosen.view(*mem.shape[:-2], -1)
        reward = tr.reward.gather(1, col).view(-1)
        terminal = tr.terminal.gather(1, col).view(-1)
        rows = self.chunk_states * self.num_actions

        def evaluate(values, gamma, out):
            v_ext = self.extend(values)
            for s in range(0, self.num_states, rows):
                e = min(s + rows, self.num_states)
                out[s:e] = self._q(
                    v_ext, gamma, base[s:e], chosen[..., s:e], reward[s:e], terminal[s:e]
                )
            return out

        return evaluate


def make_operator(transitions: Transitions | DenseTransitions, layout: str = "csr"):
    """The Bellman operator: on lean transitions with ``layout="lean"``, else on the CSR
    matrix (lean transitions are then expanded to their 2^n memberships first)."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown transition layout {layout!r}; expected one of {LAYOUTS}")
    if isinstance(transitions, Transitions):
        if layout == "lean":
            return LeanOperator(transitions)
        return CSROperator(transitions.dense(), dtype=transitions.reward.dtype)
    if isinstance(transitions, DenseTransitions):
        return CSROperator(transitions, dtype=transitions.reward.dtype)
    if hasattr(transitions, "operator"):  # a layout with its own sweep: lean B-spline
        return transitions.operator()
    raise TypeError(f"expected Transitions or DenseTransitions, got {type(transitions).__name__}")


def check_parameters(
    gamma: float,
    epsilon: float,
    max_iterations: int,
    algorithm: str = "plain",
    evaluation_sweeps: int = 0,
) -> None:
    if not (0.0 < gamma < 1.0):
        raise ValueError(f"gamma must lie in (0, 1) for V-iteration to contract, got {gamma}")
    if not (epsilon > 0.0 and math.isfinite(epsilon)):
        raise ValueError(f"epsilon must be a positive finite number, got {epsilon}")
    if max_iterations < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown V-iteration algorithm {algorithm!r}; expected {ALGORITHMS}")
    if evaluation_sweeps < 0:
        raise ValueError(f"evaluation_sweeps must be >= 0, got {evaluation_sweeps}")


def fuzzy_v_iteration(
    transitions: Transitions | DenseTransitions,
    gamma: float,
    epsilon: float,
    *,
    max_iterations: int = 10_000,
    initial: torch.Tensor | None = None,
    progress: bool = False,
    algorithm: str = "plain",
    evaluation_sweeps: int = 40,
    layout: str = "csr",
) -> VIResult:
    """Iterate to ``||T V - V||_inf <= epsilon`` (or ``max_iterations`` full backups).

    ``algorithm``: ``"plain"`` (the paper's) or ``"mpi"`` with ``evaluation_sweeps``
    single-action sweeps after every full backup (ignored by plain). ``layout``: the
    sweep kernel for lean transitions, ``"csr"`` (expanded to the CSR matrix: faster per
    sweep, ~200 B per (state, action) for n = 4) or ``"lean"`` (45 B). Both return ``T V``
    of the last full backup, which satisfies ``||V - V*||_inf <= gamma eps / (1 - gamma)``
    when converged (see the module docstring).
    """
    check_parameters(gamma, epsilon, max_iterations, algorithm, evaluation_sweeps)
    reward = transitions.reward
    if not torch.isfinite(reward).all():
        raise FloatingPointError("V-iteration: the sampled rewards contain non-finite values")
    n = transitions.num_states
    values = torch.zeros(n, dtype=reward.dtype) if initial is None else initial.clone()
    if values.shape != (n,):
        raise ValueError(f"initial values must have shape ({n},), got {tuple(values.shape)}")
    start = time.perf_counter()
    op = make_operator(transitions, layout)
    values = values.to(reward.dtype)
    sweeps = evaluation_sweeps if algorithm == "mpi" else 0
    # two value buffers used in turn: no large allocation inside the loop
    spare, diff = torch.empty_like(values), torch.empty_like(values)
    residuals: list[float] = []
    bar = ResidualBar(epsilon, disable=not progress)
    converged, evaluations = False, 0
    policy: torch.Tensor | None = None  # the greedy actions whose sweep `evaluate` is
    for it in range(1, max_iterations + 1):
        new_values, index = op.backup(values, gamma, spare, greedy=sweeps > 0)
        residual = float(torch.sub(new_values, values, out=diff).abs_().max())
        if not math.isfinite(residual):
            raise FloatingPointError(f"V-iteration: non-finite value at iteration {it}")
        residuals.append(residual)
        values, spare = new_values, values
        bar.update(residual, it)
        if residual <= epsilon:
            converged = True
            break
        if sweeps:
            if policy is None or not torch.equal(index, policy):
                # building the policy's matrix costs about a backup: only when it changed
                evaluate, policy = op.policy(index), index
            for _ in range(sweeps):
                values, spare = evaluate(values, gamma, spare), values
            evaluations += sweeps
    bar.close()
    return VIResult(
        values,
        residuals,
        len(residuals),
        converged,
        time.perf_counter() - start,
        algorithm,
        evaluations,
    )


def unconverged_warnings(summaries) -> list[str]:
    """One warning line per system of ``summaries`` (system -> the path of its ``viterate``
    JSON summary, :meth:`pdtorch.plan.Layout.viteration_summary`) that says it stopped at
    ``max_iterations`` before reaching epsilon; a missing summary says nothing."""
    import json
    from pathlib import Path

    lines = []
    for system, path in summaries.items():
        if Path(path).exists():
            info = json.loads(Path(path).read_text())
            if not info.get("converged", True):
                lines.append(
                    f"WARNING: V-iteration of {system} did not converge: stopped at "
                    f"{info['iterations']} sweeps, residual {info['final_residual']:.3g} "
                    f"(set systems.{system}.viteration.max_iterations higher, or "
                    "require_convergence: true to make this an error)"
                )
    return lines
