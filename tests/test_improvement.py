"""The continuous-action improvement of the critic (pdtorch.improvement)."""

from __future__ import annotations

import copy
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from pdtorch import config as cfg
from pdtorch import improvement, lqr
from pdtorch.derivation import make
from pdtorch.errors import ConfigError
from pdtorch.fuzzy import FuzzyPartition, make_cores
from pdtorch.sampling import (
    action_grid,
    append_columns,
    sample_core_actions,
    sample_transitions,
)
from pdtorch.solver import solve_sampled
from pdtorch.testing.systems import ScalarLinear
from pdtorch.vfunction import VFunction
from pdtorch.viteration import make_operator

EPS = 1e-10


def scalar_problem(count: int = 81, system: ScalarLinear | None = None):
    """ScalarLinear on [-10, 10] (goal 0 a core) with U = {-5, 0, 5}: its V_0 and transitions."""
    system = system or ScalarLinear()
    partition = FuzzyPartition([make_cores(-10.0, 10.0, count, center=0.0)], [False])
    actions = action_grid(system.discrete_actions())
    transitions = sample_transitions(system, partition, actions)
    v0 = solve_sampled(system, partition, transitions, epsilon=EPS)
    assert v0.converged
    return system, partition, transitions, v0


def delta(vf: VFunction, epsilon: float = EPS) -> float:
    return vf.gamma * epsilon / (1 - vf.gamma)


def test_core_action_sampling_matches_sampling_a_set_of_one_action():
    system, partition, transitions, _ = scalar_problem(41)
    for j, a in enumerate(transitions.actions):
        per_core = a.expand(partition.num_cores, 1).clone()
        one = sample_core_actions(system, partition, per_core)
        assert torch.equal(one.base[:, 0], transitions.base[:, j])
        torch.testing.assert_close(one.frac[:, :, 0], transitions.frac[:, :, j], rtol=0, atol=1e-15)
        torch.testing.assert_close(one.reward[:, 0], transitions.reward[:, j], rtol=0, atol=1e-12)


def test_each_rounds_operator_is_a_gamma_contraction():
    system, partition, transitions, v0 = scalar_problem(41)
    pi, _ = improvement.derive_at_cores(v0, make("chebyshev", degree=6))
    augmented = append_columns(transitions, sample_core_actions(system, partition, pi))
    assert augmented.num_actions == transitions.num_actions + 1
    op = make_operator(augmented)
    gen = torch.Generator().manual_seed(0)
    for _ in range(20):
        v = torch.randn(partition.num_cores, generator=gen, dtype=torch.float64) * 50
        w = v + torch.randn(partition.num_cores, generator=gen, dtype=torch.float64)
        tv, _ = op.backup(v, system.gamma, None, greedy=False)
        tv = tv.clone()
        tw, _ = op.backup(w, system.gamma, None, greedy=False)
        assert float((tv - tw).abs().max()) <= system.gamma * float((v - w).abs().max()) + 1e-12
    # and the augmented operator is never below the discrete one (its action set is larger)
    t_aug, _ = make_operator(augmented).backup(v0.values, system.gamma, None, greedy=False)
    t_u, _ = make_operator(transitions).backup(v0.values, system.gamma, None, greedy=False)
    assert bool((t_aug >= t_u).all())


def test_rounds_are_monotone_and_improve_near_the_goal():
    system, partition, transitions, v0 = scalar_problem()
    method = make("chebyshev", degree=8, refine_steps=10)
    previous = v0.values
    for rounds in (1, 2, 3):
        res = improvement.improve(v0, transitions, method, rounds=rounds, epsilon=EPS)
        assert res.rounds == rounds and all(res.rounds_converged)
        assert res.core_actions.shape == (partition.num_cores, rounds, 1)
        assert float((res.values - previous).min()) >= -2 * delta(v0)
        previous = res.values
    x = partition.core_states()[:, 0]
    near = (x.abs() <= 2.0) & (x != 0)  # at the goal itself V = 0 with u = 0 in U already
    gain = (previous - v0.values)[near]
    assert float(gain.min()) > 1.0  # bang-bang {-5, 0, 5} is costly near the goal; u = -K x not
    # the earlier rounds' actions are kept: round 3's first two columns are round 2's
    r2 = improvement.improve(v0, transitions, method, rounds=2, epsilon=EPS)
    torch.testing.assert_close(res.core_actions[:, :2], r2.core_actions, rtol=0, atol=0)


