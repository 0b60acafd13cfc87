"""Gymnasium bridge: pdtorch systems as environments, a V-function agent, an external referee.

- :func:`register_envs` (run on import too) registers every pdtorch system as a Gymnasium
  environment (``pdtorch/PendulumSwingUp-v0``, ``pdtorch/DoublePendulumSwingUp-v0``,
  ``pdtorch/MountainCar3D-v0``, ``pdtorch/GymPendulum-v0``,
  ``pdtorch/GymMountainCarContinuous-v0``, see :data:`ENV_IDS`).
- :class:`Agent` turns a V-function and a derivation method into ``action = agent(obs)``
  for any Gymnasium loop, single observations or batches.
- :func:`gym_eval` / ``pdtorch gym-eval`` run agents in Gymnasium's *own* environments
  (``Pendulum-v1``, ``MountainCarContinuous-v0``): the returns are the sums of the rewards of
  the real ``env.step``, not of our model, and can be put beside published RL results
  (:func:`reference_returns`).

This module is ``pdtorch.gym``; it imports the ``gymnasium`` package by its absolute name.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
import pandas as pd
import torch
from gymnasium import spaces

from pdtorch import systems
from pdtorch.derivation.base import Method, Objective
from pdtorch.systems.base import DTYPE, System
from pdtorch.vfunction import VFunction

log = logging.getLogger("pdtorch.gym")

# Gymnasium ids of the pdtorch systems (a system missing here gets "pdtorch/<CamelCase>-v0").
ENV_IDS: dict[str, str] = {
    "pendulum": "pdtorch/PendulumSwingUp-v0",
    "double_pendulum": "pdtorch/DoublePendulumSwingUp-v0",
    "mountain_car_3d": "pdtorch/MountainCar3D-v0",
    "gym_pendulum": "pdtorch/GymPendulum-v0",
    "gym_mountain_car": "pdtorch/GymMountainCarContinuous-v0",
}
# Time limits: the evaluation horizons of workflow/config/default.yaml (a test keeps them in
# step); the Gymnasium mirrors use Gymnasium's own limits.
MAX_EPISODE_STEPS: dict[str, int] = {
    "pendulum": 200,
    "double_pendulum": 200,
    "mountain_car_3d": 400,
    "gym_pendulum": 200,
    "gym_mountain_car": 999,
}
DEFAULT_MAX_EPISODE_STEPS = 200

# Gymnasium's own environments that a pdtorch system mirrors.
GYMNASIUM_SYSTEMS: dict[str, str] = {
    "Pendulum-v1": "gym_pendulum",
    "MountainCarContinuous-v0": "gym_mountain_car",
}

GYM_EVAL_COLUMNS = [
    "env_id",
    "method",
    "episodes",
    "mean_return",
    "std_return",
    "ci_low",
    "ci_high",
]
EPISODE_COLUMNS = ["env_id", "method", "episode", "seed", "return", "length"]


# --------------------------------------------------------------------------- environments
def env_id(system: str) -> str:
    """The Gymnasium id of pdtorch system ``system``."""
    if system in ENV_IDS:
        return ENV_IDS[system]
    return "pdtorch/" + "".join(p.capitalize() for p in system.split("_")) + "-v0"


def _box(low: torch.Tensor, high: torch.Tensor) -> spaces.Box:
    return spaces.Box(
        low=low.numpy().astype(np.float32), high=high.numpy().astype(np.float32), dtype=np.float32
    )


class SystemEnv(gymnasium.Env):
    """A pdtorch system as a Gymnasium environment (see the registered subclasses' docs).

    Observations are the state as float32 (the environment integrates in float64 and keeps
    the exact state in ``self.state``); actions are float32 Boxes of the system's bounds,
    clipped by the system. ``reset(options={"state": x})`` starts from a given state.
    """

    metadata: dict[str, Any] = {"render_modes": []}
    system_name: str = ""

    def __init__(self, system: str | None = None, render_mode: str | None = None, **params):
        name = system or self.system_name
        if not name:
            raise ValueError("SystemEnv needs a system name, e.g. SystemEnv('pendulum')")
        if render_mode is not None:
            raise ValueError(f"{name}: rendering is not supported, got render_mode={render_mode!r}")
        self.render_mode = None
        self.system: System = systems.make(name, **params)
        self.observation_space = _box(*self.system.state_bounds())
        self.action_space = _box(*self.system.action_bounds())
        self.state: torch.Tensor | None = None  # (1, n) float64

    def _obs(self) -> np.ndarray:
        obs = self.state[0].numpy().astype(np.float32)
        # float32 rounding is monotonic, so this only guards the observation space
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "state" in options:
            x = np.asarray(options["state"], dtype=np.float64).reshape(-1)
            if x.shape != (self.system.state_dim,):
                raise ValueError(
                    f"{self.system.name}: options['state'] must have {self.system.state_dim} "
                    f"entries ({', '.join(self.system.state_names)}), got shape {x.shape}"
                )
        else:
            low, high = self.system.initial_state_box()
            x = self.np_random.uniform(low.numpy(), high.numpy())
        self.state = torch.as_tensor(x, dtype=DTYPE).reshape(1, -1)
        return self._obs(), {}

    def step(self, action):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        u = torch.as_tensor(np.asarray(action, dtype=np.float64)).reshape(1, -1)
        x_next, reward, done = self.system.transition(self.state, u)
        self.state = x_next
        return self._obs(), float(reward[0]), bool(done[0]), False, {}


def _table(names: Sequence[str], low: torch.Tensor, high: torch.Tensor, label: str) -> str:
    rows = [f"| Num | {label} | Min | Max |", "|-----|------|-----|-----|"]
    rows += [
        f"| {i} | {n} | {float(lo):.4g} | {float(hi):.4g} |"
        for i, (n, lo, hi) in enumerate(zip(names, low, high, strict=True))
    ]
    return "\n".join(rows)


def _env_doc(system: System, max_steps: int) -> str:
    """A docstring in the layout of Gymnasium's classic-control environments."""
    desc = inspect.cleandoc(type(system).__doc__ or "")
    s_low, s_high = system.state_bounds()
    a_low, a_high = system.action_bounds()
    i_low, i_high = system.initial_state_box()
    start = ", ".join(
        f"{n} in [{float(lo):.4g}, {float(hi):.4g}]"
        for n, lo, hi in zip(system.state_names, i_low, i_high, strict=True)
    )
    end = (
        "1. Termination: the next state is terminal (``system.terminal``).\n"
        if system.has_terminal_states
        else "1. Termination: never (the system has no terminal states).\n"
    )
    return f"""pdtorch system ``{system.name}`` as a Gymnasium environment.

## Description

{desc}

## Action Space

A float32 ``Box`` of shape ({system.action_dim},), clipped by the dynamics:

{_table(system.action_names, a_low, a_high, "Action")}

## Observation Space

The state as a float32 ``Box`` of shape ({system.state_dim},):

{_table(system.state_names, s_low, s_high, "Observation")}

## Rewards

The system's reward ``r(x, u, x')`` of each transition (see Description), summed
undiscounted by Gymnasium; the V-function discounts with ``gamma = {system.gamma}``.

## Starting State

Uniform: {start}; or ``reset(options={{"state": x}})``.

## Episode End

{end}2. Truncation: after {max_steps} steps (the evaluation horizon).
"""


def env_class(system: str) -> type[SystemEnv]:
    """The :class:`SystemEnv` subclass of ``system`` (created once, with its own docstring)."""
    cls_name = "".join(p.capitalize() for p in system.split("_")) + "Env"
    cls = _ENV_CLASSES.get(system)
    if cls is None:
        steps = MAX_EPISODE_STEPS.get(system, DEFAULT_MAX_EPISODE_STEPS)
        doc = _env_doc(systems.make(system), steps)
        cls = type(cls_name, (SystemEnv,), {"system_name": system, "__doc__": doc})
        cls.__module__ = __name__
        _ENV_CLASSES[system] = cls
        globals()[cls_name] = cls  # importable as pdtorch.gym.<Name>Env (pickling, entry points)
    return cls


_ENV_CLASSES: dict[str, type[SystemEnv]] = {}


def register_envs() -> list[str]:
    """Register every pdtorch system with Gymnasium (idempotent); returns the ids."""
    ids = []
    for name in systems.names():
        eid = env_id(name)
        cls = env_class(name)
        if eid not in gymnasium.registry:
            gymnasium.register(
                id=eid,
                entry_point=f"{__name__}:{cls.__name__}",
                max_episode_steps=MAX_EPISODE_STEPS.get(name, DEFAULT_MAX_EPISODE_STEPS),
            )
        ids.append(eid)
    return ids


# Classes exist at import (entry points resolve in fresh processes too), and importing
# pdtorch.gym registers the environments, as Gymnasium plugin packages do.
for _name in systems.names():
    env_class(_name)
register_envs()


# --------------------------------------------------------------------------- the agent
def pendulum_observation_to_state(obs: np.ndarray) -> np.ndarray:
    """Pendulum-v1 observation ``(cos theta, sin theta, theta_dot)`` -> ``[theta, theta_dot]``."""
    return np.stack([np.arctan2(obs[:, 1], obs[:, 0]), obs[:, 2]], axis=1)


def identity_observation(obs: np.ndarray) -> np.ndarray:
    """The observation is the state (``MountainCarContinuous-v0``, the pdtorch environments)."""
    return obs


OBSERVATION_TO_STATE: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "Pendulum-v1": pendulum_observation_to_state,
    "MountainCarContinuous-v0": identity_observation,
}


