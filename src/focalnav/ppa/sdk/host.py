"""Run SCAMP-5d SDK host code (C++) of the form :func:`focalnav.ppa.sdk.export.to_host_code`
writes, on focalnav's chip.

Not a C++ interpreter: it reads the restricted form the exporter writes, line by line, and
refuses anything else naming the line. Recognised, one per line:

- ``scamp5_kernel_begin();`` ... ``scamp5_kernel_end();`` around kernel-language lines (run by
  :mod:`focalnav.ppa.sdk.interpreter`);
- ``int vN = scamp5_global_or(R);`` (and ``_count``/``_sum_64``), ``uint8_t vN[...];`` with
  ``scamp5_scan_events(R, vN, MAX);`` or ``scamp5_scan_boundingbox(R, vN);``: host read-outs;
- ``for (int step = 0; ; step++) {`` whose first line is ``if (!scamp5_global_or(R)) break;``
  and whose body is one kernel block or blocks guarded by ``if (step % P == K) {`` ... ``}``;
- the scaffolding ``#include``, ``using namespace``, ``int main() {``, ``vs_init();``,
  ``while (1) {`` (one pass: the given images are one frame loop), ``vs_frame_loop_control();``,
  ``return 0;``, ``}`` and ``//`` comments.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from focalnav.core.errors import InputError
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.sdk.interpreter import SdkRunResult, Session, check_program, prepare_chip
from focalnav.ppa.sdk.parser import Statement, kernel_error, parse_program

_SCAFFOLD = re.compile(r"#include\s*<[\w./]+>|using namespace \w+;|int main\(\) \{|vs_init\(\);|"
                       r"while \(1\) \{|vs_frame_loop_control\(\);|return 0;|uint8_t v\d+\[[\w\s*]+\];")
_READ_INT = re.compile(r"int v\d+ = (scamp5_global_(?:or|count|sum_64)\(.*\));")
_SCAN = re.compile(r"(scamp5_scan_events|scamp5_scan_boundingbox)\((\w+), v\d+(?:, (\d+))?\);")
_FOR = re.compile(r"for \(int step = 0; ; step\+\+\) \{")
_BREAK = re.compile(r"if \(!(scamp5_global_or\(\w+\))\) break;")
_CASE = re.compile(r"if \(step % (\d+) == (\d+)\) \{")
#: an upper bound of a folded loop's iterations (an erosion of an H x W mask takes < H + W)
_MAX_STEPS = 1 << 16


@dataclass(frozen=True)
class _Loop:
    condition: Statement
    bodies: tuple[tuple[Statement, ...], ...]


class _Reader:
    def __init__(self, text: str, source: str) -> None:
        self.lines = text.splitlines()
        self.source = source
        self.i = 0

    def error(self, message: str) -> InputError:
        return kernel_error(self.source, self.i, 1, message)

    def next(self) -> str | None:
        """The next non-blank line without its comment (None at the end)."""
        while self.i < len(self.lines):
            raw = self.lines[self.i]
            self.i += 1
            body = raw.split("//", 1)[0].strip()
            if body:
                return body
        return None

    def statement(self, text: str) -> Statement:
        """One kernel-language statement at the current line."""
        prog = parse_program("\n" * (self.i - 1) + text, source=self.source)  # keeps the line number
        check_program(prog)
        (st,) = prog.statements
        return st

    def kernel(self) -> tuple[Statement, ...]:
        out = []
        while (line := self.next()) != "scamp5_kernel_end();":
            if line is None:
                raise self.error("scamp5_kernel_begin() without scamp5_kernel_end()")
            out.append(self.statement(line))
        return tuple(out)

    def loop(self) -> _Loop:
        first = self.next()
        m = _BREAK.fullmatch(first or "")
        if m is None:
            raise self.error("a folded loop starts with 'if (!scamp5_global_or(R)) break;'")
        condition = self.statement(m.group(1) + ";")
        bodies: list[tuple[Statement, ...]] = []
        period = None
        while (line := self.next()) != "}":
            if line == "scamp5_kernel_begin();" and period is None and not bodies:
                bodies.append(self.kernel())
                period = 1
                continue
            case = _CASE.fullmatch(line or "")
            if case is None or period == 1 or int(case.group(2)) != len(bodies) \
                    or (period is not None and int(case.group(1)) != period):
                raise self.error(f"unexpected {line!r} in a folded loop")
            period = int(case.group(1))
            if self.next() != "scamp5_kernel_begin();":
                raise self.error("expected scamp5_kernel_begin();")
            bodies.append(self.kernel())
            if self.next() != "}":
                raise self.error("expected '}' after the kernel block")
        if not bodies or (period is not None and len(bodies) != period):
            raise self.error(f"the loop has {len(bodies)} bodies for period {period}")
        return _Loop(condition, tuple(bodies))

    def items(self) -> list[tuple[str, object]]:
        out: list[tuple[str, object]] = []
        while (line := self.next()) is not None:
            if line == "scamp5_kernel_begin();":
                out.append(("kernel", self.kernel()))
            elif _FOR.fullmatch(line):
                out.append(("loop", self.loop()))
            elif m := _READ_INT.fullmatch(line):
                out.append(("read", self.statement(m.group(1) + ";")))
            elif m := _SCAN.fullmatch(line):
                args = m.group(2) if m.group(3) is None else f"{m.group(2)}, {m.group(3)}"
                out.append(("read", self.statement(f"{m.group(1)}({args});")))
            elif not (_SCAFFOLD.fullmatch(line) or line == "}"):
                raise self.error(f"not SDK host code of the exported form: {line!r}")
        return out


def run_host_code(text: str, images: Sequence[np.ndarray] | np.ndarray, *, noise_level: int = 0,
                  seed: int = 0, chip: ChipConfig | None = None,
                  source: str = "<host code>") -> SdkRunResult:
    """Run exported SDK host code once on focalnav's chip (one pass of its frame loop).

    Parameters are as :func:`focalnav.ppa.sdk.run_program`. Folded loops run until their global
    OR is false (at most 65536 iterations).

    Raises
    ------
    InputError
        ``FILE:LINE:COL: ...`` for a line that is not of the exported form, a bad kernel line, or
        a loop that does not end.
    """
    if not isinstance(text, str):
        raise InputError(f"{source}: host code must be a string, got {type(text).__name__}")
    items = _Reader(text, source).items()
    frames, chip = prepare_chip(images, noise_level, chip)
    session = Session(PPA(chip, error=noise_level, rng=seed, fused=False), frames, source)
    for kind, item in items:
        if kind == "kernel":
            session.run(item)  # type: ignore[arg-type]
        elif kind == "read":
            session.read(item)  # type: ignore[arg-type]
        else:
            loop: _Loop = item  # type: ignore[assignment]
            for step in range(_MAX_STEPS):
                if not session.read(loop.condition):
                    break
                session.run(loop.bodies[step % len(loop.bodies)])
            else:
                st = loop.condition
                raise kernel_error(source, st.line, st.column, f"loop did not end in {_MAX_STEPS} steps")
    return session.result()
