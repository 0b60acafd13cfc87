"""Peak memory of each stage, estimated from the config before anything runs.

What grows with a config is the transition data: per (core, action) pair of a system's grid
the lean transitions (``4 + 8 n`` bytes of cell and fractions, 8 of reward, 1 of terminal flag:
:class:`pdtorch.sampling.Transitions`), the CSR matrix of V-iteration (``2^n`` memberships of
4 + 8 bytes each, plus the action values), and the B-spline representation's own transitions
(``3^n`` memberships, written in place as they are sampled: about 1.25 copies at
the peak).
On top of that every job has the resident set of Python, torch and pdtorch (``BASE_BYTES``).
The evaluations and the run-wide stages are bounded by their chunk sizes, not by the grid.

Checked against the peak RSS of real jobs (``tests/test_memory.py``; the paper run's
benchmark files: V-iteration of the 345,744-core double pendulum 1003 MiB measured, 1001 MiB
estimated; the 3-D mountain car's 857 and 849 MiB). ``pdtorch check`` prints the estimates and
warns above ``--memory-limit``; a job that runs out of memory says so in one line with them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from typing import Any

from . import config as cfg
from . import plan

GIB = 2**30
# a pdtorch job before its data: the paper run's smallest jobs peak at 240-250 MB
BASE_BYTES = 250 * 2**20
# evaluate, gain, stats, report, gym_eval: chunked, measured 244-423 MB on the paper run
BOUNDED_BYTES = 450 * 2**20
SAMPLING_CHUNK = 4096  # cores per chunk of pdtorch.sampling
# the dense B-spline representation's peak holds its memberships about 1.25 times (sampling
# writes them in place; the chunk being made and the sweep's buffers are the rest): measured
# 637 MiB peak on a 36,864-core double pendulum (0.31 GiB per copy) and 3.79 GiB on the
# paper's 345,744 cores (2.82 GiB per copy)
BSPLINE_COPIES = 1.25


@dataclasses.dataclass(frozen=True)
class StageEstimate:
    """The estimated peak resident memory of one job."""

    stage: str  # the rule: sample, viterate, represent, evaluate
    target: str  # system, or system/representation
    bytes: int
    detail: str  # what the data are

    def line(self) -> str:
        return f"{self.stage} {self.target}: about {self.bytes / GIB:.2f} GiB ({self.detail})"


def lean_bytes_per_pair(ndim: int) -> int:
    """Bytes per (core, action) of the lean transition artifact: cell, fractions, reward, flag."""
    return 4 + 8 * ndim + 8 + 1


def system_estimates(config: dict[str, Any], name: str) -> list[StageEstimate]:
    """The grid-dependent stages of system entry ``name``: sample, viterate, represent."""
    system = cfg.build_system(config, name)
    partition = cfg.build_partition(config, name, system)
    actions = cfg.build_actions(config, name, system)
    n, cores, m = partition.ndim, partition.num_cores, int(actions.shape[0])
    pairs = cores * m
    lean = pairs * lean_bytes_per_pair(n)
    chunk = SAMPLING_CHUNK * m * n * 8 * 16  # next states and RK4 temporaries of one chunk
    grid = f"{cores:,} cores x {m} actions"
    out = [StageEstimate("sample", name, BASE_BYTES + lean + chunk, f"{grid}: transitions")]
    layout = cfg.system_config(config, name)["viteration"]["layout"]
    values = pairs * 8 * 2  # the action values and a buffer
    if layout == "csr":
        csr = pairs * 2**n * 12
        detail = f"{grid}: transitions + CSR matrix of {2**n} memberships per pair"
        out.append(StageEstimate("viterate", name, BASE_BYTES + lean + csr + values, detail))
    else:
        out.append(
            StageEstimate("viterate", name, BASE_BYTES + lean + values + chunk, f"{grid}: lean")
        )
    for system, rep in plan.represented(config):  # the represent jobs of this entry
        if system == name:
            if rep == "pchip":  # core values and slopes
                size = BASE_BYTES + cores * 8 * (n + 3)
                out.append(StageEstimate("represent", f"{name}/{rep}", size, f"{cores:,} cores"))
            elif (
                rep == "bspline"
                and cfg.representation_params(config, name, rep).get("layout") == "lean"
            ):  # a base cell and 3 weights per dimension per pair, formed in the sweep
                size = BASE_BYTES + pairs * (4 + 24 * n + 9 + 16)
                detail = f"{grid}: lean B-spline layout, {4 + 24 * n + 9} bytes per pair"
            elif rep == "bspline":  # its own dense transitions, BSPLINE_COPIES at the peak
                dense = pairs * 3**n * 12
                size = BASE_BYTES + int(BSPLINE_COPIES * dense) + pairs * (9 + 16)
                detail = f"{grid}: {3**n} B-spline memberships per pair"
                out.append(StageEstimate("represent", f"{name}/{rep}", size, detail))
    return out


def estimates(config: dict[str, Any]) -> list[StageEstimate]:
    """Every grid-dependent job of a validated config, largest first."""
    out = [e for name in config["systems"] for e in system_estimates(config, name)]
    return sorted(out, key=lambda e: -e.bytes)


def peak_rss() -> int:
    """This process's peak resident set size in bytes: ``VmHWM`` of ``/proc/self/status``.

    Not ``getrusage(RUSAGE_SELF).ru_maxrss``: on Linux that keeps the high-water mark of the
    memory image a process replaced by ``exec``, and Python starts subprocesses with vfork,
    whose image is the parent's. A job started by a large process (pytest late in a session,
    Snakemake) would report its parent's peak, not its own. ``ru_maxrss`` is the fallback
    where there is no ``/proc``.
    """
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024  # kB
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def physical_memory() -> int:
    """This machine's physical memory in bytes (the default limit)."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def over_limit(config: dict[str, Any], limit_bytes: float) -> list[StageEstimate]:
    return [e for e in estimates(config) if e.bytes > limit_bytes]


