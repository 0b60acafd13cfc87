"""Progress in a log file: plain lines, no carriage returns."""

from __future__ import annotations

import io

import pytest

from pdtorch import progress


class FakeStream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


def test_log_progress_is_one_line_per_update_without_carriage_returns(monkeypatch):
    log = FakeStream(tty=False)
    monkeypatch.setattr("sys.stderr", log)
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)
    for _ in progress.bar(range(5), desc="sampling x", unit="chunk", miniters=1):
        pass
    text = log.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines and all(line.startswith("sampling x:") for line in lines), lines
    assert "5/5" in lines[-1] and "100%" in lines[-1]


@pytest.mark.parametrize("tty", [True, False])
def test_disabled_bar_writes_nothing(monkeypatch, tty):
    stream = FakeStream(tty=tty)
    monkeypatch.setattr("sys.stderr", stream)
    for _ in progress.bar(range(3), disable=True):
        pass
    assert stream.getvalue() == ""
