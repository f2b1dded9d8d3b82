"""Distances of a few rays, vectorised over the scene's primitives (for range sensors).

:func:`focalnav.world.raycast.raycast` loops over primitives in Python and vectorises over
rays, which suits a camera's 65 536 rays. A range sensor casts 1-13 rays per step, where that
loop's per-primitive overhead dominates; :class:`RangeCaster` instead stacks every box,
cylinder and ground plane of a scene into arrays once and intersects all (ray, primitive)
pairs in one pass. It uses the same formulas as :mod:`focalnav.world.raycast` (slabs for
yawed boxes, quadratic plus caps for vertical cylinders; a ray starting inside a primitive
hits its inside face) and returns distances only; the tests check it against ``raycast``.
"""

from __future__ import annotations

import numpy as np

from focalnav.core.errors import InputError
from focalnav.world.raycast import EPS
from focalnav.world.scene import Box, Cylinder, GroundPlane, Scene


class RangeCaster:
    """Precomputed primitive arrays of ``scene`` for :meth:`distances`."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        boxes = [p for p in scene.primitives if isinstance(p, Box)]
        cyls = [p for p in scene.primitives if isinstance(p, Cylinder)]
        planes = [p for p in scene.primitives if isinstance(p, GroundPlane)]
        self._bc = np.array([b.center for b in boxes], float).reshape(-1, 3)
        self._bh = np.array([b.size for b in boxes], float).reshape(-1, 3) / 2
        yaw = np.array([b.yaw for b in boxes], float)
        self._bcos, self._bsin = np.cos(yaw), np.sin(yaw)
        self._bdark = np.array([b.material.ir_dark for b in boxes], bool)
        self._cc = np.array([c.center_xy for c in cyls], float).reshape(-1, 2)
        self._cr = np.array([c.radius for c in cyls], float)
        self._cz = np.array([(c.z_min, c.z_max) for c in cyls], float).reshape(-1, 2)
        self._cdark = np.array([c.material.ir_dark for c in cyls], bool)
        self._ph = np.array([p.height for p in planes], float)
        self._pdark = np.array([p.material.ir_dark for p in planes], bool)

    def distances(self, origins: np.ndarray, directions: np.ndarray, *, max_distance: float = np.inf,
                  skip_ir_dark: bool = False, skip_ground: bool = False) -> np.ndarray:
        """Distance (m) along each ray to the nearest surface; inf where none within
        ``max_distance``.

        Parameters
        ----------
        origins, directions : array_like of shape (N, 3), world frame; directions are normalised
        skip_ir_dark : ignore IR-dark primitives; skip_ground : ignore ground planes

        Returns
        -------
        ndarray of shape (N,), float64, m
        """
        o = np.atleast_2d(np.asarray(origins, dtype=float))
        d = np.atleast_2d(np.asarray(directions, dtype=float))
        o, d = np.broadcast_arrays(o, d)
        if o.shape[-1] != 3 or not (np.isfinite(o).all() and np.isfinite(d).all()):
            raise InputError("ray origins and directions must be finite (N, 3) arrays")
        norm = np.linalg.norm(d, axis=1)
        if (norm == 0).any():
            raise InputError("ray directions must not be zero")
        d = d / norm[:, None]
        best = np.full(len(o), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            if len(self._bc):
                best = np.minimum(best, self._boxes(o, d, skip_ir_dark))
            if len(self._cc):
                best = np.minimum(best, self._cylinders(o, d, skip_ir_dark))
            if len(self._ph) and not skip_ground:
                t = (self._ph[None, :] - o[:, 2:3]) / d[:, 2:3]
                t = np.where(np.isfinite(t) & (t > EPS), t, np.inf)
                if skip_ir_dark:
                    t[:, self._pdark] = np.inf
                best = np.minimum(best, t.min(axis=1))
        best[best > max_distance] = np.inf
        return best

    def _boxes(self, o: np.ndarray, d: np.ndarray, skip_dark: bool) -> np.ndarray:
        c, s = self._bcos[None, :], self._bsin[None, :]
        px = o[:, 0:1] - self._bc[None, :, 0]
        py = o[:, 1:2] - self._bc[None, :, 1]
        pz = o[:, 2:3] - self._bc[None, :, 2]
        lo = (c * px + s * py, -s * px + c * py, np.broadcast_to(pz, px.shape))
        ld = (c * d[:, 0:1] + s * d[:, 1:2], -s * d[:, 0:1] + c * d[:, 1:2],
              np.broadcast_to(d[:, 2:3], px.shape))
        t_near = np.full(px.shape, -np.inf)
        t_far = np.full(px.shape, np.inf)
        for axis in range(3):
            oa, da, h = lo[axis], ld[axis], self._bh[None, :, axis]
            t1 = (-h - oa) / da
            t2 = (h - oa) / da
            near = np.fmin(t1, t2)
            far = np.fmax(t1, t2)
            parallel = da == 0
            inside = np.abs(oa) <= h
            near = np.where(parallel, np.where(inside, -np.inf, np.inf), near)
            far = np.where(parallel, np.where(inside, np.inf, -np.inf), far)
            t_near = np.maximum(t_near, near)
            t_far = np.minimum(t_far, far)
        hit = (t_far >= t_near) & (t_far > EPS)
        t = np.where(hit, np.where(t_near > EPS, t_near, t_far), np.inf)
        if skip_dark:
            t[:, self._bdark] = np.inf
        return t.min(axis=1)

    def _cylinders(self, o: np.ndarray, d: np.ndarray, skip_dark: bool) -> np.ndarray:
        px = o[:, 0:1] - self._cc[None, :, 0]
        py = o[:, 1:2] - self._cc[None, :, 1]
        dx, dy, dz, oz = d[:, 0:1], d[:, 1:2], d[:, 2:3], o[:, 2:3]
        r = self._cr[None, :]
        zmin, zmax = self._cz[None, :, 0], self._cz[None, :, 1]
        a = dx * dx + dy * dy
        b = 2 * (px * dx + py * dy)
        cc = px * px + py * py - r * r
        disc = b * b - 4 * a * cc
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        best = np.full(px.shape, np.inf)
        for cand in ((-b + root) / (2 * a), (-b - root) / (2 * a)):
            z = oz + cand * dz
            ok = np.isfinite(cand) & (cand > EPS) & (z >= zmin) & (z <= zmax) & (a > 0)
            best = np.where(ok, cand, best)
        for z_cap in (zmax, zmin):
            tc = (z_cap - oz) / dz
            qx, qy = px + tc * dx, py + tc * dy
            ok = np.isfinite(tc) & (tc > EPS) & (qx * qx + qy * qy <= r * r)
            best = np.where(ok & (tc < best), tc, best)
        if skip_dark:
            best[:, self._cdark] = np.inf
        return best.min(axis=1)


__all__ = ["RangeCaster"]
