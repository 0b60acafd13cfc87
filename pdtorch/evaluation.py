"""Closed-loop evaluation: long-horizon rollouts of a derived policy and per-episode metrics.

A policy is a derivation method applied to the objective G of a V-function (eq. 7): at
every time step the method chooses actions for the whole batch of current states in one
``derive`` call, and the system advances all of them together.

Metrics of an episode of horizon ``T`` with rewards ``r_0 .. r_{T-1}`` (``r_k = r(x_k, u_k)``):

- ``avg_reward``: eq. (5) for a finite run, ``(1/T) sum_k r_k`` over the ``T`` steps (the
  paper's sum starts at ``k = 1``; we count every step the policy takes).
- ``discounted_return``: ``sum_k gamma^k r_k``.
- The *final window* is the last ``w = ceil(T/4)`` steps (the final 25 % of the horizon):
  ``ss_error`` is the mean ``system.state_error`` of the ``w`` states reached in it,
  ``x_{T-w+1} .. x_T``; ``chattering`` the mean over its steps ``k = T-w .. T-1`` (``k >= 1``)
  of ``|u_k - u_{k-1}| / (high - low)``, averaged over action dimensions; ``success`` is
  true when every one of those ``w`` states is within ``system.success_tolerance``.
- ``evals_per_decision``: model evaluations of G per decision (deterministic cost);
  ``ms_per_decision``: wall time of ``derive`` per decision (batch time / batch size).

Systems with terminal (absorbing) states: once a row reaches a terminal state its episode
is over. The row is frozen: its state stays the terminal state, its action repeats the last
applied one (zeros if it never acted), its reward is 0 from then on, and it takes no further
decisions; ``Rollout.lengths`` holds the number of steps each row actually took. A reward of 0
after termination matches V-iteration, where a terminal state has no future value, and makes
``avg_reward`` (still divided by ``T``) comparable between rows that end early and rows that
do not.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import logging
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from .derivation.base import Method, Objective, make_objective
from .errors import NonFiniteError, vector_text
from .progress import bar as tqdm
from .representations import DEFAULT
from .systems.base import DTYPE, System, initial_states
from .vfunction import ValueFunction

if TYPE_CHECKING:
    import pandas as pd

log = logging.getLogger("pdtorch.evaluation")

TABLE_COLUMNS = [
    "system",
    "method",
    "vfunction",
    "initial_state",
    "avg_reward",
    "discounted_return",
    "ss_error",
    "chattering",
    "success",
    "evals_per_decision",
    "ms_per_decision",
]
TRAJECTORY_ARRAYS = ("states", "actions", "rewards", "initial_state")


@dataclasses.dataclass
class Rollout:
    """A batch of closed-loop episodes.

    ``states`` ``(T+1, B, n)``, ``actions`` ``(T, B, m)`` (as applied, i.e. clipped),
    ``rewards`` ``(T, B)``, ``lengths`` ``(B,)`` steps taken before termination (``T`` if
    never), ``evaluations`` model evaluations of G per decision, ``seconds_per_decision``
    wall time of ``derive`` per decision; ``system`` and ``gamma`` for the metrics.
    """

    states: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    evaluations: float
    seconds_per_decision: float
    lengths: torch.Tensor
    system: System
    gamma: float

    @property
    def horizon(self) -> int:
        return self.rewards.shape[0]

    @property
    def batch_size(self) -> int:
        return self.rewards.shape[1]


def rollout(
    objective: Objective,
    method: Method,
    x0: torch.Tensor,
    horizon: int,
    *,
    progress: bool = False,
    label: str | None = None,
) -> Rollout:
    """Run ``method`` on ``objective`` in closed loop from each row of ``x0`` ``(B, n)``.

    ``horizon`` steps, one ``derive`` call per time step for all still-running rows; see
    the module docstring for how terminal states freeze a row. Every step's actions, next
    states and rewards must be finite: the first that is not raises
    :class:`~pdtorch.errors.NonFiniteError` naming ``label`` (default ``system/method``),
    the episode's initial state, the step, the state and the action.
    """
    system = objective.system
    if int(horizon) != horizon or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
    horizon = int(horizon)
    if x0.ndim != 2 or x0.shape[1] != system.state_dim or x0.shape[0] < 1:
        raise ValueError(
            f"{system.name}: initial states must have shape (B >= 1, {system.state_dim}), "
            f"got {tuple(x0.shape)}"
        )
    b, n, m = x0.shape[0], system.state_dim, system.action_dim
    x = x0.to(DTYPE).clone()
    label = label or f"{system.name}/{method.name}"
    bad = ~torch.isfinite(x).all(1)
    if bool(bad.any()):
        i = int(bad.nonzero()[0])
        raise NonFiniteError(f"{label}: initial state {i} is {vector_text(x[i].tolist())}")
    states = torch.empty(horizon + 1, b, n, dtype=DTYPE)
    actions = torch.zeros(horizon, b, m, dtype=DTYPE)
    rewards = torch.zeros(horizon, b, dtype=DTYPE)
    lengths = torch.full((b,), horizon, dtype=torch.long)
    states[0] = x
    u_last = torch.zeros(b, m, dtype=DTYPE)
    terminal = system.has_terminal_states
    active = ~system.terminal(x) if terminal else torch.ones(b, dtype=torch.bool)
    lengths[~active] = 0
    seconds, evaluations, decisions = 0.0, 0, 0
    for k in tqdm(range(horizon), desc=f"{system.name}/{method.name}", disable=not progress):
        if not terminal or bool(active.all()):
            rows, xa = None, x
        else:
            rows = active.nonzero().squeeze(1)
            if rows.numel() == 0:  # every episode is over: the rest stays frozen
                states[k + 1 :] = x
                actions[k:] = u_last
                break
            xa = x[rows]
        start = time.perf_counter()
        derivation = method.derive(objective, xa)
        seconds += time.perf_counter() - start
        evaluations += int(derivation.evaluations) * xa.shape[0]
        decisions += xa.shape[0]
        with torch.no_grad():
            u = system.clip_action(derivation.actions.detach().to(DTYPE))
            x_next, r, done = objective.transition(xa, u)
        _check_finite(label, x0, rows, k, xa, u, x_next, r)
        if rows is None:
            x, u_last, rewards[k] = x_next, u, r
            rows = torch.arange(b)
        else:
            x, u_last = x.clone(), u_last.clone()
            x[rows], u_last[rows], rewards[k, rows] = x_next, u, r
        if terminal:
            ended = rows[done]
            active[ended] = False
            lengths[ended] = k + 1
        states[k + 1] = x
        actions[k] = u_last
    per_decision = evaluations / decisions if decisions else 0.0
    return Rollout(
        states=states,
        actions=actions,
        rewards=rewards,
        evaluations=int(per_decision) if float(per_decision).is_integer() else per_decision,
        seconds_per_decision=seconds / decisions if decisions else 0.0,
        lengths=lengths,
        system=system,
        gamma=float(objective.gamma),
    )


def _check_finite(
    label: str,
    x0: torch.Tensor,
    rows: torch.Tensor | None,
    step: int,
    x: torch.Tensor,
    u: torch.Tensor,
    x_next: torch.Tensor,
    r: torch.Tensor,
) -> None:
    """Raise :class:`NonFiniteError` for the first row of a step whose action, next state or
    reward is NaN or infinite: one check over the whole batch per step. ``rows``: the batch
    rows that stepped (None: all), so that the message names the episode's initial state."""
    finite = torch.isfinite(u).all(1) & torch.isfinite(x_next).all(1) & torch.isfinite(r)
    if bool(finite.all()):
        return
    i = int((~finite).nonzero()[0])
    row = i if rows is None else int(rows[i])
    if not bool(torch.isfinite(u[i]).all()):
        cause = (
            "the method derived a non-finite action (its objective G is NaN or infinite for "
            "some candidate: the system's model or the V-function is not finite there)"
        )
    else:
        cause = "the system's transition is not finite there (sampling checks only the cores)"
    state, action, after = (vector_text(v[i].tolist()) for v in (x, u, x_next))
    raise NonFiniteError(
        f"{label}: the episode from initial state {row} {vector_text(x0[row].tolist())} at "
        f"step {step}: state {state} under action {action} gave next state {after} and "
        f"reward {float(r[i]):.6g}; {cause}"
    )


