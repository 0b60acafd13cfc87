"""The run plan and the results layout: what a run computes, and where each result lives.

One owner: the Snakefile and its rules, the stages (``gain``, ``report``, provenance) and the
terminal warnings ask this module; none of them lists jobs or builds a result path itself.
Every function takes a *validated* config (:func:`pdtorch.config.validate`).

What runs (in the order the workflow schedules and the report shows it):

- :func:`systems` -- every system entry (rules ``sample`` and ``viterate``);
- :func:`improved` -- the entries with an ``improvement`` block (rule ``improve``); on them
  :func:`critic` is the improved V-function, which their represent, evaluate and gain jobs
  read instead of V-iteration's;
- :func:`referenced` -- the entries with a ``reference`` block (rule ``reference``: a
  certified fine-grid optimum, :mod:`pdtorch.reference`; rule ``regret`` measures the
  methods against it);
- :func:`evaluated_systems` -- the entries with an ``evaluation`` block;
- :func:`representations` -- the representations of one system (config order, ``DEFAULT``
  among them on an evaluated system);
- :func:`methods` -- the methods evaluated on one system x representation;
- :func:`evaluations` -- ``(system, representation, method)`` of every ``evaluate`` job;
- :func:`represented` -- ``(system, representation)`` of every ``represent`` job (every
  evaluated representation but ``DEFAULT``, which is the V-iteration artifact itself);
- :func:`gain_systems`, :func:`gain_skipped`, :func:`gains` -- the evaluated systems with an
  LQR anchor at the goal, the others with the reason, and ``(system, representation)`` of
  every ``gain`` job;
- :func:`gym_systems` -- the systems whose V-functions ``gym_eval`` reads (``[]``: no
  ``gym_eval`` block); :func:`has_gym` -- whether the run has one;
- :func:`studies` -- the ``resolution`` studies: study -> its levels (system entries),
  coarse to fine.

Where results live: :class:`Layout` (``Layout.of(config)`` is ``results/<run>`` and
``reports/<run>``). Its methods return paths; called with Snakemake wildcards such as
``"{system}"`` they return the rules' patterns::

    layout.config()                                   results/<run>/config.yaml
    layout.transitions(system)                        <system>/transitions.pt
    layout.vfunction(system, representation=DEFAULT)  <system>/vfunction.pt | vfunction.<rep>.pt
    layout.viteration_summary(system)                 <system>/viteration.json
    layout.improved_vfunction(system)                 <system>/vfunction.improved.pt
    layout.improvement_summary(system)                <system>/improvement.json
    layout.evaluation(system, representation, method, ext="csv")
                                                      <system>/eval/<method>.<ext> (DEFAULT),
                                                      <system>/eval/<rep>/<method>.<ext>
    layout.gain(system, representation)               <system>/gain/<rep>.csv
    layout.reference(system, ext="csv")               <system>/reference.<ext> (csv, json)
    layout.regret(), .regret_summary()                regret.csv, regret_summary.csv
    layout.episodes(), .summary(), .tests()           episodes.csv, summary.csv, tests.csv
    layout.gym_table(), .gym_episodes()               gym_eval.csv, gym_eval_episodes.csv
    layout.report(), .figures()                       reports/<run>/report.html, figures/
    layout.verification()                             reports/<run>/verification.json
    layout.log(rule, *job), .benchmark(rule, *job)    logs/<rule>/<job>.log, benchmarks/...tsv

:func:`evaluation_name` is the part of an evaluation's path that names it (``<method>`` on
``DEFAULT``, ``<rep>/<method>`` otherwise; :func:`parse_evaluation` inverts it).

Scheduling: :data:`PRIORITY` is every rule in pipeline order with its Snakemake priority,
:data:`RULES` their names, :func:`evaluation_priority` an evaluate job's. Priorities change
the order of jobs only, never a result.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, NamedTuple

from . import config as cfg
from .representations import DEFAULT

__all__ = [
    "DEFAULT",
    "PRIORITY",
    "RULES",
    "TWO_THREAD_CORES",
    "Evaluation",
    "Layout",
    "critic",
    "evaluated_systems",
    "evaluation_name",
    "evaluation_priority",
    "evaluations",
    "gain_skipped",
    "gain_systems",
    "gains",
    "gym_systems",
    "has_gym",
    "improved",
    "methods",
    "parse_evaluation",
    "referenced",
    "represented",
    "representations",
    "studies",
    "viterate_threads",
    "systems",
]


# ---------------------------------------------------------------------------- what runs
class Evaluation(NamedTuple):
    """One ``evaluate`` job: ``method`` derived from ``representation`` of ``system``."""

    system: str
    representation: str
    method: str


def systems(config: dict[str, Any]) -> list[str]:
    """Every system entry, config order: each is sampled and V-iterated."""
    return list(config["systems"])


def improved(config: dict[str, Any]) -> list[str]:
    """The system entries with an ``improvement`` block, config order (rule ``improve``)."""
    return [s for s in systems(config) if cfg.improvement_block(config, s) is not None]


def critic(config: dict[str, Any], layout: Layout, system: str, representation: str = DEFAULT):
    """The V-function artifact a job on ``representation`` of ``system`` reads: DEFAULT's is
    the improved critic on a system with an ``improvement`` block, else V-iteration's (and
    every other representation's is rule represent's, built from that)."""
    if representation == DEFAULT and cfg.improvement_block(config, system) is not None:
        return layout.improved_vfunction(system)
    return layout.vfunction(system, representation)


def referenced(config: dict[str, Any]) -> list[str]:
    """The system entries with a ``reference`` block, config order (rule ``reference``)."""
    return [s for s in systems(config) if cfg.reference_block(config, s) is not None]


def evaluated_systems(config: dict[str, Any]) -> list[str]:
    """The system entries with an ``evaluation`` block, config order."""
    return [s for s, c in config["systems"].items() if c.get("evaluation")]


def representations(config: dict[str, Any], system: str) -> list[str]:
    """The representations of ``system`` (``systems.<system>.representations``, config order)."""
    return list(cfg.system_config(config, system).get("representations") or {DEFAULT: {}})


def methods(config: dict[str, Any], system: str, representation: str = DEFAULT) -> list[str]:
    """The methods evaluated on ``representation`` of ``system`` (config order)."""
    return cfg.representation_methods(config, system, representation)


def evaluations(config: dict[str, Any]) -> list[Evaluation]:
    """Every evaluate job: evaluated system x its representations x their methods."""
    return [
        Evaluation(s, r, m)
        for s in evaluated_systems(config)
        for r in representations(config, s)
        for m in methods(config, s, r)
    ]


def represented(config: dict[str, Any]) -> list[tuple[str, str]]:
    """``(system, representation)`` of every represent job: the evaluated ones but DEFAULT."""
    return list(dict.fromkeys((s, r) for s, r, _ in evaluations(config) if r != DEFAULT))


def _anchor_reason(config: dict[str, Any], system: str) -> str | None:
    return cfg.build_system(config, system).lqr_anchor()


def gain_systems(config: dict[str, Any]) -> list[str]:
    """The evaluated system entries whose goal is an LQR anchor (rule ``gain`` runs on them)."""
    return [s for s in evaluated_systems(config) if _anchor_reason(config, s) is None]


def gain_skipped(config: dict[str, Any]) -> dict[str, str]:
    """Evaluated system entries without an LQR anchor -> the reason (stated in the report)."""
    reasons = {s: _anchor_reason(config, s) for s in evaluated_systems(config)}
    return {s: r for s, r in reasons.items() if r is not None}


def gains(config: dict[str, Any]) -> list[tuple[str, str]]:
    """``(system, representation)`` of every gain job."""
    return [(s, r) for s in gain_systems(config) for r in representations(config, s)]


def has_gym(config: dict[str, Any]) -> bool:
    """Whether the run evaluates its policies in Gymnasium (a ``gym_eval`` block)."""
    return bool(config.get("gym_eval"))


def gym_systems(config: dict[str, Any]) -> list[str]:
    """The systems whose V-functions rule ``gym_eval`` reads, sorted (``[]``: no block)."""
    if not has_gym(config):
        return []
    return sorted({env["system"] for env in cfg.gym_eval_key(config)["envs"].values()})


def studies(config: dict[str, Any]) -> dict[str, list[str]]:
    """The ``resolution`` studies: study name -> its system entries, coarse to fine."""
    return cfg.studies(config)


def evaluation_name(representation: str, method: str) -> str:
    """What names an evaluation in its paths: ``method`` on DEFAULT, else ``rep/method``."""
    return method if representation == DEFAULT else f"{representation}/{method}"


def parse_evaluation(name: str) -> tuple[str, str]:
    """``(representation, method)`` of an :func:`evaluation_name`."""
    representation, _, method = name.rpartition("/")
    return representation or DEFAULT, method


# ---------------------------------------------------------------------------- where
@dataclasses.dataclass(frozen=True)
class Layout:
    """The paths of one run's results (``results``) and report (``reports``)."""

    results: Path
    reports: Path

    @classmethod
    def of(cls, config: dict[str, Any], root: str | Path = ".") -> Layout:
        """``<root>/results/<run>`` and ``<root>/reports/<run>`` of ``config``'s run."""
        root = Path(root)
        run = config["run"]
        return cls(root / "results" / run, root / "reports" / run)

    @classmethod
    def at(cls, results: str | Path) -> Layout:
        """The layout of the results directory ``results`` (its report beside, by run name)."""
        results = Path(results)
        return cls(results, results.parent.parent / "reports" / results.name)

    def config(self) -> Path:
        """The effective (validated, defaulted) config the ``pdtorch`` commands read."""
        return self.results / "config.yaml"

    def transitions(self, system: str) -> Path:
        return self.results / system / "transitions.pt"

    def vfunction(self, system: str, representation: str = DEFAULT) -> Path:
        """The V-function artifact: V-iteration's for DEFAULT, rule represent's otherwise."""
        name = "vfunction.pt" if representation == DEFAULT else f"vfunction.{representation}.pt"
        return self.results / system / name

    def viteration_summary(self, system: str) -> Path:
        return self.results / system / "viteration.json"

    def improved_vfunction(self, system: str) -> Path:
        """Rule improve's V-function (:mod:`pdtorch.improvement`)."""
        return self.results / system / "vfunction.improved.pt"

    def improvement_summary(self, system: str) -> Path:
        return self.results / system / "improvement.json"

    def evaluation_dir(self, system: str) -> Path:
        return self.results / system / "eval"

    def evaluation(self, system: str, representation: str, method: str, ext: str = "csv") -> Path:
        """An evaluate job's episode table (``csv``) or trajectories (``npz``)."""
        return self.evaluation_dir(system) / f"{evaluation_name(representation, method)}.{ext}"

    def reference(self, system: str, ext: str = "csv") -> Path:
        """Rule reference's episode table (``csv``) or summary (``json``)."""
        return self.results / system / f"reference.{ext}"

    def regret(self) -> Path:
        """Rule regret's per-episode regret table."""
        return self.results / "regret.csv"

    def regret_summary(self) -> Path:
        """Rule regret's summary: mean regret with its CI, the share of discrete's closed."""
        return self.results / "regret_summary.csv"

    def gain(self, system: str, representation: str) -> Path:
        return self.results / system / "gain" / f"{representation}.csv"

    def episodes(self) -> Path:
        return self.results / "episodes.csv"

    def summary(self) -> Path:
        return self.results / "summary.csv"

    def tests(self) -> Path:
        return self.results / "tests.csv"

    def gym_table(self) -> Path:
        return self.results / "gym_eval.csv"

    def gym_episodes(self) -> Path:
        return self.results / "gym_eval_episodes.csv"

    def report(self) -> Path:
        return self.reports / "report.html"

    def figures(self) -> Path:
        return self.reports / "figures"

    def verification(self) -> Path:
        """The last ``pdtorch verify`` stamp of the run, beside its report (never written
        under ``results``)."""
        return self.reports / "verification.json"

    def log(self, rule: str, *job: str) -> Path:
        """A job's log: ``logs/<rule>/<job...>.log`` (``logs/<rule>.log`` for a one-job rule)."""
        return self._per_job(self.results / "logs", rule, job, "log")

    def benchmark(self, rule: str, *job: str) -> Path:
        """A job's Snakemake benchmark: ``benchmarks/<rule>/<job...>.tsv``."""
        return self._per_job(self.results / "benchmarks", rule, job, "tsv")

    def benchmarks(self) -> Path:
        """The directory of every job's benchmark (read by the report's provenance)."""
        return self.results / "benchmarks"

    @staticmethod
    def _per_job(base: Path, rule: str, job: tuple[str, ...], ext: str) -> Path:
        if not job:
            return base / f"{rule}.{ext}"
        return base / rule / Path(*job[:-1]) / f"{job[-1]}.{ext}"


