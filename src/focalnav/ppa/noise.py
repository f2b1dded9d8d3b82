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
"""

from __future__ import annotations

from dataclasses import dataclass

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
