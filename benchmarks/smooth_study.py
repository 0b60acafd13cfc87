"""Representation x method on a full-config V-function: closed-loop metrics and LQR gain error.

``python benchmarks/smooth_study.py BASE.pt --out table.csv [--states 20]`` builds every
representation from the multilinear V-function artifact ``BASE.pt`` (made by
``benchmarks/smooth_base.py``), runs every method from the same seeded initial states
(the canonical start first) for the default config's horizon, and, for systems with a
quadratic reward at the goal, fits each policy's local gain on a seeded ball of states
around the goal against the discounted LQR gain K*. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import functools
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pdtorch import derivation, lqr, representations
from pdtorch.derivation.base import Objective
from pdtorch.evaluation import episode_metrics, initial_states, rollout
from pdtorch.vfunction import VFunction

METHODS = {
    "discrete": ("discrete", {}),
    "fine_grid": ("fine_grid", {"points": 31}),
    "chebyshev": ("chebyshev", {"degree": 8, "grid": 0, "starts": 4, "newton_steps": 25}),
    "chebyshev+refine": (
        "chebyshev",
        {"degree": 8, "grid": 0, "starts": 4, "newton_steps": 25, "refine_steps": 10},
    ),
    "gradient": ("gradient", {"steps": 10, "radius": 0.25, "expand": 1.5}),
}
HORIZON = {"pendulum": 200, "double_pendulum": 200, "mountain_car_3d": 400}
# per-dimension half-axes of the gain-fit ball: the LQR action stays well inside the bounds
BALL = {"pendulum": (0.2, 1.0), "double_pendulum": (0.03, 0.1, 0.03, 0.1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("base")
    parser.add_argument("--out", required=True)
    parser.add_argument("--states", type=int, default=20)
    parser.add_argument("--seed", type=int, default=2016)
    parser.add_argument("--representations", default="multilinear,pchip,bspline")
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--ball-states", type=int, default=200)
    parser.add_argument("--tag", default="")
    args = parser.parse_args()
    torch.set_num_threads(1)
    base = VFunction.load(args.base)
    system = base.system
    label = Path(args.base).stem
    tag = args.tag or label
    x0 = initial_states(system, args.states, args.seed)
    horizon = HORIZON[system.name]
    solution = None
    if system.name in BALL:
        solution, _ = lqr.system_lqr(system)
        ball = lqr.ball_states(system, BALL[system.name], args.ball_states, args.seed)
        v_lqr = solution.value(lqr.state_deviation(system, ball).numpy())
    rows = []
    for rep_name in args.representations.split(","):
        start = time.perf_counter()
        vf = representations.make(rep_name).build(base)
        build_time = time.perf_counter() - start
        info = getattr(vf, "info", {})
        print(f"[{tag}] {rep_name}: built in {build_time:.1f} s {_cost(info)}", flush=True)
        v_ball = float("nan")
        if solution is not None:
            with torch.no_grad():
                v_ball = float(vf(ball).mean())
        objective = Objective(vf)
        for label_m in args.methods.split(","):
            name, params = METHODS[label_m]
            method = derivation.make(name, **params)
            start = time.perf_counter()
            roll = rollout(objective, method, x0, horizon)
            metrics = {k: v.double().numpy() for k, v in episode_metrics(roll).items()}
            seconds = time.perf_counter() - start
            gain, fitted = float("nan"), 0
            if solution is not None:
                try:
                    policy = functools.partial(_actions, method, objective)
                    fit = lqr.fit_gain(policy, system, ball)
                    gain, fitted = lqr.gain_error(fit.K, solution.K), fit.states
                except ValueError as exc:
                    print(f"  gain fit failed: {exc}")
            avg = metrics["avg_reward"]
            half = 1.96 * avg.std(ddof=1) / math.sqrt(len(avg))
            rows.append(
                {
                    "system": label,
                    "vfunction": rep_name,
                    "method": label_m,
                    "avg_reward": avg.mean(),
                    "avg_reward_ci": half,
                    "success": metrics["success"].mean(),
                    "ss_error": metrics["ss_error"].mean(),
                    "chattering": metrics["chattering"].mean(),
                    "evals": roll.evaluations,
                    "gain_error": gain,
                    "gain_states": fitted,
                    "v_ball": v_ball,
                    "v_lqr_ball": float(v_lqr.mean()) if solution is not None else float("nan"),
                    "seconds": seconds,
                    "build_seconds": build_time,
                }
            )
            r = rows[-1]
            print(
                f"  {label_m:17s} avg {r['avg_reward']:.4f}±{half:.4f} succ "
                f"{100 * r['success']:.0f}% ss {r['ss_error']:.4g} chat {r['chattering']:.4g} "
                f"evals {r['evals']} gain_err {gain:.3f} ({fitted}) {seconds:.0f}s",
                flush=True,
            )
            pd.DataFrame(rows).to_csv(args.out, index=False)
    print(pd.DataFrame(rows).to_markdown(index=False, floatfmt=".4g"))


def _actions(method, objective, x):
    return method.derive(objective, x).actions


def _cost(info: dict) -> str:
    keys = ("iterations", "converged", "sampling_time", "viteration_time", "transition_bytes")
    return " ".join(
        f"{k}={info[k]:.4g}" if isinstance(info[k], float) else f"{k}={info[k]}"
        for k in keys
        if k in info
    )


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
