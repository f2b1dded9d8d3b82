"""The conventional version of the proximity features: OpenCV/NumPy on whole images, no PPA.

This is the code a user without a pixel processor array would write (the paper ran it on a
Raspberry Pi 4 with OpenCV at ~30 ms per 320 x 240 frame). Stage by stage it computes what the
on-sensor pipeline (:mod:`focalnav.systems.proximity.features`) computes, with the same definitions, so
at PPA error level 0 the two give the same 40 values:

- HDR: the same exposures folded shortest first by halving, on float32 images;
- egomotion: exhaustive SAD search of integer shifts over the same central region
  (``cv2.absdiff``), same tie-breaking;
- FAST-16: the 16-sample 5 x 5 perimeter test on shifted copies of the image;
- static/dynamic corners: the previous corner image shifted and dilated (``cv2.dilate``,
  4-connected), counts per receptive field;
- motion parallax: ``cv2.absdiff`` > t, then per field alternating one-sided ``cv2.erode``
  steps until the field is empty;
- band-pass: ``cv2.GaussianBlur`` 3 x 3 (the chip's [1, 2, 1] / 4 blur) repeated, DoG,
  threshold, inversion, ``cv2.erode`` / ``cv2.dilate`` opening and closing, fill rate.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from focalnav.core.errors import InputError
from focalnav.ppa.kernels.bandpass import _morphology_plan
from focalnav.ppa.kernels.erosion import grid_windows
from focalnav.ppa.kernels.fast import fast16_reference
from focalnav.systems.proximity.features import ProximityFeatureConfig

_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)
# Algorithm 1's one-sided erosions: keep a pixel if it and its south and west (even steps) /
# north and east (odd steps) neighbours are set
_SOUTH_WEST = np.array([[0, 0, 0], [1, 1, 0], [0, 1, 0]], np.uint8)
_NORTH_EAST = np.array([[0, 1, 0], [0, 1, 1], [0, 0, 0]], np.uint8)
ADC_MAX = 127.0


def hdr(irradiance: np.ndarray, exposures: Sequence[float]) -> np.ndarray:
    """The HDR image (LSB, 0..127): captures at each exposure folded shortest first."""
    caps = [np.clip(np.float32(127.0 * e) * irradiance.astype(np.float32), 0, 127) for e in sorted(exposures)]
    out = caps[0]
    for cap in caps[1:]:
        out = (out + cap) * np.float32(0.5)
    return out


def global_shift(current: np.ndarray, previous: np.ndarray, config: ProximityFeatureConfig) -> np.ndarray:
    """(dx, dy): the shift of ``previous`` minimising the SAD to ``current`` in the region."""
    ego = config.egomotion
    h, w = current.shape
    m = ego.margin
    target = current[m:h - m, m:w - m]
    best = None
    for dy in range(-ego.max_shift_y, ego.max_shift_y + 1):
        for dx in range(-ego.max_shift_x, ego.max_shift_x + 1):
            moved = previous[m - dy:h - m - dy, m - dx:w - m - dx]
            sad = float(np.minimum(cv2.absdiff(target, moved), ADC_MAX).sum(dtype=np.float64))
            key = (sad, abs(dx) + abs(dy), abs(dy), dy < 0, abs(dy), dx < 0, abs(dx), dx, dy)
            if best is None or key < best:
                best = key
    return np.array(best[-2:], np.int64)


def _shift_mask(mask: np.ndarray, dx: int, dy: int) -> np.ndarray:
    h, w = mask.shape
    out = np.zeros_like(mask)
    rs, rd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    cs, cd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[rd, cd] = mask[rs, cs]
    return out


def _erosion_steps(window: np.ndarray) -> int:
    steps = 0
    region = window
    while region.any():
        kernel = _SOUTH_WEST if steps % 2 == 0 else _NORTH_EAST
        region = cv2.erode(region, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        steps += 1
    return steps


def uniform_mask(image: np.ndarray, config: ProximityFeatureConfig) -> np.ndarray:
    """The band-pass stage's uniform-area mask (uint8 0/1)."""
    bp = config.bandpass

    def blur(x: np.ndarray, times: int) -> np.ndarray:
        for _ in range(times):
            x = cv2.GaussianBlur(x, (3, 3), 0, borderType=cv2.BORDER_REPLICATE)
        return x

    dog = cv2.absdiff(blur(image, bp.strong_blur), blur(image, bp.weak_blur))
    mask = (dog - np.float32(bp.threshold) <= 0).astype(np.uint8)  # not feature-rich
    for op, boundary in _morphology_plan(bp):
        if op == "erode":
            mask = cv2.erode(mask, _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=int(boundary))
        else:
            mask = cv2.dilate(mask, _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=int(boundary))
    return mask


def baseline_features(frames: Sequence[np.ndarray], *, config: ProximityFeatureConfig | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The 40 features of each frame (linear irradiance (H, W)) the conventional way.

    Returns
    -------
    vectors : ndarray (T, 40), float32, in :mod:`focalnav.systems.proximity.features`'s order
    egomotion : ndarray (T, 2), int64
    """
    cfg = config or ProximityFeatureConfig()
    frames = [np.asarray(f, np.float32) for f in frames]
    if not frames:
        raise InputError("no frames given")
    if len({f.shape for f in frames}) != 1 or frames[0].ndim != 2:
        raise InputError("frames must be 2-D and of one size")
    h, w = frames[0].shape
    windows = grid_windows(h, w, cfg.grid_rows, cfg.grid_cols)
    vectors, egos = [], []
    previous = None
    prev_corners = None
    for frame in frames:
        image = hdr(frame, cfg.hdr_exposures)
        prev_image = image if previous is None else previous
        shift = global_shift(image, prev_image, cfg)
        corners = fast16_reference(image, cfg.fast)
        if prev_corners is None:
            prev_corners = corners
        mask = _shift_mask(prev_corners, int(shift[0]), int(shift[1])).astype(np.uint8)
        if cfg.corner_dilate_steps:
            mask = cv2.dilate(mask, _CROSS, iterations=cfg.corner_dilate_steps,
                              borderType=cv2.BORDER_CONSTANT, borderValue=0)
        static = corners & mask.astype(bool)
        dynamic = corners & ~mask.astype(bool)
        moving = (cv2.absdiff(image, prev_image) - np.float32(cfg.parallax_threshold) > 0).astype(np.uint8)
        uniform = uniform_mask(image, cfg)
        row = np.empty(4 * len(windows), np.float32)
        n = len(windows)
        for k, (r0, c0, r1, c1) in enumerate(windows):
            cell = (slice(r0, r1 + 1), slice(c0, c1 + 1))
            row[k] = _erosion_steps(moving[cell])
            row[n + k] = float(uniform[cell].mean())
            row[2 * n + k] = np.count_nonzero(static[cell])
            row[3 * n + k] = np.count_nonzero(dynamic[cell])
        vectors.append(row)
        egos.append(shift)
        previous, prev_corners = image, corners
    return np.stack(vectors), np.stack(egos)
