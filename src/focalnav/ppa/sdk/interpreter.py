"""Interpreter of SCAMP-5d SDK kernels on focalnav's chip (:class:`focalnav.ppa.chip.PPA`).

Every SDK macro is run as the micro-operations the SDK (and JSS's ``scamp5/scamp5.cpp``)
decompose it into, issued to the PPA one by one, so the PPA's error model (levels 0-3) acts on
every write and its cost model counts the SDK's buses, flag operations and digital operations.

Registers: analog ``A``-``F`` and ``NEWS`` (``PIX``, ``IN`` and the neighbour reads ``XN``,
``XE``, ``XS``, ``XW`` as bus sources); digital ``R0``-``R12`` with the SDK's aliases (``RF`` =
R0, ``RS`` R1, ``RW`` R2, ``RN`` R3, ``RE`` R4, ``S0``-``S6`` R5-R11, ``RP`` R12) and ``FLAG``.
As in the SDK, macros use scratch registers: NEWS for most analog macros, R0 and R12 for
AND/NAND, R0 for ANDX/IMP/NIMP/XOR, R1-R4 (the direction enables) for DNEWS.

Where focalnav's model departs from the SDK's (see docs/scamp5.md):

- Images: each ``get_image`` takes the next input image (grey 0..255). ``get_image(y, h)`` and
  ``scamp5_get_image`` store the full-range image (grey - 128) in ``y``; ``get_image(y, h)``
  stores ``-y`` in ``h`` (the SDK's micro-operations with a pixel that keeps its value, as in
  JSS; the chip's ``h`` is the negative half-range image); ``get_image(y)`` stores the
  half-range image (grey * 127 / 255). ``rpix``/``respix`` count cycles; the pixel's reset
  level is taken as 0.
- Two-step neighbour moves (``mov2x``, ``add2x``, ``sub2x``) take 4 buses on focalnav's chip,
  which reads neighbours only through ``NEWS`` (JSS counts 2 buses and 2 transfers).
- ``blur`` is focalnav's blur instruction ([1, 2, 1] / 4 separable, edge replicated; not
  negating); ``gauss(y, x, n)`` is ``2 n`` of them; ``newsblur`` sums the four neighbours as
  JSS does (one bus reading XN, XE, XS, XW).
- ``scamp5_flood`` and ``PROP0``/``PROP1`` flood to completion.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.costs import InstructionCounts
from focalnav.ppa.sdk.parser import Program, Statement, kernel_error, parse_program

ANALOG_WRITABLE = ("A", "B", "C", "D", "E", "F", "NEWS")
ANALOG_READABLE = (*ANALOG_WRITABLE, "PIX", "IN", "XN", "XE", "XS", "XW")
DIGITAL_NAMES = tuple(f"R{i}" for i in range(13))
DIGITAL_ALIASES = {"RF": "R0", "RS": "R1", "RW": "R2", "RN": "R3", "RE": "R4",
                   **{f"S{i}": f"R{i + 5}" for i in range(7)}, "RP": "R12"}
#: the SDK's direction bit values (scamp5/news_t.h)
DIRECTION_BITS = {"east": 1, "west": 2, "north": 4, "south": 8}
#: which of focalnav's neighbours an SDK direction reads. JSS with its example configuration
#: (origin TOP_RIGHT) reads the column to the left for "east" and the row below for "north":
#: the SDK's array is the stored image turned by 180 degrees (checked against JSS's Sobel
#: examples, which then agree exactly, in tests/ppa/sdk/test_jss.py).
SDK_TO_CHIP_DIRECTION = {"north": "south", "south": "north", "east": "west", "west": "east"}
#: the SDK's direction-enable registers of DNEWS (RS, RW, RN, RE)
DNEWS_ENABLES = {"south": "R1", "west": "R2", "north": "R3", "east": "R4"}


@dataclass(frozen=True)
class SdkRunResult:
    """What one run of an SDK kernel produced.

    Attributes
    ----------
    analog : dict of str to ndarray of shape (H, W), int16
        ADC read-out (rounded, clipped to -128..127) of every analog register the program wrote.
    digital : dict of str to ndarray of shape (H, W), bool
        Every digital register the program wrote (FLAG included when it was written).
    values : list of (int, str, object)
        Host read-outs the program made (global OR/count/sum, events, bounding box): source line,
        macro name and value.
    counts : InstructionCounts
        Instructions issued (captures included) and the estimated chip time.
    images_used : int
        How many input images the program captured.
    """

    analog: Mapping[str, np.ndarray]
    digital: Mapping[str, np.ndarray]
    values: list[tuple[int, str, Any]]
    counts: InstructionCounts
    images_used: int

    def registers(self) -> dict[str, np.ndarray]:
        """Analog and digital registers in one dict (the run-kernel .npz content)."""
        return {**self.analog, **self.digital}


@dataclass
class _Context:
    ppa: PPA
    images: Sequence[np.ndarray]
    statement: Statement
    source: str
    written: set[str] = field(default_factory=set)
    values: list[tuple[int, str, Any]] = field(default_factory=list)
    next_image: int = 0

    # -- micro-operations, recording what they write
    def bus(self, dst: str, *srcs: str) -> None:
        if srcs:
            self.ppa.bus(dst, *srcs)
        else:
            self.ppa.bus_zero(dst)
        self.written.add(dst)

    def bus2(self, d0: str, d1: str, *srcs: str) -> None:
        if srcs:
            self.ppa.bus2(d0, d1, *srcs)
        else:
            self.ppa.bus_zero(d0, d1)
        self.written.update((d0, d1))

    def where(self, *srcs: str) -> None:
        self.ppa.where(*srcs)
        self.written.add("FLAG")

    def all(self) -> None:
        self.ppa.all()
        self.written.add("FLAG")

    def digital(self, op: str, dst: str, *srcs: str) -> None:
        getattr(self.ppa, op)(dst, *srcs)
        self.written.add(dst)

    def set(self, dst: str, value: bool) -> None:
        self.ppa.set(dst, value)
        self.written.add(dst)

    def nop(self, n: int = 1) -> None:
        self.ppa.counter.add("nop", n)

    def fail(self, message: str) -> InputError:
        st = self.statement
        return kernel_error(self.source, st.line, st.column, f"{st.name}: {message}")

    def capture(self, *, full_range: bool) -> None:
        if self.next_image >= len(self.images):
            raise self.fail(f"needs input image {self.next_image + 1}, but only"
                            f" {len(self.images)} image(s) were given")
        image = self.images[self.next_image]
        self.next_image += 1
        self.ppa.capture(image / np.float32(255.0), full_range=full_range)


# ---------------------------------------------------------------- analog macros
def _get_image(c: _Context, y: str, h: str | None = None) -> None:
    if h is None:  # y := half-range image
        c.capture(full_range=False)
        c.bus("NEWS", "PIX")
        c.nop(3)  # rpix, rpix, nop
        c.bus(y, "NEWS")
        return
    c.capture(full_range=True)
    c.bus("NEWS", "PIX")
    c.bus(h, "PIX")
    c.nop(3)
    c.bus(y, h, "NEWS", "PIX")


def _scamp5_get_image(c: _Context, yf: str, yh: str, gain: int = 1) -> None:
    if gain != 1:
        raise c.fail(f"gain {gain} is not modelled (only 1)")
    c.all()
    c.capture(full_range=True)
    c.bus("NEWS", "PIX")
    c.bus(yf, "NEWS")
    c.next_image -= 1  # the same exposure, read out at half range
    c.capture(full_range=False)
    c.bus("NEWS", "PIX")
    c.bus(yh, "NEWS")


def _respix(c: _Context, y: str | None = None) -> None:
    c.nop(3)
    if y is not None:  # the reset level, 0 in focalnav's model
        c.bus("NEWS")
        c.bus(y, "NEWS")


def _getpix(c: _Context, y: str, a: str, b: str | None = None) -> None:
    if b is None:  # getpix(y, pix_res): y := half-range image - reset level
        c.capture(full_range=False)
        c.bus("NEWS", "PIX")
        c.bus(y, "NEWS", a)
        return
    h, pix_res = a, b
    c.capture(full_range=False)
    c.bus(h, "PIX")
    c.bus("NEWS", "PIX")
    c.bus(y, h, "NEWS", pix_res)


def _mov(c: _Context, y: str, x: str) -> None:
    c.bus("NEWS", x)
    c.bus(y, "NEWS")


def _res(c: _Context, a: str, b: str | None = None) -> None:
    c.bus("NEWS")
    c.bus(a, "NEWS")
    if b is not None:
        c.bus(b, "NEWS")


def _add(c: _Context, y: str, *xs: str) -> None:
    c.bus("NEWS", *xs)
    c.bus(y, "NEWS")


def _sub(c: _Context, y: str, x0: str, x1: str) -> None:
    c.bus("NEWS", x0)
    c.bus(y, "NEWS", x1)


def _neg(c: _Context, y: str, x0: str) -> None:
    c.bus("NEWS")
    c.bus(y, "NEWS", x0)


def _abs(c: _Context, y: str, x0: str) -> None:
    c.bus("NEWS")
    c.bus(y, "NEWS", x0)
    c.bus("NEWS", x0)
    c.where(x0)
    c.bus(y, "NEWS")
    c.all()


def _div(c: _Context, y0: str, y1: str, y2: str, x0: str | None = None) -> None:
    src = y2 if x0 is None else x0
    c.bus2(y0, y1, src)
    c.bus("NEWS", src, y1)
    c.bus(y2, "NEWS", y0)
    c.bus2(y0, y1, y2)
    c.bus(y0, y1)


def _diva(c: _Context, y0: str, y1: str, y2: str) -> None:
    c.bus2(y1, y2, y0)
    c.bus("NEWS", y1, y0)
    c.bus(y0, "NEWS", y2)
    c.bus2(y1, y2, y0)
    c.bus(y0, y1)


def _divq(c: _Context, y0: str, x0: str) -> None:
    c.bus2(y0, "NEWS", x0)
    c.bus(y0, "NEWS")


def _x(direction: str) -> str:
    """The bus source reading the NEWS of the neighbour in SDK ``direction``."""
    return "X" + SDK_TO_CHIP_DIRECTION[direction][0].upper()


def _movx(c: _Context, y: str, x0: str, d: str) -> None:
    c.bus("NEWS", x0)
    c.bus(y, _x(d))


def _two_step(c: _Context, d: str) -> None:
    """NEWS := -(NEWS of the neighbour in ``d``): the first hop of a two-step move."""
    c.bus("NEWS", _x(d))
    c.bus("NEWS", "NEWS")


def _mov2x(c: _Context, y: str, x0: str, d: str, d2: str) -> None:
    c.bus("NEWS", x0)
    _two_step(c, d)
    c.bus(y, _x(d2))


def _addx(c: _Context, y: str, x0: str, x1: str, d: str) -> None:
    c.bus("NEWS", x0, x1)
    c.bus(y, _x(d))


def _add2x(c: _Context, y: str, x0: str, x1: str, d: str, d2: str) -> None:
    c.bus("NEWS", x0, x1)
    _two_step(c, d)
    c.bus(y, _x(d2))


def _subx(c: _Context, y: str, x0: str, d: str, x1: str) -> None:
    c.bus("NEWS", x0)
    c.bus(y, _x(d), x1)


def _sub2x(c: _Context, y: str, x0: str, d: str, d2: str, x1: str) -> None:
    c.bus("NEWS", x0)
    _two_step(c, d)
    c.bus(y, _x(d2), x1)


def _blur_n(c: _Context, y: str, x: str, n: int, axis: str) -> None:
    if n < 1:
        raise c.fail(f"iterations must be >= 1, got {n}")
    c.ppa.blur(y, x, 2 * n, axis=axis)
    c.written.add(y)


def _newsblur(c: _Context, y: str, x: str, n: int, neighbours: tuple[str, ...]) -> None:
    if n < 1:
        raise c.fail(f"iterations must be >= 1, got {n}")
    src = x
    for _ in range(n):
        c.bus("NEWS", src)
        c.bus(y, *neighbours)
        src = y


def _scamp5_in(c: _Context, areg: str, value: int, temp: str = "NEWS") -> None:
    if not -128 <= value <= 127:
        raise c.fail(f"value {value} is outside the IN range -128..127")
    c.ppa.set_in(value)
    c.nop()
    c.bus(temp, "IN")
    c.bus(areg, temp)


def _load_in_only(c: _Context, value: int) -> None:
    if not -128 <= value <= 127:
        raise c.fail(f"value {value} is outside the IN range -128..127")
    c.ppa.set_in(value)
    c.nop()


def _diffuse(c: _Context, target: str, n: int, vertical: bool = True, horizontal: bool = True,
             temp: str = "NEWS") -> None:
    if not (vertical or horizontal):
        raise c.fail("needs vertical or horizontal")
    axis = "both" if vertical and horizontal else ("vertical" if vertical else "horizontal")
    if n < 1:
        raise c.fail(f"iterations must be >= 1, got {n}")
    for _ in range(n):
        c.ppa.blur(temp, target, axis=axis)
        c.ppa.blur(target, temp, axis=axis)
    c.written.update((temp, target))


# ---------------------------------------------------------------- digital macros
def _or(c: _Context, d: str, *srcs: str) -> None:
    c.digital("OR", d, *((d, *srcs) if len(srcs) == 1 else srcs))


def _nor(c: _Context, d: str, *srcs: str) -> None:
    c.digital("NOR", d, *((d, *srcs) if len(srcs) == 1 else srcs))


def _not(c: _Context, d: str, s: str | None = None) -> None:
    c.digital("NOT", d, d if s is None else s)


def _and(c: _Context, ra: str, rx: str, ry: str, *, negate: bool = False) -> None:
    c.set("R0", True)
    c.digital("NOT", "R12", rx)
    c.digital("NOT", "R0", ry)
    c.digital("OR" if negate else "NOR", ra, "R0", "R12")


def _andx(c: _Context, ra: str, rb: str, rx: str, *, negate: bool = False) -> None:
    c.digital("NOT", "R0", rb)
    c.digital("NOT", rb, rx)
    c.digital("OR" if negate else "NOR", ra, "R0", rb)


def _imp(c: _Context, rl: str, rx: str, ry: str, *, negate: bool = False) -> None:
    c.digital("NOT", "R0", ry)
    c.digital("NOR" if negate else "OR", rl, rx, "R0")


def _xor(c: _Context, rl: str, rx: str, ry: str) -> None:
    c.digital("NOT", "R0", ry)
    c.digital("NOR", rl, rx, "R0")
    c.digital("NOT", "R0", rx)
    c.digital("NOR", rx, ry, "R0")
    c.digital("OR", rl, rl, rx)


def _where_d(c: _Context, *srcs: str) -> None:
    if len(srcs) == 1:
        c.digital("copy", "FLAG", srcs[0])
    else:
        c.digital("OR", "FLAG", *srcs)


def _set_many(value: bool) -> Callable[..., None]:
    def run(c: _Context, *regs: str) -> None:
        for r in regs:
            c.set(r, value)
    return run


def _clr_if(c: _Context, rl: str, rx: str) -> None:
    c.digital("AND_NOT", rl, rl, rx)


def _dnews_enabled(c: _Context, d: str, src: str, boundary: bool) -> None:
    """d := OR over directions of src's neighbour there, where that direction's enable
    register (R1 south, R2 west, R3 north, R4 east) is set in the PE: one dnews."""
    ppa = c.ppa
    words = ppa.words
    width = ppa.config.width
    x = words[src]
    out = np.zeros_like(x)
    for sdk_dir, enable in DNEWS_ENABLES.items():
        e = words[enable]
        if not e.any():
            continue
        shifted = bits.neighbour_or(x, width, (SDK_TO_CHIP_DIRECTION[sdk_dir],), boundary)
        out |= shifted & e
    ppa.store_digital_words(d, out)
    ppa.counter.add("dnews")
    c.written.add(d)


def _dnews(c: _Context, d: str, src: str, dirs: int, boundary: bool = False) -> None:
    if not 1 <= dirs <= 15:
        raise c.fail(f"direction set {dirs} is empty or unknown (east=1, west=2, north=4, south=8)")
    for enable in DNEWS_ENABLES.values():
        c.set(enable, False)
    for name, bit in DIRECTION_BITS.items():
        if dirs & bit:
            c.set(DNEWS_ENABLES[name], True)
    _dnews_enabled(c, d, src, boundary)


def _prop(boundary: bool) -> Callable[[_Context], None]:
    def run(c: _Context) -> None:
        c.ppa.flood("R12", "R12", "R0", boundary_as_source=boundary)
        c.written.add("R12")
    return run


def _flood(c: _Context, target: str, mask: str, boundary: int, iterations: int = 5,
           use_local: int = 0) -> None:
    c.ppa.flood(target, target, mask, boundary_as_source=bool(boundary))
    c.written.add(target)


def _rect(c: _Context, dr: str, r0: int, c0: int, r1: int, c1: int) -> None:
    c.ppa.load_rect(dr, min(r0, r1), min(c0, c1), max(r0, r1), max(c0, c1))
    c.written.add(dr)


# ---------------------------------------------------------------- global read-outs (host)
def _value(name: str, fn: Callable[..., Any]) -> Callable[..., None]:
    def run(c: _Context, *args: Any) -> None:
        value = fn(c.ppa, *args)
        c.values.append((c.statement.line, name, value))
    return run


def _global_count(ppa: PPA, d: str, temp: str | None = None, options: int = 0) -> int:
    return int(ppa.global_count(d))


def _global_sum(ppa: PPA, a: str, *_: Any) -> float:
    return float(ppa.global_sum(a))


def _events(ppa: PPA, d: str, limit: int = 1000, *_: Any) -> list[list[int]]:
    return np.asarray(ppa.events(d, limit=limit)).tolist()


def _bbox(ppa: PPA, d: str) -> list[int] | None:
    box = ppa.bounding_box(d)
    return None if box is None else list(box)


# signature letters: A analog written, a analog read, D digital written, d digital read
# (FLAG too), n direction, m direction set, i integer, b boolean
_Spec = tuple[tuple[str, ...], Callable[..., None]]


def _sig(*sigs: str, run: Callable[..., None]) -> list[_Spec]:
    return [(tuple(s), run) for s in sigs]


MACROS: dict[str, list[_Spec]] = {
    "nop": _sig("", run=lambda c: c.nop()),
    "display": _sig("", run=lambda c: None),
    "rpix": _sig("", run=lambda c: c.nop()),
    "get_image": _sig("A", "AA", run=_get_image),
    "respix": _sig("", "A", run=_respix),
    "getpix": _sig("Aa", "AAa", run=_getpix),
    "bus": _sig("A", "Aa", "Aaa", "Aaaa", "Aaaaa", run=lambda c, d, *s: c.bus(d, *s)),
    "bus2": _sig("AA", "AAa", "AAaa", run=lambda c, d0, d1, *s: c.bus2(d0, d1, *s)),
    "bus3": _sig("AAAa", run=lambda c, *a: (c.ppa.bus3(*a), c.written.update(a[:3]))),
    "where": _sig("a", "aa", "aaa", run=_Context.where),
    "all": _sig("", run=_Context.all),
    "mov": _sig("Aa", run=_mov),
    "res": _sig("A", "AA", run=_res),
    "add": _sig("Aaa", "Aaaa", run=_add),
    "sub": _sig("Aaa", run=_sub),
    "neg": _sig("Aa", run=_neg),
    "abs": _sig("Aa", run=_abs),
    "div": _sig("AAA", "AAAa", run=_div),
    "diva": _sig("AAA", run=_diva),
    "divq": _sig("Aa", run=_divq),
    "movx": _sig("Aan", run=_movx),
    "mov2x": _sig("Aann", run=_mov2x),
    "addx": _sig("Aaan", run=_addx),
    "add2x": _sig("Aaann", run=_add2x),
    "subx": _sig("Aana", run=_subx),
    "sub2x": _sig("Aanna", run=_sub2x),
    "blurset": _sig("", run=lambda c: (c.set("R1", True), c.set("R2", True))),
    "blur": _sig("Aa", run=lambda c, y, x: (c.ppa.blur(y, x), c.written.add(y))),
    "blurh": _sig("Aa", run=lambda c, y, x: (c.ppa.blur(y, x, axis="horizontal"), c.written.add(y))),
    "blurv": _sig("Aa", run=lambda c, y, x: (c.ppa.blur(y, x, axis="vertical"), c.written.add(y))),
    "gauss": _sig("Aa", "Aai", run=lambda c, y, x, n=3: _blur_n(c, y, x, n, "both")),
    "gaussh": _sig("Aa", "Aai", run=lambda c, y, x, n=3: _blur_n(c, y, x, n, "horizontal")),
    "gaussv": _sig("Aa", "Aai", run=lambda c, y, x, n=3: _blur_n(c, y, x, n, "vertical")),
    "newsblur": _sig("Aa", "Aai", run=lambda c, y, x, n=1: _newsblur(c, y, x, n, ("XN", "XE", "XS", "XW"))),
    "newsblurh": _sig("Aa", "Aai", run=lambda c, y, x, n=1: _newsblur(c, y, x, n, ("XE", "XW"))),
    "newsblurv": _sig("Aa", "Aai", run=lambda c, y, x, n=1: _newsblur(c, y, x, n, ("XN", "XS"))),
    "OR": _sig("Dd", "Ddd", "Dddd", "Ddddd", run=_or),
    "NOR": _sig("Dd", "Ddd", "Dddd", "Ddddd", run=_nor),
    "NOT": _sig("D", "Dd", run=_not),
    "AND": _sig("Ddd", run=_and),
    "NAND": _sig("Ddd", run=lambda c, *a: _and(c, *a, negate=True)),
    "ANDX": _sig("DDd", run=_andx),
    "NANDX": _sig("DDd", run=lambda c, *a: _andx(c, *a, negate=True)),
    "IMP": _sig("Ddd", run=_imp),
    "NIMP": _sig("Ddd", run=lambda c, *a: _imp(c, *a, negate=True)),
    "XOR": _sig("DDd", run=_xor),
    "WHERE": _sig("d", "dd", "ddd", run=_where_d),
    "ALL": _sig("", run=_Context.all),
    "SET": _sig("D", "DD", "DDD", "DDDD", run=_set_many(True)),
    "CLR": _sig("D", "DD", "DDD", "DDDD", run=_set_many(False)),
    "MOV": _sig("Dd", run=lambda c, d, s: c.digital("copy", d, s)),
    "MUX": _sig("Dddd", run=lambda c, d, x, y, z: c.digital("MUX", d, x, y, z)),
    "CLR_IF": _sig("Dd", run=_clr_if),
    "REFRESH": _sig("D", run=lambda c, d: c.nop()),
    "DNEWS0": _sig("Dd", run=lambda c, d, s: _dnews_enabled(c, d, s, False)),
    "DNEWS1": _sig("Dd", run=lambda c, d, s: _dnews_enabled(c, d, s, True)),
    "DNEWS": _sig("Ddm", "Ddmb", run=_dnews),
    "PROP0": _sig("", run=_prop(False)),
    "PROP1": _sig("", run=_prop(True)),
    "scamp5_get_image": _sig("AA", "AAi", run=_scamp5_get_image),
    "scamp5_in": _sig("Ai", "AiA", run=_scamp5_in),
    "scamp5_load_in": _sig("i", "Ai", "AiA", run=lambda c, *a: (
        _load_in_only(c, a[0]) if len(a) == 1 else _scamp5_in(c, *a))),
    "scamp5_diffuse": _sig("Ai", "Aib", "Aibb", "AibbA", run=_diffuse),
    "scamp5_flood": _sig("Ddi", "Ddii", "Ddiib", run=_flood),
    "scamp5_load_rect": _sig("Diiii", run=_rect),
    "scamp5_load_point": _sig("Dii", run=lambda c, d, r, col: _rect(c, d, r, col, r, col)),
    "scamp5_global_or": _sig("d", run=_value("global_or", lambda p, d: bool(p.global_or(d)))),
    "scamp5_global_count": _sig("d", "da", "dai", run=_value("global_count", _global_count)),
    "scamp5_global_sum_16": _sig("a", run=_value("global_sum_16", _global_sum)),
    "scamp5_global_sum_64": _sig("a", run=_value("global_sum_64", _global_sum)),
    "scamp5_global_sum_fast": _sig("a", run=_value("global_sum_fast", _global_sum)),
    "scamp5_scan_events": _sig("d", "di", run=_value("scan_events", _events)),
    "scamp5_scan_boundingbox": _sig("d", run=_value("scan_boundingbox", _bbox)),
}

_DIGITAL_READ = (*DIGITAL_NAMES, "FLAG")


def _convert(c: _Context, kind: str, text: str) -> Any:
    """Value of one argument of signature letter ``kind``; None if it does not fit."""
    if kind == "A":
        return text if text in ANALOG_WRITABLE else None
    if kind == "a":
        return text if text in ANALOG_READABLE else None
    if kind in "Dd":
        name = DIGITAL_ALIASES.get(text, text)
        allowed = DIGITAL_NAMES if kind == "D" else _DIGITAL_READ
        return name if name in allowed else None
    if kind == "n":
        return text if text in DIRECTION_BITS else None
    if kind == "m":
        if text.lstrip("+-").isdigit():
            return int(text)
        parts = text.split("|")
        if all(p in DIRECTION_BITS for p in parts):
            return sum({DIRECTION_BITS[p] for p in parts})
        return None
    if kind == "i":
        return int(text) if text.lstrip("+-").isdigit() else None
    if kind == "b":
        if text in ("true", "false"):
            return text == "true"
        return bool(int(text)) if text in ("0", "1") else None
    raise AssertionError(kind)


_KIND_NAMES = {"A": "an analog register to write (A-F, NEWS)",
               "a": "an analog register or source (A-F, NEWS, PIX, IN, XN, XE, XS, XW)",
               "D": "a digital register (R0-R12 or an SDK alias)",
               "d": "a digital register (R0-R12, an SDK alias, FLAG)",
               "n": "a direction (north, east, south, west)",
               "m": "a direction set (north|east|..., or 1-15)",
               "i": "an integer", "b": "true/false or 0/1"}


def _bind(c: _Context, st: Statement) -> tuple[Callable[..., None], list[Any]]:
    specs = MACROS.get(st.name)
    if specs is None:
        raise kernel_error(c.source, st.line, st.column, f"unknown macro {st.name!r}")
    fitting = [(sig, run) for sig, run in specs if len(sig) == len(st.args)]
    if not fitting:
        arities = sorted({len(sig) for sig, _ in specs})
        raise kernel_error(c.source, st.line, st.column,
                           f"{st.name} takes {' or '.join(map(str, arities))} argument(s),"
                           f" got {len(st.args)}")
    sig, run = fitting[0]
    values = []
    for kind, arg in zip(sig, st.args, strict=True):
        value = _convert(c, kind, arg.text)
        if value is None:
            raise kernel_error(c.source, st.line, arg.column,
                               f"{st.name}: {arg.text!r} is not {_KIND_NAMES[kind]}")
        values.append(value)
    return run, values


def check_program(program: Program) -> None:
    """Check every statement's macro, arity and register names without running it.

    Raises
    ------
    InputError
        ``FILE:LINE:COL: ...`` for the first unknown macro, wrong arity or wrong register.
    """
    dummy = _Context(ppa=None, images=(), statement=None, source=program.source)  # type: ignore[arg-type]
    for st in program.statements:
        _bind(dummy, st)


def _check_images(images: Sequence[np.ndarray]) -> list[np.ndarray]:
    out = []
    for i, img in enumerate(images):
        arr = check_real_array(img, f"image {i}")
        if arr.ndim != 2:
            raise InputError(f"image {i}: expected a 2-D grey image (H, W), got shape {arr.shape}")
        if arr.size and (arr.min() < 0 or arr.max() > 255):
            raise InputError(f"image {i}: grey values must be within 0..255")
        out.append(arr.astype(np.float32))
    if len({a.shape for a in out}) > 1:
        raise InputError(f"images differ in shape: {[a.shape for a in out]}")
    return out


def run_program(program: Program | str, images: Sequence[np.ndarray] | np.ndarray, *,
                noise_level: int = 0, seed: int = 0, chip: ChipConfig | None = None,
                source: str = "<kernel>") -> SdkRunResult:
    """Run an SDK kernel once on focalnav's chip.

    Parameters
    ----------
    program : Program or str
        A parsed program or kernel-language text.
    images : sequence of ndarray of shape (H, W), or one such array
        Grey images 0..255; each ``get_image`` (or ``getpix``) captures the next one. The chip
        is H x W unless ``chip`` says otherwise.
    noise_level : int
        Error-model level 0-3 (:class:`focalnav.ppa.noise.ErrorModel`).
    seed : int
        Seed of the chip's random draws.
    source : str
        File name used in error messages when ``program`` is text.

    Raises
    ------
    InputError
        A syntax error, unknown macro, wrong arity or register (``FILE:LINE:COL: ...``), an
        image that is not a 2-D grey image, or a program that captures more images than given.
    """
    if isinstance(program, str):
        program = parse_program(program, source=source)
    check_program(program)
    frames, chip = prepare_chip(images, noise_level, chip)
    session = Session(PPA(chip, error=noise_level, rng=seed, fused=False), frames, program.source)
    session.run(program.statements)
    return session.result()


def prepare_chip(images: Sequence[np.ndarray] | np.ndarray, noise_level: int,
                 chip: ChipConfig | None) -> tuple[list[np.ndarray], ChipConfig]:
    """Checked float32 frames and the chip they run on (sized from them unless ``chip``)."""
    if isinstance(images, np.ndarray) and images.ndim == 2:
        images = [images]
    frames = _check_images(images)
    if noise_level not in (0, 1, 2, 3):
        raise InputError(f"noise level must be 0, 1, 2 or 3, got {noise_level!r}")
    if chip is None:
        if not frames:
            raise InputError("no input image: the chip size is taken from the images")
        chip = ChipConfig(height=frames[0].shape[0], width=frames[0].shape[1])
    elif frames and frames[0].shape != (chip.height, chip.width):
        raise InputError(f"images are {frames[0].shape} but the chip is {chip.height} x {chip.width}")
    return frames, chip


class Session:
    """One chip on which statements run one after another (a program, or the kernel blocks and
    host reads of SDK host code, :mod:`focalnav.ppa.sdk.host`). Statements must have been
    checked (:func:`check_program`)."""

    def __init__(self, ppa: PPA, frames: Sequence[np.ndarray], source: str) -> None:
        self.source = source
        self._ctx = _Context(ppa=ppa, images=frames, statement=None, source=source)  # type: ignore[arg-type]

    def run(self, statements: Sequence[Statement]) -> None:
        """Run ``statements`` in order on the session's chip."""
        ctx = self._ctx
        for st in statements:
            ctx.statement = st
            run, values = _bind(ctx, st)
            try:
                run(ctx, *values)
            except InputError as exc:
                if str(exc).startswith(f"{self.source}:"):
                    raise
                raise ctx.fail(str(exc)) from None

    def read(self, statement: Statement) -> Any:
        """Run one host read-out (``scamp5_global_or`` ...) and return the value the host gets."""
        before = len(self._ctx.values)
        self.run([statement])
        if len(self._ctx.values) != before + 1:
            raise kernel_error(self.source, statement.line, statement.column,
                               f"{statement.name} is not a host read-out")
        return self._ctx.values[-1][2]

    def result(self) -> SdkRunResult:
        """Registers written so far (read out as the chip's ADC does), counts, host values."""
        ctx, ppa = self._ctx, self._ctx.ppa
        analog = {}
        digital = {}
        for name in sorted(ctx.written, key=_register_order):
            if name in ANALOG_WRITABLE:
                analog[name] = np.clip(np.rint(ppa.peek(name)), -128, 127).astype(np.int16)
            else:
                digital[name] = ppa.peek(name)
        return SdkRunResult(analog=analog, digital=digital, values=list(ctx.values),
                            counts=ppa.counts(), images_used=ctx.next_image)


