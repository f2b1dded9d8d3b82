"""A SCAMP-5-class pixel processor array (PPA): registers, instructions, error and cost model.

Model
-----
An H x W array of processing elements (PEs), default 256 x 256, all executing the same
instruction (SIMD). With ``batch=B`` the simulator holds B independent chips that execute one
shared instruction stream in lock-step, so many simulated robots cost one call per instruction.

Analog registers ``A``-``F`` and ``NEWS`` are float32 planes in LSB units of the chip's 8-bit
scale. Read-only sources: ``PIX`` (the photodiode, set by :meth:`PPA.capture`), ``IN`` (the
controller constant of :meth:`PPA.set_in`, wrapped to signed 8 bits) and ``XN``/``XE``/``XS``/
``XW``: the ``NEWS`` register of the north (row - 1), east (col + 1), south (row + 1) or west
(col - 1) neighbour; beyond the array edge they read ``-ChipConfig.analog_boundary``, so that
``movx`` (which negates the neighbour's ``NEWS`` once more) delivers ``analog_boundary`` there.

The native analog operation is the bus: ``bus(d, x0, x1, ...)`` stores ``-(x0 + x1 + ...)``;
``bus2(d0, d1, x...)`` stores ``-(sum) / 2`` in both. The macros are built on it as in the SDK
and count their micro-operations:

=========================  ==================================================  ======
macro                      micro-operations                                    buses
=========================  ==================================================  ======
``neg(d, s)``              ``bus(d, s)``                                       1
``mov(d, s)``              ``bus(NEWS, s); bus(d, NEWS)``                      2
``add(d, a, b)``           ``bus(NEWS, a, b); bus(d, NEWS)``                   2
``sub(d, a, b)``           ``bus(NEWS, a); bus(d, NEWS, b)``                   2
``abs(d, s)``              ``bus(NEWS, s); bus(d, NEWS); where(NEWS);``        3
                           ``bus(d, s); all()``
``div2(d, s)``             ``bus2(NEWS, d, s); bus(d, NEWS)``                  2
``movx(d, s, dir)``        ``bus(NEWS, s); bus(d, X<dir>)``                    2
``load(d, v)``             ``set_in(v); bus(NEWS, IN); bus(d, NEWS)``          2
=========================  ==================================================  ======

``blur(d, s, times)`` is one instruction per repetition: a separable [1, 2, 1] / 4 low-pass in
both directions with the edge PE replicated (an assumption: the chip's blur is only documented
as "approximately Gaussian"). ``where(s)`` sets ``FLAG = s > 0``; analog writes are skipped
where FLAG is 0; ``all()`` sets FLAG everywhere. The content of ``NEWS`` after a macro is
unspecified (it is the macros' temporary, as in the SDK). Hence ``movx`` and ``abs`` under a
``where`` mask, which read the ``NEWS`` of unflagged PEs (a flagged PE's unflagged neighbour;
``abs``'s own ``where(NEWS)``), give unspecified values there, as on the chip.

At error level 0 each macro runs as fused array code whose result equals the
micro-operation program exactly (tested); at levels 1-3 each write of the program receives its
error (see :mod:`focalnav.ppa.noise`), and a macro runs as one compiled call
(:func:`focalnav.ppa.noise.macro_write`) that gives the program's values bit for bit (tested).
Macros whose later micro-operations read ``IN`` or a neighbour source, ``abs`` under a mask and
a proportional transfer error (``transfer_relative_sigma``) run the micro-operations one by one.

Digital registers ``R0``-``R12`` and ``FLAG`` are bit-packed (see :mod:`focalnav.ppa.bits`);
every digital operation is one instruction. Global operations (OR, count, sum, events,
bounding box, read-out) return one value per chip.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.rng import RngLike, as_generator
from focalnav.ppa import bits, noise
from focalnav.ppa.costs import CostCounter, CostModel, InstructionCounts
from focalnav.ppa.noise import ErrorModel, NoiseBank, noisy_write, saturated_bound

ANALOG_REGISTERS = ("A", "B", "C", "D", "E", "F", "NEWS")
NEIGHBOUR_SOURCES = {"XN": "north", "XE": "east", "XS": "south", "XW": "west"}
ANALOG_SOURCES = (*ANALOG_REGISTERS, "PIX", "IN", *NEIGHBOUR_SOURCES)
DIGITAL_REGISTERS = (*(f"R{i}" for i in range(13)), "FLAG")
DIRECTIONS = ("north", "east", "south", "west")
ADC_MIN, ADC_MAX = -128, 127
# sources whose value is drawn (IN) or derived from NEWS (X*) at each read: a fused macro reads
# them only in its first write
_READ_ONCE = frozenset(("IN", *NEIGHBOUR_SOURCES))


@dataclass(frozen=True)
class ChipConfig:
    """Geometry and boundary behaviour of the simulated array."""

    height: int = param(256, "rows of PEs", ge=1, le=4096)
    width: int = param(256, "columns of PEs", ge=1, le=4096)
    analog_boundary: float = param(0.0, "value an analog neighbour read gets beyond the array edge (LSB)")

    def __post_init__(self) -> None:
        validate(self)


def _check_direction(direction: str) -> str:
    if direction not in DIRECTIONS:
        raise InputError(f"unknown direction {direction!r} (known: {', '.join(DIRECTIONS)})")
    return direction


def shift_analog(x: np.ndarray, direction: str, boundary: float, out: np.ndarray) -> np.ndarray:
    """out[r, c] = x at the neighbour in ``direction`` (north: r - 1, east: c + 1, ...)."""
    if direction == "north":
        out[..., 1:, :] = x[..., :-1, :]
        out[..., 0, :] = boundary
    elif direction == "south":
        out[..., :-1, :] = x[..., 1:, :]
        out[..., -1, :] = boundary
    elif direction == "east":
        out[..., :, :-1] = x[..., :, 1:]
        out[..., :, -1] = boundary
    else:
        out[..., :, 1:] = x[..., :, :-1]
        out[..., :, 0] = boundary
    return out


@lru_cache(maxsize=256)
def _rect_words(height: int, width: int, row0: int, col0: int, row1: int, col1: int) -> np.ndarray:
    """Packed words of a rectangle mask (cached: receptive fields are loaded every frame)."""
    plane = np.zeros((height, width), bool)
    plane[row0:row1 + 1, col0:col1 + 1] = True
    words = bits.pack(plane)
    words.flags.writeable = False
    return words


class PPA:
    """A simulated SCAMP-5-class chip, or ``batch`` of them executing in lock-step.

    Parameters
    ----------
    config : ChipConfig, optional
        Array size and boundary behaviour (default 256 x 256).
    batch : int or None
        ``None`` for one chip (arrays are (H, W)); an int B for B chips (arrays are (B, H, W)).
    error : ErrorModel or int
        Error model, or just its level 0-3 with default parameters.
    cost : CostModel, optional
        Timing assumptions of the chip-time estimate.
    rng : Generator, int or None
        Seed of every random draw (noise, mismatch). Same seed, same results.
    fused : bool
        Run macros as fused array code at error level 0 (default). ``False`` forces the
        micro-operation program; results are identical, only slower.
    """

    def __init__(self, config: ChipConfig | None = None, *, batch: int | None = None,
                 error: ErrorModel | int = 0, cost: CostModel | None = None,
                 rng: RngLike = None, fused: bool = True) -> None:
        self.config = config or ChipConfig()
        if batch is not None and (not isinstance(batch, (int, np.integer)) or isinstance(batch, bool)
                                  or batch < 1):
            raise InputError(f"batch must be a positive integer or None, got {batch!r}")
        self.batch = None if batch is None else int(batch)
        self.error = error if isinstance(error, ErrorModel) else ErrorModel(level=int(error))
        self.counter = CostCounter(cost)
        self._rng = as_generator(rng)
        h, w = self.config.height, self.config.width
        b = 1 if self.batch is None else self.batch
        self._shape = (b, h, w)
        self._flat_shape = (b * h, w)
        self._words_shape = bits.words_shape(self._shape)
        self._tail = bits.tail_mask(w)
        self._exact_tail = w % bits.WORD == 0
        self._fused = bool(fused)
        self._fast = fused and self.error.level == 0
        self._analog = {name: np.zeros(self._shape, np.float32) for name in ANALOG_REGISTERS}
        self._pix = np.zeros(self._shape, np.float32)
        # Upper bounds of |value| per register, so that soft saturation (level >= 2) scans a
        # plane only when a value could have passed the knee. Noise draws are bounded because
        # they come from a finite bank.
        self._bound: dict[str, float] = dict.fromkeys((*ANALOG_REGISTERS, "PIX"), 0.0)
        self._in_value = 0
        self._digital = {name: np.zeros(self._words_shape, np.uint64) for name in DIGITAL_REGISTERS}
        self._pool: list[np.ndarray] = []
        self._flag_all = True
        self._flag_u8: np.ndarray | None = None
        # FLAG after all(): one read-only array (FLAG's words are replaced, never written in
        # place; a write into it would raise, not spread)
        self._all_words = self._ones_words()
        self._all_words.setflags(write=False)
        self._digital["FLAG"] = self._all_words
        n = b * h * w
        level = self.error.level
        self._bank = NoiseBank(self._rng, n) if level >= 1 else None
        self._transfer_bank = (NoiseBank(self._rng, n, scale=self.error.transfer_sigma)
                               if level >= 1 and self.error.transfer_sigma else None)
        if level >= 3:
            self._fpn = (self._rng.standard_normal(self._shape, dtype=np.float32)
                         * np.float32(self.error.fpn_sigma))
            self._pixel_gain = (1 + self._rng.standard_normal(self._shape, dtype=np.float32)
                                * np.float32(self.error.pixel_gain_sigma))
        else:
            self._fpn = None
            self._pixel_gain = None
        self._fpn_max = float(np.abs(self._fpn).max()) if self._fpn is not None else 0.0
        # a bus write's error in one compiled call (not with an error proportional to the value)
        self._write_kernel = level >= 1 and not self.error.transfer_relative_sigma
        self._noisy_macros = fused and self._write_kernel
        # IN planes, reused (a bus reads up to 4 sources); the value each holds at level 0
        self._in_planes = [np.empty(self._shape, np.float32) for _ in range(4)]
        self._in_held: list[int | None] = [None] * 4
        self._in_next = 0
        self._measured: dict[str, float] = {}  # largest |value| of a kernel write's results
        self._kernel_scratch: tuple[np.ndarray, ...] | None = None
        self._kernel_args: tuple | None = None  # _kernel_constants(), made on first use

    # ------------------------------------------------------------------ helpers
    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of one register as the user sees it: (H, W) or (B, H, W)."""
        return self._shape[1:] if self.batch is None else self._shape

    def counts(self) -> InstructionCounts:
        """Instructions executed so far and the estimated chip time."""
        return self.counter.snapshot()

    @property
    def fused_exact(self) -> bool:
        """True when kernels may run fused array code (error level 0 and fusion enabled)."""
        return self._fast

    @property
    def fused_digital(self) -> bool:
        """True when kernels made of digital operations only may run fused array code: fusion
        enabled, at any error level (digital operations have no error)."""
        return self._fused

    @property
    def flag_all(self) -> bool:
        """True when FLAG is set everywhere (analog writes unmasked)."""
        return self._flag_all

    def plane(self, name: str) -> np.ndarray:
        """Internal (B, H, W) float32 plane of analog source ``name``, for fused kernels
        (read-only use; uncounted)."""
        return self._source(name)

    @property
    def words(self) -> dict[str, np.ndarray]:
        """The bit-packed digital registers, (B, nw, H) uint64 (see focalnav.ppa.bits), for fused kernels (read-only use)."""
        return self._digital

    def store_analog(self, dst: str, values: np.ndarray) -> None:
        """Write an analog register from a fused kernel's (B, H, W) float32 result, respecting
        FLAG (the kernel counts the instructions it stands for)."""
        self._check_analog_dst(dst)
        value = self._scratch()
        np.copyto(value, np.asarray(values, np.float32).reshape(self._shape))
        self._store(dst, value)

    def store_digital_words(self, dst: str, words: np.ndarray) -> None:
        """Write a digital register from packed words computed by a fused kernel (the kernel
        counts the instructions it stands for)."""
        self._check_digital(dst)
        if words.shape != self._words_shape or words.dtype != np.uint64:
            raise InputError(f"packed words must be uint64 of shape {self._words_shape}")
        self._dwrite(dst, words)

    def _out(self, x: np.ndarray) -> np.ndarray:
        return x[0] if self.batch is None else x

    def _scratch(self) -> np.ndarray:
        return self._pool.pop() if self._pool else np.empty(self._shape, np.float32)

    def _release(self, arr: np.ndarray) -> None:
        if len(self._pool) < 8:
            self._pool.append(arr)

    def _check_analog_dst(self, name: str) -> None:
        if name not in self._analog:
            if name in ANALOG_SOURCES:
                raise InputError(f"analog register {name!r} is read-only")
            raise InputError(f"unknown analog register {name!r} (known: {', '.join(ANALOG_REGISTERS)})")

    def _check_digital(self, name: str) -> np.ndarray:
        try:
            return self._digital[name]
        except KeyError:
            raise InputError(
                f"unknown digital register {name!r} (known: {', '.join(DIGITAL_REGISTERS)})") from None

    def _noise(self) -> np.ndarray:
        assert self._bank is not None
        return self._bank.draw(self._shape)

    def _source(self, name: str) -> np.ndarray:
        """The value of analog source ``name`` (a plane not to be written)."""
        arr = self._analog.get(name)
        if arr is not None:
            return arr
        if name == "PIX":
            return self._pix
        if name == "IN":
            return self._in_plane()
        direction = NEIGHBOUR_SOURCES.get(name)
        if direction is None:
            raise InputError(f"unknown analog source {name!r} (known: {', '.join(ANALOG_SOURCES)})")
        # beyond the edge XN.. read -analog_boundary, so that movx (bus(NEWS, s); bus(d, XN))
        # delivers +analog_boundary there, as documented and as the fused movx computes
        return shift_analog(self._analog["NEWS"], direction, -self.config.analog_boundary,
                            np.empty(self._shape, np.float32))

    def _in_plane(self) -> np.ndarray:
        """The IN constant as a plane, with a fresh error draw per read at level >= 1 (one of
        4 reused planes: valid until the 4th IN read after it)."""
        k = self._in_next
        self._in_next = (k + 1) % len(self._in_planes)
        plane = self._in_planes[k]
        if self._bank is not None and self.error.in_sigma > 0:
            # = noise * in_sigma + value, float32, in one compiled pass
            noise.scaled_draw(plane, self._bank.values, self._bank.next_offset(),
                              self.error.in_sigma, self._in_value)
            self._in_held[k] = None
        elif self._in_held[k] != self._in_value:
            plane.fill(np.float32(self._in_value))
            self._in_held[k] = self._in_value
        return plane

    def _source_bound(self, name: str) -> float:
        """An upper bound of |value| of analog source ``name``."""
        bound = self._bound.get(name)
        if bound is not None:
            return bound
        if name == "IN":
            noise = 0.0 if self._bank is None else self.error.in_sigma * self._bank.max_abs
            return abs(self._in_value) + noise
        return max(self._bound["NEWS"], abs(self.config.analog_boundary))

    def _perturb(self, value: np.ndarray, bound: float) -> float:
        """Apply the error of one analog write to ``value`` in place (one fused pass, see
        :func:`focalnav.ppa.noise.noisy_write`); returns the new bound of |value| given
        ``bound`` before the error."""
        e = self.error
        scale = 1.0 - e.transfer_loss
        noise = None
        noise_max = 0.0
        if e.transfer_relative_sigma:  # rare: its sigma depends on the value, in numpy
            if e.transfer_loss:
                value *= np.float32(scale)
                scale = 1.0
            sigma = np.abs(value)
            sigma *= np.float32(e.transfer_relative_sigma)
            sigma += np.float32(e.transfer_sigma)
            sigma *= self._noise()
            value += sigma
            bound += self._bank.max_abs * (e.transfer_sigma + e.transfer_relative_sigma * bound)
        elif self._transfer_bank is not None:
            noise = self._transfer_bank.draw(self._shape)
            noise_max = self._transfer_bank.max_abs
        saturation = None
        if e.level >= 2 and bound + noise_max > e.saturation_knee:
            # the bound is loose: one read pass decides whether any value can pass the knee
            low, high = cv2.minMaxLoc(value.reshape(self._flat_shape))[:2]
            bound = (max(high, -low) * scale + noise_max) * (1 + 1e-6)
            if bound > e.saturation_knee:
                saturation = (e.saturation_knee, e.saturation_limit)
                bound = saturated_bound(bound, e.saturation_knee, e.saturation_limit)
        else:
            bound += noise_max
        noisy_write(value, noise=noise, fpn=self._fpn, scale=scale, saturation=saturation)
        return bound + self._fpn_max

    def _after_write(self, bound: float) -> tuple[float, bool]:
        """(bound of |value| after a write whose value had |value| <= ``bound``, whether the
        write may pass the saturation knee) -- the kernel path's loose version of
        :meth:`_perturb`'s bookkeeping (bounds only decide whether saturation is checked)."""
        e = self.error
        bound = bound * (1.0 - e.transfer_loss)
        if self._transfer_bank is not None:
            bound += self._transfer_bank.max_abs
        reach = e.level >= 2 and bound > e.saturation_knee
        if reach:
            bound = saturated_bound(bound * (1 + 1e-6), e.saturation_knee, e.saturation_limit)
        return bound + self._fpn_max, reach

    def _kernel_write(self, op: int, dsts: tuple[str, str], srcs: Sequence[str], draws: int,
                      reach: bool) -> None:
        """Run macro ``op`` (see :func:`focalnav.ppa.noise.macro_write`) writing ``dsts[0]``
        (NEWS, or bus2's first destination) and ``dsts[1]``, with ``draws`` transfer draws;
        ``reach``: some write may pass the saturation knee (see :meth:`_after_write`).
        Calls the compiled kernel with :func:`~focalnav.ppa.noise.macro_write`'s arguments
        built from per-chip constants (this runs once per micro-operation: ~500 per
        proximity frame at level 3)."""
        analog = self._analog
        planes, borrowed = [], []
        neighbour = -1
        for x in srcs:  # IN reads draw their error here, in order
            arr = analog.get(x)
            if arr is not None:
                planes.append(arr)
                continue
            direction = NEIGHBOUR_SOURCES.get(x)
            if direction is None:
                planes.append(self._source(x))  # PIX, IN
            elif op == noise.OP_BUS and neighbour < 0 and dsts[1] != "NEWS":
                # the compiled call reads NEWS's neighbours itself (bus(NEWS, XE) is left
                # to the shift below: its block-wise pass would read NEWS already written)
                neighbour = 4 * len(planes) + DIRECTIONS.index(direction)
                planes.append(analog["NEWS"])  # a placeholder, not read
            else:  # into a pooled plane (a fresh one costs page faults)
                borrowed.append(shift_analog(analog["NEWS"], direction,
                                             -self.config.analog_boundary, self._scratch()))
                planes.append(borrowed[-1])
        k = self._kernel_args
        if k is None:
            k = self._kernel_args = self._kernel_constants()
        flags, bank, fpn, scale, knee, span, scratch, boundary, height, width = k
        tb = self._transfer_bank
        o1 = o2 = o3 = 0
        if tb is not None:
            o1 = tb.next_offset()
            if draws > 1:
                o2 = tb.next_offset()
                if draws > 2:
                    o3 = tb.next_offset()
        dst = analog[dsts[1]]
        nsrc = len(planes)
        if nsrc and planes[0] is dst:
            flags |= noise._F_INPLACE
        if self._flag_all:
            mask = noise._NO_MASK
        else:
            mask = self._flag_mask()
            flags |= noise._F_MASK
        if reach:
            flags |= noise._F_KNEE
        else:
            knee, span = 1.0, 0.0  # macro_write's values when nothing saturates (unused)
        s = (*planes, dst, dst, dst, dst)
        noise._macro_kernel(op, s[0], s[1], s[2], s[3], nsrc,
                            analog["NEWS" if neighbour >= 0 else dsts[0]], dst, bank, o1, o2,
                            o3, dst if fpn is None else fpn, mask, flags, scale, knee, span,
                            scratch[0], scratch[1], scratch[2], boundary, height, width,
                            neighbour)
        for plane in borrowed:
            self._release(plane)
        self._measured.clear()
        if reach:
            # the bounds were loose enough that saturation had to be checked: measure the
            # result (one read pass), so that macros reading it next can skip the check and
            # its extra pass -- bounds decide only whether saturation is checked, never values
            for d in dsts if dsts[0] != dsts[1] else dsts[:1]:
                if d != "NEWS":
                    low, high = cv2.minMaxLoc(analog[d].reshape(self._flat_shape))[:2]
                    self._measured[d] = max(high, -low)

    def _kernel_constants(self) -> tuple:
        """What every :meth:`_kernel_write` passes the compiled kernel, as
        :func:`~focalnav.ppa.noise.macro_write` builds it: the flags of the chip's error
        model (transfer draws, loss, fixed pattern), the draw bank, fixed pattern (None: the
        destination stands in), 1 - loss, knee, limit - knee, the scratch planes, the
        boundary value and the plane's height and width."""
        e = self.error
        tb = self._transfer_bank
        scale = 1.0 - e.transfer_loss
        flags = noise.error_flags(tb is not None, scale, self._fpn is not None)
        scratch = self._kernel_scratch
        if scratch is None:  # the kernel's temporaries, free again when it returns
            scratch = self._kernel_scratch = tuple(np.empty(self._shape, np.float32)
                                                   for _ in range(3))
        knee, limit = e.saturation_knee, e.saturation_limit
        return (flags, noise._NO_BANK if tb is None else tb.values, self._fpn, scale, knee,
                limit - knee, scratch, self.config.analog_boundary, self._shape[-2],
                self._shape[-1])

    def _set_bound(self, dst: str, bound: float) -> None:
        bound = bound if self._flag_all else max(self._bound[dst], bound)
        measured = self._measured.pop(dst, None)  # the whole plane's largest |value|
        self._bound[dst] = bound if measured is None else min(bound, measured)

    def _store(self, dst: str, value: np.ndarray, bound: float = np.inf) -> None:
        """Write ``value`` (a scratch plane this object owns) into ``dst`` where FLAG is set;
        ``bound`` bounds |value| (infinite when unknown)."""
        if self._flag_all:
            self._bound[dst] = bound
            old = self._analog[dst]
            self._analog[dst] = value
            self._release(old)
        else:
            self._bound[dst] = max(self._bound[dst], bound)
            target = self._analog[dst]
            cv2.copyTo(value.reshape(self._flat_shape), self._flag_mask(),
                       target.reshape(self._flat_shape))
            self._release(value)

    def _commit(self, dst: str, value: np.ndarray, bound: float) -> None:
        if self._bank is not None:
            bound = self._perturb(value, bound)
        self._store(dst, value, bound)

    def _copy_into(self, dst: str, src: np.ndarray) -> None:
        """dst = src where FLAG (exact, fused path)."""
        if self._flag_all:
            np.copyto(self._analog[dst], src)
        else:
            cv2.copyTo(src.reshape(self._flat_shape), self._flag_mask(),
                       self._analog[dst].reshape(self._flat_shape))

    def _ones_words(self) -> np.ndarray:
        words = np.full(self._words_shape, np.uint64(0xFFFFFFFFFFFFFFFF))
        words[..., -1, :] = self._tail
        return words

    def _set_flag_words(self, words: np.ndarray) -> None:
        self._digital["FLAG"] = words
        self._flag_all = False
        self._flag_u8 = None

    def _flag_mask(self) -> np.ndarray:
        """FLAG as a uint8 (B * H, W) mask for masked copies (unpacked on first use)."""
        if self._flag_u8 is None:
            plane = bits.unpack(self._digital["FLAG"], self.config.width)
            self._flag_u8 = plane.reshape(self._flat_shape).view(np.uint8)
        return self._flag_u8

    # ------------------------------------------------------------------ host I/O (not counted)
    def _as_planes(self, values: np.ndarray, what: str) -> np.ndarray:
        return check_real_array(values, what, shape=self.shape).reshape(self._shape)

    def load_analog(self, name: str, values: np.ndarray) -> None:
        """Host write of an analog register (a test and set-up aid; not a chip instruction)."""
        self._check_analog_dst(name)
        self._analog[name][...] = self._as_planes(values, f"values for {name}")
        self._bound[name] = float(np.abs(self._analog[name]).max())

    def load_digital(self, name: str, values: np.ndarray) -> None:
        """Host write of a digital register from a boolean plane (not a chip instruction)."""
        self._check_digital(name)
        words = bits.pack(self._as_planes(values, f"values for {name}").astype(bool))
        if name == "FLAG":
            self._set_flag_words(words)
        else:
            self._digital[name] = words

    def peek(self, name: str) -> np.ndarray:
        """Host view of a register's stored content, uncounted: float32 LSB for analog
        registers and PIX (not clipped), bool for digital ones. A copy."""
        if name in self._analog:
            return self._out(self._analog[name]).copy()
        if name == "PIX":
            return self._out(self._pix).copy()
        if name in self._digital:
            return self._out(bits.unpack(self._digital[name], self.config.width))
        raise InputError(f"unknown register {name!r}")

    # ------------------------------------------------------------------ capture
    def capture(self, irradiance: np.ndarray, *, exposure: float = 1.0, full_range: bool = False) -> None:
        """Expose the photodiodes and store the pixel values in ``PIX``.

        Parameters
        ----------
        irradiance : ndarray of shape (H, W) or (B, H, W), float, linear irradiance >= 0
            Scaled so that ``irradiance * exposure == 1`` just saturates a pixel.
        exposure : float
            Relative exposure time (> 0).
        full_range : bool
            Store -128..127 instead of the half range 0..127.
        """
        self._expose(self._irradiance(irradiance), exposure, full_range)

    def _irradiance(self, irradiance: np.ndarray) -> np.ndarray:
        arr = self._as_planes(irradiance, "irradiance")
        if arr.min() < 0:
            raise InputError("irradiance must be >= 0")
        return arr

    def _expose(self, arr: np.ndarray, exposure: float, full_range: bool) -> None:
        """Capture of checked irradiance ``arr`` (B, H, W) into PIX."""
        if not exposure > 0:
            raise InputError(f"exposure must be > 0, got {exposure!r}")
        scale = 255.0 if full_range else 127.0
        pix = np.multiply(arr, np.float32(scale * exposure), dtype=np.float32)
        if self._pixel_gain is not None:
            pix *= self._pixel_gain
        if self._bank is not None and self.error.capture_sigma:
            pix += self._noise() * np.float32(self.error.capture_sigma)
        np.clip(pix, 0.0, scale, out=pix)
        if full_range:
            pix -= np.float32(128.0)
        self._pix = pix
        self._bound["PIX"] = 128.0 if full_range else scale
        self.counter.add("capture")

    def capture_hdr(self, dst: str, irradiance: np.ndarray, *,
                    exposures: Sequence[float] = (1.0, 0.25, 1.0 / 16)) -> None:
        """HDR capture into ``dst``: capture with each exposure, shortest first, and fold each
        longer one in by halving, ``dst = (dst + PIX) / 2``. The longest exposure weighs 1/2,
        the next 1/4, ...: dark regions keep the long exposure's contrast and regions it
        saturates keep the short ones' (a compressive, piecewise-linear response), using only
        add and div2 as on the chip."""
        if not exposures:
            raise InputError("exposures must not be empty")
        ordered = sorted(float(e) for e in exposures)
        arr = self._irradiance(irradiance)  # checked once for all exposures
        self._expose(arr, ordered[0], False)
        self.mov(dst, "PIX")
        for exp in ordered[1:]:
            self._expose(arr, exp, False)
            self.add(dst, dst, "PIX")
            self.div2(dst, dst)

    # ------------------------------------------------------------------ analog micro-operations
    def set_in(self, value: int) -> None:
        """Set the controller constant read as ``IN`` (wraps as signed 8-bit; not counted)."""
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
            raise InputError(f"IN takes an integer, got {value!r}")
        self._in_value = ((int(value) + 128) % 256) - 128

    def _neg_sum(self, srcs: Sequence[str], out: np.ndarray) -> np.ndarray:
        planes = [self._source(s) for s in srcs]
        if not planes:  # a bus with no source stores 0 (the SDK's bus(a), the reset of res())
            out.fill(0)
        elif len(planes) == 1:
            np.negative(planes[0], out=out)
        else:
            fs = self._flat_shape
            cv2.addWeighted(planes[0].reshape(fs), -1.0, planes[1].reshape(fs), -1.0, 0.0,
                            dst=out.reshape(fs))
            for p in planes[2:]:
                np.subtract(out, p, out=out)
        return out

    def bus(self, dst: str, *srcs: str) -> None:
        """One bus micro-operation: ``dst = -(src0 + src1 + ...)`` (1 to 4 sources)."""
        self._check_analog_dst(dst)
        if not 1 <= len(srcs) <= 4:
            raise InputError(f"bus takes 1 to 4 sources, got {len(srcs)}")
        if self._write_kernel:
            known = self._bound
            total = 0.0
            for x in srcs:  # sum(self._source_bound(x) ...), the common case inline
                b = known.get(x)
                total += self._source_bound(x) if b is None else b
            bound, reach = self._after_write(total)
            self._kernel_write(noise.OP_BUS, (dst, dst), srcs, 1, reach)
            self._set_bound(dst, bound)
            self.counter.add("bus")
            return
        value = self._neg_sum(srcs, self._scratch())
        self.counter.add("bus")
        self._commit(dst, value, sum(self._source_bound(x) for x in srcs))

    def bus2(self, dst0: str, dst1: str, *srcs: str) -> None:
        """Two-destination bus: both get ``-(src0 + ...) / 2``."""
        self._check_analog_dst(dst0)
        self._check_analog_dst(dst1)
        if dst0 == dst1:
            raise InputError("bus2 needs two different destinations")
        if not 1 <= len(srcs) <= 4:
            raise InputError(f"bus2 takes 1 to 4 sources, got {len(srcs)}")
        bound = 0.5 * sum(self._source_bound(x) for x in srcs)
        if self._write_kernel:
            bound, reach = self._after_write(bound)
            self._kernel_write(noise.OP_BUS2, (dst0, dst1), srcs, 2, reach)
            self._set_bound(dst0, bound)
            self._set_bound(dst1, bound)
            self.counter.add("bus")
            return
        value = self._neg_sum(srcs, self._scratch())
        value *= np.float32(0.5)
        other = self._scratch()
        np.copyto(other, value)
        self.counter.add("bus")
        self._commit(dst0, value, bound)
        self._commit(dst1, other, bound)

    def bus_zero(self, *dsts: str) -> None:
        """One bus with no source (the SDK's ``bus(a)`` / ``bus2(a, b)``): each of ``dsts``
        (1 or 2 distinct registers) stores 0, plus the write's error."""
        if not 1 <= len(dsts) <= 2 or len(set(dsts)) != len(dsts):
            raise InputError(f"bus_zero takes 1 or 2 distinct destinations, got {dsts!r}")
        for d in dsts:
            self._check_analog_dst(d)
        self.counter.add("bus")
        for d in dsts:
            value = self._scratch()
            value.fill(0)
            self._commit(d, value, 0.0)

    def bus3(self, dst0: str, dst1: str, dst2: str, src: str) -> None:
        """Three-destination bus (the SDK's bus3): each gets ``-src / 3``. One bus."""
        dsts = (dst0, dst1, dst2)
        for d in dsts:
            self._check_analog_dst(d)
        if len(set(dsts)) != 3:
            raise InputError("bus3 needs three different destinations")
        bound = self._source_bound(src) / 3
        value = self._neg_sum((src,), self._scratch())
        value /= np.float32(3.0)
        values = [value]
        for _ in range(2):
            values.append(self._scratch())
            np.copyto(values[-1], value)
        self.counter.add("bus")
        for d, v in zip(dsts, values, strict=True):
            self._commit(d, v, bound)

    # ------------------------------------------------------------------ analog macros
    def neg(self, dst: str, src: str) -> None:
        """``dst = -src`` (1 bus)."""
        self.bus(dst, src)

    def mov(self, dst: str, src: str) -> None:
        """``dst = src`` (2 buses)."""
        if self._fast:
            self._check_analog_dst(dst)
            value = self._source(src)
            if value is not self._analog[dst]:
                self._copy_into(dst, value)
            self.counter.add("bus", 2)
        elif self._noisy_macros:
            self._check_analog_dst(dst)
            news, reach1 = self._after_write(self._source_bound(src))
            bound, reach2 = self._after_write(news)
            self._kernel_write(noise.OP_MOV, ("NEWS", dst), (src,), 2, reach1 or reach2)
            self._set_bound("NEWS", news)
            self._set_bound(dst, bound)
            self.counter.add("bus", 2)
        else:
            self.bus("NEWS", src)
            self.bus(dst, "NEWS")

    def add(self, dst: str, a: str, b: str) -> None:
        """``dst = a + b`` (2 buses)."""
        if self._fast:
            self._check_analog_dst(dst)
            out = np.add(self._source(a), self._source(b), out=self._scratch())
            self.counter.add("bus", 2)
            self._store(dst, out)
        elif self._noisy_macros:
            self._check_analog_dst(dst)
            news, reach1 = self._after_write(self._source_bound(a) + self._source_bound(b))
            bound, reach2 = self._after_write(news)
            self._kernel_write(noise.OP_ADD, ("NEWS", dst), (a, b), 2, reach1 or reach2)
            self._set_bound("NEWS", news)
            self._set_bound(dst, bound)
            self.counter.add("bus", 2)
        else:
            self.bus("NEWS", a, b)
            self.bus(dst, "NEWS")

    def sub(self, dst: str, a: str, b: str) -> None:
        """``dst = a - b`` (2 buses)."""
        if self._fast:
            self._check_analog_dst(dst)
            out = np.subtract(self._source(a), self._source(b), out=self._scratch())
            self.counter.add("bus", 2)
            self._store(dst, out)
        elif self._noisy_macros and b not in _READ_ONCE:  # b is read by the second write
            self._check_analog_dst(dst)
            news, reach1 = self._after_write(self._source_bound(a))
            bound, reach2 = self._after_write(
                news + (news if b == "NEWS" else self._source_bound(b)))
            self._kernel_write(noise.OP_SUB, ("NEWS", dst), (a, b), 2, reach1 or reach2)
            self._set_bound("NEWS", news)
            self._set_bound(dst, bound)
            self.counter.add("bus", 2)
        else:
            self.bus("NEWS", a)
            self.bus(dst, "NEWS", b)

    def abs(self, dst: str, src: str) -> None:
        """``dst = |src|`` (3 buses, where, all; leaves FLAG set everywhere). ``src`` and
        ``dst`` must not be NEWS, the macro's temporary."""
        if "NEWS" in (src, dst):
            raise InputError("abs cannot read or write NEWS (it is the macro's temporary)")
        if self._fast and self._flag_all:
            self._check_analog_dst(dst)
            out = np.abs(self._source(src), out=self._scratch())
            self.counter.add("bus", 3)
            self.counter.add("where")
            self._store(dst, out)
            self.all()
        elif self._noisy_macros and self._flag_all and src not in _READ_ONCE:  # src read twice
            self._check_analog_dst(dst)
            source = self._source_bound(src)
            news, reach1 = self._after_write(source)
            first, reach2 = self._after_write(news)
            second, reach3 = self._after_write(first if src == dst else source)
            self._kernel_write(noise.OP_ABS, ("NEWS", dst), (src,), 3, reach1 or reach2 or reach3)
            self._set_bound("NEWS", news)
            self._set_bound(dst, max(first, second))
            self.counter.add("bus", 3)
            self.counter.add("where")
            self.all()
        else:
            self.bus("NEWS", src)
            self.bus(dst, "NEWS")
            self.where("NEWS")
            self.bus(dst, src)
            self.all()

    def div2(self, dst: str, src: str) -> None:
        """``dst = src / 2`` (2 buses: a two-destination bus halves)."""
        if dst == "NEWS":
            raise InputError("div2 cannot write NEWS (it is the macro's temporary)")
        if self._fast:
            self._check_analog_dst(dst)
            out = np.multiply(self._source(src), np.float32(0.5), out=self._scratch())
            self.counter.add("bus", 2)
            self._store(dst, out)
        elif self._noisy_macros:
            self._check_analog_dst(dst)
            news, reach1 = self._after_write(0.5 * self._source_bound(src))
            bound, reach2 = self._after_write(news)
            # bus2(NEWS, dst, src) draws twice (dst's value is overwritten), bus(dst, NEWS) once
            self._kernel_write(noise.OP_DIV2, ("NEWS", dst), (src,), 3, reach1 or reach2)
            self._set_bound("NEWS", news)
            self._set_bound(dst, bound)
            self.counter.add("bus", 2)
        else:
            self.bus2("NEWS", dst, src)
            self.bus(dst, "NEWS")

    def movx(self, dst: str, src: str, direction: str) -> None:
        """``dst = src`` of the neighbour in ``direction`` (north: row - 1, east: col + 1, ...);
        beyond the edge ``ChipConfig.analog_boundary``. 2 buses."""
        _check_direction(direction)
        if self._fast and self._flag_all:  # under a mask, unflagged neighbours keep old NEWS
            self._check_analog_dst(dst)
            out = shift_analog(self._source(src), direction, self.config.analog_boundary,
                                self._scratch())
            self.counter.add("bus", 2)
            self._store(dst, out)
        elif self._noisy_macros and dst != "NEWS":  # dst = NEWS would overwrite what it reads
            self._check_analog_dst(dst)
            news, reach1 = self._after_write(self._source_bound(src))
            bound, reach2 = self._after_write(max(news, abs(self.config.analog_boundary)))
            self._kernel_write(noise.OP_MOVX + DIRECTIONS.index(direction), ("NEWS", dst),
                               (src,), 2, reach1 or reach2)
            self._set_bound("NEWS", news)
            self._set_bound(dst, bound)
            self.counter.add("bus", 2)
        else:
            self.bus("NEWS", src)
            self.bus(dst, "X" + direction[0].upper())

    def load(self, dst: str, value: int) -> None:
        """``dst = value`` through the IN constant (2 buses)."""
        self.set_in(value)
        self.mov(dst, "IN")

    def blur(self, dst: str, src: str, times: int = 1, *, axis: str = "both") -> None:
        """Low-pass ``src`` into ``dst``: ``times`` blur instructions, each a separable
        [1, 2, 1] / 4 filter along rows and columns with the edge replicated; ``axis``
        "horizontal" or "vertical" filters along one direction only (the SDK's blurh/blurv)."""
        self._check_analog_dst(dst)
        ksize = {"both": (3, 3), "horizontal": (3, 1), "vertical": (1, 3)}.get(axis)
        if ksize is None:
            raise InputError(f"blur axis must be both, horizontal or vertical, got {axis!r}")
        if not isinstance(times, (int, np.integer)) or times < 0:
            raise InputError(f"blur times must be a non-negative integer, got {times!r}")
        if times == 0:
            self.mov(dst, src)
            return
        current = self._source(src)
        bound = self._source_bound(src)
        for _ in range(times):
            out = self._scratch()
            for b in range(self._shape[0]):
                cv2.GaussianBlur(current[b], ksize, 0, dst=out[b], borderType=cv2.BORDER_REPLICATE)
            self.counter.add("blur")
            self._commit(dst, out, bound)  # a low-pass filter does not raise the maximum
            current = self._analog[dst]
            bound = self._bound[dst]

    def where(self, src: str, *more: str) -> None:
        """``FLAG = src > 0`` (``src + more... > 0`` with more sources, as the SDK's
        where(a0, a1[, a2])): later analog writes happen only where FLAG is set."""
        if more:
            if len(more) > 2:
                raise InputError(f"where takes 1 to 3 sources, got {1 + len(more)}")
            total = self._source(src).copy()
            for m in more:
                total += self._source(m)
            plane = total > 0
        else:
            plane = self._source(src) > 0
        self._set_flag_words(bits.pack(plane))
        self._flag_u8 = plane.reshape(self._flat_shape).view(np.uint8)
        self.counter.add("where")

    def all(self) -> None:
        """Set FLAG everywhere (analog writes unmasked)."""
        self._digital["FLAG"] = self._all_words
        self._flag_all = True
        self._flag_u8 = None
        self.counter.add("all")

    # ------------------------------------------------------------------ digital
    def _dwrite(self, dst: str, words: np.ndarray) -> None:
        if dst == "FLAG":
            self._set_flag_words(words)
        else:
            self._digital[dst] = words

    def _dout(self, dst: str, srcs: Sequence[str]) -> np.ndarray | None:
        """An array to compute into for ``dst`` (None: let numpy allocate)."""
        self._check_digital(dst)
        for s in srcs:
            self._check_digital(s)
        return None if dst == "FLAG" else self._digital[dst]

    def binarise(self, dst: str, src: str) -> None:
        """1-bit ADC: digital ``dst = src > 0`` (``where(src)``, copy FLAG, ``all()``)."""
        self._check_digital(dst)
        words = bits.pack_positive(self._source(src))  # what where(src) would put in FLAG
        self.counter.add("where")
        self.counter.add("digital")
        self._dwrite(dst, words)
        self.all()

    def set(self, dst: str, value: bool) -> None:
        """Set every bit of ``dst`` to ``value`` (CLR / SET)."""
        self._check_digital(dst)
        words = self._ones_words() if value else np.zeros(self._words_shape, np.uint64)
        self.counter.add("set")
        self._dwrite(dst, words)

    def load_rect(self, dst: str, row0: int, col0: int, row1: int, col1: int) -> None:
        """``dst`` = 1 inside the rectangle rows row0..row1, cols col0..col1 (inclusive), 0
        elsewhere: one instruction (the SDK's rectangle load into a digital register)."""
        self._check_digital(dst)
        h, w = self.config.height, self.config.width
        if not (0 <= row0 <= row1 < h and 0 <= col0 <= col1 < w):
            raise InputError(f"rectangle ({row0}, {col0}, {row1}, {col1}) is not inside the {h} x {w} array")
        words = np.broadcast_to(_rect_words(h, w, row0, col0, row1, col1), self._words_shape).copy()
        self.counter.add("set")
        self._dwrite(dst, words)

    def copy(self, dst: str, src: str) -> None:
        """``dst = src`` (digital MOV)."""
        self._dout(dst, (src,))
        self.counter.add("digital")
        self._dwrite(dst, self._digital[src].copy())

    def _binary(self, ufunc: np.ufunc, dst: str, srcs: Sequence[str], *, invert: bool = False) -> None:
        if not 1 <= len(srcs) <= 4:
            raise InputError(f"a digital operation takes 1 to 4 sources, got {len(srcs)}")
        out = self._dout(dst, srcs)
        if dst in srcs[2:]:
            out = None  # dst is read after the first partial result would overwrite it
        planes = [self._digital[s] for s in srcs]
        if len(planes) == 1:
            res = planes[0].copy()
        else:
            res = ufunc(planes[0], planes[1], out=out)
            for p in planes[2:]:
                ufunc(res, p, out=res)
        if invert:
            np.invert(res, out=res)
            if not self._exact_tail:
                res[..., -1, :] &= self._tail
        self.counter.add("digital")
        self._dwrite(dst, res)

    def OR(self, dst: str, *srcs: str) -> None:
        """``dst = src0 | src1 | ...``."""
        self._binary(np.bitwise_or, dst, srcs)

    def AND(self, dst: str, *srcs: str) -> None:
        """``dst = src0 & src1 & ...``."""
        self._binary(np.bitwise_and, dst, srcs)

    def XOR(self, dst: str, a: str, b: str) -> None:
        """``dst = a ^ b``."""
        self._binary(np.bitwise_xor, dst, (a, b))

    def NOR(self, dst: str, *srcs: str) -> None:
        """``dst = ~(src0 | src1 | ...)``."""
        self._binary(np.bitwise_or, dst, srcs, invert=True)

    def NAND(self, dst: str, *srcs: str) -> None:
        """``dst = ~(src0 & src1 & ...)``."""
        self._binary(np.bitwise_and, dst, srcs, invert=True)

    def NOT(self, dst: str, src: str) -> None:
        """``dst = ~src``."""
        out = self._dout(dst, (src,))
        res = np.invert(self._digital[src], out=out)
        if not self._exact_tail:
            res[..., -1, :] &= self._tail
        self.counter.add("digital")
        self._dwrite(dst, res)

    def AND_NOT(self, dst: str, a: str, b: str) -> None:
        """``dst = a & ~b`` (the SDK's NIMP)."""
        out = self._dout(dst, (a, b))
        tmp = np.invert(self._digital[b])
        res = np.bitwise_and(self._digital[a], tmp, out=out)
        self.counter.add("digital")
        self._dwrite(dst, res)

    def MUX(self, dst: str, select: str, if_one: str, if_zero: str) -> None:
        """``dst = if_one where select else if_zero``."""
        out = self._dout(dst, (select, if_one, if_zero))
        s, a, b = (self._digital[n] for n in (select, if_one, if_zero))
        res = (a & s) | (b & ~s)
        if out is not None:
            np.copyto(out, res)
            res = out
        self.counter.add("digital")
        self._dwrite(dst, res)

    def dnews(self, dst: str, src: str, directions: Sequence[str] = DIRECTIONS, *,
              boundary: bool = False) -> None:
        """``dst`` = OR of the ``src`` bits of the neighbours in ``directions`` (north: the PE
        at row - 1, east: col + 1, ...); beyond the edge a neighbour reads ``boundary``."""
        x = self._check_digital(src)
        self._check_digital(dst)
        if isinstance(directions, str):
            directions = (directions,)
        if not directions:
            raise InputError("dnews needs at least one direction")
        for d in directions:
            _check_direction(d)
        res = bits.neighbour_or(x, self.config.width, frozenset(directions), boundary)
        self.counter.add("dnews")
        self._dwrite(dst, res)

    def dilate(self, dst: str, src: str, *, steps: int = 1, tmp: str = "R11",
               boundary: bool = False) -> None:
        """4-connected binary dilation of ``src`` into ``dst``, ``steps`` times; per step
        ``dnews(tmp, x)`` and ``OR(dst, x, tmp)`` (2 instructions). Beyond the array edge
        ``src`` is taken as ``boundary``. ``tmp`` is overwritten."""
        def one_step(x: str) -> None:
            self.dnews(tmp, x, boundary=boundary)
            self.OR(dst, x, tmp)

        self._repeat_morphology("dilate", dst, src, steps, tmp, one_step)

    def erode(self, dst: str, src: str, *, steps: int = 1, tmp: str = "R11",
              boundary: bool = False) -> None:
        """4-connected binary erosion of ``src`` into ``dst``, ``steps`` times: a PE stays set
        only if it and its four neighbours are set; beyond the edge ``src`` is taken as
        ``boundary`` (False: edge PEs erode, like scipy's ``border_value=0``). Per step
        ``NOT(tmp, x)``, ``dnews(tmp, tmp)``, ``AND_NOT(dst, x, tmp)`` (3 instructions)."""
        def one_step(x: str) -> None:
            self.NOT(tmp, x)
            self.dnews(tmp, tmp, boundary=not boundary)
            self.AND_NOT(dst, x, tmp)

        self._repeat_morphology("erode", dst, src, steps, tmp, one_step)

    def _repeat_morphology(self, name: str, dst: str, src: str, steps: int, tmp: str,
                           one_step) -> None:
        """``steps`` applications of ``one_step(x)`` writing ``dst``, from ``src`` then ``dst``."""
        if steps < 0:
            raise InputError(f"steps must be >= 0, got {steps}")
        if tmp in (dst, src):
            raise InputError(f"{name} needs a temporary register distinct from dst and src")
        if steps == 0:
            self.copy(dst, src)
        current = src
        for _ in range(steps):
            one_step(current)
            current = dst

    def flood(self, dst: str, seeds: str, mask: str, *, boundary_as_source: bool = False,
              max_steps: int | None = None) -> None:
        """Asynchronous propagation: ``dst`` = PEs of ``mask`` 4-connected (through ``mask``)
        to a seed. Seeds are the PEs of ``seeds`` inside ``mask``, plus, with
        ``boundary_as_source``, every PE of ``mask`` on the array border (PROP1).

        ``max_steps=None`` floods to completion (the default; one instruction); an int limits
        the distance travelled, to mimic a flood that runs for a bounded time.
        """
        self._dout(dst, (seeds, mask))
        width = self.config.width
        m = bits.unpack(self._digital[mask], width)
        s = bits.unpack(self._digital[seeds], width) & m
        if boundary_as_source:
            border = np.zeros(self._shape, bool)
            border[:, [0, -1], :] = True
            border[:, :, [0, -1]] = True
            s |= border & m
        if max_steps is None:
            out = np.zeros(self._shape, bool)
            for b in range(self._shape[0]):
                if not s[b].any():
                    continue
                n, labels = cv2.connectedComponents(m[b].view(np.uint8), connectivity=4,
                                                    ltype=cv2.CV_32S)
                lut = np.zeros(n, bool)  # which components hold a seed
                lut[labels.ravel()[np.flatnonzero(s[b])]] = True
                lut[0] = False
                np.take(lut, labels, out=out[b])
            words = bits.pack(out)
        else:
            if not isinstance(max_steps, (int, np.integer)) or isinstance(max_steps, bool) or max_steps < 0:
                raise InputError(f"max_steps must be None or an integer >= 0, got {max_steps!r}")
            words = bits.pack(s)
            mwords = self._digital[mask]
            for _ in range(max_steps):
                grown = bits.neighbour_or(words, width, DIRECTIONS, False)
                grown |= words
                grown &= mwords
                if np.array_equal(grown, words):
                    break
                words = grown
        self.counter.add("flood")
        self._dwrite(dst, words)

    # ------------------------------------------------------------------ global operations
    def global_or(self, src: str) -> bool | np.ndarray:
        """Is any bit of ``src`` set? bool, or (B,) bool for a batch."""
        words = self._check_digital(src)
        self.counter.add("global_or")
        res = words.reshape(self._shape[0], -1).any(axis=1)
        return bool(res[0]) if self.batch is None else res

    def global_count(self, src: str) -> int | np.ndarray:
        """Number of set bits of ``src`` (exact; the SDK's call saturates at 4095)."""
        words = self._check_digital(src)
        self.counter.add("global_count")
        res = bits.popcount(words)
        return int(res[0]) if self.batch is None else res

    def global_sum(self, src: str, *, mask: str | None = None) -> float | np.ndarray:
        """Approximate sum of analog ``src`` (values clipped to the ADC range) over the PEs of
        digital ``mask`` (default all). Exact at level 0; at level >= 1 it has a relative error
        of std ``ErrorModel.global_sum_relative_sigma``."""
        if src not in ANALOG_SOURCES or src == "IN" or src in NEIGHBOUR_SOURCES:
            raise InputError(f"global_sum needs an analog register or PIX, got {src!r}")
        if mask is not None:
            words = self._check_digital(mask)
        if mask is None:
            values = np.clip(self._source(src), ADC_MIN, ADC_MAX, out=self._scratch())  # no new plane
        else:  # clipped, 0 outside the mask: one compiled pass
            values = bits.clip_times_bits(self._source(src), words, ADC_MIN, ADC_MAX, self._scratch())
        res = values.sum(axis=(1, 2), dtype=np.float64)
        self._release(values)
        if self._bank is not None and self.error.global_sum_relative_sigma:
            res = res * (1 + self.error.global_sum_relative_sigma * self._rng.standard_normal(res.shape))
        self.counter.add("global_sum")
        return float(res[0]) if self.batch is None else res

    def events(self, src: str, *, limit: int = 4000) -> np.ndarray | list[np.ndarray]:
        """Coordinates of the set PEs of ``src`` in scan order (row by row from the top-left),
        at most ``limit``: int array (n, 2) of (row, col); a list of them for a batch."""
        words = self._check_digital(src)
        if limit < 0:
            raise InputError(f"limit must be >= 0, got {limit}")
        plane = bits.unpack(words, self.config.width)
        out = [np.argwhere(plane[b])[:limit].astype(np.int32) for b in range(self._shape[0])]
        # chips in a batch read out in parallel: the stream waits for the longest read-out
        self.counter.add("event", max(len(rc) for rc in out))
        self.counter.add("global_or")
        return out[0] if self.batch is None else out

    def bounding_box(self, src: str) -> tuple[int, int, int, int] | list | None:
        """(row_min, col_min, row_max, col_max), inclusive, of the set PEs of ``src``; None if
        none is set. A list for a batch. Counted as four global ORs per bisection step
        (log2 of the size), the way the chip finds extremes with masked global ORs."""
        words = self._check_digital(src)
        plane = bits.unpack(words, self.config.width)
        steps = int(np.ceil(np.log2(max(self.config.height, self.config.width))))
        self.counter.add("global_or", 4 * steps)
        boxes: list = []
        for b in range(self._shape[0]):
            rows = np.flatnonzero(plane[b].any(axis=1))
            if rows.size == 0:
                boxes.append(None)
                continue
            cols = np.flatnonzero(plane[b].any(axis=0))
            boxes.append((int(rows[0]), int(cols[0]), int(rows[-1]), int(cols[-1])))
        return boxes[0] if self.batch is None else boxes

    def read(self, src: str) -> np.ndarray:
        """ADC read-out of analog ``src``: int16 values rounded and clipped to [-128, 127]."""
        if src not in ANALOG_SOURCES or src == "IN" or src in NEIGHBOUR_SOURCES:
            raise InputError(f"read needs an analog register or PIX, got {src!r}")
        values = np.clip(np.rint(self._source(src)), ADC_MIN, ADC_MAX).astype(np.int16)
        self.counter.add("readout_frame")
        return self._out(values)

    def read_digital(self, src: str) -> np.ndarray:
        """Read-out of a whole binary register as a bool plane."""
        words = self._check_digital(src)
        self.counter.add("readout_frame")
        return self._out(bits.unpack(words, self.config.width))
