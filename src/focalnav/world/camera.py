"""Pinhole cameras and stereo rigs (camera frame: x right, y down, z forward; OpenCV).

Pixel centres sit at integer (col, row); the principal point is the image centre
``((W - 1) / 2, (H - 1) / 2)``; square pixels with ``fx = fy = (W / 2) / tan(fov / 2)`` where
``fov`` is the horizontal field of view.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose


def as_pose(pose: object, what: str = "cam2world") -> Pose:
    """``pose`` as a :class:`Pose`; a (4, 4) homogeneous matrix is accepted too.

    Raises InputError naming ``what`` for a non-finite or malformed pose."""
    if isinstance(pose, Pose):
        return pose
    m = check_real_array(pose, what, shape=(4, 4)).astype(float)
    try:
        return Pose(m[:3, :3], m[:3, 3])
    except ValueError as exc:
        raise InputError(f"{what}: {exc}") from exc


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes
    ----------
    width, height : int, pixels (1..8192)
    fov_deg : float, horizontal field of view in degrees, in (0, 170]
    exposure : float, > 0, multiplies the scene radiance into the irradiance the sensor records
    """

    width: int = 256
    height: int = 256
    fov_deg: float = 60.0
    exposure: float = 1.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or \
                    not 1 <= value <= 8192:
                raise ConfigError(f"Camera.{name} must be an integer in [1, 8192], got {value!r}")
            object.__setattr__(self, name, int(value))
        if not (isinstance(self.fov_deg, (int, float, np.floating)) and 0 < self.fov_deg <= 170):
            raise ConfigError(f"Camera.fov_deg must be in (0, 170], got {self.fov_deg!r}")
        if not (isinstance(self.exposure, (int, float, np.floating)) and
                math.isfinite(self.exposure) and self.exposure > 0):
            raise ConfigError(f"Camera.exposure must be finite and > 0, got {self.exposure!r}")

    @property
    def focal_px(self) -> float:
        """fx = fy in pixels."""
        return (self.width / 2) / math.tan(math.radians(self.fov_deg) / 2)

    @property
    def principal_point(self) -> tuple[float, float]:
        """(cx, cy) in pixels."""
        return ((self.width - 1) / 2, (self.height - 1) / 2)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees."""
        return math.degrees(2 * math.atan((self.height / 2) / self.focal_px))

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3), float64."""
        f = self.focal_px
        cx, cy = self.principal_point
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    def normalized_coords(self) -> tuple[np.ndarray, np.ndarray]:
        """``(xn, yn)``: (W,) and (H,) float64 ``(col - cx) / f`` and ``(row - cy) / f``; the
        camera-frame ray through pixel (row, col) is ``(xn[col], yn[row], 1)``."""
        return _normalized(self.width, self.height, self.focal_px)

    def ray_directions(self, *, normalized: bool = True) -> np.ndarray:
        """Ray directions through every pixel centre, camera frame.

        Returns
        -------
        ndarray of shape (H, W, 3), float64, read-only (cached): unit vectors, or with
        ``normalized=False`` vectors with z = 1 (so a hit at parameter t has z-depth t).
        """
        return _rays(self.width, self.height, self.focal_px, normalized)

    def project(self, points_world: np.ndarray, cam2world: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Project world points.

        Parameters
        ----------
        points_world : array_like (N, 3) or (3,), m, world frame
        cam2world : Pose (or (4, 4) matrix)

        Returns
        -------
        uv : ndarray (N, 2), float64, (col, row) pixel coordinates; NaN where z_cam <= 0
        z_cam : ndarray (N,), float64, depth along the optical axis (m); <= 0 means behind
        """
        pose = as_pose(cam2world)
        pts = check_real_array(points_world, "points_world").astype(float)
        pts = np.atleast_2d(pts)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError(f"points_world: expected shape (N, 3), got {pts.shape}")
        pc = pose.inverse().apply(pts)
        z = pc[:, 2]
        f = self.focal_px
        cx, cy = self.principal_point
        front = z > 0
        safe = np.where(front, z, 1.0)
        uv = np.stack([f * pc[:, 0] / safe + cx, f * pc[:, 1] / safe + cy], axis=1)
        uv[~front] = np.nan
        return uv, z


@functools.lru_cache(maxsize=32)
def _normalized(width: int, height: int, f: float) -> tuple[np.ndarray, np.ndarray]:
    xn = (np.arange(width) - (width - 1) / 2) / f
    yn = (np.arange(height) - (height - 1) / 2) / f
    xn.flags.writeable = False
    yn.flags.writeable = False
    return xn, yn


@functools.lru_cache(maxsize=32)
def _rays(width: int, height: int, f: float, normalized: bool) -> np.ndarray:
    xn, yn = _normalized(width, height, f)
    d = np.empty((height, width, 3))
    d[..., 0] = xn[None, :]
    d[..., 1] = yn[:, None]
    d[..., 2] = 1.0
    if normalized:
        d /= np.linalg.norm(d, axis=2, keepdims=True)
    d.flags.writeable = False
    return d


@dataclass(frozen=True)
class StereoRig:
    """Two identical cameras, the right one displaced ``baseline_m`` along the left camera's +x
    (right) axis with the same orientation (a rectified pair).

    Attributes
    ----------
    camera : Camera
    baseline_m : float, > 0
    """

    camera: Camera = Camera()
    baseline_m: float = 0.12

    def __post_init__(self) -> None:
        if not (isinstance(self.baseline_m, (int, float, np.floating)) and
                math.isfinite(self.baseline_m) and self.baseline_m > 0):
            raise ConfigError(f"StereoRig.baseline_m must be finite and > 0, got {self.baseline_m!r}")

    @property
    def right2left(self) -> Pose:
        return Pose(np.eye(3), np.array([self.baseline_m, 0.0, 0.0]))

    def poses(self, left_cam2world: Pose) -> tuple[Pose, Pose]:
        """(left cam2world, right cam2world)."""
        left = as_pose(left_cam2world, "left_cam2world")
        return left, left.compose(self.right2left)
