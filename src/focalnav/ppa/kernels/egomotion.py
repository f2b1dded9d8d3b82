"""Yaw/pitch egomotion: the global integer image shift that best aligns the previous frame.

Sign convention: the result ``(dx, dy)`` (PE) is the image motion from the previous to the
current frame, ``current(r, c) ~= previous(r - dy, c - dx)``: ``dx > 0`` means the image
content moved east (to larger columns, e.g. the camera yawed left), ``dy > 0`` that it moved
south (to larger rows, e.g. the camera pitched up).

Every candidate ``(dx, dy)`` with ``|dx| <= max_shift_x`` and ``|dy| <= max_shift_y`` is
evaluated (exhaustive search) by the sum of absolute differences over a central evaluation
region (``margin`` PEs off every edge, a rectangle loaded into a digital mask), the same
region for every candidate so that the PEs that shifting brings in from beyond the edge never
enter a sum. The winner has the smallest SAD; ties go to the smallest ``|dx| + |dy|``, then
the smallest ``|dy|`` (yaw before pitch), then the first in search order.

Search order: ``dy`` in ``0, 1, ..., max_shift_y, -1, ..., -max_shift_y`` (outer) and ``dx``
in ``0, 1, ..., max_shift_x, -1, ..., -max_shift_x`` (inner): each leg walks away from the
unshifted frame one PE at a time, so a shifted register never holds values that went past the
array edge and came back.

Program (analog ``current`` and ``previous`` read only; analog temporaries ``B``, ``E``, ``F``;
digital ``mask``):

1. ``mask = rect(margin .. H - 1 - margin, margin .. W - 1 - margin)`` (one rectangle load);
2. for each ``dy`` in search order the vertically shifted frame V: ``previous`` itself for
   ``dy = 0``, else ``E``, made by one ``movx`` per step (``movx(E, previous, north)`` for
   ``dy = 1``, ``movx(E, E, north)`` for ``dy = 2, ...``; ``south`` for negative ``dy``);
3. for each ``dx`` likewise the shifted frame S: V for ``dx = 0``, else ``F`` made from V by
   ``movx`` reads from the west (``dx > 0``) or east (``dx < 0``); then
   ``B = current - S``, ``B = |B|``, ``SAD = global_sum(B, mask)``;
4. the controller picks the winner from the (2 max_shift_y + 1)(2 max_shift_x + 1) sums.

Inside the evaluation region ``S(r, c) = previous(r - dy, c - dx)`` exactly
(``margin >= max_shift_x, max_shift_y``). Per call: ``2 max_shift_y + (2 max_shift_y + 1)
2 max_shift_x`` movx (2 buses each) and per candidate 5 buses, a where/all pair and one
global sum (default: 45 candidates, ~0.68 ms of chip time, dominated by the 45 global sums;
the paper's Table I gives 702 us for this stage).

Afterwards ``B = |current - S|`` of the last candidate (``dx = -max_shift_x``, ``dy =
-max_shift_y``), ``E``/``F`` the last shifted planes (untouched when the corresponding max shift
is 0), ``mask`` the evaluation region, FLAG set everywhere, NEWS unspecified.

At error level 0 with FLAG set everywhere the search runs as fused array code: SADs of all
candidates from fixed-point (1/128 LSB) slices with a proven error bound, and the chip's own
float sum recomputed for the candidates that bound cannot separate, so the winner, the final
registers and the instruction counts equal the program's exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa.chip import ADC_MAX, ADC_MIN, PPA
from focalnav.ppa.kernels.windows import _rect_words


@dataclass(frozen=True)
class EgomotionConfig:
    """Parameters of :func:`egomotion`."""

    max_shift_x: int = param(4, "largest |dx| searched (PE; yaw). 4 PE covers ~1 deg/frame at 250 fps, "
                                "a fast RC-car turn of ~250 deg/s with a ~60 deg lens", ge=0, le=32)
    max_shift_y: int = param(2, "largest |dy| searched (PE; pitch): body pitch on a car is smaller", ge=0, le=32)
    margin: int = param(8, "PEs left out of the evaluation region at every edge; must be >= both max shifts",
                        ge=0, le=1024)

    def __post_init__(self) -> None:
        validate(self)
        if self.margin < max(self.max_shift_x, self.max_shift_y):
            raise ConfigError(f"margin: {self.margin} must be >= max_shift_x ({self.max_shift_x}) "
                              f"and max_shift_y ({self.max_shift_y})")

    @property
    def candidates(self) -> list[tuple[int, int]]:
        """Every (dx, dy) in search order (see the module docstring)."""
        return [(dx, dy) for dy in _leg_order(self.max_shift_y) for dx in _leg_order(self.max_shift_x)]


def _leg_order(m: int) -> list[int]:
    """0, 1, ..., m, -1, ..., -m."""
    return [*range(m + 1), *range(-1, -m - 1, -1)]


def _leg_steps(m: int) -> list[tuple[int, bool]]:
    """Per offset of :func:`_leg_order`: (sign of the one-PE move that reaches it, 0 for
    the unshifted frame; whether that move starts from the unshifted frame)."""
    return [(int(np.sign(d)), abs(d) == 1) for d in _leg_order(m)]


def _tie_key(sad: float, dx: int, dy: int, order: int) -> tuple:
    return (sad, abs(dx) + abs(dy), abs(dy), order)


def _region(config: EgomotionConfig, height: int, width: int) -> tuple[int, int, int, int]:
    m = config.margin
    if height <= 2 * m or width <= 2 * m:
        raise InputError(f"margin {m} leaves no evaluation region in a {height} x {width} array")
    return m, m, height - 1 - m, width - 1 - m


def egomotion(ppa: PPA, config: EgomotionConfig = EgomotionConfig(), *, current: str = "A",
              previous: str = "D", tmp: tuple[str, str, str] = ("B", "E", "F"),
              mask: str = "R11") -> np.ndarray:
    """Integer global shift (dx, dy) of ``previous`` that best matches ``current``.

    Parameters
    ----------
    ppa : PPA
        The chip (or batch of chips).
    config : EgomotionConfig
        Search range and evaluation margin.
    current, previous : str
        Analog frames (read only), LSB.
    tmp : (str, str, str)
        Analog temporaries: the absolute difference, the vertically and the fully shifted
        previous frame; distinct and not ``current``/``previous``.
    mask : str
        Digital register for the evaluation region (overwritten).

    Returns
    -------
    shift : ndarray of shape (2,) or (B, 2), int64
        (dx, dy) in PE with ``current(r, c) ~= previous(r - dy, c - dx)``.
    """
    b, e, f = tmp
    if len({b, e, f, current, previous}) != 5 or "NEWS" in tmp:
        raise InputError(f"egomotion needs three distinct analog temporaries other than current, "
                         f"previous and NEWS, got {tmp!r}")
    if mask not in ppa.words or mask == "FLAG":
        raise InputError(f"egomotion needs a digital register R0-R12 for the mask, got {mask!r}")
    region = _region(config, ppa.config.height, ppa.config.width)
    if ppa.fused_exact and ppa.flag_all:
        return _egomotion_fused(ppa, config, current, previous, b, e, f, mask, region)
    n_chips = 1 if ppa.batch is None else ppa.batch
    ppa.load_rect(mask, *region)
    sads = []
    for vstep, v_first in _leg_steps(config.max_shift_y):
        vsrc = previous
        if vstep:  # dy > 0: content moves south, each PE reads its north neighbour
            ppa.movx(e, previous if v_first else e, "north" if vstep > 0 else "south")
            vsrc = e
        for hstep, h_first in _leg_steps(config.max_shift_x):
            hsrc = vsrc
            if hstep:  # dx > 0: content moves east, each PE reads its west neighbour
                ppa.movx(f, vsrc if h_first else f, "west" if hstep > 0 else "east")
                hsrc = f
            ppa.sub(b, current, hsrc)
            ppa.abs(b, b)
            sads.append(np.atleast_1d(ppa.global_sum(b, mask=mask)))
    sad = np.stack(sads, axis=1)  # (n_chips, n_candidates)
    out = np.array([_pick(config, sad[k]) for k in range(n_chips)], np.int64)
    return out[0] if ppa.batch is None else out


def _pick(config: EgomotionConfig, sad: np.ndarray, which=None) -> tuple[int, int]:
    cands = config.candidates
    idx = range(len(cands)) if which is None else which
    best = min(idx, key=lambda k: _tie_key(float(sad[k]), *cands[k], k))
    return cands[best]


# ---------------------------------------------------------------- fused path
_SCALE = 128.0  # fixed point of the fast SADs: 1/128 LSB, |values| < 256 fit int16


def _chip_sad(cur: np.ndarray, prev: np.ndarray, region, dx: int, dy: int) -> float:
    """The chip's global_sum of |cur - shifted prev| over the region, computed the way
    PPA.global_sum does (float32 values, zeros outside, float64 sum of the whole plane)."""
    r0, c0, r1, c1 = region
    values = np.zeros(cur.shape, np.float32)
    d = np.subtract(cur[r0:r1 + 1, c0:c1 + 1], prev[r0 - dy:r1 + 1 - dy, c0 - dx:c1 + 1 - dx])
    np.abs(d, out=d)
    values[r0:r1 + 1, c0:c1 + 1] = np.clip(d, ADC_MIN, ADC_MAX)
    return float(values[None].sum(axis=(1, 2), dtype=np.float64)[0])


def _sad_stage(qc: np.ndarray, qp: np.ndarray, region, cands, which, scale: float) -> np.ndarray:
    """cv2 L1 norms of fixed-point frames over the region for candidates ``which``, in LSB."""
    r0, c0, r1, c1 = region
    cur_r = qc[r0:r1 + 1, c0:c1 + 1]
    out = np.empty(len(which))
    for i, k in enumerate(which):
        dx, dy = cands[k]
        out[i] = cv2.norm(cur_r, qp[r0 - dy:r1 + 1 - dy, c0 - dx:c1 + 1 - dx], cv2.NORM_L1)
    return out / scale


def _survivors(approx: np.ndarray, which: np.ndarray, bound: float) -> np.ndarray:
    """Candidates whose SAD may be the smallest, given |approx - exact| <= bound."""
    return which[approx <= approx.min() + 2 * bound]


def _search_one(config: EgomotionConfig, cur: np.ndarray, prev: np.ndarray, region) -> tuple[int, int]:
    r0, c0, r1, c1 = region
    cands = config.candidates
    lo = min(float(cur.min()), float(prev.min()))
    hi = max(float(cur.max()), float(prev.max()))
    if hi - lo > ADC_MAX or max(abs(lo), abs(hi)) >= 255.0:
        # differences may clip in the global sum, or overflow int16: the chip's sums throughout
        sad = np.array([_chip_sad(cur, prev, region, dx, dy) for dx, dy in cands])
        return _pick(config, sad)
    n = (r1 - r0 + 1) * (c1 - c0 + 1)
    which = np.arange(len(cands))
    # error of the chip's float32 |difference| (< 1e-5 LSB per PE for |d| <= 127) and of the sums
    slack = n * 1e-5 + 1.0
    if lo >= 0 and hi <= 127.5:
        # stage 1: uint8 at 1/2 LSB, rounded: |x - q / 2| <= 1/4 per value, 1/2 per difference
        q8c = cv2.convertScaleAbs(cur, alpha=2.0)
        q8p = cv2.convertScaleAbs(prev, alpha=2.0)
        which = _survivors(_sad_stage(q8c, q8p, region, cands, which, 2.0), which, n * 0.5 + slack)
    if which.size > 1:
        # stage 2: int16 at 1/128 LSB, truncated: < 1/128 per value, < 2/128 per difference
        scale = np.float32(_SCALE)
        qc = np.multiply(cur, scale).astype(np.int16)
        qp = np.multiply(prev, scale).astype(np.int16)
        which = _survivors(_sad_stage(qc, qp, region, cands, which, _SCALE), which,
                           n * (2.0 / _SCALE) + slack)
    if which.size == 1:
        return cands[int(which[0])]
    sad = np.full(len(cands), np.inf)
    for k in which:
        sad[k] = _chip_sad(cur, prev, region, *cands[k])
    return _pick(config, sad, which=[int(k) for k in which])


def _shift_planes(x: np.ndarray, dx: int, dy: int, keep_rows: tuple[int, int],
                  keep_cols: tuple[int, int], boundary: float) -> np.ndarray:
    """out(r, c) = x(r - dy, c - dx) for r in keep_rows, c in keep_cols (inclusive), the
    boundary value elsewhere (what one-directional movx chains leave)."""
    out = np.full(x.shape, np.float32(boundary))
    ra, rb = keep_rows
    ca, cb = keep_cols
    if ra <= rb and ca <= cb:
        out[:, ra:rb + 1, ca:cb + 1] = x[:, ra - dy:rb + 1 - dy, ca - dx:cb + 1 - dx]
    return out


def _egomotion_fused(ppa: PPA, config: EgomotionConfig, current: str, previous: str, b: str,
                     e: str, f: str, mask: str, region) -> np.ndarray:
    h, w = ppa.config.height, ppa.config.width
    cur = ppa.plane(current)
    prev = ppa.plane(previous)
    out = np.array([_search_one(config, cur[k], prev[k], region) for k in range(cur.shape[0])],
                   np.int64)
    mx, my = config.max_shift_x, config.max_shift_y
    bnd = ppa.config.analog_boundary
    # final registers: the last legs end at dy = -my (E) and dx = -mx (F)
    ppa.store_digital_words(mask, np.broadcast_to(_rect_words(h, w, region), ppa.words[mask].shape).copy())
    ppa.counter.add("set")  # the rectangle load
    last = prev
    if my:
        last = _shift_planes(prev, 0, -my, (0, h - 1 - my), (0, w - 1), bnd)
        ppa.store_analog(e, last)
    if mx:
        last = _shift_planes(last, -mx, 0, (0, h - 1), (0, w - 1 - mx), bnd)
        ppa.store_analog(f, last)
    diff = np.empty_like(cur)
    for k in range(cur.shape[0]):  # float32 |a - b|, bit for bit what sub + abs store
        cv2.absdiff(cur[k], last[k], dst=diff[k])
    ppa.store_analog(b, diff)
    n_cand = (2 * mx + 1) * (2 * my + 1)
    n_movx = 2 * my + (2 * my + 1) * 2 * mx
    ppa.counter.add("bus", 2 * n_movx + 5 * n_cand)
    ppa.counter.add("where", n_cand)
    ppa.counter.add("all", n_cand)
    ppa.counter.add("global_sum", n_cand)
    return out[0] if ppa.batch is None else out


# ---------------------------------------------------------------- reference
def egomotion_reference(current: np.ndarray, previous: np.ndarray,
                        config: EgomotionConfig = EgomotionConfig(), *,
                        return_sad: bool = False):
    """Independent numpy reference: (dx, dy) int64 (2,), optionally with the SAD of every
    candidate as float64 (2 max_shift_y + 1, 2 max_shift_x + 1) (rows dy, columns dx).

    ``current`` and ``previous`` are float (H, W) frames in LSB; the SAD is taken over the
    same central region, differences clipped to the ADC range like the chip's global sum.
    """
    cur = np.asarray(current, np.float64)
    prev = np.asarray(previous, np.float64)
    if cur.ndim != 2 or cur.shape != prev.shape:
        raise InputError(f"current and previous must be 2-D of one shape, got {cur.shape} and {prev.shape}")
    r0, c0, r1, c1 = _region(config, *cur.shape)
    mx, my = config.max_shift_x, config.max_shift_y
    sad = np.empty((2 * my + 1, 2 * mx + 1))
    target = cur[r0:r1 + 1, c0:c1 + 1]
    for dy in range(-my, my + 1):
        for dx in range(-mx, mx + 1):
            moved = prev[r0 - dy:r1 + 1 - dy, c0 - dx:c1 + 1 - dx]
            sad[dy + my, dx + mx] = np.minimum(np.abs(target - moved), ADC_MAX).sum()
    # ties: smallest |dx| + |dy|, then |dy|, then dy >= 0 before dy < 0 and likewise dx,
    # then smaller |offset| (the search order)
    best = min((sad[dy + my, dx + mx], abs(dx) + abs(dy), abs(dy), dy < 0, abs(dy), dx < 0, abs(dx), dx, dy)
               for dy in range(-my, my + 1) for dx in range(-mx, mx + 1))
    shift = np.array(best[-2:], np.int64)
    return (shift, sad) if return_sad else shift
