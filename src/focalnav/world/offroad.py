"""Procedural off-road courses: non-repeating ground textures, terrain classes, lighting, routes.

The ``vofail-offroad-v3`` course family (one course per seed). Unlike the registry textures of
:mod:`focalnav.world.textures`, which repeat every few metres, the ground here is evaluated in
world coordinates from seeded lattice noise (a 32-bit integer hash of the lattice cell, the
region's seed and the octave), so no pattern repeats within 2^31 lattice cells -- far longer
than any route. Each pixel's ground point gets a band-limited sum of octaves: an octave whose
wavelength is below twice the pixel's ground footprint fades out (replaced by its mean), so
distant ground is smooth instead of aliased, as a real lens and sensor would make it.

A :class:`Course` (:func:`make_course`) is a seeded sequence of regions along the route, each of
one :data:`TERRAINS` class with its own draw of albedo, contrast, grain size and roughness
(within-class variation), and a texture seed of its own. Lighting varies per course (sun level)
and over the ground (moving cloud shadows); grass regions sway in the wind (the texture moves);
a tree line of its own per course sits on the horizon (far features, at infinity). The route is
a gentle sinusoid ``y = a sin(2 pi x / period)`` driven at constant speed.

Frames: world x forward along the course, y left, z up (m); camera x right, y down, z forward.
Images: (H, W) float32 irradiance 0..1 (grey), rows from the top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import FORWARD_CAM2BODY, rot_y
from focalnav.core.rng import as_generator

#: The course family's scenario id (one course per seed, :func:`make_course`).
COURSE_FAMILY_ID = "vofail-offroad-v3"


@dataclass(frozen=True)
class TerrainClass:
    """A terrain/appearance class and the ranges its regions draw their look from.

    Attributes
    ----------
    name : str
    albedo, contrast : (lo, hi), mean reflectance 0..1 and relative amplitude of the texture
    grain_m : (lo, hi), wavelength of the finest octave (m)
    octaves : int, octaves from the finest up (each twice the wavelength of the one before)
    roughness : (lo, hi), amplitude of each octave relative to the next finer one (< 1: the
        fine grain dominates, as on gravel; > 1: large blotches dominate, as on sand)
    wind_m : (lo, hi), sway amplitude of the texture in the wind (m; 0: static ground)
    """

    name: str
    albedo: tuple[float, float]
    contrast: tuple[float, float]
    grain_m: tuple[float, float]
    octaves: int
    roughness: tuple[float, float]
    wind_m: tuple[float, float] = (0.0, 0.0)


#: The terrain classes (the VO-failure paper's causes: low texture, moving grass, dark ground;
#: and the well-textured ground VO tracks on).
TERRAINS: dict[str, TerrainClass] = {t.name: t for t in (
    TerrainClass("gravel", (0.42, 0.58), (0.45, 0.65), (0.03, 0.06), 7, (0.6, 0.8)),
    TerrainClass("rock", (0.45, 0.65), (0.55, 0.8), (0.08, 0.15), 6, (0.7, 0.9)),
    TerrainClass("dirt", (0.35, 0.5), (0.25, 0.4), (0.05, 0.1), 6, (0.8, 0.95)),
    TerrainClass("sand", (0.6, 0.75), (0.02, 0.05), (0.8, 2.0), 3, (1.3, 1.6)),
    TerrainClass("grass", (0.3, 0.45), (0.45, 0.6), (0.03, 0.05), 6, (0.6, 0.8), (0.06, 0.15)),
    TerrainClass("mud", (0.07, 0.12), (0.15, 0.3), (0.05, 0.1), 5, (0.8, 1.0)),
)}
#: Classes on which a stereo VO is expected to track well (the drift acceptance's terrain).
WELL_TEXTURED = ("gravel", "rock", "dirt")


@dataclass(frozen=True)
class Region:
    """One stretch of a course: ``terrain`` from ``x0_m`` to ``x1_m`` (world x, m) with its own
    draw of the class's look and a texture seed."""

    terrain: str
    x0_m: float
    x1_m: float
    albedo: float
    contrast: float
    grain_m: float
    octaves: int
    roughness: float
    wind_m: float
    texture_seed: int


