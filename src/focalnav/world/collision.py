"""Collision of a vehicle footprint with a scene's boxes and cylinders (exact 2-D geometry).

A footprint is the vehicle's outline on the ground -- an oriented rectangle
(:class:`RectFootprint`) or a circle (:class:`CircleFootprint`) -- placed at the vehicle's
(x, y, yaw), with a height band ``[z + z_min, z + z_max]`` above its reference point ``z``.
An obstacle counts only where its z-range overlaps that band and its top is higher than
``z + step_height`` (lower steps and kerbs are driven over). The ground plane never counts.

Distances are exact: separating axes for rectangle-rectangle (the penetration depth is the
smallest overlap over the four edge normals, which for convex polygons is the minimum
translation distance; the clearance is the smallest vertex-to-rectangle distance), the signed
distance function of a rectangle for rectangle-circle, centre distance for circle-circle.
Collisions are checked at the states given (a fast vehicle can step through a wall thinner
than its travel per step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose
from focalnav.world.scene import Box, Cylinder, Scene


@dataclass(frozen=True)
class RectFootprint:
    """An oriented rectangle ``length`` (along body x) by ``width`` (body y), its centre
    ``offset_x`` m ahead of the vehicle's reference point."""

    length: float = param(0.43, "length along body x (m)", gt=0)
    width: float = param(0.20, "width along body y (m)", gt=0)
    offset_x: float = param(0.0, "centre ahead of the reference point (m)")
    z_min: float = param(0.0, "bottom of the height band above the reference point (m)")
    z_max: float = param(0.15, "top of the height band above the reference point (m)")
    step_height: float = param(0.02, "obstacles whose top is at most this high (m, above the "
                               "reference point) are driven over")

    def __post_init__(self) -> None:
        validate(self)
        _check_band(self)


@dataclass(frozen=True)
class CircleFootprint:
    """A circle of ``radius`` m centred ``offset_x`` m ahead of the reference point."""

    radius: float = param(0.3, "radius (m)", gt=0)
    offset_x: float = param(0.0, "centre ahead of the reference point (m)")
    z_min: float = param(-0.1, "bottom of the height band above the reference point (m)")
    z_max: float = param(0.1, "top of the height band above the reference point (m)")
    step_height: float = param(-0.1, "obstacles whose top is at most this high (m, above the "
                               "reference point) are ignored")

    def __post_init__(self) -> None:
        validate(self)
        _check_band(self)


Footprint = RectFootprint | CircleFootprint


def _check_band(fp: Any) -> None:
    for name in ("offset_x", "z_min", "z_max", "step_height"):
        if not math.isfinite(getattr(fp, name)):
            raise ConfigError(f"{type(fp).__name__}.{name} must be finite")
    if not fp.z_max > fp.z_min:
        raise ConfigError(f"{type(fp).__name__}: z_max must be > z_min, got {fp.z_min}, {fp.z_max}")


@dataclass(frozen=True)
class CollisionResult:
    """Footprint against the scene at one pose.

    Attributes
    ----------
    collided : bool, the footprint overlaps (or touches) an obstacle
    object_id : int, scene object id of the nearest (most penetrated) obstacle; 0 if none counts
    primitive : int, its index in ``scene.primitives``; -1 if none
    signed_distance_m : float, m; clearance when positive, minus the penetration depth when
        negative; inf when no obstacle counts
    clearance_m : float, m, ``max(signed_distance_m, 0)``
    penetration_m : float, m, ``max(-signed_distance_m, 0)``
    """

    collided: bool
    object_id: int
    primitive: int
    signed_distance_m: float

    @property
    def clearance_m(self) -> float:
        return max(self.signed_distance_m, 0.0)

    @property
    def penetration_m(self) -> float:
        return max(-self.signed_distance_m, 0.0)


