"""The VO-failure pipeline on the procedural course family ``vofail-offroad-v3``: the course
seeds of each split, and a recorded drive over one course.

**Hold-out (fixed here before any tuning).** The test course seeds :data:`TEST_COURSE_SEEDS`
are used only for the final table of ``vofail-prediction-v3``; every design choice (VO
parameters, labels, CNN, baselines) is made on the training and validation courses. The
seeds were fixed in the commit that introduced the course family, before any course was
driven.

Frames: world x forward along the course, y left, z up (m); camera x right, y down, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.rng import as_generator
from focalnav.systems.vofail.drive import DriveLog, VOFailConfig
from focalnav.world.offroad import (
    COURSE_FAMILY_ID,
    Course,
    camera_poses,
    camera_rays,
    make_course,
    render_course,
    route_poses,
)

#: Courses the models are trained on.
TRAIN_COURSE_SEEDS = (1, 2, 3, 4, 5, 6)
#: Courses for validation (early stopping, choices).
VAL_COURSE_SEEDS = (7, 8)
#: Held-out courses of ``vofail-prediction-v3``: only for its final table. They have been
#: looked at (v3's full run), so they can no longer be a final test: from v4 on they are
#: validation courses (:data:`VAL_COURSE_SEEDS_V4`).
TEST_COURSE_SEEDS = (101, 102, 103)
#: Validation courses of v4 (early stopping, choices): v3's validation and v3's looked-at test.
VAL_COURSE_SEEDS_V4 = (7, 8, 101, 102, 103)
#: Held-out courses of ``vofail-prediction-v4``, fixed here before any v4 design run and never
#: looked at while designing: only for v4's final table.
TEST_COURSE_SEEDS_V4 = (201, 202, 203)
#: Validation courses of v5: v4's validation plus v4's looked-at test courses 201-203.
VAL_COURSE_SEEDS_V5 = (7, 8, 101, 102, 103, 201, 202, 203)
#: Held-out courses of ``vofail-prediction-v5``, fixed here (issue 16, third round) before any
#: v5 design run and never looked at while designing: only for v5's final table.
TEST_COURSE_SEEDS_V5 = (301, 302, 303)
#: v6 held-out draw rule (issue 16, fourth round), written down and committed before any v6
#: course was driven or any method run on it: candidates are taken in this order, and a
#: candidate is accepted when, on its full-profile data (100 m), each label (the paper's
#: since-restart and the local one) has a minority class of at least
#: :data:`TEST_MIN_MINORITY_V6` of the patches -- checked from the labels alone, no method run
#: (v5's course 303 was 100 % good on the local label, so its balanced accuracy was degenerate).
#: The first :data:`TEST_N_V6` accepted candidates are the v6 held-out courses.
TEST_CANDIDATES_V6 = tuple(range(401, 421))
TEST_MIN_MINORITY_V6 = 0.10
TEST_N_V6 = 4


#: Held-out courses of ``vofail-prediction-v6`` drawn by the rule above (candidates 401-404 were
#: all accepted, none rejected: since-restart good 0.845 / 0.644 / 0.653 / 0.392, local good
#: 0.783 / 0.566 / 0.438 / 0.316), fixed here before any method was run on them or any v6 design
#: run; never looked at while designing: only for v6's final table.
TEST_COURSE_SEEDS_V6 = (401, 402, 403, 404)


#: v6 training courses: v5's 1-6 plus the looked-at 201-203 (v4's test, v5's validation) and
#: 301-303 (v5's test): more places and sun levels to generalise from (issue 16, fourth round).
TRAIN_COURSE_SEEDS_V6 = (1, 2, 3, 4, 5, 6, 201, 202, 203, 301, 302, 303)
#: v6 validation courses (per-course early stopping): v4's validation 7, 8, 101-103.
VAL_COURSE_SEEDS_V6 = (7, 8, 101, 102, 103)


def course_split_v6(seed: int) -> str:
    """``train``, ``val`` or ``test`` for a course seed in v6; other seeds are ``unused``."""
    if seed in TEST_COURSE_SEEDS_V6:
        return "test"
    if seed in VAL_COURSE_SEEDS_V6:
        return "val"
    return "train" if seed in TRAIN_COURSE_SEEDS_V6 else "unused"


def accepts_test_course_v6(good_since_restart: np.ndarray, good_local: np.ndarray) -> bool:
    """The v6 held-out draw rule for one candidate course: both labels' (P,) bool arrays have a
    minority class of at least :data:`TEST_MIN_MINORITY_V6` of the patches."""
    for y in (np.asarray(good_since_restart, bool), np.asarray(good_local, bool)):
        k = int(y.sum())
        if not len(y) or min(k, len(y) - k) < TEST_MIN_MINORITY_V6 * len(y) - 1e-9:  # counts: 1 - 0.9 < 0.1
            return False
    return True

#: The stereo camera of the course family (the ``vofail-offroad-v2`` mount's numbers).
CAMERA = {"width": 320, "height": 240, "fov_deg": 90.0, "baseline_m": 0.24, "height_m": 1.4,
          "pitch_deg": 8.0, "rate_hz": 15.0}
SPEED_MPS = 4.0


def split_of(seed: int, test: tuple[int, ...], val: tuple[int, ...]) -> str:
    """``test``, ``val`` (checked in that order) or ``train`` (:data:`TRAIN_COURSE_SEEDS`) for a
    course seed given a version's test and validation seeds; other seeds are ``unused``."""
    if seed in test:
        return "test"
    if seed in val:
        return "val"
    return "train" if seed in TRAIN_COURSE_SEEDS else "unused"