@dataclass(frozen=True)
class Course:
    """A procedural off-road course (:func:`make_course`).

    Attributes
    ----------
    seed : int, the course seed
    regions : tuple of Region, contiguous along world x from 0 to ``length_m``
    length_m : float, route length along x (m)
    route_amplitude_m, route_period_m : the route ``y = a sin(2 pi x / period)`` (m)
    sun : float, overall light level (irradiance multiplier)
    cloud_depth : float, 0..1, how much a cloud shadow darkens the ground
    cloud_speed_mps : float, cloud shadows drift along +x at this speed (m/s)
    treeline_seed : int, seed of the tree line on the horizon
    """

    seed: int
    regions: tuple[Region, ...]
    length_m: float
    route_amplitude_m: float
    route_period_m: float
    sun: float
    cloud_depth: float
    cloud_speed_mps: float
    treeline_seed: int

    def region_at(self, x_m: np.ndarray) -> np.ndarray:
        """Index (N,) into ``regions`` of world x positions ``x_m`` (N,) m (clipped to the course)."""
        edges = np.array([r.x0_m for r in self.regions])
        return np.clip(np.searchsorted(edges, np.asarray(x_m, float), side="right") - 1, 0, len(self.regions) - 1)

    def terrain_at(self, x_m: np.ndarray) -> tuple[str, ...]:
        """Terrain class name at world x positions ``x_m`` (N,) m."""
        return tuple(self.regions[i].terrain for i in self.region_at(np.atleast_1d(x_m)))


def make_course(seed: int, length_m: float = 400.0, *, terrains: tuple[str, ...] | None = None,
                lead_in_m: float = 10.0, region_m: tuple[float, float] = (15.0, 30.0)) -> Course:
    """A seeded course: a ``lead_in_m`` gravel start, then regions of ``region_m`` length whose
    classes are drawn from ``terrains`` (default all of :data:`TERRAINS`), never the same class
    twice in a row, each with its own draw of the class's look; route, light and clouds drawn
    per course. The region sequence extends 30 m past ``length_m`` (the camera sees ahead).

    Parameters
    ----------
    seed : int >= 0
    length_m : float, route length (m), > 0
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"course seed must be an integer >= 0, got {seed!r}")
    if not (np.isfinite(length_m) and length_m > 0):
        raise ConfigError(f"course length_m must be finite and > 0, got {length_m!r}")
    names = tuple(TERRAINS) if terrains is None else tuple(terrains)
    unknown = [n for n in names if n not in TERRAINS]
    if unknown or not names:
        raise ConfigError(f"unknown terrain class(es) {unknown} (known: {', '.join(TERRAINS)})")
    lo, hi = region_m
    if not 0 < lo <= hi:
        raise ConfigError(f"region_m must be 0 < lo <= hi, got {region_m}")
    rng = as_generator(int(seed) * 7919 + 17)

    def look(name: str, x0: float, x1: float) -> Region:
        t = TERRAINS[name]
        return Region(name, x0, x1, float(rng.uniform(*t.albedo)), float(rng.uniform(*t.contrast)),
                      float(rng.uniform(*t.grain_m)), t.octaves, float(rng.uniform(*t.roughness)),
                      float(rng.uniform(*t.wind_m)), int(rng.integers(1, 2**31 - 1)))

    regions = [look("gravel", -50.0, lead_in_m)] if lead_in_m > 0 else []
    x = max(lead_in_m, 0.0)
    while x < length_m + 30.0:
        choices = [n for n in names if not regions or n != regions[-1].terrain] or list(names)
        name = choices[int(rng.integers(len(choices)))]
        x1 = x + float(rng.uniform(lo, hi))
        regions.append(look(name, x if regions else -50.0, x1))
        x = x1
    return Course(int(seed), tuple(regions), float(length_m), float(rng.uniform(0.5, 3.0)),
                  float(rng.uniform(60.0, 140.0)), float(rng.uniform(0.75, 1.15)), float(rng.uniform(0.1, 0.35)),
                  float(rng.uniform(0.5, 2.0)), int(rng.integers(1, 2**31 - 1)))


# ------------------------------------------------------------------------------------ route
def route_xy(course: Course, x_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Route lateral offset y (N,) m and heading (N,) rad at world x positions ``x_m`` (N,)."""
    x = np.asarray(x_m, float)
    k = 2 * np.pi / course.route_period_m
    y = course.route_amplitude_m * np.sin(k * x)
    yaw = np.arctan(course.route_amplitude_m * k * np.cos(k * x))
    return y, yaw


