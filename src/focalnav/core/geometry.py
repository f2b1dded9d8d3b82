"""Rotations, poses and frame conventions shared by every layer (numpy only).

Frames
------
- World ``W``: x east, y north, z up (ENU), metres; the ground is z = 0 unless a scene says
  otherwise. (Use :data:`ENU_TO_NED` where a paper works in north-east-down.)
- Body ``B``: x forward, y left, z up (ROS REP-103). A vehicle's pose is ``body2world``.
- Camera ``C``: x right, y down, z forward along the optical axis (OpenCV). A camera's pose is
  ``cam2world``; pixels are (row, col) from the top-left, pixel centres at integer
  coordinates, so column ``u`` and row ``v`` project as ``u = f x / z + cx``.

Euler angles are (roll, pitch, yaw) in rad, applied as ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``
(intrinsic z-y'-x''), yaw counter-clockwise about +z from the +x axis. Quaternions are
(w, x, y, z).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from focalnav.core.errors import InputError

#: Maps ENU world vectors to NED (north, east, down).
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

#: Rotation of the camera frame into the body frame for a camera looking along body +x
#: (forward): camera z -> body x, camera x (right) -> body -y, camera y (down) -> body -z.
FORWARD_CAM2BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])

#: Camera looking straight down (body -z), image top towards body +x (forward):
#: camera z -> body -z, camera x (right) -> body -y, camera y (down) -> body -x.
DOWNWARD_CAM2BODY = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +x by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +y by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +z by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``Rz(yaw) @ Ry(pitch) @ Rx(roll)``, shape (3, 3)."""
    return rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)


def matrix_to_euler(rotation: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad of a rotation matrix (inverse of :func:`euler_to_matrix`;
    pitch in [-pi/2, pi/2])."""
    r = np.asarray(rotation, dtype=float)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    roll = float(np.arctan2(r[2, 1], r[2, 2]))
    yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    return roll, pitch, yaw


def quat_wxyz_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix, shape (4,)."""
    r = np.asarray(rotation, dtype=float)
    trace = np.trace(r)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-300))
        q = np.empty(4)
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def matrix_from_quat_wxyz(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (w, x, y, z) (normalised first)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi if np.ndim(angle) else \
        float((angle + np.pi) % (2 * np.pi) - np.pi)


@dataclass(frozen=True)
class Pose:
    """A rigid transform ``a2b``: ``p_b = rotation @ p_a + translation``.

    Attributes
    ----------
    rotation : ndarray of shape (3, 3), float64
    translation : ndarray of shape (3,), float64, m
    """

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        r = np.array(self.rotation, dtype=float)
        t = np.array(self.translation, dtype=float).reshape(-1)
        if r.shape != (3, 3) or t.shape != (3,):
            raise InputError(f"Pose needs a (3, 3) rotation and a (3,) translation, got {r.shape}, {t.shape}")
        if not (np.isfinite(r).all() and np.isfinite(t).all()):
            raise InputError("Pose contains NaN or infinite values")
        r.flags.writeable = False
        t.flags.writeable = False
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @classmethod
    def from_xyz_rpy(cls, x: float = 0.0, y: float = 0.0, z: float = 0.0, roll: float = 0.0,
                     pitch: float = 0.0, yaw: float = 0.0) -> Pose:
        """Pose from a position (m) and Euler angles (rad)."""
        return cls(euler_to_matrix(roll, pitch, yaw), np.array([x, y, z], dtype=float))

    @property
    def matrix(self) -> np.ndarray:
        """Homogeneous 4 x 4 matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    @property
    def rpy(self) -> tuple[float, float, float]:
        return matrix_to_euler(self.rotation)

    def compose(self, other: Pose) -> Pose:
        """``self @ other``: apply ``other`` first (e.g. ``body2world.compose(cam2body)``)."""
        return Pose(self.rotation @ other.rotation, self.rotation @ other.translation + self.translation)

    def inverse(self) -> Pose:
        rt = self.rotation.T
        return Pose(rt, -rt @ self.translation)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points of shape (..., 3)."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def rotate(self, vectors: np.ndarray) -> np.ndarray:
        """Rotate direction vectors of shape (..., 3) (no translation)."""
        return np.asarray(vectors, dtype=float) @ self.rotation.T
