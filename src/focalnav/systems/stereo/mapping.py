"""The learned left -> right road mapping (:func:`fit_mapping`, :class:`StereoMapping`) and the
affine and homography fits it is compared with.

The 2-4-2 network (tanh hidden, linear output, ``mapminmax`` scaling; :mod:`focalnav.learn.mlp`)
maps left (u, v) to right (u, v); its fit error (RMS, pixels) and leave-one-out error (k-fold
for more than ``loo_max`` points) come with it. :func:`fit_from_pairs` matches the corners of
obstacle-free pairs (:mod:`~focalnav.systems.stereo.matching`), drops mismatches and fits the
network on the rest.
"""

from __future__ import annotations

import dataclasses
import functools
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
from focalnav.systems.stereo.matching import (
    Matches,
    detect_corners,
    match_corners,
    refine_matches,
    row_best_disparity,
)

MAPPING_FORMAT = "focalnav.StereoMapping"
MAPPING_VERSION = 1
#: Keys a mapping file may hold (StereoMapping.to_dict writes exactly these).
_MAPPING_KEYS = frozenset({"format", "format_version", "net", "roi", "image_shape", "n_points", "rms_px",
                           "loo_px", "homography", "plane_rms_px", "n_rejected"})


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


def _normaliser(p: np.ndarray) -> np.ndarray:
    c = p.mean(0)
    s = np.sqrt(2.0) / max(np.mean(np.linalg.norm(p - c, axis=1)), 1e-12)
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


