"""What limits the local gain: the V-function or the derivation?

``python benchmarks/gain_limits.py BASE.pt [--representations ...]``: on the seeded ball
around the goal of ``smooth_study.py``, per representation (a) the gain of the exact
greedy policy argmax_u G (``true_maximum``: fine grid plus zooms, no method error) against
the LQR gain K*, and (b) a least-squares quadratic fit ``V_hat(x) ~ v0 - dx^T P_hat dx``
against the LQR ``P*`` (how far V_hat is from the continuous-action cost-to-go).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from pdtorch import lqr, representations
from pdtorch.derivation.base import Objective
from pdtorch.testing import true_maximum
from pdtorch.vfunction import VFunction

BALL = {"pendulum": (0.2, 1.0), "double_pendulum": (0.03, 0.1, 0.03, 0.1)}


def quadratic_fit(dx: np.ndarray, v: np.ndarray) -> tuple[float, np.ndarray]:
    n = dx.shape[1]
    iu = np.triu_indices(n)
    feats = np.stack(
        [dx[:, i] * dx[:, j] * (1 if i == j else 2) for i, j in zip(*iu, strict=True)], 1
    )
    design = np.hstack([np.ones((dx.shape[0], 1)), -feats])
    coef, *_ = np.linalg.lstsq(design, v, rcond=None)
    p = np.zeros((n, n))
    p[iu] = coef[1:]
    p = p + np.triu(p, 1).T
    return float(coef[0]), p


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("base")
    parser.add_argument("--representations", default="multilinear,pchip,bspline")
    parser.add_argument("--ball-states", type=int, default=200)
    parser.add_argument("--points", type=int, default=0, help="true_maximum's first grid")
    parser.add_argument("--seed", type=int, default=2016)
    args = parser.parse_args()
    torch.set_num_threads(1)
    np.set_printoptions(precision=4, suppress=True)
    base = VFunction.load(args.base)
    system = base.system
    sol, _ = lqr.system_lqr(system)
    ball = lqr.ball_states(system, BALL[system.name], args.ball_states, args.seed)
    dx = lqr.state_deviation(system, ball).numpy()
    print(f"{system.name} {system.params()}\nK* = {sol.K}\nP* = {sol.P}")
    for name in args.representations.split(","):
        vf = representations.make(name).build(base)
        objective = Objective(vf)
        with torch.no_grad():
            v = vf(ball).numpy()
        v0, p_hat = quadratic_fit(dx, v)
        resid = v - (v0 - np.einsum("bi,ij,bj->b", dx, p_hat, dx))

        def greedy(x, objective=objective):
            return true_maximum(objective, x, points=args.points or None)[0]

        try:
            fit = lqr.fit_gain(greedy, system, ball)
            k_err = lqr.gain_error(fit.K, sol.K)
            k_txt = f"K_exact_argmax = {fit.K} (fit on {fit.states}, rms {fit.residual:.3g})"
        except ValueError as exc:
            k_err, k_txt = float("nan"), str(exc)
        print(
            f"[{name}] exact-argmax gain error {k_err:.3f}; {k_txt}\n"
            f"  V_hat on the ball: mean {v.mean():.4g} (LQR {sol.value(dx).mean():.4g}); "
            f"quadratic fit v0 {v0:.4g}, rms residual {np.sqrt((resid**2).mean()):.3g}, "
            f"||P_hat - P*|| / ||P*|| = "
            f"{np.linalg.norm(p_hat - sol.P) / np.linalg.norm(sol.P):.3f}\n  P_hat = {p_hat}",
            flush=True,
        )


if __name__ == "__main__":
    main()