# ---------------------------------------------------------------------------- scheduling
# Every rule, in pipeline order (the report's runtime table shows them so), with its Snakemake
# priority: a new rule is one line here. The scheduler starts the set of ready jobs with the
# largest sum of priorities that fits the free cores: viterate (two threads on a large grid,
# viterate_threads) beats any two one-thread jobs, so the V-iterations run first instead of
# waiting for a gap that never comes; sample goes first, then represent and gym_eval (long
# jobs started early), then the evaluations (evaluation_priority), longest first.
PRIORITY = {
    "sample": 3,
    "viterate": 10,
    "improve": 5,  # after the V-iterations, before represent: everything after waits for it
    "represent": 3,
    "reference": 4,  # long and independent of the run's V-functions: start it early
    "evaluate": 0,
    "gain": 0,
    "gym_eval": 3,
    "stats": 0,
    "regret": 0,
    "report": 0,
}
RULES = tuple(PRIORITY)


# A V-iteration on a grid of at least this many cores runs two threads (the 3-D mountain car's
# 275,625 cores: 25 s against 42 s with one; the same bits either way, each CSR row is summed
# by one thread); a smaller one is mostly start-up and runs one, so two run side by side.
# A profile's set-threads overrides it (the SLURM profile does).
TWO_THREAD_CORES = 100_000


def viterate_threads(config: dict[str, Any], system: str) -> int:
    """The threads of ``system``'s viterate job (see TWO_THREAD_CORES)."""
    return 2 if cfg.build_partition(config, system).num_cores >= TWO_THREAD_CORES else 1


def evaluation_priority(config: dict[str, Any], system: str, representation: str) -> int:
    """An evaluate job's priority: +1 on a representation other than DEFAULT (dearer to
    evaluate), +1 on a 4-D system (20-50 s against at most 25 s on the pendulum) or a 3-D or
    4-D action box (magman's fine grids: minutes), so that short jobs fill the end instead of
    one long job leaving a core idle."""
    model = cfg.build_system(config, system)
    long_job = model.state_dim >= 4 or model.action_dim >= 3
    return PRIORITY["evaluate"] + (representation != DEFAULT) + long_job
