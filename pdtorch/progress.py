"""Progress bars that read well both on a terminal and in a log file.

On a terminal: tqdm's live bar. Otherwise (a job's log, ``> log 2>&1``): one plain line
per update, at most every ``LOG_INTERVAL`` seconds and at the end, without the carriage
returns a live bar writes — so ``tail -f results/<run>/logs/...`` shows progress.
"""

from __future__ import annotations

import io
import math
import sys

from tqdm.auto import tqdm

LOG_INTERVAL = 5.0  # seconds between lines in a log


class _Lines(io.TextIOBase):
    """A file for tqdm that turns each redraw into one line of ``stream``."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text: str) -> int:
        line = text.replace("\r", "").strip()
        if line:
            self.stream.write(line + "\n")
            self.stream.flush()
        return len(text)

    def flush(self) -> None:
        self.stream.flush()


def bar(iterable=None, **kwargs) -> tqdm:
    """``tqdm(iterable, **kwargs)``, as lines without ``\\r`` when stderr is not a terminal."""
    stream = sys.stderr
    if not (hasattr(stream, "isatty") and stream.isatty()):
        kwargs.setdefault("file", _Lines(stream))
        kwargs.setdefault("mininterval", LOG_INTERVAL)
        kwargs.setdefault("ascii", True)
        kwargs.setdefault("ncols", 80)
    return tqdm(iterable, **kwargs)


class ResidualBar:
    """Progress as the residual's way down to epsilon on a log scale: the bar's total is
    ``log10(first residual / epsilon)`` decades, so it fills when V-iteration stops and,
    convergence being geometric, its ETA is meaningful."""

    def __init__(self, epsilon: float, disable: bool, desc: str = "V-iteration", file=None):
        self.epsilon, self.first, self.desc = epsilon, None, desc
        fmt = "{desc} {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]"
        where = {} if file is None else {"file": file}  # default: pdtorch.progress decides
        self.bar = bar(total=1.0, desc=desc, disable=disable, bar_format=fmt, **where)

    def update(self, residual: float, backups: int) -> None:
        if self.first is None and residual > 0:
            self.first = residual
            self.bar.total = max(math.log10(residual / self.epsilon), 1e-9)
        if self.first is not None and residual > 0:
            done = math.log10(self.first / residual)
            self.bar.n = min(max(done, 0.0), self.bar.total)
        self.bar.set_description_str(
            f"{self.desc}: {backups} backups, residual {residual:.2e} -> {self.epsilon:.0e}"
        )

    def close(self) -> None:
        self.bar.close()