def _planar_pose(pose: Any) -> tuple[float, float, float, float]:
    """(x, y, z, yaw) of a VehicleState, a Pose or an (x, y, z, yaw) sequence."""
    if isinstance(pose, Pose):
        r = pose.rotation
        x, y, z = pose.translation
        return float(x), float(y), float(z), math.atan2(r[1, 0], r[0, 0])
    if hasattr(pose, "position") and hasattr(pose, "yaw"):
        x, y, z = pose.position
        return float(x), float(y), float(z), float(pose.yaw)
    try:
        vals = [float(v) for v in pose]
    except (TypeError, ValueError):
        raise InputError(f"need a VehicleState, a Pose or (x, y, z, yaw), got {pose!r}") from None
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"need (x, y, z, yaw) as 4 finite numbers, got {pose!r}")
    return vals[0], vals[1], vals[2], vals[3]


def _rect_sdf(qx: np.ndarray, qy: np.ndarray, hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
    """Signed distance of points (qx, qy), in a rectangle's frame, to the rectangle of half
    sizes (hx, hy): positive outside, negative inside."""
    dx, dy = np.abs(qx) - hx, np.abs(qy) - hy
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    return outside + np.minimum(np.maximum(dx, dy), 0.0)


class CollisionChecker:
    """Precomputed obstacle arrays of ``scene`` for fast repeated checks of ``footprint``."""

    def __init__(self, scene: Scene, footprint: Footprint) -> None:
        if not isinstance(footprint, (RectFootprint, CircleFootprint)):
            raise InputError(f"footprint must be a RectFootprint or CircleFootprint, got {type(footprint).__name__}")
        self.scene, self.footprint = scene, footprint
        boxes = [(k, p) for k, p in enumerate(scene.primitives) if isinstance(p, Box)]
        cyls = [(k, p) for k, p in enumerate(scene.primitives) if isinstance(p, Cylinder)]
        self._box_index = np.array([k for k, _ in boxes], np.int64)
        self._box_id = np.array([p.object_id for _, p in boxes], np.int64)
        self._box_c = np.array([p.center[:2] for _, p in boxes], float).reshape(-1, 2)
        self._box_h = np.array([(p.size[0] / 2, p.size[1] / 2) for _, p in boxes], float).reshape(-1, 2)
        yaw = np.array([p.yaw for _, p in boxes], float)
        self._box_cs = np.stack([np.cos(yaw), np.sin(yaw)], axis=1).reshape(-1, 2)
        self._box_z = np.array([p.z_range for _, p in boxes], float).reshape(-1, 2)
        self._cyl_index = np.array([k for k, _ in cyls], np.int64)
        self._cyl_id = np.array([p.object_id for _, p in cyls], np.int64)
        self._cyl_c = np.array([p.center_xy for _, p in cyls], float).reshape(-1, 2)
        self._cyl_r = np.array([p.radius for _, p in cyls], float)
        self._cyl_z = np.array([(p.z_min, p.z_max) for _, p in cyls], float).reshape(-1, 2)

    def _relevant(self, zr: np.ndarray, z: float) -> np.ndarray:
        fp = self.footprint
        lower = z + max(fp.z_min, fp.step_height)
        return (zr[:, 1] > lower) & (zr[:, 0] < z + fp.z_max)

    def signed_distances(self, pose: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(signed distance (K,) m, object ids (K,), primitive indices (K,)) of every obstacle
        that counts at ``pose`` (a VehicleState, a Pose or (x, y, z, yaw))."""
        x, y, z, yaw = _planar_pose(pose)
        fp = self.footprint
        c, s = math.cos(yaw), math.sin(yaw)
        cx, cy = x + c * fp.offset_x, y + s * fp.offset_x
        out_d, out_id, out_k = [], [], []

        bm = self._relevant(self._box_z, z)
        if bm.any():
            bc, bh, bcs = self._box_c[bm], self._box_h[bm], self._box_cs[bm]
            bcos, bsin = bcs[:, 0], bcs[:, 1]
            if isinstance(fp, CircleFootprint):
                px, py = cx - bc[:, 0], cy - bc[:, 1]
                d = _rect_sdf(bcos * px + bsin * py, -bsin * px + bcos * py, bh[:, 0], bh[:, 1]) - fp.radius
            else:
                d = self._rect_rect(cx, cy, c, s, fp.length / 2, fp.width / 2, bc, bh, bcos, bsin)
            out_d.append(d)
            out_id.append(self._box_id[bm])
            out_k.append(self._box_index[bm])

        cm = self._relevant(self._cyl_z, z)
        if cm.any():
            cc, cr = self._cyl_c[cm], self._cyl_r[cm]
            px, py = cc[:, 0] - cx, cc[:, 1] - cy
            if isinstance(fp, CircleFootprint):
                d = np.hypot(px, py) - cr - fp.radius
            else:
                d = _rect_sdf(c * px + s * py, -s * px + c * py, fp.length / 2, fp.width / 2) - cr
            out_d.append(d)
            out_id.append(self._cyl_id[cm])
            out_k.append(self._cyl_index[cm])

        if not out_d:
            empty = np.zeros(0, np.int64)
            return np.zeros(0), empty, empty
        return np.concatenate(out_d), np.concatenate(out_id), np.concatenate(out_k)

    @staticmethod
    def _rect_rect(cx: float, cy: float, c: float, s: float, hx: float, hy: float,
                   bc: np.ndarray, bh: np.ndarray, bcos: np.ndarray, bsin: np.ndarray) -> np.ndarray:
        """Signed distance between the vehicle rectangle and M boxes (M,)."""
        m = len(bc)
        tx, ty = bc[:, 0] - cx, bc[:, 1] - cy
        # separating axes: the vehicle's two, each box's two
        axes = np.empty((m, 4, 2))
        axes[:, 0] = (c, s)
        axes[:, 1] = (-s, c)
        axes[:, 2, 0], axes[:, 2, 1] = bcos, bsin
        axes[:, 3, 0], axes[:, 3, 1] = -bsin, bcos
        ax, ay = axes[..., 0], axes[..., 1]
        r_v = hx * np.abs(ax * c + ay * s) + hy * np.abs(-ax * s + ay * c)
        r_b = (bh[:, 0:1] * np.abs(ax * bcos[:, None] + ay * bsin[:, None])
               + bh[:, 1:2] * np.abs(-ax * bsin[:, None] + ay * bcos[:, None]))
        overlap = r_v + r_b - np.abs(ax * tx[:, None] + ay * ty[:, None])
        intersect = (overlap >= 0).all(axis=1)
        penetration = overlap.min(axis=1)
        # clearance: every vertex of one rectangle against the other rectangle
        sx = np.array([1.0, 1.0, -1.0, -1.0])
        sy = np.array([1.0, -1.0, 1.0, -1.0])
        vx = cx + c * hx * sx - s * hy * sy  # vehicle corners (4,)
        vy = cy + s * hx * sx + c * hy * sy
        px, py = vx[None, :] - bc[:, 0:1], vy[None, :] - bc[:, 1:2]
        d1 = _rect_sdf(bcos[:, None] * px + bsin[:, None] * py, -bsin[:, None] * px + bcos[:, None] * py,
                       bh[:, 0:1], bh[:, 1:2]).min(axis=1)
        wx = bc[:, 0:1] + bcos[:, None] * bh[:, 0:1] * sx - bsin[:, None] * bh[:, 1:2] * sy  # (M, 4)
        wy = bc[:, 1:2] + bsin[:, None] * bh[:, 0:1] * sx + bcos[:, None] * bh[:, 1:2] * sy
        qx, qy = wx - cx, wy - cy
        d2 = _rect_sdf(c * qx + s * qy, -s * qx + c * qy, hx, hy).min(axis=1)
        clearance = np.maximum(np.minimum(d1, d2), 0.0)
        return np.where(intersect, -penetration, clearance)

    def check(self, pose: Any) -> CollisionResult:
        """The :class:`CollisionResult` at ``pose`` (a VehicleState, a Pose or (x, y, z, yaw))."""
        d, ids, index = self.signed_distances(pose)
        if d.size == 0:
            return CollisionResult(False, 0, -1, math.inf)
        k = int(np.argmin(d))
        sd = float(d[k])
        return CollisionResult(sd <= 0.0, int(ids[k]), int(index[k]), sd)


def check_collision(scene: Scene, footprint: Footprint, pose: Any) -> CollisionResult:
    """One-off :meth:`CollisionChecker.check` (build a checker to test many poses)."""
    return CollisionChecker(scene, footprint).check(pose)


__all__ = ["CircleFootprint", "CollisionChecker", "CollisionResult", "Footprint", "RectFootprint",
           "check_collision"]