def final_window(horizon: int) -> int:
    """Steps in the final 25 % of a horizon: ``ceil(T / 4)``, at least 1."""
    return max(1, math.ceil(horizon / 4))


def episode_metrics(roll: Rollout) -> dict[str, torch.Tensor]:
    """Per-row metrics ``(B,)`` of a rollout (see the module docstring for the definitions)."""
    system, t = roll.system, roll.horizon
    w = final_window(t)
    discount = roll.gamma ** torch.arange(t, dtype=DTYPE)
    error = system.state_error(roll.states[t - w + 1 :].clone())  # (w, B)
    low, high = (v.to(DTYPE) for v in system.action_bounds())
    span = torch.where(high > low, high - low, torch.ones_like(high))  # a fixed action: no change
    first = max(1, t - w)
    if first < t:
        change = (roll.actions[first:] - roll.actions[first - 1 : t - 1]).abs() / span
        chattering = change.mean(dim=(0, 2))
    else:  # a one-step run has no change of action
        chattering = torch.zeros(roll.batch_size, dtype=DTYPE)
    return {
        "avg_reward": roll.rewards.mean(dim=0),
        "discounted_return": (discount[:, None] * roll.rewards).sum(dim=0),
        "ss_error": error.mean(dim=0),
        "chattering": chattering,
        "success": (error <= system.success_tolerance).all(dim=0),
    }


