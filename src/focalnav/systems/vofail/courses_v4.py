"""The v4 VO-failure pipeline on ``vofail-offroad-v3`` courses: one continuous VO pass per
course, the paper's restarts applied to its frame-to-frame motion, and a VO that counts as
failed where it loses track -- so that failure follows what the camera sees.

Why (diagnosed on training courses 1-6 and validation courses only, v3 data): v3's VO *holds its
pose* when it loses track and then recovers on good ground with the error it had. The paper's
label (error since the last restart < 1 m, restart at 5 m) then stays "poor" for tens of metres
of well-tracked gravel after a mud or sand patch (course 5: 40 m of gravel at 2.3-3.4 m error,
10 m drift 0.7-1.4 %), and every method, even an oracle told the terrain, was near chance.
DSO, which the paper runs, stops estimating when it loses track, and the paper observes (Fig. 4)
that once the error reaches 1 m it "continued to deviate rapidly", so there the 1-5 m stretch
before a restart is short and a poor label marks where tracking broke. v4 therefore (chosen on
training courses 1-6 only, courses 4 and 6 standing in for validation, before any v4 run on
validation or test courses; see docs/vofail.md):

- counts the VO as lost at a frame with fewer than :data:`LOST_MIN_INLIERS` PnP inliers (or a
  lost PnP), labels that frame poor (a lost tracker has no estimate) and restarts from the
  truth at the next frame (``run_with_restarts(lost=...)``);
- restarts when the error since the last restart passes :data:`RESTART_M` = 1 m, the label's
  threshold (the paper: 5 m, past which DSO had long diverged; our VO recovers and would carry a
  1-5 m offset over well-tracked ground);
- calibrates each sub-trajectory after 3 m with the scale fixed at 1 (``metric``: a stereo VO is
  metric; v3's scale fitted on 3 m of mud, clipped to 1/1.1, added 9 % of every later metre);
- keeps the paper's label definition: good when the calibrated error since the last restart is
  < 1 m when the vehicle reaches the place.

The VO runs once per course, continuously (it holds its pose where lost and re-matches over the
whole image); each sub-trajectory is that VO's frame-to-frame motion composed from the true pose
at its restart frame, which is what restarting a frame-to-frame VO from the truth gives (its
matching does not depend on the absolute pose), and lets the labels be recomputed without
re-driving. The drive, the VO and the patch geometry are cached on disk under
``FOCALNAV_CACHE_DIR`` (:func:`course_vo`); the labels are computed from them
(:func:`course_data_v4`).

Frames: world x forward along the course, y left, z up (m); camera x right, y down, z forward.
"""

from __future__ import annotations

import json

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.systems.vofail.courses import (
    DRIFT_WINDOW_M,
    TEST_COURSE_SEEDS_V4,
    VAL_COURSE_SEEDS_V4,
    CourseData,
    course_config,
    record_course_drive,
    region_window_drift,
    split_of,
)

#: The v4 VO counts as lost below this many PnP inliers (v3's StereoVO holds its pose below 15;
#: mud and sand give a median of 15-21, tracked well-textured ground 50-250).
LOST_MIN_INLIERS = 30
#: v4 restarts a sub-trajectory when its error passes the label's 1 m (the paper: 5 m).
RESTART_M = 1.0
#: Bump when :func:`course_vo`'s output changes (its disk-cache key).
COURSE_VO_VERSION = "vofail-course-vo-1"


def course_split_v4(seed: int) -> str:
    """``train``, ``val`` or ``test`` of a course seed in v4; other seeds are ``unused``."""
    return split_of(seed, TEST_COURSE_SEEDS_V4, VAL_COURSE_SEEDS_V4)


_VO_ARRAYS = ("patches", "target_frame", "target_path_m", "back_m", "region", "path_m", "frame_region", "true_c2w",
              "raw_c2w", "tracked", "inliers")


