"""Analytic ray casting against scene primitives (numpy, vectorised over rays).

Rays are given as separate component arrays (``ox, oy, oz, dx, dy, dz``, any equal shape,
float64, world frame) because that keeps every operation on contiguous arrays. Directions need
not be unit length: hit parameters ``t`` are in units of the direction's length, so with unit
directions ``t`` is the distance in metres. Each ``intersect_*`` function returns the nearest
hit in front of the origin (``t > EPS``; inf where none) and the unit normal of the surface
there on the side the ray comes from (``n . d < 0``). A ray that starts inside a box or
cylinder hits its inside face.

:func:`raycast` combines them for a whole scene; sensors (IR, sonar, rangefinder), laser
pointers and the tests of the renderer use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.errors import InputError
from focalnav.world.scene import Box, Cylinder, GroundPlane, Scene

EPS = 1e-9

Hit = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # t, nx, ny, nz


def plane_hits(oz, dz, height, *, normals: bool = True) -> Hit | np.ndarray:
    """Hits with horizontal planes z = ``height``; every argument broadcasts (e.g. rays as
    (N, 1) against planes as (1, P)). Returns ``t`` alone with ``normals=False``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - oz) / dz
    t = np.where(np.isfinite(t) & (t > EPS), t, np.inf)
    if not normals:
        return t
    zeros = np.zeros_like(t)
    return t, zeros, zeros.copy(), np.where(oz >= height, 1.0, -1.0) * np.ones_like(t)


def box_hits(ox, oy, oz, dx, dy, dz, cx, cy, cz, hx, hy, hz, cos_yaw, sin_yaw, *,
             normals: bool = True) -> Hit | np.ndarray:
    """Hits with boxes of centre (cx, cy, cz), half extents (hx, hy, hz) and yaw (as cos, sin),
    by the slab method in each box's frame. Every argument broadcasts (rays (N, 1) against
    boxes (1, P) gives (N, P)). Returns ``t`` alone with ``normals=False``."""
    c, s = cos_yaw, sin_yaw
    px, py, pz = ox - cx, oy - cy, oz - cz
    local_o = (c * px + s * py, -s * px + c * py, pz)
    local_d = (c * dx + s * dy, -s * dx + c * dy, dz)
    shape = np.broadcast_shapes(*(np.shape(v) for v in (*local_o, *local_d, hx, hy, hz)))
    t_near = np.full(shape, -np.inf)
    t_far = np.full(shape, np.inf)
    near_axis = np.zeros(shape, np.int8)
    far_axis = np.zeros(shape, np.int8)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, h in enumerate((hx, hy, hz)):
            o, d = local_o[axis], local_d[axis]
            t1 = (-h - o) / d
            t2 = (h - o) / d
            lo = np.fmin(t1, t2)
            hi = np.fmax(t1, t2)
            parallel = d == 0
            inside = np.abs(o) <= h
            lo = np.where(parallel, np.where(inside, -np.inf, np.inf), lo)
            hi = np.where(parallel, np.where(inside, np.inf, -np.inf), hi)
            closer = lo > t_near
            sooner = hi < t_far
            if normals:
                near_axis = np.where(closer, axis, near_axis)
                far_axis = np.where(sooner, axis, far_axis)
            t_near = np.where(closer, lo, t_near)
            t_far = np.where(sooner, hi, t_far)
    hit = (t_far >= t_near) & (t_far > EPS)
    from_outside = t_near > EPS
    t = np.where(hit, np.where(from_outside, t_near, t_far), np.inf)
    if not normals:
        return t
    axis = np.where(from_outside, near_axis, far_axis)
    d_axis = np.choose(axis, [np.broadcast_to(v, shape) for v in local_d])
    sign = np.where(hit, -np.sign(d_axis), 0.0)  # the face's normal on the ray's side
    lnx = np.where(axis == 0, sign, 0.0)
    lny = np.where(axis == 1, sign, 0.0)
    lnz = np.where(axis == 2, sign, 0.0)
    return t, c * lnx - s * lny, s * lnx + c * lny, lnz


def cylinder_hits(ox, oy, oz, dx, dy, dz, cx, cy, radius, z_min, z_max, *,
                  normals: bool = True) -> Hit | np.ndarray:
    """Hits with vertical cylinders (axis at (cx, cy), side and both caps); every argument
    broadcasts. Returns ``t`` alone with ``normals=False``."""
    px, py = ox - cx, oy - cy
    a = dx * dx + dy * dy
    b = 2 * (px * dx + py * dy)
    cc = px * px + py * py - radius * radius
    disc = b * b - 4 * a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        t0 = (-b - root) / (2 * a)
        t1 = (-b + root) / (2 * a)
    shape = np.shape(disc)
    side = np.full(shape, np.inf)
    for cand in (t1, t0):  # t0 (entry) wins where both are valid
        z = oz + cand * dz
        ok = np.isfinite(cand) & (cand > EPS) & (z >= z_min) & (z <= z_max) & (a > 0)
        side = np.where(ok, cand, side)
    best_t = side
    if normals:
        with np.errstate(invalid="ignore"):
            flip = np.where(cc < 0, -1.0, 1.0)  # from inside the normal faces the axis
            nx = (px + side * dx) / radius * flip
            ny = (py + side * dy) / radius * flip
        nz = np.zeros(shape)
    for z_cap in (z_max, z_min):
        with np.errstate(divide="ignore", invalid="ignore"):
            tc = (z_cap - oz) / dz
            qx, qy = px + tc * dx, py + tc * dy
        ok = np.isfinite(tc) & (tc > EPS) & (qx * qx + qy * qy <= radius * radius)
        better = ok & (tc < best_t)
        best_t = np.where(better, tc, best_t)
        if normals:
            nx = np.where(better, 0.0, nx)
            ny = np.where(better, 0.0, ny)
            nz = np.where(better, np.where(oz > z_cap, 1.0, -1.0), nz)
    if not normals:
        return best_t
    miss = ~np.isfinite(best_t)
    return best_t, np.where(miss, 0.0, nx), np.where(miss, 0.0, ny), np.where(miss, 0.0, nz)