# torch's CPU allocator and numpy say so in these words
_ALLOCATION_FAILURE = re.compile(
    r"(can't allocate memory|not enough memory|out of memory|Cannot allocate memory)", re.I
)


def is_allocation_failure(exc: BaseException) -> bool:
    if isinstance(exc, MemoryError):
        return True
    return isinstance(exc, RuntimeError) and bool(_ALLOCATION_FAILURE.search(str(exc)))


def allocation_failure_line(command: str, config_path: str | None, system: str | None,
                            representation: str | None = None) -> str:  # fmt: skip
    """One line for a job that ran out of memory: the stage's estimate and what to do."""
    where = f"pdtorch {command}" + (f" of {system}" if system else "")
    estimate = ""
    if config_path and system:
        try:
            config = cfg.load(config_path)
            stage = {"sample": "sample", "viterate": "viterate", "represent": "represent"}.get(
                command
            )
            target = f"{system}/{representation}" if command == "represent" else system
            found = [
                e
                for e in system_estimates(config, system)
                if e.stage == stage and e.target == target
            ]
            if found:
                estimate = (
                    f"; this stage needs about {found[0].bytes / GIB:.2f} GiB ({found[0].detail})"
                )
            else:
                estimate = (
                    f"; this stage is bounded by its chunks (about {BOUNDED_BYTES / GIB:.2f} GiB)"
                )
        except Exception:  # the estimate is a hint: never hide the allocation failure behind it
            estimate = ""
    hint = {
        "viterate": "; viteration.layout: lean needs no CSR matrix",
        "represent": "; bspline stores 3^n memberships per (core, action)",
    }.get(command, "")
    return (
        f"{where} ran out of memory{estimate}; free memory, run it where there is more, or make "
        f"the grid smaller (`pdtorch check --config {config_path or 'CONFIG'}` estimates every "
        f"stage{hint})"
    )


def format_bytes(n: float) -> str:
    return f"{n / GIB:.2f} GiB" if n >= GIB / 10 else f"{n / 2**20:.0f} MiB"


def parse_limit(text: str) -> float:
    """``--memory-limit`` in GiB (a number) -> bytes."""
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"--memory-limit must be a positive number of GiB, got {text!r}")
    return value * GIB