def course_vo(course: int, distance_m: float, *, noise_seed: int = 0) -> dict:
    """Drive ``distance_m`` of course ``course``, run the sub-pixel stereo VO once over the whole
    drive (no restarts) and cut the patches (geometry only, no labels).

    Returns
    -------
    dict of arrays: ``patches`` (P, h, w) uint8; ``target_frame`` (P,) int, ``target_path_m``,
    ``back_m`` (P,) m, ``region`` (P,) str; ``path_m`` (N,) m, ``frame_region`` (N,) str;
    ``true_c2w``, ``raw_c2w`` (N, 4, 4) true and VO left-camera poses (the VO starts at the
    true pose); ``tracked`` (N,) bool, ``inliers`` (N,) int; and ``vo_seconds`` (float)
    """
    from focalnav.core.cache import cache_entry
    from focalnav.systems.vofail.patches import cut_patches
    from focalnav.systems.vofail.stereo_vo import StereoVO, StereoVOConfig

    entry = cache_entry("vofail-course-vo", {"version": COURSE_VO_VERSION, "course": int(course),
                                             "distance_m": float(distance_m), "noise_seed": int(noise_seed)})
    if entry is not None and (entry / "vo.npz").exists():
        with np.load(entry / "vo.npz", allow_pickle=False) as z:
            out = {k: z[k] for k in _VO_ARRAYS}
            out["vo_seconds"] = float(json.loads(str(z["meta"]))["vo_seconds"])
        return out
    import time

    cfg = course_config(distance_m, seed=noise_seed)
    log = record_course_drive(int(course), float(distance_m), noise_seed=noise_seed)
    vo = StereoVO(log.focal_px, log.principal_point, log.baseline_m, StereoVOConfig(subpixel="parabola"))
    m = log.cam2world[0]
    vo.reset(Pose(m[:3, :3], m[:3, 3]), seed=int(noise_seed) * 1000)
    n = len(log.times_s)
    raw, tracked, inliers = np.zeros((n, 4, 4)), np.zeros(n, bool), np.zeros(n, int)
    t0 = time.perf_counter()
    for k in range(n):
        s = vo.step(log.left[k], log.right[k])
        raw[k], tracked[k], inliers[k] = s.cam2world.matrix, s.tracked, s.n_inliers
    secs = time.perf_counter() - t0
    ps = cut_patches(log, np.zeros(n), np.zeros(n, int), cfg)
    out = {"patches": ps.patches, "target_frame": ps.target_frame, "target_path_m": ps.target_path_m,
           "back_m": ps.back_m, "region": np.array(ps.region, dtype=str), "path_m": log.path_m,
           "frame_region": np.array(log.regions, dtype=str), "true_c2w": log.cam2world, "raw_c2w": raw,
           "tracked": tracked, "inliers": inliers}
    if entry is not None:
        from focalnav.core.imageio import save_npz

        save_npz(entry / "vo.npz", meta=np.array(json.dumps({"vo_seconds": secs})), **out)
    out["vo_seconds"] = secs
    return out


def restarts_from_motion(true_c2w: np.ndarray, raw_c2w: np.ndarray, lost: np.ndarray, distance_m: float, *,
                         seed: int = 0, metric: bool = True, threshold_m: float | None = None):
    """Restarts (:func:`~focalnav.systems.vofail.restarts.run_with_restarts`: calibration after
    3 m, the scale fixed at 1 with ``metric``, restart past ``threshold_m``, default
    :data:`RESTART_M`) applied to a continuous VO's frame-to-frame motion: each sub-trajectory
    starts at the true pose of its first frame and composes the VO increments
    ``raw_{k-1}^-1 raw_k``; a ``lost`` (N,) frame ends it too.

    Parameters
    ----------
    true_c2w, raw_c2w : ndarray (N, 4, 4), true and VO left-camera poses
    lost : ndarray (N,) bool
    distance_m : float, the drive's length (m); seed : int

    Returns
    -------
    RestartRun, and (N,) bool, the frames where a sub-trajectory started
    """
    from focalnav.systems.vofail.restarts import run_with_restarts

    cfg = course_config(distance_m, seed=seed)
    Q, R = np.asarray(true_c2w, float), np.asarray(raw_c2w, float)
    if Q.ndim != 3 or Q.shape[1:] != (4, 4) or R.shape != Q.shape or len(Q) < 1:
        raise InputError(f"true_c2w and raw_c2w must both be (N, 4, 4) poses with N >= 1, got {Q.shape} and {R.shape}")
    inc = np.linalg.inv(R[:-1]) @ R[1:]
    started = np.zeros(len(Q), bool)
    pose = [Q[0]]

    def estimate(k: int, restart: bool) -> np.ndarray:
        if restart:
            pose[0] = Q[k]
            started[k] = True
        else:
            pose[0] = pose[0] @ inc[k - 1]
        return pose[0][:3, 3]

    thr = RESTART_M if threshold_m is None else float(threshold_m)
    rr = run_with_restarts(estimate, Q[:, :3, 3], threshold_m=thr, calib_m=cfg.calib_m,
                           scale_bound=cfg.calib_scale_bound, collinear_ratio=cfg.calib_collinear_ratio,
                           lost=np.asarray(lost, bool), metric=metric)
    return rr, started


