"""The VO-failure pipeline, part 2: stereo VO over a drive with restarts at 5 m error, the
similarity fit that calibrates each sub-trajectory, and the windowed (local) VO error.

Follows ``predicting-vo-failure-offroad`` (Sec. III):

- :func:`run_vo` runs :class:`~focalnav.systems.vofail.stereo_vo.StereoVO` (the stated substitute for
  DSO) over a recorded drive through :func:`run_with_restarts`: after ``calib_m`` of travel each
  sub-trajectory is calibrated to ground truth by a similarity fit (Umeyama, rotation,
  translation, scale); when the error exceeds ``threshold_m`` the VO restarts from ground truth.
  On a straight stretch the Umeyama rotation is undetermined (collinear points); the fit then
  keeps the VO's start orientation (it starts at the true pose) and fits scale and translation.
- :func:`windowed_errors` is the local VO error: that of a VO started from the truth a fixed
  distance of driving earlier, composed of the VO's own frame-to-frame motion.

Frames: world (x forward along the route, z up), camera (x right, y down, z forward), metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.core.trajectory import umeyama
from focalnav.systems.vofail.drive import DriveLog, VOFailConfig
from focalnav.systems.vofail.stereo_vo import StereoVO, StereoVOConfig

#: Methods of :class:`SimilarityFit`: Umeyama's closed form, or the named fallback for a
#: (nearly) collinear set (identity rotation, least-squares scale along the line).
FIT_METHODS = ("umeyama", "collinear-fallback")


@dataclass(frozen=True)
class SimilarityFit:
    """A fitted similarity ``ref ~ scale R est + translation``.

    Attributes
    ----------
    rotation : ndarray (3, 3); translation : ndarray (3,), m; scale : float (after any bound)
    method : str, one of :data:`FIT_METHODS`
    raw_scale : float, the least-squares scale before the bound
    scale_clipped : bool, True where the bound changed the scale
    """

    rotation: np.ndarray
    translation: np.ndarray
    scale: float
    method: str
    raw_scale: float
    scale_clipped: bool


def fit_similarity(est: np.ndarray, ref: np.ndarray, *, scale_bound: float = 0.0,
                   collinear_ratio: float = 0.0, metric: bool = False) -> SimilarityFit:
    """Similarity ``ref ~ c R est + t`` by Umeyama, with a named fallback and a scale bound.

    On a collinear (straight) set the rotation about the line is undetermined: Umeyama is
    skipped for the ``collinear-fallback`` (R = I, the VO starts at the true pose; scale and
    translation by least squares). A set counts as collinear when core's Umeyama rejects it or
    its second singular value is below ``collinear_ratio`` times the first (spread across the
    line relative to along it). ``scale_bound`` > 0 clips the scale to ``[1 / (1 + b), 1 + b]``
    (a metric stereo VO should need no more) and refits the translation. ``metric`` fixes the
    scale at 1 (an SE(3) fit, v4: a stereo VO is metric, and a scale fitted on 3 m of poorly
    tracked ground, e.g. clipped to 1/1.1, adds 9 % of every later metre to the error);
    ``raw_scale`` still reports the least-squares scale.

    Parameters
    ----------
    est, ref : ndarray (N, 3), m
    scale_bound : float >= 0 (0: unbounded)
    collinear_ratio : float in [0, 1)
    """
    est = check_real_array(est, "est", ndim=2).astype(float)
    ref = check_real_array(ref, "ref", ndim=2).astype(float)
    if not scale_bound >= 0 or not 0 <= collinear_ratio < 1:
        raise InputError(f"scale_bound must be >= 0 and collinear_ratio in [0, 1), got {scale_bound}, "
                         f"{collinear_ratio}")
    if est.shape != ref.shape or est.ndim != 2 or est.shape[1] != 3 or len(est) < 1:
        raise InputError(f"est and ref must both have shape (N >= 1, 3), got {est.shape} and {ref.shape}")
    mx, my = est.mean(axis=0), ref.mean(axis=0)
    sv = np.linalg.svd(ref - my, compute_uv=False)
    fit = None
    if not (collinear_ratio > 0 and sv[1] < collinear_ratio * sv[0]):
        try:
            rot, t, c = umeyama(est, ref, with_scale=True)
            if metric:
                rot, t, _ = umeyama(est, ref, with_scale=False)
            fit = (rot, float(c), "umeyama", t)
        except InputError:
            fit = None
    if fit is None:
        xc = est - mx
        var = float((xc ** 2).sum())
        c = float(((ref - my) * xc).sum() / var) if var > 1e-12 else 1.0
        c = c if c > 0 else 1.0
        fit = (np.eye(3), c, "collinear-fallback", my - c * mx)
    rot, raw, method, t = fit
    if metric:
        return SimilarityFit(rot, np.asarray(my - rot @ mx, float), 1.0, method, raw, False)
    c = float(np.clip(raw, 1.0 / (1.0 + scale_bound), 1.0 + scale_bound)) if scale_bound > 0 else raw
    if c != raw:
        t = my - c * rot @ mx
    return SimilarityFit(rot, np.asarray(t, float), c, method, raw, bool(c != raw))


def similarity_fit(est: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Similarity ``ref ~ c R est + t`` by Umeyama; on a collinear (straight) set, where the
    rotation is undetermined, R = I and only scale and translation are fitted (unbounded:
    the v2 pipeline's fit; :func:`fit_similarity` names the fallback and bounds the scale).

    Parameters
    ----------
    est, ref : ndarray (N, 3), m

    Returns
    -------
    rotation (3, 3), translation (3,) m, scale
    """
    f = fit_similarity(est, ref)
    return f.rotation, f.translation, f.scale


