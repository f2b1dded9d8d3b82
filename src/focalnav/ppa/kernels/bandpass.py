"""Spatial band-pass: uniform (low-texture) areas of the image, proximity paper Fig. 4.

A DoG-like high-pass ``|Blur(strong) - Blur(weak)|`` (the paper: ``|Blur(3) - Blur(0)|``,
three blur instructions against the unblurred image) is binarised into feature-rich
(``> threshold``) and uniform PEs; the mask is inverted (uniform = 1), opened (removes thin
uniform specks such as the zero crossings inside textures) and smoothed. The fill rate of the
flagged (uniform) PEs per receptive field is the feature (:func:`uniform_fill_rates`).

Program (``src`` analog, read only; analog temporaries ``B``, ``C``; digital ``dst`` and one
digital temporary ``dtmp``):

1. ``B = blur(src, strong)`` (``strong`` blur instructions); with ``weak > 0`` also
   ``C = blur(src, weak)``, else the unblurred ``src`` is used directly;
2. ``B = B - C`` (or ``B - src``), ``B = |B|``, ``B = B - IN(threshold)``;
3. ``dst = B > 0`` (1-bit ADC: feature-rich), ``dst = NOT dst`` (inversion: uniform);
4. opening: ``opening_steps`` 4-connected erosions then as many dilations of ``dst``;
5. smoothing (our choice, the paper does not say which): a closing of ``smoothing`` steps
   (dilations then erosions), which fills feature-rich specks of a few PEs inside uniform
   areas; opening followed by closing is the classic morphological smoothing filter.

Border semantics (the chip's ``erode``/``dilate`` boundary flags): erosions treat PEs beyond
the array as set (uniform), so a uniform area touching the image edge is not eaten from the
edge; dilations treat them as clear. Both operations stay anti-extensive / extensive, so the
opening never adds and the closing never removes PEs.

Afterwards: ``B = |DoG| - threshold``, ``C = Blur(weak)`` (only when ``weak > 0``), ``dst`` the
uniform mask, ``dtmp`` the last morphological step's neighbour read, FLAG set everywhere,
``NEWS`` unspecified; ``src`` is kept. At error level 0 with FLAG set everywhere the program
runs as fused array code with identical registers (except NEWS) and instruction counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import DIRECTIONS, PPA
from focalnav.ppa.kernels.windows import window_fill_rates

BLUR_VARIANCE = 0.5
"""Variance (PE^2, per axis) of one chip blur, the [1, 2, 1] / 4 filter."""


@dataclass(frozen=True)
class BandpassConfig:
    """Parameters of :func:`uniform_areas`."""

    strong_blur: int = param(3, "blur instructions of the strong low-pass (paper: Blur(3))", ge=1, le=32)
    weak_blur: int = param(0, "blur instructions of the weak low-pass (paper: Blur(0), the image itself)", ge=0, le=31)
    threshold: int = param(4, "|DoG| above which a PE is feature-rich (LSB of the 0..127 HDR image; our "
                              "choice: level-3 chip noise moves receptive-field fill rates by < 0.05, while "
                              "grass and gravel textures stay < 5 % uniform)", ge=0, le=127)
    opening_steps: int = param(2, "4-connected erosion/dilation steps of the opening of the uniform mask "
                                  "(our choice: removes uniform specks up to 4 PE wide)", ge=0, le=32)
    smoothing: int = param(1, "steps of the closing applied after the opening (our choice: fills feature-rich "
                              "specks up to 2 PE wide inside uniform areas)", ge=0, le=32)

    def __post_init__(self) -> None:
        validate(self)
        if self.weak_blur >= self.strong_blur:
            raise ConfigError(f"weak_blur: {self.weak_blur} must be < strong_blur ({self.strong_blur})")


def _morphology_plan(config: BandpassConfig) -> list[tuple[str, bool]]:
    """The morphological steps in order: ("erode" | "dilate", boundary)."""
    n, s = config.opening_steps, config.smoothing
    return ([("erode", True)] * n + [("dilate", False)] * n
            + [("dilate", False)] * s + [("erode", True)] * s)


def uniform_areas(ppa: PPA, config: BandpassConfig = BandpassConfig(), *, src: str = "A",
                  dst: str = "R10", tmp: tuple[str, str] = ("B", "C"), dtmp: str = "R11") -> None:
    """Flag the uniform areas of analog ``src`` in digital ``dst`` (1 = uniform).

    Parameters
    ----------
    ppa : PPA
        The chip (or batch of chips).
    config : BandpassConfig
        Blur strengths, threshold and morphology.
    src : str
        Analog image (read only), LSB of the 0..127 half-range capture.
    dst : str
        Digital result: the uniform-area mask after inversion, opening and smoothing.
    tmp : (str, str)
        Analog temporaries (the DoG; the weak blur when ``weak_blur > 0``), not ``src``.
    dtmp : str
        Digital temporary of the morphology, distinct from ``dst``.
    """
    b, c = tmp
    if src in tmp or b == c:
        raise InputError(f"uniform_areas needs two distinct analog temporaries other than src, got {tmp!r}")
    if dtmp == dst:
        raise InputError("uniform_areas needs a digital temporary distinct from dst")
    for name in (dst, dtmp):
        if name not in ppa.words or name == "FLAG":
            raise InputError(f"uniform_areas needs digital registers R0-R12, got {name!r}")
    if ppa.fused_exact and ppa.flag_all:
        _uniform_fused(ppa, config, src, dst, b, c, dtmp)
        return
    ppa.blur(b, src, config.strong_blur)
    if config.weak_blur:
        ppa.blur(c, src, config.weak_blur)
        ppa.sub(b, b, c)
    else:
        ppa.sub(b, b, src)
    ppa.abs(b, b)
    ppa.set_in(config.threshold)
    ppa.sub(b, b, "IN")
    ppa.binarise(dst, b)
    ppa.NOT(dst, dst)
    for op, boundary in _morphology_plan(config):
        if op == "erode":
            ppa.erode(dst, dst, steps=1, tmp=dtmp, boundary=boundary)
        else:
            ppa.dilate(dst, dst, steps=1, tmp=dtmp, boundary=boundary)


def _blur_planes(x: np.ndarray, times: int) -> np.ndarray:
    """``times`` chip blurs of a (B, H, W) float32 stack (the chip's own filter call)."""
    current = x
    for _ in range(times):
        out = np.empty_like(x)
        for k in range(x.shape[0]):
            cv2.GaussianBlur(current[k], (3, 3), 0, dst=out[k], borderType=cv2.BORDER_REPLICATE)
        current = out
    return current


def _uniform_fused(ppa: PPA, config: BandpassConfig, src: str, dst: str, b: str, c: str,
                   dtmp: str) -> None:
    a = ppa.plane(src)
    strong = _blur_planes(a, config.strong_blur)
    counts = {"blur": config.strong_blur, "bus": 2 + 3 + 2, "where": 2, "all": 2, "digital": 2}
    if config.weak_blur:
        weak = _blur_planes(a, config.weak_blur)
        counts["blur"] += config.weak_blur
        ppa.store_analog(c, weak)
    else:
        weak = a
    dog = np.subtract(strong, weak, out=strong)
    np.abs(dog, out=dog)
    dog -= np.float32(config.threshold)  # 0..127 is IN's range: no wrap
    width = ppa.config.width
    words = bits.pack(dog > 0)
    np.invert(words, out=words)
    words[..., -1, :] &= bits.tail_mask(width)
    t = None
    for op, boundary in _morphology_plan(config):
        if op == "erode":  # NOT(t, x); dnews(t, t, not boundary); AND_NOT(x, x, t)
            t = np.invert(words)
            t[..., -1, :] &= bits.tail_mask(width)
            t = bits.neighbour_or(t, width, DIRECTIONS, not boundary)
            words &= ~t
            counts["digital"] += 2
        else:  # dnews(t, x, boundary); OR(x, x, t)
            t = bits.neighbour_or(words, width, DIRECTIONS, boundary)
            words |= t
            counts["digital"] += 1
        counts["dnews"] = counts.get("dnews", 0) + 1
    ppa.store_analog(b, dog)
    ppa.store_digital_words(dst, words)
    if t is not None:
        ppa.store_digital_words(dtmp, t)
    for name, n in counts.items():
        ppa.counter.add(name, n)


def uniform_fill_rates(ppa: PPA, windows: Sequence[Sequence[int]], *, src: str = "R10",
                       tmp: str = "R11") -> np.ndarray:
    """Fill rate of the uniform mask ``src`` per window: (n,) or (B, n) float64 (a rectangle
    load, an AND and a global count per window; see
    :func:`~focalnav.ppa.kernels.windows.window_fill_rates`)."""
    return window_fill_rates(ppa, src, windows, tmp=tmp)


# ---------------------------------------------------------------- references
def _cross() -> np.ndarray:
    return np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)


