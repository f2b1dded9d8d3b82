"""Training data of the stereo mapping: corners of both images matched by SSD.

Shi-Tomasi corners (``cv2.goodFeaturesToTrack``) in both images inside the region of interest
(ROI) of obstacle-free frames, matched by SSD (sum of squared differences) of
``(2 ssd_half + 1)^2`` windows. A left corner's candidates are the right corners with
``u_left - u_right`` in ``[min_disparity, max_disparity]`` and ``|v_right - v_left| <= max_dy``;
a match must be the best candidate both ways (mutual), and unique (best SSD < ``uniqueness`` x
the best SSD of candidates more than 2 px away). The right position is then refined by a dense
SSD search within +-``refine_px`` and a parabola through the SSD minimum in u and v (sub-pixel).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.systems.stereo.config import Roi, StereoConfig, as_grey, check_pair, check_roi


def detect_corners(image: np.ndarray, roi: Roi, config: StereoConfig = StereoConfig()) -> np.ndarray:  # noqa: B008
    """Shi-Tomasi corners of ``image`` inside ``roi`` whose SSD window fits in the image.

    Returns
    -------
    ndarray of shape (N, 2), float64, (u, v) pixel positions (integers), strongest first
    """
    import cv2

    img = as_grey(image)
    roi = check_roi(roi, img.shape)
    x0, y0, x1, y1 = roi
    mask = np.zeros(img.shape, np.uint8)
    mask[y0:y1, x0:x1] = 255
    pts = cv2.goodFeaturesToTrack(img, config.max_corners, config.corner_quality,
                                  config.corner_distance, mask=mask, blockSize=3)
    if pts is None:
        return np.zeros((0, 2))
    pts = pts.reshape(-1, 2).astype(np.float64)
    h = config.ssd_half + config.refine_px + 1
    keep = ((pts[:, 0] >= h) & (pts[:, 0] < img.shape[1] - h) & (pts[:, 1] >= h)
            & (pts[:, 1] < img.shape[0] - h))
    return pts[keep]


def _patches(img: np.ndarray, pts: np.ndarray, half: int) -> np.ndarray:
    """(N, (2 half + 1)^2) float64 windows of ``img`` centred on integer points (u, v)."""
    if len(pts) == 0:
        return np.zeros((0, (2 * half + 1) ** 2))
    off = np.arange(-half, half + 1)
    u = pts[:, 0].round().astype(int)
    v = pts[:, 1].round().astype(int)
    rows = v[:, None, None] + off[None, :, None]
    cols = u[:, None, None] + off[None, None, :]
    return img[rows, cols].reshape(len(pts), -1).astype(np.float64)


def ssd_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SSD of every window of ``a`` (N, K) against every window of ``b`` (M, K): (N, M)."""
    return np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0)


@dataclass(frozen=True, eq=False)
class Matches:
    """Matched points of a stereo pair.

    Attributes
    ----------
    left, right : ndarray of shape (M, 2), float64, (u, v) px in the left / right image
    ssd : ndarray of shape (M,), float64, SSD at the refined match (grey levels^2)
    n_left, n_right : corners found in each image
    """

    left: np.ndarray
    right: np.ndarray
    ssd: np.ndarray
    n_left: int = 0
    n_right: int = 0

    def __len__(self) -> int:
        return len(self.left)


def _parabola(c_minus: float, c0: float, c_plus: float) -> float:
    den = c_minus - 2.0 * c0 + c_plus
    return 0.0 if den <= 0 else float(np.clip(0.5 * (c_minus - c_plus) / den, -0.5, 0.5))


def match_corners(left: Any, right: Any, roi: Roi, config: StereoConfig = StereoConfig()) -> Matches:  # noqa: B008
    """Corners of both images in ``roi`` matched by SSD (module docstring)."""
    left, right = check_pair(left, right)
    roi = check_roi(roi, left.shape)
    cl = detect_corners(left, roi, config)
    cr = detect_corners(right, roi, config)
    empty = Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), len(cl), len(cr))
    if len(cl) == 0 or len(cr) == 0:
        return empty
    h = config.ssd_half
    pl, pr = _patches(left, cl, h), _patches(right, cr, h)
    ssd = ssd_matrix(pl, pr)
    disp = cl[:, None, 0] - cr[None, :, 0]
    dy = np.abs(cr[None, :, 1] - cl[:, None, 1])
    ok = (disp >= config.min_disparity) & (disp <= config.max_disparity) & (dy <= config.max_dy)
    cost = np.where(ok, ssd, np.inf)
    best_r = np.argmin(cost, axis=1)
    best_l = np.argmin(cost, axis=0)
    idx = np.arange(len(cl))
    best = cost[idx, best_r]
    # uniqueness: the best candidate more than 2 px from the winner
    far = np.hypot(cr[None, :, 0] - cr[best_r][:, None, 0], cr[None, :, 1] - cr[best_r][:, None, 1]) > 2.0
    second = np.where(far, cost, np.inf).min(axis=1)
    good = np.isfinite(best) & (best_l[best_r] == idx) & (best < config.uniqueness * second)
    sel = idx[good]
    if len(sel) == 0:
        return empty
    out_r, out_ssd = refine_matches(left, right, cl[sel], cr[best_r[sel]], config, patches=pl[sel])
    return Matches(cl[sel].copy(), out_r, out_ssd, len(cl), len(cr))