class Agent:
    """``action = agent(observation)``: a derivation method applied to G of a V-function.

    Observations are NumPy arrays, one ``(obs_dim,)`` or a batch ``(B, obs_dim)``; one
    ``derive`` call serves the whole batch. Actions come back as float32 ``(m,)`` or
    ``(B, m)``, clipped into the action bounds.
    """

    def __init__(
        self,
        vfunction: VFunction,
        method: Method,
        *,
        observation_to_state: Callable[[np.ndarray], np.ndarray] = identity_observation,
    ):
        self.vfunction = vfunction
        self.method = method
        self.objective = Objective(vfunction)
        self.observation_to_state = observation_to_state
        low, high = vfunction.system.action_bounds()
        self.low = low.numpy().astype(np.float32)
        self.high = high.numpy().astype(np.float32)
        self.evaluations = 0  # model evaluations of G, summed over all decisions

    @classmethod
    def for_env(cls, env_id: str, vfunction: VFunction, method: Method) -> Agent:
        """An agent for Gymnasium environment ``env_id`` (knows its observation layout)."""
        expected = GYMNASIUM_SYSTEMS.get(env_id)
        if expected is None:
            pdtorch_ids = {v: k for k, v in ENV_IDS.items()}
            expected = pdtorch_ids.get(env_id)
        if expected is not None and vfunction.system.name != expected:
            raise ValueError(
                f"{env_id} needs a V-function of system {expected!r}, "
                f"got one of {vfunction.system.name!r}"
            )
        return cls(
            vfunction,
            method,
            observation_to_state=OBSERVATION_TO_STATE.get(env_id, identity_observation),
        )

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        batch = obs.reshape(1, -1) if single else obs
        if batch.ndim != 2:
            raise ValueError(f"observations must be (obs_dim,) or (B, obs_dim), got {obs.shape}")
        state = self.observation_to_state(batch)
        n = self.vfunction.system.state_dim
        if state.shape[1] != n:
            raise ValueError(
                f"observations of shape {obs.shape} map to states of dimension {state.shape[1]}, "
                f"but {self.vfunction.system.name} has {n}"
            )
        # no torch.no_grad(): some methods (gradient, chebyshev) differentiate G in u
        d = self.method.derive(self.objective, torch.as_tensor(state, dtype=DTYPE))
        self.evaluations += d.evaluations * batch.shape[0]  # d.evaluations is per state
        actions = np.clip(d.actions.detach().numpy().astype(np.float32), self.low, self.high)
        return actions[0] if single else actions