def route_poses(course: Course, path_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vehicle positions and headings at distances ``path_m`` (N,) m driven along the route
    (arc length, from x = 0).

    Returns
    -------
    body_xyz : ndarray (N, 3), m (z = 0); yaw : ndarray (N,), rad about +z
    """
    s = np.asarray(path_m, float)
    if s.ndim != 1 or not np.isfinite(s).all() or (s < 0).any():
        raise InputError("path_m must be a 1-D array of finite distances >= 0")
    xs = np.linspace(0.0, course.length_m + 40.0, int((course.length_m + 40.0) / 0.01) + 1)
    y, _ = route_xy(course, xs)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(y)))])
    if len(s) and s.max() > arc[-1]:
        raise InputError(f"path_m reaches {s.max():.1f} m, past the end of the course ({arc[-1]:.1f} m)")
    x = np.interp(s, arc, xs)
    y, yaw = route_xy(course, x)
    return np.column_stack([x, y, np.zeros_like(x)]), yaw


def camera_poses(body_xyz: np.ndarray, yaw: np.ndarray, *, height_m: float = 1.4, pitch_rad: float = np.deg2rad(8.0),
                 forward_m: float = 0.5, baseline_m: float = 0.24) -> tuple[np.ndarray, np.ndarray]:
    """Left and right ``cam2world`` (N, 4, 4) of a forward stereo pair on the vehicle: left
    camera ``baseline_m / 2`` left of the centre line, ``forward_m`` ahead of the body origin,
    ``height_m`` up, pitched down by ``pitch_rad``; the right camera is ``baseline_m`` along
    the left camera's +x (a rectified pair)."""
    p = np.asarray(body_xyz, float)
    n = len(p)
    cam2body = rot_y(pitch_rad) @ FORWARD_CAM2BODY
    out = []
    for side in (+0.5, -0.5):
        m = np.tile(np.eye(4), (n, 1, 1))
        for k in range(n):
            c, s = np.cos(yaw[k]), np.sin(yaw[k])
            b2w = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            m[k, :3, :3] = b2w @ cam2body
            m[k, :3, 3] = p[k] + b2w @ np.array([forward_m, side * baseline_m, height_m])
        out.append(m)
    return out[0], out[1]


# ------------------------------------------------------------------------------------ shading
@numba.njit(cache=True, nogil=True, inline="always")
def _hash01(ix: np.int64, iy: np.int64, seed: np.int64) -> float:
    """Uniform [0, 1) from a lattice cell and a seed (32-bit integer mixing; no period below
    2^32 cells)."""
    h = (np.uint32(ix & 0xFFFFFFFF) * np.uint32(374761393) + np.uint32(iy & 0xFFFFFFFF) * np.uint32(668265263)
         + np.uint32(seed & 0xFFFFFFFF) * np.uint32(2246822519)) & np.uint32(0xFFFFFFFF)
    h = np.uint32((h ^ (h >> np.uint32(13))) * np.uint32(1274126177))
    h = np.uint32(h ^ (h >> np.uint32(16)))
    h = np.uint32(h * np.uint32(2654435761))
    h = np.uint32(h ^ (h >> np.uint32(15)))
    return float(h) * (1.0 / 4294967296.0)


@numba.njit(cache=True, nogil=True, inline="always")
def _noise(x: float, y: float, seed: np.int64) -> float:
    """Value noise, zero mean, in [-1, 1], lattice spacing 1, smoothstep-interpolated."""
    fx, fy = np.floor(x), np.floor(y)
    ix, iy = np.int64(fx), np.int64(fy)
    tx, ty = x - fx, y - fy
    sx, sy = tx * tx * (3 - 2 * tx), ty * ty * (3 - 2 * ty)
    a = _hash01(ix, iy, seed)
    b = _hash01(ix + 1, iy, seed)
    c = _hash01(ix, iy + 1, seed)
    d = _hash01(ix + 1, iy + 1, seed)
    top = a + (b - a) * sx
    bot = c + (d - c) * sx
    return 2.0 * (top + (bot - top) * sy) - 1.0


@numba.njit(cache=True, nogil=True)
def _fbm(x: float, y: float, seed: np.int64, grain: float, octaves: int, roughness: float, footprint: float) -> float:
    """Band-limited fractal sum, finest octave ``grain`` m; octaves below 2 footprints fade."""
    total = 0.0
    norm = 0.0
    amp = 1.0
    lam = grain
    for o in range(octaves):
        w = min(max(lam / footprint - 1.0, 0.0), 1.0)  # 0 at lam <= fp, 1 at lam >= 2 fp
        if w > 0:
            total += w * amp * _noise(x / lam, y / lam, seed + 1013 * o)
        norm += amp
        amp *= roughness
        lam *= 2.0
    return total / norm * 2.0


@numba.njit(cache=True, nogil=True)
def _shade(rays: np.ndarray, rot: np.ndarray, origin: np.ndarray, f: float, t: float,
           edges: np.ndarray, params: np.ndarray, seeds: np.ndarray, sun: float, cloud_depth: float,
           cloud_speed: float, tree_seed: np.int64, out: np.ndarray) -> None:
    h, w = out.shape
    nreg = len(edges)
    for r in range(h):
        for c in range(w):
            dx = rot[0, 0] * rays[r, c, 0] + rot[0, 1] * rays[r, c, 1] + rot[0, 2] * rays[r, c, 2]
            dy = rot[1, 0] * rays[r, c, 0] + rot[1, 1] * rays[r, c, 1] + rot[1, 2] * rays[r, c, 2]
            dz = rot[2, 0] * rays[r, c, 0] + rot[2, 1] * rays[r, c, 1] + rot[2, 2] * rays[r, c, 2]
            horiz = np.sqrt(dx * dx + dy * dy)
            elev = np.arctan2(dz, horiz)
            az = np.arctan2(dy, dx)
            # tree line on the horizon: far (at infinity), its top edge a noisy function of azimuth
            top = 0.03 + 0.05 * (0.5 + 0.5 * _fbm(az * 40.0, 0.0, tree_seed, 1.0, 4, 1.3, 0.02))
            if dz >= 0 or -dz * 400.0 < origin[2]:  # above the horizon or ground beyond 400 m
                if elev < top:
                    v = 0.22 + 0.12 * _fbm(az * 200.0, elev * 200.0, tree_seed + 7, 0.7, 5, 1.0, 0.3)
                    out[r, c] = sun * v
                else:
                    out[r, c] = sun * (0.85 + 0.1 * min(elev / 0.5, 1.0))
                continue
            dist = -origin[2] / dz
            gx = origin[0] + dist * dx
            gy = origin[1] + dist * dy
            # ground footprint of a pixel (m): geometric mean of across (dist / f) and along the view
            # direction (that / sin grazing), so near ground keeps its grain and far ground blurs
            fp = dist / f / np.sqrt(max(-dz / np.sqrt(dx * dx + dy * dy + dz * dz), 0.02))
            # region: boundaries along x, wobbled by 1.5 m so they are not straight lines
            xb = gx + 1.5 * _noise(gy / 4.0, 0.5, np.int64(99))
            k = 0
            while k + 1 < nreg and edges[k + 1] <= xb:
                k += 1
            alb, con, grain, octs, rough, wind = (params[k, 0], params[k, 1], params[k, 2], int(params[k, 3]),
                                                  params[k, 4], params[k, 5])
            sx, sy = gx, gy
            if wind > 0:  # gusts travel along +x; the texture sways sideways and along
                ph = 2 * np.pi * (1.3 * t - gx / 6.0) + 0.7 * _noise(gx / 3.0, gy / 3.0, seeds[k] + 5)
                sx += wind * np.sin(ph)
                sy += 0.5 * wind * np.cos(1.3 * ph)
            tex = _fbm(sx, sy, seeds[k], grain, octs, rough, fp)
            v = alb * (1.0 + con * tex)
            cloud = 0.5 + 0.5 * _noise((gx - cloud_speed * t) / 25.0, gy / 25.0, tree_seed + 11)
            light = sun * (1.0 - cloud_depth * cloud * cloud)
            out[r, c] = min(max(v * light, 0.0), 1.0)


def camera_rays(width: int, height: int, fov_deg: float) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Unit-free pixel rays (H, W, 3) in the camera frame (x right, y down, z = 1) of a pinhole
    camera with horizontal ``fov_deg``, its focal length (px) and principal point (cx, cy) px."""
    if not (isinstance(width, (int, np.integer)) and isinstance(height, (int, np.integer)) and width >= 8
            and height >= 8):
        raise InputError(f"image size must be integers >= 8, got {width} x {height}")
    if not 1.0 < fov_deg < 179.0:
        raise InputError(f"fov_deg must be in (1, 179), got {fov_deg}")
    f = (width / 2.0) / np.tan(np.deg2rad(fov_deg) / 2.0)
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    rays = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u)], axis=-1)
    return np.ascontiguousarray(rays), float(f), (float(cx), float(cy))


def render_course(course: Course, cam2world: np.ndarray, t_s: float, *, width: int = 320, height: int = 240,
                  fov_deg: float = 90.0) -> np.ndarray:
    """Grey irradiance image (H, W) float32 0..1 of ``course`` seen from ``cam2world`` (4, 4)
    (camera x right, y down, z forward) at time ``t_s`` (s; moves grass and cloud shadows)."""
    m = np.asarray(cam2world, float)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise InputError(f"cam2world must be a finite (4, 4) matrix, got shape {m.shape}")
    if m[2, 3] <= 0:
        raise InputError(f"the camera must be above the ground (z > 0), got z = {m[2, 3]:g} m")
    rays, f, _ = _rays_cached(width, height, fov_deg)
    edges = np.array([r.x0_m for r in course.regions], float)
    params = np.array([[r.albedo, r.contrast, r.grain_m, r.octaves, r.roughness, r.wind_m] for r in course.regions])
    seeds = np.array([r.texture_seed for r in course.regions], np.int64)
    out = np.empty((height, width), np.float64)
    _shade(rays, np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]), f, float(t_s), edges, params,
           seeds, course.sun, course.cloud_depth, course.cloud_speed_mps, np.int64(course.treeline_seed), out)
    return out.astype(np.float32)


_RAYS: dict[tuple[int, int, float], tuple[np.ndarray, float, tuple[float, float]]] = {}


def _rays_cached(width: int, height: int, fov_deg: float) -> tuple[np.ndarray, float, tuple[float, float]]:
    key = (int(width), int(height), float(fov_deg))
    if key not in _RAYS:
        _RAYS[key] = camera_rays(width, height, fov_deg)
    return _RAYS[key]


def ground_texture(course: Course, x_m: np.ndarray, y_m: np.ndarray, *, footprint_m: float = 0.005,
                   t_s: float = 0.0) -> np.ndarray:
    """The course's ground reflectance (albedo x texture, no lighting) at world points
    ``x_m``, ``y_m`` (same shape, m), band-limited to ``footprint_m``; for tests and previews
    (e.g. checking that the texture does not repeat)."""
    x = np.asarray(x_m, float)
    y = np.asarray(y_m, float)
    if x.shape != y.shape:
        raise InputError(f"x_m {x.shape} and y_m {y.shape} differ in shape")
    idx = course.region_at(x.ravel())
    out = np.empty(x.size)
    for i, (xi, yi, k) in enumerate(zip(x.ravel(), y.ravel(), idx, strict=True)):
        r = course.regions[k]
        out[i] = r.albedo * (1.0 + r.contrast * _fbm(xi, yi, np.int64(r.texture_seed), r.grain_m, r.octaves,
                                                    r.roughness, footprint_m))
    del t_s
    return out.reshape(x.shape)


__all__ = ["COURSE_FAMILY_ID", "TERRAINS", "WELL_TEXTURED", "Course", "Region", "TerrainClass", "camera_poses",
           "camera_rays", "ground_texture", "make_course", "render_course", "route_poses", "route_xy"]
