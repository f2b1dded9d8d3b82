"""Laser system, one frame: the two dots detected (:mod:`focalnav.systems.laser.detect`) and each
ranged with a :class:`~focalnav.systems.laser.calibration.Calibration`; reading a colour image.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.systems.laser.calibration import Calibration, RangeEstimate
from focalnav.systems.laser.detect import (
    DotDetection,
    RobustDetectorConfig,
    detect_dots,
    detect_robust,
)


@dataclass(frozen=True)
class LaserFrame:
    """Detection and ranging of one frame.

    Attributes
    ----------
    detection : DotDetection
    left, right : RangeEstimate
    """

    detection: DotDetection
    left: RangeEstimate
    right: RangeEstimate


def range_frame(rgb: Any, calibration: Calibration, *, detector: str = "faithful",
                robust: RobustDetectorConfig | None = None) -> LaserFrame:
    """Detect the two dots in ``rgb`` (H, W, 3) uint8 and range each with ``calibration``."""
    if detector == "robust":
        det = detect_robust(rgb, config=robust)
    else:
        det = detect_dots(rgb, detector)
    pl, pr = det.positions
    return LaserFrame(det, calibration.estimate(pl), calibration.estimate(pr))


def read_rgb(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a colour image (PNG/JPEG via Pillow, or an (H, W, 3) uint8 .npy) as (H, W, 3)
    uint8; raises InputError naming the file for a missing, corrupt or grey image."""
    from focalnav.core.imageio import IMAGE_SUFFIXES, _load_npy, _load_pillow

    path = Path(path)
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(f"{path}: unsupported image type {path.suffix or '(no suffix)'!r}"
                         f" (supported: {', '.join(IMAGE_SUFFIXES)})")
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    arr = _load_npy(path) if path.suffix.lower() == ".npy" else _load_pillow(path)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InputError(f"{path}: expected a colour image (H, W, 3), got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise InputError(f"{path}: expected 8-bit colour, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr[..., :3])


__all__ = ["LaserFrame", "range_frame", "read_rgb"]