# --------------------------------------------------------------------------- external evaluation
@dataclasses.dataclass
class EpisodeReturns:
    """Per-episode returns of one agent on one environment."""

    returns: np.ndarray  # (E,) undiscounted sums of the environment's rewards
    lengths: np.ndarray  # (E,) steps taken
    seeds: np.ndarray  # (E,) reset seeds
    seconds: float  # wall time of the run
    evaluations_per_decision: float


def run_episodes(
    env_id: str, agent: Agent, episodes: int, seed: int, *, batch: int = 1000
) -> EpisodeReturns:
    """Run ``episodes`` episodes of ``env_id`` seeded ``seed, seed+1, ...``, ``batch`` at a time.

    The episodes of a batch run in a ``gymnasium`` sync vector environment and the agent
    decides for all of them in one call per step; each episode counts until its first
    termination or truncation (later auto-resets are ignored).
    """
    if episodes < 1 or batch < 1:
        raise ValueError(f"episodes and batch must be positive, got {episodes} and {batch}")
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    decisions = 0
    agent.evaluations = 0
    start = time.perf_counter()
    for s in range(0, episodes, batch):
        b = min(batch, episodes - s)
        envs = gymnasium.make_vec(env_id, num_envs=b, vectorization_mode="sync")
        try:
            obs, _ = envs.reset(seed=seed + s)  # sub-env i is seeded seed + s + i
            done = np.zeros(b, dtype=bool)
            ret, length = np.zeros(b), np.zeros(b, dtype=np.int64)
            actions = np.zeros((b, *envs.single_action_space.shape), dtype=np.float32)
            while not done.all():
                alive = ~done
                actions[alive] = agent(obs[alive])  # finished episodes take no decisions
                decisions += int(alive.sum())
                obs, reward, terminated, truncated, _ = envs.step(actions)
                ret += np.where(alive, reward, 0.0)
                length += alive
                done |= np.asarray(terminated) | np.asarray(truncated)
        finally:
            envs.close()
        returns[s : s + b], lengths[s : s + b] = ret, length
    seconds = time.perf_counter() - start
    return EpisodeReturns(
        returns, lengths, seed + np.arange(episodes), seconds, agent.evaluations / max(decisions, 1)
    )


