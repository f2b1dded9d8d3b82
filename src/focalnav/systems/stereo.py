"""Stereo system: a 2-4-2 network learns the road's left-to-right mapping; NProd per sub-region.

The pipeline of ``nn-stereo-obstacle-detection`` (no stereo calibration):

1. **Training data** (:func:`match_corners`): Shi-Tomasi corners (``cv2.goodFeaturesToTrack``)
   in both images inside the region of interest (ROI) of obstacle-free frames, matched by SSD
   (sum of squared differences) of ``(2 ssd_half + 1)^2`` windows. A left corner's candidates
   are the right corners with ``u_left - u_right`` in ``[min_disparity, max_disparity]`` and
   ``|v_right - v_left| <= max_dy``; a match must be the best candidate both ways (mutual), and
   unique (best SSD < ``uniqueness`` x the best SSD of candidates more than 2 px away). The
   right position is then refined by a dense SSD search within +-``refine_px`` and a parabola
   through the SSD minimum in u and v (sub-pixel).
2. **Mapping** (:func:`fit_mapping`): the 2-4-2 network (tanh hidden, linear output,
   ``mapminmax`` scaling; :mod:`focalnav.learn.mlp`) from left (u, v) to right (u, v); fit
   error (RMS, pixels) and leave-one-out error (k-fold for more than ``loo_max`` points).
3. **Remap table** (:func:`build_remap_table`): the remapped left image ``X`` lives on the
   right image's pixel grid: ``X(p) = L(f^-1(p))``. For every ROI pixel ``p`` the network is
   inverted once by Newton's method (its Jacobian is analytic), giving the left source
   position; the table stores the bilinear indices and weights. Each frame is then a gather
   (:func:`remap`), never a network evaluation (REFERENCE.md section 5: ~93 ms per frame).
4. **Detection** (:func:`detect`): per sub-region (left-front, front, right-front: the ROI's
   column thirds) the normalised product correlation
   ``R = sum(X Y) / sqrt(sum(X^2) sum(Y^2))`` of the remapped left image ``X`` and the right
   image ``Y`` (raw grey levels, pixels the table maps from inside the left image only);
   ``R < T`` (T = 0.95) means an obstacle. ``score="match"`` (focalnav's variant, not the
   paper's) scores instead the fraction of pixels the two views agree on up to a 1 px
   misplacement (:func:`match_scores`), usually with a T per sub-region set on obstacle-free
   frames (:func:`calibrate_region_thresholds`). ``score="match-lr"`` (also ours) counts only
   the flagged pixels that a disparity check (:func:`disparity_check`) confirms as lying above
   the road: it drops "ghosts", road the left camera cannot see behind an obstacle, which the
   remap paints with the obstacle. Decisions (:func:`decide`): left-front -> turn
   right, right-front -> turn left, front -> stop (or turn to the clearer side).

:class:`StereoDetector` is the stateful ``reset``/``step`` form; with ``keep_learning`` it adds
the matches of frames it judged obstacle-free to its training set and refines the network
(the paper's "keep learning the appearance of the ground during operation").

Conventions: images are (H, W) grey levels (any real dtype, used as float32), pixel (u, v) =
(column, row) with centres at integers; an ROI is ``(x0, y0, x1, y1)`` with ``x1``, ``y1``
exclusive, the same rectangle in both images.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from weakref import WeakKeyDictionary

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import from_mapping, param, to_mapping, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.rng import RngLike, as_generator
from focalnav.learn.mlp import MLP, check_format, train_mlp

SUBREGIONS = ("left-front", "front", "right-front")
DECISIONS = ("go", "turn-right", "turn-left", "stop")
SCORES = ("nprod", "match", "match-lr")
MAPPING_FORMAT = "focalnav.StereoMapping"
MAPPING_VERSION = 1

Roi = tuple[int, int, int, int]


@dataclass(frozen=True)
class StereoConfig:
    """Settings of the stereo pipeline (defaults: the paper's where it gives them)."""

    max_corners: int = param(400, "corners per image (goodFeaturesToTrack)", ge=4, le=20000)
    corner_quality: float = param(0.001, "corner quality level (fraction of the best; 0.01 finds next to no"
                                  " corners on a far, fainter road texture)", gt=0, lt=1)
    corner_distance: float = param(5.0, "minimum distance between corners (px)", ge=1)
    ssd_half: int = param(5, "SSD window half-size (window 2 h + 1 px square)", ge=1, le=30)
    min_disparity: float = param(-8.0, "smallest u_left - u_right searched (px)")
    max_disparity: float = param(96.0, "largest u_left - u_right searched (px)")
    max_dy: float = param(4.0, "largest |v_right - v_left| searched (px)", ge=0)
    uniqueness: float = param(0.8, "best SSD must be below this times the next distinct one", gt=0, le=1)
    refine_px: int = param(2, "dense SSD refinement radius around the matched corner (px)", ge=0, le=8)
    min_matches: int = param(8, "fewest matches a network may be trained on", ge=4)
    hidden: int = param(4, "hidden tanh neurons (paper: 4)", ge=1, le=64)
    method: str = param("lm", "trainer: lm (trainlm), bp (traingdx) or rprop (trainrp)",
                        choices=("lm", "bp", "rprop"))
    epochs: int = param(300, "training epochs", ge=1, le=1_000_000)
    restarts: int = param(3, "trainings from different initial weights; the best fit is kept", ge=1, le=50)
    outlier_px: float = param(3.0, "matches off the first fit by more than this are dropped, then refit (px; 0: off)", ge=0)
    loo_max: int = param(40, "leave-one-out up to this many points, 10-fold beyond", ge=2)
    threshold: float = param(0.95, "NProd threshold T: R < T means an obstacle (paper: 0.95)", gt=0, le=1)
    score: str = param("nprod", "per-sub-region score: nprod (the paper: NProd of raw grey levels), match"
                       " (1 - fraction of pixels the other view's 3 x 3 neighbourhood does not explain) or"
                       " match-lr (match, counting only flagged pixels a disparity check confirms)",
                       choices=SCORES)
    region_thresholds: tuple[float, ...] = param((), "T per sub-region (left-front, front, right-front);"
                                                 " empty: threshold for all three")
    match_sigma: float = param(1.0, "match score: Gaussian smoothing of both views first (px; 0: none)", ge=0, le=10)
    match_grey: float = param(4.0, "match score: grey levels a pixel may lie outside the other view's 3 x 3 range",
                              gt=0)
    lr_window: int = param(7, "match-lr: SAD window of the disparity check (px, odd)", ge=1, le=31)
    lr_min_disparity: int = param(2, "match-lr: a flagged pixel is an obstacle when it matches this many px or more"
                                  " beyond the road's disparity", ge=1, le=64)
    lr_range: int = param(0, "match-lr: disparities searched beyond the road's (px); 0: twice the table's largest"
                          " road disparity (99th percentile)", ge=0, le=2048)
    lr_tolerance: int = param(1, "match-lr: left-right consistency tolerance (px)", ge=0, le=8)
    remap_backend: str = param("opencv", "per-frame remap: opencv (cv2.remap of the LUT) or numpy (exact bilinear)",
                               choices=("opencv", "numpy"))
    front_action: str = param("stop", "decision for an obstacle in front: stop or turn (to the clearer side)",
                              choices=("stop", "turn"))
    keep_learning: bool = param(False, "refine the network on frames judged obstacle-free")
    learn_epochs: int = param(20, "epochs per refinement while keep_learning", ge=1)
    learn_every: int = param(5, "refine every this many obstacle-free frames", ge=1)
    learn_tol_px: float = param(1.0, "keep_learning pools only matches this close to the current mapping (px)", gt=0)
    learn_pool: int = param(2000, "most training points kept while keep_learning", ge=10)

    def __post_init__(self) -> None:
        validate(self)
        if len(self.region_thresholds) not in (0, 3) or not all(0 < t <= 1 for t in self.region_thresholds):
            raise ConfigError(f"region_thresholds must be empty or three values in (0, 1], got"
                              f" {list(self.region_thresholds)}")
        if self.lr_window % 2 == 0:
            raise ConfigError(f"lr_window must be odd, got {self.lr_window}")
        if self.max_disparity < self.min_disparity:
            raise ConfigError(f"max_disparity ({self.max_disparity}) must be >= min_disparity"
                              f" ({self.min_disparity})")

    @classmethod
    def from_dict(cls, data: Any) -> StereoConfig:
        return from_mapping(cls, data)

    @property
    def thresholds(self) -> np.ndarray:
        """T per sub-region (3,): ``region_thresholds`` if given, else ``threshold`` thrice."""
        return np.array(self.region_thresholds if self.region_thresholds else (self.threshold,) * 3, float)


# ----------------------------------------------------------------------------- inputs, ROI
def as_grey(image: Any, what: str = "image") -> np.ndarray:
    """``image`` as a finite (H, W) float32 array (InputError naming ``what`` otherwise)."""
    arr = check_real_array(image, what, ndim=2)
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InputError(f"{what}: image too small, shape {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def check_pair(left: Any, right: Any) -> tuple[np.ndarray, np.ndarray]:
    """Both images as float32 (H, W); mismatched sizes raise InputError."""
    left, right = as_grey(left, "left image"), as_grey(right, "right image")
    if left.shape != right.shape:
        raise InputError(f"left and right images differ in size: {left.shape} vs {right.shape}")
    return left, right


def check_roi(roi: Any, shape: tuple[int, int]) -> Roi:
    """``roi`` (x0, y0, x1, y1) as ints, checked to lie inside an image of ``shape`` (H, W)
    and to be at least 6 x 2 px (three sub-regions of two columns)."""
    try:
        vals = [float(v) for v in roi]
    except (TypeError, ValueError):
        raise InputError(f"ROI must be four numbers x0,y0,x1,y1, got {roi!r}") from None
    if len(vals) != 4 or not all(np.isfinite(vals)) or not all(float(v).is_integer() for v in vals):
        raise InputError(f"ROI must be four integers x0,y0,x1,y1, got {roi!r}")
    x0, y0, x1, y1 = (int(v) for v in vals)
    h, w = shape
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise InputError(f"ROI {x0},{y0},{x1},{y1} is outside the {w} x {h} image"
                         f" (need 0 <= x0 < x1 <= {w} and 0 <= y0 < y1 <= {h})")
    if x1 - x0 < 6 or y1 - y0 < 2:
        raise InputError(f"ROI {x0},{y0},{x1},{y1} is too small (at least 6 x 2 px)")
    return x0, y0, x1, y1


def parse_roi(text: str) -> tuple[int, int, int, int]:
    """``"x0,y0,x1,y1"`` -> ints (no image check; see :func:`check_roi`)."""
    parts = str(text).split(",")
    try:
        vals = tuple(int(p.strip()) for p in parts)
    except ValueError:
        raise InputError(f"--roi must be four integers x0,y0,x1,y1, got {text!r}") from None
    if len(vals) != 4:
        raise InputError(f"--roi must be four integers x0,y0,x1,y1, got {text!r}")
    return vals  # type: ignore[return-value]


def subregions(roi: Roi) -> tuple[Roi, Roi, Roi]:
    """The three sub-regions (left-front, front, right-front): the ROI's column thirds."""
    x0, y0, x1, y1 = roi
    edges = np.linspace(x0, x1, 4).round().astype(int)
    return tuple((int(edges[i]), y0, int(edges[i + 1]), y1) for i in range(3))  # type: ignore[return-value]


# ----------------------------------------------------------------------------- corners + SSD
def detect_corners(image: np.ndarray, roi: Roi, config: StereoConfig = StereoConfig()) -> np.ndarray:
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


def match_corners(left: Any, right: Any, roi: Roi, config: StereoConfig = StereoConfig()) -> Matches:
    """Corners of both images in ``roi`` matched by SSD (module docstring, step 1)."""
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
    out_r = cr[best_r[sel]].copy()
    out_ssd = best[sel].copy()
    r = config.refine_px
    if r > 0:
        offs = np.arange(-r - 1, r + 2)
        for n, i in enumerate(sel):
            u, v = round(out_r[n, 0]), round(out_r[n, 1])
            grid = np.array([[u + du, v + dv] for dv in offs for du in offs], float)
            c = ((_patches(right, grid, h) - pl[i]) ** 2).sum(1).reshape(len(offs), len(offs))
            inner = c[1:-1, 1:-1]
            k = int(np.argmin(inner))
            jv, ju = divmod(k, inner.shape[1])
            jv, ju = jv + 1, ju + 1
            su = _parabola(c[jv, ju - 1], c[jv, ju], c[jv, ju + 1])
            sv = _parabola(c[jv - 1, ju], c[jv, ju], c[jv + 1, ju])
            out_r[n] = (u + offs[ju] + su, v + offs[jv] + sv)
            out_ssd[n] = c[jv, ju]
    return Matches(cl[sel].copy(), out_r, out_ssd, len(cl), len(cr))


# ----------------------------------------------------------------------------- mapping fits
def _rms(pred: np.ndarray, target: np.ndarray) -> float:
    """Root mean squared Euclidean error (px) between (N, 2) point sets."""
    return float(np.sqrt(np.mean(np.sum((pred - target) ** 2, axis=1))))


def _check_points(points_left: Any, points_right: Any, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    pl = check_real_array(points_left, "left points", ndim=2).astype(np.float64)
    pr = check_real_array(points_right, "right points", ndim=2).astype(np.float64)
    if pl.shape[1] != 2 or pr.shape[1] != 2 or len(pl) != len(pr):
        raise InputError(f"matched points must be two (N, 2) arrays of the same N, got {pl.shape} and {pr.shape}")
    if len(pl) < min_points:
        raise InputError(f"too few matched points to fit the mapping: {len(pl)} (need at least {min_points};"
                         " is the ROI textureless or does it hold obstacles?)")
    return pl, pr


def train_network(points_left: np.ndarray, points_right: np.ndarray, config: StereoConfig = StereoConfig(),
                  *, rng: RngLike = 0) -> MLP:
    """The 2-``hidden``-2 net trained on the matches: ``restarts`` trainings, lowest MSE kept."""
    pl, pr = _check_points(points_left, points_right, 2)
    gen = as_generator(rng)
    best = None
    for _ in range(config.restarts):
        net = MLP.create(2, config.hidden, 2, rng=gen)
        res = train_mlp(net, pl, pr, method=config.method, epochs=config.epochs)
        if best is None or res.final_mse < best.final_mse:
            best = res
    assert best is not None
    return best.net


def _folds(n: int, loo_max: int) -> list[np.ndarray]:
    idx = np.arange(n)
    return [np.array([i]) for i in idx] if n <= loo_max else [idx[k::10] for k in range(10)]


def cross_validate(fit: Any, points_left: np.ndarray, points_right: np.ndarray, loo_max: int = 40) -> float:
    """Held-out RMS error (px) of ``fit(pl, pr) -> predict`` by leave-one-out (10-fold beyond
    ``loo_max`` points; folds are every 10th point, deterministic)."""
    n = len(points_left)
    pred = np.empty_like(points_right)
    for test in _folds(n, loo_max):
        train = np.setdiff1d(np.arange(n), test)
        model = fit(points_left[train], points_right[train])
        pred[test] = model(points_left[test])
    return _rms(pred, points_right)


def affine_fit(points_left: np.ndarray, points_right: np.ndarray):
    """Least-squares affine map (6 parameters); returns ``predict(points (N, 2)) -> (N, 2)``."""
    pl, pr = _check_points(points_left, points_right, 3)
    A = np.c_[pl, np.ones(len(pl))]
    coef, *_ = np.linalg.lstsq(A, pr, rcond=None)
    return lambda p: np.c_[np.asarray(p, float), np.ones(len(p))] @ coef


def homography_dlt(points_left: np.ndarray, points_right: np.ndarray) -> np.ndarray:
    """(3, 3) homography H (H[2, 2] = 1) by the normalised DLT (Hartley): least squares on
    the algebraic error, left -> right; at least 4 points."""
    pl, pr = _check_points(points_left, points_right, 4)

    def norm(p: np.ndarray) -> np.ndarray:
        c = p.mean(0)
        s = np.sqrt(2.0) / max(np.mean(np.linalg.norm(p - c, axis=1)), 1e-12)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])

    Tl, Tr = norm(pl), norm(pr)
    a = (np.c_[pl, np.ones(len(pl))] @ Tl.T)
    b = (np.c_[pr, np.ones(len(pr))] @ Tr.T)
    rows = []
    for (x, y, w), (u, v, t) in zip(a, b, strict=True):
        rows.append([0, 0, 0, -t * x, -t * y, -t * w, v * x, v * y, v * w])
        rows.append([t * x, t * y, t * w, 0, 0, 0, -u * x, -u * y, -u * w])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    H = np.linalg.inv(Tr) @ vt[-1].reshape(3, 3) @ Tl
    return H / H[2, 2]


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 2) mapped by homography ``H`` (3, 3)."""
    p = np.c_[np.asarray(points, float), np.ones(len(points))] @ np.asarray(H, float).T
    return p[:, :2] / p[:, 2:3]


def homography_fit(points_left: np.ndarray, points_right: np.ndarray):
    """DLT homography (:func:`homography_dlt`) as ``predict(points) -> points``."""
    H = homography_dlt(points_left, points_right)
    return lambda p: apply_homography(H, p)


@dataclass(frozen=True, eq=False)
class StereoMapping:
    """A learned left -> right road mapping and its fit.

    Attributes
    ----------
    net : MLP, 2-N-2, left (u, v) px -> right (u, v) px
    roi : (x0, y0, x1, y1) or None, the ROI the training points came from
    image_shape : (H, W) or None, the size of the training images
    n_points : int, training matches
    rms_px : float, RMS fit error on the training points (px)
    loo_px : float, leave-one-out (or 10-fold) RMS error (px)
    """

    net: MLP
    roi: Roi | None
    image_shape: tuple[int, int] | None
    n_points: int
    rms_px: float
    loo_px: float

    def __call__(self, points_left: np.ndarray) -> np.ndarray:
        return self.net(points_left)

    def to_dict(self) -> dict[str, Any]:
        return {"format": MAPPING_FORMAT, "format_version": MAPPING_VERSION, "net": self.net.to_dict(),
                "roi": None if self.roi is None else list(self.roi),
                "image_shape": None if self.image_shape is None else list(self.image_shape),
                "n_points": self.n_points, "rms_px": self.rms_px, "loo_px": self.loo_px}

    @classmethod
    def from_dict(cls, d: Any, *, source: str = "mapping") -> StereoMapping:
        check_format(d, MAPPING_FORMAT, MAPPING_VERSION, source)
        try:
            net = MLP.from_dict(d["net"], source=f"{source}: net")
            if net.n_in != 2 or net.n_out != 2:
                raise InputError(f"{source}: the network must map 2 inputs to 2 outputs")
            roi = None if d["roi"] is None else tuple(int(v) for v in d["roi"])
            shape = None if d["image_shape"] is None else tuple(int(v) for v in d["image_shape"])
            if (roi is not None and len(roi) != 4) or (shape is not None and len(shape) != 2):
                raise InputError(f"{source}: roi needs 4 values and image_shape 2")
            return cls(net, roi, shape, int(d["n_points"]), float(d["rms_px"]), float(d["loo_px"]))  # type: ignore[arg-type]
        except KeyError as exc:
            raise InputError(f"{source}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"{source}: malformed field ({exc})") from None

    def save(self, path: str | Path) -> Path:
        """Write as JSON (atomically: a sibling temp file, then rename)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1), encoding="utf-8")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> StereoMapping:
        path = Path(path)
        if not path.is_file():
            raise InputError(f"mapping file not found: {path}")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{path}: corrupt mapping file (not JSON: {exc})") from None
        return cls.from_dict(data, source=str(path))


