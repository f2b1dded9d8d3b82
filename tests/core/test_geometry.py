from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from focalnav.core import geometry as g


@pytest.mark.parametrize("seed", range(5))
def test_euler_and_quaternion_agree_with_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    roll, yaw = rng.uniform(-np.pi, np.pi, 2)
    pitch = rng.uniform(-1.5, 1.5)
    r = g.euler_to_matrix(roll, pitch, yaw)
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    np.testing.assert_allclose(r, ref, atol=1e-12)
    np.testing.assert_allclose(g.matrix_to_euler(r), (roll, pitch, yaw), atol=1e-9)
    q = g.quat_wxyz_from_matrix(r)
    x, y, z, w = Rotation.from_matrix(r).as_quat()
    ref_q = np.array([w, x, y, z]) * (1 if w >= 0 else -1)
    np.testing.assert_allclose(q, ref_q, atol=1e-9)
    np.testing.assert_allclose(g.matrix_from_quat_wxyz(q), r, atol=1e-12)


def test_quaternion_of_half_turns() -> None:
    for r in (g.rot_x(np.pi), g.rot_y(np.pi), g.rot_z(np.pi), np.eye(3)):
        np.testing.assert_allclose(g.matrix_from_quat_wxyz(g.quat_wxyz_from_matrix(r)), r, atol=1e-12)


def test_pose_compose_inverse_apply() -> None:
    a = g.Pose.from_xyz_rpy(1, 2, 3, 0.1, 0.2, 0.3)
    b = g.Pose.from_xyz_rpy(-1, 0.5, 0, -0.3, 0.1, 2.0)
    p = np.array([[0.3, -0.2, 1.0], [5, 6, 7]])
    np.testing.assert_allclose(a.compose(b).apply(p), a.apply(b.apply(p)), atol=1e-12)
    np.testing.assert_allclose(a.inverse().apply(a.apply(p)), p, atol=1e-12)
    np.testing.assert_allclose(a.matrix @ np.r_[p[0], 1], np.r_[a.apply(p[0]), 1], atol=1e-12)
    np.testing.assert_allclose(a.rotate([1, 0, 0]), a.rotation[:, 0])
    with pytest.raises(ValueError, match="NaN"):
        g.Pose(np.eye(3), [np.nan, 0, 0])
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        g.Pose(np.eye(2), [0, 0, 0])


def test_camera_mounts_are_rotations_pointing_where_documented() -> None:
    for m in (g.FORWARD_CAM2BODY, g.DOWNWARD_CAM2BODY):
        np.testing.assert_allclose(m @ m.T, np.eye(3))
        assert np.isclose(np.linalg.det(m), 1.0)
    np.testing.assert_allclose(g.FORWARD_CAM2BODY @ [0, 0, 1], [1, 0, 0])   # optical axis forward
    np.testing.assert_allclose(g.FORWARD_CAM2BODY @ [0, 1, 0], [0, 0, -1])  # image down = body down
    np.testing.assert_allclose(g.DOWNWARD_CAM2BODY @ [0, 0, 1], [0, 0, -1])  # looks down
    np.testing.assert_allclose(g.DOWNWARD_CAM2BODY @ [0, -1, 0], [1, 0, 0])  # image up = forward
    np.testing.assert_allclose(g.ENU_TO_NED @ [1, 2, 3], [2, 1, -3])


def test_wrap_angle() -> None:
    assert g.wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    np.testing.assert_allclose(g.wrap_angle(np.array([0.0, 2 * np.pi, -3.5])), [0, 0, -3.5 + 2 * np.pi], atol=1e-12)
