"""Optic-flow nearness for the optic-flow balance baseline of the avoidance experiment.

A conventional camera pipeline a user might try instead of the PPA networks: dense optic flow
(OpenCV Farneback) between consecutive forward frames, downsampled to ``size`` x ``size``,
de-rotated with the gyro's yaw rate, turned into translational *nearness* (speed / distance,
1/s) in three image regions:

- left and right bands (normalised image x in -/+ [0.15, 0.6]): horizontal flow over x, since
  for forward motion at speed v a point at depth Z moves with u = x v / Z;
- centre window (|x|, |y| < 0.25, radius > 0.04): radial flow over radius (the expansion),
  whose inverse is the time to contact.

De-rotation: a yaw rate r (rad/s, + left about body z up) moves every point of a forward
camera (OpenCV frame: x right, y down, z forward) by u = r (1 + x^2), v = r x y (normalised
image units per second); both are subtracted.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError


@dataclass(frozen=True)
class FlowNearness:
    """Translational nearness (1/s: speed over distance) in three regions, and the flow field.

    Attributes
    ----------
    nearness : ndarray (3,), float64, 1/s, (left, centre, right); 0 where no flow was found
    flow : ndarray (size, size, 2), float32, de-rotated flow in normalised image units per
        second (x right, y down)
    """

    nearness: np.ndarray
    flow: np.ndarray


def _to_u8(image: np.ndarray, size: int) -> np.ndarray:
    img = cv2.resize(np.asarray(image, dtype=np.float32), (size, size), interpolation=cv2.INTER_AREA)
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def flow_nearness(prev: np.ndarray, cur: np.ndarray, *, dt: float, yaw_rate: float, fov_deg: float,
                  size: int = 64) -> FlowNearness:
    """Nearness of the left, centre and right regions from two consecutive frames.

    Parameters
    ----------
    prev, cur : ndarray (H, W), float, irradiance about 0..1 (the PPA camera's image)
    dt : float, s, time between the frames (> 0)
    yaw_rate : float, rad/s, the gyro's yaw rate (+ left)
    fov_deg : float, horizontal field of view of the camera (square pixels)
    size : int, side of the downsampled image the flow is computed on (>= 16)
    """
    prev = check_real_array(prev, "prev", ndim=2)
    cur = check_real_array(cur, "cur", ndim=2)
    if prev.shape != cur.shape:
        raise InputError(f"prev and cur must have one shape, got {prev.shape} and {cur.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
    if not (isinstance(size, int) and size >= 16):
        raise InputError(f"size must be an integer >= 16, got {size!r}")
    a, b = _to_u8(prev, size), _to_u8(cur, size)
    flow_px = cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 2, 9, 3, 5, 1.1, 0)
    h, w = prev.shape
    # focal length in the downsampled image (px); pixel centres in normalised coordinates
    f = (size / 2.0) / np.tan(np.deg2rad(fov_deg) / 2.0)
    c = (np.arange(size) + 0.5 - size / 2.0) / f
    x, y = np.meshgrid(c, c * (h / w))
    u = flow_px[..., 0] / f / dt - yaw_rate * (1.0 + x * x)
    v = flow_px[..., 1] / f / dt - yaw_rate * x * y
    flow = np.stack([u, v], axis=-1).astype(np.float32)
    ax = np.abs(x)
    band = (ax > 0.15) & (ax < 0.6)
    left, right = band & (x < 0), band & (x > 0)
    r2 = x * x + y * y
    centre = (ax < 0.25) & (np.abs(y) < 0.25) & (r2 > 0.04 ** 2)
    side_n = u / np.where(x == 0, 1.0, x)
    radial_n = (u * x + v * y) / np.where(r2 == 0, 1.0, r2)

    def med(values: np.ndarray, sel: np.ndarray) -> float:
        vals = values[sel]
        return float(max(0.0, np.median(vals))) if vals.size else 0.0

    nearness = np.array([med(side_n, left), med(radial_n, centre), med(side_n, right)])
    return FlowNearness(nearness=nearness, flow=flow)


__all__ = ["FlowNearness", "flow_nearness"]
