"""Progress of long loops (trainings, data collection) through stdlib :mod:`logging`.

:class:`ProgressLog` logs ``<what>: <done>/<total> <unit> (<pct> %), <elapsed> elapsed, ETA
<left>`` at INFO on a logger of the library, at most once every ``every_s`` seconds, and a last
line when the loop ends if it ran that long: a loop shorter than ``every_s`` stays silent, and a
log file gets a few plain lines however fast the loop steps. Where the records
go is the application's choice: ``focalnav reproduce`` writes them to the run's ``log.txt``;
:class:`LiveLineHandler` shows them as one line rewritten in place on a terminal (and as plain
lines anywhere else). The ETA assumes the remaining steps cost what the finished ones cost on
average.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TextIO

from focalnav.core.errors import InputError

#: Seconds between two progress records of one loop, unless told otherwise.
DEFAULT_EVERY_S = 10.0
#: Attribute set on every progress record (``record.focalnav_progress is True``), so a handler
#: can treat progress differently from other messages.
PROGRESS_ATTR = "focalnav_progress"


def format_duration(seconds: float) -> str:
    """``"42.0 s"``, ``"3 min 05 s"`` or ``"2 h 04 min"``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, sec = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {sec:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class ProgressLog:
    """Rate-limited progress records with an ETA for one loop of ``total`` steps.

    Parameters
    ----------
    logger : logging.Logger
        Where the records go (INFO); use the module's ``logging.getLogger(__name__)``.
    what : str
        What runs, e.g. ``"trainbr (left, M 1111, N 12)"``.
    total : int
        Steps the loop may take (> 0); a loop may stop early (:meth:`finish`).
    unit : str
        Name of a step in the message (``"epochs"``, ``"frames"``).
    every_s : float, optional
        Least time between two records (s, >= 0), counted from the start: the first record
        comes after ``every_s``. Default :data:`DEFAULT_EVERY_S` (read when the loop starts).
    clock : callable returning seconds
        ``time.monotonic`` unless a test passes its own.
    """

    def __init__(self, logger: logging.Logger, what: str, total: int, *, unit: str = "steps",
                 every_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if isinstance(total, bool) or not isinstance(total, int) or total < 1:
            raise InputError(f"progress total must be an integer >= 1, got {total!r}")
        if every_s is None:
            every_s = DEFAULT_EVERY_S
        if not (isinstance(every_s, (int, float)) and math.isfinite(every_s) and every_s >= 0):
            raise InputError(f"progress every_s must be a finite number >= 0, got {every_s!r}")
        self.logger, self.what, self.total, self.unit = logger, what, total, unit
        self.every_s = float(every_s)
        self._clock = clock
        self._start = clock()
        self._last: float | None = None
        self.done = 0
        self.records = 0  # progress records logged so far

    def eta_s(self, done: int, now: float | None = None) -> float | None:
        """Seconds left after ``done`` steps at the mean rate so far (None before a step)."""
        elapsed = (self._clock() if now is None else now) - self._start
        if done <= 0:
            return None
        return elapsed / done * max(self.total - done, 0)

    def message(self, done: int, now: float) -> str:
        elapsed = now - self._start
        pct = 100.0 * done / self.total
        eta = self.eta_s(done, now)
        tail = "" if eta is None or done >= self.total else f", ETA {format_duration(eta)}"
        return (f"{self.what}: {done}/{self.total} {self.unit} ({pct:.0f} %), "
                f"{format_duration(elapsed)} elapsed{tail}")

    def update(self, done: int, note: str = "") -> bool:
        """``done`` steps are finished; log if ``every_s`` passed since the last record (or
        the start). Returns whether a record was logged."""
        self.done = int(done)
        now = self._clock()
        due = now - (self._start if self._last is None else self._last) >= self.every_s
        if not due or not self.logger.isEnabledFor(logging.INFO):
            return False
        self._last = now
        self.records += 1
        text = self.message(self.done, now) + (f"; {note}" if note else "")
        self.logger.info("%s", text, extra={PROGRESS_ATTR: True})
        return True

    def finish(self, note: str = "") -> bool:
        """The loop ended (possibly before ``total``, e.g. converged): a last record if the loop
        ran ``every_s`` or longer. Returns whether it logged."""
        now = self._clock()
        if now - self._start < self.every_s or not self.logger.isEnabledFor(logging.INFO):
            return False
        self.records += 1
        text = (f"{self.what}: done, {self.done}/{self.total} {self.unit} in "
                f"{format_duration(now - self._start)}" + (f"; {note}" if note else ""))
        self.logger.info("%s", text, extra={PROGRESS_ATTR: True})
        return True


class LiveLineHandler(logging.StreamHandler):
    """Progress records as one line rewritten in place on a terminal; other records, and every
    record on a stream that is not a terminal, as plain lines."""

    def __init__(self, stream: TextIO) -> None:
        super().__init__(stream)
        self.live = bool(getattr(stream, "isatty", lambda: False)())
        self._open = False  # a live line is on screen without its newline

    def emit(self, record: logging.LogRecord) -> None:
        if not (self.live and getattr(record, PROGRESS_ATTR, False)):
            if self._open:
                self.stream.write("\n")
                self._open = False
            super().emit(record)
            return
        import shutil

        try:
            width = shutil.get_terminal_size((100, 20)).columns - 1
            line = self.format(record)[:width]
            self.stream.write("\r" + line.ljust(width))
            self._open = True
            self.flush()
        except Exception:  # pragma: no cover - logging must not raise
            self.handleError(record)


__all__ = ["DEFAULT_EVERY_S", "PROGRESS_ATTR", "LiveLineHandler", "ProgressLog", "format_duration"]