def label_definition_v4(label: str, distance_m: float = 100.0) -> str:
    """The v4 label ``label`` (``since-restart`` or ``local``) in words, as a model file records it."""
    from focalnav.systems.vofail.patches import label_definition

    cfg = course_config(distance_m)
    if label == "since-restart":
        return (f"good = VO position error since the last restart < {cfg.good_m:g} m at the place, and the VO not"
                f" lost there (the paper's label; v4: VO restarted from the truth past {RESTART_M:g} m error or where"
                f" it is lost, below {LOST_MIN_INLIERS} PnP inliers; calibration after {cfg.calib_m:g} m, scale 1)")
    return label_definition(label, cfg)


def course_data_v4(course: int, distance_m: float, *, noise_seed: int = 0,
                   lost_min_inliers: int = LOST_MIN_INLIERS, metric: bool = True,
                   lead_m: float = 0.0, threshold_m: float | None = None) -> CourseData:
    """One course with the v4 labels (module docstring): the paper's label with lost frames
    failing (``good_since_restart``) and the local label (``good_local``, as v3: the VO error
    over the 5 m driven while the place was 2.5-7.5 m ahead < 0.5 m). ``lead_m`` > 0 takes the
    paper's label from the frame that much before the place (a diagnosis option; v4 uses 0),
    ``threshold_m`` overrides :data:`RESTART_M` (diagnosis). Patches with either label undefined
    (the first 7.5 m) are left out."""
    from focalnav.systems.vofail.patches import lead_errors
    from focalnav.systems.vofail.restarts import windowed_errors

    if isinstance(lost_min_inliers, bool) or not isinstance(lost_min_inliers, (int, np.integer)) \
            or lost_min_inliers < 0:
        raise InputError(f"lost_min_inliers must be an integer >= 0, got {lost_min_inliers!r}")
    if not (np.isfinite(lead_m) and lead_m >= 0):
        raise InputError(f"lead_m must be >= 0 m, got {lead_m!r}")
    cfg = course_config(distance_m, seed=noise_seed)
    v = course_vo(course, distance_m, noise_seed=noise_seed)
    lost = ~v["tracked"] | (v["inliers"] < lost_min_inliers)
    rr, _ = restarts_from_motion(v["true_c2w"], v["raw_c2w"], lost, distance_m, seed=noise_seed, metric=metric,
                                 threshold_m=threshold_m)
    good_frame = ((rr.errors_m < cfg.good_m) & ~lost).astype(float)
    if lead_m > 0:  # NaN (no patch) before the first frame lead_m into the drive
        good_frame = lead_errors(good_frame, v["path_m"], lead_m)
    first = np.zeros(len(lost), bool)
    first[0] = True
    local = lead_errors(windowed_errors(v["raw_c2w"], v["true_c2w"], v["path_m"], cfg.local_window_m, first),
                        v["path_m"], cfg.local_lead_m)
    tgt = v["target_frame"]
    keep = np.isfinite(local[tgt]) & np.isfinite(good_frame[tgt])  # the local label needs 7.5 m of driving
    tgt = tgt[keep]
    drift = region_window_drift(v["path_m"], v["frame_region"],
                                windowed_errors(v["raw_c2w"], v["true_c2w"], v["path_m"], DRIFT_WINDOW_M, first),
                                DRIFT_WINDOW_M)
    return CourseData(
        course=int(course), split=course_split_v4(int(course)), distance_m=float(distance_m),
        patches=v["patches"][keep], target_path_m=v["target_path_m"][keep], back_m=v["back_m"][keep],
        region=v["region"][keep], good_since_restart=good_frame[tgt] > 0.5, good_local=local[tgt] < cfg.local_good_m,
        frame_path_m=v["path_m"], frame_region=v["frame_region"], errors_m=rr.errors_m, tracked=~lost,
        drift_pct=drift, sub_distance_m=rr.distance_m, sub_failed=rr.failed,
        calib_methods=tuple(f.method for f in rr.calibrations),
        calib_clipped=int(sum(f.scale_clipped for f in rr.calibrations)), vo_seconds=float(v["vo_seconds"]))


__all__ = [
    "COURSE_VO_VERSION",
    "LOST_MIN_INLIERS",
    "RESTART_M",
    "course_data_v4",
    "course_split_v4",
    "course_vo",
    "label_definition_v4",
    "restarts_from_motion",
]