def _register_order(name: str) -> tuple[int, int, str]:
    if name in ANALOG_WRITABLE:
        return (0, ANALOG_WRITABLE.index(name), name)
    if name == "FLAG":
        return (2, 0, name)
    return (1, int(name[1:]), name)


def run_kernel_files(kernel_path: str | Path, image_paths: Sequence[str | Path], out_dir: str | Path, *,
                     noise_level: int = 0, seed: int = 0, overwrite: bool = False) -> list[Path]:
    """Run an SDK kernel file on each image file; write ``<stem>.npz`` per image (every
    register the program wrote: int16 analog read-outs, bool digital) and ``summary.json``
    (instruction counts, chip time, host read-outs). Everything is read and checked, and the
    kernel run on every image, before anything is written; existing outputs are refused
    unless ``overwrite``.
    """
    from focalnav.core.imageio import load_image
    from focalnav.core.output import Outputs

    kernel_path = Path(kernel_path)
    try:
        text = kernel_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{kernel_path}: no such kernel file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{kernel_path}: cannot read the kernel ({exc})") from None
    program = parse_program(text, source=str(kernel_path))
    check_program(program)
    if not image_paths:
        raise InputError("give at least one image")
    files = [Path(p) for p in image_paths]
    names = [f.stem + ".npz" for f in files]
    if len(set(names)) != len(names):
        raise InputError("two images have the same stem; their outputs would collide")
    results = [run_program(program, [load_image(f)], noise_level=noise_level, seed=seed)
               for f in files]
    out = Path(out_dir)
    targets = [out / n for n in names] + [out / "summary.json"]
    entries = []
    with Outputs(files=targets, overwrite=overwrite) as w:
        for f, target, res in zip(files, targets, results, strict=False):
            w.write_npz(target, res.registers())
            entries.append({"input": str(f), "output": target.name,
                            "registers": list(res.registers()),
                            "counts": res.counts.to_dict(), "chip_time_s": res.counts.chip_time_s,
                            "host_values": [{"line": ln, "macro": m, "value": v} for ln, m, v in res.values]})
        w.write_json(targets[-1], {"kernel": str(kernel_path), "noise_level": noise_level,
                                   "seed": seed, "inputs": entries})
    return targets
