"""Fuzzy V-iteration against a naive loop implementation and MDPs with known values."""

from __future__ import annotations

import math

import pytest
import torch

from pdtorch import systems
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import DenseTransitions, Transitions, action_grid, sample_transitions
from pdtorch.viteration import (
    CSROperator,
    LeanOperator,
    bellman_sweep,
    fuzzy_v_iteration,
    make_operator,
    transition_matrix,
)

F64 = torch.float64


def naive_bellman(tr, values: list[float], gamma: float) -> list[float]:
    """The fuzzy Bellman operator, element by element in plain Python."""
    tr = tr.dense() if isinstance(tr, Transitions) else tr
    n, m, k = tr.next_idx.shape
    idx, w = tr.next_idx.tolist(), tr.next_w.tolist()
    r, term = tr.reward.tolist(), tr.terminal.tolist()
    out = []
    for i in range(n):
        best = -math.inf
        for j in range(m):
            future = 0.0
            if not term[i][j]:
                for q in range(k):
                    future += w[i][j][q] * values[idx[i][j][q]]
            best = max(best, r[i][j] + gamma * future)
        out.append(best)
    return out


def random_transitions(
    n: int, m: int, k: int, seed: int, terminal_rate: float = 0.2
) -> DenseTransitions:
    g = torch.Generator().manual_seed(seed)
    w = torch.rand(n, m, k, generator=g, dtype=F64)
    return DenseTransitions(
        next_idx=torch.randint(0, n, (n, m, k), generator=g, dtype=torch.int32),
        next_w=w / w.sum(-1, keepdim=True),
        reward=-5 * torch.rand(n, m, generator=g, dtype=F64),
        terminal=torch.rand(n, m, generator=g) < terminal_rate,
        actions=torch.arange(m, dtype=F64)[:, None],
    )


def tiny_pendulum() -> Transitions:
    system = systems.make("pendulum")
    part = FuzzyPartition(
        [make_cores(-math.pi, math.pi, 6, periodic=True), make_cores(-30.0, 30.0, 5, center=0.0)],
        system.periodic,
    )
    return sample_transitions(system, part, action_grid(system.discrete_actions()))


@pytest.mark.parametrize("make", [lambda: random_transitions(12, 3, 4, 0), tiny_pendulum])
def test_sweep_equals_naive_operator(make):
    tr = make()
    tr = tr.dense() if isinstance(tr, Transitions) else tr
    matrix = transition_matrix(tr)
    v = torch.randn(tr.num_states, generator=torch.Generator().manual_seed(1), dtype=F64)
    new, greedy = bellman_sweep(matrix, tr.reward, v, 0.9)
    ref = torch.tensor(naive_bellman(tr, v.tolist(), 0.9), dtype=F64)
    assert torch.allclose(new, ref, rtol=0, atol=1e-10)
    # the greedy index attains the max
    q = tr.reward + 0.9 * (~tr.terminal) * (v[tr.next_idx.long()] * tr.next_w).sum(-1)
    assert torch.allclose(q.gather(1, greedy[:, None])[:, 0], ref, atol=1e-10)


@pytest.mark.parametrize("make", [lambda: random_transitions(15, 4, 8, 2), tiny_pendulum])
def test_iteration_equals_naive_iteration(make):
    tr = make()
    result = fuzzy_v_iteration(tr, 0.95, 1e-6)
    v = [0.0] * tr.num_states
    for _ in range(result.iterations):
        v = naive_bellman(tr, v, 0.95)
    assert torch.allclose(result.values, torch.tensor(v, dtype=F64), rtol=0, atol=1e-10)
    assert result.converged and result.residuals[-1] <= 1e-6


def test_residuals_contract_and_error_bound():
    tr = random_transitions(20, 3, 4, 3, terminal_rate=0.0)
    gamma, eps = 0.9, 1e-4
    result = fuzzy_v_iteration(tr, gamma, eps)
    res = result.residuals
    assert len(res) == result.iterations > 10
    for a, b in zip(res, res[1:], strict=False):
        assert b <= gamma * a + 1e-12
    assert res[-1] <= eps < res[-2]  # stops at the first sweep under epsilon
    star = fuzzy_v_iteration(tr, gamma, 1e-13, max_iterations=100_000).values
    err = float((result.values - star).abs().max())
    assert err <= gamma * eps / (1 - gamma) + 1e-12
    assert err > 0  # not trivially converged


