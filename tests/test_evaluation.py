"""Closed-loop evaluation: batched rollouts, metrics, initial states, and `pdtorch evaluate`."""

from __future__ import annotations

import dataclasses
import io
import math
import types
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from pdtorch import cli, derivation, systems
from pdtorch import config as cfg
from pdtorch.derivation.base import Derivation, Method, Objective
from pdtorch.errors import NonFiniteError, UserError
from pdtorch.evaluation import (
    TABLE_COLUMNS,
    Rollout,
    csv_text,
    episode_table,
    evaluate,
    evaluate_columns,
    initial_states,
    rollout,
)
from pdtorch.solver import solve
from pdtorch.systems.base import System, as_tensor
from pdtorch.vfunction import VFunction

TINY = {
    "run": "tiny",
    "seed": 7,
    "systems": {
        "pendulum": {
            "params": {},
            "grid": [{"count": 16}, {"count": 15, "exponent": 1.5}],
            "actions": None,
            "viteration": {"epsilon": 1.0e-3, "max_iterations": 2000},
            "evaluation": {"horizon": 12, "initial_states": 4, "trajectories": 2},
        }
    },
    "methods": {"discrete": {}, "fine_grid": {"points": 5}},
}

OBJECTIVE_RECORD = ("objective", "objective_reason")  # what G ran as, for the report


@pytest.fixture(scope="module")
def vfunction() -> VFunction:
    system = cfg.build_system(TINY, "pendulum")
    partition = cfg.build_partition(TINY, "pendulum", system)
    actions = cfg.build_actions(TINY, "pendulum", system)
    return solve(system, partition, actions, epsilon=1e-3, max_iterations=2000)


# ------------------------------------------------------------------ initial states
@pytest.mark.parametrize("name", ["pendulum", "double_pendulum", "mountain_car_3d"])
def test_initial_states_seeded_canonical_first_inside_box(name):
    system = systems.make(name)
    x = initial_states(system, 50, seed=3)
    assert x.shape == (50, system.state_dim)
    assert torch.equal(x[0], system.canonical_start().to(x.dtype))
    assert torch.equal(x, initial_states(system, 50, seed=3))
    assert not torch.equal(x[1:], initial_states(system, 50, seed=4)[1:])
    low, high = system.initial_state_box()
    assert ((x[1:] >= low) & (x[1:] <= high)).all()
    # the box is actually filled, not collapsed onto a corner
    wide = high > low
    spread = x[1:, wide].max(0).values - x[1:, wide].min(0).values
    assert (spread > 0.5 * (high - low)[wide]).all()
    # a smaller set is a prefix of a larger one with the same seed: counts can grow safely
    assert torch.equal(initial_states(system, 10, seed=3), x[:10])


def test_initial_states_count_one_and_bad_counts():
    system = systems.make("pendulum")
    assert torch.equal(initial_states(system, 1, seed=0), system.canonical_start()[None])
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="count of initial states"):
            initial_states(system, bad, seed=0)


# ------------------------------------------------------------------ rollouts
@pytest.mark.parametrize(
    "method", [derivation.make("discrete"), derivation.make("fine_grid", points=7)]
)
def test_batched_rollout_equals_single_state_rollouts(vfunction, method):
    objective = Objective(vfunction)
    x0 = initial_states(vfunction.system, 4, seed=11)
    batch = rollout(objective, method, x0, 20)
    assert batch.states.shape == (21, 4, 2)
    assert batch.actions.shape == (20, 4, 1)
    assert batch.rewards.shape == (20, 4)
    for i in range(4):
        single = rollout(objective, method, x0[i : i + 1], 20)
        torch.testing.assert_close(batch.states[:, i], single.states[:, 0], rtol=0, atol=1e-12)
        torch.testing.assert_close(batch.actions[:, i], single.actions[:, 0], rtol=0, atol=1e-12)
        torch.testing.assert_close(batch.rewards[:, i], single.rewards[:, 0], rtol=0, atol=1e-12)
    # the rollout really is closed loop: states follow the recorded actions and rewards match
    sys_ = vfunction.system
    x_next = sys_.step(batch.states[:-1].reshape(-1, 2), batch.actions.reshape(-1, 1))
    torch.testing.assert_close(x_next.view(20, 4, 2), batch.states[1:])
    r = sys_.reward(batch.states[:-1].reshape(-1, 2), batch.actions.reshape(-1, 1))
    torch.testing.assert_close(r.view(20, 4), batch.rewards)
    assert batch.evaluations == (len(vfunction.actions) if method.name == "discrete" else 7)
    assert batch.seconds_per_decision > 0
    assert (batch.lengths == 20).all()


