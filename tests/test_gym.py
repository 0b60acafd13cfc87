"""Gymnasium bridge: the mirrors equal Gymnasium's env.step, terminal states, the catalog,
environments, the agent, the README's example, and a tiny gym-eval run."""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pandas as pd
import pytest
import torch
import yaml
from gymnasium.utils.env_checker import check_env

from pdtorch import cli, derivation, systems
from pdtorch import config as cfg
from pdtorch import gym as pg
from pdtorch import stats as st
from pdtorch.derivation.base import Objective
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import action_grid, sample_transitions
from pdtorch.systems.base import DTYPE, System, as_tensor, wrap_angle
from pdtorch.vfunction import VFunction
from pdtorch.viteration import fuzzy_v_iteration

ROOT = Path(__file__).resolve().parents[1]
GYM_PAGE = ROOT / "docs" / "studies" / "gymnasium.md"  # its code blocks are run here


def gym_step(env, state, action):
    """Gymnasium's own step from ``state`` (set directly on the unwrapped env)."""
    env.unwrapped.state = np.array(state, dtype=np.float64)
    _, reward, terminated, _, _ = env.unwrapped.step(np.array(action, dtype=np.float64))
    return np.array(env.unwrapped.state, dtype=np.float64), float(reward), bool(terminated)


def mirror_step(system, states, actions):
    x = torch.tensor(states, dtype=DTYPE)
    u = torch.tensor(actions, dtype=DTYPE)
    x_next, r, done = system.transition(x, u)
    return x_next.numpy(), r.numpy(), done.numpy()


# ------------------------------------------------------------------ mirrors vs Gymnasium
def test_gym_pendulum_equals_gymnasium_step():
    env = gymnasium.make("Pendulum-v1")
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    n = 400
    states = np.column_stack([rng.uniform(-math.pi, math.pi, n), rng.uniform(-8, 8, n)])
    actions = rng.uniform(-3, 3, (n, 1))  # a third beyond the torque bounds
    # clipping edges: velocity at its bounds, torque far beyond its bounds, hanging/upright
    edges = [([0.3, 8.0], [2.0]), ([-0.3, -8.0], [-2.0]), ([1.0, 7.99], [5.0]),
             ([-1.0, -7.99], [-5.0]), ([math.pi, 0.0], [0.0]), ([0.0, 0.0], [0.0]),
             ([-math.pi, 0.0], [-2.0]), ([3.1, 8.0], [2.0])]  # fmt: skip
    states = np.vstack([states, [e[0] for e in edges]])
    actions = np.vstack([actions, [e[1] for e in edges]])
    x_next, r, done = mirror_step(systems.make("gym_pendulum"), states, actions)
    for i in range(len(states)):
        g_next, g_r, g_done = gym_step(env, states[i], actions[i])
        # Gymnasium keeps theta unwrapped; the mirror wraps it (same sin, same reward)
        assert abs(float(wrap_angle(torch.tensor(g_next[0] - x_next[i, 0])))) < 1e-12, i
        assert x_next[i, 1] == pytest.approx(g_next[1], abs=1e-12), i
        assert r[i] == pytest.approx(g_r, abs=1e-9), i
        assert not done[i] and not g_done
    assert -math.pi <= x_next[:, 0].min() and x_next[:, 0].max() < math.pi
    assert np.abs(x_next[:, 1]).max() == 8.0  # saturation reached and respected


