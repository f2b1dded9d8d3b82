"""Stereo baselines: road homography vs the camera model, IPM, v-disparity and its road line."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError
from focalnav.systems.stereo.baselines import (
    IpmDetector,
    VDisparityConfig,
    VDisparityDetector,
    fit_road_line,
    road_homography,
)
from focalnav.systems.stereo.sim import road_sequence, score_regions
from focalnav.world.camera import Camera


@pytest.fixture(scope="module")
def seq():
    # t = 17.4: no obstacle in the ROI; t = 13.4: a box close in front, right of centre
    return road_sequence(np.array([17.4, 13.4]), seed=0)


def test_road_homography_matches_the_camera_projection(seq) -> None:
    cal = seq.calibration
    cam = Camera(320, 240, 60.0)
    np.testing.assert_allclose(cam.K, cal.K)
    rng = np.random.default_rng(0)
    ground = np.c_[rng.uniform(3, 20, 20), rng.uniform(-4, 4, 20), np.zeros(20)]
    for pose in (cal.left2road, cal.right2road):
        uv, z = cam.project(ground, pose)
        assert (z > 0).all()
        h = np.c_[ground[:, :2], np.ones(20)] @ road_homography(cal.K, pose).T
        np.testing.assert_allclose(h[:, :2] / h[:, 2:], uv, atol=1e-9)


def test_ipm_sees_the_obstacle_not_the_road(seq) -> None:
    assert seq.obstacle_fraction[0].max() == 0 and seq.obstacle_fraction[1].max() > 0.3
    det = IpmDetector(seq.calibration, seq.roi, (240, 320))
    clear = det.step(seq.left[0], seq.right[0], images=True)
    assert (clear.r > 0.99).all() and clear.decision == "go"
    hit = det.step(seq.left[1], seq.right[1])
    k = int(np.argmax(seq.obstacle_fraction[1]))
    assert hit.r[k] < clear.r[k] - 0.02


def test_vdisparity_disparity_matches_the_road_and_flags_the_obstacle(seq) -> None:
    det = VDisparityDetector(seq.roi, (240, 320))
    d = det.disparity(seq.left[0], seq.right[0])
    cal = seq.calibration
    # true disparity of the road plane at each row of the right image (centre column)
    R, o = cal.right2road.rotation, cal.right2road.translation
    rows = np.arange(seq.roi[1], seq.roi[3])
    rays = (R @ np.linalg.inv(cal.K) @ np.stack([np.full(len(rows), 160.0), rows, np.ones(len(rows))])).T
    depth = -o[2] / rays[:, 2]  # camera z-depth along each ray (ray z-component in camera = 1)
    truth = cal.focal_px * cal.baseline_m / depth
    measured = np.nanmedian(d[rows, 100:220], axis=1)
    assert np.nanmedian(np.abs(measured - truth)) < 0.5
    clear = det.step(seq.left[0], seq.right[0])
    hit = det.step(seq.left[1], seq.right[1])
    assert not clear.obstacle.any()
    flagged = np.array([clear.obstacle, hit.obstacle])
    scores = score_regions(flagged, seq.obstacle_fraction, seq.shadow_fraction)
    k = int(np.argmax(seq.obstacle_fraction[1]))
    assert scores[k].tp == 1 and scores[k].fp == 0


def test_road_line_fit_ignores_obstacle_columns() -> None:
    rows = np.arange(100, 200)
    vd = np.zeros((100, 64), np.int64)
    for i, v in enumerate(rows):
        vd[i, round(0.3 * v - 25)] = 40
    vd[30:60, 50] = 80  # an obstacle: one disparity over many rows, stronger than the road
    a, b = fit_road_line(vd, rows)
    assert a == pytest.approx(0.3, abs=0.01) and b == pytest.approx(-25, abs=1.0)


def test_bad_config() -> None:
    with pytest.raises(ConfigError, match="multiple of 16"):
        VDisparityConfig(num_disparities=40)
    with pytest.raises(ConfigError, match="odd"):
        VDisparityConfig(block_size=4)