def test_fine_grid_rounds_reach_the_fixed_point_of_the_fine_action_set():
    """Exact case: with fine_grid(P) at the cores, every augmented action lies in the P-point
    grid A (which contains U), so V_k* <= V_A*; and the rounds are policy iteration on A, so
    they reach V_A* (computed independently: plain fuzzy V-iteration with the action set A)."""
    system, partition, transitions, v0 = scalar_problem(41)
    points = 21  # step 0.5: contains U = {-5, 0, 5}
    fine = action_grid([np.linspace(-5.0, 5.0, points).tolist()])
    v_fine = solve_sampled(
        system, partition, sample_transitions(system, partition, fine), epsilon=EPS
    ).values
    assert float((v_fine - v0.values).max()) > 1.0  # the fine set is much better: not vacuous
    res = improvement.improve(
        v0, transitions, make("fine_grid", points=points), rounds=20, tolerance=1e-9, epsilon=EPS
    )
    assert res.converged and res.rounds < 20
    assert float((res.values - v_fine).max()) <= 2 * delta(v0)  # never above V_A*
    assert float((res.values - v_fine).abs().max()) <= 4 * delta(v0) + 1e-9


def test_improved_critic_converges_to_the_lqr_value_near_the_goal():
    """Exact case: scalar linear system, quadratic reward; near the goal (|K x| < 5, unsaturated)
    the continuous optimum is the discounted LQR value -P x^2. V_0 (U = {-5, 0, 5}) is far
    below it; the rounds of chebyshev at the cores converge to it, as fast as the grid allows:
    each round and each refinement of the grid brings V at x = 0.5, 1, 2 closer."""
    system = ScalarLinear()
    sol, _ = lqr.system_lqr(system)
    xs = torch.tensor([[0.5], [1.0], [2.0]], dtype=torch.float64)
    v_lqr = torch.from_numpy(sol.value(xs.numpy()))
    assert float((sol.K @ xs.numpy().T).max()) < 5.0  # unsaturated there
    method = make("chebyshev", degree=8, refine_steps=10)

    def errors(count, rounds):
        _, _, transitions, v0 = scalar_problem(count, system)
        res = improvement.improve(v0, transitions, method, rounds=rounds, epsilon=EPS)
        improved = dataclasses.replace(v0, values=res.values)
        return ((v0(xs) - v_lqr) / v_lqr).abs(), ((improved(xs) - v_lqr) / v_lqr).abs()

    before, one = errors(81, 1)
    _, three = errors(81, 3)
    _, fine = errors(321, 3)
    assert bool((before > 1.0).all())  # V_0 is over twice the LQR cost-to-go at each point
    assert bool((three <= one).all()) and bool((three < 0.1).all())
    assert bool((fine < three).all())


def test_the_stopping_rule_is_the_tolerance_or_the_rounds():
    _, _, transitions, v0 = scalar_problem(41)
    method = make("chebyshev", degree=4)
    loose = improvement.improve(v0, transitions, method, rounds=5, tolerance=1e9, epsilon=EPS)
    assert loose.rounds == 1 and loose.converged  # the first change is within the tolerance
    tight = improvement.improve(v0, transitions, method, rounds=3, tolerance=0.0, epsilon=EPS)
    assert tight.rounds == 3 and not tight.converged and tight.changes[0] > 0
    assert tight.changes[0] == pytest.approx(
        float((tight_first(v0, transitions) - v0.values).abs().max())
    )


