"""The learned left -> right road mapping (:func:`fit_mapping`, :class:`StereoMapping`) and the
affine and homography fits it is compared with.

The 2-4-2 network (tanh hidden, linear output, ``mapminmax`` scaling; :mod:`focalnav.learn.mlp`)
maps left (u, v) to right (u, v); its fit error (RMS, pixels) and leave-one-out error (k-fold
for more than ``loo_max`` points) come with it. :func:`fit_from_pairs` matches the corners of
obstacle-free pairs (:mod:`~focalnav.systems.stereo.matching`), drops mismatches and fits the
network on the rest.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.core.rng import RngLike, as_generator
from focalnav.learn.mlp import MLP, check_format, train_mlp
from focalnav.systems.stereo.config import Roi, StereoConfig, check_pair, check_roi
from focalnav.systems.stereo.matching import Matches, match_corners

MAPPING_FORMAT = "focalnav.StereoMapping"
MAPPING_VERSION = 1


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


def train_network(points_left: np.ndarray, points_right: np.ndarray, config: StereoConfig = StereoConfig(),  # noqa: B008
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


def fit_mapping(points_left: Any, points_right: Any, config: StereoConfig = StereoConfig(), *,  # noqa: B008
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


def fit_from_pairs(pairs: Sequence[tuple[Any, Any]], roi: Roi, config: StereoConfig = StereoConfig(), *,  # noqa: B008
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