def homography_ransac(points_left: Any, points_right: Any, inlier_px: float, *, rng: RngLike = 0,
                      iterations: int = 1000, ground: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The road-plane homography of matched points (N, 2) by RANSAC, left -> right.

    ``iterations`` minimal 4-point DLT fits on samples drawn from ``rng`` (all solved at once),
    the one with the most points within ``inlier_px`` (transfer error in the right image) wins
    (ties: the smaller summed error), then two least-squares refits (:func:`homography_dlt`) on
    its inliers. With ``ground`` only candidates of a plane seen from above count: its
    horizontal disparity ``|u_left - u_right|`` must grow from the points' top row to their
    bottom row (a road nears the camera towards the image bottom; an obstacle's face, a
    facade or the back of a van keeps its disparity, and on a ROI full of one that plane
    could otherwise win). Returns (H (3, 3), inliers (N,) bool). Raises InputError with under
    4 points."""
    pl, pr = _check_points(points_left, points_right, 4)
    if not inlier_px > 0:
        raise InputError(f"the RANSAC inlier distance must be > 0 px, got {inlier_px}")
    gen = as_generator(rng)
    n = len(pl)
    Tl, Tr = _normaliser(pl), _normaliser(pr)
    a = np.c_[pl, np.ones(n)] @ Tl.T
    b = np.c_[pr, np.ones(n)] @ Tr.T
    samples = np.array([gen.choice(n, 4, replace=False) for _ in range(iterations)])
    x, y = a[samples, 0], a[samples, 1]
    u, v = b[samples, 0], b[samples, 1]
    z, o = np.zeros_like(x), np.ones_like(x)
    rows_v = np.stack([z, z, z, -x, -y, -o, v * x, v * y, v], axis=-1)
    rows_u = np.stack([x, y, o, z, z, z, -u * x, -u * y, -u], axis=-1)
    A = np.concatenate([rows_v, rows_u], axis=1)  # (iterations, 8, 9)
    _, _, vt = np.linalg.svd(A)
    Hs = np.linalg.inv(Tr) @ vt[:, -1].reshape(-1, 3, 3) @ Tl
    q = np.einsum("kij,nj->kni", Hs, np.c_[pl, np.ones(n)])
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.linalg.norm(q[..., :2] / q[..., 2:3] - pr[None], axis=-1)
    err = np.where(np.isfinite(err), err, np.inf)
    inl = err <= inlier_px
    score = inl.sum(1) - 1e-6 * np.where(inl, err, 0.0).sum(1)
    if ground:
        ends = np.array([[np.median(pl[:, 0]), pl[:, 1].min(), 1.0], [np.median(pl[:, 0]), pl[:, 1].max(), 1.0]])
        e = np.einsum("kij,nj->kni", Hs, ends)
        with np.errstate(divide="ignore", invalid="ignore"):
            disp = np.abs(ends[None, :, 0] - e[..., 0] / e[..., 2])
        score = np.where(disp[:, 1] > disp[:, 0] + 0.5, score, -np.inf)
    if not np.isfinite(score).any():
        raise InputError("no road plane among the matches: no candidate homography has a disparity growing"
                         " towards the bottom of the ROI (is the ROI on the road?)")
    mask = inl[int(np.argmax(score))]
    H = Hs[int(np.argmax(score))]
    for _ in range(2):
        if mask.sum() < 4:
            break
        H = homography_dlt(pl[mask], pr[mask])
        mask = np.linalg.norm(apply_homography(H, pl) - pr, axis=1) <= inlier_px
    return H / H[2, 2], mask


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
    loo_px : float, leave-one-out (or 10-fold) RMS error (px); NaN when not cross-validated
    homography : ndarray (3, 3) or None, the road-plane homography of the plane check (left -> right)
    plane_rms_px : float, RMS distance of the training points to that homography (px; NaN without)
    n_rejected : int, matches the plane check rejected (off the road plane: obstacles, mismatches)
    """

    net: MLP
    roi: Roi | None
    image_shape: tuple[int, int] | None
    n_points: int
    rms_px: float
    loo_px: float
    homography: np.ndarray | None = None
    plane_rms_px: float = float("nan")
    n_rejected: int = 0

    @property
    def verdict(self) -> str:
        """``good`` (held-out error <= 1 px), ``usable`` (<= 2 px), ``poor`` (more: the net
        overfits or the points are not one road plane), or ``unchecked`` (no cross-validation)."""
        e = self.loo_px
        if not np.isfinite(e):
            return "unchecked"
        return "good" if e <= 1.0 else "usable" if e <= 2.0 else "poor"

    def __call__(self, points_left: np.ndarray) -> np.ndarray:
        return self.net(points_left)

    def to_dict(self) -> dict[str, Any]:
        return {"format": MAPPING_FORMAT, "format_version": MAPPING_VERSION, "net": self.net.to_dict(),
                "roi": None if self.roi is None else list(self.roi),
                "image_shape": None if self.image_shape is None else list(self.image_shape),
                "n_points": self.n_points, "rms_px": self.rms_px, "loo_px": self.loo_px,
                "homography": None if self.homography is None else np.asarray(self.homography).tolist(),
                "plane_rms_px": self.plane_rms_px, "n_rejected": self.n_rejected}

    @classmethod
    def from_dict(cls, d: Any, *, source: str = "mapping") -> StereoMapping:
        check_format(d, MAPPING_FORMAT, MAPPING_VERSION, source)
        unknown = sorted(set(d) - _MAPPING_KEYS)
        if unknown:  # a misspelt key would otherwise be ignored
            raise InputError(f"{source}: unknown key(s) {', '.join(map(repr, unknown))}"
                             f" (known: {', '.join(sorted(_MAPPING_KEYS))})")
        try:
            net = MLP.from_dict(d["net"], source=f"{source}: net")
            if net.n_in != 2 or net.n_out != 2:
                raise InputError(f"{source}: the network must map 2 inputs to 2 outputs")
            roi = None if d["roi"] is None else tuple(int(v) for v in d["roi"])
            shape = None if d["image_shape"] is None else tuple(int(v) for v in d["image_shape"])
            if (roi is not None and len(roi) != 4) or (shape is not None and len(shape) != 2):
                raise InputError(f"{source}: roi needs 4 values and image_shape 2")
            H = d.get("homography")
            if H is not None:
                H = check_real_array(H, f"{source}: homography", ndim=2).astype(np.float64)
                if H.shape != (3, 3):
                    raise InputError(f"{source}: homography must be 3 x 3, got {H.shape}")
            plane = d.get("plane_rms_px")
            return cls(net, roi, shape, int(d["n_points"]), float(d["rms_px"]),  # type: ignore[arg-type]
                       float("nan") if d["loo_px"] is None else float(d["loo_px"]), H,
                       float("nan") if plane is None else float(plane), int(d.get("n_rejected", 0)))
        except KeyError as exc:
            raise InputError(f"{source}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"{source}: malformed field ({exc})") from None

    def save(self, path: str | Path) -> Path:
        """Write as JSON (atomically: a sibling temp file, then rename)."""
        from focalnav.core.output import write_text_atomic

        def plain(v: Any) -> Any:  # NaN is not JSON: null
            return None if isinstance(v, float) and not np.isfinite(v) else v

        return write_text_atomic(path, json.dumps({k: plain(v) for k, v in self.to_dict().items()}, indent=1))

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


def _one_blas_thread(fn):
    """Run ``fn`` with one BLAS/OpenMP thread: the 2-4-2 net's matrices are tiny, and threaded
    BLAS on them cost ~4x the CPU time of one thread on a 2-core machine (and the experiment
    runner trains with one thread, so the CLI and tests now fit what the runner fits)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1):
            return fn(*args, **kwargs)

    return wrapper


@_one_blas_thread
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


@_one_blas_thread
def fit_from_pairs(pairs: Sequence[tuple[Any, Any]], roi: Roi, config: StereoConfig = StereoConfig(), *,  # noqa: B008
                   rng: RngLike = 0, cross_validation: bool = True) -> tuple[StereoMapping, Matches]:
    """Match corners in ``roi`` of every obstacle-free pair and fit the mapping on all matches.

    With ``config.outlier_px`` > 0 mismatches (repeated texture, occlusions) are dropped
    before the final fit: first matches whose displacement differs by more than ``outlier_px``
    from the median displacement of their 8 nearest matches (:func:`consistent_matches`, no
    model assumed), then those farther than ``outlier_px`` from a first network fit.

    With ``config.homography_px`` > 0 (the plane check) the consistent matches must also fit
    one road-plane homography (:func:`homography_ransac`, ``homography_px`` inlier distance):
    matches off the plane (an obstacle in the ROI, a kerb) are rejected, then every left corner
    of every pair is re-matched by a dense SSD search around the homography's prediction
    (guided matching; kept within ``homography_px`` of it and when its best SSD match along the
    row agrees, :func:`~focalnav.systems.stereo.matching.row_best_disparity`), the homography
    refitted on them,
    and the network trained on those. The mapping records the homography, the training points'
    RMS distance to it and how many matches the check rejected. Returns the mapping and the
    matches it was trained on."""
    if len(pairs) == 0:
        raise InputError("need at least one stereo pair to fit the mapping")
    gen = as_generator(rng) if config.homography_px > 0 else None
    checked = [check_pair(left, right) for left, right in pairs]
    shape = checked[0][0].shape
    for k, (left, _) in enumerate(checked):
        if left.shape != shape:
            raise InputError(f"pair {k} is {left.shape}, earlier pairs {shape}: all pairs must be one size")
    roi = check_roi(roi, shape)
    lefts, rights, ssds = [], [], []
    nl = nr = 0
    for left, right in checked:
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
    H, n_rejected = None, 0
    if gen is not None:
        H, matches, n_rejected = _plane_check(checked, roi, matches, config, gen)
    if config.outlier_px > 0:
        if len(matches) >= config.min_matches:
            net = train_network(matches.left, matches.right, config, rng=rng if gen is None else gen)
            keep = np.linalg.norm(net(matches.left) - matches.right, axis=1) <= config.outlier_px
            matches = Matches(matches.left[keep], matches.right[keep], matches.ssd[keep], nl, nr)
        if len(matches) < config.min_matches:
            raise InputError(f"too few consistent SSD matches to train the network: {len(matches)} agree"
                             f" within {config.outlier_px} px with their neighbours and a first fit"
                             f" (need {config.min_matches})")
    mapping = fit_mapping(matches.left, matches.right, config, rng=rng if gen is None else gen, roi=roi,
                          image_shape=shape, cross_validation=cross_validation)
    if H is not None:
        plane = _rms(apply_homography(H, matches.left), matches.right)
        mapping = dataclasses.replace(mapping, homography=H, plane_rms_px=plane, n_rejected=n_rejected)
    return mapping, matches


def _plane_check(pairs: list[tuple[np.ndarray, np.ndarray]], roi: Roi, matches: Matches, config: StereoConfig,
                 gen: np.random.Generator) -> tuple[np.ndarray, Matches, int]:
    """RANSAC road homography of ``matches``, then guided re-matching (:func:`fit_from_pairs`)."""
    tol = config.homography_px
    if len(matches) < max(4, config.min_matches):
        raise InputError(f"too few consistent SSD matches for the plane check: {len(matches)}")
    H, inl = homography_ransac(matches.left, matches.right, tol, rng=gen)
    if inl.sum() < config.min_matches:
        raise InputError(f"the matches do not fit one road plane: {int(inl.sum())} of {len(matches)} lie within"
                         f" {tol} px of the best homography (need {config.min_matches}); is the ROI road?")
    n_rejected = int((~inl).sum())
    lefts, rights, ssds = [], [], []
    for left, right in pairs:
        pts = detect_corners(left, roi, config)
        guess = apply_homography(H, pts)
        ok = np.isfinite(guess).all(1)
        got, ssd = refine_matches(left, right, pts[ok], guess[ok], config)
        near = np.isfinite(ssd) & (np.linalg.norm(got - guess[ok], axis=1) <= tol)
        # the point's best match along the row must be the plane's (not just a local minimum)
        best = row_best_disparity(left, right, pts[ok], config, rows=got[:, 1])
        near &= np.abs(best - (pts[ok][:, 0] - got[:, 0])) <= tol + 1.0
        lefts.append(pts[ok][near])
        rights.append(got[near])
        ssds.append(ssd[near])
    guided = Matches(np.concatenate(lefts), np.concatenate(rights), np.concatenate(ssds),
                     matches.n_left, matches.n_right)
    if len(guided) < config.min_matches:  # guided matching found fewer than RANSAC kept
        guided = Matches(matches.left[inl], matches.right[inl], matches.ssd[inl], matches.n_left, matches.n_right)
    H = homography_dlt(guided.left, guided.right)
    keep = np.linalg.norm(apply_homography(H, guided.left) - guided.right, axis=1) <= tol
    if keep.sum() >= max(4, config.min_matches):
        guided = Matches(guided.left[keep], guided.right[keep], guided.ssd[keep], guided.n_left, guided.n_right)
        H = homography_dlt(guided.left, guided.right)
    return H, guided, n_rejected