def tight_first(v0, transitions):
    return improvement.improve(v0, transitions, make("chebyshev", degree=4), epsilon=EPS).values


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"rounds": 0}, "rounds must be an integer >= 1, got 0"),
        ({"rounds": 1.5}, "rounds must be an integer >= 1, got 1.5"),
        ({"rounds": True}, "rounds must be an integer >= 1"),
        ({"tolerance": -1.0}, "tolerance must be a finite number >= 0"),
        ({"chunk_size": 0}, "chunk_size must be an integer >= 1"),
    ],
)
def test_bad_rounds_tolerance_or_chunk_is_a_clear_error(kwargs, message):
    _, _, transitions, v0 = scalar_problem(21)
    with pytest.raises(ValueError, match=message):
        improvement.improve(v0, transitions, make("discrete"), **kwargs)


def test_a_method_name_instead_of_a_method_is_a_clear_error():
    _, _, transitions, v0 = scalar_problem(21)
    with pytest.raises(TypeError, match="method must be a pdtorch.derivation.Method, got str"):
        improvement.improve(v0, transitions, "chebyshev")


# ---------------------------------------------------------------------------- config, artifact
def small_config(**improvement_block):
    config = yaml.safe_load((Path(__file__).parents[1] / "workflow/config/quick.yaml").read_text())
    config.pop("gym_eval")
    config["systems"] = {"pendulum": copy.deepcopy(config["systems"]["pendulum"])}
    config["systems"]["pendulum"]["grid"] = [{"count": 20}, {"count": 21, "exponent": 1.5}]
    config["methods"]["chebyshev_refined"] = {"method": "chebyshev", "degree": 4, "refine_steps": 3}
    if improvement_block is not None:
        config["systems"]["pendulum"]["improvement"] = improvement_block
    return config


def test_config_defaults_and_keys_cache_only_downstream():
    config = cfg.validate(small_config())
    block = cfg.improvement_block(config, "pendulum")
    assert block == {
        "method": "chebyshev_refined",
        "params": {},
        "rounds": 1,
        "tolerance": 0,
        "epsilon": None,
        "chunk_size": 2048,
        "objective": "fused",
    }
    label, method = cfg.improvement_method(config, "pendulum")
    assert label == "chebyshev_refined" and method.refine_steps == 3  # the methods block's entry
    two = copy.deepcopy(config)
    two["systems"]["pendulum"]["improvement"]["rounds"] = 2
    other = copy.deepcopy(config)
    other["systems"]["pendulum"]["improvement"]["method"] = "gradient"
    plain = cfg.validate(small_config())
    del plain["systems"]["pendulum"]["improvement"]
    hashes = {cfg.improvement_hash(c, "pendulum") for c in (config, two, other)}
    assert len(hashes) == 3  # method and rounds re-run the stage ...
    assert len({cfg.viteration_hash(c, "pendulum") for c in (config, two, other, plain)}) == 1
    # ... and what follows it: the representations' keys carry the critic's
    assert cfg.critic_hash(config, "pendulum") == cfg.improvement_hash(config, "pendulum")
    assert cfg.critic_hash(plain, "pendulum") == cfg.viteration_hash(plain, "pendulum")
    reps = {cfg.representation_hash(c, "pendulum", "pchip") for c in (config, two, plain)}
    assert len(reps) == 3
    # parameters on top of the method's
    over = copy.deepcopy(config)
    over["systems"]["pendulum"]["improvement"]["params"] = {"refine_steps": 7}
    assert cfg.improvement_method(cfg.validate(over), "pendulum")[1].refine_steps == 7


@pytest.mark.parametrize(
    "block, message",
    [
        ({"method": "simplex"}, r"pendulum\.improvement\.method: unknown method 'simplex'"),
        ({"rounds": 0}, r"systems\.pendulum\.improvement\.rounds: 0 is less than the minimum"),
        ({"rounds": "two"}, r"systems\.pendulum\.improvement\.rounds: 'two' is not of type"),
        ({"tolerance": -1}, r"systems\.pendulum\.improvement\.tolerance"),
        ({"params": {"degree": 0}}, r"systems\.pendulum\.improvement: degree must be at least 1"),
        ({"color": 1}, r"unknown config key systems\.pendulum\.improvement\.color"),
    ],
)
def test_bad_improvement_config_is_one_clear_line(block, message):
    with pytest.raises(ConfigError, match=message):
        cfg.validate(small_config(**block))


