"""Progress bars that read well both on a terminal and in a log file.

On a terminal: tqdm's live bar. Otherwise (a job's log, ``> log 2>&1``): one plain line
per update, at most every ``LOG_INTERVAL`` seconds and at the end, without the carriage
returns a live bar writes — so ``tail -f results/<run>/logs/...`` shows progress.
"""

from __future__ import annotations

import io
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
