"""Binary edge image on the chip: neighbour differences, abs, threshold, isolated points removed.

Program (A holds the image; B, C temporaries; result in a digital register):

1. ``B = |A - A_east|``, ``C = |A - A_south|``, ``B = B + C`` (the sum of absolute differences
   to the east and south neighbours, as in image-alignment VO on SCAMP-5),
2. ``B = B - IN(threshold)``, ``dst = B > 0`` (1-bit ADC),
3. optionally keep only edge PEs with at least one 4-neighbour edge (isolated points removed),
4. optionally clear the one-PE border, where the east/south reads fall off the array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.ppa import bits
from focalnav.ppa.chip import DIRECTIONS, PPA, shift_analog


@dataclass(frozen=True)
class EdgesConfig:
    """Parameters of :func:`edges`."""

    threshold: int = param(20, "edge threshold on |dx| + |dy| (LSB of the 0..127 half-range image)", ge=-128, le=127)
    remove_isolated: bool = param(True, "drop edge PEs with no 4-neighbour edge")
    clear_border: bool = param(True, "clear the one-PE border (its east/south reads fall off the array)")

    def __post_init__(self) -> None:
        validate(self)


def edges(ppa: PPA, config: EdgesConfig = EdgesConfig(), *, src: str = "A", dst: str = "R1",
          tmp: tuple[str, str] = ("B", "C"), dtmp: tuple[str, str] = ("R2", "R3")) -> None:
    """Compute the binary edge image of analog ``src`` into digital ``dst``.

    Analog ``tmp`` registers and digital ``dtmp`` registers are overwritten; ``src`` is kept
    (unless it is one of ``tmp``). At error level 0 it runs as fused array code with the same
    result and instruction count as the program.
    """
    b, c = tmp
    r2, r3 = dtmp
    if ppa.fused_exact and ppa.flag_all:
        _edges_fused(ppa, config, src, dst, b, c, r2, r3)
        return
    ppa.movx(b, src, "east")
    ppa.sub(b, src, b)
    ppa.abs(b, b)
    ppa.movx(c, src, "south")
    ppa.sub(c, src, c)
    ppa.abs(c, c)
    ppa.add(b, b, c)
    ppa.set_in(config.threshold)
    ppa.sub(b, b, "IN")
    ppa.binarise(dst, b)
    if config.remove_isolated:
        ppa.dnews(r2, dst)
        ppa.AND(dst, dst, r2)
    if config.clear_border:
        ppa.set(r3, False)
        ppa.dnews(r2, r3, boundary=True)  # r2 = 1 on the border only
        ppa.AND_NOT(dst, dst, r2)


def _neighbour_or(words: np.ndarray, width: int, boundary: bool) -> np.ndarray:
    """OR of the four neighbours' bits (what ``dnews`` with all directions computes)."""
    return bits.neighbour_or(words, width, DIRECTIONS, boundary)


def _edges_fused(ppa: PPA, config: EdgesConfig, src: str, dst: str, b: str, c: str,
                 r2: str, r3: str) -> None:
    a = ppa.plane(src)
    east = np.empty_like(a)
    south = np.empty_like(a)
    for direction, out in (("east", east), ("south", south)):
        shift_analog(a, direction, ppa.config.analog_boundary, out)
    dy = np.abs(a - south)
    b_val = np.abs(a - east) + dy
    b_val -= np.float32(((config.threshold + 128) % 256) - 128)
    words = bits.pack(b_val > 0)
    width = ppa.config.width
    # movx, sub, abs twice, add, sub: 18 buses; three where/all pairs (two abs, one binarise)
    counts = {"bus": 18, "where": 3, "all": 3, "digital": 1}
    if config.remove_isolated:
        neighbours = _neighbour_or(words, width, False)
        words &= neighbours
        ppa.store_digital_words(r2, neighbours)
        counts.update(dnews=1, digital=2)
    if config.clear_border:
        zero = np.zeros_like(words)
        border = _neighbour_or(zero, width, True)
        words &= ~border
        ppa.store_digital_words(r3, zero)
        ppa.store_digital_words(r2, border)
        counts.update(set=1, dnews=counts.get("dnews", 0) + 1, digital=counts["digital"] + 1)
    ppa.store_digital_words(dst, words)
    ppa.store_analog(b, b_val)
    ppa.store_analog(c, dy)
    for name, n in counts.items():
        ppa.counter.add(name, n)


def edges_reference(image: np.ndarray, config: EdgesConfig = EdgesConfig(), *,
                    boundary: float = 0.0) -> np.ndarray:
    """Independent reference with numpy and scipy.ndimage: bool (H, W) edges of ``image``
    (float, LSB), for tests."""
    from scipy import ndimage

    a = np.asarray(image, np.float32)
    padded = np.pad(a, ((0, 1), (0, 1)), constant_values=boundary)
    dx = np.abs(a - padded[:-1, 1:])
    dy = np.abs(a - padded[1:, :-1])
    out = (dx + dy) - np.float32(config.threshold) > 0
    if config.remove_isolated:
        cross = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]])
        out &= ndimage.convolve(out.astype(np.int32), cross, mode="constant", cval=0) > 0
    if config.clear_border:
        out[[0, -1], :] = False
        out[:, [0, -1]] = False
    return out
