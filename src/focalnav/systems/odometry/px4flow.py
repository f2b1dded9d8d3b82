"""A PX4FLOW-style optical-flow sensor (the open firmware's block matching; REFERENCE.md 4).

Per frame pair: a 64 x 64 grey image (``binning`` x ``binning`` binned from the central
``64 binning`` square of the frame), 25 blocks of 8 x 8 PE on a 5 x 5 grid, an integer SAD
search of +-``search`` px for each block of the previous image in the current one, half-pixel
refinement over the 8 half-pixel neighbours (bilinear averages), a block counting only if its
gradient sum (|dx| + |dy| over the block, 8-bit grey) is at least ``feature_threshold``; the
flow is the mean over valid blocks, zero when at most ``min_valid`` blocks are valid; quality
``valid * 255 / 25``. Gyro compensation (``x += rate_y dt f``, ``y -= rate_x dt f``) removes the
image motion of the camera's own rotation, with the rates in camera axes.

Sign: ``flow_px`` is the motion of the image content from the previous to the current image,
(col, row) in pixels of the 64 x 64 image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError


@dataclass(frozen=True)
class PX4FlowConfig:
    """Parameters of :class:`PX4Flow` (firmware defaults where REFERENCE.md gives them)."""

    image_size: int = param(64, "side of the flow image (px)", ge=24, le=512)
    binning: int = param(1, "binning of the input frame (the real sensor bins 4 x 4)", ge=1, le=8)
    block: int = param(8, "block side (px)", ge=2, le=32)
    grid: int = param(5, "blocks per side of the grid", ge=1, le=16)
    search: int = param(8, "integer search range +- (px)", ge=1, le=32)
    feature_threshold: float = param(40.0, "minimum gradient sum of a block (8-bit grey)", ge=0)
    min_valid: int = param(10, "flow is zero when at most this many blocks are valid", ge=0)
    half_pixel: bool = param(True, "half-pixel refinement")
    gyro_compensation: bool = param(True, "subtract the rotation-induced flow from the gyro")

    def __post_init__(self) -> None:
        validate(self)
        if self.image_size < self.block + 2 * self.search + 2:
            raise ConfigError(f"image_size: {self.image_size} is too small for block {self.block} "
                              f"and search {self.search}")

    @property
    def starts(self) -> np.ndarray:
        """Top-left offsets (px) of the blocks along one axis."""
        lo = self.search + 1
        hi = self.image_size - self.block - self.search - 1
        return np.round(np.linspace(lo, hi, self.grid)).astype(int)


@dataclass(frozen=True)
class FlowReading:
    """flow_px : (2,) float64 content motion (col, row) px of the flow image; quality : 0..255;
    valid_blocks : int."""

    flow_px: np.ndarray
    quality: int
    valid_blocks: int


class PX4Flow:
    """PX4FLOW-style flow: ``reset()``, then ``step(frame, gyro_cam, dt)`` per frame.

    ``focal_px`` is the focal length of the flow image (px), for the gyro compensation.
    """

    def __init__(self, config: PX4FlowConfig | None = None, *, focal_px: float) -> None:
        self.config = config or PX4FlowConfig()
        if not (math.isfinite(focal_px) and focal_px > 0):
            raise ConfigError(f"focal_px must be > 0, got {focal_px}")
        self.focal_px = float(focal_px)
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None

    def _image(self, frame: np.ndarray) -> np.ndarray:
        cfg = self.config
        img = check_real_array(frame, "frame", ndim=2).astype(np.float32)
        side = cfg.image_size * cfg.binning
        h, w = img.shape
        if h < side or w < side:
            raise InputError(f"frame of {h} x {w} px is smaller than the {side} x {side} px the flow image needs")
        r0, c0 = (h - side) // 2, (w - side) // 2
        crop = img[r0:r0 + side, c0:c0 + side]
        if cfg.binning > 1:
            crop = crop.reshape(cfg.image_size, cfg.binning, cfg.image_size, cfg.binning).mean(axis=(1, 3))
        return np.round(crop).astype(np.int16)

    def step(self, frame: np.ndarray, gyro_cam: np.ndarray | None = None, dt: float = 0.0) -> FlowReading:
        """Flow from the previous frame to ``frame`` (grey 0..255 (H, W)); ``gyro_cam`` (3,)
        rad/s in camera axes and ``dt`` s for the compensation. The first frame reads 0."""
        img = self._image(frame)
        prev, self._prev = self._prev, img
        if prev is None:
            return FlowReading(np.zeros(2), 0, 0)
        flow, valid = block_flow(prev, img, self.config)
        cfg = self.config
        if valid <= cfg.min_valid:
            flow = np.zeros(2)
        if cfg.gyro_compensation and gyro_cam is not None and dt > 0:
            g = check_real_array(gyro_cam, "gyro", shape=(3,))
            flow = flow + np.array([g[1] * dt * self.focal_px, -g[0] * dt * self.focal_px])
        return FlowReading(flow, round(valid * 255 / (cfg.grid * cfg.grid)), valid)


def block_flow(prev: np.ndarray, cur: np.ndarray, config: PX4FlowConfig) -> tuple[np.ndarray, int]:
    """Mean block displacement (col, row) px from ``prev`` to ``cur`` (int16 images) over the
    valid blocks, and their number. Ties of the SAD go to the first offset in row-major order
    (dy, then dx, from -search); half-pixel steps only replace a strictly smaller SAD."""
    cfg = config
    b, s = cfg.block, cfg.search
    starts = cfg.starts
    rr, cc = np.meshgrid(starts, starts, indexing="ij")
    rr, cc = rr.ravel(), cc.ravel()
    blocks = np.stack([prev[r:r + b, c:c + b] for r, c in zip(rr, cc, strict=True)])  # (n, b, b)
    grad = (np.abs(np.diff(blocks, axis=2)).sum(axis=(1, 2)) + np.abs(np.diff(blocks, axis=1)).sum(axis=(1, 2)))
    valid = np.flatnonzero(grad >= cfg.feature_threshold)
    if valid.size == 0:
        return np.zeros(2), 0
    rr, cc, blocks = rr[valid], cc[valid], blocks[valid]
    win = sliding_window_view(cur, (b, b))  # (H-b+1, W-b+1, b, b)
    offs = np.arange(-s, s + 1)
    cand = win[(rr[:, None] + offs)[:, :, None], (cc[:, None] + offs)[:, None, :]]  # (n, 2s+1, 2s+1, b, b)
    sad = np.abs(cand - blocks[:, None, None]).sum(axis=(3, 4))
    best = sad.reshape(len(valid), -1).argmin(axis=1)
    i, j = np.divmod(best, 2 * s + 1)
    dy, dx = offs[i].astype(float), offs[j].astype(float)
    if cfg.half_pixel:
        hy, hx = _half_pixel(cur, blocks, rr + offs[i], cc + offs[j], sad.reshape(len(valid), -1)[np.arange(len(valid)), best])
        dy, dx = dy + hy, dx + hx
    return np.array([dx.mean(), dy.mean()]), len(valid)


_HALF = [(hy, hx) for hy in (-0.5, 0.0, 0.5) for hx in (-0.5, 0.0, 0.5) if (hy, hx) != (0.0, 0.0)]


def _half_pixel(cur: np.ndarray, blocks: np.ndarray, r: np.ndarray, c: np.ndarray,
                best: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per block, the best of the 8 half-pixel neighbours of the integer match at (r, c) by the
    SAD against bilinear (2- or 4-pixel) averages, if strictly better than ``best``."""
    b = blocks.shape[1]
    h, w = cur.shape
    cf = cur.astype(np.float32)
    pad = np.pad(cf, 1, mode="edge")
    ok = (r >= 1) & (c >= 1) & (r + b + 1 <= h) & (c + b + 1 <= w)
    hy = np.zeros(len(r))
    hx = np.zeros(len(r))
    cur_best = best.astype(np.float64).copy()
    ar = np.arange(b)
    for dy, dx in _HALF:
        # image sampled at (y + dy, x + dx): the mean of the 1, 2 or 4 pixels around it
        ys = {0.0: (0,), 0.5: (0, 1), -0.5: (-1, 0)}[dy]
        xs = {0.0: (0,), 0.5: (0, 1), -0.5: (-1, 0)}[dx]
        acc = sum(pad[1 + oy:1 + oy + h, 1 + ox:1 + ox + w] for oy in ys for ox in xs) / (len(ys) * len(xs))
        patch = acc[(r[:, None] + ar)[:, :, None], (c[:, None] + ar)[:, None, :]]
        sad = np.abs(patch - blocks).sum(axis=(1, 2))
        better = ok & (sad < cur_best)
        cur_best = np.where(better, sad, cur_best)
        hy = np.where(better, dy, hy)
        hx = np.where(better, dx, hx)
    return hy, hx


__all__ = ["FlowReading", "PX4Flow", "PX4FlowConfig", "block_flow"]