def course_split_v5(seed: int) -> str:
    """``train``, ``val`` or ``test`` for a course seed in v5; other seeds are ``unused``."""
    return split_of(seed, TEST_COURSE_SEEDS_V5, VAL_COURSE_SEEDS_V5)


def course_split(seed: int) -> str:
    """``train``, ``val`` or ``test`` for a course seed in v3; other seeds are ``unused``."""
    return split_of(seed, TEST_COURSE_SEEDS, VAL_COURSE_SEEDS)


def record_course_drive(course: Course | int, distance_m: float, *, camera_noise: float = 2.0,
                        noise_seed: int = 0) -> DriveLog:
    """Drive ``distance_m`` of a ``vofail-offroad-v3`` course (a :class:`Course` or its seed)
    at 4 m/s with the forward stereo pair at 15 Hz, with seeded Gaussian read noise of
    ``camera_noise`` grey levels (1 sigma) on each image.

    Returns
    -------
    DriveLog, regions are the terrain class under the vehicle
    """
    c = make_course(course, max(distance_m, 1.0) + 5.0) if isinstance(course, (int, np.integer)) else course
    if not (np.isfinite(distance_m) and 1.0 <= distance_m <= c.length_m):
        raise InputError(f"distance_m must be in [1, {c.length_m:g}] m for this course, got {distance_m!r}")
    if not (np.isfinite(camera_noise) and 0 <= camera_noise <= 50):
        raise InputError(f"camera_noise must be in [0, 50] grey levels, got {camera_noise!r}")
    n = int(np.floor(distance_m / SPEED_MPS * CAMERA["rate_hz"])) + 1
    times = np.arange(n) / CAMERA["rate_hz"]
    body, yaw = route_poses(c, times * SPEED_MPS)
    left_c2w, right_c2w = camera_poses(body, yaw, height_m=CAMERA["height_m"],
                                       pitch_rad=np.deg2rad(CAMERA["pitch_deg"]), baseline_m=CAMERA["baseline_m"])
    rng = as_generator(int(noise_seed) * 1_000_003 + c.seed)
    imgs: dict[str, list[np.ndarray]] = {"left": [], "right": []}
    for k, t in enumerate(times):
        for name, c2w in (("left", left_c2w), ("right", right_c2w)):
            img = render_course(c, c2w[k], float(t), width=CAMERA["width"], height=CAMERA["height"],
                                fov_deg=CAMERA["fov_deg"]).astype(np.float64) * 255.0
            if camera_noise:
                img = img + rng.normal(0.0, camera_noise, img.shape)
            imgs[name].append(np.clip(np.round(img), 0, 255).astype(np.uint8))
    _, f, pp = camera_rays(CAMERA["width"], CAMERA["height"], CAMERA["fov_deg"])
    return DriveLog(times, body, left_c2w, np.array(imgs["left"]), np.array(imgs["right"]),
                    c.terrain_at(body[:, 0]), f, pp, CAMERA["baseline_m"])


def course_config(distance_m: float, *, seed: int = 0) -> VOFailConfig:
    """The pipeline settings of the v3 courses: the paper's restarts (Sim(3) calibration after
    3 m, restart at 5 m error, since-restart label < 1 m), the local label of v2 (5 m window
    ending 2.5 m before the place, < 0.5 m), the calibration scale bounded to [1/1.1, 1.1] with
    the collinear fallback below a 5 % spread, and patches every 0.25 m seen from images 0.6 m
    apart up to 10 m back (v2: 0.1 m / 0.3 m; neighbouring patches are near-copies, so fewer
    carry almost the same information). ``seed`` seeds RANSAC."""
    return VOFailConfig(seed=int(seed), distance_m=float(distance_m), calib_scale_bound=0.1,
                        calib_collinear_ratio=0.05, sample_m=0.25, back_step_m=0.6)