@pytest.mark.parametrize("algorithm", ["plain", "mpi"])
def test_one_state_mdp_value(algorithm):
    gamma = 0.9
    tr = DenseTransitions(
        next_idx=torch.zeros(1, 2, 1, dtype=torch.int32),
        next_w=torch.ones(1, 2, 1, dtype=F64),
        reward=torch.tensor([[-2.0, 1.5]], dtype=F64),
        terminal=torch.zeros(1, 2, dtype=torch.bool),
        actions=torch.tensor([[0.0], [1.0]], dtype=F64),
    )
    eps = 1e-9
    result = fuzzy_v_iteration(tr, gamma, eps, algorithm=algorithm)
    assert abs(float(result.values[0]) - 1.5 / (1 - gamma)) <= gamma * eps / (1 - gamma)


@pytest.mark.parametrize("algorithm", ["plain", "mpi"])
def test_terminal_transitions_have_no_future(algorithm):
    """Chain 0 -> 1 -> 2 -> 3 -> goal 4: 'right' costs 1 and entering 4 is terminal;
    'stay' costs 2. The goal's own row pays +5 forever, which must not leak back."""
    gamma, n = 0.9, 5
    idx = torch.zeros(n, 2, 1, dtype=torch.int32)
    reward = torch.zeros(n, 2, dtype=F64)
    terminal = torch.zeros(n, 2, dtype=torch.bool)
    for i in range(n - 1):
        idx[i, 0, 0], reward[i, 0], terminal[i, 0] = i + 1, -1.0, i + 1 == n - 1
        idx[i, 1, 0], reward[i, 1] = i, -2.0
    idx[n - 1, :, 0], reward[n - 1] = n - 1, 5.0
    tr = DenseTransitions(idx, torch.ones(n, 2, 1, dtype=F64), reward, terminal, torch.zeros(2, 1))
    result = fuzzy_v_iteration(tr, gamma, 1e-12, algorithm=algorithm)
    # V(i) = -(1 + gamma + ... + gamma^(3 - i)) for i < 4, V(4) = 5 / (1 - gamma)
    expected = [-sum(gamma**s for s in range(4 - i)) for i in range(4)] + [5 / (1 - gamma)]
    assert torch.allclose(result.values, torch.tensor(expected, dtype=F64), atol=1e-9)


def test_not_converged_is_reported():
    tr = random_transitions(10, 2, 2, 4, terminal_rate=0.0)
    result = fuzzy_v_iteration(tr, 0.99, 1e-12, max_iterations=5)
    assert not result.converged and result.iterations == 5 and len(result.residuals) == 5


def test_initial_values_are_used():
    tr = random_transitions(10, 2, 2, 5)
    star = fuzzy_v_iteration(tr, 0.9, 1e-12).values
    warm = fuzzy_v_iteration(tr, 0.9, 1e-12, initial=star)
    assert warm.iterations == 1 and torch.allclose(warm.values, star, atol=1e-11)
    with pytest.raises(ValueError, match=r"initial values must have shape \(10,\)"):
        fuzzy_v_iteration(tr, 0.9, 1e-6, initial=torch.zeros(3, dtype=F64))


@pytest.mark.parametrize("gamma", [0.0, 1.0, 1.5, -0.5, math.nan])
def test_bad_gamma(gamma):
    with pytest.raises(ValueError, match="gamma must lie in"):
        fuzzy_v_iteration(random_transitions(4, 2, 2, 0), gamma, 1e-6)


@pytest.mark.parametrize("epsilon", [0.0, -1e-3, math.inf, math.nan])
def test_bad_epsilon(epsilon):
    with pytest.raises(ValueError, match="epsilon must be a positive"):
        fuzzy_v_iteration(random_transitions(4, 2, 2, 0), 0.9, epsilon)


