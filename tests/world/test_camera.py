"""Pinhole camera, projection and stereo rig."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import FORWARD_CAM2BODY, Pose
from focalnav.world.camera import Camera, StereoRig


def test_intrinsics() -> None:
    cam = Camera(320, 240, 90.0)
    K = cam.K
    assert K[0, 0] == pytest.approx(160.0) and K[1, 1] == pytest.approx(160.0)
    assert K[0, 2] == pytest.approx(159.5) and K[1, 2] == pytest.approx(119.5)
    assert cam.vfov_deg == pytest.approx(math.degrees(2 * math.atan(120 / 160)))


def test_ray_directions_cached_and_unit() -> None:
    cam = Camera(64, 48, 70.0)
    d = cam.ray_directions()
    assert d.shape == (48, 64, 3)
    assert cam.ray_directions() is d
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0)
    dz = cam.ray_directions(normalized=False)
    np.testing.assert_allclose(dz[..., 2], 1.0)
    with pytest.raises(ValueError):
        d[0, 0, 0] = 1.0  # read-only


def test_project_inverts_ray_directions() -> None:
    cam = Camera(64, 48, 70.0)
    pose = Pose.from_xyz_rpy(1.0, -2.0, 1.5, 0.1, -0.2, 0.7).compose(
        Pose(FORWARD_CAM2BODY, np.zeros(3)))
    d = cam.ray_directions().reshape(-1, 3)
    dist = np.linspace(0.5, 20.0, d.shape[0])
    pts = pose.apply(d * dist[:, None])
    uv, z = cam.project(pts, pose)
    rows, cols = np.divmod(np.arange(d.shape[0]), 64)
    np.testing.assert_allclose(uv[:, 0], cols, atol=1e-8)
    np.testing.assert_allclose(uv[:, 1], rows, atol=1e-8)
    np.testing.assert_allclose(z, dist * d[:, 2], rtol=1e-12)


def test_project_behind_is_nan() -> None:
    cam = Camera()
    uv, z = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 2.0]]), Pose())
    assert np.isnan(uv[0]).all() and z[0] < 0
    np.testing.assert_allclose(uv[1], cam.principal_point)


@pytest.mark.parametrize("kw, field", [({"fov_deg": 0.0}, "fov_deg"), ({"fov_deg": 200.0}, "fov_deg"),
                                       ({"width": 0}, "width"), ({"height": 2.5}, "height"),
                                       ({"exposure": -1.0}, "exposure"),
                                       ({"exposure": float("nan")}, "exposure")])
def test_bad_camera(kw: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        Camera(**kw)


def test_project_bad_input() -> None:
    cam = Camera()
    with pytest.raises(InputError):
        cam.project(np.array([[np.nan, 0.0, 1.0]]), Pose())
    with pytest.raises(InputError):
        cam.project(np.zeros((2, 2)), Pose())
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InputError):
        cam.project(np.zeros((1, 3)), bad)


def test_stereo_rig_poses() -> None:
    rig = StereoRig(Camera(), 0.2)
    left = Pose.from_xyz_rpy(1, 2, 3, 0.1, 0.2, 0.3)
    lp, rp = rig.poses(left)
    assert lp is left
    np.testing.assert_allclose(rp.rotation, left.rotation)
    np.testing.assert_allclose(rp.translation - left.translation, 0.2 * left.rotation[:, 0])
    with pytest.raises(ConfigError, match="baseline"):
        StereoRig(Camera(), 0.0)