def episode_columns(
    system_name: str,
    method_name: str,
    roll: Rollout,
    initial_state: list[int] | None = None,
    vfunction: str = DEFAULT,
) -> dict[str, list]:
    """The episode table as plain columns (Python values), keyed and ordered by
    :data:`TABLE_COLUMNS`; :func:`episode_table` makes a DataFrame of them."""
    metrics = episode_metrics(roll)
    b = roll.batch_size
    index = list(range(b)) if initial_state is None else [int(i) for i in initial_state]
    if len(index) != b:
        raise ValueError(f"{len(index)} initial_state indices for a batch of {b} episodes")
    columns = {
        "system": [system_name] * b,
        "method": [method_name] * b,
        "vfunction": [vfunction] * b,
        "initial_state": index,
        **{k: v.tolist() for k, v in metrics.items()},
        "evals_per_decision": [int(roll.evaluations)] * b,
        "ms_per_decision": [1e3 * roll.seconds_per_decision] * b,
    }
    return {name: columns[name] for name in TABLE_COLUMNS}


def episode_table(
    system_name: str,
    method_name: str,
    roll: Rollout,
    initial_state: list[int] | None = None,
    vfunction: str = DEFAULT,
) -> pd.DataFrame:
    """One row per initial state, columns :data:`TABLE_COLUMNS`.

    ``vfunction`` names the V-function representation; ``initial_state`` indexes the rows in
    the run's set of initial states (default 0..B-1).
    """
    return _frame(episode_columns(system_name, method_name, roll, initial_state, vfunction))


def _frame(columns: dict[str, list]) -> pd.DataFrame:
    """The DataFrame of :func:`episode_columns` (pandas imported only here)."""
    import pandas as pd

    return pd.DataFrame(
        {**columns, "initial_state": np.asarray(columns["initial_state"], dtype=np.int64)}
    )


