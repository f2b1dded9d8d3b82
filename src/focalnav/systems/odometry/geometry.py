"""Odometry system, the paper's post-processing (equations 1-5) and the scaling f(h): per-frame
image motion of the downward camera -> positions in the world, with the IMU attitude and the
rangefinder height.

Frames and conventions
----------------------
World ENU (x east, y north; the paper uses NED -- only the axis naming differs), body FLU,
camera OpenCV with ``DOWNWARD_CAM2BODY``: image columns run to the body's right, rows to the
body's rear. An image motion ``u = (u_col, u_row)`` px of the ground content corresponds to a
camera displacement ``forward = u_row m``, ``left = u_col m`` with ``m`` metres per pixel.

Post-processing (per frame k, :func:`integrate_track`)
------------------------------------------------------
- eq. (2): ``d_O = m(h) * u``, ``m(h) = h / (W / 2) * tan(F / 2) * f(h)`` with the field of view
  ``F`` (50 deg), ``W = 256`` and the rangefinder height ``h``; ``f(h)`` the fitted scaling;
- eq. (1): the view-centre displacement caused by the attitude change,
  ``omega = (-h (tan theta_k - tan theta_{k-1}), h (tan phi_k - tan phi_{k-1}))`` (forward,
  left; pitch theta positive nose down, roll phi positive right side down);
- eq. (3): ``d_VIO = d_O - omega``; eq. (4): rotation into the world by the IMU yaw; eq. (5):
  the sum, from the known start. By default (``imu_correction="world"``) omega is taken as the
  change of the view-centre offset rotated into the world, which equals eqs. (1), (3) while the
  yaw is constant and stays right during the yaw turns at the corners (the literal form,
  ``"paper"``, mistakes the tilt turning with the body for motion there).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError

FOV_DEG = 50.0
WIDTH_PX = 256


# ---------------------------------------------------------------------------- equations 1-5
def metres_per_pixel(height_m: np.ndarray | float, *, fov_deg: float = FOV_DEG, width_px: int = WIDTH_PX,
                     f_of_h: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """Eq. (2) without the motion: ``h / (W / 2) * tan(F / 2) * f(h)`` (m per px)."""
    h = np.asarray(height_m, float)
    m = h / (width_px / 2) * math.tan(math.radians(fov_deg) / 2)
    return m * (f_of_h(h) if f_of_h is not None else 1.0)


def image_motion_to_body(motion_px: np.ndarray, m_per_px: np.ndarray) -> np.ndarray:
    """Content motion (F, 2) (col, row) px -> camera displacement (F, 2) (forward, left) m."""
    u = np.asarray(motion_px, float)
    m = np.asarray(m_per_px, float)
    return np.stack([u[:, 1] * m, u[:, 0] * m], axis=1)


def rotation_motion(roll: np.ndarray, pitch: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Eq. (1): view-centre displacement (F, 2) (forward, left) m from the attitude change
    since the previous sample (0 for the first)."""
    tr = np.tan(np.asarray(roll, float))
    tp = np.tan(np.asarray(pitch, float))
    h = np.asarray(height_m, float)
    d_tp = np.diff(tp, prepend=tp[:1])
    d_tr = np.diff(tr, prepend=tr[:1])
    return np.stack([-h * d_tp, h * d_tr], axis=1)


