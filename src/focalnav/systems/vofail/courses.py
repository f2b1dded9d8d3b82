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

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.rng import as_generator
from focalnav.systems.vofail.drive import DriveLog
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
#: Held-out courses: only for the final table (never for tuning).
TEST_COURSE_SEEDS = (101, 102, 103)

#: The stereo camera of the course family (the ``vofail-offroad-v2`` mount's numbers).
CAMERA = {"width": 320, "height": 240, "fov_deg": 90.0, "baseline_m": 0.24, "height_m": 1.4,
          "pitch_deg": 8.0, "rate_hz": 15.0}
SPEED_MPS = 4.0


def course_split(seed: int) -> str:
    """``train``, ``val`` or ``test`` for a course seed; other seeds are ``unused``."""
    if seed in TEST_COURSE_SEEDS:
        return "test"
    if seed in VAL_COURSE_SEEDS:
        return "val"
    return "train" if seed in TRAIN_COURSE_SEEDS else "unused"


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


__all__ = ["CAMERA", "COURSE_FAMILY_ID", "SPEED_MPS", "TEST_COURSE_SEEDS", "TRAIN_COURSE_SEEDS",
           "VAL_COURSE_SEEDS", "course_split", "record_course_drive"]
