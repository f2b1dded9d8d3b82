"""The VO-failure pipeline: drive the off-road scenario, run stereo VO with restarts at 5 m
error, and cut labelled patches of distant places by the VO error met there later.

Follows ``predicting-vo-failure-offroad`` (Sec. III):

- :func:`record_drive` renders the forward stereo camera of ``vofail-offroad-v2`` (default;
  ``vofail-offroad-v1`` is kept) along the scripted route (kinematic route poses, 15 Hz; the
  route is straight), with seeded camera noise.
- :func:`run_vo` runs :class:`~focalnav.systems.stereo_vo.StereoVO` (the stated substitute for
  DSO) over it through :func:`run_with_restarts`: after ``calib_m`` of travel each
  sub-trajectory is calibrated to ground truth by a similarity fit (Umeyama, rotation,
  translation, scale); when the error exceeds ``threshold_m`` the VO restarts from ground truth.
  On a straight stretch the Umeyama rotation is undetermined (collinear points); the fit then
  keeps the VO's start orientation (it starts at the true pose) and fits scale and translation.
- :func:`cut_patches` samples the true pose every ``sample_m``, back-projects the vehicle's
  position into the left images ``back_step_m`` apart up to ``back_max_m`` back, cuts a
  ``patch_hw`` patch centred there (the paper's 100 x 600 px on 800 x 600 images scaled to our
  320 x 240, read as rows x cols: a band of ground around the future position), and labels it
  good when the VO error at the later time is below the label's threshold.
- Labels (:func:`label_errors`): ``local`` (default, a stated departure) is
  :func:`windowed_errors`, the error of a VO started from the truth and run over the
  ``local_window_m`` (5 m) of driving that ends ``local_lead_m`` (2.5 m) before the place --
  while the camera was tracking the ground around it -- composed of the VO's own
  frame-to-frame motion, good below ``local_good_m`` (0.5 m); ``since-restart`` is the paper's, the error since the last
  restart, good below ``good_m`` (1 m). Our feature VO drifts gradually instead of failing
  outright like DSO, so its error since a restart depends mostly on how far it has come since
  then, not on the place.
- :func:`split_by_place` puts whole blocks of road (by the patch's target position) into
  train, validation and test, so no place is in two splits (optionally dealt per region, with
  a guard band around held-out blocks).

Frames: world (x forward along the route, z up), camera (x right, y down, z forward), metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.core.rng import as_generator
from focalnav.core.trajectory import umeyama
from focalnav.systems.stereo_vo import StereoVO, StereoVOConfig
from focalnav.world.camera import Camera
from focalnav.world.preview import render_views
from focalnav.world.scenarios import get_scenario, offroad_v2_layout, route_poses
from focalnav.world.scene import Box

#: The off-road scenario the pipeline drives by default (``vofail-offroad-v1`` is kept).
SCENARIO_ID = "vofail-offroad-v2"
SCENARIOS = ("vofail-offroad-v1", "vofail-offroad-v2")
#: Labels: ``local`` (VO error over the last ``local_window_m`` before the place) or the
#: paper's ``since-restart`` (VO error since the last restart, at the time the place is reached).
LABELS = ("local", "since-restart")

#: Ground region of each patch texture of the off-road scene (texture, dark?) -> region name.
_REGION = {"flat": "low texture", "stripes": "repetitive", "checker": "repetitive", "grass": "grass",
           "noise": "dark"}


@dataclass(frozen=True)
class VOFailConfig:
    """Parameters of the VO-failure pipeline (defaults: the paper's, scaled to the simulation)."""

    seed: int = param(0, "scene layout (v1) and camera noise seed", ge=0)
    distance_m: float = param(400.0, "distance driven along the route (m; v1 has 195 m, v2 400 m)", gt=1, le=400)
    scenario: str = param(SCENARIO_ID, "off-road scenario driven", choices=SCENARIOS)
    camera_noise: float = param(2.0, "camera read noise (grey levels, 1 sigma)", ge=0, le=50)
    threshold_m: float = param(5.0, "VO restarts from ground truth beyond this error (m)", gt=0)
    calib_m: float = param(3.0, "sub-trajectories are similarity-calibrated after this travel (m)", gt=0)
    good_m: float = param(1.0, "since-restart label: good when the later VO error is below this (m)", gt=0)
    label: str = param("local", "patch label: local window error or the paper's error since restart",
                       choices=LABELS)
    local_window_m: float = param(5.0, "local label: VO error over this much driving before the place (m)", gt=0)
    local_good_m: float = param(0.5, "local label: good when that windowed error is below this (m)", gt=0)
    local_lead_m: float = param(2.5, "local label: the window ends this far before the place, where the VO "
                                "was tracking the ground around it (m)", ge=0)
    sample_m: float = param(0.1, "true pose sampled every (m)", gt=0)
    back_step_m: float = param(0.3, "back-projection into images this far apart (m)", gt=0)
    back_max_m: float = param(10.0, "back-projection up to this far back (m)", gt=0)
    patch_h: int = param(16, "patch height (px); paper 100 on 600-row images", ge=2, le=240)
    patch_w: int = param(96, "patch width (px); paper 600 on 800-col images", ge=2, le=320)
    block_m: float = param(10.0, "road blocks of this length go whole into one split (m)", gt=0)
    guard_m: float = param(5.0, "training/validation patches this close to a held-out block are dropped (m)", ge=0)

    def __post_init__(self) -> None:
        validate(self)
        route = get_scenario(self.scenario).route_length_m
        if self.distance_m > route:
            raise InputError(f"distance_m {self.distance_m:g} is longer than the {self.scenario} route ({route:g} m)")

    @property
    def label_good_m(self) -> float:
        """The good/poor threshold of the chosen label (m)."""
        return self.local_good_m if self.label == "local" else self.good_m


@dataclass(frozen=True)
class DriveLog:
    """A recorded drive.

    Attributes
    ----------
    times_s : ndarray (N,), s
    body_xyz : ndarray (N, 3), true vehicle positions in the world (m)
    cam2world : ndarray (N, 4, 4), true left-camera poses
    left, right : ndarray (N, H, W), uint8, grey images of the rectified pair
    regions : tuple of N str, ground region under the vehicle
    focal_px, principal_point, baseline_m : left camera intrinsics (px) and stereo baseline (m)
    """

    times_s: np.ndarray
    body_xyz: np.ndarray
    cam2world: np.ndarray
    left: np.ndarray
    right: np.ndarray
    regions: tuple[str, ...]
    focal_px: float
    principal_point: tuple[float, float]
    baseline_m: float

    @property
    def K(self) -> np.ndarray:
        """Intrinsics (3, 3)."""
        cx, cy = self.principal_point
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1.0]])

    @property
    def path_m(self) -> np.ndarray:
        """(N,) true distance driven up to each frame (m)."""
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.body_xyz, axis=0), axis=1))])


