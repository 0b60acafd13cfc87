"""Practical-equivalence floors: a difference inside its outcome's floor is *equal* (tests.csv,
claims, report cells) whatever its p-value; a real difference still decides."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pdtorch.report import claims
from pdtorch.report.tables import _direction
from pdtorch.stats import FLOORS, compare, find_test, floor, summarize

N = 8  # initial states: all of one sign gives p = 2 / 2**8, Holm x3 = 0.023 < 0.05


def servo(chebyshev_chattering: np.ndarray, baseline_chattering: float = 0.0) -> pd.DataFrame:
    """The issue's servo: discrete and fine_grid never chatter; chebyshev's chattering is given
    per initial state. Rewards and errors are the same for all three (no other effect)."""
    rows = []
    rng = np.random.default_rng(0)
    reward = -1.0 - rng.random(N)
    for method in ("discrete", "fine_grid", "chebyshev"):
        chat = chebyshev_chattering if method == "chebyshev" else np.full(N, baseline_chattering)
        for i in range(N):
            rows.append(
                {
                    "system": "servo",
                    "method": method,
                    "vfunction": "multilinear",
                    "initial_state": i,
                    "avg_reward": reward[i],
                    "discounted_return": 0.0,
                    "ss_error": 0.01,
                    "chattering": chat[i],
                    "success": True,
                    "evals_per_decision": {"discrete": 3, "fine_grid": 101}.get(method, 5),
                    "ms_per_decision": 1.0,
                }
            )
    return pd.DataFrame(rows)


def claim_3(episodes: pd.DataFrame, **floors) -> tuple[claims.Claim, pd.DataFrame]:
    kw = {"seed": 0, "n_resamples": 999}
    tests = compare(episodes, **kw, floors={**FLOORS, **floors}, tolerances={"servo": 0.05})
    summary = summarize(episodes, **kw)
    result = claims.check_claims(summary, tests, episodes, ["servo"], margin=0.01, confidence=0.95)
    return result[2], tests


def test_a_rounding_noise_chattering_is_equal_not_worse():
    # the case: 2.193e-11 against 0 on every initial state (Holm p = 0.023)
    noise = 2.193e-11 * (1 + 0.1 * np.arange(N))
    claim, tests = claim_3(servo(noise))
    t = find_test(tests, "servo", "chebyshev", "discrete", "chattering")
    assert t["p_holm"] < claims.ALPHA  # significant by the test alone ...
    assert t["equal"] and t["floor"] == pytest.approx(1e-3)  # ... but far inside the floor
    rows = {r["baseline"]: r for r in claim.rows}
    assert rows["discrete"]["equal"] == "yes" and not rows["discrete"]["holds"]
    assert "Equal within the practical-equivalence floor" in claim.note
    assert "servo: chebyshev vs discrete" in claim.note
    # the report's cell says equal, not worse (no ▼ from rounding noise)
    cell: dict = {}
    _direction(cell, t, -1.0)
    assert cell["equal"] and not cell["significant"]


def test_a_real_difference_still_decides():
    # the grid methods chatter at 5 % of the action span per step, chebyshev at 1e-11
    claim, tests = claim_3(servo(np.full(N, 1e-11) * (1 + np.arange(N)), 0.05))
    t = find_test(tests, "servo", "chebyshev", "discrete", "chattering")
    assert not t["equal"] and t["p_holm"] < claims.ALPHA
    assert all(r["holds"] for r in claim.rows) and claim.verdict == "reproduced"
    # and the same difference, with a floor set above it, is equal again
    claim, tests = claim_3(servo(np.full(N, 1e-11) * (1 + np.arange(N)), 0.05), chattering=0.1)
    assert find_test(tests, "servo", "chebyshev", "fine_grid", "chattering")["equal"]
    assert claim.verdict == "not reproduced" and "Equal within" in claim.note


def test_the_floor_of_each_outcome_is_its_scale():
    x, y = np.array([-2.0, -4.0]), np.array([-2.0, -2.0])
    assert floor("avg_reward", x, y) == pytest.approx(1e-4 * 2.5)  # mean of (|x| + |y|) / 2
    assert floor("avg_reward", y, x) == floor("avg_reward", x, y)  # one floor either way
    assert floor("ss_error", x, y, tolerance=0.2) == pytest.approx(0.01 * 0.2)
    assert floor("chattering", x, y) == pytest.approx(1e-3)
    assert floor("chattering", x, y, {"chattering": 0.0}) == 0.0
    assert floor("other", x, y) == 0.0


def test_the_floor_is_symmetric_and_a_mirrored_row_stays_equal():
    noise = 1e-9 * (1 + np.arange(N))
    _, tests = claim_3(servo(noise))
    forward = find_test(tests, "servo", "chebyshev", "fine_grid", "chattering")
    backward = find_test(tests, "servo", "fine_grid", "chebyshev", "chattering")
    assert forward["equal"] and backward["equal"] and forward["floor"] == backward["floor"]
    # avg_reward: identical rewards have shift 0, equal under any floor >= 0
    assert find_test(tests, "servo", "chebyshev", "discrete", "avg_reward")["equal"]


def test_the_config_floors_have_documented_defaults():
    import yaml

    from pdtorch import config as cfg

    config = cfg.load("workflow/config/quick.yaml")
    assert config["stats"]["floors"] == FLOORS
    raw = yaml.safe_load(open("workflow/config/quick.yaml"))
    with pytest.raises(cfg.ConfigError, match="chattering"):
        cfg.validate({**raw, "stats": {"floors": {"chattering": -1}}})
