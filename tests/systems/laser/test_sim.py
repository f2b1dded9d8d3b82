"""The laser robot in simulation: webcam model, wall calibration."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose
from focalnav.systems.laser import sim as S
from focalnav.systems.laser.calibration import Calibration


def test_wall_frames_give_true_distances_and_dots() -> None:
    for d in (0.08, 0.5, 1.3):
        dets, frame = S.wall_detections(d, "robust", n_frames=1, rng=1)
        np.testing.assert_allclose(frame.true_distance_m, [d, d], atol=1e-9)
        assert frame.visible.all() and frame.rgb.dtype == np.uint8
        assert dets[0].left_col == pytest.approx(frame.true_cols[0], abs=0.5)
        assert dets[0].right_col == pytest.approx(frame.true_cols[1], abs=0.5)
    _, turned = S.wall_detections(0.5, "robust", n_frames=1, yaw=0.2)
    assert turned.true_distance_m[0] < turned.true_distance_m[1] - 0.015  # turned: left dot nearer


def test_measured_table_is_monotone_and_seeded() -> None:
    pos, dist = S.measure_table("robust", distances_m=[0.1, 0.3, 0.7, 1.2], n_frames=1, rng=5)
    assert np.all(np.diff(pos) > 0) and dist.tolist() == [0.1, 0.3, 0.7, 1.2]
    again = S.measure_table("robust", distances_m=[0.1, 0.3, 0.7, 1.2], n_frames=1, rng=5)
    assert np.array_equal(again[0], pos)
    cal = Calibration.fit(pos, dist, "pchip")
    dets, _ = S.wall_detections(0.5, "robust", n_frames=1, rng=9)
    est = cal.estimate(dets[0].positions[0])
    assert est.ok and est.distance_m == pytest.approx(0.5, rel=0.1)


def test_webcam_model() -> None:
    rng = np.random.default_rng(0)
    flat = np.full((20, 30, 3), 0.25, np.float32)
    out = S.webcam_image(flat, S.WebcamConfig(noise_dn=0.0), rng)
    assert np.all(out == round(255 * 0.25 ** (1 / 2.2)))
    hot = flat.copy()
    hot[10, 15] = 50.0  # an over-exposed pixel blooms into its neighbours
    glow = S.webcam_image(hot, S.WebcamConfig(noise_dn=0.0), rng)
    assert glow[10, 18, 0] > out[10, 18, 0]
    assert S.WebcamConfig().gain(0.35) == pytest.approx(1 / 0.35) and S.WebcamConfig().gain(1.0) == 1.0
    with pytest.raises(ConfigError, match="gamma"):
        S.WebcamConfig(gamma=0.0)
    with pytest.raises(InputError, match="front_distance_m"):
        S.wall_scene(-1.0)
    assert S.front_distance(S.cast_laser_dots(S.wall_scene(0.4), S.rig()[1], Pose())[0], Pose()) \
        == pytest.approx(0.4)