@dataclass(frozen=True)
class RestartRun:
    """VO positions and errors with restarts.

    Attributes
    ----------
    est_xyz : ndarray (N, 3), calibrated VO positions (m)
    errors_m : ndarray (N,), || est - truth || (m), after calibration once calibrated
    sub_id : ndarray (N,), int, sub-trajectory of each frame
    sub_start, sub_end : ndarray (S,), int, first and last frame of each sub-trajectory
    distance_m : ndarray (S,), distance driven in each sub-trajectory (m)
    failed : ndarray (S,), bool, the sub-trajectory ended with error > threshold (or lost)
    calibrations : tuple of SimilarityFit, one per sub-trajectory that reached ``calib_m``
    """

    est_xyz: np.ndarray
    errors_m: np.ndarray
    sub_id: np.ndarray
    sub_start: np.ndarray
    sub_end: np.ndarray
    distance_m: np.ndarray
    failed: np.ndarray
    calibrations: tuple[SimilarityFit, ...] = ()

    @property
    def n_sub(self) -> int:
        return len(self.sub_start)

    def distance_before_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Fig. 4 analogue: sorted distances before error of the failed sub-trajectories (m)
        and the fraction of failed sub-trajectories that went at least that far."""
        d = np.sort(self.distance_m[self.failed])
        return d, 1.0 - np.arange(len(d)) / max(len(d), 1)


def run_with_restarts(estimate: Callable[[int, bool], np.ndarray], truth_xyz: np.ndarray, *,
                      threshold_m: float = 5.0, calib_m: float = 3.0, scale_bound: float = 0.0,
                      collinear_ratio: float = 0.0, lost: np.ndarray | None = None,
                      metric: bool = False) -> RestartRun:
    """Run an estimator with calibration and restarts.

    Parameters
    ----------
    estimate : callable ``(k, restart) -> (3,)`` position at frame k (m); ``restart`` is True at
        frame 0 and after each failure, when the estimator must start again from the truth at k
    truth_xyz : ndarray (N, 3), true positions (m)
    threshold_m : float, a sub-trajectory ends at the first frame with error > this (m)
    calib_m : float, after this much travel the sub-trajectory is similarity-calibrated (m)
    scale_bound, collinear_ratio, metric : passed to :func:`fit_similarity` (0, 0, False: the v2 fit)
    lost : ndarray (N,) bool, optional: frames where the estimator reported itself lost (v4). A
        lost frame also ends its sub-trajectory as failed, and the estimator restarts from the
        truth at the next frame -- as DSO, which the paper runs, stops estimating when it loses
        track instead of holding a stale pose whose error then stays put on good ground
    """
    truth = check_real_array(truth_xyz, "truth_xyz", ndim=2).astype(float)
    if truth.shape[1] != 3 or len(truth) < 2:
        raise InputError(f"truth_xyz must have shape (N >= 2, 3), got {truth.shape}")
    if not threshold_m > 0 or not calib_m > 0:
        raise InputError(f"threshold_m and calib_m must be > 0, got {threshold_m}, {calib_m}")
    n = len(truth)
    lost_f = np.zeros(n, bool) if lost is None else np.asarray(lost, bool)
    if lost_f.shape != (n,):
        raise InputError(f"lost must have shape ({n},), got {lost_f.shape}")
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(truth, axis=0), axis=1))])
    raw = np.zeros((n, 3))
    est = np.zeros((n, 3))
    err = np.zeros(n)
    sub = np.zeros(n, int)
    starts, ends, failed = [0], [], []
    calib: SimilarityFit | None = None
    fits: list[SimilarityFit] = []
    restart = True
    for k in range(n):
        p = check_real_array(estimate(k, restart), f"estimate at frame {k}", shape=(3,))
        raw[k] = p
        k0 = starts[-1]
        restart = False
        if calib is None and path[k] - path[k0] >= calib_m:
            calib = fit_similarity(raw[k0:k + 1], truth[k0:k + 1], scale_bound=scale_bound,
                                   collinear_ratio=collinear_ratio, metric=metric)
            fits.append(calib)
        est[k] = p if calib is None else calib.scale * calib.rotation @ p + calib.translation
        err[k] = float(np.linalg.norm(est[k] - truth[k]))
        sub[k] = len(starts) - 1
        if (err[k] > threshold_m or lost_f[k]) and k + 1 < n:
            ends.append(k)
            failed.append(True)
            starts.append(k + 1)
            calib = None
            restart = True
    ends.append(n - 1)
    failed.append(bool(err[n - 1] > threshold_m or lost_f[n - 1]))
    s, e = np.array(starts), np.array(ends)
    return RestartRun(est, err, sub, s, e, path[e] - path[s], np.array(failed, bool), tuple(fits))


@dataclass(frozen=True)
class VORun:
    """VO over a drive: ``restarts`` (errors, sub-trajectories), per-frame ``tracked`` (N,)
    bool and ``inliers`` (N,) int, ``seconds`` of VO compute, the raw VO left-camera poses
    ``raw_cam2world`` (N, 4, 4) (each sub-trajectory starts at the true pose) and
    ``restarted`` (N,) bool, True where the VO (re)started at that frame."""

    restarts: RestartRun
    tracked: np.ndarray
    inliers: np.ndarray
    seconds: float
    raw_cam2world: np.ndarray
    restarted: np.ndarray


def run_vo(log: DriveLog, config: VOFailConfig | None = None, vo_config: StereoVOConfig | None = None) -> VORun:
    """Stereo VO over ``log`` with calibration and restarts (:func:`run_with_restarts`)."""
    import time

    c = config or VOFailConfig()
    vo = StereoVO(log.focal_px, log.principal_point, log.baseline_m, vo_config)
    n = len(log.times_s)
    tracked = np.zeros(n, bool)
    inliers = np.zeros(n, int)
    raw = np.zeros((n, 4, 4))
    restarted = np.zeros(n, bool)
    restarts = [0]

    def estimate(k: int, restart: bool) -> np.ndarray:
        if restart:
            m = log.cam2world[k]
            vo.reset(Pose(m[:3, :3], m[:3, 3]), seed=c.seed * 1000 + restarts[0])
            restarts[0] += 1
            restarted[k] = True
        s = vo.step(log.left[k], log.right[k])
        tracked[k], inliers[k] = s.tracked, s.n_inliers
        raw[k] = s.cam2world.matrix
        return s.cam2world.translation

    t0 = time.perf_counter()
    run = run_with_restarts(estimate, log.cam2world[:, :3, 3], threshold_m=c.threshold_m, calib_m=c.calib_m,
                            scale_bound=c.calib_scale_bound, collinear_ratio=c.calib_collinear_ratio)
    return VORun(run, tracked, inliers, time.perf_counter() - t0, raw, restarted)


def windowed_errors(est_cam2world: np.ndarray, true_cam2world: np.ndarray, path_m: np.ndarray,
                    window_m: float, restarted: np.ndarray | None = None) -> np.ndarray:
    """Local VO error: at each frame k, the position error of a VO started from the true pose
    ``window_m`` of driving earlier (frame j, the last frame at least ``window_m`` back),
    i.e. the translation of the relative pose error ``(Q_j^-1 Q_k)^-1 (P_j^-1 P_k)``, where the
    VO motion ``P_j^-1 P_k`` is composed of its frame-to-frame increments (at a frame where
    the VO restarted, the increment into it is unknown and taken from the truth).

    Parameters
    ----------
    est_cam2world, true_cam2world : ndarray (N, 4, 4), VO and true camera poses
    path_m : ndarray (N,), distance driven (m), non-decreasing
    window_m : float, > 0 (m)
    restarted : ndarray (N,) bool, optional; frames where the VO (re)started

    Returns
    -------
    ndarray (N,), m; NaN for frames less than ``window_m`` from the start
    """
    P = check_real_array(est_cam2world, "est_cam2world", ndim=3).astype(float)
    n = len(P)
    Q = check_real_array(true_cam2world, "true_cam2world", shape=(n, 4, 4)).astype(float)
    s = check_real_array(path_m, "path_m", shape=(n,)).astype(float)
    if P.shape[1:] != (4, 4):
        raise InputError(f"est_cam2world must have shape (N, 4, 4), got {P.shape}")
    if not window_m > 0:
        raise InputError(f"window_m must be > 0, got {window_m}")
    if n and (np.diff(s) < 0).any():
        raise InputError("path_m must be non-decreasing")
    rs = np.zeros(n, bool) if restarted is None else np.asarray(restarted, bool)
    if rs.shape != (n,):
        raise InputError(f"restarted must have shape ({n},), got {rs.shape}")
    # increments, truth where the VO restarted; cumulative products give a restart-free track
    inc = np.linalg.inv(P[:-1]) @ P[1:]
    true_inc = np.linalg.inv(Q[:-1]) @ Q[1:]
    inc[rs[1:]] = true_inc[rs[1:]]
    track = np.empty_like(P)
    if n:
        track[0] = Q[0]
    for k in range(1, n):
        track[k] = track[k - 1] @ inc[k - 1]
    out = np.full(n, np.nan)
    j = np.searchsorted(s, s - window_m, side="right") - 1  # last frame at least window_m back
    for k in np.flatnonzero(j >= 0):
        rel_est = np.linalg.inv(track[j[k]]) @ track[k]
        rel_true = np.linalg.inv(Q[j[k]]) @ Q[k]
        out[k] = float(np.linalg.norm((np.linalg.inv(rel_true) @ rel_est)[:3, 3]))
    return out


def drift_by_region(log: DriveLog, run: VORun, *, window_m: float = 20.0) -> dict[str, tuple[float, int]]:
    """VO drift per region: the :func:`windowed_errors` over ``window_m`` at frames whose whole
    window lies in one region, as a percentage of the distance (``100 e / window_m``).

    Returns
    -------
    dict region -> (median drift in % of distance driven, number of such frames); NaN, 0
    where a region has no frame with a whole window inside it
    """
    w = windowed_errors(run.raw_cam2world, log.cam2world, log.path_m, window_m, run.restarted)
    s = log.path_m
    reg = np.array(log.regions)
    j = np.searchsorted(s, s - window_m, side="right") - 1
    out: dict[str, tuple[float, int]] = {}
    for name in sorted(set(log.regions)):
        inside = np.zeros(len(s), bool)
        for k in np.flatnonzero((j >= 0) & (reg == name) & np.isfinite(w)):
            inside[k] = bool((reg[j[k]:k + 1] == name).all())
        vals = w[inside]
        out[name] = (float(100.0 * np.median(vals) / window_m) if len(vals) else float("nan"), len(vals))
    return out


__all__ = ["FIT_METHODS", "RestartRun", "SimilarityFit", "VORun", "drift_by_region", "fit_similarity", "run_vo",
           "run_with_restarts", "similarity_fit", "windowed_errors"]
