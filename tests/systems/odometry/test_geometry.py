"""Odometry post-processing (eqs. 1-5) and f(h)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.odometry import geometry as od


def test_metres_per_pixel_is_eq2():
    m = od.metres_per_pixel(5.0)
    assert m == pytest.approx(5.0 / 128 * math.tan(math.radians(25)))
    assert od.metres_per_pixel(5.0, f_of_h=lambda h: 0.5 * np.ones_like(h)) == pytest.approx(m / 2)


def test_integrate_track_axes_and_yaw():
    """Content moving down the image (rows +) is forward motion; yaw 90 deg turns it north;
    content moving right (cols +) is motion to the left."""
    n = 11
    rpy = np.zeros((n, 3))
    h = np.full(n, 5.0)
    m = od.metres_per_pixel(5.0)
    fwd = od.integrate_track(np.tile([0.0, 1.0], (n, 1)), rpy, h, (1.0, 2.0))
    np.testing.assert_allclose(fwd[-1], [1.0 + 10 * m, 2.0])
    rpy[:, 2] = np.pi / 2
    north = od.integrate_track(np.tile([0.0, 1.0], (n, 1)), rpy, h, (0.0, 0.0))
    np.testing.assert_allclose(north[-1], [0.0, 10 * m], atol=1e-12)
    left = od.integrate_track(np.tile([1.0, 0.0], (n, 1)), np.zeros((n, 3)), h, (0.0, 0.0))
    np.testing.assert_allclose(left[-1], [0.0, 10 * m], atol=1e-12)
    resets = od.integrate_track(np.tile([0.0, 1.0], (n, 1)), np.zeros((n, 3)), h, (0, 0), resets={5: np.array([9.0, 9.0])})
    np.testing.assert_allclose(resets[5], [9, 9])
    np.testing.assert_allclose(resets[-1], [9 + 5 * m, 9])
    with pytest.raises(InputError, match="heights must be > 0"):
        od.integrate_track(np.zeros((n, 2)), np.zeros((n, 3)), np.zeros(n), (0, 0))
    with pytest.raises(InputError, match="rpy"):
        od.integrate_track(np.zeros((n, 2)), np.zeros((n - 1, 3)), h, (0, 0))


def test_world_correction_during_yaw_with_constant_tilt():
    """Hovering tilted 5 deg towards the north while yawing 90 deg: the view centre stays put,
    an ideal VO sees nothing, and the world-frame correction keeps the position; the literal
    body-frame eqs. (1), (3) see the tilt turn in the body and drift."""
    n = 50
    yaw = np.linspace(0, np.pi / 2, n)
    tilt = math.radians(5)
    # a view-centre offset of h tan(tilt) to the north, seen in the turning body frame
    pitch = -np.arctan(np.tan(tilt) * np.sin(yaw))
    roll = np.arctan(np.tan(tilt) * np.cos(yaw))
    rpy = np.column_stack([roll, pitch, yaw])
    h = np.full(n, 5.0)
    still = od.integrate_track(np.zeros((n, 2)), rpy, h, (0, 0), imu_correction="none")
    world = od.integrate_track(np.zeros((n, 2)), rpy, h, (0, 0), imu_correction="world")
    paper = od.integrate_track(np.zeros((n, 2)), rpy, h, (0, 0), imu_correction="paper")
    assert np.abs(still).max() == 0 and np.abs(world).max() < 1e-9
    assert np.linalg.norm(paper[-1]) > 0.3
    from focalnav.core.errors import ConfigError

    with pytest.raises(ConfigError, match="imu_correction"):
        od.integrate_track(np.zeros((n, 2)), rpy, h, (0, 0), imu_correction="bogus")


def test_scale_function_fit_and_clamp():
    f = od.ScaleFunction.fit([3, 5, 7], [0.9, 1.0, 1.2])
    np.testing.assert_allclose(f(np.array([3.0, 5.0, 7.0])), [0.9, 1.0, 1.2], atol=1e-12)
    assert f(np.array([20.0]))[0] == pytest.approx(1.2)
    assert od.ScaleFunction.constant(0.8)(np.array([1.0, 9.0])).tolist() == [0.8, 0.8]
    assert od.fit_scale(np.array([[0, 0], [1, 0], [2, 0]]), np.array([[5, 5], [7, 5], [9, 5]])) == pytest.approx(2)
    with pytest.raises(InputError, match="does not move"):
        od.fit_scale(np.zeros((3, 2)), np.ones((3, 2)))
