"""A conventional OpenCV VO for a downward camera: key-frame feature tracking and a 4-DOF
similarity fit -- the baseline a user would otherwise pick.

Key-frame: Shi-Tomasi corners (``cv2.goodFeaturesToTrack``). Each frame: pyramidal
Lucas-Kanade tracking from the key-frame (``cv2.calcOpticalFlowPyrLK``, starting from the
previous frame's positions), then ``cv2.estimateAffinePartial2D`` (RANSAC) mapping the current
points onto the key-frame's: rotation, uniform scale and translation. The image motion of the
content is that of the image centre, key-frame -> current. A new key-frame is taken when fewer
than ``rekey_inliers`` inliers remain or the motion exceeds ``max_motion_px``.

A fit with fewer than ``min_inliers`` inliers is never integrated: the previous frame (the last
one with a good fit) becomes the key-frame and the current frame is fitted against it instead
(re-keying at ``rekey_inliers`` makes that fallback rare).
(Before this, the last fit of every key-frame -- often 10-12 inliers of 200, a wrong rotation
and scale -- was integrated: through the v2 lens, whose distortion and vignetting thin the
inliers within ~30 px of motion, that added a 25-45 px jump at most key-frames, a track ~1.4x
too long on the Table 2 flight.)
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import InputError


@dataclass(frozen=True)
class OpenCVVOConfig:
    """Parameters of :class:`OpenCVVO`."""

    max_corners: int = param(200, "corners detected per key-frame", ge=8, le=5000)
    quality_level: float = param(0.01, "goodFeaturesToTrack quality level", gt=0, le=1)
    min_distance: float = param(7.0, "minimum corner distance (px)", ge=1)
    win_size: int = param(21, "Lucas-Kanade window (px)", ge=5, le=101)
    pyramid_levels: int = param(3, "Lucas-Kanade pyramid levels", ge=0, le=8)
    ransac_px: float = param(1.0, "RANSAC reprojection threshold (px)", gt=0)
    min_inliers: int = param(30, "a fit with fewer inliers is not used (re-key on the last good frame)", ge=3)
    rekey_inliers: int = param(60, "new key-frame (after using this frame's fit) below this many inliers", ge=3)
    max_motion_px: float = param(60.0, "new key-frame beyond this motion from the key-frame (px)", gt=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class OpenCVVOStep:
    """motion_px : (2,) content motion since the previous frame (col, row) px; rotation_rad,
    scale : of the current frame relative to the key-frame; inliers : int; new_key : bool."""

    motion_px: np.ndarray
    rotation_rad: float
    scale: float
    inliers: int
    new_key: bool


class OpenCVVO:
    """Key-frame KLT + similarity VO: ``reset()``, ``step(grey)`` per frame (uint8 (H, W))."""

    def __init__(self, config: OpenCVVOConfig | None = None) -> None:
        self.config = config or OpenCVVOConfig()
        self.reset()

    def reset(self) -> None:
        self._key: np.ndarray | None = None
        self._key_pts: np.ndarray | None = None
        self._pts: np.ndarray | None = None
        self._u = np.zeros(2)
        self._prev: np.ndarray | None = None  # the last frame with a good fit (None: the key-frame itself)

    def _new_key(self, img: np.ndarray) -> None:
        cfg = self.config
        pts = cv2.goodFeaturesToTrack(img, cfg.max_corners, cfg.quality_level, cfg.min_distance)
        self._key = img
        self._key_pts = pts if pts is not None else np.zeros((0, 1, 2), np.float32)
        self._pts = self._key_pts.copy()
        self._u = np.zeros(2)
        self._prev = None

    def _fit(self, img: np.ndarray) -> tuple[np.ndarray, float, float, int, np.ndarray | None]:
        """Track the key-frame's points into ``img`` and fit the similarity: (u, rotation, scale,
        inliers, tracked points); u the key-frame's centre in ``img`` minus the image centre."""
        cfg = self.config
        h, w = img.shape
        centre = np.array([(w - 1) / 2, (h - 1) / 2])
        if len(self._key_pts) < 3:
            return self._u, 0.0, 1.0, 0, None
        nxt, status, _ = cv2.calcOpticalFlowPyrLK(
            self._key, img, self._key_pts, self._pts.copy(), winSize=(cfg.win_size, cfg.win_size),
            maxLevel=cfg.pyramid_levels, flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
        ok = status.ravel() == 1
        if ok.sum() < 3:
            return self._u, 0.0, 1.0, 0, None
        m, inl = cv2.estimateAffinePartial2D(nxt[ok], self._key_pts[ok], method=cv2.RANSAC,
                                             ransacReprojThreshold=cfg.ransac_px)
        if m is None:
            return self._u, 0.0, 1.0, 0, None
        a = np.vstack([m, [0.0, 0.0, 1.0]])
        c_cur = np.linalg.solve(a, np.append(centre, 1.0))[:2]  # key centre in the current image
        return (c_cur - centre, float(np.arctan2(m[1, 0], m[0, 0])), float(np.hypot(m[0, 0], m[1, 0])),
                int(inl.sum()), nxt)

    def step(self, frame: np.ndarray) -> OpenCVVOStep:
        img = check_real_array(frame, "frame", ndim=2)
        if img.dtype != np.uint8:
            if img.min() < 0 or img.max() > 255:
                raise InputError("frame: grey values must be in 0..255")
            img = np.round(img).astype(np.uint8)
        cfg = self.config
        if self._key is None:
            self._new_key(img)
            return OpenCVVOStep(np.zeros(2), 0.0, 1.0, len(self._key_pts), True)
        if self._key.shape != img.shape:
            raise InputError(f"frame shape {img.shape} differs from the previous {self._key.shape}")
        u, rot, scale, inliers, nxt = self._fit(img)
        if inliers < cfg.min_inliers and self._prev is not None:
            # too few inliers against the old key-frame: re-key on the last well-fitted frame and
            # measure this frame against it (the bad fit is discarded, not integrated)
            self._new_key(self._prev)
            u, rot, scale, inliers, nxt = self._fit(img)
        if inliers >= cfg.min_inliers:
            motion = u - self._u  # after a re-key self._u is 0: the motion since the last good frame
            self._u, self._pts, self._prev = u, nxt, img
        else:  # no usable fit even from the last good frame: the motion is lost for this frame
            motion = np.zeros(2)
        # re-key while the fit is still good (the fallback above costs a second fit)
        new_key = inliers < max(cfg.rekey_inliers, cfg.min_inliers) or float(np.hypot(*u)) > cfg.max_motion_px
        if new_key:
            self._new_key(img)
        return OpenCVVOStep(motion, rot, scale, inliers, bool(new_key))


__all__ = ["OpenCVVO", "OpenCVVOConfig", "OpenCVVOStep"]
