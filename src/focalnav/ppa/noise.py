"""Analog error model of the simulated chip, in four levels.

No calibrated per-operation noise figures for SCAMP-5 are public. The defaults below are
assumptions taken from open simulators (cpa-sim: per-op Gaussian noise 0.09, fixed-pattern
noise 0.05; the SCAMP-5c simulator's level structure) and are documented as such; every one
is configurable. Values are in LSB of the chip's 8-bit scale (captured images span 0..127 in
half range, -128..127 in full range).

Levels (each includes the ones below it):

0. none: ideal arithmetic in float32.
1. transfer error on every analog write (additive Gaussian, ``transfer_sigma``, plus an optional
   part proportional to the value, ``transfer_relative_sigma``, and an optional systematic loss
   ``transfer_loss`` as in cpa-sim's non-linearity), error on every constant load
   (``in_sigma``), temporal read noise on every capture (``capture_sigma``) and a relative error
   of global sums (``global_sum_relative_sigma``).
2. soft saturation: stored values beyond ``saturation_knee`` are compressed smoothly towards
   ``saturation_limit`` (no hard threshold), so in(70) + in(80) still stores about 150.
3. fixed-pattern mismatch: a per-PE offset (``fpn_sigma``) added on every analog write and a
   per-PE photodiode gain error (``pixel_gain_sigma``) on every capture, drawn once per chip.

Gaussian draws come from a bank of standard normals generated once from the chip's seed; each
write takes a slice at a fresh random offset. Per PE, successive draws are independent to a very
good approximation and the marginal statistics are exact, while a draw costs one array addition
instead of a full normal sampling (which would cost ~300 us at 256 x 256).

Speed: the error of one write (loss, additive transfer error, soft saturation, fixed pattern)
is applied by :func:`noisy_write`, one compiled call of two passes (numba, a core dependency: 4-10x
faster than the numpy passes it replaces on writes that reach the knee). The result is
bit-identical to the step-by-step numpy form, except that ``tanh`` of the saturation is a
float32 rational approximation whose results differ from numpy's float32 ``tanh`` by at most
2 ulp of the stored value (3.1e-5 LSB at 256 LSB), and only for values beyond the knee
(tested in ``tests/ppa/test_noise.py``).

A whole macro (its 1-3 writes, e.g. ``add``: ``bus(NEWS, a, b); bus(d, NEWS)``) runs as one
compiled call, :func:`macro_write`. Unmasked and with no write able to pass the knee, each PE
goes through all the macro's writes in one pass (:func:`_fused_macro`; movx: two passes, the
second reading the neighbour's NEWS). Unmasked with the knee checked, bus, mov, add, sub,
div2 and movx make one pass per write over blocks of 64 PEs of a row (:func:`_fused_bus_knee`:
the values into a block buffer, then saturation only on a block holding a value past the knee,
and the fixed pattern; a bus's NEWS-neighbour source is gathered per block). Otherwise (masked,
abs, bus2) the macro makes one pass per write (sum, loss,
draw), plus saturation and the fixed pattern in one more pass when a value can pass the
knee (:func:`_saturate_into`, out of place: in place, LLVM turned the select of the saturated
and the unchanged value into a masked store, vmaskmovps, and the loop ran 2-3x slower on
Zen 2). The values, the bounds-free decisions and the order of the random draws are those of
the one-write-at-a-time path, bit for bit (tested against it). Saturation is the slow part: the
rational tanh costs ~1.3 ns per PE of a block it runs on at a load of ~13 on the 2-core VM (the
same with its division replaced by a multiplication: the 13 multiply-adds are the floor).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError


@dataclass(frozen=True)
class ErrorModel:
    """Error-model parameters (LSB units, see the module docstring for each level)."""

    level: int = param(0, "error level: 0 none, 1 transfer+IN, 2 +soft saturation, 3 +mismatch", ge=0, le=3)
    transfer_sigma: float = param(0.09, "std of additive error per analog write (LSB; cpa-sim's figure)", ge=0)
    transfer_relative_sigma: float = param(0.0, "std of error per write proportional to |value| (Cain's emulator uses 0.005)", ge=0)
    transfer_loss: float = param(0.0, "systematic fractional loss per write (cpa-sim uses 0.07)", ge=0, lt=1)
    in_sigma: float = param(0.5, "std of error per constant load, per PE (LSB; assumption)", ge=0)
    capture_sigma: float = param(0.5, "std of temporal read noise per capture (LSB; assumption)", ge=0)
    global_sum_relative_sigma: float = param(0.01, "relative std of a global sum (assumption)", ge=0)
    saturation_knee: float = param(128.0, "|value| above which soft saturation starts (LSB)", gt=0)
    saturation_limit: float = param(256.0, "asymptote of soft saturation (LSB)", gt=0)
    fpn_sigma: float = param(0.05, "std of the per-PE fixed offset added on every analog write (LSB; cpa-sim)", ge=0)
    pixel_gain_sigma: float = param(0.01, "std of the per-PE photodiode gain (fraction; assumption)", ge=0)

    def __post_init__(self) -> None:
        validate(self)
        if self.saturation_limit <= self.saturation_knee:
            raise ConfigError("saturation_limit must be greater than saturation_knee")


def soft_saturate(values: np.ndarray, knee: float, limit: float) -> float:
    """Compress |values| beyond ``knee`` smoothly towards ``limit``, in place; returns the
    largest |value| afterwards (a bound).

    f(v) = v for |v| <= knee, else sign(v) * (knee + s * tanh((|v| - knee) / s)) with
    s = limit - knee: continuous with slope 1 at the knee, bounded by ``limit``.
    """
    largest = max(float(values.max()), -float(values.min()))
    if largest <= knee:  # the common case: two read passes
        return largest
    over = np.abs(values) > knee
    v = values[over]
    span = limit - knee
    values[over] = np.sign(v) * (knee + span * np.tanh((np.abs(v) - knee) / span))
    return knee + span * float(np.tanh((largest - knee) / span))


# Float32 rational approximation of tanh on [0, 7.9] (Eigen's generic_fast_tanh_float, odd
# numerator of degree 13 over an even denominator of degree 6; tanh(7.9) = 1 in float32).
_TANH_P = tuple(np.float32(c) for c in (
    4.89352455891786e-03, 6.37261928875436e-04, 1.48572235717979e-05, 5.12229709037114e-08,
    -8.60467152213735e-11, 2.00018790482477e-13, -2.76076847742355e-16))
_TANH_Q = tuple(np.float32(c) for c in (
    4.89352518554385e-03, 2.26843463243900e-03, 1.18534705686654e-04, 1.19825839466702e-06))
_TANH_CLAMP = np.float32(7.90531110763549805)
_ZERO = np.float32(0.0)


_BLOCK = 64  # PEs per block of the kernel (a quarter row): in L1 across its three loops
_U = np.uint64  # unsigned indices: numba then emits no negative-index checks, LLVM vectorises


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _tanh_sat(v, knee, span, inv_span):  # pragma: no cover - compiled
    """f(v) of :func:`soft_saturate` in float32 with the rational tanh (v for |v| <= knee);
    ``inv_span`` = 1 / ``span`` in float32. Branch-free: LLVM vectorises loops calling it."""
    p1, p3, p5, p7, p9, p11, p13 = _TANH_P
    q0, q2, q4, q6 = _TANH_Q
    a = abs(v)
    x = min(max((a - knee) * inv_span, _ZERO), _TANH_CLAMP)
    x2 = x * x
    num = ((((((p13 * x2 + p11) * x2 + p9) * x2 + p7) * x2 + p5) * x2 + p3) * x2 + p1) * x
    den = ((q6 * x2 + q4) * x2 + q2) * x2 + q0
    s = knee + span * (num / den)
    s = s if v > _ZERO else -s
    return s if a > knee else v


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _saturate_into(out, src, knee, span, fpn, add_fpn, check):  # pragma: no cover - compiled
    """out = f(src) [+ fpn] (``add_fpn``), f (:func:`_tanh_sat`) only on the 64-PE blocks
    holding a value beyond ``knee`` (none unless ``check``). ``out`` and ``src`` must be
    distinct arrays: stored in place, the select of f's two branches becomes a masked store
    (vmaskmovps), which made the saturation ~2-3x slower on Zen 2."""
    inv_span = np.float32(1.0) / span
    size = _U(out.size)
    step = _U(_BLOCK)
    start = _U(0)
    while start < size:
        stop = min(start + step, size)
        over = False
        if check:
            for j in range(start, stop):
                over |= abs(src[j]) > knee
        if over and add_fpn:
            for j in range(start, stop):
                out[j] = _tanh_sat(src[j], knee, span, inv_span) + fpn[j]
        elif over:
            for j in range(start, stop):
                out[j] = _tanh_sat(src[j], knee, span, inv_span)
        elif add_fpn:
            for j in range(start, stop):
                out[j] = src[j] + fpn[j]
        else:
            for j in range(start, stop):
                out[j] = src[j]
        start = stop


# ---------------------------------------------------------------- whole macros in one call
# Operation codes of :func:`macro_write` (the chip's macro table says which writes each is).
OP_BUS, OP_BUS2, OP_MOV, OP_ADD, OP_SUB, OP_DIV2, OP_ABS = range(7)
OP_MOVX = 8  # + direction index (north, east, south, west)
_F_NOISE, _F_SCALE, _F_KNEE, _F_FPN, _F_MASK, _F_INPLACE = 1, 2, 4, 8, 16, 32


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _error_values(target, x, sign, half, bank, off, fpn, flags, scale, knee):
    # pragma: no cover - compiled
    """target = x * sign [* 0.5] * scale + bank[off:] [+ fpn when no knee is checked];
    whether a value before the fixed pattern passes ``knee``. Loop-invariant choices are
    branches around the loops, not in them (LLVM then vectorises each loop); multiplications
    by exactly 1 stand for skipped steps (bit-exact)."""
    size = _U(target.size)
    h = np.float32(0.5) if half else np.float32(1.0)
    if not flags & _F_SCALE:
        scale = np.float32(1.0)
    limit = knee if flags & _F_KNEE else np.float32(np.inf)
    early_fpn = (flags & _F_FPN) != 0 and not flags & _F_KNEE
    over = False
    if flags & _F_NOISE:
        if early_fpn:
            for j in range(size):
                v = x[j] * sign * h * scale + bank[off + j]
                over |= abs(v) > limit
                target[j] = v + fpn[j]
        else:
            for j in range(size):
                v = x[j] * sign * h * scale + bank[off + j]
                over |= abs(v) > limit
                target[j] = v
    elif early_fpn:
        for j in range(size):
            v = x[j] * sign * h * scale
            over |= abs(v) > limit
            target[j] = v + fpn[j]
    else:
        for j in range(size):
            v = x[j] * sign * h * scale
            over |= abs(v) > limit
            target[j] = v
    return over


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _neg_sum_into(target, a, b, c, d, nsrc):  # pragma: no cover - compiled
    """target = -a - b [- c [- d]] in the program's order (nsrc 0: 0)."""
    size = _U(target.size)
    if nsrc == 0:
        for j in range(size):
            target[j] = _ZERO
    elif nsrc == 2:
        for j in range(size):
            target[j] = -a[j] - b[j]
    elif nsrc == 3:
        for j in range(size):
            target[j] = -a[j] - b[j] - c[j]
    else:
        for j in range(size):
            target[j] = -a[j] - b[j] - c[j] - d[j]


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _bus_values(target, a, b, c, d, nsrc, half, bank, off, fpn, flags, scale, knee, sums):
    # pragma: no cover - compiled
    """target = (-(a + b + c + d)) [the first ``nsrc`` sources] [* 0.5 if ``half``] with the
    error of a write before saturation (see :func:`_error_values`). Flat arrays; sources may
    alias ``target``; ``sums`` (not ``target``) holds a sum of several sources -- an
    in-place pass would fail LLVM's overlap check and run unvectorised."""
    if nsrc == 1:
        return _error_values(target, a, np.float32(-1.0), half, bank, off, fpn, flags, scale, knee)
    _neg_sum_into(sums, a, b, c, d, nsrc)
    return _error_values(target, sums, np.float32(1.0), half, bank, off, fpn, flags, scale, knee)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _store_where(out, values, cond):  # pragma: no cover - compiled
    """out = values where ``cond`` > 0 (uint8 FLAG or a float plane), else unchanged: a blend
    of the bit patterns, branch-free (a select compiles to a branch, ~15x slower on masks)."""
    o = out.view(np.uint32)
    x = values.view(np.uint32)
    for j in range(_U(out.size)):
        keep = np.uint32(0) - np.uint32(cond[j] > 0)
        o[j] = (o[j] & ~keep) | (x[j] & keep)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _write(out, a, b, c, d, nsrc, half, bank, off, fpn, flags, scale, knee, span, scratch,
           cond, masked, sums):  # pragma: no cover - compiled
    """One bus write with its error (see :func:`noisy_write`: the same float32
    operations in the same order) into ``out``, everywhere or (``masked``) where ``cond`` is
    set (uint8 FLAG) or > 0 (float: ``abs``'s where(NEWS))."""
    late_fpn = (flags & _F_KNEE) != 0 and (flags & _F_FPN) != 0  # added after saturation
    if not flags & _F_KNEE:  # no saturation: the fixed pattern is in _error_values' pass
        if masked:
            _bus_values(scratch, a, b, c, d, nsrc, half, bank, off, fpn, flags, scale, knee,
                        sums)
            _store_where(out, scratch, cond)
        else:
            _bus_values(out, a, b, c, d, nsrc, half, bank, off, fpn, flags, scale, knee, sums)
        return
    # the values before saturation into scratch, then saturation and the fixed pattern in one
    # out-of-place pass (into out, or masked into sums -- free once _bus_values returns)
    over = _bus_values(scratch, a, b, c, d, nsrc, half, bank, off, fpn, flags, scale, knee,
                       sums)
    if masked:
        _saturate_into(sums, scratch, knee, span, fpn, late_fpn, over)
        _store_where(out, sums, cond)
    else:
        _saturate_into(out, scratch, knee, span, fpn, late_fpn, over)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _shift_neg(out, news, direction, edge, height, width):  # pragma: no cover - compiled
    """out = NEWS of the neighbour in ``direction`` (0 north .. 3 west), ``edge`` beyond."""
    rows = news.size // width
    for row in range(rows):
        r = row % height
        base = _U(row * width)
        w = _U(width)
        if direction == 0 or direction == 2:
            inside = r > 0 if direction == 0 else r < height - 1
            src = base - w if direction == 0 else base + w
            for k in range(w):
                out[base + k] = news[src + k] if inside else edge
        elif direction == 1:  # east: col + 1
            for k in range(w - _U(1)):
                out[base + k] = news[base + k + _U(1)]
            out[base + w - _U(1)] = edge
        else:  # west: col - 1
            out[base] = edge
            for k in range(_U(1), w):
                out[base + k] = news[base + k - _U(1)]


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _ev(x, sign, h, scale, bank, off, j, fpn):  # pragma: no cover - compiled
    """One write's value at PE j: x * sign [* 0.5] * scale + draw [+ fpn], the float32
    operations of :func:`_error_values` in its order (fpn None: no fixed pattern)."""
    v = x * sign * h * scale + bank[off + j]
    if fpn is not None:
        v = v + fpn[j]
    return v


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _fused_macro(op, s0, s1, s2, s3, nsrc, news, dst, bank, o1, o2, o3, fpn, scale, scratch,
                 boundary, height, width, inplace):  # pragma: no cover - compiled
    """A macro with no saturation check and no mask in one pass per PE (movx: two, the second
    reading the neighbour's NEWS in place): each PE goes through all of the program's writes
    in their order while in registers. The writes are element-wise, so per PE the reads see
    what the whole-plane passes of :func:`_macro_kernel` see, aliasing included; values bit
    for bit those passes' (the same float32 operations in the same order)."""
    size = _U(dst.size)
    m1, one, half = np.float32(-1.0), np.float32(1.0), np.float32(0.5)
    if op == OP_BUS:
        if nsrc == 1:
            for j in range(size):
                dst[j] = _ev(s0[j], m1, one, scale, bank, o1, j, fpn)
        elif nsrc == 2:
            for j in range(size):
                dst[j] = _ev(-s0[j] - s1[j], one, one, scale, bank, o1, j, fpn)
        elif nsrc == 3:
            for j in range(size):
                dst[j] = _ev(-s0[j] - s1[j] - s2[j], one, one, scale, bank, o1, j, fpn)
        else:
            for j in range(size):
                dst[j] = _ev(-s0[j] - s1[j] - s2[j] - s3[j], one, one, scale, bank, o1, j, fpn)
    elif op == OP_MOV:
        for j in range(size):
            n = _ev(s0[j], m1, one, scale, bank, o1, j, fpn)
            news[j] = n
            dst[j] = _ev(n, m1, one, scale, bank, o2, j, fpn)
    elif op == OP_ADD:
        for j in range(size):
            n = _ev(-s0[j] - s1[j], one, one, scale, bank, o1, j, fpn)
            news[j] = n
            dst[j] = _ev(n, m1, one, scale, bank, o2, j, fpn)
    elif op == OP_SUB:
        for j in range(size):
            n = _ev(s0[j], m1, one, scale, bank, o1, j, fpn)
            news[j] = n
            dst[j] = _ev(-n - s1[j], one, one, scale, bank, o2, j, fpn)  # s1 read after NEWS
    elif op == OP_DIV2:  # bus2's draw o2 is spent on a value bus(dst, NEWS) overwrites
        for j in range(size):
            n = _ev(s0[j], m1, half, scale, bank, o1, j, fpn)
            news[j] = n
            dst[j] = _ev(n, m1, one, scale, bank, o3, j, fpn)
    elif op == OP_ABS and inplace:  # abs(d, d): the third write reads what the second wrote
        for j in range(size):  # dst alone is read and written: LLVM vectorises (with s0 as
            # another pointer to it, its overlap check fails and the loop runs scalar, ~5x slower)
            n = _ev(dst[j], m1, one, scale, bank, o1, j, fpn)
            news[j] = n
            d = _ev(n, m1, one, scale, bank, o2, j, fpn)
            again = _ev(d, m1, one, scale, bank, o3, j, fpn)
            dst[j] = again if n > _ZERO else d
    elif op == OP_ABS:  # where(NEWS > 0): dst = -s0, s0 read after dst's first write
        for j in range(size):
            n = _ev(s0[j], m1, one, scale, bank, o1, j, fpn)
            news[j] = n
            d = _ev(n, m1, one, scale, bank, o2, j, fpn)
            dst[j] = d
            again = _ev(s0[j], m1, one, scale, bank, o3, j, fpn)  # s0 may be dst: reads d
            dst[j] = again if n > _ZERO else d  # a select of two values (not of dst[j]: a
            # select with a reloaded operand becomes a masked store, ~10x slower on AMD)
    else:  # movx: NEWS = -s0 everywhere, then dst = -(the neighbour's NEWS, edge beyond)
        for j in range(size):
            news[j] = _ev(s0[j], m1, one, scale, bank, o1, j, fpn)
        direction = op - OP_MOVX
        edge = np.float32(-boundary)
        w, h = _U(width), _U(height)
        for row in range(size // w):
            r = row % h
            base = row * w
            if direction == 0 or direction == 2:
                inside = r > _U(0) if direction == 0 else r < h - _U(1)
                src = base - w if direction == 0 else base + w
                if inside:
                    for k in range(w):
                        dst[base + k] = _ev(news[src + k], m1, one, scale, bank, o2, base + k, fpn)
                else:
                    for k in range(w):
                        dst[base + k] = _ev(edge, m1, one, scale, bank, o2, base + k, fpn)
            elif direction == 1:  # east: col + 1
                for k in range(w - _U(1)):
                    dst[base + k] = _ev(news[base + k + _U(1)], m1, one, scale, bank, o2,
                                        base + k, fpn)
                last = base + w - _U(1)
                dst[last] = _ev(edge, m1, one, scale, bank, o2, last, fpn)
            else:  # west: col - 1
                dst[base] = _ev(edge, m1, one, scale, bank, o2, base, fpn)
                for k in range(_U(1), w):
                    dst[base + k] = _ev(news[base + k - _U(1)], m1, one, scale, bank, o2,
                                        base + k, fpn)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _put_source(slot, plane, s0, s1, s2, s3):  # pragma: no cover - compiled
    """(s0, s1, s2, s3) with source ``slot`` (0-3; any other value: none) replaced by ``plane``."""
    if slot == 0:
        return plane, s1, s2, s3
    if slot == 1:
        return s0, plane, s2, s3
    if slot == 2:
        return s0, s1, plane, s3
    if slot == 3:
        return s0, s1, s2, plane
    return s0, s1, s2, s3


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _neighbour_block(out, news, start, n, c0, r, direction, edge, height, width):
    # pragma: no cover - compiled
    """out[start:start + n] = NEWS of the neighbour in ``direction`` (0 north .. 3 west;
    ``edge`` beyond the array) of those PEs (row r of their chip, columns c0 ..): what
    :func:`_shift_neg` writes there."""
    w = _U(width)
    if direction == 0 or direction == 2:
        inside = r > _U(0) if direction == 0 else r < _U(height) - _U(1)
        if inside:
            src = start - w if direction == 0 else start + w
            for i in range(n):
                out[start + i] = news[src + i]
        else:
            for i in range(n):
                out[start + i] = edge
    elif direction == 1:  # east: col + 1
        m = n if c0 + n < w else n - _U(1)  # the array's last column reads the edge
        for i in range(m):
            out[start + i] = news[start + i + _U(1)]
        if m < n:
            out[start + m] = edge
    else:  # west: col - 1
        first = _U(1) if c0 == _U(0) else _U(0)
        if first:
            out[start] = edge
        for i in range(first, n):
            out[start + i] = news[start + i - _U(1)]


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _fused_bus_knee(dst, s0, s1, s2, s3, nsrc, bank, off, fpn, add_fpn, scale, knee, span,
                    buf, nb, news, edge, height, width, shifted, h):  # pragma: no cover - compiled
    """One unmasked bus write that may pass the knee, in one pass of blocks of up to 64 PEs
    of a row: per block the values before saturation (-(s0 + ...) * scale + draw,
    :func:`_error_values`' float32 operations) into ``buf`` (>= 64 floats, not a source or
    ``dst``), then saturation (only on a block holding a value beyond ``knee``: f is the
    identity elsewhere) and the fixed pattern into ``dst`` -- :func:`_write`'s whole-plane
    passes (sum, error, saturation) with the block in L1. Sources may alias ``dst``: a block
    is read whole before it is written. ``nb`` >= 0: source nb // 4 is the NEWS neighbour
    nb % 4, gathered block by block into ``shifted`` (a plane; ``dst`` must not be ``news``).
    ``h``: 0.5 for div2's halving write (the sum times h before the loss), else 1."""
    inv_span = np.float32(1.0) / span
    m1, one = np.float32(-1.0), np.float32(1.0)
    w = _U(width)
    step = _U(_BLOCK)
    slot = nb // 4 if nb >= 0 else -1
    s0, s1, s2, s3 = _put_source(slot, shifted, s0, s1, s2, s3)
    for row in range(_U(dst.size) // w):
        r = row % _U(height)
        c0 = _U(0)
        while c0 < w:
            n = min(step, w - c0)
            start = row * w + c0
            if slot >= 0:
                _neighbour_block(shifted, news, start, n, c0, r, nb % 4, edge, height, width)
            over = False
            if nsrc == 1:
                for i in range(n):
                    v = s0[start + i] * m1 * h * scale + bank[off + start + i]
                    over |= abs(v) > knee
                    buf[i] = v
            elif nsrc == 2:
                for i in range(n):
                    j = start + i
                    v = (-s0[j] - s1[j]) * one * h * scale + bank[off + j]
                    over |= abs(v) > knee
                    buf[i] = v
            elif nsrc == 3:
                for i in range(n):
                    j = start + i
                    v = (-s0[j] - s1[j] - s2[j]) * one * h * scale + bank[off + j]
                    over |= abs(v) > knee
                    buf[i] = v
            else:
                for i in range(n):
                    j = start + i
                    v = (-s0[j] - s1[j] - s2[j] - s3[j]) * one * h * scale + bank[off + j]
                    over |= abs(v) > knee
                    buf[i] = v
            if over and add_fpn:
                for i in range(n):
                    dst[start + i] = _tanh_sat(buf[i], knee, span, inv_span) + fpn[start + i]
            elif over:
                for i in range(n):
                    dst[start + i] = _tanh_sat(buf[i], knee, span, inv_span)
            elif add_fpn:
                for i in range(n):
                    dst[start + i] = buf[i] + fpn[start + i]
            else:
                for i in range(n):
                    dst[start + i] = buf[i]
            c0 += n


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _macro_kernel(op, s0, s1, s2, s3, nsrc, news, dst, bank, o1, o2, o3, fpn, mask, flags,
                  scale, knee, span, scratch, scratch2, sums, boundary, height, width, nb):
    # pragma: no cover - compiled
    # The writes of the macro's micro-operation program, one whole-plane pass each, in the
    # program's order (so sources that alias destinations read what the program reads).
    s0, s1, s2, s3 = s0.reshape(s0.size), s1.reshape(s1.size), s2.reshape(s2.size), s3.reshape(s3.size)
    news, dst, fpn = news.reshape(news.size), dst.reshape(dst.size), fpn.reshape(fpn.size)
    mask, scratch, scratch2 = mask.reshape(mask.size), scratch.reshape(scratch.size), scratch2.reshape(scratch2.size)
    sums = sums.reshape(sums.size)
    scale, knee, span = np.float32(scale), np.float32(knee), np.float32(span)
    o1, o2, o3 = _U(o1), _U(o2), _U(o3)
    if (flags & _F_NOISE and flags & _F_KNEE and not flags & _F_MASK
            and ((op == OP_BUS and nsrc > 0 and (nb < 0 or dst.ctypes.data != news.ctypes.data))
                 or op == OP_MOV or op == OP_ADD or op == OP_SUB or op == OP_DIV2
                 or (op >= OP_MOVX and dst.ctypes.data != news.ctypes.data))):
        # (a NEWS-neighbour source written into NEWS itself takes the shift below: block by
        # block, north and west would read rows / columns already written)
        # saturation checked, unmasked: each write one pass of blocks (_fused_bus_knee), a
        # macro's writes in their order (each element-wise: the program's values, aliasing
        # included): bus: dst = -(s0 + ...), its NEWS neighbour (if any) gathered per block;
        # mov/add/sub/div2/movx: NEWS = -(s0 [+ s1]) [/ 2], then dst = -(NEWS [+ s1]), movx
        # reading the neighbour of the NEWS the first pass finished (its chip path never
        # writes into NEWS). One call site: each inlined copy costs seconds of cold compile.
        add_fpn = (flags & _F_FPN) != 0
        sc = scale if flags & _F_SCALE else np.float32(1.0)
        edge = np.float32(-boundary)
        for k in range(1 if op == OP_BUS else 2):
            out, a, b, c, d, ns, off, nbk, hk = dst, s0, s1, s2, s3, nsrc, o1, nb, np.float32(1.0)
            if op != OP_BUS and k == 0:
                out, c, d, nbk = news, s1, s1, -1
                ns = 2 if op == OP_ADD else 1
                if op == OP_DIV2:
                    hk = np.float32(0.5)
            elif op != OP_BUS:
                a, c, d = news, s1, s1
                ns = 2 if op == OP_SUB else 1
                off = o3 if op == OP_DIV2 else o2  # div2's o2 is spent on a write it overwrites
                nbk = op - OP_MOVX if op >= OP_MOVX else -1
            _fused_bus_knee(out, a, b, c, d, ns, bank, off, fpn, add_fpn, sc, knee, span,
                            scratch, nbk, news, edge, height, width, scratch2, hk)
        return
    if nb >= 0:  # bus: source nb // 4 is NEWS's neighbour nb % 4, read before any write
        _shift_neg(scratch2, news, nb % 4, np.float32(-boundary), height, width)
        s0, s1, s2, s3 = _put_source(nb // 4, scratch2, s0, s1, s2, s3)
    mode = (flags & _F_MASK) != 0  # masked by FLAG
    # run-time (not literal) constants: a literal argument makes numba compile another
    # specialisation of the callee (each _write ~3 s of cold compile)
    one, zero, no, yes = np.int64(1), np.int64(0), np.bool_(False), np.bool_(True)
    if not flags & (_F_MASK | _F_KNEE) and flags & _F_NOISE and op != OP_BUS2:
        if not flags & _F_SCALE:
            scale = np.float32(1.0)
        if flags & _F_FPN:
            _fused_macro(op, s0, s1, s2, s3, nsrc, news, dst, bank, o1, o2, o3, fpn, scale,
                         scratch, boundary, height, width, (flags & _F_INPLACE) != 0)
        else:
            _fused_macro(op, s0, s1, s2, s3, nsrc, news, dst, bank, o1, o2, o3, None, scale,
                         scratch, boundary, height, width, (flags & _F_INPLACE) != 0)
        return
    if op == OP_BUS:
        _write(dst, s0, s1, s2, s3, nsrc, no, bank, o1, fpn, flags, scale, knee, span,
               scratch, mask, mode, sums)
    elif op == OP_BUS2:  # both destinations get -(sum) / 2, each with its own error
        _bus_values(scratch2, s0, s1, s2, s3, nsrc, yes, bank, o1, fpn, zero, scale, knee, sums)
        # -(-x) is exact: the halved sum, negated twice, is each write's value
        for j in range(_U(scratch2.size)):
            scratch2[j] = -scratch2[j]
        _write(news, scratch2, s1, s2, s3, one, no, bank, o1, fpn, flags, scale, knee, span,
               scratch, mask, mode, sums)
        _write(dst, scratch2, s1, s2, s3, one, no, bank, o2, fpn, flags, scale, knee, span,
               scratch, mask, mode, sums)
    elif op >= OP_MOVX:
        _write(news, s0, s1, s2, s3, one, no, bank, o1, fpn, flags, scale, knee, span,
               scratch, mask, mode, sums)
        _shift_neg(scratch2, news, op - OP_MOVX, np.float32(-boundary), height, width)
        _write(dst, scratch2, s1, s2, s3, one, no, bank, o2, fpn, flags, scale, knee, span,
               scratch, mask, mode, sums)
    else:
        # NEWS = -(s0 [+ s1]) (div2: halved); then dst = -(NEWS [+ s1]) -- div2's bus2 wrote
        # dst once more in between (its draw o2 is spent, the value overwritten)
        _write(news, s0, s1, s2, s3, one + (op == OP_ADD), op == OP_DIV2, bank, o1, fpn,
               flags, scale, knee, span, scratch, mask, mode, sums)
        _write(dst, news, s1, s2, s3, one + (op == OP_SUB), no, bank,
               o3 if op == OP_DIV2 else o2, fpn, flags, scale, knee, span, scratch, mask, mode, sums)
        if op == OP_ABS:  # where(NEWS); dst = -s0 there (s0 read after the write above):
            # _write's masked steps, spelled out so that _write needs no specialisation for a
            # float condition (~4 s of cold compile)
            over = _bus_values(scratch, s0, s1, s2, s3, one, no, bank, o3, fpn, flags, scale,
                               knee, sums)
            if flags & _F_KNEE:
                _saturate_into(sums, scratch, knee, span, fpn, (flags & _F_FPN) != 0, over)
                _store_where(dst, sums, news)
            else:
                _store_where(dst, scratch, news)


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def scaled_draw(out, bank, off, sigma, value):  # pragma: no cover - compiled
    """out = bank[off:off + out.size] * sigma + value (float32, numpy's two passes' operations
    in one): a constant with its error, e.g. the IN plane. ``out`` C-contiguous float32."""
    flat = out.reshape(out.size)
    sigma, value, off = np.float32(sigma), np.float32(value), _U(off)
    for j in range(_U(flat.size)):
        flat[j] = bank[off + j] * sigma + value


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _noisy_write_flat(value, noise, fpn, flags, scale, knee, span, scratch):
    # pragma: no cover - compiled
    """:func:`noisy_write` on flat float32 arrays: one specialisation for every combination
    (the flags pick loops at run time, outside them; one specialisation per None argument
    made 11 in the ppa tests, 6.7 s of cold compile together). The value before saturation goes to ``scratch`` (an
    in-place pass fails LLVM's overlap check and runs scalar), then back with saturation
    and the fixed pattern (:func:`_saturate_into`); without saturation the fixed pattern is
    added in the first pass."""
    scale, knee, span = np.float32(scale), np.float32(knee), np.float32(span)
    over = _error_values(scratch, value, np.float32(1.0), np.bool_(False), noise, _U(0), fpn, flags,
                         scale, knee)
    _saturate_into(value, scratch, knee, span, fpn,
                   (flags & _F_FPN) != 0 and (flags & _F_KNEE) != 0, over)


def error_flags(noisy: bool, scale: float, fixed_pattern: bool) -> int:
    """The compiled macro kernel's flags of an error model: transfer draws (``noisy``), a loss
    (``scale`` != 1) and a fixed pattern -- shared by :func:`macro_write` and the chip's
    per-chip kernel constants (:meth:`~focalnav.ppa.chip.PPA._kernel_constants`)."""
    return (_F_NOISE if noisy else 0) | (_F_SCALE if scale != 1.0 else 0) | (_F_FPN if fixed_pattern else 0)


def macro_write(op: int, sources: Sequence[np.ndarray], news: np.ndarray, dst: np.ndarray, *,
                bank: np.ndarray | None, offsets: Sequence[int], fpn: np.ndarray | None,
                mask: np.ndarray | None, scratch: tuple[np.ndarray, np.ndarray, np.ndarray],
                scale: float = 1.0, saturation: tuple[float, float] | None = None,
                boundary: float = 0.0, neighbour: tuple[int, int] | None = None) -> None:
    """One macro (or bus / bus2) with the error of each of its writes, in one compiled call:
    the values of the micro-operation program of the chip's macro table, bit for bit.

    Parameters
    ----------
    op : one of the ``OP_*`` codes (``OP_MOVX + d``, d = 0 north .. 3 west)
    sources : 1-4 (B, H, W) float32 C-contiguous planes read (bus: 0-4)
    news, dst : (B, H, W) float32 C-contiguous planes written in place (NEWS and the
        destination; bus2: its two destinations; bus: ``news`` unused)
    bank, offsets : pre-scaled transfer draws (1-D float32) and the start of each write's
        slice, in the order of the writes (bank None: no transfer error)
    fpn : (B, H, W) fixed pattern added after each write, or None
    mask : (B * H, W) uint8 FLAG mask of the writes, or None (everywhere)
    scratch : three (B, H, W) float32 planes the call may overwrite
    scale : 1 - transfer loss; saturation : (knee, limit) or None
    boundary : ``ChipConfig.analog_boundary`` (movx)
    neighbour : (slot, d) -- bus only: source ``slot`` is read from ``news`` (the NEWS plane;
        a bus writes no NEWS of its own) at the neighbour in direction d (0 north .. 3 west,
        ``-boundary`` beyond the edge), shifted inside the compiled call (the plane passed
        in ``sources[slot]`` is not read)
    """
    if neighbour is not None:
        # only a bus reads a neighbour in the compiled call; another macro would ignore it on
        # one path and shift on the other
        if op != OP_BUS:
            raise InputError(f"macro_write: neighbour= is for the bus (op {OP_BUS}) only, got op {op}")
        slot, d = neighbour
        if not (0 <= slot < len(sources) and 0 <= d < 4):
            raise InputError(f"macro_write: neighbour (slot, direction) must have slot in 0..{len(sources) - 1}"
                             f" and direction in 0..3, got {neighbour}")
    flags = error_flags(bank is not None, scale, fpn is not None)
    if bank is None:
        bank = _NO_BANK
    knee = limit = 1.0
    if saturation is not None:
        flags |= _F_KNEE
        knee, limit = saturation
    if fpn is None:
        fpn = dst
    if mask is None:
        mask = _NO_MASK
    else:
        flags |= _F_MASK
    if sources and sources[0] is dst:
        flags |= _F_INPLACE
    o = (*offsets, 0, 0, 0)
    s = (*sources, dst, dst, dst, dst)
    # span rounded to float32 in the kernel from the float64 difference, as noisy_write does
    _macro_kernel(op, s[0], s[1], s[2], s[3], len(sources), news, dst, bank, o[0], o[1], o[2],
                  fpn, mask, flags, scale, knee, limit - knee, scratch[0], scratch[1],
                  scratch[2], boundary, dst.shape[-2], dst.shape[-1],
                  -1 if neighbour is None else 4 * neighbour[0] + neighbour[1])


_NO_BANK = np.zeros(1, np.float32)
_NO_MASK = np.zeros((1, 1), np.uint8)


def saturated_bound(bound: float, knee: float, limit: float) -> float:
    """Bound of |f(v)| for |v| <= ``bound`` under :func:`soft_saturate` (with a margin of
    1e-6 of the span for the float32 approximation of tanh)."""
    if bound <= knee:
        return bound
    span = limit - knee
    return knee + span * (float(np.tanh((bound - knee) / span)) + 1e-6)


def noisy_write(value: np.ndarray, *, noise: np.ndarray | None = None,
                fpn: np.ndarray | None = None, scale: float = 1.0,
                saturation: tuple[float, float] | None = None) -> None:
    """The error of one analog write, applied in place in one compiled call:
    ``v = v * scale + noise``, then soft saturation (``(knee, limit)``, see
    :func:`soft_saturate`; None skips it), then ``v += fpn``.

    Parameters
    ----------
    value : ndarray, float32, C-contiguous, any shape (written)
    noise, fpn : ndarray of ``value.size`` float32 (any shape, C-contiguous) or None
    scale : float, rounded to float32 (1 - ``transfer_loss``)
    saturation : (knee, limit) in LSB, or None
    """
    if value.dtype != np.float32 or not value.flags.c_contiguous:
        raise ValueError("noisy_write needs a C-contiguous float32 array")
    flat = value.reshape(-1)
    extra = []
    for arr in (noise, fpn):
        if arr is not None and (arr.dtype != np.float32 or arr.size != flat.size):
            raise ValueError("noise and fpn must be float32 arrays of the value's size")
        extra.append(None if arr is None else np.ascontiguousarray(arr).reshape(-1))
    flags = 0
    if extra[0] is not None:
        flags |= _F_NOISE
    if scale != 1.0:
        flags |= _F_SCALE
    if extra[1] is not None:
        flags |= _F_FPN
    knee = span = 1.0
    if saturation is not None:
        flags |= _F_KNEE
        knee, span = saturation[0], saturation[1] - saturation[0]  # rounded to float32 there
    _noisy_write_flat(flat, _NO_BANK if extra[0] is None else extra[0],
                      flat if extra[1] is None else extra[1], flags, scale, knee, span,
                      np.empty_like(flat))


class NoiseBank:
    """Standard normal draws served as contiguous slices at random offsets (see module doc)."""

    def __init__(self, rng: np.random.Generator, size: int, *, scale: float = 1.0,
                 min_bank: int = 1 << 21) -> None:
        self._size = size
        self._bank = rng.standard_normal(max(min_bank, 2 * size), dtype=np.float32)
        if scale != 1.0:
            self._bank *= np.float32(scale)  # pre-scaled: a draw is then one addition
        self.max_abs = float(np.abs(self._bank).max())
        """Largest |draw| the bank can serve (a rigorous bound of the noise)."""
        self._offsets = np.empty(0, dtype=np.int64)
        self._next = 0
        self._rng = rng

    @property
    def values(self) -> np.ndarray:
        """The whole bank, 1-D float32 (read-only use): a draw is ``values[o:o + size]``."""
        return self._bank

    def next_offset(self) -> int:
        """Start of the next draw in :attr:`values` (the same sequence :meth:`draw` serves)."""
        if self._next >= self._offsets.size:
            self._offsets = self._rng.integers(0, self._bank.size - self._size, size=4096)
            self._next = 0
        start = int(self._offsets[self._next])
        self._next += 1
        return start

    def draw(self, shape: tuple[int, ...]) -> np.ndarray:
        """An array of normals (std ``scale``) of ``shape`` (product ``size``); do not write it."""
        start = self.next_offset()
        return self._bank[start:start + self._size].reshape(shape)