def summarize(returns: np.ndarray, seed: int, *, n_resamples: int = 10_000) -> dict[str, float]:
    """Mean, standard deviation and 95 % bootstrap CI (percentile, seeded) of the returns."""
    from scipy import stats

    returns = np.asarray(returns, dtype=np.float64)
    mean = float(returns.mean())
    std = float(returns.std(ddof=1)) if returns.size > 1 else 0.0
    if returns.size < 2 or np.ptp(returns) == 0.0:
        low = high = mean  # a degenerate sample: the bootstrap distribution is one point
    else:
        ci = stats.bootstrap(
            (returns,),
            np.mean,
            confidence_level=0.95,
            n_resamples=n_resamples,
            method="percentile",
            rng=np.random.default_rng(seed),
        ).confidence_interval
        low, high = float(ci.low), float(ci.high)
    return {"mean_return": mean, "std_return": std, "ci_low": low, "ci_high": high}


def reference_returns() -> pd.DataFrame:
    """Published returns for comparison: RL Baselines3 Zoo, deterministic evaluation.

    ``std_return`` is NaN where the benchmark table was quoted without it.
    """
    nan = float("nan")
    rows = [
        ("Pendulum-v1", "TD3", -151.9, 90.2),
        ("Pendulum-v1", "DDPG", -152.1, nan),
        ("Pendulum-v1", "SAC", -157.0, nan),
        ("Pendulum-v1", "PPO", -172.2, nan),
        ("MountainCarContinuous-v0", "ARS", 96.67, 0.78),
        ("MountainCarContinuous-v0", "SAC", 94.68, nan),
        ("MountainCarContinuous-v0", "TD3", 93.48, nan),
    ]
    df = pd.DataFrame(rows, columns=["env_id", "algorithm", "mean_return", "std_return"])
    df["source"] = "RL Baselines3 Zoo benchmark (deterministic evaluation)"
    return df


# --------------------------------------------------------------------------- config
def gym_eval_settings(config: Mapping[str, Any]) -> dict[str, Any]:
    """The checked ``gym_eval`` block: envs (id -> system, episodes), methods (name -> params).

    ``methods`` is a list of names (parameters from the top-level ``methods`` block) or a
    mapping name -> parameters (``null``: from the top-level block).
    """
    from pdtorch import derivation
    from pdtorch.config import ConfigError

    block = config.get("gym_eval")
    if not block:
        raise ConfigError("gym_eval: the config has no gym_eval block")
    envs = block.get("envs") or {}
    if not envs:
        raise ConfigError("gym_eval.envs: name at least one Gymnasium environment")
    config_systems = config.get("systems") or {}
    out_envs = {}
    for eid, spec in envs.items():
        key = f"gym_eval.envs.{eid}"
        try:
            gymnasium.spec(eid)
        except gymnasium.error.Error as exc:
            raise ConfigError(f"{key}: not a registered Gymnasium environment ({exc})") from None
        system = (spec or {}).get("system", GYMNASIUM_SYSTEMS.get(eid))
        if system not in config_systems:
            raise ConfigError(
                f"{key}.system: {system!r} is not under systems: (it has "
                f"{', '.join(config_systems) or 'none'}); its V-function is needed"
            )
        expected = GYMNASIUM_SYSTEMS.get(eid)
        if expected is not None and system != expected:
            raise ConfigError(f"{key}.system: {eid} is mirrored by {expected!r}, not {system!r}")
        episodes = int((spec or {}).get("episodes", 100))
        if episodes < 2:
            raise ConfigError(f"{key}.episodes: a confidence interval needs >= 2, got {episodes}")
        out_envs[eid] = {"system": system, "episodes": episodes}
    methods = block.get("methods") or ["discrete", "fine_grid"]
    if not isinstance(methods, Mapping):
        methods = {m: None for m in methods}
    top = config.get("methods") or {}
    out_methods = {}
    for name, params in methods.items():
        params = (top.get(name) or {}) if params is None else params
        try:
            derivation.make(name, **params)
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"gym_eval.methods.{name}: {exc}") from exc
        out_methods[name] = dict(params)
    seed = int(block.get("seed", config.get("seed", 0)))
    batch = int(block.get("batch", 1000))
    if batch < 1:
        raise ConfigError(f"gym_eval.batch: must be positive, got {batch}")
    return {"envs": out_envs, "methods": out_methods, "seed": seed, "batch": batch}