def test_rollout_rejects_bad_arguments(vfunction):
    objective, method = Objective(vfunction), derivation.make("discrete")
    x0 = initial_states(vfunction.system, 2, seed=0)
    with pytest.raises(ValueError, match="horizon"):
        rollout(objective, method, x0, 0)
    with pytest.raises(ValueError, match="initial states must have shape"):
        rollout(objective, method, x0[:, :1], 5)


# ------------------------------------------------------------------ terminal states
@dataclasses.dataclass(frozen=True)
class Walk(System):
    """x <- x + u on [-2, 2]; reward -1 per step; x >= 1 is terminal (absorbing)."""

    name = "walk"
    state_names = ("x",)
    action_names = ("u",)
    periodic = (False,)
    goal = (1.0,)
    error_dims = (0,)
    success_tolerance = 0.1

    def state_bounds(self):
        return as_tensor([-2.0]), as_tensor([2.0])

    def action_bounds(self):
        return as_tensor([-0.5]), as_tensor([0.5])

    def discrete_actions(self):
        return [[-0.5, 0.0, 0.5]]

    def canonical_start(self):
        return as_tensor([0.0])

    def step(self, x, u):
        x, u = self._as_batch(x, u)
        return (x + u).clamp(-2.0, 2.0)

    def reward(self, x, u, x_next=None):
        return -torch.ones(x.shape[0], dtype=x.dtype)

    def terminal(self, x):
        return x[:, 0] >= 1.0


@dataclasses.dataclass(frozen=True)
class Push(Method):
    """Always the same action; records the batch size of every call."""

    name: ClassVar[str] = "push"
    value: float = 0.5
    calls: list = dataclasses.field(default_factory=list)

    def derive(self, objective, x):
        self.calls.append(x.shape[0])
        return Derivation(torch.full((x.shape[0], 1), self.value, dtype=x.dtype), 1)


def test_terminal_rows_are_frozen():
    walk = Walk()  # rollout needs of its objective the system, gamma and the step
    objective = types.SimpleNamespace(system=walk, gamma=0.9, transition=walk.transition)
    method = Push()
    x0 = torch.tensor([[0.0], [0.6], [1.5], [-2.0]], dtype=torch.float64)
    roll = rollout(objective, method, x0, 5)
    # finished rows take no more decisions: 3 running rows, then 2, then 1
    assert method.calls == [3, 2, 1, 1, 1]
    assert roll.lengths.tolist() == [2, 1, 0, 5]
    r = roll.rewards.T.tolist()
    assert r[0] == [-1, -1, 0, 0, 0]
    assert r[1] == [-1, 0, 0, 0, 0]
    assert r[2] == [0, 0, 0, 0, 0]
    assert r[3] == [-1] * 5
    torch.testing.assert_close(roll.states[:, 0, 0], torch.tensor([0.0, 0.5, 1, 1, 1, 1]).double())
    torch.testing.assert_close(
        roll.states[:, 1, 0], torch.tensor([0.6, 1.1, 1.1, 1.1, 1.1, 1.1]).double()
    )
    assert (roll.states[:, 2, 0] == 1.5).all()
    torch.testing.assert_close(roll.states[-1, 3, 0], torch.tensor(0.5).double())
    # a frozen row repeats its last action (no chattering), or zeros if it never acted
    assert (roll.actions[:, 0, 0] == 0.5).all() and (roll.actions[:, 2, 0] == 0).all()
    table = episode_table("walk", "push", roll)
    assert table["avg_reward"].tolist() == [-0.4, -0.2, 0.0, -1.0]
    assert table["chattering"].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert table["success"].tolist() == [True, False, False, False]


def test_all_rows_terminal_at_start_take_no_decisions():
    method = Push()
    x0 = torch.tensor([[1.5], [1.0]], dtype=torch.float64)
    roll = rollout(types.SimpleNamespace(system=Walk(), gamma=0.9), method, x0, 4)
    assert method.calls == []
    assert roll.lengths.tolist() == [0, 0]
    assert (roll.rewards == 0).all() and torch.equal(roll.states[-1], x0)