def body_to_world(d_body: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Eq. (4): (F, 2) (forward, left) -> (F, 2) (east, north) by the yaw (rad, ENU)."""
    d = np.asarray(d_body, float)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=1)


CORRECTIONS = ("world", "paper", "none")


def integrate_track(motion_px: np.ndarray, rpy: np.ndarray, height_m: np.ndarray, start_xy, *,
                    f_of_h: Callable | None = None, imu_correction: str | bool = "world", fov_deg: float = FOV_DEG,
                    width_px: int = WIDTH_PX, resets: dict[int, np.ndarray] | None = None,
                    axes_yaw: np.ndarray | None = None) -> np.ndarray:
    """Equations (1)-(5): positions (F, 2) (east, north) m from per-frame image motion.

    Parameters
    ----------
    motion_px : (F, 2) content motion since the previous frame (col, row) px
    rpy : (F, 3) IMU roll, pitch, yaw (rad) at each frame
    height_m : (F,) rangefinder height (m)
    start_xy : (2,) position at frame 0 (m)
    f_of_h : the scaling function f(h) (default 1)
    imu_correction : ``"paper"`` (or True): eqs. (1) and (3) literally, the attitude change
        subtracted in the body frame; ``"world"`` (default): the change of the view-centre offset
        ``h (-tan theta, tan phi)`` rotated into the world by the yaw -- the same as eq. (1) while
        the yaw is constant, and still right during the corner yaw turns, where the literal form
        mistakes the tilt turning with the body for motion; ``"none"`` (or False)
    resets : {frame index: (2,) position}: target corrections, the position is set there
    axes_yaw : (F,) rad, the heading of the image axes each increment is measured in: for the
        key-frame VO the key-frame's heading (:func:`key_headings`), since its motion is the
        change of the transform to the key-frame; default the current yaw ``rpy[:, 2]`` (right
        for frame-to-frame sensors)
    """
    corr = {True: "paper", False: "none"}.get(imu_correction, imu_correction)
    if corr not in CORRECTIONS:
        raise ConfigError(f"imu_correction must be one of {', '.join(CORRECTIONS)}, got {imu_correction!r}")
    u = check_real_array(motion_px, "motion_px", ndim=2)
    n = len(u)
    rpy = check_real_array(rpy, "rpy", shape=(n, 3))
    h = check_real_array(height_m, "height_m", shape=(n,))
    if (h <= 0).any():
        raise InputError("height_m: heights must be > 0 m")
    axes = rpy[:, 2] if axes_yaw is None else check_real_array(axes_yaw, "axes_yaw", shape=(n,))
    d = image_motion_to_body(u, metres_per_pixel(h, fov_deg=fov_deg, width_px=width_px, f_of_h=f_of_h))
    if corr == "world":
        # the view-centre offset in the world, differenced: exact when the yaw changes too
        off = body_to_world(np.stack([-h * np.tan(rpy[:, 1]), h * np.tan(rpy[:, 0])], axis=1), rpy[:, 2])
        dw = body_to_world(d, axes) - np.diff(off, axis=0, prepend=off[:1])
    elif corr == "paper":
        d = d - rotation_motion(rpy[:, 0], rpy[:, 1], h)
        dw = body_to_world(d, axes)
    else:
        dw = body_to_world(d, axes)
    dw[0] = 0.0
    pos = np.asarray(start_xy, float) + np.cumsum(dw, axis=0)
    if resets:
        offset = np.zeros(2)
        out = np.empty_like(pos)
        for k in range(n):
            if k in resets:
                offset = np.asarray(resets[k], float) - pos[k]
            out[k] = pos[k] + offset
        pos = out
    return pos


# ---------------------------------------------------------------------------- key-frame headings
#: The chip's rotation is clockwise on the image (rows down, columns to the body's right: the view
#: from above with the nose up), so a left (ENU-positive) yaw shows as a negative rotation.
CHIP_ROTATION_SIGN = -1.0


def key_frame_index(new_key: np.ndarray) -> np.ndarray:
    """(F,) int: the key-frame each frame was aligned with -- the last ``j < k`` with
    ``new_key[j]`` (frame 0, the first key-frame, for itself)."""
    nk = np.asarray(new_key, bool).copy()
    if nk.ndim != 1 or not len(nk):
        raise InputError("new_key must be a non-empty 1-D array of flags")
    nk[0] = True
    idx = np.where(nk, np.arange(len(nk)), 0)
    last = np.maximum.accumulate(idx)  # last key at or before k
    out = np.empty(len(nk), int)
    out[0] = 0
    out[1:] = last[:-1]  # the key in use when frame k arrived: at or before k - 1
    return out


def _wrap(a):
    return (np.asarray(a, float) + math.pi) % (2 * math.pi) - math.pi


def key_headings(new_key: np.ndarray, rotation_rad: np.ndarray, *, imu_yaw: np.ndarray | None = None,
                 start_yaw: float = 0.0, rotation_step: float = 1.0 / 128.0,
                 imu_yaw_std_rad: float = math.radians(0.5)) -> tuple[np.ndarray, np.ndarray]:
    """Headings (rad, ENU) from the chip's own rotation, fused with the IMU yaw when given.

    Each new key-frame's heading is the previous key-frame's plus the chip's rotation of that
    frame against it (``CHIP_ROTATION_SIGN * rotation_rad``); with ``imu_yaw`` a scalar Kalman
    filter over the key-frames fuses it with the IMU: the chained rotation a random walk of the
    rotation step's quantisation variance (``step^2 / 12`` per key-frame), the IMU yaw a
    measurement of std ``imu_yaw_std_rad``.

    Parameters
    ----------
    new_key : (F,) bool, the frame became a key-frame; rotation_rad : (F,) rad, the chip's
        rotation of each frame against the key-frame it was aligned with
    imu_yaw : (F,) rad or None; start_yaw : heading of frame 0 without an IMU

    Returns
    -------
    axes_yaw : (F,) the heading of the key-frame each frame's motion is measured in
    frame_yaw : (F,) each frame's own heading (its key-frame's, less its rotation against it)
    """
    rot = check_real_array(rotation_rad, "rotation_rad", ndim=1)
    n = len(rot)
    nk = np.asarray(new_key, bool)
    if nk.shape != (n,):
        raise InputError(f"new_key has shape {nk.shape}, rotation_rad {rot.shape}")
    kidx = key_frame_index(nk)
    imu = None if imu_yaw is None else np.unwrap(check_real_array(imu_yaw, "imu_yaw", shape=(n,)))
    q = rotation_step ** 2 / 12.0
    r = float(imu_yaw_std_rad) ** 2
    head = np.zeros(n)
    head[0] = imu[0] if imu is not None else float(start_yaw)
    var = r if imu is not None else 0.0
    for j in np.flatnonzero(nk[1:]) + 1:
        pred = head[kidx[j]] + CHIP_ROTATION_SIGN * rot[j]
        var += q
        if imu is not None:
            gain = var / (var + r) if var + r > 0 else 1.0
            pred = pred + gain * float(_wrap(imu[j] - pred))
            var *= 1.0 - gain
        head[j] = pred
    axes = head[kidx]
    frame = np.where(nk, head, axes + CHIP_ROTATION_SIGN * rot)
    frame[0] = head[0]
    return axes, frame


# ---------------------------------------------------------------------------- f(h)
@dataclass(frozen=True)
class ScaleFunction:
    """The height-dependent scaling f(h): a polynomial (``numpy.polyval`` coefficients) fitted
    to per-height scale factors. Outside the fitted heights it is held at the end values."""

    coeffs: tuple[float, ...]
    heights: tuple[float, ...]
    scales: tuple[float, ...]

    def __call__(self, h: np.ndarray) -> np.ndarray:
        hh = np.clip(np.asarray(h, float), min(self.heights), max(self.heights))
        return np.polyval(self.coeffs, hh)

    @classmethod
    def fit(cls, heights: Sequence[float], scales: Sequence[float], degree: int = 2) -> ScaleFunction:
        hs = np.asarray(heights, float)
        ss = np.asarray(scales, float)
        if hs.shape != ss.shape or hs.ndim != 1 or len(hs) == 0:
            raise InputError("f(h) needs as many scale factors as heights (at least one)")
        deg = min(degree, len(hs) - 1)
        coeffs = np.polyfit(hs, ss, deg) if deg > 0 else np.array([ss.mean()])
        return cls(tuple(float(c) for c in coeffs), tuple(map(float, hs)), tuple(map(float, ss)))

    @classmethod
    def constant(cls, value: float = 1.0) -> ScaleFunction:
        return cls((float(value),), (0.0,), (float(value),))


def fit_scale(est_xy: np.ndarray, ref_xy: np.ndarray) -> float:
    """The factor c minimising sum || (ref - mean) - c (est - mean) ||^2 (scale about the
    centroids, so that an offset of the reference does not matter)."""
    e = np.asarray(est_xy, float)
    r = np.asarray(ref_xy, float)
    e = e - e.mean(axis=0)
    r = r - r.mean(axis=0)
    den = float((e * e).sum())
    if den <= 0:
        raise InputError("cannot fit a scale: the estimated track does not move")
    return float((e * r).sum() / den)


__all__ = ["CHIP_ROTATION_SIGN", "CORRECTIONS", "FOV_DEG", "WIDTH_PX", "ScaleFunction", "body_to_world", "fit_scale",
           "image_motion_to_body", "integrate_track", "key_frame_index", "key_headings", "metres_per_pixel",
           "rotation_motion"]