def ground_regions(seed: int, x_m: np.ndarray, scenario: str = SCENARIO_ID) -> tuple[str, ...]:
    """Ground region of the off-road scene at route positions ``x_m`` (N,) m: ``gravel``,
    ``low texture``, ``repetitive``, ``grass``, ``dark`` (v1: albedo below 0.2) or, in v2,
    ``buildings`` (gravel with facades beside the track)."""
    if scenario == "vofail-offroad-v2":
        layout = offroad_v2_layout()
        edges = np.array([a for _n, a, _b in layout])
        k = np.clip(np.searchsorted(edges, np.asarray(x_m, float), side="right") - 1, 0, len(layout) - 1)
        return tuple(layout[i][0] for i in k)
    scene = get_scenario(scenario).scene(seed, 0.0)
    patches = [p for p in scene.primitives if isinstance(p, Box) and 100 <= p.object_id < 200]
    out = []
    for x in np.asarray(x_m, float):
        name = "gravel"
        for p in patches:
            if abs(x - p.center[0]) <= p.size[0] / 2:
                name = "dark" if p.material.albedo < 0.2 else _REGION.get(p.material.texture, p.material.texture)
        out.append(name)
    return tuple(out)


def record_drive(config: VOFailConfig | None = None) -> DriveLog:
    """Render the forward stereo camera of ``config.scenario`` along its route, with seeded
    Gaussian read noise (``camera_noise`` grey levels) on each image."""
    c = config or VOFailConfig()
    sc = get_scenario(c.scenario)
    mount = sc.cameras[0]
    camera = Camera(mount.width, mount.height, mount.fov_deg)
    n = int(np.floor(c.distance_m / sc.speed_mps * mount.rate_hz)) + 1
    times = np.arange(n) / mount.rate_hz
    poses = route_poses(sc, times)
    rng = as_generator(c.seed)
    half = Pose(np.eye(3), [-mount.baseline_m / 2, 0.0, 0.0])
    left, right, c2w = [], [], []
    for body2world, t in zip(poses, times, strict=True):
        views = render_views(sc, mount, body2world, float(t), seed=c.seed)
        for out, name in ((left, "left"), (right, "right")):
            img = views[f"{mount.name}-{name}"].irradiance * 255.0
            img = img + rng.normal(0.0, c.camera_noise, img.shape) if c.camera_noise else img
            out.append(np.clip(np.round(img), 0, 255).astype(np.uint8))
        c2w.append(body2world.compose(mount.cam2body).compose(half).matrix)
    body = np.array([p.translation for p in poses])
    return DriveLog(times, body, np.array(c2w), np.array(left), np.array(right),
                    ground_regions(c.seed, body[:, 0], c.scenario), camera.focal_px, camera.principal_point,
                    mount.baseline_m)


