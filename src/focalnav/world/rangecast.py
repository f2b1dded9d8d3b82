"""Distances of a few rays, vectorised over the scene's primitives (for range sensors).

:func:`focalnav.world.raycast.raycast` loops over primitives in Python and vectorises over
rays, which suits a camera's 65 536 rays. A range sensor casts 1-13 rays per step, where that
loop's per-primitive overhead dominates; :class:`RangeCaster` instead stacks every box,
cylinder and ground plane of a scene into arrays once and intersects all (ray, primitive)
pairs in one pass, with the same broadcasting kernels as :mod:`focalnav.world.raycast`
(``box_hits``, ``cylinder_hits``, ``plane_hits``), returning distances only; the tests check
it against ``raycast``.
"""

from __future__ import annotations

import numpy as np

from focalnav.core.errors import InputError
from focalnav.world.raycast import box_hits, cylinder_hits, plane_hits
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
                t = plane_hits(o[:, 2:3], d[:, 2:3], self._ph[None, :], normals=False)
                if skip_ir_dark:
                    t[:, self._pdark] = np.inf
                best = np.minimum(best, t.min(axis=1))
        best[best > max_distance] = np.inf
        return best

    def _boxes(self, o: np.ndarray, d: np.ndarray, skip_dark: bool) -> np.ndarray:
        rays = [v[:, None] for v in (*o.T, *d.T)]
        prims = [v[None, :] for v in (*self._bc.T, *self._bh.T, self._bcos, self._bsin)]
        t = box_hits(*rays, *prims, normals=False)
        if skip_dark:
            t[:, self._bdark] = np.inf
        return t.min(axis=1)

    def _cylinders(self, o: np.ndarray, d: np.ndarray, skip_dark: bool) -> np.ndarray:
        rays = [v[:, None] for v in (*o.T, *d.T)]
        prims = [v[None, :] for v in (*self._cc.T, self._cr, *self._cz.T)]
        t = cylinder_hits(*rays, *prims, normals=False)
        if skip_dark:
            t[:, self._cdark] = np.inf
        return t.min(axis=1)


__all__ = ["RangeCaster"]