def refine_matches(left: np.ndarray, right: np.ndarray, points_left: np.ndarray, guess_right: np.ndarray,
                   config: StereoConfig = StereoConfig(), *,  # noqa: B008
                   patches: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Right positions (N, 2) of left points (N, 2, integers) by a dense SSD search within
    +-``refine_px`` of ``guess_right`` (rounded) and a parabola through the minimum in u and v;
    returns them and the SSD (N,) there. A guess whose search window leaves the right image
    keeps its position with SSD inf."""
    h, r = config.ssd_half, config.refine_px
    pl = _patches(left, points_left, h) if patches is None else patches
    out_r = np.asarray(guess_right, np.float64).copy()
    out_ssd = np.full(len(out_r), np.inf)
    if len(out_r) == 0:
        return out_r, out_ssd
    offs = np.arange(-r - 1, r + 2)
    n_off = len(offs)
    gu, gv = np.rint(out_r[:, 0]).astype(int), np.rint(out_r[:, 1]).astype(int)
    reach = h + r + 1
    H, W = right.shape
    inside = (gu >= reach) & (gu < W - reach) & (gv >= reach) & (gv < H - reach)
    if r == 0:
        out_ssd[inside] = ((_patches(right, out_r[inside], h) - pl[inside]) ** 2).sum(1)
        return out_r, out_ssd
    for n in np.nonzero(inside)[0]:
        u, v = gu[n], gv[n]
        grid = np.array([[u + du, v + dv] for dv in offs for du in offs], float)
        c = ((_patches(right, grid, h) - pl[n]) ** 2).sum(1).reshape(n_off, n_off)
        inner = c[1:-1, 1:-1]
        k = int(np.argmin(inner))
        jv, ju = divmod(k, inner.shape[1])
        jv, ju = jv + 1, ju + 1
        su = _parabola(c[jv, ju - 1], c[jv, ju], c[jv, ju + 1])
        sv = _parabola(c[jv - 1, ju], c[jv, ju], c[jv + 1, ju])
        out_r[n] = (u + offs[ju] + su, v + offs[jv] + sv)
        out_ssd[n] = c[jv, ju]
    return out_r, out_ssd


def row_best_disparity(left: np.ndarray, right: np.ndarray, points_left: np.ndarray,
                       config: StereoConfig = StereoConfig(), *,  # noqa: B008
                       rows: np.ndarray | None = None) -> np.ndarray:
    """Integer disparity ``u_left - u_right`` (N,) of the best SSD match of each left point
    (N, 2, integers) along the right image's row ``rows`` (default: the point's row) over
    ``[min_disparity, max_disparity]``; NaN where no candidate window fits in the image.
    A guided match must agree with it: on a near-uniform surface the SSD has a minimum close
    to any guess, but its best match along the row lies where the surface really is."""
    h = config.ssd_half
    n = len(points_left)
    out = np.full(n, np.nan)
    if n == 0:
        return out
    H, W = right.shape
    pl = _patches(left, points_left, h)
    ds = np.arange(int(np.ceil(config.min_disparity)), int(np.floor(config.max_disparity)) + 1)
    v = np.rint(points_left[:, 1] if rows is None else rows).astype(int)
    best = np.full(n, np.inf)
    for d in ds:
        u = np.rint(points_left[:, 0]).astype(int) - d
        ok = (u >= h) & (u < W - h) & (v >= h) & (v < H - h)
        if not ok.any():
            continue
        c = np.full(n, np.inf)
        c[ok] = ((_patches(right, np.c_[u[ok], v[ok]], h) - pl[ok]) ** 2).sum(1)
        better = c < best
        best[better] = c[better]
        out[better] = d
    return out