def similarity_fit(est: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Similarity ``ref ~ c R est + t`` by Umeyama; on a collinear (straight) set, where the
    rotation is undetermined, R = I and only scale and translation are fitted.

    Parameters
    ----------
    est, ref : ndarray (N, 3), m

    Returns
    -------
    rotation (3, 3), translation (3,) m, scale
    """
    est = check_real_array(est, "est", ndim=2).astype(float)
    ref = check_real_array(ref, "ref", ndim=2).astype(float)
    try:
        return umeyama(est, ref, with_scale=True)
    except InputError:
        if est.shape != ref.shape or len(est) < 1:
            raise
        mx, my = est.mean(axis=0), ref.mean(axis=0)
        xc = est - mx
        var = float((xc ** 2).sum())
        c = float(((ref - my) * xc).sum() / var) if var > 1e-12 else 1.0
        if not c > 0:
            c = 1.0
        return np.eye(3), my - c * mx, c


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
    failed : ndarray (S,), bool, the sub-trajectory ended with error > threshold
    """

    est_xyz: np.ndarray
    errors_m: np.ndarray
    sub_id: np.ndarray
    sub_start: np.ndarray
    sub_end: np.ndarray
    distance_m: np.ndarray
    failed: np.ndarray

    @property
    def n_sub(self) -> int:
        return len(self.sub_start)

    def distance_before_error(self) -> tuple[np.ndarray, np.ndarray]:
        """Fig. 4 analogue: sorted distances before error of the failed sub-trajectories (m)
        and the fraction of failed sub-trajectories that went at least that far."""
        d = np.sort(self.distance_m[self.failed])
        return d, 1.0 - np.arange(len(d)) / max(len(d), 1)


def run_with_restarts(estimate: Callable[[int, bool], np.ndarray], truth_xyz: np.ndarray, *,
                      threshold_m: float = 5.0, calib_m: float = 3.0) -> RestartRun:
    """Run an estimator with calibration and restarts.

    Parameters
    ----------
    estimate : callable ``(k, restart) -> (3,)`` position at frame k (m); ``restart`` is True at
        frame 0 and after each failure, when the estimator must start again from the truth at k
    truth_xyz : ndarray (N, 3), true positions (m)
    threshold_m : float, a sub-trajectory ends at the first frame with error > this (m)
    calib_m : float, after this much travel the sub-trajectory is similarity-calibrated (m)
    """
    truth = check_real_array(truth_xyz, "truth_xyz", ndim=2).astype(float)
    if truth.shape[1] != 3 or len(truth) < 2:
        raise InputError(f"truth_xyz must have shape (N >= 2, 3), got {truth.shape}")
    if not threshold_m > 0 or not calib_m > 0:
        raise InputError(f"threshold_m and calib_m must be > 0, got {threshold_m}, {calib_m}")
    n = len(truth)
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(truth, axis=0), axis=1))])
    raw = np.zeros((n, 3))
    est = np.zeros((n, 3))
    err = np.zeros(n)
    sub = np.zeros(n, int)
    starts, ends, failed = [0], [], []
    calib: tuple[np.ndarray, np.ndarray, float] | None = None
    restart = True
    for k in range(n):
        p = check_real_array(estimate(k, restart), f"estimate at frame {k}", shape=(3,))
        raw[k] = p
        k0 = starts[-1]
        restart = False
        if calib is None and path[k] - path[k0] >= calib_m:
            calib = similarity_fit(raw[k0:k + 1], truth[k0:k + 1])
        est[k] = p if calib is None else calib[2] * calib[0] @ p + calib[1]
        err[k] = float(np.linalg.norm(est[k] - truth[k]))
        sub[k] = len(starts) - 1
        if err[k] > threshold_m and k + 1 < n:
            ends.append(k)
            failed.append(True)
            starts.append(k + 1)
            calib = None
            restart = True
    ends.append(n - 1)
    failed.append(bool(err[n - 1] > threshold_m))
    s, e = np.array(starts), np.array(ends)
    return RestartRun(est, err, sub, s, e, path[e] - path[s], np.array(failed, bool))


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
    run = run_with_restarts(estimate, log.cam2world[:, :3, 3], threshold_m=c.threshold_m, calib_m=c.calib_m)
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