# ------------------------------------------------------------------ non-finite closed loop
@dataclasses.dataclass(frozen=True)
class HoleyWalk(Walk):
    """Walk whose model is NaN (next state) from states in (0.6, 0.9): between any cores."""

    name = "holey_walk"
    reward_hole: bool = False

    def transition(self, x, u):
        x_next, r, done = super().transition(x, u)
        hole = (x[:, 0] > 0.6) & (x[:, 0] < 0.9)
        if self.reward_hole:
            return x_next, torch.where(hole, torch.inf, r), done
        return torch.where(hole[:, None], torch.nan, x_next), r, done


def _roll(system, method, x0, horizon=8):
    objective = types.SimpleNamespace(system=system, gamma=0.9, transition=system.transition)
    return rollout(objective, method, torch.tensor(x0, dtype=torch.float64), horizon)


def test_a_nan_next_state_names_the_episode_step_state_and_action():
    # row 0 ends at step 0 (terminal), so at step 2 the running rows are 1 and 2: the message
    # must name row 2 (its initial state), not the second running row's index
    with pytest.raises(NonFiniteError) as err:
        _roll(HoleyWalk(), Push(), [[0.5], [-2.0], [-0.2]])
    assert err.value.one_line() == (
        "non-finite value: holey_walk/push: the episode from initial state 2 [-0.2] at step 2: "
        "state [0.8] under action [0.5] gave next state [nan] and reward -1; the system's "
        "transition is not finite there (sampling checks only the cores)"
    )
    assert isinstance(err.value, UserError)


def test_a_non_finite_reward_and_a_nan_action_are_named_too():
    with pytest.raises(NonFiniteError, match=r"initial state 1 \[0.3\] at step 1: state \[0.8\].*"
                       r"next state \[1.3\] and reward inf"):  # fmt: skip
        _roll(HoleyWalk(reward_hole=True), Push(), [[-2.0], [0.3]])
    with pytest.raises(NonFiniteError, match=r"at step 0: .*under action \[nan\].*the method "
                       r"derived a non-finite action"):  # fmt: skip
        _roll(Walk(), Push(value=math.nan), [[-1.0]])
    with pytest.raises(NonFiniteError, match=r"walk/push: initial state 1 is \[nan\]"):
        _roll(Walk(), Push(), [[0.0], [math.nan]])


def test_a_finite_rollout_is_unchanged_by_the_check():
    roll = _roll(HoleyWalk(), Push(), [[-2.0], [1.5]], horizon=3)  # never in the hole
    assert roll.states[:, 0, 0].tolist() == [-2.0, -1.5, -1.0, -0.5]


# ------------------------------------------------------------------ metrics
def test_metrics_by_hand():
    """T = 8, so the final window is the last w = 2 steps: states x_7, x_8, changes at k = 6, 7."""
    pend = systems.make("pendulum")  # tolerance 0.1 rad on theta; action range 6 V
    t = 8
    states = torch.zeros(t + 1, 2, 2, dtype=torch.float64)
    states[:, 0, 0] = torch.tensor([3.0, 2.0, 1.0, 0.5, 0.5, 0.5, 1.0, 0.05, -0.02])
    states[:, 1, 0] = torch.tensor([3.0, 2.0, 1.0, 0.5, 0.5, 0.5, 0.0, -0.2, 0.05])
    states[:, 1, 1] = 7.0  # velocity is not an error dimension for the pendulum
    actions = torch.zeros(t, 2, 1, dtype=torch.float64)
    actions[:, 0, 0] = torch.tensor([0.0, 0, 0, 0, 0, -3, 3, 0])
    actions[:, 1, 0] = 1.5
    rewards = torch.tensor(
        [[-1.0, -2, -3, -4, -1, -2, -3, -4], [-2.0, -2, -2, -2, -2, -2, -2, -2]]
    ).T
    roll = Rollout(
        states=states,
        actions=actions,
        rewards=rewards,
        evaluations=11,
        seconds_per_decision=0.002,
        lengths=torch.tensor([t, t]),
        system=pend,
        gamma=0.5,
    )
    table = episode_table("pendulum", "fake", roll, initial_state=[4, 9])
    assert list(table.columns) == TABLE_COLUMNS
    assert table["initial_state"].tolist() == [4, 9]
    row0, row1 = table.iloc[0], table.iloc[1]
    assert row0["avg_reward"] == pytest.approx(-20 / 8)
    assert row1["avg_reward"] == pytest.approx(-2.0)
    g = [0.5**k for k in range(8)]
    assert row0["discounted_return"] == pytest.approx(
        -(1 * g[0] + 2 * g[1] + 3 * g[2] + 4 * g[3] + 1 * g[4] + 2 * g[5] + 3 * g[6] + 4 * g[7])
    )
    assert row1["discounted_return"] == pytest.approx(-2 * (1 - 0.5**8) / (1 - 0.5))
    assert row0["ss_error"] == pytest.approx((0.05 + 0.02) / 2)
    assert row1["ss_error"] == pytest.approx((0.2 + 0.05) / 2)
    # changes |u6 - u5| = 6 V and |u7 - u6| = 3 V over a range of 6 V
    assert row0["chattering"] == pytest.approx((6 / 6 + 3 / 6) / 2)
    assert row1["chattering"] == 0.0
    # x_6 = 1.0 rad lies before the window and does not spoil success; x_7 = -0.2 rad does
    assert bool(row0["success"]) is True and bool(row1["success"]) is False
    assert (table["evals_per_decision"] == 11).all()
    assert table["ms_per_decision"].tolist() == pytest.approx([2.0, 2.0])


