"""The gym-eval stage: derived policies in Gymnasium's *own* environments, an external referee.

The returns are the sums of the rewards of the real ``env.step`` (``Pendulum-v1``,
``MountainCarContinuous-v0``), not of our model, and can be put beside published RL results
(:func:`pdtorch.gym.reference_returns`). Their confidence intervals are those of
:func:`pdtorch.stats.bootstrap_ci`, as in the run's other tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pandas as pd

from pdtorch import derivation
from pdtorch import stats as st
from pdtorch.config import ConfigError
from pdtorch.vfunction import VFunction

from . import envs  # noqa: F401 - registers the pdtorch environments (make_vec resolves them)
from .agent import Agent

log = logging.getLogger("pdtorch.gym")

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
        vec = gymnasium.make_vec(env_id, num_envs=b, vectorization_mode="sync")
        try:
            obs, _ = vec.reset(seed=seed + s)  # sub-env i is seeded seed + s + i
            done = np.zeros(b, dtype=bool)
            ret, length = np.zeros(b), np.zeros(b, dtype=np.int64)
            actions = np.zeros((b, *vec.single_action_space.shape), dtype=np.float32)
            while not done.all():
                alive = ~done
                actions[alive] = agent(obs[alive])  # finished episodes take no decisions
                decisions += int(alive.sum())
                obs, reward, terminated, truncated, _ = vec.step(actions)
                ret += np.where(alive, reward, 0.0)
                length += alive
                done |= np.asarray(terminated) | np.asarray(truncated)
        finally:
            vec.close()
        returns[s : s + b], lengths[s : s + b] = ret, length
    seconds = time.perf_counter() - start
    return EpisodeReturns(
        returns, lengths, seed + np.arange(episodes), seconds, agent.evaluations / max(decisions, 1)
    )


def summarize_returns(returns: np.ndarray, seed: int, **ci: Any) -> dict[str, float]:
    """Mean, standard deviation and bootstrap CI of the mean of ``returns``.

    The CI is :func:`pdtorch.stats.bootstrap_ci` (``ci``: its ``confidence`` and
    ``n_resamples``), seeded with ``seed``.
    """
    returns = np.asarray(returns, dtype=np.float64)
    low, high = st.bootstrap_ci(returns, np.mean, seed, **ci)
    return {
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std(ddof=1)) if returns.size > 1 else 0.0,
        "ci_low": low,
        "ci_high": high,
    }


# --------------------------------------------------------------------------- config
def gym_eval(
    settings: Mapping[str, Any], vfunctions: Mapping[str, VFunction]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Every (env, method) of ``settings`` (:func:`pdtorch.config.gym_eval_key`): (summary
    table, per-episode table)."""
    rows, episodes = [], []
    for eid, env in settings["envs"].items():
        vf = vfunctions[env["system"]]
        for name, params in settings["methods"].items():
            agent = Agent.for_env(eid, vf, _method(name, params))
            res = run_episodes(
                eid, agent, env["episodes"], settings["seed"], batch=settings["batch"]
            )
            summary = summarize_returns(res.returns, settings["seed"], **settings.get("ci", {}))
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
    from pdtorch.io import atomic_write_text, save_code_sidecar
    from pdtorch.represent import load_value_function
    from pdtorch.representations import DEFAULT

    config = cfg.load(args.config)
    settings = cfg.gym_eval_key(config)
    if args.episodes is not None:
        for env in settings["envs"].values():
            env["episodes"] = args.episodes
    needed = {env["system"] for env in settings["envs"].values()}
    vfunctions: dict[str, VFunction] = {}
    for path in args.vfunctions:  # each read once
        # at the layout's place of a system's V-function (results/<run>/<system>/vfunction.pt)
        # it must be that system's: another system's copied there is wrong, and moved aside in
        # a workflow job; elsewhere the artifact names its system
        place = Path(path).parent.name
        system = place if Path(path).name == "vfunction.pt" and place in config["systems"] else None
        vf = load_value_function(config, system, DEFAULT, path)
        if vf.system.name in needed:
            vfunctions[vf.system.name] = vf
    missing = sorted(needed - set(vfunctions))
    if missing:
        raise ConfigError(
            f"gym-eval: no V-function of {', '.join(missing)} among --vfunctions {args.vfunctions}"
        )
    table, episodes = gym_eval(settings, vfunctions)
    atomic_write_text(args.out, table.to_csv(index=False))
    save_code_sidecar(args.out, cfg.gym_code(config))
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


def _method(name: str, params: dict) -> derivation.Method:
    """The gym_eval method ``name`` (``method:`` picks the registered one, as in the config)."""
    from .. import config as cfg

    registered, params = cfg.split_method(name, params)
    return cfg.check_method(f"gym_eval.methods.{name}", registered, params, label=name)
