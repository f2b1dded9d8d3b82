"""The remap table: the left image resampled onto the right image's grid through the mapping.

The remapped left image ``X`` lives on the right image's pixel grid: ``X(p) = L(f^-1(p))``. For
every ROI pixel ``p`` the network is inverted once by Newton's method (its Jacobian is
analytic), giving the left source position; the table (:func:`build_remap_table`) stores the
bilinear indices and weights. Each frame is then a gather (:func:`remap`), never a network
evaluation (REFERENCE.md section 5: ~93 ms per frame).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.systems.stereo.config import Roi, as_grey, check_roi
from focalnav.systems.stereo.mapping import StereoMapping


@dataclass(frozen=True, eq=False)
class RemapTable:
    """Lookup table of the remap over an ROI of the right image.

    Attributes
    ----------
    roi : (x0, y0, x1, y1)
    source : ndarray (h, w, 2), float32, left-image (u, v) that maps to each ROI pixel
    valid : ndarray (h, w), bool, the source lies inside the left image (bilinear support)
    index : ndarray (h, w, 4), int64, flat left-image indices of the 4 bilinear neighbours
    weight : ndarray (h, w, 4), float32, their weights (0 where not valid)
    image_shape : (H, W)
    cv_maps : (map1, map2), the same table in OpenCV's fixed-point form (``cv2.convertMaps``,
        CV_16SC2: positions quantised to 1/32 px) for the fast ``cv2.remap`` path
    """

    roi: Roi
    source: np.ndarray
    valid: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    image_shape: tuple[int, int]
    cv_maps: tuple[np.ndarray, np.ndarray]


def invert_mapping(mapping: Any, targets: np.ndarray, *, iterations: int = 12,
                   tol_px: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Left points whose image under ``mapping`` (an MLP or StereoMapping) is ``targets``.

    Newton's method from ``targets`` shifted by the mean offset of the map there, with the
    network's analytic Jacobian. Returns (points (N, 2), converged (N,) bool: residual
    < ``tol_px``)."""
    net = mapping.net if isinstance(mapping, StereoMapping) else mapping
    q = np.asarray(targets, np.float64)
    p = q - (net(q) - q).mean(axis=0)
    for _ in range(iterations):
        r = net(p) - q
        if np.abs(r).max() < 1e-6:
            break
        J = net.jacobian(p)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        det = np.where(np.abs(det) < 1e-12, 1e-12, det)
        du = (J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1]) / det
        dv = (-J[:, 1, 0] * r[:, 0] + J[:, 0, 0] * r[:, 1]) / det
        p = p - np.stack([du, dv], axis=1)
    res = np.linalg.norm(net(p) - q, axis=1)
    return p, res < tol_px


def table_from_source(source: np.ndarray, valid: np.ndarray, roi: Roi, image_shape: tuple[int, int]) -> RemapTable:
    """Bilinear indices and weights of source positions (h, w, 2) in an image of ``image_shape``."""
    H, W = image_shape
    u, v = source[..., 0].astype(np.float64), source[..., 1].astype(np.float64)
    inside = valid & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    u = np.where(inside, u, 0.0)
    v = np.where(inside, v, 0.0)
    u0 = np.minimum(np.floor(u).astype(np.int64), W - 2) if W > 1 else np.zeros_like(u, np.int64)
    v0 = np.minimum(np.floor(v).astype(np.int64), H - 2) if H > 1 else np.zeros_like(v, np.int64)
    fu, fv = u - u0, v - v0
    index = np.stack([v0 * W + u0, v0 * W + u0 + 1, (v0 + 1) * W + u0, (v0 + 1) * W + u0 + 1], axis=-1)
    weight = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv], axis=-1)
    weight = np.where(inside[..., None], weight, 0.0).astype(np.float32)
    import cv2

    src = np.asarray(source, np.float32).copy()
    sx = np.where(inside, src[..., 0], -10.0).astype(np.float32)
    sy = np.where(inside, src[..., 1], -10.0).astype(np.float32)
    maps = cv2.convertMaps(sx, sy, cv2.CV_16SC2)
    for a in (src, inside, index, weight, *maps):
        a.setflags(write=False)
    return RemapTable(roi, src, inside, index, weight, (H, W), maps)


def build_remap_table(mapping: Any, roi: Roi, image_shape: tuple[int, int]) -> RemapTable:
    """The LUT of the remap (module docstring): the network inverted once per ROI pixel."""
    roi = check_roi(roi, image_shape)
    x0, y0, x1, y1 = roi
    vv, uu = np.mgrid[y0:y1, x0:x1]
    q = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
    p, ok = invert_mapping(mapping, q)
    h, w = y1 - y0, x1 - x0
    return table_from_source(p.reshape(h, w, 2), ok.reshape(h, w), roi, tuple(image_shape))  # type: ignore[arg-type]


def remap(image: Any, table: RemapTable, *, backend: str = "numpy") -> np.ndarray:
    """The left image resampled through ``table``: (h, w) float32 over the table's ROI, 0 where
    the table is not valid. ``backend="numpy"``: the table's bilinear indices and weights
    (exact); ``"opencv"``: ``cv2.remap`` of its fixed-point maps (1/32 px steps, faster)."""
    img = as_grey(image, "left image")
    if img.shape != table.image_shape:
        raise InputError(f"image is {img.shape}, the remap table was built for {table.image_shape}")
    if backend == "opencv":
        import cv2

        out = cv2.remap(img, table.cv_maps[0], table.cv_maps[1], cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        return np.where(table.valid, out, np.float32(0.0))
    if backend != "numpy":
        raise InputError(f"remap backend must be numpy or opencv, got {backend!r}")
    flat = img.ravel()
    return np.einsum("hwk,hwk->hw", flat[table.index], table.weight, dtype=np.float32)
