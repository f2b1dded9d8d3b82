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
is applied by :func:`noisy_write`, one compiled pass (numba, a core dependency: it is 4-10x
faster than the numpy passes it replaces on writes that reach the knee). The result is
bit-identical to the step-by-step numpy form, except that ``tanh`` of the saturation is a
float32 rational approximation whose results differ from numpy's float32 ``tanh`` by at most
2 ulp of the stored value (3.1e-5 LSB at 256 LSB), and only for values beyond the knee
(tested in ``tests/ppa/test_noise.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError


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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _noisy_write_kernel(value, noise, fpn, scale, knee, span):  # pragma: no cover - compiled
    # An argument that is None drops its step at compile time (numba prunes ``is None``
    # branches): each combination compiles to branch-free, vectorised loops. Saturation runs
    # only on blocks holding a value beyond the knee (images saturate in patches).
    p1, p3, p5, p7, p9, p11, p13 = _TANH_P
    q0, q2, q4, q6 = _TANH_Q
    inv_span = np.float32(1.0) if span is None else np.float32(1.0) / span
    for start in range(0, value.size, _BLOCK):
        # views of the block: indices from 0 let LLVM drop numba's negative-index check
        val = value[start:start + _BLOCK]
        draw = val if noise is None else noise[start:start + _BLOCK]
        over = False
        for i in range(val.size):
            v = val[i]
            if scale is not None:
                v = v * scale
            if noise is not None:
                v = v + draw[i]
            if knee is not None:
                over |= abs(v) > knee
            val[i] = v
        if knee is not None and over:
            for i in range(val.size):
                v = val[i]
                a = abs(v)
                x = min(max((a - knee) * inv_span, _ZERO), _TANH_CLAMP)
                x2 = x * x
                num = ((((((p13 * x2 + p11) * x2 + p9) * x2 + p7) * x2 + p5) * x2 + p3) * x2 + p1) * x
                den = ((q6 * x2 + q4) * x2 + q2) * x2 + q0
                s = knee + span * (num / den)
                s = s if v > _ZERO else -s
                val[i] = s if a > knee else v
        if fpn is not None:
            pattern = fpn[start:start + _BLOCK]
            for i in range(val.size):
                val[i] = val[i] + pattern[i]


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
    """The error of one analog write, applied in place in one pass:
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
    knee = span = None
    if saturation is not None:
        knee, span = np.float32(saturation[0]), np.float32(saturation[1] - saturation[0])
    _noisy_write_kernel(flat, extra[0], extra[1], None if scale == 1.0 else np.float32(scale),
                        knee, span)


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

    def draw(self, shape: tuple[int, ...]) -> np.ndarray:
        """An array of normals (std ``scale``) of ``shape`` (product ``size``); do not write it."""
        if self._next >= self._offsets.size:
            self._offsets = self._rng.integers(0, self._bank.size - self._size, size=4096)
            self._next = 0
        start = int(self._offsets[self._next])
        self._next += 1
        return self._bank[start:start + self._size].reshape(shape)