def fit_mapping(points_left: Any, points_right: Any, config: StereoConfig = StereoConfig(), *,
                rng: RngLike = 0, roi: Roi | None = None, image_shape: tuple[int, int] | None = None,
                cross_validation: bool = True) -> StereoMapping:
    """Train the mapping network on matched points (N, 2) and report its errors (px).

    Raises InputError with fewer than ``config.min_matches`` points."""
    pl, pr = _check_points(points_left, points_right, config.min_matches)
    seed = int(as_generator(rng).integers(2 ** 31))
    net = train_network(pl, pr, config, rng=seed)
    rms = _rms(net(pl), pr)
    loo = float("nan")
    if cross_validation:
        loo = cross_validate(lambda a, b: train_network(a, b, config, rng=seed), pl, pr, config.loo_max)
    return StereoMapping(net, roi, image_shape, len(pl), rms, loo)


def consistent_matches(points_left: np.ndarray, points_right: np.ndarray, tol_px: float,
                       k: int = 8) -> np.ndarray:
    """(N,) bool: the match's displacement ``right - left`` lies within ``tol_px`` of the
    median displacement of its ``k`` nearest neighbours (in the left image)."""
    pl, pr = np.asarray(points_left, float), np.asarray(points_right, float)
    n = len(pl)
    if n <= 2:
        return np.ones(n, bool)
    disp = pr - pl
    d2 = ((pl[:, None, :] - pl[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    kk = min(k, n - 1)
    nn = np.argpartition(d2, kk - 1, axis=1)[:, :kk]
    med = np.median(disp[nn], axis=1)
    return np.linalg.norm(disp - med, axis=1) <= tol_px


def fit_from_pairs(pairs: Sequence[tuple[Any, Any]], roi: Roi, config: StereoConfig = StereoConfig(), *,
                   rng: RngLike = 0, cross_validation: bool = True) -> tuple[StereoMapping, Matches]:
    """Match corners in ``roi`` of every obstacle-free pair and fit the mapping on all matches.

    With ``config.outlier_px`` > 0 mismatches (repeated texture, occlusions) are dropped
    before the final fit: first matches whose displacement differs by more than ``outlier_px``
    from the median displacement of their 8 nearest matches (:func:`consistent_matches`, no
    model assumed), then those farther than ``outlier_px`` from a first network fit. Returns the mapping and the matches it was trained on."""
    if len(pairs) == 0:
        raise InputError("need at least one stereo pair to fit the mapping")
    lefts, rights, ssds = [], [], []
    shape = None
    nl = nr = 0
    for k, (left, right) in enumerate(pairs):
        left, right = check_pair(left, right)
        if shape is not None and left.shape != shape:
            raise InputError(f"pair {k} is {left.shape}, earlier pairs {shape}: all pairs must be one size")
        shape = left.shape
        m = match_corners(left, right, roi, config)
        lefts.append(m.left)
        rights.append(m.right)
        ssds.append(m.ssd)
        nl += m.n_left
        nr += m.n_right
    matches = Matches(np.concatenate(lefts), np.concatenate(rights), np.concatenate(ssds), nl, nr)
    if len(matches) < config.min_matches:
        raise InputError(f"too few SSD matches to train the network: {len(matches)} (need {config.min_matches};"
                         f" {nl} left and {nr} right corners in the ROI: is the road textureless?)")
    if config.outlier_px > 0:
        keep = consistent_matches(matches.left, matches.right, config.outlier_px)
        matches = Matches(matches.left[keep], matches.right[keep], matches.ssd[keep], nl, nr)
        if len(matches) >= config.min_matches:
            net = train_network(matches.left, matches.right, config, rng=rng)
            keep = np.linalg.norm(net(matches.left) - matches.right, axis=1) <= config.outlier_px
            matches = Matches(matches.left[keep], matches.right[keep], matches.ssd[keep], nl, nr)
        if len(matches) < config.min_matches:
            raise InputError(f"too few consistent SSD matches to train the network: {len(matches)} agree"
                             f" within {config.outlier_px} px with their neighbours and a first fit"
                             f" (need {config.min_matches})")
    mapping = fit_mapping(matches.left, matches.right, config, rng=rng, roi=check_roi(roi, shape),
                          image_shape=shape, cross_validation=cross_validation)
    return mapping, matches


# ----------------------------------------------------------------------------- remap table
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
    """The LUT of the remap (module docstring, step 3): the network inverted once per ROI pixel."""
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


def nprod(x: Any, y: Any, mask: np.ndarray | None = None) -> float:
    """Normalised product correlation ``sum(X Y) / sqrt(sum(X^2) sum(Y^2))`` over ``mask``.

    Two all-zero regions give 1.0 (identical); one all-zero region gives 0.0; an empty mask NaN."""
    x = check_real_array(x, "X").astype(np.float64)
    y = check_real_array(y, "Y").astype(np.float64)
    if x.shape != y.shape:
        raise InputError(f"NProd needs images of one shape, got {x.shape} and {y.shape}")
    if mask is not None:
        if np.shape(mask) != x.shape:
            raise InputError(f"NProd mask shape {np.shape(mask)} differs from image shape {x.shape}")
        x, y = x[mask], y[mask]
    if x.size == 0:
        return float("nan")
    sxx, syy = float((x * x).sum()), float((y * y).sum())
    if sxx == 0 and syy == 0:
        return 1.0
    if sxx == 0 or syy == 0:
        return 0.0
    return float((x * y).sum() / np.sqrt(sxx * syy))


def _disagreement(x: Any, y: Any, valid: np.ndarray, *, sigma: float, grey: float) -> tuple[np.ndarray, np.ndarray]:
    """(disagreeing (h, w) bool, counted (h, w) bool) of the match score (:func:`match_scores`)."""
    import cv2

    xf = np.ascontiguousarray(check_real_array(x, "X"), np.float32)
    yf = np.ascontiguousarray(check_real_array(y, "Y"), np.float32)
    valid = np.asarray(valid, bool)
    if xf.shape != yf.shape or valid.shape != xf.shape:
        raise InputError(f"match score needs X, Y and the mask of one shape, got {xf.shape}, {yf.shape},"
                         f" {valid.shape}")
    if sigma > 0:
        xf = cv2.GaussianBlur(xf, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        yf = cv2.GaussianBlur(yf, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    k3 = np.ones((3, 3), np.uint8)
    d_xy = np.maximum(xf - cv2.dilate(yf, k3), cv2.erode(yf, k3) - xf)
    d_yx = np.maximum(yf - cv2.dilate(xf, k3), cv2.erode(xf, k3) - yf)
    rad = 1 + (int(np.ceil(3 * sigma)) if sigma > 0 else 0)
    ok = cv2.erode(valid.astype(np.uint8), np.ones((2 * rad + 1, 2 * rad + 1), np.uint8),
                   borderType=cv2.BORDER_CONSTANT, borderValue=1).astype(bool)
    return (np.minimum(d_xy, d_yx) > grey) & ok, ok


def _fractions(mask: np.ndarray, ok: np.ndarray, roi: Roi) -> np.ndarray:
    """1 - the fraction of ``ok`` pixels set in ``mask`` per sub-region (NaN without ok pixels)."""
    x0 = roi[0]
    out = []
    for a, _, b, _ in subregions(roi):
        m = ok[:, a - x0:b - x0]
        n = int(m.sum())
        out.append(float("nan") if n == 0 else 1.0 - float(mask[:, a - x0:b - x0][m].sum()) / n)
    return np.array(out)


def match_scores(x: Any, y: Any, valid: np.ndarray, roi: Roi, *, sigma: float = 1.0,
                 grey: float = 4.0) -> np.ndarray:
    """focalnav's robust score per sub-region (``score="match"``): 1 - the fraction of pixels
    where the remapped left ``x`` and the right ``y`` (both (h, w) over ``roi``) disagree.

    Both views are smoothed (Gaussian, ``sigma`` px; OpenCV), then a pixel disagrees when
    ``min(d(x, y), d(y, x)) > grey``, with ``d(a, b)(p)`` the distance of ``a(p)`` to the range
    ``[min, max]`` of ``b`` over the 3 x 3 neighbourhood of ``p`` (Birchfield-Tomasi's
    sampling-insensitive dissimilarity, in 2-D): road texture and shadow edges that the learned
    mapping misplaces by up to a pixel still agree, while an obstacle (which does not follow
    the road mapping) disagrees over its area. Pixels count where the table is valid on the
    whole smoothing + 3 x 3 support. A sub-region without such pixels scores NaN."""
    bad, ok = _disagreement(x, y, valid, sigma=sigma, grey=grey)
    return _fractions(bad, ok, roi)


# ----------------------------------------------------------------------------- disparity check
@dataclass(frozen=True, eq=False)
class _SearchBand:
    """What :func:`disparity_check` precomputes once per table and search range: the road
    mapping over a band of right-image rows of the ROI and columns ``bx0:bx1`` (the ROI
    widened by the range on both sides), stored *mirrored* when the road's disparity is
    negative so that the search always runs towards larger columns."""

    sign: float                 # +1: the left view sees the road to the right (u_left > u_right)
    max_disparity: int          # D, disparities searched beyond the road's: 0..D
    bx0: int
    bx1: int
    su: np.ndarray              # (h, bw) float32, left u of the road at each band pixel (far outside: invalid)
    sv: np.ndarray              # (h, bw) float32, left v
    invalid: np.ndarray         # (h, bw) bool, a SAD window centred here leaves the valid remap
    trunc_right: np.ndarray     # (h, w) bool, ROI (unmirrored): the right pixel's search leaves the left image
    trunc_left: np.ndarray      # (h, w) bool, ROI (unmirrored): the left pixel's search leaves the right image


def _search_band(table: RemapTable, max_disparity: int, window: int) -> _SearchBand:
    import cv2

    H, W = table.image_shape
    x0, y0, x1, y1 = table.roi
    u = np.arange(x0, x1, dtype=np.float64)[None, :]
    disp = table.source[..., 0].astype(np.float64) - u
    if not table.valid.any():
        raise InputError("the remap table has no valid pixel: the mapping sends the ROI outside the left image")
    sign = 1.0 if np.median(disp[table.valid]) >= 0 else -1.0
    D = int(max_disparity) if max_disparity > 0 else \
        int(np.ceil(2.0 * np.percentile(np.abs(disp[table.valid]), 99)))
    D = max(D, 1)
    bx0, bx1 = max(0, x0 - D), min(W, x1 + D)
    cols = np.arange(bx0, bx1)
    ci = np.clip(cols - x0, 0, x1 - x0 - 1)
    # outside the ROI's columns the road's disparity is carried along the row (row-constant)
    su = table.source[:, ci, 0].astype(np.float64) + (cols - (ci + x0))[None, :]
    sv = table.source[:, ci, 1].astype(np.float64)
    ok = table.valid[:, ci] & (su >= 0) & (su <= W - 1) & (sv >= 0) & (sv <= H - 1)
    su = np.where(ok, su, -1e6)
    sv = np.where(ok, sv, -1e6)
    # a window is valid where every pixel of it is; above and below the band the SAD (like the
    # match score) reflects the band's rows, beside it lies no valid remap
    vert = cv2.erode(ok.astype(np.uint8), np.ones((window, 1), np.uint8), borderType=cv2.BORDER_REPLICATE)
    invalid = cv2.erode(vert, np.ones((1, window), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0) == 0
    if sign < 0:
        su, sv, invalid = su[:, ::-1], sv[:, ::-1], invalid[:, ::-1]
    # cut: some disparity 0..D of the search from a pixel lands where the remap is not valid
    pad = np.concatenate([invalid, np.ones((invalid.shape[0], D + 1), bool)], axis=1)
    cs = np.concatenate([np.zeros((invalid.shape[0], 1), np.int64), np.cumsum(pad, axis=1)], axis=1)
    cut = (cs[:, D + 1:D + 1 + invalid.shape[1]] - cs[:, :invalid.shape[1]]) > 0
    if sign < 0:
        cut = cut[:, ::-1]
    off, w, half = x0 - bx0, x1 - x0, window // 2
    trunc_right = cut[:, off:off + w]
    ur = np.arange(x0, x1) - sign * D
    trunc_left = np.broadcast_to((ur - half < 0) | (ur + half > W - 1), (y1 - y0, w)).copy()
    arrays = [np.ascontiguousarray(su, np.float32), np.ascontiguousarray(sv, np.float32),
              np.ascontiguousarray(invalid), np.ascontiguousarray(trunc_right), trunc_left]
    for a in arrays:
        a.setflags(write=False)
    return _SearchBand(sign, D, bx0, bx1, *arrays)


_BANDS: WeakKeyDictionary = WeakKeyDictionary()


def search_band(table: RemapTable, max_disparity: int = 0, window: int = 7) -> _SearchBand:
    """The disparity search set-up of ``table`` for :func:`disparity_check` (cached per table,
    range and window; ``.max_disparity`` is the range D it searches, ``max_disparity=0``:
    automatic)."""
    per_table = _BANDS.setdefault(table, {})
    key = (int(max_disparity), int(window))
    if key not in per_table:
        per_table[key] = _search_band(table, *key)
    return per_table[key]


@dataclass(frozen=True, eq=False)
class DisparityCheck:
    """The disparity check of one pair (:func:`disparity_check`); masks are (h, w) bool over the ROI.

    Attributes
    ----------
    disagree : pixels the match score flags (remapped left and right disagree under the road mapping)
    obstacle : flagged pixels whose right-view content matches the left image at a disparity at
        least ``min_disparity`` beyond the road's, left-right consistently: something above the road
    occluded : flagged pixels explained as road hidden from the left camera: the left pixel the
        road mapping points to matches (consistently) a right pixel at a larger disparity ("ghosts")
    beyond : flagged pixels neither confirmed nor explained whose search ran out of the left image
        (their match may lie beyond it) while the left pixel's did not run out of the right one
    disparity : (h, w) int, best disparity beyond the road's of each flagged pixel (-1 elsewhere)
    max_disparity : int, D: disparities 0..D beyond the road's were searched
    """

    disagree: np.ndarray
    obstacle: np.ndarray
    occluded: np.ndarray
    beyond: np.ndarray
    disparity: np.ndarray
    max_disparity: int

    @property
    def counted(self) -> np.ndarray:
        """Pixels counted as obstacle: ``obstacle | beyond``."""
        return self.obstacle | self.beyond


def disparity_check(left: Any, right: Any, table: RemapTable, *, sigma: float = 1.0, grey: float = 4.0,
                    window: int = 7, min_disparity: int = 2, tolerance: int = 1,
                    max_disparity: int = 0, max_cost: float | None = None,
                    remapped: np.ndarray | None = None) -> tuple[DisparityCheck, np.ndarray]:
    """focalnav's disparity check of the pixels the match score flags (``score="match-lr"``).

    Calibration-free: it uses the images and the learned road mapping only, plus the
    assumption the SSD matching already makes, that the rig is roughly rectified (a point above
    the road shifts along the image row). For a right pixel ``p`` whose road point is
    ``s(p)`` in the left image, the cost of disparity ``d`` beyond the road's is
    ``C(p, d)`` = mean over a ``window`` x ``window`` square of ``|R(p') - X(p' + d e)|``,
    with ``X(p) = L(s(p))`` the left image remapped along the road (road-rectified; beyond the
    ROI's columns the road's disparity carried along the row), both images Gaussian-smoothed
    by ``sigma``, ``e`` the row direction in which the road's disparity grows and ``d = 0..D``
    (``max_disparity``; 0: twice the 99th percentile of the table's road disparity).
    Winner-take-all gives ``dR(p)`` (the right pixel's match) and ``dL(q) = argmin_d C(q - d e,
    d)`` (the match of the left pixel at ``s(q)``); a match needs
    a cost of at most ``max_cost`` (default ``grey``: the windows differ by no more, on
    average, than two pixels may under the match score). A flagged pixel

    - is an **obstacle** when ``dR(p) >= min_disparity`` and ``|dL(p + dR(p) e) - dR(p)| <=
      tolerance`` (left-right consistent);
    - else is **occluded** (a ghost: road the left camera cannot see) when ``dL(p) >=
      min_disparity`` and ``|dR(p - dL(p) e) - dL(p)| <= tolerance``;
    - else counts as an obstacle (**beyond**) only when its own search was cut by the left
      image's border and the left pixel's search was not cut by the right image's: near the
      image edge the left camera sees least of what the right one sees.

    Returns the check and the scores per sub-region: 1 - the fraction of counted pixels
    (``obstacle | beyond``) among the pixels the match score counts."""
    import cv2

    left, right = check_pair(left, right)
    if left.shape != table.image_shape:
        raise InputError(f"images are {left.shape}, the remap table was built for {table.image_shape}")
    if window < 1 or window % 2 == 0:
        raise InputError(f"the disparity window must be an odd number of pixels, got {window}")
    max_cost = grey if max_cost is None else float(max_cost)
    x0, y0, x1, y1 = table.roi
    h, w = y1 - y0, x1 - x0
    x = remap(left, table, backend="opencv") if remapped is None else remapped
    bad, ok = _disagreement(x, right[y0:y1, x0:x1], table.valid, sigma=sigma, grey=grey)
    band = search_band(table, max_disparity, window)
    D, sgn = band.max_disparity, int(band.sign)
    none = np.zeros((h, w), bool)
    disparity = np.full((h, w), -1, np.int64)
    if not bad.any():
        return DisparityCheck(bad, none, none, none, disparity, D), _fractions(none, ok, table.roi)
    half = window // 2
    bw = band.bx1 - band.bx0
    rows, cols = np.nonzero(bad)
    off = x0 - band.bx0
    bcols = cols + off if sgn > 0 else bw - 1 - (cols + off)  # band columns, mirrored when sgn < 0
    r0, r1 = max(0, rows.min() - half), min(h, rows.max() + half + 1)
    c0 = max(0, bcols.min() - D - half)
    c1 = min(bw, bcols.max() + D + half + 1)
    ls = cv2.GaussianBlur(left, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE) if sigma > 0 else left
    rs = cv2.GaussianBlur(right, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE) if sigma > 0 else right
    yb = rs[y0 + r0:y0 + r1, band.bx0:band.bx1]
    yc = np.ascontiguousarray((yb if sgn > 0 else yb[:, ::-1])[:, c0:c1])
    # the left image remapped along the road (road-rectified): an obstacle d px beyond the road's
    # disparity sits d columns further on
    xc = cv2.remap(ls, np.ascontiguousarray(band.su[r0:r1, c0:c1]), np.ascontiguousarray(band.sv[r0:r1, c0:c1]),
                   cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    invalid = band.invalid[r0:r1, c0:c1]
    shape = yc.shape
    best_r = np.full(shape, np.inf, np.float32)
    best_l = np.full(shape, np.inf, np.float32)
    d_r = np.zeros(shape, np.int32)
    d_l = np.zeros(shape, np.int32)
    for d in range(min(D, shape[1] - 1) + 1):
        n = shape[1] - d
        # C(p, d) = SAD of the right window at p and the road-rectified left one at p + d
        c = cv2.blur(cv2.absdiff(yc[:, :n], xc[:, d:]), (window, window), borderType=cv2.BORDER_REFLECT)
        np.putmask(c, invalid[:, d:], np.inf)
        better = c < best_r[:, :n]
        np.minimum(best_r[:, :n], c, out=best_r[:, :n])
        np.putmask(d_r[:, :n], better, d)
        # the left pixel at column q = p + d meets the right pixel p
        better = c < best_l[:, d:]
        np.minimum(best_l[:, d:], c, out=best_l[:, d:])
        np.putmask(d_l[:, d:], better, d)
    ri, ci = rows - r0, bcols - c0
    dr, dl = d_r[ri, ci].astype(np.int64), d_l[ri, ci].astype(np.int64)
    q = ci + dr
    inside = q < shape[1]
    cons_r = inside & (np.abs(d_l[ri, np.minimum(q, shape[1] - 1)] - dr) <= tolerance)
    is_obstacle = (best_r[ri, ci] <= max_cost) & (dr >= min_disparity) & cons_r
    p = ci - dl
    inside = p >= 0
    cons_l = inside & (np.abs(d_r[ri, np.maximum(p, 0)] - dl) <= tolerance)
    is_ghost = ~is_obstacle & (best_l[ri, ci] <= max_cost) & (dl >= min_disparity) & cons_l
    is_beyond = ~is_obstacle & ~is_ghost & band.trunc_right[rows, cols] & ~band.trunc_left[rows, cols]
    obstacle, occluded, beyond = none.copy(), none.copy(), none.copy()
    obstacle[rows, cols] = is_obstacle
    occluded[rows, cols] = is_ghost
    beyond[rows, cols] = is_beyond
    disparity[rows, cols] = np.where(np.isfinite(best_r[ri, ci]), dr, -1)
    check = DisparityCheck(bad, obstacle, occluded, beyond, disparity, D)
    return check, _fractions(check.counted, ok, table.roi)


def decide(obstacles: Sequence[bool], r: Sequence[float] | None = None, front_action: str = "stop") -> str:
    """The paper's avoidance rule for obstacles in (left-front, front, right-front).

    Left-front only -> ``turn-right``; right-front only -> ``turn-left``; none, or both sides
    with the front clear -> ``go``; front -> ``stop`` (``front_action="turn"``: turn to the
    side whose sub-region is clear, the higher ``r`` if both are; ``stop`` if neither is)."""
    left, front, right = (bool(o) for o in obstacles)
    if not front:
        if left and not right:
            return "turn-right"
        if right and not left:
            return "turn-left"
        return "go"
    if front_action == "turn" and not (left and right):
        if left:
            return "turn-left"
        if right:
            return "turn-right"
        if r is not None and r[0] > r[2]:
            return "turn-left"
        return "turn-right"
    return "stop"


@dataclass(frozen=True, eq=False)
class StereoDetection:
    """One frame's result.

    Attributes
    ----------
    r : ndarray (3,), float64, score per sub-region (left-front, front, right-front): NProd, or the match score
    obstacle : ndarray (3,), bool, r < T (the sub-region's T)
    decision : one of :data:`DECISIONS`
    time_s : float, wall time of remap + NProd + decision (s)
    remapped : ndarray (h, w) float32 over the ROI, or None
    difference : ndarray (h, w) float32, |remapped - right| over the ROI (0 where not valid), or None
    check : DisparityCheck or None, the per-pixel disparity check (``score="match-lr"`` with images)
    """

    r: np.ndarray
    obstacle: np.ndarray
    decision: str
    time_s: float
    remapped: np.ndarray | None = None
    difference: np.ndarray | None = None
    check: DisparityCheck | None = None


def _region_scores(x: np.ndarray, y: np.ndarray, valid: np.ndarray, roi: Roi) -> np.ndarray:
    x0 = roi[0]
    return np.array([nprod(x[:, a - x0:b - x0], y[:, a - x0:b - x0], valid[:, a - x0:b - x0])
                     for a, _, b, _ in subregions(roi)])


def detect(left: Any, right: Any, table: RemapTable, config: StereoConfig = StereoConfig(), *,
           images: bool = False) -> StereoDetection:
    """R per sub-region, obstacles (R < T) and the decision for one pair (module docstring)."""
    left, right = check_pair(left, right)
    start = time.perf_counter()
    x = remap(left, table, backend=config.remap_backend)
    x0, y0, x1, y1 = table.roi
    y = right[y0:y1, x0:x1]
    check = None
    if config.score == "match":
        r = match_scores(x, y, table.valid, table.roi, sigma=config.match_sigma, grey=config.match_grey)
    elif config.score == "match-lr":
        check, r = disparity_check(left, right, table, sigma=config.match_sigma, grey=config.match_grey,
                                   window=config.lr_window, min_disparity=config.lr_min_disparity,
                                   tolerance=config.lr_tolerance, max_disparity=config.lr_range, remapped=x)
    else:
        r = _region_scores(x, y, table.valid, table.roi)
    obstacle = ~(r >= config.thresholds)  # NaN (no valid pixel) counts as an obstacle
    decision = decide(obstacle, r, config.front_action)
    elapsed = time.perf_counter() - start
    diff = np.where(table.valid, np.abs(x - y), 0.0).astype(np.float32) if images else None
    return StereoDetection(r, obstacle, decision, elapsed, x if images else None, diff,
                           check if images else None)


@dataclass
class StereoDetector:
    """Stateful detector: ``reset(seed=...)`` then ``step(left, right) -> StereoDetection``.

    With ``config.keep_learning`` the matches of every frame judged obstacle-free that lie
    within ``learn_tol_px`` of the current mapping are pooled (at most ``learn_pool``, oldest
    dropped) and every ``learn_every`` such frames the network
    is refined for ``learn_epochs`` from its current weights and the table rebuilt."""

    mapping: StereoMapping
    roi: Roi
    image_shape: tuple[int, int]
    config: StereoConfig = field(default_factory=StereoConfig)

    def __post_init__(self) -> None:
        self.roi = check_roi(self.roi, self.image_shape)
        self.reset()

    def reset(self, *, seed: int = 0) -> None:
        self._net = self.mapping.net
        self.table = build_remap_table(self._net, self.roi, self.image_shape)
        self._pool_l = np.zeros((0, 2))
        self._pool_r = np.zeros((0, 2))
        self._clear = 0
        self.updates = 0
        self._seed = seed

    @property
    def net(self) -> MLP:
        return self._net

    def step(self, left: Any, right: Any, *, images: bool = False) -> StereoDetection:
        det = detect(left, right, self.table, self.config, images=images)
        if self.config.keep_learning and not det.obstacle.any():
            m = match_corners(left, right, self.roi, self.config)
            # only matches that follow the current mapping: an obstacle the frame missed must
            # not teach the network to map it as road
            ok = np.linalg.norm(self._net(m.left) - m.right, axis=1) <= self.config.learn_tol_px \
                if len(m) else np.zeros(0, bool)
            cap = self.config.learn_pool
            self._pool_l = np.concatenate([self._pool_l, m.left[ok]])[-cap:]
            self._pool_r = np.concatenate([self._pool_r, m.right[ok]])[-cap:]
            self._clear += 1
            if self._clear % self.config.learn_every == 0 and len(self._pool_l) >= self.config.min_matches:
                res = train_mlp(self._net, self._pool_l, self._pool_r, method=self.config.method,
                                epochs=self.config.learn_epochs, configure=False)
                self._net = res.net
                self.table = build_remap_table(self._net, self.roi, self.image_shape)
                self.updates += 1
        return det


def config_dict(config: StereoConfig) -> dict[str, Any]:
    """Plain dict of a config (for JSON output)."""
    return to_mapping(config)


# ----------------------------------------------------------------------------- point files
POINT_COLUMNS = ("u_left", "v_left", "u_right", "v_right")


def parse_points_csv(text: str, *, source: str = "points") -> tuple[np.ndarray, np.ndarray]:
    """Matched points from CSV text: a header naming the columns ``u_left, v_left, u_right,
    v_right`` (any order, extra columns ignored), then one match per line; ``#`` lines are
    comments. Returns (left (N, 2), right (N, 2)) float64 px."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise InputError(f"{source}: no header line (need columns {', '.join(POINT_COLUMNS)})")
    header = [h.strip().lower() for h in lines[0].split(",")]
    missing = [c for c in POINT_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{source}: missing column(s) {', '.join(missing)} in header {lines[0]!r}")
    cols = [header.index(c) for c in POINT_COLUMNS]
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        parts = ln.split(",")
        if len(parts) != len(header):
            raise InputError(f"{source}: data line {n} has {len(parts)} fields, the header {len(header)}")
        try:
            vals = [float(parts[c]) for c in cols]
        except ValueError:
            raise InputError(f"{source}: data line {n} holds a non-number: {ln!r}") from None
        if not all(np.isfinite(vals)):
            raise InputError(f"{source}: data line {n} holds NaN or infinity: {ln!r}")
        rows.append(vals)
    if not rows:
        raise InputError(f"{source}: no data lines")
    arr = np.asarray(rows, np.float64)
    return arr[:, :2].copy(), arr[:, 2:].copy()


def load_points_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """:func:`parse_points_csv` of a file (a missing or undecodable file raises InputError)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"points file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text (CSV) file") from None
    return parse_points_csv(text, source=str(path))


def paper_table1() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1: 17 matched feature points, (left (17, 2), right (17, 2)) px (u, v)."""
    from importlib.resources import files

    text = files("focalnav").joinpath("data/stereo/table1.csv").read_text(encoding="utf-8")
    return parse_points_csv(text, source="Table 1 data")


def calibrate_threshold(scores: Any, *, margin: float = 0.005) -> float:
    """A threshold T from the scores (any shape) of obstacle-free frames: their minimum less
    ``margin`` (so every obstacle-free frame it was set on passes), clipped to (0, 1]."""
    s = np.asarray(scores, dtype=np.float64).ravel()
    s = s[np.isfinite(s)]
    if s.size == 0:
        raise InputError("need the scores of at least one obstacle-free frame to set the threshold")
    return float(np.clip(s.min() - margin, 1e-6, 1.0))


def calibrate_region_thresholds(scores: Any, *, margin: float = 0.02) -> tuple[float, float, float]:
    """T per sub-region from the scores (F, 3) of obstacle-free frames: each column's minimum
    less ``margin`` (:func:`calibrate_threshold` per sub-region)."""
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != 3:
        raise InputError(f"need scores of shape (frames, 3), got {s.shape}")
    return tuple(calibrate_threshold(s[:, k], margin=margin) for k in range(3))  # type: ignore[return-value]