def test_bad_max_iterations():
    with pytest.raises(ValueError, match="max_iterations"):
        fuzzy_v_iteration(random_transitions(4, 2, 2, 0), 0.9, 1e-6, max_iterations=0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_rewards(bad):
    tr = random_transitions(4, 2, 2, 0)
    tr.reward[2, 1] = bad
    with pytest.raises(FloatingPointError, match="non-finite"):
        fuzzy_v_iteration(tr, 0.9, 1e-6)


def test_sweep_options_agree():
    """Reused buffers, greedy=False and the default call give the same values."""
    tr = random_transitions(30, 4, 4, 6)
    matrix = transition_matrix(tr)
    v = torch.randn(30, generator=torch.Generator().manual_seed(2), dtype=F64)
    ref, greedy = bellman_sweep(matrix, tr.reward, v, 0.9)
    out, q = torch.full((30,), math.nan, dtype=F64), torch.empty(120, dtype=F64)
    fast, none = bellman_sweep(matrix, tr.reward, v, 0.9, out=out, q_buffer=q, greedy=False)
    assert none is None and fast.data_ptr() == out.data_ptr()
    assert torch.equal(fast, ref)
    again, idx = bellman_sweep(matrix, tr.reward, v, 0.9, out=out, q_buffer=q)
    assert torch.equal(again, ref) and torch.equal(idx, greedy)
    # float32 weights: same result to float32 precision
    m32 = transition_matrix(tr, dtype=torch.float32)
    assert m32.values().dtype == torch.float32
    v32, _ = bellman_sweep(m32, tr.reward.float(), v.float(), 0.9, greedy=False)
    assert torch.allclose(v32.double(), ref, atol=1e-5)


# --- lean transitions against the CSR reference -------------------------------------------


def sampled(name: str, counts: list[int], **params):
    """Lean transitions of ``name`` on a small grid, and the next states' memberships
    computed independently by FuzzyPartition.memberships (the CSR reference)."""
    system = systems.make(name, **params)
    low, high = system.state_bounds()
    cores = [
        make_cores(float(low[d]), float(high[d]), c, periodic=system.periodic[d])
        for d, c in enumerate(counts)
    ]
    part = FuzzyPartition(cores, system.periodic)
    actions = action_grid(system.discrete_actions())
    tr = sample_transitions(system, part, actions, chunk_size=37)
    x = part.core_states().repeat_interleave(actions.shape[0], 0)
    x_next, _, _ = system.transition(x, actions.repeat(part.num_cores, 1))
    idx, w = part.memberships(x_next)
    n, m = tr.reward.shape
    ref = DenseTransitions(
        idx.view(n, m, -1).to(torch.int32), w.view(n, m, -1), tr.reward, tr.terminal, actions
    )
    return system, tr, ref


SAMPLED = {
    "pendulum": ("pendulum", [8, 7]),  # periodic + saturating
    "double_pendulum": ("double_pendulum", [6, 5, 6, 5]),  # 4-D, two periodic dims
    "mountain_car_3d": ("mountain_car_3d", [5, 5, 3, 3]),  # 4-D, all saturating
    "gym_mountain_car": ("gym_mountain_car", [12, 9]),  # terminal transitions
}


@pytest.mark.parametrize("key", SAMPLED)
def test_lean_sweep_equals_csr_sweep(key):
    system, tr, ref = sampled(*SAMPLED[key])
    if key == "gym_mountain_car":
        assert tr.terminal.any() and not tr.terminal.all()
    if key == "double_pendulum":  # some next states lie in a wrapping (last) periodic cell
        assert (tr.dense().next_idx != tr.dense().next_idx.sort(-1).values).any()
    lean, csr = LeanOperator(tr, chunk_rows=50), CSROperator(ref)
    g = torch.Generator().manual_seed(3)
    for _ in range(3):
        v = 10 * torch.randn(tr.num_states, generator=g, dtype=F64)
        a, ia = lean.backup(v, system.gamma, None, greedy=True)
        b, ib = csr.backup(v, system.gamma, None, greedy=True)
        assert float((a - b).abs().max()) <= 1e-12 * float(v.abs().max())
        assert torch.equal(ia, ib)
        plain, none = lean.backup(v, system.gamma, torch.empty_like(v), greedy=False)
        assert none is None and torch.equal(plain, a)
        # the single-action evaluation sweep of the greedy actions agrees too
        pa = lean.policy(ia)(v, system.gamma, torch.empty_like(v))
        pb = csr.policy(ib)(v, system.gamma, torch.empty_like(v))
        assert float((pa - pb).abs().max()) <= 1e-12 * float(v.abs().max())
        assert torch.allclose(pa, a, rtol=0, atol=1e-12 * float(v.abs().max()))


def test_lean_dense_reproduces_memberships_bitwise():
    for key in SAMPLED:
        _, tr, ref = sampled(*SAMPLED[key])
        dense = tr.dense()
        assert torch.equal(dense.next_idx, ref.next_idx), key
        assert torch.equal(dense.next_w, ref.next_w), key


def test_lean_bytes_per_state_action():
    _, tr, ref = sampled("double_pendulum", [6, 5, 6, 5])
    pairs = tr.reward.numel()
    assert tr.nbytes() / pairs == 4 + 4 * 8 + 8 + 1  # base, 4 fractions, reward, terminal
    assert CSROperator(ref).nbytes() / pairs > 196  # 16 x (4 + 8) + row pointer + reward


# --- modified policy iteration: same fixed point, the same guarantee -------------------------


def exact_v_star(tr: DenseTransitions, gamma: float) -> torch.Tensor:
    """V* by policy iteration with exact linear solves (numpy): no epsilon involved."""
    import numpy as np

    n, m, k = tr.next_idx.shape
    p = np.zeros((n, m, n))
    idx, w = tr.next_idx.long().numpy(), tr.next_w.numpy() * (~tr.terminal.numpy())[..., None]
    for q in range(k):
        np.add.at(p, (np.arange(n)[:, None], np.arange(m)[None, :], idx[..., q]), w[..., q])
    r = tr.reward.numpy()
    pi = np.zeros(n, dtype=int)
    for _ in range(1000):
        v = np.linalg.solve(np.eye(n) - gamma * p[np.arange(n), pi], r[np.arange(n), pi])
        q_values = r + gamma * p @ v
        new = q_values.argmax(1)
        keep = q_values[np.arange(n), pi] >= q_values.max(1) - 1e-12  # no flip-flop on ties
        new[keep] = pi[keep]
        if (new == pi).all():
            return torch.from_numpy(v)
        pi = new
    raise AssertionError("policy iteration did not converge")


MDPS = {
    "random": lambda: random_transitions(25, 4, 4, 7, terminal_rate=0.1),
    "pendulum": lambda: sampled("pendulum", [8, 7])[2],
    "gym_mountain_car": lambda: sampled("gym_mountain_car", [12, 9])[2],
}


@pytest.mark.parametrize("key", MDPS)
@pytest.mark.parametrize("gamma", [0.9, 0.98])
def test_mpi_and_plain_reach_v_star_within_the_bound(key, gamma):
    tr = MDPS[key]()
    star = exact_v_star(tr, gamma)
    eps = 1e-4
    bound = gamma * eps / (1 - gamma)
    plain = fuzzy_v_iteration(tr, gamma, eps)
    errors = {}
    for sweeps in (1, 5, 30):
        mpi = fuzzy_v_iteration(tr, gamma, eps, algorithm="mpi", evaluation_sweeps=sweeps)
        assert mpi.converged and mpi.residuals[-1] <= eps < max(mpi.residuals)
        assert mpi.evaluation_sweeps == sweeps * (mpi.iterations - 1)
        assert mpi.iterations < plain.iterations  # fewer full backups
        errors[sweeps] = float((mpi.values - star).abs().max())
        assert errors[sweeps] <= bound
        assert float((mpi.values - plain.values).abs().max()) <= 2 * bound
    assert float((plain.values - star).abs().max()) <= bound
    # the bound is not vacuous here: the plain iterate's error is a visible part of it
    assert float((plain.values - star).abs().max()) > 1e-3 * bound


def test_mpi_stops_on_full_backup_residual():
    """The stop test is on ||T V - V||, not on an evaluation sweep's smaller change: with
    many evaluation sweeps V barely moves between them, yet the run continues until the
    full backup itself is under epsilon."""
    tr = random_transitions(20, 3, 4, 8, terminal_rate=0.0)
    res = fuzzy_v_iteration(tr, 0.95, 1e-7, algorithm="mpi", evaluation_sweeps=200)
    assert res.converged and res.residuals[-1] <= 1e-7
    assert all(r > 1e-7 for r in res.residuals[:-1])
    again = bellman_sweep(transition_matrix(tr), tr.reward, res.values, 0.95)[0]
    # the returned V is T V_prev; one more backup moves it at most gamma * eps
    assert float((again - res.values).abs().max()) <= 0.95 * 1e-7 + 1e-15


def test_mpi_with_zero_sweeps_is_plain_iteration():
    tr = tiny_pendulum()
    a = fuzzy_v_iteration(tr, 0.95, 1e-6)
    b = fuzzy_v_iteration(tr, 0.95, 1e-6, algorithm="mpi", evaluation_sweeps=0)
    assert a.iterations == b.iterations and torch.equal(a.values, b.values)


def test_lean_and_dense_iterations_agree():
    _, tr, ref = sampled("double_pendulum", [6, 5, 6, 5])
    for algorithm in ("plain", "mpi"):
        a = fuzzy_v_iteration(tr, 0.98, 1e-6, algorithm=algorithm)
        b = fuzzy_v_iteration(ref, 0.98, 1e-6, algorithm=algorithm)
        assert a.iterations == b.iterations
        assert float((a.values - b.values).abs().max()) <= 1e-9


def test_bad_algorithm_and_sweeps():
    tr = random_transitions(4, 2, 2, 0)
    with pytest.raises(ValueError, match="unknown V-iteration algorithm 'gauss'"):
        fuzzy_v_iteration(tr, 0.9, 1e-6, algorithm="gauss")
    with pytest.raises(ValueError, match="evaluation_sweeps must be >= 0, got -1"):
        fuzzy_v_iteration(tr, 0.9, 1e-6, algorithm="mpi", evaluation_sweeps=-1)


def test_progress_bar_total_is_the_way_to_epsilon():
    import io

    from pdtorch.viteration import ResidualBar

    buf = io.StringIO()
    bar = ResidualBar(1e-6, disable=False, file=buf)
    bar.update(1e-2, 1)  # four decades to go
    assert bar.bar.total == pytest.approx(4.0) and bar.bar.n == 0
    bar.update(1e-4, 2)
    assert bar.bar.n == pytest.approx(2.0)
    bar.update(1e-3, 3)  # a residual may rise (mpi): the bar follows it
    assert bar.bar.n == pytest.approx(1.0)
    bar.update(5e-7, 4)  # below epsilon: full, not beyond
    assert bar.bar.n == pytest.approx(4.0)
    bar.close()
    assert "100%" in buf.getvalue() and "residual 5.00e-07" in buf.getvalue()


@pytest.mark.parametrize("layout", ["csr", "lean"])
def test_policy_sweep_is_the_chosen_actions_backup(layout):
    """``op.policy(index)`` computes ``r[i, a_i] + gamma (1 - terminal) sum_k w V[idx]`` of
    the chosen action per state (checked elementwise against the memberships, with
    terminal transitions and a random policy, so a wrong row or a lost mask shows)."""
    if layout == "csr":
        tr = random_transitions(30, 5, 4, 3, terminal_rate=0.3)
        dense = tr
    else:
        _, tr, dense = sampled("double_pendulum", [6, 5, 6, 5])
    op = make_operator(tr, layout)
    g = torch.Generator().manual_seed(1)
    n, m = dense.reward.shape
    index = torch.randint(0, m, (n,), generator=g)
    values = torch.randn(n, generator=g, dtype=F64)
    got = op.policy(index)(values, 0.9, torch.empty(n, dtype=F64))
    rows = torch.arange(n)
    future = (dense.next_w[rows, index] * values[dense.next_idx[rows, index].long()]).sum(-1)
    future = torch.where(dense.terminal[rows, index], 0.0, future)
    want = dense.reward[rows, index] + 0.9 * future
    assert torch.allclose(got, want, rtol=0, atol=1e-12)
    assert dense.terminal[rows, index].any() or layout == "lean"
