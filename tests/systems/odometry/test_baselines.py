"""PX4FLOW-style flow and the OpenCV VO baseline on known motions of real textures."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage import data

from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.odometry.opencv_vo import OpenCVVO
from focalnav.systems.odometry.px4flow import PX4Flow, PX4FlowConfig


def _shifted(img, dx, dy):
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR)[128:384, 128:384]


@pytest.mark.parametrize("texture", ["grass", "gravel"])
@pytest.mark.parametrize(("dx", "dy"), [(1.0, 0.0), (1.5, -0.5), (-3.0, 4.0), (6.5, -7.0)])
def test_px4flow_recovers_half_pixel_shifts(texture, dx, dy):
    img = getattr(data, texture)().astype(np.float32)
    f = PX4Flow(PX4FlowConfig(gyro_compensation=False), focal_px=274.5)
    f.step(img[128:384, 128:384])
    r = f.step(_shifted(img, dx, dy))
    np.testing.assert_allclose(r.flow_px, [dx, dy], atol=0.1)
    assert r.quality == 255


def test_px4flow_gyro_compensation_and_flat_image():
    img = data.grass().astype(np.float32)
    f = PX4Flow(focal_px=100.0)
    f.step(img[128:384, 128:384])
    # rotation rate about camera y of 0.01 rad/s over 1 s shows as -1 px in x: compensated to 0
    r = f.step(_shifted(img, -1.0, 0.0), np.array([0.0, 0.01, 0.0]), 1.0)
    np.testing.assert_allclose(r.flow_px, [0.0, 0.0], atol=0.1)
    f.reset()
    f.step(np.full((256, 256), 100.0))
    flat = f.step(np.full((256, 256), 100.0))
    assert flat.valid_blocks == 0 and flat.flow_px.tolist() == [0.0, 0.0]
    with pytest.raises(InputError, match="smaller"):
        f.step(np.zeros((32, 32)))
    with pytest.raises(ConfigError, match="too small"):
        PX4FlowConfig(image_size=24)


def test_opencv_vo_tracks_a_sequence():
    img = cv2.resize(data.gravel(), (1024, 1024))
    vo = OpenCVVO()
    total = np.zeros(2)
    for k in range(30):
        st = vo.step(img[300 + k:556 + k, 300 + 2 * k:556 + 2 * k])
        total += st.motion_px
    np.testing.assert_allclose(total, [-58.0, -29.0], atol=0.5)
    with pytest.raises(InputError, match="differs"):
        vo.step(np.zeros((64, 64), np.uint8))


def _opencv_total(flight, every: int = 2) -> np.ndarray:
    from focalnav.systems.odometry.mission import render_frame

    vo, total = OpenCVVO(), np.zeros(2)
    for k in range(0, len(flight.frame_steps), every):
        grey = np.clip(np.round(render_frame(flight, int(flight.frame_steps[k])) * 255), 0, 255).astype(np.uint8)
        total += vo.step(grey).motion_px
    return total


@pytest.mark.slow
def test_opencv_vo_through_the_v2_lens_reads_the_motion_of_the_ideal_lens():
    """Through the v2 lens (barrel distortion, cos^4 vignetting) the key-frame fits lose their
    inliers within ~30 px; a fit below ``min_inliers`` must not be integrated (it was: 12 m flown
    read as ~68 % of the ideal lens's reading). Reference: the same flight through the ideal
    lens (the lens shrinks the motion off-centre by ~1 %, so 3 % tolerance)."""
    from focalnav.systems.odometry.mission import fly
    from focalnav.world.render import LensModel

    kw = dict(waypoints=np.array([[12.0, 0.0, 5.0]]), start=(0.0, 0.0, 5.0, 0.0), frame_rate_hz=50, seed=3)
    ideal = _opencv_total(fly(**kw))
    lens = _opencv_total(fly(**kw, lens=LensModel(k1=-0.1, vignetting_power=4.0)))
    assert np.hypot(*ideal) > 600  # ~12 m at 5 m AGL: a real sequence
    np.testing.assert_allclose(np.hypot(*lens), np.hypot(*ideal), rtol=0.03)
