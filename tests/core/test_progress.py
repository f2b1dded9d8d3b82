from __future__ import annotations

import io
import logging

import pytest

from focalnav.core.errors import InputError
from focalnav.core.progress import PROGRESS_ATTR, LiveLineHandler, ProgressLog, format_duration


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_records_are_rate_limited_and_carry_an_eta(caplog: pytest.LogCaptureFixture) -> None:
    clock = FakeClock()
    log = logging.getLogger("focalnav.test.progress")
    p = ProgressLog(log, "trainbr (x)", 100, unit="epochs", every_s=10.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="focalnav.test.progress"):
        logged = []
        for k in range(1, 101):
            clock.t += 0.5  # 0.5 s per epoch: a record every 20 epochs
            logged.append(p.update(k))
        assert p.finish("stopped by epochs")
    assert [k + 1 for k, hit in enumerate(logged) if hit] == [20, 40, 60, 80, 100]
    messages = [r.getMessage() for r in caplog.records]
    assert messages[0] == "trainbr (x): 20/100 epochs (20 %), 10.0 s elapsed, ETA 40.0 s"
    assert messages[3] == "trainbr (x): 80/100 epochs (80 %), 40.0 s elapsed, ETA 10.0 s"
    assert messages[4] == "trainbr (x): 100/100 epochs (100 %), 50.0 s elapsed"  # no ETA at the end
    assert messages[5] == "trainbr (x): done, 100/100 epochs in 50.0 s; stopped by epochs"
    assert all(getattr(r, PROGRESS_ATTR) is True and r.levelno == logging.INFO for r in caplog.records)
    assert p.eta_s(25, now=110.0) == pytest.approx(30.0)  # 10 s for 25 -> 75 left at 0.4 s


def test_a_short_loop_stays_silent(caplog: pytest.LogCaptureFixture) -> None:
    clock = FakeClock()
    p = ProgressLog(logging.getLogger("focalnav.test.progress"), "fast", 5, every_s=10.0, clock=clock)
    with caplog.at_level(logging.INFO, logger="focalnav.test.progress"):
        for k in range(1, 6):
            clock.t += 1.0
            assert not p.update(k)
        assert not p.finish()
    assert caplog.records == []


def test_bad_arguments_are_named() -> None:
    log = logging.getLogger("focalnav.test.progress")
    for bad in (0, -3, 2.5, True):
        with pytest.raises(InputError, match="progress total"):
            ProgressLog(log, "x", bad)
    with pytest.raises(InputError, match="every_s"):
        ProgressLog(log, "x", 3, every_s=float("nan"))


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _emit(handler: logging.Handler, message: str, progress: bool) -> None:
    record = logging.LogRecord("focalnav.x", logging.INFO, __file__, 1, message, (), None)
    if progress:
        setattr(record, PROGRESS_ATTR, True)
    handler.emit(record)


def test_live_line_on_a_terminal_plain_lines_elsewhere() -> None:
    term = FakeTerminal()
    h = LiveLineHandler(term)
    _emit(h, "a: 1/3", True)
    _emit(h, "a: 2/3", True)
    _emit(h, "other message", False)
    live, plain = term.getvalue().split("\n", 1)
    assert live.startswith("\ra: 1/3") and live.rstrip().endswith("\ra: 2/3")  # rewritten in place
    assert plain == "other message\n"  # the live line is ended before a plain message
    pipe = io.StringIO()
    h = LiveLineHandler(pipe)
    _emit(h, "a: 1/3", True)
    _emit(h, "a: 2/3", True)
    assert pipe.getvalue() == "a: 1/3\na: 2/3\n"


def test_format_duration() -> None:
    assert [format_duration(s) for s in (42.04, 185, 7440)] == ["42.0 s", "3 min 05 s", "2 h 04 min"]