#: Sliding window of the per-region drift (m of driving): regions are 15-30 m long, so a
#: window must fit inside one to measure its terrain alone.
DRIFT_WINDOW_M = 10.0


@dataclass(frozen=True)
class CourseData:
    """One course driven, VO run and cut into patches labelled with both labels (no images
    kept: a 100 m drive's images are ~60 MB); v4's :func:`~focalnav.systems.vofail.courses_v4.course_data_v4`
    builds it (v3's ``course_data``, removed once unused; last in commit b4ecbc2).

    Attributes
    ----------
    course : int, the course seed; split : ``train``, ``val``, ``test`` or ``unused``
    distance_m : float, distance driven (m)
    patches : ndarray (P, h, w), uint8, grey patches back-projected from later positions
    target_path_m, back_m : ndarray (P,), the place's distance along the route and how far back
        the source image was (m)
    region : ndarray (P,) str, terrain class at the place
    good_since_restart : ndarray (P,) bool, the paper's label (error since restart < 1 m)
    good_local : ndarray (P,) bool, the local label (5 m window error < 0.5 m)
    frame_path_m : ndarray (N,), distance driven at each frame (m)
    frame_region : ndarray (N,) str, terrain under the vehicle
    errors_m : ndarray (N,), VO error since the last restart, after calibration (m)
    tracked : ndarray (N,) bool, PnP tracked
    drift_pct : ndarray (N,), raw VO error over the last :data:`DRIFT_WINDOW_M` in % of it
        (NaN where that window is not wholly inside one region)
    sub_distance_m : ndarray (S,), distance driven by each sub-trajectory (m); sub_failed (S,) bool
    calib_methods : tuple of str, the similarity-fit method of each calibration;
        calib_clipped : int, how many calibrations the scale bound clipped
    vo_seconds : float, VO compute time
    """

    course: int
    split: str
    distance_m: float
    patches: np.ndarray
    target_path_m: np.ndarray
    back_m: np.ndarray
    region: np.ndarray
    good_since_restart: np.ndarray
    good_local: np.ndarray
    frame_path_m: np.ndarray
    frame_region: np.ndarray
    errors_m: np.ndarray
    tracked: np.ndarray
    drift_pct: np.ndarray
    sub_distance_m: np.ndarray
    sub_failed: np.ndarray
    calib_methods: tuple[str, ...]
    calib_clipped: int
    vo_seconds: float

    def __len__(self) -> int:
        return len(self.good_local)

    def labels(self, label: str) -> np.ndarray:
        """(P,) bool labels of ``label`` (``since-restart`` or ``local``)."""
        if label == "since-restart":
            return self.good_since_restart
        if label == "local":
            return self.good_local
        raise InputError(f"label must be 'since-restart' or 'local', got {label!r}")


def region_window_drift(path_m: np.ndarray, regions: np.ndarray, windowed_m: np.ndarray,
                        window_m: float) -> np.ndarray:
    """(N,) % drift ``100 windowed_m / window_m`` at frames whose window (the frames back to
    the last one at least ``window_m`` earlier) lies wholly in the frame's region; NaN elsewhere."""
    s = np.asarray(path_m, float)
    reg = np.asarray(regions)
    w = np.asarray(windowed_m, float)
    j = np.searchsorted(s, s - window_m, side="right") - 1
    out = np.full(len(s), np.nan)
    for k in np.flatnonzero((j >= 0) & np.isfinite(w)):
        if (reg[j[k]:k + 1] == reg[k]).all():
            out[k] = 100.0 * w[k] / window_m
    return out


__all__ = [
    "CAMERA",
    "COURSE_FAMILY_ID",
    "DRIFT_WINDOW_M",
    "SPEED_MPS",
    "TEST_CANDIDATES_V6",
    "TEST_COURSE_SEEDS",
    "TEST_COURSE_SEEDS_V4",
    "TEST_COURSE_SEEDS_V5",
    "TEST_COURSE_SEEDS_V6",
    "TEST_MIN_MINORITY_V6",
    "TEST_N_V6",
    "TRAIN_COURSE_SEEDS",
    "TRAIN_COURSE_SEEDS_V6",
    "VAL_COURSE_SEEDS",
    "VAL_COURSE_SEEDS_V4",
    "VAL_COURSE_SEEDS_V5",
    "VAL_COURSE_SEEDS_V6",
    "CourseData",
    "accepts_test_course_v6",
    "course_config",
    "course_split",
    "course_split_v5",
    "course_split_v6",
    "record_course_drive",
    "region_window_drift",
    "split_of",
]
