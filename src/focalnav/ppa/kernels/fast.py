"""FAST-16 corners on the chip: the 16-PE perimeter of the 5 x 5 square, a unary run counter.

The test (FAST on SCAMP, after Chen; REFERENCE.md section 1)
------------------------------------------------------------
A PE is a corner when at least ``arc`` consecutive samples of the 16 PEs on the perimeter of
the 5 x 5 square around it are all brighter than the centre by more than ``threshold``
(``sample - centre > t``, a *bright* corner) or all darker by more than ``threshold``
(``centre - sample > t``, a *dark* corner). Unlike software FAST it does not use the radius-3
Bresenham circle: the chip samples the square's perimeter because each next sample is then one
neighbour move of the previous one.

Ring order (row, col offsets from the centre; clockwise with rows pointing down, from 12
o'clock)::

    (-2, 0) (-2, 1) (-2, 2) (-1, 2) (0, 2) (1, 2) (2, 2) (2, 1)
    (2, 0) (2, -1) (2, -2) (1, -2) (0, -2) (-1, -2) (-2, -2) (-2, -1)

Program (``src`` the image, analog ``sample`` and ``diff``, digital counters and ``dst``)
------------------------------------------------------------------------------------------
``set_in(t)``; ``sample = src`` moved north twice (to ring position 0); then, for each
polarity (bright, then dark) ``N = 16 + arc - 1`` samples, moving ``sample`` one PE along the
ring before every sample but the first of a pass (the dark pass starts where the bright pass
ended, so the walk never goes back), so runs that wrap around the ring are caught:

1. test: ``bus(NEWS, sample); bus(diff, NEWS, src, IN)`` = ``sample - src - t`` (bright) or
   ``bus(NEWS, src); bus(diff, NEWS, sample, IN)`` = ``src - sample - t`` (dark): 2 buses;
2. 1-bit ADC: ``binarise(b, diff)``;
3. unary run counter, ``c_j`` = "the last j samples all passed":
   ``c_j = c_{j-1} AND b`` for ``j = arc .. 2`` (``c_arc`` is computed in the register of
   ``c_{arc-1}`` and OR-ed into ``dst`` at once, so it needs no register of its own), then
   ``c_1 = b`` by exchanging the names of the two registers (the program is unrolled on the
   controller, so the exchange costs no instruction).
   Counters that are not yet defined (the first samples of a pass) or can no longer reach
   ``arc`` (the last samples) are not updated, and the first ``c_arc`` of the call is AND-ed
   straight into ``dst``.
4. ``clear_border``: ``load_rect`` of the interior ``FAST_MARGIN`` PEs away from the edges into
   the register of ``b`` and ``dst = dst AND it``.

Per call at arc = 10 with both polarities and clear_border: 50 moves and 50 tests (200 buses),
50 binarise (50 where, 50 all, 50 digital), 320 AND/OR and 1 rectangle load: 671 instructions,
about 67 us at 10 MHz and one cycle each (see :func:`fast16_counts`), for any array size.

Registers
---------
Reads ``src`` (kept); writes analog ``sample``, ``diff`` and ``NEWS``; digital ``dst`` (the
result) and the first ``arc`` registers of ``dregs`` (``arc - 1`` counters and the sample bit;
default R1..R10 for arc = 10, R11 is then untouched). ``R0`` is never touched by default (the
proximity pipeline keeps the previous frame's corners there): at most ``arc + 1 <= 12``
digital registers are used. FLAG is set everywhere afterwards (binarise ends with ``all()``).

Edge behaviour
--------------
Each sample is brought to the PE by a chain of ``movx`` moves; beyond the array edge a move
delivers ``ChipConfig.analog_boundary``, and that value is then carried along by the later
moves. A sample is therefore the boundary value wherever its chain of moves passed outside the
array, which happens only within ``FAST_MARGIN`` = 4 PEs of the edge (two perimeter points
differ by at most 4 in each axis). With ``clear_border`` (default) those PEs are cleared, so the
result is exactly the plain test on the image and does not depend on the boundary value.

At error level 0 with FLAG set everywhere the kernel runs as fused array code with the same
registers (NEWS excepted) and the same instruction counts as the program.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba
import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import ANALOG_REGISTERS, PPA, ChipConfig
from focalnav.ppa.costs import CostCounter, InstructionCounts

__all__ = [
    "DEFAULT_DREGS", "FAST_MARGIN", "RING_OFFSETS", "FastConfig", "fast16", "fast16_counts",
    "fast16_reference", "opencv_fast_agreement", "opencv_threshold",
]

RING_OFFSETS: tuple[tuple[int, int], ...] = (
    (-2, 0), (-2, 1), (-2, 2), (-1, 2), (0, 2), (1, 2), (2, 2), (2, 1),
    (2, 0), (2, -1), (2, -2), (1, -2), (0, -2), (-1, -2), (-2, -2), (-2, -1),
)
FAST_MARGIN = 4
DEFAULT_DREGS = tuple(f"R{i}" for i in range(1, 12))  # R1..R11
_DIRECTION = {(-1, 0): "north", (0, 1): "east", (1, 0): "south", (0, -1): "west"}
_DIGITAL_OK = tuple(f"R{i}" for i in range(13))


@dataclass(frozen=True)
class FastConfig:
    """Parameters of :func:`fast16`.

    The default threshold, 10 LSB of the 0..127 half-range capture, is 20 grey levels of the
    0..255 image: the usual software FAST threshold (ORB's default, OpenCV's FAST tutorials).
    On scikit-image's camera, astronaut and brick images (256 x 256) it marks 1.2-2.8 % of
    the PEs (1003, 1859, 807 corners), about half as many as OpenCV's FAST-9 at the equivalent
    threshold 20 (arc 10 is stricter than 9), and 93-99 % of them lie within 2 px of an
    OpenCV corner (:func:`opencv_fast_agreement`). Chen's SCAMP code uses about 45 on a
    differently scaled image; 45 LSB here would leave only tens of corners per image.
    """

    threshold: int = param(10, "contrast threshold t: sample - centre > t (bright) or centre - sample > t (dark); LSB of the 0..127 half-range image", ge=0, le=127)
    arc: int = param(10, "consecutive samples (of 16) that must pass; the chip holds arc - 1 counters, the sample bit and the result in its 12 free digital registers", ge=1, le=11)
    bright: bool = param(True, "detect bright corners (samples brighter than the centre)")
    dark: bool = param(True, "detect dark corners (samples darker than the centre)")
    clear_border: bool = param(True, f"clear the PEs within {FAST_MARGIN} of the array edge (where a sample's chain of moves leaves the array)")

    def __post_init__(self) -> None:
        for name in ("threshold", "arc"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
                raise ConfigError(f"{name}: expected an integer, got {value!r}")
        for name in ("bright", "dark", "clear_border"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigError(f"{name}: expected true or false, got {getattr(self, name)!r}")
        validate(self)
        if not (self.bright or self.dark):
            raise ConfigError("bright, dark: at least one polarity must be enabled")


# ---------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class _Visit:
    ring: int                          # ring index 0..15 of the sample
    margins: tuple[int, int, int, int]  # (top, bottom, left, right): valid rows top..H-1-bottom


@dataclass(frozen=True)
class _Plan:
    ops: tuple[tuple, ...]                    # slots: int k = k-th of dregs, "acc" = dst
    passes: tuple[str, ...]                   # polarities in order
    visits: tuple[tuple[_Visit, ...], ...]    # per pass, N visits
    final: dict                               # slot -> ('win', pass, s, e) | ('acc',) | ('rect',)
    counts: dict[str, int]


@functools.cache
def _plan(arc: int, bright: bool, dark: bool, clear_border: bool) -> _Plan:
    n = 16 + arc - 1
    passes = tuple(p for p, on in (("bright", bright), ("dark", dark)) if on)
    ops: list[tuple] = []
    points = [(0, 0)]  # positions of the sample register after each move
    visits: list[list[_Visit]] = []
    counter = list(range(arc - 1))  # slot of c_1 .. c_{arc-1} at counter[j - 1]
    b = arc - 1                     # slot of the sample bit
    started = False
    ring_pos = 0

    def move(to: tuple[int, int]) -> None:
        here = points[-1]
        step = (to[0] - here[0], to[1] - here[1])
        ops.append(("move", _DIRECTION[step], len(points) == 1))
        points.append(to)

    for p, polarity in enumerate(passes):
        pass_visits = []
        for k in range(1, n + 1):
            if p == 0 and k == 1:
                move((-1, 0))
                move(RING_OFFSETS[0])
            elif k > 1:
                ring_pos += 1
                move(RING_OFFSETS[ring_pos % 16])
            here = points[-1]
            diffs = np.array([(here[0] - q[0], here[1] - q[1]) for q in points[:-1]])
            margins = (max(0, -int(diffs[:, 0].min())), max(0, int(diffs[:, 0].max())),
                       max(0, -int(diffs[:, 1].min())), max(0, int(diffs[:, 1].max())))
            pass_visits.append(_Visit(ring_pos % 16, margins))
            ops.append(("test", polarity))
            if arc == 1:
                if not started:
                    ops.append(("bin", "acc"))
                    started = True
                else:
                    ops.append(("bin", b))
                    ops.append(("or", "acc", "acc", b))
                continue
            ops.append(("bin", b))
            lo, hi = max(2, arc - (n - k)), min(k, arc)
            for j in range(hi, lo - 1, -1):
                if j == arc:
                    top = counter[arc - 2]
                    if not started:
                        ops.append(("and", "acc", top, b))
                        started = True
                    else:
                        ops.append(("and", top, top, b))
                        ops.append(("or", "acc", "acc", top))
                else:
                    ops.append(("and", counter[j - 1], counter[j - 2], b))
            if k <= n - arc + 1:  # c_1 = b: exchange the two registers' roles
                counter[0], b = b, counter[0]
        visits.append(pass_visits)
    if clear_border:
        ops.append(("rect", b))
        ops.append(("and", "acc", "acc", b))

    # what each written slot holds at the end, symbolically
    state: dict = {}
    current_pass = -1
    k = 0
    for op in ops:
        kind = op[0]
        if kind == "test":
            if k == n or current_pass < 0:
                current_pass, k = current_pass + 1, 0
            k += 1
        elif kind == "bin":
            state[op[1]] = ("acc",) if op[1] == "acc" else ("win", current_pass, k, k)
        elif kind in ("and", "or"):
            dst, x, y = op[1:]
            if dst == "acc":
                state["acc"] = ("acc",)
            else:
                wx, wy = state[x], state[y]
                assert wx[0] == wy[0] == "win" and wx[1] == wy[1] == current_pass
                assert wx[3] + 1 == wy[2] == wy[3] == k
                state[dst] = ("win", current_pass, wx[2], k)
        elif kind == "rect":
            state[op[1]] = ("rect",)
    counts: dict[str, int] = {}
    per_op = {"move": {"bus": 2}, "test": {"bus": 2},
              "bin": {"where": 1, "all": 1, "digital": 1},
              "and": {"digital": 1}, "or": {"digital": 1}, "rect": {"set": 1}}
    for op in ops:
        for name, c in per_op[op[0]].items():
            counts[name] = counts.get(name, 0) + c
    return _Plan(tuple(ops), passes, tuple(tuple(v) for v in visits), state, counts)


def fast16_counts(config: FastConfig = FastConfig()) -> InstructionCounts:
    """Instructions one :func:`fast16` call executes (independent of the image and array
    size) and the estimated chip time under the default cost model."""
    plan = _plan(config.arc, config.bright, config.dark, config.clear_border)
    counter = CostCounter()
    for name, n in plan.counts.items():
        counter.add(name, n)
    return counter.snapshot()


# ---------------------------------------------------------------------------- the kernel
def _check_registers(ppa: PPA, config: FastConfig, src: str, dst: str, sample: str, diff: str,
                     dregs: tuple[str, ...]) -> tuple[str, ...]:
    for name, what in ((sample, "sample"), (diff, "diff")):
        if name not in ANALOG_REGISTERS or name == "NEWS":
            raise InputError(f"{what} must be a writable analog register other than NEWS, got {name!r}")
    if src == "NEWS":
        raise InputError("src cannot be NEWS (it is the macros' temporary)")
    ppa.plane(src)  # raises for an unknown source
    if len({src, sample, diff}) != 3:
        raise InputError(f"src, sample and diff must be three different registers, got {src!r}, {sample!r}, {diff!r}")
    dregs = tuple(dregs)
    if len(dregs) < config.arc:
        raise InputError(f"arc = {config.arc} needs {config.arc} digital registers in dregs, got {len(dregs)}")
    regs = dregs[:config.arc]
    for name in (*regs, dst):
        if name not in _DIGITAL_OK:
            raise InputError(f"digital register {name!r} is not one of R0..R12")
    if len({*regs, dst}) != len(regs) + 1:
        raise InputError(f"dst and the first arc registers of dregs must differ, got {dst!r}, {regs}")
    return regs


def fast16(ppa: PPA, config: FastConfig = FastConfig(), *, src: str = "A", dst: str = "R12",
           sample: str = "B", diff: str = "C", dregs: tuple[str, ...] = DEFAULT_DREGS) -> None:
    """FAST-16 corner mask of analog ``src`` into digital ``dst`` (see the module docstring).

    Parameters
    ----------
    ppa : PPA
        The chip; ``src`` holds the image (LSB, 0..127 half-range capture).
    config : FastConfig
        Threshold, arc length, polarities, border clearing.
    src : str
        Analog source of the image (kept).
    dst : str
        Digital register of the result: 1 at corner PEs.
    sample, diff : str
        Analog registers overwritten (the moving sample and the test's difference).
    dregs : tuple of str
        Digital registers of which the first ``config.arc`` are overwritten (counters and the
        sample bit). Default R1..R11; R0 is not touched.
    """
    regs = _check_registers(ppa, config, src, dst, sample, diff, dregs)
    plan = _plan(config.arc, config.bright, config.dark, config.clear_border)
    ppa.set_in(config.threshold)
    if ppa.fused_exact and ppa.flag_all:
        _fast16_fused(ppa, config, plan, src, dst, sample, diff, regs)
    else:
        _fast16_program(ppa, plan, src, dst, sample, diff, regs)


def _rect(ppa: PPA) -> tuple[int, int, int, int] | None:
    h, w = ppa.config.height, ppa.config.width
    m = FAST_MARGIN
    if h <= 2 * m or w <= 2 * m:
        return None
    return (m, m, h - 1 - m, w - 1 - m)


def _fast16_program(ppa: PPA, plan: _Plan, src: str, dst: str, sample: str, diff: str,
                    regs: tuple[str, ...]) -> None:
    def reg(slot):
        return dst if slot == "acc" else regs[slot]

    for op in plan.ops:
        kind = op[0]
        if kind == "move":
            ppa.movx(sample, src if op[2] else sample, op[1])
        elif kind == "test":
            if op[1] == "bright":
                ppa.bus("NEWS", sample)
                ppa.bus(diff, "NEWS", src, "IN")  # sample - src - t
            else:
                ppa.bus("NEWS", src)
                ppa.bus(diff, "NEWS", sample, "IN")  # src - sample - t
        elif kind == "bin":
            ppa.binarise(reg(op[1]), diff)
        elif kind == "and":
            ppa.AND(reg(op[1]), reg(op[2]), reg(op[3]))
        elif kind == "or":
            ppa.OR(reg(op[1]), reg(op[2]), reg(op[3]))
        elif kind == "rect":
            rect = _rect(ppa)
            if rect is None:
                ppa.set(reg(op[1]), False)
            else:
                ppa.load_rect(reg(op[1]), *rect)


@functools.lru_cache(maxsize=16)
def _visit_masks(height: int, width: int, arc: int, bright: bool,
                 dark: bool) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Per pass, packed (N, 1, nw, H) words: 1 where the visit's chain of moves stayed inside,
    and their complement."""
    plan = _plan(arc, bright, dark, False)
    out = []
    for pass_visits in plan.visits:
        planes = np.zeros((len(pass_visits), 1, height, width), bool)
        for i, v in enumerate(pass_visits):
            top, bottom, left, right = v.margins
            if top < height - bottom and left < width - right:
                planes[i, 0, top:height - bottom, left:width - right] = True
        words = bits.pack(planes)
        outside = ~words
        for x in (words, outside):
            x.setflags(write=False)
        out.append((words, outside))
    return tuple(out)


@functools.lru_cache(maxsize=16)
def _rect_words(height: int, width: int) -> np.ndarray:
    """Packed (1, nw, H) interior rectangle of :func:`_rect` (all 0 on a small array)."""
    plane = np.zeros((1, height, width), bool)
    m = FAST_MARGIN
    if height > 2 * m and width > 2 * m:
        plane[:, m:height - m, m:width - m] = True
    words = bits.pack(plane)
    words.setflags(write=False)
    return words


def _runs(bk: np.ndarray, arc: int) -> np.ndarray:
    """OR over k of AND(bk[k .. k + arc - 1]) (windows of ``arc`` consecutive visits)."""
    run, length = bk, 1
    while 2 * length <= arc:
        run = run[:-length] & run[length:]
        length *= 2
    if length < arc:
        run = run[:-(arc - length)] & run[arc - length:]
    return np.bitwise_or.reduce(run, axis=0)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _ring_tests(flat, q0, n, starts, bnd, t, bright, dark, do_bright, do_dark):
    # pragma: no cover - compiled
    """For each ring sample i (flat index offset ``starts[i] - q0`` in the padded chip plane
    ``flat``) and i = 16 (the boundary value): d = fl(sample - centre) once, bright[i, j] =
    d > t, dark[i, j] = d < -t for j < n -- numpy's three passes per plane in one."""
    size = np.uint64(n)
    nt = -t
    for i in range(17):
        b = bright[i]
        k = dark[i]
        if i < 16:
            s = np.uint64(starts[i])
            if do_bright and do_dark:
                for j in range(size):
                    d = flat[s + j] - flat[np.uint64(q0) + j]
                    b[j] = d > t
                    k[j] = d < nt
            elif do_bright:
                for j in range(size):
                    b[j] = flat[s + j] - flat[np.uint64(q0) + j] > t
            else:
                for j in range(size):
                    k[j] = flat[s + j] - flat[np.uint64(q0) + j] < nt
        else:
            for j in range(size):
                d = bnd - flat[np.uint64(q0) + j]
                if do_bright:
                    b[j] = d > t
                if do_dark:
                    k[j] = d < nt


_GATHER = np.uint64(0x0102040810204080)  # x * this >> 56: the low bits of x's 8 bytes, in order


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _pack_tests(tests, stride, h, w, w4, out, chip):  # pragma: no cover - compiled
    """out[i, chip, k, r] = the packed bits (column c in bit c % 64) of test plane ``i``:
    bits.pack and its transpose in one pass, 8 columns per multiplication. ``tests`` holds the
    17 planes as uint64 words of 8 bytes 0/1 each, plane i from byte i * stride, PE (r, c) at
    byte r * w4 + c of its plane (``stride`` and ``w4`` multiples of 8; every word up to
    byte (h - 1) * w4 + 64 * nw of a plane readable). Bits past ``w`` are 0."""
    nw = (w + 63) // 64
    for i in range(17):
        plane = i * stride
        for k in range(nw):
            cnt = min(64, w - 64 * k)
            tail = np.uint64(0xFFFFFFFFFFFFFFFF) if cnt == 64 else (np.uint64(1) << np.uint64(cnt)) - np.uint64(1)
            for r in range(h):
                base = np.uint64((plane + r * w4 + 64 * k) // 8)
                word = np.uint64(0)
                for g in range(8):
                    word |= ((tests[base + np.uint64(g)] * _GATHER) >> np.uint64(56)) << np.uint64(8 * g)
                out[i, chip, k, r] = word & tail


@functools.lru_cache(maxsize=4)
def _test_buffers(size: int) -> np.ndarray:
    """Scratch test planes of :func:`_passed_words`, (2, 17, size + 64): bytes 0/1 only, as
    :func:`_pack_tests` needs (zeroed once; the bytes past the tests of a plane are never
    written; the 64 spare bytes cover the last word's read on narrow arrays)."""
    return np.zeros((2, 17, size + 64), bool)


def _passed_words(a: np.ndarray, bnd: np.float32, t: np.float32,
                  polarities: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Packed (17, B, nw, H) test bits per polarity: plane i < 16 for ring sample i (beyond the
    array: the boundary value), plane 16 for a sample equal to the boundary value.

    d = fl(sample - centre); the program's bright test fl(fl(s - c) - t) > 0 is exactly
    d > t and its dark test fl(fl(c - s) - t) > 0 exactly d < -t (rounding is symmetric).
    The differences run on the flattened padded image, one plane at a time, so that each
    operation is a contiguous 1-D loop over data that stays in cache (one compiled pass per
    plane, :func:`_ring_tests`).
    """
    nb, h, w = a.shape
    w4 = (w + 4 + 7) // 8 * 8  # padded row stride, a multiple of 8 (whole test words per row)
    padded = np.full((nb, h + 4, w4), bnd, np.float32)
    padded[:, 2:h + 2, 2:w + 2] = a
    q0 = 2 * w4 + 2  # flat index of PE (0, 0) in a chip's padded plane
    n = (h - 1) * w4 + w  # ... to PE (H - 1, W - 1), + 1
    size = (h + 4) * w4
    buffers = _test_buffers(size)  # (2, 17, size + 64) bool, reused: no page faults per frame
    passed = {pol: buffers[k] for k, pol in enumerate(polarities)}  # one chip, reused
    spare = buffers[1]  # stands for the polarity not asked for (then not written)
    out = {pol: np.empty((17, nb, bits.n_words(w), h), np.uint64) for pol in polarities}
    starts = np.array([q0 + dr * w4 + dc for dr, dc in RING_OFFSETS], np.int64)
    for chip in range(nb):  # one chip at a time keeps the working set in cache
        flat = padded[chip].reshape(-1)
        _ring_tests(flat, q0, n, starts, bnd, t, passed.get("bright", spare),
                    passed.get("dark", spare), "bright" in passed, "dark" in passed)
        for pol, m in passed.items():  # index j holds PE (j // w4, j % w4)
            _pack_tests(m.reshape(-1).view(np.uint64), m.shape[1], h, w, w4, out[pol], chip)
    return out


def _fast16_fused(ppa: PPA, config: FastConfig, plan: _Plan, src: str, dst: str, sample: str,
                  diff: str, regs: tuple[str, ...]) -> None:
    a = ppa.plane(src)
    nb, h, w = a.shape
    bnd = np.float32(ppa.config.analog_boundary)
    t = np.float32(config.threshold)
    passed = _passed_words(a, bnd, t, plan.passes)
    masks = _visit_masks(h, w, config.arc, config.bright, config.dark)
    acc = None
    per_pass = []
    for p, polarity in enumerate(plan.passes):
        words = passed[polarity]  # (17, B, nw, H)
        ring = np.fromiter((v.ring for v in plan.visits[p]), np.intp)
        valid, outside = masks[p]
        bk = words[ring] & valid
        bk |= words[16] & outside
        per_pass.append(bk)
        runs = _runs(bk, config.arc)
        acc = runs if acc is None else acc | runs
    rect_words = None
    if config.clear_border:
        rect_words = np.repeat(_rect_words(h, w), nb, axis=0)
        acc &= rect_words
    for slot, what in plan.final.items():
        name = dst if slot == "acc" else regs[slot]
        if what[0] == "acc":
            value = acc
        elif what[0] == "rect":
            value = rect_words
        else:
            _, p, s, e = what
            value = np.bitwise_and.reduce(per_pass[p][s - 1:e], axis=0)
        ppa.store_digital_words(name, np.ascontiguousarray(value))
    # analog registers as the last move and test leave them
    last = plan.visits[-1][-1]
    dr, dc = RING_OFFSETS[last.ring]
    top, bottom, left, right = last.margins
    s_plane = np.full((nb, h, w), bnd, np.float32)
    if top < h - bottom and left < w - right:
        s_plane[:, top:h - bottom, left:w - right] = a[:, dr + top:dr + h - bottom,
                                                      dc + left:dc + w - right]
    c_plane = s_plane - a if plan.passes[-1] == "bright" else a - s_plane
    c_plane -= t
    ppa.store_analog(sample, s_plane)
    ppa.store_analog(diff, c_plane)
    for name, n in plan.counts.items():
        ppa.counter.add(name, n)


# ---------------------------------------------------------------------------- references
def fast16_reference(image: np.ndarray, config: FastConfig = FastConfig(), *,
                     boundary: float = 0.0) -> np.ndarray:
    """Independent plain-numpy version of the same test, for tests.

    Packs the 16 perimeter tests of each pixel (samples sorted by angle around the centre;
    beyond the image they read ``boundary``) into a 16-bit code, in float32 like the chip at
    error level 0, and looks the code up in a table of the codes that hold a cyclic run of
    ``arc`` passing samples (:func:`_run_table`); exactly the cumulative-sum window test it
    replaced, about 10x faster.

    Parameters
    ----------
    image : ndarray of shape (H, W), float, LSB (0..127 half-range capture)

    Returns
    -------
    corners : ndarray of shape (H, W), bool
        Equal to :func:`fast16` at error level 0 with ``clear_border`` (which clears the
        ``FAST_MARGIN``-PE border); without it, equal except within ``FAST_MARGIN`` PEs of the
        edge, where the chip's samples depend on the path of its moves (module docstring).
    """
    img = check_real_array(image, "image").astype(np.float32)
    if img.ndim != 2:
        raise InputError(f"image must be 2-D (H, W), got shape {img.shape}")
    h, w = img.shape
    offsets = [(r, c) for r in range(-2, 3) for c in range(-2, 3) if max(abs(r), abs(c)) == 2]
    offsets.sort(key=lambda o: np.arctan2(o[1], -o[0]) % (2 * np.pi))
    padded = np.pad(img, 2, constant_values=np.float32(boundary))
    t = np.float32(config.threshold)
    table = _run_table(config.arc)
    diff = np.empty((h, w), np.float32)
    passed = np.empty((h, w), bool)
    out = np.zeros((h, w), bool)
    for on, bright in ((config.bright, True), (config.dark, False)):
        if not on:
            continue
        code = np.zeros((h, w), np.uint16)
        for i, (r, c) in enumerate(offsets):
            np.subtract(padded[2 + r:2 + r + h, 2 + c:2 + c + w], img, out=diff)
            if bright:
                np.greater(diff, t, out=passed)  # sample - centre > t
            else:
                np.less(diff, -t, out=passed)  # centre - sample > t (rounding is symmetric)
            code |= passed.view(np.uint8).astype(np.uint16) << np.uint16(i)
        out |= table[code]
    if config.clear_border:
        m = FAST_MARGIN
        out[:m] = False
        out[h - m:] = False
        out[:, :m] = False
        out[:, w - m:] = False
    return out


@functools.cache
def _run_table(arc: int) -> np.ndarray:
    """(65536,) bool: does the 16-bit code (bit i = sample i passed) hold ``arc`` consecutive
    set bits, cyclically?"""
    codes = np.arange(1 << 16, dtype=np.uint32)
    ring = ((codes[:, None] >> np.arange(16, dtype=np.uint32)) & 1).astype(bool)
    ring = np.concatenate([ring, ring[:, :arc - 1]], axis=1)
    run = np.ones((codes.size, 16), bool)
    for k in range(arc):
        run &= ring[:, k:k + 16]
    table = run.any(axis=1)
    table.setflags(write=False)
    return table


def opencv_threshold(config: FastConfig) -> int:
    """The OpenCV FAST threshold (grey levels of the 0..255 image) equivalent to
    ``config.threshold`` (LSB of the 0..127 capture): ``round(t * 255 / 127)``."""
    return round(config.threshold * 255 / 127)


def opencv_fast_agreement(image: np.ndarray, config: FastConfig = FastConfig(), *,
                          radius_px: float = 2.0) -> dict[str, float]:
    """Our chip corners vs OpenCV's FAST-9/16 (no non-maximum suppression) on the same image.

    The image is captured as the pipeline does (``capture(image / 255)`` into the 0..127 half
    range, error level 0) and :func:`fast16` runs on it; OpenCV gets the same image as uint8
    with the equivalent threshold :func:`opencv_threshold`. Both corner sets are compared only
    at least ``FAST_MARGIN`` pixels from the edge (OpenCV skips a 3-pixel border, the chip
    ``FAST_MARGIN``). The two detectors differ in sampling pattern (square perimeter vs radius-3
    circle) and arc (``config.arc`` vs 9), so they agree only in part.

    Parameters
    ----------
    image : ndarray of shape (H, W), grey 0..255 (rounded and clipped to uint8)
    radius_px : float
        A corner is matched if the other set has a corner within this distance (pixels).

    Returns
    -------
    dict of str to float
        ``ours_count``, ``opencv_count``, ``ours_matched`` (fraction of ours within
        ``radius_px`` of an OpenCV corner), ``opencv_matched`` (fraction of OpenCV's within
        ``radius_px`` of ours), ``opencv_threshold``, ``radius_px``.
    """
    import cv2
    from scipy.spatial import cKDTree

    img = check_real_array(image, "image")
    if img.ndim != 2:
        raise InputError(f"image must be 2-D (H, W), got shape {img.shape}")
    if not radius_px >= 0:
        raise InputError(f"radius_px must be >= 0, got {radius_px!r}")
    grey = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    h, w = grey.shape
    ppa = PPA(ChipConfig(height=h, width=w))
    ppa.capture(grey.astype(np.float32) / np.float32(255.0))
    ppa.mov("A", "PIX")
    fast16(ppa, config)
    ours = np.argwhere(ppa.peek("R12")).astype(np.float64)
    cv_t = opencv_threshold(config)
    detector = cv2.FastFeatureDetector_create(threshold=cv_t, nonmaxSuppression=False,
                                              type=cv2.FastFeatureDetector_TYPE_9_16)
    keypoints = detector.detect(grey)
    theirs = np.array([(kp.pt[1], kp.pt[0]) for kp in keypoints], np.float64).reshape(-1, 2)
    m = FAST_MARGIN

    def inside(rc: np.ndarray) -> np.ndarray:
        keep = ((rc[:, 0] >= m) & (rc[:, 0] <= h - 1 - m) & (rc[:, 1] >= m) & (rc[:, 1] <= w - 1 - m))
        return rc[keep]

    ours, theirs = inside(ours), inside(theirs)

    def matched(a: np.ndarray, b: np.ndarray) -> float:
        if len(a) == 0:
            return float("nan")
        if len(b) == 0:
            return 0.0
        dist, _ = cKDTree(b).query(a, k=1)
        return float(np.mean(dist <= radius_px + 1e-9))

    return {"ours_count": float(len(ours)), "opencv_count": float(len(theirs)),
            "ours_matched": matched(ours, theirs), "opencv_matched": matched(theirs, ours),
            "opencv_threshold": float(cv_t), "radius_px": float(radius_px)}
