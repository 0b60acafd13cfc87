"""Sampling is bitwise reproducible: any thread count, competing load, any MKL code path."""

from __future__ import annotations

import os
import subprocess
import sys
import types
from pathlib import Path

import pytest
import torch
from conftest import QUICK

from pdtorch import config as cfg
from pdtorch.sampling import Transitions, sample_transitions

FIELDS = ("base", "frac", "reward", "terminal", "actions")


def sample(name: str) -> Transitions:
    config = cfg.load(QUICK)
    system = cfg.build_system(config, name)
    partition = cfg.build_partition(config, name, system)
    return sample_transitions(system, partition, cfg.build_actions(config, name, system))


def assert_bitwise_equal(a: Transitions, b: Transitions, what: str) -> None:
    for field in FIELDS:
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and x.shape == y.shape, (what, field)
        # bitwise, not ==: compares the bytes (also NaN and -0.0)
        same = torch.equal(x.view(torch.uint8), y.view(torch.uint8))
        assert same, f"{what}: {field} differs in {int((x != y).sum())} entries"


@pytest.fixture
def competing_load():
    """Two busy processes (one per core of a 2-core machine), ended by their PIDs."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


@pytest.mark.parametrize("name", ["gym_pendulum", "double_pendulum"])
def test_sampling_is_bitwise_identical_20_times_1_and_2_threads_under_load(name, competing_load):
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        reference = sample(name)
        for threads_now in (1, 2):
            torch.set_num_threads(threads_now)
            for rep in range(20):
                assert_bitwise_equal(sample(name), reference, f"{threads_now} threads, rep {rep}")
                assert torch.get_num_threads() == threads_now  # restored after sampling
    finally:
        torch.set_num_threads(threads)


SCRIPT = """
import sys, torch
from pdtorch import config as cfg
from pdtorch.sampling import sample_transitions
config_path, name, out, threads, fields = sys.argv[1:]
torch.set_num_threads(int(threads))
config = cfg.load(config_path)
s = cfg.build_system(config, name)
p = cfg.build_partition(config, name, s)
t = sample_transitions(s, p, cfg.build_actions(config, name, s))
torch.save({f: getattr(t, f) for f in fields.split(",")}, out)
"""


def sample_in_process(tmp_path: Path, name: str, tag: str, threads: int, **env) -> Transitions:
    out = tmp_path / f"{name}-{tag}.pt"
    full_env = {k: v for k, v in os.environ.items() if k != "MKL_CBWR"}
    full_env.update(env)
    subprocess.run(
        [sys.executable, "-c", SCRIPT, str(QUICK), name, str(out), str(threads), ",".join(FIELDS)],
        check=True,
        env=full_env,
    )
    return types.SimpleNamespace(**torch.load(out, weights_only=True))  # the compared fields


@pytest.mark.parametrize("name", ["pendulum", "double_pendulum"])
def test_sampling_does_not_depend_on_the_cpu_code_path(tmp_path, name):
    """A fresh process, and one on MKL's AVX2 path (as on an older cluster node), agree.

    Without pinning MKL's code path, torch's float64 sin/cos of large tensors differ in the
    last bit between these (measured: 16 memberships of the quick pendulum, 2,693 of the
    double pendulum).
    """
    plain = sample_in_process(tmp_path, name, "plain", 2)
    avx2 = sample_in_process(
        tmp_path, name, "avx2", 1, MKL_ENABLE_INSTRUCTIONS="AVX2", ATEN_CPU_CAPABILITY="avx2"
    )
    assert_bitwise_equal(plain, avx2, f"{name}: default vs AVX2 code path")


def test_v_iteration_does_not_depend_on_the_thread_count():
    """CSR rows are summed by one thread each: 1, 2 and 8 threads agree bitwise."""
    from pdtorch.viteration import fuzzy_v_iteration

    config = cfg.load(QUICK)
    transitions = sample("pendulum")
    gamma = cfg.build_system(config, "pendulum").gamma
    threads = torch.get_num_threads()
    results = []
    try:
        for n in (1, 2, 8):
            torch.set_num_threads(n)
            results.append(fuzzy_v_iteration(transitions, gamma, 1e-5))
    finally:
        torch.set_num_threads(threads)
    for r in results[1:]:
        assert torch.equal(r.values, results[0].values) and r.residuals == results[0].residuals
