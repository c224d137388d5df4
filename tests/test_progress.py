"""mfid.progress: stage lines with elapsed time, bars with counts, off unless enabled (or a terminal / MFID_PROGRESS)."""

from __future__ import annotations

import io
import re
import time

import pytest

from mfid.progress import ENV, Progress, progress_enabled


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_off_by_default_on_a_pipe_and_forced_by_the_environment(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert not progress_enabled(io.StringIO()) and progress_enabled(Terminal())
    monkeypatch.setenv(ENV, "1")
    assert progress_enabled(io.StringIO())
    monkeypatch.setenv(ENV, "0")
    assert not progress_enabled(Terminal())
    assert progress_enabled(io.StringIO(), enabled=True) and not progress_enabled(Terminal(), enabled=False)


def test_disabled_progress_prints_nothing():
    out = io.StringIO()
    p = Progress(enabled=False, stream=out)
    with p.stage("fit"):
        pass
    assert list(p.bar("plots", range(3))) == [0, 1, 2]
    assert out.getvalue() == ""


def test_stage_and_bar_lines_on_a_pipe():
    out = io.StringIO()
    p = Progress(enabled=True, stream=out)
    with p.stage("fit (physical)"):
        time.sleep(0.01)
    assert list(p.bar("plots", ["a", "b"])) == ["a", "b"]
    with pytest.raises(KeyError), p.stage("read"):
        raise KeyError("x")
    lines = out.getvalue().splitlines()
    assert re.fullmatch(r"mfid: fit \(physical\) \.\.\. done \d+\.\d s", lines[0])
    assert re.fullmatch(r"mfid: plots \[#+\] 2/2 \d+\.\d s", lines[1])
    assert lines[2].startswith("mfid: read ... stopped")


def test_live_stage_ticks_while_it_runs(monkeypatch):
    monkeypatch.setattr("mfid.progress.TICK_S", 0.01)
    out = Terminal()
    with Progress(enabled=True, stream=out).stage("fit"):
        time.sleep(0.1)
    text = out.getvalue()
    assert text.count("\r") >= 3 and re.search(r"mfid: fit \.\.\. \d+ s", text) and text.endswith("s\n")