def test_metrics_angle_wrap_and_per_dimension_action_range():
    """ss_error wraps angles; chattering divides each action dim by its own range."""
    dp = systems.make("double_pendulum")  # torques in [-3, 3] x [-1, 1]
    t = 4  # window w = 1: state x_4, change at k = 3
    states = torch.zeros(t + 1, 1, 4, dtype=torch.float64)
    states[-1, 0, 0] = math.pi - 0.03  # nearly hanging down: far from upright
    states[-1, 0, 2] = -math.pi + 0.01  # relative angle close to pi: error ~ pi - 0.01
    actions = torch.zeros(t, 1, 2, dtype=torch.float64)
    actions[3, 0] = torch.tensor([3.0, 0.0])
    roll = Rollout(
        states, actions, torch.zeros(t, 1, dtype=torch.float64), 1, 0.0, torch.tensor([t]), dp, 0.98
    )
    row = episode_table("double_pendulum", "fake", roll).iloc[0]
    assert row["chattering"] == pytest.approx((3 / 6 + 0 / 2) / 2)
    assert row["ss_error"] == pytest.approx(math.hypot(math.pi - 0.03, math.pi - 0.01))
    # an angle just below +pi next to one just above -pi: both near the bottom, not the goal
    states[-1, 0, 0], states[-1, 0, 2] = 2 * math.pi - 0.02, 0.0
    row = episode_table("double_pendulum", "fake", roll).iloc[0]
    assert row["ss_error"] == pytest.approx(0.02)


def test_evaluate_returns_table_and_trajectories(vfunction):
    x0 = initial_states(vfunction.system, 4, seed=2)
    table, traj = evaluate(vfunction, derivation.make("fine_grid", points=5), x0, 10, range(2))
    assert len(table) == 4 and (table["method"] == "fine_grid").all()
    assert set(traj) == {"states", "actions", "rewards", "initial_state", *OBJECTIVE_RECORD}
    assert traj["states"].shape == (2, 11, 2) and traj["actions"].shape == (2, 10, 1)
    assert traj["rewards"].shape == (2, 10) and traj["initial_state"].tolist() == [0, 1]
    np.testing.assert_allclose(traj["states"][:, 0], x0[:2].numpy())
    np.testing.assert_allclose(traj["rewards"].mean(1), table["avg_reward"][:2])
    with pytest.raises(ValueError, match="trajectory rows"):
        evaluate(vfunction, derivation.make("discrete"), x0, 10, [0, 4])


# ------------------------------------------------------------------ CLI
def _write(path, config):
    path.write_text(yaml.safe_dump(config))
    return str(path)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    conf = _write(root / "tiny.yaml", TINY)
    base = ["--config", conf, "--threads", "1", "--system", "pendulum"]
    assert cli.main(["sample", *base, "--out", str(root / "t.pt")]) == 0
    assert (
        cli.main(
            ["viterate", *base, "--transitions", str(root / "t.pt"), "--out", str(root / "v.pt")]
        )
        == 0
    )
    return root, conf