def _postprocess(feature_rich: np.ndarray, config: BandpassConfig) -> np.ndarray:
    from scipy import ndimage

    mask = ~feature_rich
    for op, boundary in _morphology_plan(config):
        if op == "erode":
            mask = ndimage.binary_erosion(mask, structure=_cross(), border_value=int(boundary))
        else:
            mask = ndimage.binary_dilation(mask, structure=_cross(), border_value=int(boundary))
    return mask


def uniform_areas_reference(image: np.ndarray, config: BandpassConfig = BandpassConfig()) -> np.ndarray:
    """Independent reference of :func:`uniform_areas` with scipy.ndimage: bool (H, W) uniform
    mask of ``image`` (float, LSB). The chip blur is ``correlate1d`` with [1, 2, 1] / 4 along
    both axes, edge replicated (``mode="nearest"``); the morphology uses explicit 4-connected
    structures with the chip's border values (erosion 1, dilation 0)."""
    from scipy import ndimage

    a = np.asarray(image, np.float32)
    if a.ndim != 2:
        raise InputError(f"image must be 2-D (H, W), got shape {a.shape}")
    kernel = np.array([0.25, 0.5, 0.25])

    def blur(x: np.ndarray, times: int) -> np.ndarray:
        for _ in range(times):
            x = ndimage.correlate1d(x, kernel, axis=0, mode="nearest")
            x = ndimage.correlate1d(x, kernel, axis=1, mode="nearest")
        return x

    dog = np.abs(blur(a, config.strong_blur) - blur(a, config.weak_blur))
    return _postprocess(dog - np.float32(config.threshold) > 0, config)


def gaussian_sigma(blurs: int) -> float:
    """Sigma (PE) of the Gaussian with the variance of ``blurs`` chip blurs: sqrt(blurs / 2)."""
    return float(np.sqrt(blurs * BLUR_VARIANCE))


def uniform_areas_gaussian(image: np.ndarray, config: BandpassConfig = BandpassConfig()) -> np.ndarray:
    """The same uniform mask with a true Gaussian DoG (scipy.ndimage.gaussian_filter, sigma
    matched to the variance of the chip blurs, edges replicated), for checking that the
    chip's blur is "similar enough" to a Gaussian: bool (H, W)."""
    from scipy import ndimage

    a = np.asarray(image, np.float64)
    if a.ndim != 2:
        raise InputError(f"image must be 2-D (H, W), got shape {a.shape}")

    def smooth(blurs: int) -> np.ndarray:
        if blurs == 0:
            return a
        return ndimage.gaussian_filter(a, gaussian_sigma(blurs), mode="nearest")

    dog = np.abs(smooth(config.strong_blur) - smooth(config.weak_blur))
    return _postprocess(dog > config.threshold, config)
