"""Simulated stereo road sequences with ground truth, for the stereo experiments.

:func:`road_sequence` renders the ``stereo-road-v1`` scenario (a rectified rig, 0.3 m baseline,
1.2 m high, pitched 10 deg down, on a car at 5 m/s along a straight road) at the scripted route
poses (:func:`~focalnav.world.scenarios.route_poses`; the route is one straight leg, so the
kinematic preview is the drive) and returns grey images with seeded sensor noise and, per frame
and sub-region of the ROI (right image), the fraction of pixels showing an obstacle (object
ids >= 10: the roadside blocks and the moving boxes; 1 = verge, 2 = road, 3 = lane stripes)
and the fraction of road pixels in a cast shadow (the right view rendered again without
shadows; a pixel more than 0.02 darker is shadowed).

The true calibration of the rig (for the IPM and v-disparity baselines) comes along as a
:class:`RoadCalibration`: intrinsics and both cameras' poses in the road frame (the vehicle's
body frame, ground plane z = 0).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import Pose
from focalnav.core.rng import as_generator
from focalnav.systems.stereo.config import Roi, check_roi, subregions
from focalnav.world.camera import Camera
from focalnav.world.render import render
from focalnav.world.road import road_obstacles, road_scene
from focalnav.world.scenarios import get_scenario, route_poses

SCENARIO = "stereo-road-v1"
#: the road scenarios :func:`road_sequence` renders (v2: v1's road with seeded, varied obstacles)
SCENARIOS = ("stereo-road-v1", "stereo-road-v2")
#: First object id that counts as an obstacle in the road scenario.
OBSTACLE_ID = 10


@dataclass(frozen=True, eq=False)
class RoadCalibration:
    """True calibration of a stereo rig over a flat road.

    Attributes
    ----------
    K : ndarray (3, 3), float64, intrinsics of both cameras (px)
    left2road, right2road : Pose, camera -> road frame (x forward, y left, z up, road z = 0)
    baseline_m : float
    """

    K: np.ndarray
    left2road: Pose
    right2road: Pose
    baseline_m: float

    @property
    def focal_px(self) -> float:
        return float(self.K[0, 0])


@dataclass(frozen=True, eq=False)
class StereoSequence:
    """A rendered stereo sequence.

    Attributes
    ----------
    left, right : ndarray (F, H, W), float32, grey levels 0..255 with sensor noise
    times_s : ndarray (F,), float64, s
    roi : (x0, y0, x1, y1)
    obstacle_fraction : ndarray (F, 3), float64, obstacle pixels per sub-region (right view)
    shadow_fraction : ndarray (F, 3), float64, shadowed road pixels per sub-region (right view)
    calibration : RoadCalibration
    obstacle_id : ndarray (F, 3), int64, the obstacle object id covering most of each
        sub-region (right view; -1: none, or rendered without ``truth``): ids >= 500 are
        ``stereo-road-v2``'s events (:func:`~focalnav.world.road.road_obstacles`, event
        ``id - 500``), 10-499 the roadside blocks
    """

    left: np.ndarray
    right: np.ndarray
    times_s: np.ndarray
    roi: Roi
    obstacle_fraction: np.ndarray
    shadow_fraction: np.ndarray
    calibration: RoadCalibration
    obstacle_id: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.times_s)


def default_roi(width: int, height: int) -> Roi:
    """The ROI used on the road scenario: the road from about 3 to 14 m ahead (rows 100/240
    to 200/240 of the image), columns 5 % to 95 %."""
    return (round(0.05 * width), round(100 / 240 * height), round(0.95 * width), round(200 / 240 * height))


def _fractions(mask: np.ndarray, roi: Roi) -> np.ndarray:
    return np.array([mask[y0:y1, x0:x1].mean() for x0, y0, x1, y1 in subregions(roi)])


def _dominant_ids(object_id: np.ndarray, roi: Roi) -> np.ndarray:
    """(3,) int64: per sub-region the obstacle id (>= OBSTACLE_ID) on most pixels, -1 if none."""
    out = []
    for x0, y0, x1, y1 in subregions(roi):
        ids = object_id[y0:y1, x0:x1].ravel()
        ids = ids[ids >= OBSTACLE_ID].astype(np.int64)
        out.append(int(np.bincount(ids).argmax()) if ids.size else -1)
    return np.array(out, np.int64)


def road_sequence(times_s: np.ndarray, *, seed: int = 0, noise_sigma: float = 2.0,
                  width: int | None = None, height: int | None = None, roi: Roi | None = None,
                  truth: bool = True, pitch_deg: float = 0.0, roll_deg: float = 0.0,
                  right_gain: float = 1.0, right_offset: float = 0.0,
                  right_vignetting: float = 0.0, scenario: str = SCENARIO,
                  shadow_truth: bool = True) -> StereoSequence:
    """Render the road scenario at ``times_s`` (s) (module docstring).

    Parameters
    ----------
    times_s : array_like (F,), s, frame times along the route (0..20 s)
    seed : int, the scene (roadside block positions) and the sensor noise
    noise_sigma : float, std of the Gaussian sensor noise (grey levels), independent per image
    width, height : int, optional, image size (default the scenario's 320 x 240; same field of view)
    roi : optional, default :func:`default_roi`
    truth : also compute obstacle and shadow fractions (renders the right view twice more)
    pitch_deg, roll_deg : float, the whole rig pitched (about the body's y axis, positive: nose
        down) and rolled (about its x axis) against the road, as suspension or a slope does
        (deg; both cameras together, so the pair stays rectified under pitch)
    right_gain, right_offset, right_vignetting : float, the right camera's photometric
        difference: its irradiance times ``right_gain`` times ``1 - right_vignetting *
        (r / r_corner)^2`` (r from the image centre), plus ``right_offset`` grey levels, before
        noise and clipping. All default off: the images are then exactly those of v1.
    scenario : ``"stereo-road-v1"`` (three boxes, the same on every seed) or ``"stereo-road-v2"``
        (the same road, camera and route with seeded, varied obstacles:
        :mod:`focalnav.world.road`)
    shadow_truth : with ``truth``, also the shadow fractions (one more render per frame; off:
        ``shadow_fraction`` is NaN)
    """
    if scenario not in SCENARIOS:
        raise InputError(f"unknown stereo road scenario {scenario!r} (known: {', '.join(SCENARIOS)})")
    sc = get_scenario(SCENARIO)
    v2 = road_obstacles(seed) if scenario == "stereo-road-v2" else None
    mount = sc.cameras[0]
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if len(times) == 0 or not np.isfinite(times).all():
        raise InputError("times_s must be a non-empty array of finite times")
    if not noise_sigma >= 0:
        raise InputError(f"noise_sigma must be >= 0, got {noise_sigma}")
    cam = Camera(width or mount.width, height or mount.height, mount.fov_deg)
    roi = check_roi(default_roi(cam.width, cam.height) if roi is None else roi, cam.shape)
    left2body = mount.cam2body.compose(Pose(np.eye(3), [-mount.baseline_m / 2, 0.0, 0.0]))
    right2body = mount.cam2body.compose(Pose(np.eye(3), [mount.baseline_m / 2, 0.0, 0.0]))
    if pitch_deg or roll_deg:
        tilt = Pose.from_xyz_rpy(roll=np.deg2rad(roll_deg), pitch=np.deg2rad(pitch_deg))
        left2body, right2body = tilt.compose(left2body), tilt.compose(right2body)
    if not (right_gain > 0 and np.isfinite(right_offset) and 0 <= right_vignetting < 1):
        raise InputError(f"right_gain must be > 0, right_offset finite and right_vignetting in [0, 1), got"
                         f" {right_gain}, {right_offset}, {right_vignetting}")
    photometric = None
    if right_gain != 1.0 or right_offset != 0.0 or right_vignetting != 0.0:
        yy, xx = np.mgrid[0:cam.height, 0:cam.width]
        r2 = ((xx - (cam.width - 1) / 2) ** 2 + (yy - (cam.height - 1) / 2) ** 2) / \
            (((cam.width - 1) / 2) ** 2 + ((cam.height - 1) / 2) ** 2)
        photometric = (right_gain * (1.0 - right_vignetting * r2)).astype(np.float32)
    gen = as_generator(np.random.SeedSequence(seed, spawn_key=(81,)).generate_state(1)[0].item())
    lefts, rights, obst, shadow, ids = [], [], [], [], []
    for t, body2world in zip(times, route_poses(sc, times), strict=True):
        scene = sc.scene(seed, float(t)) if v2 is None else road_scene(seed, float(t), v2)
        lf = render(scene, cam, body2world.compose(left2body))
        rf = render(scene, cam, body2world.compose(right2body))
        for frame, out in ((lf, lefts), (rf, rights)):
            img = frame.irradiance * np.float32(255.0)
            if photometric is not None and out is rights:
                img = img * photometric + np.float32(right_offset)
            if noise_sigma > 0:
                img = img + gen.normal(0.0, noise_sigma, img.shape).astype(np.float32)
            out.append(np.clip(img, 0, 255).astype(np.float32))
        if truth:
            obst.append(_fractions(rf.object_id >= OBSTACLE_ID, roi))
            ids.append(_dominant_ids(rf.object_id, roi))
            if not shadow_truth:
                shadow.append(np.full(3, np.nan))
                continue
            flat = dataclasses.replace(scene, lighting=dataclasses.replace(scene.lighting, shadows=False))
            lit = render(flat, cam, body2world.compose(right2body)).irradiance
            shaded = (lit - rf.irradiance > 0.02) & (rf.object_id < OBSTACLE_ID) & (rf.object_id > 0)
            shadow.append(_fractions(shaded, roi))
    nan3 = np.full((len(times), 3), np.nan)
    calib = RoadCalibration(cam.K, left2body, right2body, float(mount.baseline_m))
    return StereoSequence(np.stack(lefts), np.stack(rights), times, roi,
                          np.array(obst) if truth else nan3, np.array(shadow) if truth else nan3, calib,
                          np.array(ids, np.int64) if truth else np.full((len(times), 3), -1, np.int64))


@lru_cache(maxsize=8)
def cached_sequence(times: tuple[float, ...], seed: int, noise_sigma: float = 2.0,
                    width: int | None = None, height: int | None = None) -> StereoSequence:
    """:func:`road_sequence` cached per process (experiments share a sequence across trials)."""
    return road_sequence(np.array(times), seed=seed, noise_sigma=noise_sigma, width=width, height=height)


@dataclass(frozen=True)
class RegionScores:
    """Detection quality of one sub-region over a sequence.

    Attributes
    ----------
    precision, recall, f1 : float (NaN where undefined: no detection / no positive)
    tp, fp, fn, tn : int, counted on scored frames
    excluded : int, frames with 0 < obstacle fraction < ``min_fraction`` (not scored)
    shadow_frames : int, scored obstacle-free frames with at least ``shadow_min`` shadow
    shadow_fp : int, of those, frames flagged as obstacle
    """

    precision: float
    recall: float
    f1: float
    tp: int
    fp: int
    fn: int
    tn: int
    excluded: int
    shadow_frames: int
    shadow_fp: int


def score_regions(flagged: np.ndarray, obstacle_fraction: np.ndarray, shadow_fraction: np.ndarray, *,
                  min_fraction: float = 0.10, shadow_min: float = 0.05) -> tuple[RegionScores, ...]:
    """Per sub-region scores of detections ``flagged`` (F, 3) bool against the truth.

    A frame is positive for a sub-region when an obstacle covers at least ``min_fraction`` of
    it, negative when none is in it at all, and not scored in between (an obstacle just
    entering or leaving)."""
    flagged = np.asarray(flagged, bool)
    out = []
    for k in range(flagged.shape[1]):
        f, o, s = flagged[:, k], obstacle_fraction[:, k], shadow_fraction[:, k]
        pos, neg = o >= min_fraction, o == 0
        tp, fp = int((f & pos).sum()), int((f & neg).sum())
        fn, tn = int((~f & pos).sum()), int((~f & neg).sum())
        prec = tp / (tp + fp) if tp + fp else float("nan")
        rec = tp / (tp + fn) if tp + fn else float("nan")
        f1 = 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else float("nan")
        shadowed = neg & (s >= shadow_min)
        out.append(RegionScores(prec, rec, f1, tp, fp, fn, tn, int((~pos & ~neg).sum()),
                                int(shadowed.sum()), int((f & shadowed).sum())))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class SequenceRun:
    """A detector over a sequence: ``r`` (F, 3) scores, ``flagged`` (F, 3) bool, ``decisions``
    (F,) str, ``times_s`` (F,) wall time per frame (s)."""

    r: np.ndarray
    flagged: np.ndarray
    decisions: tuple[str, ...]
    times_s: np.ndarray


def run_on_sequence(detector, left: np.ndarray, right: np.ndarray) -> SequenceRun:
    """``detector.step(left[k], right[k])`` for every frame (any detector with ``step``)."""
    dets = [detector.step(a, b) for a, b in zip(left, right, strict=True)]
    return SequenceRun(np.array([d.r for d in dets]), np.array([d.obstacle for d in dets]),
                       tuple(d.decision for d in dets), np.array([d.time_s for d in dets]))
