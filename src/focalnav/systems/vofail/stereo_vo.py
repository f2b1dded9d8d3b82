"""Feature-based stereo visual odometry with OpenCV (the VO-failure paper's VO, substituted).

The paper runs DSO (direct sparse odometry), which is not available here; this module is the
stated substitute: a conventional feature-based stereo VO whose failures come from the scene
(too few distinctive corners on low-texture or dark ground, ambiguous matches on repetitive
texture, moving grass), never from injected errors.

Per frame:

1. ORB corners and descriptors (``cv2.ORB_create``) in the left and right images of a rectified
   pair; stereo matches are Hamming nearest neighbours restricted to the same row (within
   ``row_tol_px``) and a positive disparity; each is triangulated in the left camera frame:
   ``z = f b / d``, ``x = (u - cx) z / f``, ``y = (v - cy) z / f``. With
   ``subpixel="parabola"`` (``vofail-*-v3``) each match's disparity is refined to a fraction of
   a pixel (:func:`subpixel_disparity`: zero-mean SSD of a 7 x 7 window at whole-pixel
   disparities around the match, parabola through the minimum and its neighbours); the v2
   default ``"none"`` keeps whole-pixel disparities (ORB corners at full resolution).
2. Frame-to-frame: the previous frame's triangulated points are matched to the current left
   descriptors (Hamming, Lowe ratio test, within ``search_px`` of the pixel predicted by
   the last motion), and
   ``cv2.solvePnPRansac`` gives ``prev2cur``; the inliers are refined by
   ``cv2.solvePnPRefineLM``.
3. Tracking is lost for a frame when fewer than ``min_inliers`` inliers remain or the step is
   implausible (more than ``max_step_m``): like a lost tracker the pose then stays where it was,
   so the error grows with the distance driven while lost.

Frames: ``cam2world`` poses of the left camera (x right, y down, z forward), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose


@dataclass(frozen=True)
class StereoVOConfig:
    """Parameters of :class:`StereoVO`."""

    n_features: int = param(1000, "ORB features per image", ge=20, le=20000)
    fast_threshold: int = param(12, "ORB FAST threshold (grey levels)", ge=1, le=100)
    n_levels: int = param(1, "ORB pyramid levels (1: full-resolution corners, precise disparities)", ge=1, le=8)
    row_tol_px: float = param(1.5, "stereo matches within this many rows (rectified pair) (px)", gt=0)
    min_disparity_px: float = param(0.5, "smallest disparity triangulated (px)", gt=0)
    max_depth_m: float = param(40.0, "points farther than this are dropped (m)", gt=0)
    max_hamming: int = param(64, "largest descriptor distance of a match (bits)", ge=1, le=256)
    ratio: float = param(0.8, "Lowe ratio test of frame-to-frame matches", gt=0, le=1)
    search_px: float = param(30.0, "frame-to-frame search radius around the constant-velocity prediction (px)", gt=0)
    ransac_px: float = param(2.0, "PnP RANSAC reprojection threshold (px)", gt=0)
    ransac_iterations: int = param(200, "PnP RANSAC iterations", ge=10, le=100000)
    min_inliers: int = param(15, "tracking is lost below this many PnP inliers", ge=4)
    max_step_m: float = param(2.0, "tracking is lost when one frame moves more than this (m)", gt=0)
    relocalise: bool = param(True, "when the predicted window finds no pose, match against the whole image",
                             choices=(True, False))
    subpixel: str = param("none", "stereo disparity refinement: parabola (sub-pixel, v3) or none (whole pixels, v2)",
                          choices=("none", "parabola"))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class StereoVOStep:
    """One VO step.

    Attributes
    ----------
    cam2world : Pose, estimated left-camera pose (m) in the frame the VO was reset in
    tracked : bool, False when tracking was lost this frame (pose held)
    n_stereo : int, triangulated stereo matches in this frame
    n_matches : int, frame-to-frame matches tried by PnP
    n_inliers : int, PnP RANSAC inliers
    """

    cam2world: Pose
    tracked: bool
    n_stereo: int
    n_matches: int
    n_inliers: int


def _grey(image: object, what: str) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 2 or a.shape[0] < 16 or a.shape[1] < 16:
        raise InputError(f"{what} must be a 2-D grey image of at least 16 x 16 pixels, got shape {a.shape}")
    if a.dtype != np.uint8:
        if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
            raise InputError(f"{what} must be uint8 or finite numbers, got dtype {a.dtype} or NaN/inf values")
        a = np.clip(np.round(a), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(a)


def subpixel_disparity(left: np.ndarray, right: np.ndarray, cols: np.ndarray, rows: np.ndarray,
                       disparity_px: np.ndarray, *, half: int = 3, search: int = 2) -> np.ndarray:
    """Refine stereo disparities to a fraction of a pixel.

    For each left pixel (``cols``, ``rows``, whole pixels) the zero-mean SSD between its
    ``(2 half + 1)^2`` window and the right window at whole disparities ``round(d) - search ..
    round(d) + search`` is computed; a parabola through the smallest cost and its two
    neighbours gives the sub-pixel minimum. Where the minimum is at the edge of the search, the
    parabola is not a minimum, or a window leaves the image, the input disparity is kept.

    Parameters
    ----------
    left, right : ndarray (H, W), grey images of a rectified pair (right = left shifted by -d)
    cols, rows : ndarray (M,), int, left pixel positions
    disparity_px : ndarray (M,), float, whole-pixel (or rough) disparities, u_left - u_right

    Returns
    -------
    ndarray (M,), float, refined disparities (px)
    """
    L = np.asarray(left, np.float32)
    R = np.asarray(right, np.float32)
    c = np.asarray(cols).astype(int)
    r = np.asarray(rows).astype(int)
    d = np.asarray(disparity_px, float)
    out = d.copy()
    if len(d) == 0:
        return out
    d0 = np.round(d).astype(int)
    offs = np.arange(-half, half + 1)
    shifts = np.arange(-search - 1, search + 2)
    h, w = L.shape
    ok = ((r - half >= 0) & (r + half < h) & (c - half >= 0) & (c + half < w)
          & (c - d0 - search - 1 - half >= 0) & (c - d0 + search + 1 + half < w))
    if not ok.any():
        return out
    ci, ri, di = c[ok], r[ok], d0[ok]
    rr = ri[:, None, None] + offs[None, :, None]
    cc = ci[:, None, None] + offs[None, None, :]
    wl = L[rr, cc]
    wl = wl - wl.mean(axis=(1, 2), keepdims=True)
    costs = np.empty((len(ci), len(shifts)), np.float64)
    for j, sft in enumerate(shifts):
        wr = R[rr, cc - (di + sft)[:, None, None]]
        wr = wr - wr.mean(axis=(1, 2), keepdims=True)
        costs[:, j] = ((wl - wr) ** 2).sum(axis=(1, 2))
    best = np.argmin(costs[:, 1:-1], axis=1) + 1  # minimum inside -search..search
    i = np.arange(len(best))
    cm, c0, cp = costs[i, best - 1], costs[i, best], costs[i, best + 1]
    denom = cm - 2 * c0 + cp
    good = denom > 1e-9
    frac = np.where(good, 0.5 * (cm - cp) / np.where(good, denom, 1.0), 0.0)
    refined = di + shifts[best] + np.clip(frac, -0.5, 0.5)
    idx = np.flatnonzero(ok)
    out[idx[good]] = refined[good]
    return out


class StereoVO:
    """Feature-based stereo VO on a rectified pair: ``reset(cam2world, seed=...)``, then
    ``step(left, right)`` per frame.

    Parameters
    ----------
    focal_px : float, fx = fy (px)
    principal_point : (cx, cy) px
    baseline_m : float, right camera displaced by this along the left camera's +x (m)
    config : StereoVOConfig, optional
    """

    def __init__(self, focal_px: float, principal_point: tuple[float, float], baseline_m: float,
                 config: StereoVOConfig | None = None) -> None:
        for name, v in (("focal_px", focal_px), ("baseline_m", baseline_m)):
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v > 0):
                raise InputError(f"StereoVO {name} must be finite and > 0, got {v!r}")
        cx, cy = (float(c) for c in principal_point)
        self.f = float(focal_px)
        self.cx, self.cy = cx, cy
        self.baseline_m = float(baseline_m)
        self.K = np.array([[self.f, 0, cx], [0, self.f, cy], [0, 0, 1.0]])
        self.config = config or StereoVOConfig()
        self._orb = cv2.ORB_create(nfeatures=self.config.n_features, fastThreshold=self.config.fast_threshold,
                                   nlevels=self.config.n_levels)
        self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
        self.reset(Pose())

    def reset(self, cam2world: Pose, *, seed: int = 0) -> None:
        """Start (again) at ``cam2world``; forget the previous frame. ``seed`` seeds RANSAC."""
        if not isinstance(cam2world, Pose):
            raise InputError(f"StereoVO.reset needs a Pose, got {type(cam2world).__name__}")
        self.cam2world = cam2world
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._seed = int(seed)
        self._k = 0
        self._motion = Pose()  # last prev2cur, for the constant-velocity search window

    def _stereo(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Left keypoints (N, 2) px and descriptors, and the triangulated subset:
        (index into left keypoints (M,), points (M, 3) m in the left camera frame)."""
        c = self.config
        kl, dl = self._orb.detectAndCompute(left, None)
        kr, dr = self._orb.detectAndCompute(right, None)
        if dl is None or len(kl) == 0:
            return np.zeros((0, 2)), np.zeros((0, 32), np.uint8), np.zeros(0, int), np.zeros((0, 3))
        pl = np.array([k.pt for k in kl], float)
        if dr is None or len(kr) == 0:
            return pl, dl, np.zeros(0, int), np.zeros((0, 3))
        pr = np.array([k.pt for k in kr], float)
        disp = pl[:, None, 0] - pr[None, :, 0]
        ok = (np.abs(pl[:, None, 1] - pr[None, :, 1]) <= c.row_tol_px) & (disp >= c.min_disparity_px)
        mask = ok.astype(np.uint8)
        matches = self._matcher.knnMatch(dl, dr, k=2, mask=mask)
        pairs = []
        for m in matches:
            if not m or m[0].distance > c.max_hamming:
                continue
            if len(m) > 1 and m[0].distance > c.ratio * m[1].distance:
                continue  # ambiguous along the row (repetitive texture)
            pairs.append((m[0].queryIdx, m[0].trainIdx))
        if not pairs:
            return pl, dl, np.zeros(0, int), np.zeros((0, 3))
        ii, jj = np.array(pairs, int).T
        d = pl[ii, 0] - pr[jj, 0]
        if c.subpixel == "parabola":
            d = subpixel_disparity(left, right, np.round(pl[ii, 0]), np.round(pl[ii, 1]), d)
            d += pl[ii, 0] - np.round(pl[ii, 0])  # the refinement is at the whole left pixel
        with np.errstate(divide="ignore"):
            z = self.f * self.baseline_m / d
        keep = (d >= c.min_disparity_px) & (z <= c.max_depth_m)
        ii, z = ii[keep], z[keep]
        pts = np.column_stack([(pl[ii, 0] - self.cx) * z / self.f, (pl[ii, 1] - self.cy) * z / self.f, z])
        return pl, dl, ii, pts.reshape(-1, 3)

    def _track(self, ppix: np.ndarray, pdesc: np.ndarray, p3d: np.ndarray, pl: np.ndarray, dl: np.ndarray, *,
               windowed: bool) -> tuple[Pose | None, int, int]:
        """PnP of the previous frame's points against the current keypoints: (prev2cur or None
        when lost, matches tried, inliers). ``windowed`` restricts matches to ``search_px``
        around the constant-velocity prediction; otherwise any keypoint may match."""
        c = self.config
        if len(p3d) < 4 or len(pl) < 4:
            return None, 0, 0
        mask = None
        if windowed:
            pc = p3d @ self._motion.rotation.T + self._motion.translation
            z = np.maximum(pc[:, 2:3], 1e-3)
            pred = np.where(pc[:, 2:3] > 1e-3, pc[:, :2] / z * self.f + [self.cx, self.cy], ppix)
            mask = (np.abs(pred[:, None, :] - pl[None, :, :]).max(axis=2) <= c.search_px).astype(np.uint8)
        cand = self._matcher.knnMatch(pdesc, dl, k=2, mask=mask) if mask is not None else \
            self._matcher.knnMatch(pdesc, dl, k=2)
        obj, img = [], []
        for m in cand:
            if not m or m[0].distance > c.max_hamming:
                continue
            if len(m) > 1 and m[0].distance > c.ratio * m[1].distance:
                continue
            obj.append(p3d[m[0].queryIdx])
            img.append(pl[m[0].trainIdx])
        n_matches = len(obj)
        if n_matches < max(c.min_inliers, 6):
            return None, n_matches, 0
        cv2.setRNGSeed(self._seed * 100003 + self._k)
        obj_a, img_a = np.array(obj, np.float64), np.array(img, np.float64)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj_a, img_a, self.K, None, iterationsCount=c.ransac_iterations,
            reprojectionError=c.ransac_px, confidence=0.999, flags=cv2.SOLVEPNP_EPNP)
        if not ok or inl is None or len(inl) < c.min_inliers:
            return None, n_matches, 0 if inl is None else len(inl)
        inl = inl.reshape(-1)
        rvec, tvec = cv2.solvePnPRefineLM(obj_a[inl], img_a[inl], self.K, None, rvec, tvec)
        prev2cur = Pose(cv2.Rodrigues(rvec)[0], tvec.reshape(3))
        if not np.all(np.isfinite(prev2cur.translation)) or np.linalg.norm(prev2cur.translation) > c.max_step_m:
            return None, n_matches, len(inl)
        return prev2cur, n_matches, len(inl)

    def step(self, left: object, right: object) -> StereoVOStep:
        """Track one rectified stereo pair.

        Parameters
        ----------
        left, right : ndarray of shape (H, W), uint8 (or numbers 0..255), grey images
        """
        lg, rg = _grey(left, "left image"), _grey(right, "right image")
        if lg.shape != rg.shape:
            raise InputError(f"left {lg.shape} and right {rg.shape} images differ in shape")
        c = self.config
        pl, dl, sidx, pts = self._stereo(lg, rg)
        tracked, n_matches, n_inliers = self._prev is None, 0, 0
        if self._prev is not None:
            ppix, pdesc, p3d = self._prev
            prev2cur, n_matches, n_inliers = self._track(ppix, pdesc, p3d, pl, dl, windowed=True)
            if prev2cur is None and c.relocalise:
                # lost in the predicted window (e.g. the last motion was wrong): match anywhere
                prev2cur, n2, i2 = self._track(ppix, pdesc, p3d, pl, dl, windowed=False)
                n_matches, n_inliers = max(n_matches, n2), max(n_inliers, i2)
            if prev2cur is not None:
                self.cam2world = self.cam2world.compose(prev2cur.inverse())
                self._motion = prev2cur
                tracked = True
        self._prev = (pl[sidx], dl[sidx], pts)
        self._k += 1
        return StereoVOStep(self.cam2world, bool(tracked), len(sidx), n_matches, n_inliers)