def csv_text(columns: dict[str, list]) -> str:
    """The CSV of plain columns, byte for byte what ``pandas.DataFrame(columns).to_csv(
    index=False)`` writes (floats by ``repr``, NaN empty), without importing pandas: an
    evaluation job then starts 0.3 s sooner."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in zip(*columns.values(), strict=True):
        writer.writerow("" if isinstance(v, float) and math.isnan(v) else v for v in row)
    return buf.getvalue()


def evaluate_columns(
    vfunction: ValueFunction,
    method: Method,
    x0: torch.Tensor,
    horizon: int,
    trajectory_rows: list[int] | range,
    *,
    progress: bool = False,
    representation: str = DEFAULT,
    system_name: str | None = None,
    objective: str = "fused",
) -> tuple[dict[str, list], dict[str, np.ndarray]]:
    """:func:`evaluate` with the episode table as plain columns (:func:`episode_columns`)."""
    rows = [int(r) for r in trajectory_rows]
    bad = [r for r in rows if not 0 <= r < x0.shape[0]]
    if bad:
        raise ValueError(f"trajectory rows {bad} outside the {x0.shape[0]} initial states")
    system_name = system_name or vfunction.system.name
    label = f"system {system_name}, method {method.name} ({representation} V-function)"
    g = make_objective(vfunction, objective)
    kind, why = g.route()
    log.info("%s/%s/%s: objective %s (%s)", system_name, representation, method.name, kind, why)
    roll = rollout(g, method, x0, horizon, progress=progress, label=label)
    columns = episode_columns(system_name, method.name, roll, vfunction=representation)
    idx = torch.tensor(rows, dtype=torch.long)
    trajectories = {
        "states": roll.states[:, idx].permute(1, 0, 2).contiguous().numpy(),
        "actions": roll.actions[:, idx].permute(1, 0, 2).contiguous().numpy(),
        "rewards": roll.rewards[:, idx].T.contiguous().numpy(),
        "initial_state": np.asarray(rows, dtype=np.int64),
        # what G ran as, for the report (strings: read back without pickle)
        "objective": np.asarray([kind]),
        "objective_reason": np.asarray([why]),
    }
    return columns, trajectories


def evaluate(
    vfunction: ValueFunction,
    method: Method,
    x0: torch.Tensor,
    horizon: int,
    trajectory_rows: list[int] | range | tuple = (),
    **options,
) -> tuple[pd.DataFrame, dict[str, np.ndarray]]:
    """Roll out ``method`` on ``vfunction`` from ``x0``: (episode table, trajectories).

    ``options`` are :func:`evaluate_columns`'s: ``progress``, ``representation`` (the table's
    ``vfunction``), ``system_name`` (the table's ``system``, a config entry's name; default
    the system's) and ``objective`` (``"fused"`` or ``"eager"``, :func:`make_objective`).

    The trajectories of ``trajectory_rows`` (default: none) are numpy arrays ``states``
    ``(K, T+1, n)``, ``actions`` ``(K, T, m)``, ``rewards`` ``(K, T)`` and ``initial_state``
    ``(K,)``, and ``objective``/``objective_reason`` ``(1,)`` strings: which objective G ran as
    and why (:meth:`~pdtorch.derivation.base.Objective.route`).
    """
    columns, trajectories = evaluate_columns(
        vfunction, method, x0, horizon, trajectory_rows, **options
    )
    return _frame(columns), trajectories


# ---------------------------------------------------------------------------- CLI
def evaluation_settings(config: dict, system: str) -> dict:
    """``systems.<system>.evaluation`` of a validated config (horizon, initial_states, ...)."""
    from . import config as cfg

    ev = cfg.system_config(config, system).get("evaluation")
    if not isinstance(ev, dict):
        raise cfg.ConfigError(
            f"systems.{system}.evaluation: needed to evaluate {system!r} "
            f"(a mapping with horizon, initial_states, trajectories), got {ev!r}"
        )
    return {k: ev[k] for k in ("horizon", "initial_states", "trajectories", "objective")}


def cmd_evaluate(args: argparse.Namespace) -> None:
    from . import config as cfg
    from .io import atomic_write, save_code_sidecar
    from .represent import load_value_function

    config = cfg.load(args.config)
    system = cfg.build_system(config, args.system)
    settings = evaluation_settings(config, args.system)
    method = cfg.build_method(config, args.method, args.system)
    vfunction = load_value_function(config, args.system, args.representation, args.vfunction)
    x0 = initial_states(system, settings["initial_states"], int(config["seed"]))
    rows = range(min(settings["trajectories"], settings["initial_states"]))
    columns, trajectories = evaluate_columns(
        vfunction,
        method,
        x0,
        settings["horizon"],
        rows,
        progress=args.progress,
        representation=args.representation,
        system_name=args.system,
        objective=settings["objective"],
    )
    text = csv_text(columns)  # no pandas in this job: see csv_text
    atomic_write(args.out_table, lambda tmp: Path(tmp).write_text(text))
    code = cfg.evaluation_code(config, args.system, args.representation, args.method)
    save_code_sidecar(args.out_table, code)

    def write_npz(tmp: str) -> None:
        with open(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a name
            np.savez_compressed(f, **trajectories)

    atomic_write(args.out_trajectories, write_npz)
    log.info(
        "%s/%s/%s: %d episodes x %d steps, mean avg_reward %.4g, success %.0f %%, "
        "%s evals and %.3g ms per decision",
        args.system,
        args.representation,
        method.name,
        len(columns["avg_reward"]),
        settings["horizon"],
        float(np.mean(columns["avg_reward"])),
        100 * float(np.mean(columns["success"])),
        columns["evals_per_decision"][0],
        columns["ms_per_decision"][0],
    )


def register_cli(sub, stage) -> None:
    """Add ``pdtorch evaluate`` to the command line."""
    p = stage("evaluate", cmd_evaluate, "closed-loop evaluation of one method on one system")
    p.add_argument("--system", required=True)
    p.add_argument("--method", required=True, help="a method of the config's `methods` block")
    p.add_argument(
        "--representation",
        default=DEFAULT,
        help=f"V-function representation of --vfunction (default: {DEFAULT})",
    )
    p.add_argument(
        "--vfunction",
        required=True,
        help="V-function artifact from `pdtorch viterate` (multilinear) or `pdtorch represent`",
    )
    p.add_argument("--out-table", required=True, help="episode table (.csv) to write")
    p.add_argument("--out-trajectories", required=True, help="trajectories (.npz) to write")
