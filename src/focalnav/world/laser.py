"""Laser pointers: a beam from the robot hits the first surface; the camera sees a red dot.

Model of the dot's image
------------------------
A pointer of power ``power_mw`` and divergence ``divergence_rad`` lights a spot of diameter
``D = beam_diameter_m + distance * divergence_rad`` on the surface its beam hits
(:func:`cast_laser_dots`, by ray casting). The camera images the spot as a Gaussian blob centred
on the projection of the 3-D hit point, of standard deviation
``sigma_px = sqrt(blur_px^2 + (f D / (4 z))^2)`` (``z`` the dot's z-depth, ``f`` the focal
length in pixels, ``blur_px`` lens blur and bloom) carrying a light proportional to
``power_mw / z^2`` (a diffuse spot: what the aperture collects falls with the square of the
distance), so its peak (in linear irradiance units, 1 = white) is::

    L_peak = exposure * GAIN * power_mw / (z^2 * sigma_px^2)

Each pixel gets ``L = L_peak * exp(-r^2 / (2 sigma_px^2))`` added to every colour channel
weighted by ``color + crosstalk * (1 - color)``: the laser's own channel saturates first, and
the others rise by the crosstalk and blooming of an over-exposed sensor, so a bright red dot is
a white core in a saturated red-pink halo, as webcams show it (R = 255, 120 < G, B < 230 in the
halo: the laser paper's colour test). The grey irradiance gets the luma of the added colour.
The dot is drawn only if its hit point is visible: in front of the camera, inside the image
and not occluded (the rendered depth at its pixel agrees with its own z-depth within
``max(2 cm, 2 %)``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from focalnav.core.errors import ConfigError
from focalnav.core.geometry import Pose
from focalnav.world.camera import Camera, as_pose
from focalnav.world.raycast import raycast
from focalnav.world.scene import Scene

#: Peak-brightness constant of the dot model (see the module docstring).
GAIN = 8.0
_LUMA = np.array([0.299, 0.587, 0.114], np.float32)


@dataclass(frozen=True)
class LaserPointer:
    """A laser pointer fixed to a vehicle.

    Attributes
    ----------
    laser2body : Pose
        Mount pose: the beam starts at its translation and points along its rotation's first
        column (the laser frame's +x), body frame.
    color : (r, g, b) in 0..1, emitted colour (red by default)
    power_mw : float, > 0
    divergence_rad : float, >= 0, full-angle beam divergence
    beam_diameter_m : float, > 0, at the aperture
    crosstalk : float in [0, 1], fraction of the dot's light seen by the other colour channels
    blur_px : float, > 0, lens blur and bloom (Gaussian sigma, pixels)
    """

    laser2body: Pose = field(default_factory=Pose)
    color: tuple[float, float, float] = (1.0, 0.0, 0.0)
    power_mw: float = 5.0
    divergence_rad: float = 1e-3
    beam_diameter_m: float = 0.004
    crosstalk: float = 0.35
    blur_px: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.laser2body, Pose):
            raise ConfigError("LaserPointer.laser2body must be a Pose")
        if len(self.color) != 3 or not all(0 <= c <= 1 for c in self.color):
            raise ConfigError(f"LaserPointer.color must be 3 values in [0, 1], got {self.color}")
        for name, lo in (("power_mw", 0.0), ("beam_diameter_m", 0.0), ("blur_px", 0.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > lo):
                raise ConfigError(f"LaserPointer.{name} must be > {lo}, got {v}")
        if not (math.isfinite(self.divergence_rad) and self.divergence_rad >= 0):
            raise ConfigError(f"LaserPointer.divergence_rad must be >= 0, got {self.divergence_rad}")
        if not 0 <= self.crosstalk <= 1:
            raise ConfigError(f"LaserPointer.crosstalk must be in [0, 1], got {self.crosstalk}")

    @classmethod
    def from_ray(cls, origin_xyz: Sequence[float], direction_xyz: Sequence[float],
                 **kw) -> LaserPointer:
        """A pointer at ``origin_xyz`` (body frame, m) aimed along ``direction_xyz``."""
        d = np.asarray(direction_xyz, float)
        n = np.linalg.norm(d)
        if not (np.isfinite(n) and n > 0):
            raise ConfigError(f"laser direction must be non-zero and finite, got {direction_xyz}")
        x = d / n
        helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        y = np.cross(helper, x)
        y /= np.linalg.norm(y)
        z = np.cross(x, y)
        return cls(Pose(np.stack([x, y, z], axis=1), np.asarray(origin_xyz, float)), **kw)

    @property
    def origin(self) -> np.ndarray:
        return self.laser2body.translation

    @property
    def direction(self) -> np.ndarray:
        return self.laser2body.rotation[:, 0]


@dataclass(frozen=True)
class LaserDot:
    """Where one pointer's beam lands.

    Attributes
    ----------
    point : ndarray (3,), world frame, m (NaN if the beam hits nothing)
    distance : float, m from the laser along the beam (inf if nothing is hit)
    object_id : int, the object hit (0 for none)
    normal : ndarray (3,), unit surface normal facing the laser (0 if none)
    pointer : LaserPointer
    """

    point: np.ndarray
    distance: float
    object_id: int
    normal: np.ndarray
    pointer: LaserPointer

    @property
    def hit(self) -> bool:
        return bool(np.isfinite(self.distance))


def cast_laser_dots(scene: Scene, pointers: Sequence[LaserPointer], body2world: Pose, *,
                    max_distance: float = 50.0) -> list[LaserDot]:
    """Cast each pointer's beam from the vehicle at ``body2world`` into ``scene``."""
    pose = as_pose(body2world, "body2world")
    pointers = list(pointers)
    if not pointers:
        return []
    for p in pointers:
        if not isinstance(p, LaserPointer):
            raise ConfigError(f"pointers must be LaserPointer, got {type(p).__name__}")
    origins = pose.apply(np.array([p.origin for p in pointers]))
    dirs = pose.rotate(np.array([p.direction for p in pointers]))
    hits = raycast(scene, origins, dirs, max_distance=max_distance)
    return [LaserDot(point=hits.point[i].copy(), distance=float(hits.distance[i]),
                     object_id=int(hits.object_id[i]), normal=hits.normal[i].copy(), pointer=p)
            for i, p in enumerate(pointers)]


def dot_pixel(dot: LaserDot, camera: Camera, cam2world: Pose) -> tuple[float, float, float] | None:
    """(col, row, z_cam) of a dot's projected centre, or None if it is behind the camera."""
    if not dot.hit:
        return None
    uv, z = camera.project(dot.point[None], cam2world)
    if not z[0] > 0:
        return None
    return float(uv[0, 0]), float(uv[0, 1]), float(z[0])


def dot_visible(dot: LaserDot, camera: Camera, cam2world: Pose, depth: np.ndarray) -> bool:
    """Whether ``dot`` is seen: in front, inside the image, and not occluded in ``depth``."""
    px = dot_pixel(dot, camera, cam2world)
    if px is None:
        return False
    col, row, z = px
    c, r = round(col), round(row)
    if not (0 <= c < camera.width and 0 <= r < camera.height):
        return False
    seen = float(depth[r, c])
    return abs(seen - z) <= max(0.02, 0.02 * z)


def draw_laser_dots(irradiance: np.ndarray, rgb: np.ndarray | None, depth: np.ndarray,
                    camera: Camera, cam2world: Pose, dots: Sequence[LaserDot]) -> np.ndarray | None:
    """Add visible dots to ``irradiance`` (H, W) float32 and ``rgb`` (H, W, 3) float (linear,
    0..1), both in place; returns ``rgb``."""
    pose = as_pose(cam2world)
    f = camera.focal_px
    H, W = irradiance.shape
    for dot in dots:
        if not isinstance(dot, LaserDot):
            raise ConfigError(f"laser_dots must be LaserDot, got {type(dot).__name__}")
        if not dot_visible(dot, camera, pose, depth):
            continue
        col, row, z = dot_pixel(dot, camera, pose)  # type: ignore[misc]
        p = dot.pointer
        spot = p.beam_diameter_m + dot.distance * p.divergence_rad
        sigma = math.hypot(p.blur_px, f * spot / (4 * z))
        peak = camera.exposure * GAIN * p.power_mw / (z * z * sigma * sigma)
        radius = math.ceil(sigma * math.sqrt(2 * math.log(max(peak, 1.0) / 1e-3)))
        r0, r1 = max(0, int(row) - radius), min(H, int(row) + radius + 2)
        c0, c1 = max(0, int(col) - radius), min(W, int(col) + radius + 2)
        if r0 >= r1 or c0 >= c1:
            continue
        yy = (np.arange(r0, r1) - row)[:, None]
        xx = (np.arange(c0, c1) - col)[None, :]
        blob = (peak * np.exp(-(xx * xx + yy * yy) / (2 * sigma * sigma))).astype(np.float32)
        weights = np.asarray(p.color, np.float32)
        weights = weights + np.float32(p.crosstalk) * (1 - weights)
        irradiance[r0:r1, c0:c1] += blob * np.float32(_LUMA @ weights)
        if rgb is not None:
            rgb[r0:r1, c0:c1] += blob[:, :, None] * weights
    return rgb
