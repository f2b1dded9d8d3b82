"""Flat-ground homography renderer against the ray-casting renderer and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError
from focalnav.core.geometry import DOWNWARD_CAM2BODY, Pose
from focalnav.world.camera import Camera
from focalnav.world.ground import GroundImage, ground_homography, render_ground
from focalnav.world.scene import Lighting

CAM = Camera(96, 96, 60.0)


def down(x: float, y: float, z: float, roll: float = 0.0, pitch: float = 0.0,
         yaw: float = 0.0) -> Pose:
    return Pose.from_xyz_rpy(x, y, z, roll, pitch, yaw).compose(Pose(DOWNWARD_CAM2BODY, np.zeros(3)))


@pytest.fixture(scope="module")
def field() -> GroundImage:
    return GroundImage.from_texture("grass", size_m=(30.0, 20.0), metres_per_pixel=0.02,
                                    rng=3).with_target((2.0, 1.0), 1.0, object_id=5)


def test_from_texture_seeded(field: GroundImage) -> None:
    assert field.image.shape == (1000, 1500) and field.image.dtype == np.float32
    again = GroundImage.from_texture("grass", size_m=(30.0, 20.0), metres_per_pixel=0.02, rng=3)
    other = GroundImage.from_texture("grass", size_m=(30.0, 20.0), metres_per_pixel=0.02, rng=4)
    plain = GroundImage(field.image, 0.02)
    assert field.size_m == pytest.approx((30.0, 20.0))
    assert not np.array_equal(again.image, other.image)
    assert np.array_equal(again.image, GroundImage.from_texture(
        "grass", size_m=(30.0, 20.0), metres_per_pixel=0.02, rng=3).image)
    assert plain.targets == ()


def test_depth_closed_form_and_ids(field: GroundImage) -> None:
    pose = down(0.5, 0.2, 5.0, roll=0.1, pitch=-0.05, yaw=0.3)
    fr = render_ground(field, CAM, pose)
    dw = pose.rotate(CAM.ray_directions(normalized=False))
    np.testing.assert_allclose(fr.depth, 5.0 / -dw[..., 2], rtol=1e-4)
    # ids: the target's disc
    uv, _ = CAM.project(np.array([[2.0, 1.0, 0.0], [2.0, 1.7, 0.0]]), pose)
    (cc, rc), (co, ro) = uv
    assert fr.object_id[round(rc), round(cc)] == 5
    assert fr.object_id[round(ro), round(co)] == 1


def test_homography_maps_pixels_to_ground_points(field: GroundImage) -> None:
    pose = down(-1.0, 2.0, 4.0, roll=-0.1, pitch=0.2, yaw=1.0)
    Hm = ground_homography(field, CAM, pose)
    d = CAM.ray_directions(normalized=False)[::7, ::9].reshape(-1, 3)
    dw = pose.rotate(d)
    pts = pose.translation + dw * (-4.0 / dw[:, 2:3])
    rows, cols = np.mgrid[0:96:7, 0:96:9]
    p = Hm @ np.stack([cols.ravel(), rows.ravel(), np.ones(cols.size)])
    np.testing.assert_allclose((p[:2] / p[2]).T, field.world_to_pixel(pts[:, :2]), atol=1e-6)


def test_matches_nearest_texel_lookup_at_level_0(field: GroundImage) -> None:
    pose = down(3.0, -2.0, 1.0)  # low: footprint below one ground texel, level 0
    fr = render_ground(field, CAM, pose, lighting=Lighting(ambient=1.0, sun=0.0))
    d = CAM.ray_directions(normalized=False)
    dw = pose.rotate(d)
    pts = pose.translation + dw * (-1.0 / dw[..., 2:3])
    px = field.world_to_pixel(pts[..., :2].reshape(-1, 2))
    c, r = px[:, 0], px[:, 1]
    c0, r0 = np.floor(c).astype(int), np.floor(r).astype(int)
    fc, fr_ = c - c0, r - r0
    img = field.image
    bil = (img[r0, c0] * (1 - fc) * (1 - fr_) + img[r0, c0 + 1] * fc * (1 - fr_)
           + img[r0 + 1, c0] * (1 - fc) * fr_ + img[r0 + 1, c0 + 1] * fc * fr_)
    np.testing.assert_allclose(fr.irradiance.ravel() / field.albedo, bil, atol=0.02)


def test_high_altitude_uses_a_coarser_level(field: GroundImage) -> None:
    pose = down(0.0, 0.0, 40.0)
    fr = render_ground(field, CAM, pose)
    assert np.isfinite(fr.irradiance).all()
    assert len(field._pyramid) > 3  # a prefiltered level was built and used


def test_horizon_and_sky() -> None:
    g = GroundImage(np.full((64, 64), 0.5, np.float32), 0.1)
    from focalnav.core.geometry import FORWARD_CAM2BODY
    pose = Pose.from_xyz_rpy(0, 0, 1.0).compose(Pose(FORWARD_CAM2BODY, np.zeros(3)))
    fr = render_ground(g, CAM, pose)
    assert (fr.object_id[:40] == 0).all() and np.isinf(fr.depth[:40]).all()
    assert (fr.object_id[-10:] == 1).all()


def test_deterministic_and_bad_input(field: GroundImage) -> None:
    pose = down(0.0, 0.0, 5.0)
    a, b = render_ground(field, CAM, pose), render_ground(field, CAM, pose)
    assert np.array_equal(a.irradiance, b.irradiance)
    with pytest.raises(ConfigError, match="metres_per_pixel"):
        GroundImage(np.zeros((8, 8)), 0.0)
    with pytest.raises(ConfigError, match="unknown texture"):
        GroundImage.from_texture("marble", size_m=(2.0, 2.0))
    with pytest.raises(ConfigError, match="diameter"):
        field.with_target((0, 0), -1.0)
    with pytest.raises(ConfigError, match="GroundImage"):
        render_ground("field", CAM, pose)  # type: ignore[arg-type]
