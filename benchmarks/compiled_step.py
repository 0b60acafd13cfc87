"""A generic compiled objective for a plugin system: ``torch.compile`` of its step, measured.

``python benchmarks/compiled_step.py [--config examples/cartpole_swingup/config.yaml]
[--system cartpole_swingup] [--rounds 5] [--horizon 100]``: builds the config's system and a
multilinear V-function on its grid (values from a smooth function of the state: the cost per
decision does not depend on them), then, side by side in one process,

- the compile time of ``torch.compile(system.transition, dynamic=True)`` (first call, and the
  first call with a gradient: autograd's backward is compiled too),
- the largest relative difference of G and of dG/du between the compiled and the eager
  transition on the candidates of one decision,
- milliseconds per decision of whole closed-loop rollouts of ``discrete``, ``fine_grid`` and
  ``chebyshev`` on the objective a plugin system gets (``objective: fused`` without a kernel:
  the torch step and V_hat, the methods' own kernels compiled) and on the same with the
  compiled step (medians of
  ``--rounds`` rounds, the two alternating so that the machine's load hits both alike).

It prints one line per measurement; ``--out FILE`` writes them as a data file
(:mod:`pdtorch.measured`, rendered into the docs). ``--only eager|compiled --method M``
instead runs one closed loop of ``M`` (an evaluate job's work: compile included) and exits,
for timing whole processes side by side from outside.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

from pdtorch import config as cfg
from pdtorch import derivation, measured
from pdtorch.derivation.base import Objective, make_objective
from pdtorch.evaluation import rollout
from pdtorch.systems.base import DTYPE, initial_states
from pdtorch.vfunction import VFunction


class CompiledStepObjective(Objective):
    """The eager objective with the system's ``transition`` replaced by its compiled form."""

    compiled = True  # the methods' own kernels, as a plugin system gets them with objective: fused

    def __init__(self, vfunction, transition):
        super().__init__(vfunction)
        self._transition = transition

    def __call__(self, x, u):
        b, k, m = u.shape
        xs = x.unsqueeze(1).expand(b, k, x.shape[1]).reshape(b * k, -1)
        x_next, r, done = self._transition(xs, u.reshape(b * k, m))
        v = self.vfunction(x_next)
        return (r + self.gamma * torch.where(done, torch.zeros_like(v), v)).view(b, k)

    def transition(self, x, u):
        return self._transition(x, u)


def smooth_vfunction(config: dict, name: str) -> VFunction:
    system = cfg.build_system(config, name)
    part = cfg.build_partition(config, name, system)
    cores = torch.cartesian_prod(*part.cores).to(DTYPE).reshape(-1, system.state_dim)
    values = -(cores**2).sum(dim=1)  # a concave bowl at the goal
    actions = cfg.build_actions(config, name, system)
    return VFunction(
        system, part, values, actions, system.gamma, 1e-6, 0, [], True, 0.0, config_hash=""
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", default="examples/cartpole_swingup/config.yaml")
    parser.add_argument("--system", default="cartpole_swingup")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=100)
    parser.add_argument("--states", type=int, default=8)
    parser.add_argument("--only", choices=["eager", "compiled"])
    parser.add_argument("--method", default="fine_grid", help="with --only: a config method")
    parser.add_argument("--out", type=Path, help="data file to write (default: print only)")
    args = parser.parse_args()
    load = measured.loadavg()
    config = cfg.load(args.config)
    vf = smooth_vfunction(config, args.system)
    system = vf.system
    # what a plugin system gets today: the fused objective without a kernel, i.e. the torch
    # step and V_hat with the methods' own compiled kernels (the Chebyshev maximiser)
    eager = make_objective(vf, "fused")
    assert eager.route()[0] == "eager", eager.route()
    if args.only:
        objective = eager
        if args.only == "compiled":
            objective = CompiledStepObjective(vf, torch.compile(system.transition, dynamic=True))
        method = cfg.build_method(config, args.method, args.system)
        x0 = initial_states(system, args.states, 0)
        roll = rollout(objective, method, x0, args.horizon)
        print(f"{args.only} {args.method}: {roll.seconds_per_decision * 1e3:.3f} ms per decision")
        return
    start = time.perf_counter()
    compiled_fn = torch.compile(system.transition, dynamic=True)
    x0 = initial_states(system, args.states, 0)
    grid = derivation.make("fine_grid", points=11)
    u = torch.linspace(-1, 1, 11, dtype=DTYPE)[None, :, None].expand(args.states, 11, 1)
    u = u * system.action_bounds()[1]
    compiled = CompiledStepObjective(vf, compiled_fn)
    g_c = compiled(x0, u)
    first = time.perf_counter() - start
    start = time.perf_counter()
    ug = u.clone().requires_grad_(True)
    (dg_c,) = torch.autograd.grad(compiled(x0, ug).sum(), ug)
    first_grad = time.perf_counter() - start
    print(f"compile: first call {first:.1f} s, first call with a gradient {first_grad:.1f} s")
    g_e = eager(x0, u)
    ug = u.clone().requires_grad_(True)
    (dg_e,) = torch.autograd.grad(eager(x0, ug).sum(), ug)
    rel = float(((g_c - g_e).abs() / g_e.abs().clamp_min(1e-300)).max())
    rel_g = float((dg_c - dg_e).abs().max() / dg_e.abs().max().clamp_min(1e-300))
    print(f"agreement: max relative |dG| {rel:.2e}, max |d(dG/du)| / max |dG/du| {rel_g:.2e}")
    rows = [
        ["compile: first call (s)", first, None, None],
        ["compile: first call with a gradient (s)", first_grad, None, None],
        ["max relative difference of G", rel, None, None],
        ["max difference of dG/du / max |dG/du|", rel_g, None, None],
    ]
    methods = {
        "discrete": derivation.make("discrete"),
        "fine_grid": grid,
        "chebyshev": derivation.make("chebyshev", degree=4),
    }
    for name, method in methods.items():
        rollout(compiled, method, x0, 2)  # any further compile for this method's shapes
        times: dict[str, list[float]] = {"eager": [], "compiled": []}
        for _ in range(args.rounds):
            for kind, objective in (("eager", eager), ("compiled", compiled)):
                roll = rollout(objective, method, x0, args.horizon)
                times[kind].append(roll.seconds_per_decision * 1e3)
        e, c = statistics.median(times["eager"]), statistics.median(times["compiled"])
        print(f"{name}: {e:.3f} ms per decision eager, {c:.3f} compiled step (x{e / c:.2f})")
        rows.append([f"{name}: ms per decision", e, c, e / c])
    if args.out:
        measured.write(
            args.out,
            title=f"torch.compile of the {args.system} step against the eager path",
            command="python benchmarks/compiled_step.py " + " ".join(sys.argv[1:]),
            columns=["measurement", "eager (or value)", "compiled step", "eager / compiled"],
            rows=rows,
            load_before=load,
            formats={"eager (or value)": ".3g", "compiled step": ".3g", "eager / compiled": ".2f"},
            notes=f"{args.states} initial states, horizon {args.horizon}; per-decision times "
            f"are medians of {args.rounds} rounds, eager and compiled in turn, in one process; "
            f"the compile times are the first calls of this process (torch's compile cache "
            f"as this machine had it).",
        )


if __name__ == "__main__":
    main()