def test_gym_mountain_car_equals_gymnasium_step():
    env = gymnasium.make("MountainCarContinuous-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(2)
    n = 400
    states = np.column_stack([rng.uniform(-1.2, 0.6, n), rng.uniform(-0.07, 0.07, n)])
    actions = rng.uniform(-1.6, 1.6, (n, 1))
    edges = [
        ([-1.2, -0.05], [-1.0]),  # at the left wall moving left: stops
        ([-1.19, -0.07], [-2.0]),  # hits the wall, velocity at -max, action beyond bounds
        ([-1.2, 0.0], [1.0]),  # at the wall, pushing out
        ([-0.8, 0.07], [1.0]),  # velocity at +max stays clipped (gravity pushes right here)
        ([0.0, -0.07], [-1.0]),
        ([0.44, 0.02], [0.0]),  # crosses the goal: terminal, +100
        ([0.45, 0.0], [1.0]),  # on the goal line moving right
        ([0.46, -0.02], [0.0]),  # past the goal line but moving left: not terminal
        ([0.59, 0.05], [3.0]),  # clipped at the right bound, far beyond the action bound
        ([-0.5, 0.0], [0.0]),
    ]
    states = np.vstack([states, [e[0] for e in edges]])
    actions = np.vstack([actions, [e[1] for e in edges]])
    x_next, r, done = mirror_step(systems.make("gym_mountain_car"), states, actions)
    for i in range(len(states)):
        g_next, g_r, g_done = gym_step(env, states[i], actions[i])
        # Gymnasium rounds its state to float32 after the step
        np.testing.assert_allclose(x_next[i], g_next, rtol=0, atol=1e-7, err_msg=str(i))
        assert r[i] == pytest.approx(g_r, abs=1e-9), i
        assert bool(done[i]) == g_done, i
    k = n  # the edge cases
    assert x_next[k].tolist() == [-1.2, 0.0] and x_next[k + 1, 1] == 0.0
    assert x_next[k + 3, 1] == 0.07 and x_next[k + 4, 1] == -0.07
    assert done[k + 5] and r[k + 5] == pytest.approx(100.0)
    assert not done[k + 7]
    assert done[k + 8] and r[k + 8] == pytest.approx(100.0 - 0.1 * 9.0)  # unclipped action cost
    assert 0 < done[:n].sum() < n  # the random states include goals and non-goals


def test_gym_mountain_car_terminal_flags_in_sampling():
    system = systems.make("gym_mountain_car")
    cores = [
        torch.linspace(-1.2, 0.6, 19, dtype=DTYPE),
        torch.linspace(-0.07, 0.07, 15, dtype=DTYPE),
    ]
    part = FuzzyPartition(cores, system.periodic)
    actions = action_grid(system.discrete_actions())
    tr = sample_transitions(system, part, actions)
    x = part.core_states().repeat_interleave(actions.shape[0], 0)
    x_next = system.step(x, actions.repeat(part.num_cores, 1))
    expected = (x_next[:, 0] >= 0.45) & (x_next[:, 1] >= 0)
    assert torch.equal(tr.terminal.reshape(-1), expected) and expected.any()
    u = actions.repeat(part.num_cores, 1)[:, 0]
    bonus = tr.reward.reshape(-1) + 0.1 * u**2
    assert torch.allclose(bonus[expected], torch.tensor(100.0, dtype=DTYPE))
    assert torch.allclose(bonus[~expected], torch.tensor(0.0, dtype=DTYPE))


# ------------------------------------------------------------------ terminal chain MDP
@dataclasses.dataclass(frozen=True)
class Chain(System):
    """A 5-state chain 0..4, move left/right by one; reaching 4 ends the episode with +10."""

    name = "chain"
    state_names = ("s",)
    action_names = ("move",)
    periodic = (False,)
    goal = (4.0,)
    error_dims = (0,)
    has_terminal_states = True
    gamma: float = 0.9

    def state_bounds(self):
        return as_tensor([0.0]), as_tensor([4.0])

    def action_bounds(self):
        return as_tensor([-1.0]), as_tensor([1.0])

    def discrete_actions(self):
        return [[-1.0, 1.0]]

    def canonical_start(self):
        return as_tensor([0.0])

    def step(self, x, u):
        x, u = self._as_batch(x, u)
        return (x + u).clamp(0.0, 4.0)

    def terminal(self, x):
        return x[:, 0] >= 4.0

    def reward(self, x, u, x_next=None):
        x_next = self.step(x, u) if x_next is None else x_next
        return torch.where(self.terminal(x_next), 10.0, -1.0).to(x.dtype)


def test_v_iteration_on_chain_with_absorbing_goal():
    system = Chain()
    g = system.gamma
    part = FuzzyPartition([torch.arange(5, dtype=DTYPE)], system.periodic)
    tr = sample_transitions(system, part, action_grid(system.discrete_actions()))
    assert tr.terminal[:, 1].tolist() == [False, False, False, True, True]
    res = fuzzy_v_iteration(tr, g, 1e-12, max_iterations=1000)
    assert res.converged
    # shortest path to the goal: V(s) = -(1 + g + ... + g^(k-2)) + g^(k-1) 10, k = 4 - s steps
    expected = [sum(-(g**j) for j in range(3 - s)) + g ** (3 - s) * 10 for s in range(4)]
    assert res.values[:4].tolist() == pytest.approx(expected, abs=1e-9)
    # a terminal transition earns its reward and nothing after it (without that V(3) = 10 + g V)
    assert float(res.values[3]) == pytest.approx(10.0, abs=1e-12)
    vf = VFunction(system, part, res.values, tr.actions, g, 1e-12, res.iterations, [], True, 0.0)
    G = Objective(vf)(
        torch.tensor([[3.0], [2.0]], dtype=DTYPE), torch.tensor([[[1.0]], [[1.0]]], dtype=DTYPE)
    )
    assert G[:, 0].tolist() == pytest.approx([10.0, -1.0 + g * 10.0], abs=1e-9)


# ------------------------------------------------------------------ catalog
def test_one_record_per_system_with_its_own_class():
    from pdtorch.gym import envs

    recs = pg.records()
    assert [r.system for r in recs] == systems.names()
    assert len({r.env_id for r in recs}) == len(recs)
    for rec in pg.RECORDS:  # every record has a real class of its own in pdtorch.gym.envs
        cls = getattr(envs, rec.class_name)
        assert issubclass(cls, envs.SystemEnv) and cls.system_name == rec.system
        assert cls.__module__ == "pdtorch.gym.envs" and cls.__qualname__ == rec.class_name
        assert pg.lookup_env(rec.env_id) is rec
        if rec.mirrors:
            assert pg.lookup_env(rec.mirrors) is rec
    assert pg.lookup_env("Pendulum-v1").system == "gym_pendulum"
    assert pg.lookup_env("MountainCarContinuous-v0").system == "gym_mountain_car"
    with pytest.raises(ValueError, match="CartPole-v1.*Pendulum-v1"):
        pg.lookup_env("CartPole-v1")
    with pytest.raises(ValueError, match="unknown system"):
        pg.record("no_such_system")


def test_import_pdtorch_gym_is_light():
    code = "import sys, pdtorch.gym; print('gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------ environments
def test_every_system_is_a_registered_env_that_passes_check_env():
    ids = pg.register_envs()
    assert pg.register_envs() == ids  # idempotent
    assert set(ids) == {pg.record(s).env_id for s in systems.names()}
    for eid in [
        "pdtorch/PendulumSwingUp-v0",
        "pdtorch/DoublePendulumSwingUp-v0",
        "pdtorch/MountainCar3D-v0",
    ]:
        assert eid in ids
    for eid in ids:
        env = gymnasium.make(eid)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "use a symmetric, normalised action space"
            check_env(env.unwrapped)
        assert env.observation_space.dtype == np.float32 == env.action_space.dtype
        if pg.lookup_env(eid).system not in systems.REGISTRY.builtins:
            env.close()
            continue  # an installed plugin's system: the generic environment, its own docs
        doc = type(env.unwrapped).__doc__
        for section in [
            "## Action Space",
            "## Observation Space",
            "## Rewards",
            "## Starting State",
            "## Episode End",
        ]:
            assert section in doc, (eid, section)
        env.close()


def test_env_seeding_time_limit_and_step_match_the_system():
    pg.register_envs()
    env = gymnasium.make("pdtorch/GymMountainCarContinuous-v0")
    assert env.spec.max_episode_steps == 999
    o1, _ = env.reset(seed=7)
    o2, _ = env.reset(seed=7)
    o3, _ = env.reset(seed=8)
    assert np.array_equal(o1, o2) and not np.array_equal(o1, o3)
    assert -0.6 <= o1[0] <= -0.4 and o1[1] == 0.0
    env.reset(options={"state": [0.44, 0.03]})
    obs, r, term, trunc, _ = env.step(np.array([0.5], dtype=np.float32))
    assert term and not trunc and r == pytest.approx(100.0 - 0.1 * 0.25)
    pend = gymnasium.make("pdtorch/GymPendulum-v0")
    pend.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = pend.step(pend.action_space.sample())
        steps += 1
        if term or trunc:
            break
    assert steps == 200 and trunc and not term


def test_time_limits_are_the_system_horizons():
    pg.register_envs()
    for rec in pg.records():
        horizon = systems.REGISTRY[rec.system].horizon
        assert gymnasium.spec(rec.env_id).max_episode_steps == horizon, rec.system
        if rec.mirrors:  # a mirror's horizon is the mirrored environment's own time limit
            assert gymnasium.spec(rec.mirrors).max_episode_steps == horizon, rec.system
    # the paper run evaluates each task over its horizon
    config = yaml.safe_load((ROOT / "workflow/config/default.yaml").read_text())
    for name, sc in config["systems"].items():
        if sc.get("evaluation"):
            model = sc.get("model", name)
            assert sc["evaluation"]["horizon"] == systems.REGISTRY[model].horizon, name


def test_env_reset_rejects_a_non_finite_state():
    env = gymnasium.make("pdtorch/PendulumSwingUp-v0")
    with pytest.raises(ValueError, match="finite"):
        env.reset(options={"state": [float("nan"), 0.0]})


# ------------------------------------------------------------------ the agent
def tiny_vfunction(name: str, counts: tuple[int, int], gamma: float) -> VFunction:
    system = systems.make(name, gamma=gamma)
    low, high = system.state_bounds()
    cores = [
        make_cores(float(low[d]), float(high[d]), counts[d], periodic=system.periodic[d])
        for d in range(2)
    ]
    part = FuzzyPartition(cores, system.periodic)
    tr = sample_transitions(system, part, action_grid(system.discrete_actions()))
    res = fuzzy_v_iteration(tr, gamma, 1e-4, max_iterations=5000)
    return VFunction(
        system, part, res.values, tr.actions, gamma, 1e-4, res.iterations, [], True, 0.0
    )


@pytest.fixture(scope="module")
def pendulum_vf():
    return tiny_vfunction("gym_pendulum", (20, 21), 0.98)


def test_agent_actions_inside_the_action_space(pendulum_vf):
    env = gymnasium.make("Pendulum-v1")
    env.observation_space.seed(0)
    for name, params in [
        ("discrete", {}),
        ("fine_grid", {"points": 11}),
        ("gradient", {"steps": 2}),
    ]:
        agent = pg.Agent.for_env("Pendulum-v1", pendulum_vf, derivation.make(name, **params))
        batch = np.stack([env.observation_space.sample() for _ in range(64)])
        a = agent(batch)
        assert a.shape == (64, 1) and a.dtype == np.float32
        assert all(env.action_space.contains(row) for row in a)
        single = agent(batch[0])
        assert single.shape == (1,) and env.action_space.contains(single)
        assert single[0] == a[0, 0]


def test_agent_maps_the_pendulum_observation_to_the_state(pendulum_vf):
    theta = np.array([-3.0, -1.0, 0.2, 2.5])
    obs = np.column_stack([np.cos(theta), np.sin(theta), [1.0, -2.0, 0.5, 7.0]])
    state = pg.pendulum_observation_to_state(obs)
    np.testing.assert_allclose(state[:, 0], theta, atol=1e-12)
    np.testing.assert_array_equal(state[:, 1], obs[:, 2])
    method = derivation.make("fine_grid", points=9)
    agent = pg.Agent.for_env("Pendulum-v1", pendulum_vf, method)
    direct = method.derive(Objective(pendulum_vf), torch.tensor(state)).actions.numpy()
    np.testing.assert_allclose(agent(obs), direct.astype(np.float32))
    with pytest.raises(ValueError, match="gym_mountain_car"):
        pg.Agent.for_env("MountainCarContinuous-v0", pendulum_vf, method)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_agent_rejects_non_finite_observations(pendulum_vf, bad):
    agent = pg.Agent.for_env("Pendulum-v1", pendulum_vf, derivation.make("fine_grid", points=9))
    with pytest.raises(ValueError, match="non-finite observation"):
        agent(np.array([1.0, 0.0, bad]))
    batch = np.array([[1.0, 0.0, 0.5], [bad, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"non-finite observation in row\(s\) \[1\]"):
        agent(batch)
    state_agent = pg.Agent(pendulum_vf, derivation.make("discrete"))  # observation = state
    with pytest.raises(ValueError, match="non-finite"):
        state_agent(np.array([bad, 0.0]))
    nan_map = lambda obs: np.full_like(obs, np.nan)  # noqa: E731 - a map that yields NaN
    with pytest.raises(ValueError, match="non-finite state"):
        pg.Agent(pendulum_vf, derivation.make("discrete"), observation_to_state=nan_map)(
            np.array([-1.0, 0.0])
        )


def test_readme_gym_examples_run(tmp_path, pendulum_vf, monkeypatch):
    section = GYM_PAGE.read_text()
    # every pdtorch.gym name the page mentions exists
    for dotted in set(re.findall(r"pdtorch\.gym(?:\.\w+)+", section)):
        parts = dotted.split(".")
        obj = importlib.import_module("pdtorch.gym")
        for i, attr in enumerate(parts[2:], start=2):
            try:
                obj = getattr(obj, attr)
            except AttributeError:
                obj = importlib.import_module(".".join(parts[: i + 1]))
    blocks = re.findall(r"```python[^\n]*\n(.*?)```", section, flags=re.S)
    # the envs, the module:id form (run in a fresh process by the test below), the agent
    assert len(blocks) == 3 and 'gymnasium.make("pdtorch.gym.envs:' in blocks[1]
    del blocks[1]
    vf_path = "results/paper/gym_pendulum/vfunction.pt"
    assert vf_path in blocks[1]
    monkeypatch.chdir(tmp_path)
    pendulum_vf.save(vf_path)
    envs_ns: dict = {}
    exec(compile(blocks[0], "README-envs", "exec"), envs_ns)
    assert envs_ns["env"].unwrapped.system.name == "pendulum" and np.isfinite(envs_ns["reward"])
    agent_ns: dict = {}
    exec(compile(blocks[1], "README-agent", "exec"), agent_ns)
    assert agent_ns["agent"].evaluations == 200 * 41  # one full Pendulum-v1 episode
    assert agent_ns["done"] and -200 * 16.3 <= agent_ns["total"] <= 0


def test_run_episodes_sums_the_real_environment_rewards(pendulum_vf):
    agent = pg.Agent.for_env("Pendulum-v1", pendulum_vf, derivation.make("discrete"))
    res = pg.run_episodes("Pendulum-v1", agent, 3, seed=11, batch=2)  # two vector batches
    env = gymnasium.make("Pendulum-v1")
    for i in range(3):
        obs, _ = env.reset(seed=11 + i)
        total, steps, done = 0.0, 0, False
        while not done:
            obs, r, term, trunc, _ = env.step(agent(obs))
            total, steps, done = total + r, steps + 1, term or trunc
        assert res.returns[i] == pytest.approx(total, abs=1e-6) and res.lengths[i] == steps == 200
    assert res.seeds.tolist() == [11, 12, 13] and res.evaluations_per_decision == 5


def test_summarize_returns_uses_the_run_statistics_and_reference_returns():
    x = np.random.default_rng(0).normal(-150, 50, 300)
    s1, s2 = pg.summarize_returns(x, 3), pg.summarize_returns(x, 3)
    assert s1 == s2 and s1["ci_low"] < x.mean() < s1["ci_high"]
    assert (s1["ci_low"], s1["ci_high"]) == st.bootstrap_ci(x, np.mean, 3)  # the same CI
    assert s1["std_return"] == pytest.approx(x.std(ddof=1))
    assert s1["ci_high"] - s1["ci_low"] == pytest.approx(2 * 1.96 * 50 / math.sqrt(300), rel=0.25)
    s90 = pg.summarize_returns(x, 3, confidence=0.9, n_resamples=999)
    assert (s90["ci_low"], s90["ci_high"]) == st.bootstrap_ci(
        x, np.mean, 3, confidence=0.9, n_resamples=999
    )
    flat = pg.summarize_returns(np.full(5, 99.0), 0)
    assert flat["ci_low"] == flat["ci_high"] == 99.0
    ref = pg.reference_returns()
    assert set(ref["env_id"]) == {"Pendulum-v1", "MountainCarContinuous-v0"}
    td3 = ref[(ref.env_id == "Pendulum-v1") & (ref.algorithm == "TD3")].iloc[0]
    assert (td3.mean_return, td3.std_return) == (-151.9, 90.2)
    assert ref[ref.algorithm == "ARS"].mean_return.item() == 96.67


# ------------------------------------------------------------------ gym-eval end to end
def test_gym_eval_cli_writes_the_table(tmp_path):
    config = {
        "run": "tiny",
        "seed": 5,
        "systems": {
            "gym_pendulum": {"params": {"gamma": 0.98}, "grid": [{"count": 16}, {"count": 17}],
                             "viteration": {"epsilon": 1e-3}},
            "gym_mountain_car": {"params": {"gamma": 0.999}, "grid": [{"count": 15}, {"count": 15}],
                                 "viteration": {"epsilon": 1e-3}},
        },
        "methods": {"discrete": {}, "fine_grid": {"points": 5}},
        "gym_eval": {
            "envs": {"Pendulum-v1": {"system": "gym_pendulum", "episodes": 3},
                     "MountainCarContinuous-v0": {"system": "gym_mountain_car", "episodes": 2}},
            "methods": ["discrete", "fine_grid"],
        },
    }  # fmt: skip
    cpath = tmp_path / "config.yaml"
    cpath.write_text(yaml.safe_dump(config, sort_keys=False))
    vfs = []
    for name in config["systems"]:
        tr, vf = tmp_path / f"{name}_tr.pt", tmp_path / f"{name}_vf.pt"
        assert cli.main(["sample", "--config", str(cpath), "--system", name, "--out", str(tr)]) == 0
        argv = ["viterate", "--config", str(cpath), "--system", name, "--transitions", str(tr)]
        assert cli.main([*argv, "--out", str(vf)]) == 0
        vfs.append(str(vf))
    out, episodes = tmp_path / "gym_eval.csv", tmp_path / "episodes.csv"
    argv = ["gym-eval", "--config", str(cpath), "--vfunctions", *vfs, "--out", str(out)]
    assert cli.main([*argv, "--out-episodes", str(episodes), "--threads", "1"]) == 0
    table = pd.read_csv(out)
    assert list(table.columns) == [
        "env_id", "method", "episodes", "mean_return", "std_return", "ci_low", "ci_high"
    ]  # fmt: skip
    assert len(table) == 4 and table.episodes.tolist() == [3, 3, 2, 2]
    assert (table.ci_low <= table.mean_return).all() and (table.mean_return <= table.ci_high).all()
    per_episode = pd.read_csv(episodes)
    pend = per_episode[(per_episode.env_id == "Pendulum-v1") & (per_episode.method == "discrete")]
    assert pend.seed.tolist() == [5, 6, 7] and (pend.length == 200).all()
    assert table.mean_return[0] == pytest.approx(pend["return"].mean())
    # a V-function from another config is refused
    config["systems"]["gym_pendulum"]["params"]["gamma"] = 0.97
    cpath.write_text(yaml.safe_dump(config, sort_keys=False))
    assert cli.main(argv) == 2


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda c: c["gym_eval"]["envs"].update({"NoSuchEnv-v9": {"system": "gym_pendulum"}}),
         "gym_eval.envs.NoSuchEnv-v9"),
        (lambda c: c["gym_eval"]["envs"]["Pendulum-v1"].update(system="pendulum"),
         "gym_eval.envs.Pendulum-v1.system"),
        (lambda c: c["systems"].pop("gym_mountain_car"),
         "gym_eval.envs.MountainCarContinuous-v0.system"),
        (lambda c: c["gym_eval"]["envs"]["Pendulum-v1"].update(episodes=1), "episodes"),
        (lambda c: c["gym_eval"].update(methods={"fine_grid": {"points": 1}}),
         "gym_eval.methods.fine_grid"),
        (lambda c: c["gym_eval"].update(methods=["no_such_method"]),
         "gym_eval.methods.no_such_method"),
        (lambda c: c["gym_eval"]["envs"].update({"CartPole-v1": {"system": "gym_pendulum"}}),
         "gym_eval.envs.CartPole-v1: 'CartPole-v1' has no pdtorch system"),
    ],
)  # fmt: skip
def test_gym_eval_settings_name_the_bad_key(change, match):
    config = yaml.safe_load((ROOT / "workflow/config/quick.yaml").read_text())
    settings = cfg.gym_eval_key(cfg.validate(config))
    assert settings["methods"]["fine_grid"] == {"points": 21}
    assert settings["methods"]["chebyshev"] == config["methods"]["chebyshev"]  # null: methods block
    change(config)
    with pytest.raises(cfg.ConfigError, match=match):
        cfg.validate(config)