def project_points(points_world: np.ndarray, cam2world: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection.

    Parameters
    ----------
    points_world : ndarray (N, 3), m, world frame
    cam2world : ndarray (4, 4), camera pose (camera x right, y down, z forward)
    K : ndarray (3, 3), intrinsics (px)

    Returns
    -------
    uv : ndarray (N, 2), (col, row) px (NaN behind the camera); depth : ndarray (N,), z (m)
    """
    p = check_real_array(points_world, "points_world", ndim=2).astype(float)
    m = check_real_array(cam2world, "cam2world", shape=(4, 4)).astype(float)
    k = check_real_array(K, "K", shape=(3, 3)).astype(float)
    if p.shape[1] != 3:
        raise InputError(f"points_world must have shape (N, 3), got {p.shape}")
    pc = (p - m[:3, 3]) @ m[:3, :3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc @ k.T)[:, :2] / z[:, None]
    uv[z <= 1e-6] = np.nan
    return uv, z


@dataclass(frozen=True)
class PatchSet:
    """Labelled patches.

    Attributes
    ----------
    patches : ndarray (P, h, w), uint8, grey patches centred on the back-projected position
    uv : ndarray (P, 2), (col, row) px of the centre in the source image
    source_frame, target_frame : ndarray (P,), int, the earlier image and the later frame
    target_path_m : ndarray (P,), distance along the route of the later position (m)
    back_m : ndarray (P,), how far back the source image was (m)
    error_m : ndarray (P,), VO error at the later time (m)
    good : ndarray (P,), bool, error_m < good_m
    sub_id : ndarray (P,), int, sub-trajectory of the later time
    region : tuple of P str, ground region at the later position
    """

    patches: np.ndarray
    uv: np.ndarray
    source_frame: np.ndarray
    target_frame: np.ndarray
    target_path_m: np.ndarray
    back_m: np.ndarray
    error_m: np.ndarray
    good: np.ndarray
    sub_id: np.ndarray
    region: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.good)


def cut_patch(image: np.ndarray, center_uv: np.ndarray, h: int, w: int) -> np.ndarray:
    """(h, w) patch of ``image`` (H, W) centred on (col, row) ``center_uv``, edge-padded."""
    img = np.asarray(image)
    if img.ndim != 2:
        raise InputError(f"cut_patch needs a 2-D image, got shape {img.shape}")
    r0 = int(np.floor(center_uv[1] - (h - 1) / 2 + 0.5))
    c0 = int(np.floor(center_uv[0] - (w - 1) / 2 + 0.5))
    rows = np.clip(np.arange(r0, r0 + h), 0, img.shape[0] - 1)
    cols = np.clip(np.arange(c0, c0 + w), 0, img.shape[1] - 1)
    return img[np.ix_(rows, cols)]


def cut_patches(log: DriveLog, errors_m: np.ndarray, sub_id: np.ndarray, config: VOFailConfig | None = None, *,
                good_m: float | None = None) -> PatchSet:
    """Back-project true later positions into earlier left images and cut labelled patches.

    Parameters
    ----------
    log : DriveLog
    errors_m : ndarray (N,), VO error per frame (m), NaN where undefined (no patch is cut for
        such a target); sub_id : ndarray (N,), int
    good_m : float, a patch is good when the error at its target is below this (m);
        default ``config.label_good_m``
    """
    c = config or VOFailConfig()
    n = len(log.times_s)
    err = np.asarray(errors_m, float)
    if err.shape != (n,) or np.isinf(err).any():
        raise InputError(f"errors_m must be ({n},) finite or NaN values, got shape {err.shape}")
    thr = c.label_good_m if good_m is None else float(good_m)
    if not thr > 0:
        raise InputError(f"good_m must be > 0, got {good_m}")
    sub = np.asarray(sub_id)
    if sub.shape != (n,):
        raise InputError(f"sub_id must have shape ({n},), got {sub.shape}")
    path = log.path_m
    K = log.K
    H, W = log.left.shape[1:]
    samples = np.arange(0.0, path[-1] + 1e-9, c.sample_m)
    backs = np.arange(1, int(np.floor(c.back_max_m / c.back_step_m + 1e-9)) + 1) * c.back_step_m
    ground = np.column_stack([np.interp(samples, path, log.body_xyz[:, i]) for i in range(3)])
    target = np.clip(np.searchsorted(path, samples - 1e-9), 0, n - 1)
    out: dict[str, list] = {k: [] for k in ("patches", "uv", "src", "tgt", "s", "back")}
    for j, s in enumerate(samples):
        if np.isnan(err[target[j]]):
            continue
        src_s = s - backs
        ok = src_s >= 0
        src = np.clip(np.searchsorted(path, src_s[ok] - 1e-9), 0, n - 1)
        for b, k in zip(backs[ok], src, strict=True):
            uv, z = project_points(ground[j:j + 1], log.cam2world[k], K)
            u, v = uv[0]
            if not (z[0] > 0.1 and 0 <= u <= W - 1 and 0 <= v <= H - 1):
                continue
            out["patches"].append(cut_patch(log.left[k], uv[0], c.patch_h, c.patch_w))
            out["uv"].append(uv[0])
            out["src"].append(k)
            out["tgt"].append(target[j])
            out["s"].append(s)
            out["back"].append(b)
    tgt = np.array(out["tgt"], int)
    e = err[tgt]
    return PatchSet(np.array(out["patches"], np.uint8).reshape(-1, c.patch_h, c.patch_w),
                    np.array(out["uv"], float).reshape(-1, 2), np.array(out["src"], int), tgt,
                    np.array(out["s"], float), np.array(out["back"], float), e, e < thr,
                    sub[tgt].astype(int), tuple(log.regions[t] for t in tgt))


def split_by_place(target_path_m: np.ndarray, *, block_m: float = 20.0,
                   fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
                   rng: np.random.Generator | int | None = 0, strata: np.ndarray | None = None,
                   guard_m: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Train/validation/test indices by road block: each ``block_m`` block of target positions
    goes whole into one split, so no place is in two splits. A last block spanning less than
    half a block (e.g. only the route's final sample) is merged into the one before it, so that
    no stratum's held-out place is a stub.

    Without ``strata`` the blocks are shuffled with ``rng`` and dealt by ``fractions``. With
    ``strata`` (P,) labels (e.g. the ground region of each patch) each block takes its most
    common label and the blocks of each stratum are shuffled and dealt separately: at least
    one block to test and (from three blocks on) one to validation where the stratum has them,
    so every split sees every kind of place. ``guard_m`` drops training and validation patches
    whose target is within that distance of a block of another split that is a test block (or,
    for training, a validation block): patches seen from afar show the ground a few metres
    either side of their target.

    Returns
    -------
    train, val, test : ndarray of int indices into ``target_path_m`` (P,)
    """
    s = check_real_array(target_path_m, "target_path_m", ndim=1).astype(float)
    f = np.asarray(fractions, float)
    if f.shape != (3,) or (f < 0).any() or not np.isclose(f.sum(), 1.0):
        raise InputError(f"fractions must be 3 non-negative numbers summing to 1, got {fractions}")
    if not block_m > 0:
        raise InputError(f"block_m must be > 0, got {block_m}")
    if not guard_m >= 0:
        raise InputError(f"guard_m must be >= 0, got {guard_m}")
    gen = as_generator(rng)
    block = np.floor(s / block_m).astype(int)
    if len(s) and block.max() > block.min() and s.max() - block.max() * block_m < block_m / 2:
        block[block == block.max()] -= 1  # a trailing stub (e.g. the route's last sample) joins its neighbour
    blocks = np.unique(block)
    split_of: dict[int, int] = {}
    if strata is None:
        order = gen.permutation(blocks)
        cuts = np.round(np.cumsum(f)[:2] * len(order)).astype(int)
        for i, part in enumerate(np.split(order, cuts)):
            split_of.update((int(b), i) for b in part)
    else:
        lab = np.asarray(strata)
        if lab.shape != s.shape:
            raise InputError(f"strata must have shape {s.shape}, got {lab.shape}")
        major = {}
        for b in blocks:
            vals, counts = np.unique(lab[block == b], return_counts=True)
            major[int(b)] = vals[np.argmax(counts)]
        for name in sorted(set(major.values()), key=str):
            mine = gen.permutation([b for b in major if major[b] == name])
            n = len(mine)
            n_test = max(1, round(float(f[2]) * n)) if f[2] > 0 else 0
            n_val = max(1 if n >= 3 else 0, round(float(f[1]) * n)) if f[1] > 0 else 0
            n_test, n_val = min(n_test, n), min(n_val, max(n - n_test, 0))
            for i, b in enumerate(mine):
                split_of[int(b)] = 2 if i < n_test else (1 if i < n_test + n_val else 0)
    which = np.array([split_of[int(b)] for b in block], int)
    if guard_m > 0:
        keep = np.ones(len(s), bool)
        for b, sp in split_of.items():
            if sp == 0:
                continue
            lo, hi = b * block_m, (b + 1) * block_m
            near = ((s >= lo - guard_m) & (s < lo)) | ((s >= hi) & (s < hi + guard_m))
            keep &= ~(near & (which < sp))  # train loses patches near val and test, val near test
        which = np.where(keep, which, -1)
    return tuple(np.flatnonzero(which == i) for i in range(3))  # type: ignore[return-value]


def lead_errors(errors_m: np.ndarray, path_m: np.ndarray, lead_m: float) -> np.ndarray:
    """Per-frame errors (N,) taken from the frame ``lead_m`` of driving earlier: at frame k the
    value of the last frame j with ``path_m[j] <= path_m[k] - lead_m`` (NaN where there is none).

    With :func:`windowed_errors` over ``w`` this labels a place by the VO error accumulated
    while the vehicle drove from ``lead_m + w`` to ``lead_m`` before it, i.e. while the camera
    was tracking the ground around the place (it tracks ground ~2.5-10 m ahead)."""
    e = np.asarray(errors_m, float)
    if e.ndim != 1 or np.isinf(e).any():
        raise InputError(f"errors_m must be (N,) finite or NaN values, got shape {e.shape}")
    s = check_real_array(path_m, "path_m", shape=e.shape).astype(float)
    if not lead_m >= 0:
        raise InputError(f"lead_m must be >= 0, got {lead_m}")
    if len(s) and (np.diff(s) < 0).any():
        raise InputError("path_m must be non-decreasing")
    j = np.searchsorted(s, s - lead_m + 1e-9, side="right") - 1
    out = np.full(len(e), np.nan)
    ok = j >= 0
    out[ok] = e[j[ok]]
    return out


def label_errors(log: DriveLog, run: VORun, config: VOFailConfig | None = None) -> np.ndarray:
    """The per-frame error (N,) m the patch labels use. ``label="local"``: the
    :func:`windowed_errors` over ``local_window_m`` ending ``local_lead_m`` before the frame
    (:func:`lead_errors`); ``since-restart``: the error since the last restart at the frame."""
    c = config or VOFailConfig()
    if c.label == "since-restart":
        return run.restarts.errors_m
    w = windowed_errors(run.raw_cam2world, log.cam2world, log.path_m, c.local_window_m, run.restarted)
    return lead_errors(w, log.path_m, c.local_lead_m)