def test_cli_improve_writes_a_vfunction_artifact_that_every_representation_builds_from(tmp_path):
    from pdtorch import representations
    from pdtorch.cli import main
    from pdtorch.represent import load_value_function

    config = small_config(rounds=2)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    tr, vf, imp = tmp_path / "t.pt", tmp_path / "v.pt", tmp_path / "vi.pt"
    common = ["--config", str(path), "--system", "pendulum"]
    assert main(["sample", *common, "--out", str(tr)]) == 0
    assert main(["viterate", *common, "--transitions", str(tr), "--out", str(vf)]) == 0
    args = ["improve", *common, "--vfunction", str(vf), "--transitions", str(tr)]
    assert main([*args, "--out", str(imp), "--summary", str(tmp_path / "s.json")]) == 0
    valid = cfg.load(path)
    base = VFunction.load(vf)
    improved = load_value_function(valid, "pendulum", "multilinear", imp)  # the critic's hash
    info = improved.info["improvement"]
    assert info["method"] == "chebyshev_refined" and info["rounds"] == 2
    assert len(info["changes"]) == 2 and len(info["residuals"]) == 2
    assert improved.info["core_actions"].shape == (base.partition.num_cores, 2, 1)
    assert float((improved.values - base.values).min()) >= -2 * delta(base, base.epsilon)
    with pytest.raises(Exception, match="stale; remake it with rule improve"):
        load_value_function(valid, "pendulum", "multilinear", vf)  # not the critic
    # every representation builds from it; bspline adds the critic's per-core actions to U
    for name in ("pchip", "bspline"):
        built = representations.make(name).build(improved)
        assert torch.isfinite(built(base.partition.core_states())).all()
    plain_b = representations.make("bspline").build(base)
    improved_b = representations.make("bspline").build(improved)
    bound = 2 * delta(base, base.epsilon)
    assert float((improved_b.values - plain_b.values).min()) >= -bound
    assert float((improved_b.values - plain_b.values).max()) > 100 * bound


# ---------------------------------------------------------------------------- workflow
TINY = """
run: tiny
seed: 2016
systems:
  pendulum:
    grid: [{count: 20}, {count: 21, exponent: 1.5}]
    viteration: {epsilon: 1.0e-5}
    improvement: {method: chebyshev, rounds: 2}
    evaluation: {horizon: 50, initial_states: 4, trajectories: 1}
    representations:
      multilinear: {}
      pchip: {methods: [discrete, chebyshev]}
      bspline: {layout: lean, algorithm: mpi, methods: [discrete, chebyshev]}
methods:
  discrete: {}
  fine_grid: {points: 11}
  chebyshev: {degree: 4}
stats: {resamples: 200}
"""


@pytest.mark.slow
def test_workflow_feeds_the_improved_critic_downstream_and_reruns_only_from_it(tmp_path):
    """rule improve between viterate and represent/evaluate/gain; a rounds change re-runs
    improve and what follows, never sample or viterate."""
    from conftest import snakemake

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    snakemake(tmp_path, "--cores", "2", configfile=path)
    results = tmp_path / "results" / "tiny" / "pendulum"
    valid = cfg.load(path)
    improved = VFunction.load(
        results / "vfunction.improved.pt", config_hash=cfg.improvement_hash(valid, "pendulum")
    )
    assert improved.info["improvement"]["rounds"] == 2
    for rep in ("pchip", "bspline"):  # built from the improved critic: its hash in their keys
        data = torch.load(results / f"vfunction.{rep}.pt", weights_only=True)
        assert data["config_hash"] == cfg.representation_hash(valid, "pendulum", rep)
    path.write_text(TINY.replace("rounds: 2", "rounds: 1"))
    plan = snakemake(tmp_path, "--cores", "2", "-n", configfile=path).stdout
    jobs = dict(re.findall(r"^(\w+)\s+(\d+)$", plan, flags=re.M))
    assert "sample" not in jobs and "viterate" not in jobs
    assert jobs["improve"] == "1" and jobs["represent"] == "2" and "gain" in jobs