def intersect_plane(ox, oy, oz, dx, dy, dz, plane: GroundPlane) -> Hit:
    """Hit of rays with the horizontal plane z = ``plane.height``."""
    return plane_hits(oz, dz, plane.height)


def intersect_box(ox, oy, oz, dx, dy, dz, box: Box) -> Hit:
    """Hit of rays with a (possibly yawed) box, by the slab method in the box's own frame."""
    return box_hits(ox, oy, oz, dx, dy, dz, *box.center, *(v / 2 for v in box.size),
                    np.cos(box.yaw), np.sin(box.yaw))


def intersect_cylinder(ox, oy, oz, dx, dy, dz, cyl: Cylinder) -> Hit:
    """Hit of rays with a vertical cylinder: its side and its top and bottom caps."""
    return cylinder_hits(ox, oy, oz, dx, dy, dz, *cyl.center_xy, cyl.radius, cyl.z_min, cyl.z_max)


def intersect(primitive, ox, oy, oz, dx, dy, dz) -> Hit:
    """Dispatch to the intersection function of ``primitive``'s type."""
    if isinstance(primitive, Box):
        return intersect_box(ox, oy, oz, dx, dy, dz, primitive)
    if isinstance(primitive, Cylinder):
        return intersect_cylinder(ox, oy, oz, dx, dy, dz, primitive)
    if isinstance(primitive, GroundPlane):
        return intersect_plane(ox, oy, oz, dx, dy, dz, primitive)
    raise InputError(f"cannot intersect {type(primitive).__name__}")


@dataclass(frozen=True)
class RayHits:
    """Nearest hits of N rays.

    Attributes
    ----------
    distance : ndarray (N,), float64, m along the unit direction; inf where nothing was hit
    point : ndarray (N, 3), float64, world frame (NaN where no hit)
    normal : ndarray (N, 3), float64, unit normal facing the ray (0 where no hit)
    object_id : ndarray (N,), int32 (0 where no hit)
    primitive : ndarray (N,), int32 index into ``scene.primitives`` (-1 where no hit)
    ir_dark : ndarray (N,), bool: the surface hit is invisible to IR sensors
    """

    distance: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    object_id: np.ndarray
    primitive: np.ndarray
    ir_dark: np.ndarray


def raycast(scene: Scene, origins: np.ndarray, directions: np.ndarray, *,
            max_distance: float = np.inf, skip_ir_dark: bool = False) -> RayHits:
    """Cast N rays into ``scene``.

    Parameters
    ----------
    origins, directions : array_like of shape (N, 3) or (3,), world frame (m)
        Directions are normalised here; zero directions are an error.
    max_distance : float
        Hits farther than this count as misses (m).
    skip_ir_dark : bool
        Ignore IR-dark surfaces, as an IR proximity sensor does (it sees what is behind).
    """
    o = np.atleast_2d(np.asarray(origins, dtype=float))
    d = np.atleast_2d(np.asarray(directions, dtype=float))
    if o.shape[-1] != 3 or d.shape[-1] != 3:
        raise InputError(f"origins and directions need shape (N, 3), got {o.shape}, {d.shape}")
    o, d = np.broadcast_arrays(o, d)
    if not (np.isfinite(o).all() and np.isfinite(d).all()):
        raise InputError("ray origins and directions must be finite")
    norm = np.linalg.norm(d, axis=1)
    if (norm == 0).any():
        raise InputError("ray directions must not be zero")
    d = d / norm[:, None]
    n = o.shape[0]
    best = np.full(n, np.inf)
    normal = np.zeros((n, 3))
    index = np.full(n, -1, np.int32)
    comps = (o[:, 0], o[:, 1], o[:, 2], d[:, 0], d[:, 1], d[:, 2])
    for k, prim in enumerate(scene.primitives):
        if skip_ir_dark and prim.material.ir_dark:
            continue
        t, nx, ny, nz = intersect(prim, *comps)
        closer = t < best
        best = np.where(closer, t, best)
        index = np.where(closer, k, index)
        normal[closer] = np.stack([nx, ny, nz], axis=1)[closer]
    far = best > max_distance
    best[far] = np.inf
    index[far] = -1
    normal[far] = 0.0
    hit = index >= 0
    point = np.where(hit[:, None], o + d * np.where(hit, best, 0.0)[:, None], np.nan)
    ids = np.array([p.object_id for p in scene.primitives] + [0], np.int32)
    dark = np.array([p.material.ir_dark for p in scene.primitives] + [False])
    return RayHits(distance=best, point=point, normal=normal, object_id=ids[index],
                   primitive=index, ir_dark=dark[index])
