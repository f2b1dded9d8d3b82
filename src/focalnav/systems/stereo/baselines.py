"""Calibrated baselines for the stereo system: stereo IPM (GOLD) and v-disparity (Labayrade).

Both need what the learned mapping avoids: the true calibration
(:class:`~focalnav.systems.stereo.sim.RoadCalibration`) and, for v-disparity, a rectified pair.
Each returns a :class:`~focalnav.systems.stereo.detector.StereoDetection` with a score per sub-region
(left-front, front, right-front of the ROI in the right image) and the same decision rule.

- **IPM** (:class:`IpmDetector`, Bertozzi & Broggi 1998): both images are remapped to a
  bird's-eye grid of the road plane (``cv2.warpPerspective`` with the road-plane homography
  ``K R' [e1 e2 -o]`` of each camera), and compared: the per-sub-region score is NProd of the
  two IPM images over the grid cells whose road point the right camera sees inside that
  sub-region (threshold T as for the network), the difference image is ``|IPM_L - IPM_R|``.
  The grid covers the right ROI's footprint on the road (``cell_m`` cells).
- **v-disparity** (:class:`VDisparityDetector`, Labayrade 2002): OpenCV StereoSGBM (3-way) or
  StereoBM disparity of the right image (both images mirrored so the right one is the
  reference), the v-disparity histogram over the ROI's rows, the road line ``d = a v + b`` by
  a deterministic RANSAC over the rows' histogram peaks and a least-squares refit, and
  obstacle pixels where the disparity exceeds the road's at that row by more than
  ``margin_px``. A sub-region holds an obstacle when such pixels make up at least
  ``min_fraction`` of its pixels with a valid disparity; the score is 1 minus that fraction.
  ``downsample`` (2 or 4: the pair reduced by ``cv2.pyrDown`` first) and ``roi_rows`` (match
  only the ROI's rows and a block of context) make it cheaper
  (:data:`~focalnav.systems.stereo.fused.HALF_VDISP`); the ROI, the disparities and the debug
  images (``images=True``: the ROI's disparity and obstacle mask) are then in reduced pixels.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.stereo.config import Roi, check_pair, check_roi, subregions
from focalnav.systems.stereo.detector import StereoDetection, decide
from focalnav.systems.stereo.sim import RoadCalibration


def road_homography(K: np.ndarray, cam2road) -> np.ndarray:
    """(3, 3) homography from road-plane points (x, y, 1) (m, z = 0) to image pixels (u, v, 1)."""
    R, o = cam2road.rotation, cam2road.translation
    A = np.column_stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], -o])
    return np.asarray(K, float) @ R.T @ A


@dataclass(frozen=True)
class IpmConfig:
    """IPM baseline settings."""

    cell_m: float = param(0.05, "bird's-eye grid cell (m)", gt=0)
    threshold: float = param(0.95, "NProd threshold T per sub-region", gt=0, le=1)
    front_action: str = param("stop", "decision for an obstacle in front", choices=("stop", "turn"))

    def __post_init__(self) -> None:
        validate(self)


class IpmDetector:
    """Stereo IPM with the true calibration (module docstring)."""

    def __init__(self, calibration: RoadCalibration, roi: Roi, image_shape: tuple[int, int],
                 config: IpmConfig = IpmConfig()) -> None:
        self.config = config
        self.roi = check_roi(roi, image_shape)
        self.image_shape = tuple(image_shape)
        Hl = road_homography(calibration.K, calibration.left2road)
        Hr = road_homography(calibration.K, calibration.right2road)
        x0, y0, x1, y1 = self.roi
        corners = np.array([[x0, y0, 1], [x1 - 1, y0, 1], [x0, y1 - 1, 1], [x1 - 1, y1 - 1, 1]], float)
        g = corners @ np.linalg.inv(Hr).T
        if np.any(g[:, 2] * np.sign(g[0, 2]) <= 0):
            raise InputError("the ROI reaches above the horizon: IPM needs it on the road")
        xy = g[:, :2] / g[:, 2:3]
        c = config.cell_m
        xmin, xmax = xy[:, 0].min(), xy[:, 0].max()
        ymin, ymax = xy[:, 1].min(), xy[:, 1].max()
        nx = int(np.ceil((xmax - xmin) / c)) + 1
        ny = int(np.ceil((ymax - ymin) / c)) + 1
        if nx * ny > 4_000_000:
            raise InputError(f"IPM grid of {nx} x {ny} cells is too large; raise cell_m")
        # grid pixel (col j, row i): x = xmax - i c (far at the top), y = ymax - j c (left at the left)
        G = np.array([[0.0, -c, xmax], [-c, 0.0, ymax], [0.0, 0.0, 1.0]])
        self._Ml, self._Mr = Hl @ G, Hr @ G
        rows, cols = nx, ny
        ii, jj = np.mgrid[0:rows, 0:cols]
        pix = np.stack([jj.ravel(), ii.ravel(), np.ones(ii.size)], axis=1) @ self._Mr.T
        u, v = pix[:, 0] / pix[:, 2], pix[:, 1] / pix[:, 2]
        # which sub-region of the right image each cell falls in (-1: none)
        region = np.full(ii.size, -1)
        for k, (a, b0, b, b1) in enumerate(subregions(self.roi)):
            region[(u >= a - 0.5) & (u < b - 0.5) & (v >= b0 - 0.5) & (v < b1 - 0.5) & (pix[:, 2] > 0)] = k
        self.region = region.reshape(rows, cols)
        self.grid_shape = (rows, cols)

    def birdseye(self, image: np.ndarray, which: str) -> np.ndarray:
        """IPM image (rows, cols) float32 of ``image`` seen by the ``"left"`` or ``"right"`` camera."""
        import cv2

        M = self._Ml if which == "left" else self._Mr
        rows, cols = self.grid_shape
        return cv2.warpPerspective(np.asarray(image, np.float32), M, (cols, rows),
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)

    def step(self, left: np.ndarray, right: np.ndarray, *, images: bool = False) -> StereoDetection:
        left, right = check_pair(left, right)
        if left.shape != self.image_shape:
            raise InputError(f"images are {left.shape}, the detector was set up for {self.image_shape}")
        start = time.perf_counter()
        a, b = self.birdseye(left, "left"), self.birdseye(right, "right")
        valid = (a > 0) | (b > 0)
        r = np.array([_masked_nprod(a, b, (self.region == k) & valid) for k in range(3)])
        obstacle = ~(r >= self.config.threshold)
        decision = decide(obstacle, r, self.config.front_action)
        elapsed = time.perf_counter() - start
        return StereoDetection(r, obstacle, decision, elapsed, a if images else None,
                               np.abs(a - b) if images else None)


def _masked_nprod(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    x, y = a[mask].astype(np.float64), b[mask].astype(np.float64)
    if x.size == 0:
        return float("nan")
    den = np.sqrt((x * x).sum() * (y * y).sum())
    return 1.0 if den == 0 else float((x * y).sum() / den)


@dataclass(frozen=True)
class VDisparityConfig:
    """v-disparity baseline settings."""

    matcher: str = param("sgbm", "OpenCV matcher: sgbm (3-way) or bm", choices=("sgbm", "bm"))
    num_disparities: int = param(64, "disparity search range (multiple of 16)", ge=16, le=512)
    block_size: int = param(5, "matching block (odd); BM uses max(9, this + 4)", ge=3, le=51)
    margin_px: float = param(2.0, "disparity above the road line that marks an obstacle (px)", gt=0)
    min_fraction: float = param(0.05, "obstacle pixels (of valid ones) that flag a sub-region", gt=0, le=1)
    inlier_px: float = param(1.5, "RANSAC inlier distance of a row's peak to the road line (px)", gt=0)
    front_action: str = param("stop", "decision for an obstacle in front", choices=("stop", "turn"))
    downsample: int = param(1, "match on the pair reduced by this factor (cv2.pyrDown per halving: 1, 2 or 4);"
                            " the ROI, disparities and margin_px / inlier_px are then in reduced pixels", ge=1, le=4)
    roi_rows: bool = param(False, "match only the ROI's rows (plus a block of context above and below) instead of"
                           " the whole frame")

    def __post_init__(self) -> None:
        validate(self)
        if self.downsample not in (1, 2, 4):
            raise ConfigError(f"downsample must be 1, 2 or 4, got {self.downsample}")
        if self.num_disparities % 16:
            raise ConfigError(f"num_disparities must be a multiple of 16, got {self.num_disparities}")
        if self.block_size % 2 == 0:
            raise ConfigError(f"block_size must be odd, got {self.block_size}")


def fit_road_line(vdisp: np.ndarray, rows: np.ndarray, inlier_px: float = 1.5,
                  min_count: int = 5) -> tuple[float, float]:
    """Road line ``d = a v + b`` in a v-disparity image (rows x disparities, counts).

    The peak disparity of each row with at least ``min_count`` votes; RANSAC over every pair
    of such rows (deterministic), the most inliers within ``inlier_px`` (ties: the smaller
    summed distance), then least squares on the inliers. Raises InputError with under 2 rows."""
    counts = vdisp.max(axis=1)
    ok = counts >= min_count
    v = rows[ok].astype(float)
    d = vdisp[ok].argmax(axis=1).astype(float)
    if len(v) < 2:
        raise InputError("v-disparity: too few rows with disparities to fit the road line")
    i, j = np.triu_indices(len(v), 1)
    if len(i) > 3000:  # keep it bounded: every k-th pair
        step = len(i) // 3000 + 1
        i, j = i[::step], j[::step]
    dv = v[j] - v[i]
    a = np.where(dv != 0, (d[j] - d[i]) / np.where(dv != 0, dv, 1), 0.0)
    b = d[i] - a * v[i]
    dist = np.abs(d[None, :] - (a[:, None] * v[None, :] + b[:, None]))
    inl = dist <= inlier_px
    score = inl.sum(1) - 1e-6 * np.where(inl, dist, 0).sum(1)
    k = int(np.argmax(score))
    mask = inl[k]
    if mask.sum() >= 2 and np.ptp(v[mask]) > 0:
        a_k, b_k = np.polyfit(v[mask], d[mask], 1)
        return float(a_k), float(b_k)
    return float(a[k]), float(b[k])


class VDisparityDetector:
    """v-disparity with OpenCV block matching or SGBM (module docstring)."""

    def __init__(self, roi: Roi, image_shape: tuple[int, int], config: VDisparityConfig = VDisparityConfig()) -> None:
        import cv2

        self.config = config
        self.roi = check_roi(roi, image_shape)
        self.image_shape = tuple(image_shape)
        n, bs = config.num_disparities, config.block_size
        width = self.reduced_roi()[1][1]
        if n + bs > width:  # else OpenCV leaves every pixel without a disparity: all clear, silently
            raise InputError(f"num_disparities {n} plus block_size {bs} exceed the {width} px wide pair the matcher"
                             f" sees ({self.image_shape[1]} px reduced by {config.downsample}): no pixel would get"
                             " a disparity; give fewer disparities")
        if config.matcher == "sgbm":
            self.matcher = cv2.StereoSGBM.create(minDisparity=0, numDisparities=n, blockSize=bs,
                                                  P1=8 * bs * bs, P2=32 * bs * bs, disp12MaxDiff=1,
                                                  uniquenessRatio=10, speckleWindowSize=100,
                                                  speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
        else:
            # BM's usual post-filters (uniqueness 15, speckle window 100 / range 2, texture 10);
            # without them it returns many spurious large disparities on road texture
            bm = cv2.StereoBM.create(numDisparities=n, blockSize=max(9, bs + 4))
            bm.setUniquenessRatio(15)
            bm.setSpeckleWindowSize(100)
            bm.setSpeckleRange(2)
            bm.setTextureThreshold(10)
            self.matcher = bm

    def disparity(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """(H, W) float32 disparity of the right image (px; NaN where none)."""
        l8 = np.clip(np.rint(left), 0, 255).astype(np.uint8)
        r8 = np.clip(np.rint(right), 0, 255).astype(np.uint8)
        # mirrored: the mirrored right image is the left (reference) image of the matcher
        raw = self.matcher.compute(np.ascontiguousarray(r8[:, ::-1]), np.ascontiguousarray(l8[:, ::-1]))
        d = raw[:, ::-1].astype(np.float32) / 16.0
        d[raw[:, ::-1] <= 0] = np.nan
        return d

    def reduced_roi(self) -> tuple[Roi, tuple[int, int]]:
        """The ROI on the pair reduced by ``config.downsample`` (cv2.pyrDown rounds sizes up)
        and the reduced frame's (rows, cols)."""
        f = self.config.downsample
        H, W = self.image_shape
        for _ in range(f // 2):  # 2 -> once, 4 -> twice
            H, W = (H + 1) // 2, (W + 1) // 2
        x0, y0, x1, y1 = self.roi
        return (x0 // f, y0 // f, min(W, -(-x1 // f)), min(H, -(-y1 // f))), (H, W)

    def reduced_disparity(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, Roi, int]:
        """Disparity (reduced px) of the rows ``r0:`` of the reduced pair that cover the reduced
        ROI, the reduced ROI and ``r0``: what :meth:`step` works on."""
        import cv2

        f = self.config.downsample
        x0, y0, x1, y1 = self.roi
        H = left.shape[0]
        off = 0  # reduced rows cut off above before pyrDown
        if f > 1:
            if self.config.roi_rows:
                # pyrDown only a band around the ROI's rows: a reduced row depends on the 5 rows
                # around it one level up, so rows >= 4 reduced rows inside the band's edges equal
                # the whole frame's exactly (tested); the cut starts on a multiple of f
                pad = self.config.block_size + 4
                off = max(0, y0 // f - pad)
                cut_end = min(H, (-(-y1 // f) + pad) * f)
                left, right = left[off * f:cut_end], right[off * f:cut_end]
            for _ in range(f // 2):  # 2 -> once, 4 -> twice
                left, right = cv2.pyrDown(left), cv2.pyrDown(right)
            (x0, y0, x1, y1), (H, _) = self.reduced_roi()
        r0, r1 = 0, H
        if self.config.roi_rows:
            pad = self.config.block_size
            r0, r1 = max(0, y0 - pad), min(H, y1 + pad)
        return self.disparity(left[r0 - off:r1 - off], right[r0 - off:r1 - off]), (x0, y0, x1, y1), r0

    def step(self, left: np.ndarray, right: np.ndarray, *, images: bool = False) -> StereoDetection:
        left, right = check_pair(left, right)
        if left.shape != self.image_shape:
            raise InputError(f"images are {left.shape}, the detector was set up for {self.image_shape}")
        start = time.perf_counter()
        if self.config.downsample == 1 and not self.config.roi_rows:
            d, (x0, y0, x1, y1), r0 = self.disparity(left, right), self.roi, 0
        else:
            d, (x0, y0, x1, y1), r0 = self.reduced_disparity(left, right)
        band = d[y0 - r0:y1 - r0]
        n = self.config.num_disparities
        valid_band = np.isfinite(band)
        rows_idx = np.nonzero(valid_band)[0]
        bins = np.clip(band[valid_band].astype(int), 0, n - 1)
        vdisp = np.bincount(rows_idx * n + bins, minlength=(y1 - y0) * n).reshape(y1 - y0, n)
        a, b = fit_road_line(vdisp, np.arange(y0, y1), self.config.inlier_px)
        road = a * np.arange(y0, y1, dtype=np.float32)[:, None] + b
        sub = band[:, x0:x1]
        ok = np.isfinite(sub)
        obst = ok & (np.where(ok, sub, 0) > road + self.config.margin_px)
        frac = []
        for a0, _, b0, _ in subregions((x0, y0, x1, y1)):
            o = obst[:, a0 - x0:b0 - x0]
            v = ok[:, a0 - x0:b0 - x0]
            frac.append(o.sum() / max(v.sum(), 1))
        frac_a = np.asarray(frac, float)
        obstacle = frac_a >= self.config.min_fraction
        decision = decide(obstacle, 1.0 - frac_a, self.config.front_action)
        elapsed = time.perf_counter() - start
        return StereoDetection(1.0 - frac_a, obstacle, decision, elapsed,
                               band[:, x0:x1] if images else None,
                               obst.astype(np.float32) if images else None)


__all__ = ["IpmConfig", "IpmDetector", "VDisparityConfig", "VDisparityDetector", "fit_road_line",
           "road_homography"]