def gym_eval(
    settings: Mapping[str, Any], vfunctions: Mapping[str, VFunction]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every (env, method) of ``settings``: (summary table, per-episode table)."""
    from pdtorch import derivation

    rows, episodes = [], []
    for eid, env in settings["envs"].items():
        vf = vfunctions[env["system"]]
        for name, params in settings["methods"].items():
            agent = Agent.for_env(eid, vf, derivation.make(name, **params))
            res = run_episodes(
                eid, agent, env["episodes"], settings["seed"], batch=settings["batch"]
            )
            summary = summarize(res.returns, settings["seed"])
            log.info(
                "%s %s: mean return %.2f [%.2f, %.2f] over %d episodes, %.1f evals/decision, "
                "%.1f s",
                eid, name, summary["mean_return"], summary["ci_low"], summary["ci_high"],
                env["episodes"], res.evaluations_per_decision, res.seconds,
            )  # fmt: skip
            rows.append({"env_id": eid, "method": name, "episodes": env["episodes"], **summary})
            episodes.append(
                pd.DataFrame(
                    {
                        "env_id": eid,
                        "method": name,
                        "episode": np.arange(env["episodes"]),
                        "seed": res.seeds,
                        "return": res.returns,
                        "length": res.lengths,
                    }
                )
            )
    return pd.DataFrame(rows, columns=GYM_EVAL_COLUMNS), pd.concat(episodes, ignore_index=True)


# --------------------------------------------------------------------------- CLI
def cmd_gym_eval(args: argparse.Namespace) -> None:
    from pdtorch import config as cfg
    from pdtorch.io import ArtifactError, atomic_write_text

    config = cfg.load(args.config)
    settings = gym_eval_settings(config)
    if args.episodes is not None:
        for env in settings["envs"].values():
            env["episodes"] = args.episodes
    needed = {env["system"] for env in settings["envs"].values()}
    vfunctions: dict[str, VFunction] = {}
    for path in args.vfunctions:
        vf = VFunction.load(path)
        name = vf.system.name
        if name in needed:
            if vf.config_hash != cfg.viteration_hash(config, name):
                raise ArtifactError(
                    f"{path} was made from config hash {vf.config_hash!r} but the current config "
                    f"gives {cfg.viteration_hash(config, name)!r}: rerun its V-iteration"
                )
            vfunctions[name] = vf
    missing = sorted(needed - set(vfunctions))
    if missing:
        raise cfg.ConfigError(
            f"gym-eval: no V-function of {', '.join(missing)} among --vfunctions {args.vfunctions}"
        )
    table, episodes = gym_eval(settings, vfunctions)
    atomic_write_text(args.out, table.to_csv(index=False))
    if args.out_episodes:
        atomic_write_text(args.out_episodes, episodes.to_csv(index=False))


def register_cli(sub, stage) -> None:
    """``pdtorch gym-eval``."""
    p = stage(
        "gym-eval",
        cmd_gym_eval,
        "run derived policies in Gymnasium's own environments (the gym_eval config block)",
    )
    p.add_argument(
        "--vfunctions", nargs="+", required=True, help="V-function artifacts of the gym systems"
    )
    p.add_argument("--out", required=True, help="summary CSV to write (gym_eval.csv)")
    p.add_argument("--out-episodes", help="optional per-episode CSV (returns, lengths, seeds)")
    p.add_argument("--episodes", type=int, help="override the episodes of every environment")