def _evaluate(conf, root, method="fine_grid", vfile="v.pt", system="pendulum"):
    return cli.main(
        [
            "evaluate", "--config", conf, "--threads", "1", "--system", system,
            "--method", method, "--vfunction", str(root / vfile),
            "--out-table", str(root / f"{method}.csv"),
            "--out-trajectories", str(root / f"{method}.npz"),
        ]
    )  # fmt: skip


def test_cli_evaluate_round_trip(tiny_run):
    root, conf = tiny_run
    assert _evaluate(conf, root) == 0
    table = pd.read_csv(root / "fine_grid.csv")
    assert list(table.columns) == TABLE_COLUMNS
    assert table["initial_state"].tolist() == [0, 1, 2, 3]
    assert (table["system"] == "pendulum").all() and (table["method"] == "fine_grid").all()
    assert (table["evals_per_decision"] == 5).all() and table["success"].dtype == bool
    with np.load(root / "fine_grid.npz") as npz:
        assert sorted(npz.files) == sorted(
            ["states", "actions", "rewards", "initial_state", *OBJECTIVE_RECORD]
        )
        assert npz["objective"].tolist() == ["fused/compiled"]  # pendulum has a kernel
        assert npz["states"].shape == (2, 13, 2) and npz["actions"].shape == (2, 12, 1)
        assert npz["rewards"].shape == (2, 12) and npz["initial_state"].tolist() == [0, 1]
        # the same seeded start states as the library gives, canonical first
        x0 = initial_states(systems.make("pendulum"), 4, seed=TINY["seed"])
        np.testing.assert_allclose(npz["states"][:, 0], x0[:2].numpy())
        np.testing.assert_allclose(npz["rewards"].mean(1), table["avg_reward"][:2], rtol=1e-12)
    assert not list(root.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_cli_evaluate_refuses_a_vfunction_of_another_config(tiny_run, tmp_path):
    root, _ = tiny_run
    other = {**TINY, "systems": {"pendulum": {**TINY["systems"]["pendulum"]}}}
    other["systems"]["pendulum"]["viteration"] = {"epsilon": 1.0e-4, "max_iterations": 2000}
    conf = _write(tmp_path / "other.yaml", other)
    assert _evaluate(conf, root, method="discrete") == 2
    assert not (root / "discrete.csv").exists()


def test_cli_evaluate_bad_inputs(tiny_run, tmp_path):
    root, conf = tiny_run
    assert _evaluate(conf, root, method="cem_not_configured") == 2
    assert _evaluate(conf, root, vfile="missing.pt") == 2
    no_eval = {**TINY, "systems": {"pendulum": {**TINY["systems"]["pendulum"]}}}
    del no_eval["systems"]["pendulum"]["evaluation"]
    assert _evaluate(_write(tmp_path / "noeval.yaml", no_eval), root) == 2


# ------------------------------------------------------------------ final window, odd horizons
@pytest.mark.parametrize(("t", "w"), [(1, 1), (2, 1), (4, 1), (5, 2), (8, 2), (10, 3), (201, 51)])
def test_final_window_is_ceil_of_a_quarter(t, w):
    from pdtorch.evaluation import final_window

    assert final_window(t) == w == max(1, math.ceil(t / 4))


@pytest.mark.parametrize("t", [1, 10, 201])
def test_metrics_window_at_horizons_not_a_multiple_of_4(t):
    """ss_error averages the last ceil(T/4) states x_{T-w+1..T}; chattering the w action
    changes before them (none for T = 1); success needs every window state within tolerance."""
    pend = systems.make("pendulum")
    w = max(1, math.ceil(t / 4))
    theta = torch.arange(t + 1, dtype=torch.float64) * 1e-3  # error of x_k is k / 1000
    states = torch.zeros(t + 1, 1, 2, dtype=torch.float64)
    states[:, 0, 0] = theta
    actions = (torch.arange(t, dtype=torch.float64) ** 2 % 7).view(t, 1, 1) - 3.0  # in [-3, 3]
    roll = Rollout(
        states,
        actions,
        torch.zeros(t, 1, dtype=torch.float64),
        1,
        0.0,
        torch.tensor([t]),
        pend,
        0.9,
    )
    row = episode_table("pendulum", "fake", roll).iloc[0]
    assert row["ss_error"] == pytest.approx(theta[t - w + 1 :].mean().item(), rel=1e-12)
    if t == 1:
        assert row["chattering"] == 0.0
    else:
        u = actions[:, 0, 0]
        changes = (u[t - w :] - u[t - w - 1 : t - 1]).abs() / 6.0  # pendulum range: 6 V
        assert len(changes) == w
        assert row["chattering"] == pytest.approx(changes.mean().item(), rel=1e-12)
    # a state just outside the tolerance right before the window does not spoil success...
    states[t - w, 0, 0] = 0.5 if t > 1 else 0.0
    states[t - w + 1 :, 0, 0] = 0.05
    assert bool(episode_table("pendulum", "fake", roll).iloc[0]["success"]) is True
    # ...one at the window's first state does
    states[t - w + 1, 0, 0] = 0.5
    assert bool(episode_table("pendulum", "fake", roll).iloc[0]["success"]) is False


def test_evaluation_settings_defaults_and_validation():
    """The evaluation block's defaults and checks come from the config's validation."""
    import yaml

    from pdtorch import config as cfg
    from pdtorch.evaluation import evaluation_settings

    quick = yaml.safe_load((Path(__file__).parents[1] / "workflow/config/quick.yaml").read_text())

    def conf(ev):
        grid = quick["systems"]["pendulum"]["grid"]
        return {
            "run": "t",
            "methods": {"discrete": {}},
            "systems": {"pendulum": {"grid": grid, "evaluation": ev}},
        }

    assert evaluation_settings(cfg.validate(conf({})), "pendulum") == {
        "horizon": 200,
        "initial_states": 100,
        "trajectories": 3,
        "objective": "fused",
    }
    settings = evaluation_settings(
        cfg.validate(conf({"horizon": 1, "trajectories": 1})), "pendulum"
    )
    assert settings["horizon"] == 1 and settings["trajectories"] == 1
    for bad in (0, -3, 1.5, True, "10"):
        with pytest.raises(cfg.ConfigError, match=r"systems\.pendulum\.evaluation\.horizon"):
            cfg.validate(conf({"horizon": bad}))
    unevaluated = cfg.validate(conf({}))
    del unevaluated["systems"]["pendulum"]["evaluation"]  # a system only sampled and iterated
    with pytest.raises(cfg.ConfigError, match="needed to evaluate 'pendulum'"):
        evaluation_settings(unevaluated, "pendulum")


@settings(max_examples=200, deadline=None)
@given(
    floats=st.lists(
        st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64),
        min_size=1,
        max_size=6,
    ),
    flags=st.lists(st.booleans(), min_size=6, max_size=6),
)
def test_episode_csv_is_what_pandas_writes(floats, flags):
    # the evaluate job writes its table without pandas: the bytes must not change
    n = len(floats)
    columns = {
        "system": ["pendulum"] * n,
        "method": ["fine_grid"] * n,
        "vfunction": ["pchip"] * n,
        "initial_state": list(range(n)),
        "avg_reward": floats,
        "discounted_return": [-x for x in floats],
        "ss_error": [abs(x) * 1e-300 for x in floats],
        "chattering": [0.0, -0.0, 1e-5, 1e16, 0.1 + 0.2, 5e-324][:n],
        "success": flags[:n],
        "evals_per_decision": [961] * n,
        "ms_per_decision": [1e3 * x for x in floats],
    }
    assert csv_text(columns) == pd.DataFrame(columns).to_csv(index=False)


def test_evaluate_job_table_equals_the_library_table(vfunction):
    system = vfunction.system
    x0 = initial_states(system, 5, 2016)
    method = derivation.make("fine_grid", points=5)
    table, _ = evaluate(vfunction, method, x0, 12, range(2))
    columns, _ = evaluate_columns(vfunction, method, x0, 12, range(2))
    ours = pd.read_csv(io.StringIO(csv_text(columns))).drop(columns="ms_per_decision")
    pd.testing.assert_frame_equal(ours, table[TABLE_COLUMNS].drop(columns="ms_per_decision"))
    assert list(columns) == TABLE_COLUMNS