def test_gym_eval_settings_default_methods_are_the_baselines():
    config = yaml.safe_load((ROOT / "workflow/config/quick.yaml").read_text())
    del config["gym_eval"]["methods"]
    assert tuple(cfg.gym_eval_key(cfg.validate(config))["methods"]) == st.BASELINES
    # the CI settings are the stats block's (filled with the schema's defaults when absent)
    assert cfg.gym_eval_key(cfg.validate(config))["ci"] == {"confidence": 0.95, "n_resamples": 9999}
    config["stats"] = {"resamples": 999, "confidence": 0.9}
    assert cfg.gym_eval_key(cfg.validate(config))["ci"] == {"confidence": 0.9, "n_resamples": 999}


def test_config_check_rejects_an_env_without_a_mirror_system():
    config = yaml.safe_load((ROOT / "workflow/config/quick.yaml").read_text())
    cfg.check(config)
    config["gym_eval"]["envs"]["CartPole-v1"] = {"system": "gym_pendulum", "episodes": 2}
    with pytest.raises(cfg.ConfigError, match=r"gym_eval\.envs\.CartPole-v1: .*no pdtorch system"):
        cfg.check(config)


def test_the_readme_module_id_form_makes_an_env_in_a_fresh_process():
    """The README's `gymnasium.make("pdtorch.gym.envs:pdtorch/...")` block, run as written in a
    process that imports nothing of pdtorch itself."""
    import re
    import subprocess
    import sys

    from conftest import ROOT

    page = ROOT / "docs" / "studies" / "gymnasium.md"
    blocks = re.findall(r"```python[^\n]*\n(.*?)```", page.read_text(), flags=re.S)
    (block,) = [b for b in blocks if 'gymnasium.make("pdtorch.gym.envs:' in b]
    assert "import pdtorch" not in block
    code = block + "\nassert env.reset(seed=0)[0].shape == (2,)\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
