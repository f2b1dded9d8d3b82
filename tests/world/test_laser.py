"""Laser pointers: beam casting and the dot's image."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError
from focalnav.core.geometry import FORWARD_CAM2BODY, Pose
from focalnav.world.camera import Camera
from focalnav.world.laser import LaserPointer, cast_laser_dots, dot_visible
from focalnav.world.render import render
from focalnav.world.scene import Box, GroundPlane, Lighting, Material, Scene

CAM = Camera(160, 120, 60.0)
CAM2BODY = Pose(FORWARD_CAM2BODY, np.array([0.05, 0.0, 0.1]))
POINTERS = (LaserPointer.from_ray([0.05, 0.06, 0.0], [1.0, 0.0, 0.0]),
            LaserPointer.from_ray([0.05, -0.06, 0.0], [1.0, -0.05, 0.0]))


def scene(wall_x: float = 1.5, blocker: bool = False) -> Scene:
    prims = [GroundPlane(0.0, Material("gravel", 2.0, 0.6), 1),
             Box((wall_x + 0.1, 0.0, 0.5), (0.2, 3.0, 1.0), material=Material("brick", 1.0, 0.7),
                 object_id=5)]
    if blocker:  # a small block on the camera's line of sight to the first dot only
        prims.append(Box((0.8, 0.035, 0.26), (0.02, 0.04, 0.08), object_id=6))
    return Scene(tuple(prims), Lighting())


def red_dot_pixels(rgb: np.ndarray) -> np.ndarray:
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return (r > 240) & (g > 120) & (g < 230) & (b > 120) & (b < 230)


def test_cast_hits_the_wall() -> None:
    body = Pose.from_xyz_rpy(0.0, 0.0, 0.2)
    dots = cast_laser_dots(scene(), POINTERS, body)
    assert [d.object_id for d in dots] == [5, 5]
    np.testing.assert_allclose(dots[0].point, [1.5, 0.06, 0.2])
    assert dots[0].distance == pytest.approx(1.45)
    assert dots[1].point[1] == pytest.approx(-0.06 - 0.05 * 1.45)
    assert all(d.hit for d in dots)
    miss = cast_laser_dots(scene(), [LaserPointer.from_ray([0, 0, 0], [0, 0, 1])], body)
    assert not miss[0].hit and miss[0].object_id == 0


@pytest.mark.parametrize("wall_x", [0.6, 1.5, 3.0])
def test_dot_pixel_matches_projection_and_colour_test(wall_x: float) -> None:
    body = Pose.from_xyz_rpy(0.0, 0.0, 0.2)
    cam2world = body.compose(CAM2BODY)
    sc = scene(wall_x)
    dots = cast_laser_dots(sc, POINTERS, body)
    fr = render(sc, CAM, cam2world, rgb=True, laser_dots=dots)
    plain = render(sc, CAM, cam2world, rgb=True)
    uv, _ = CAM.project(np.array([d.point for d in dots]), cam2world)
    mask = red_dot_pixels(fr.rgb)
    assert not red_dot_pixels(plain.rgb).any()
    for (col, row) in uv:
        near = mask[max(0, round(row) - 8):round(row) + 9, max(0, round(col) - 8):round(col) + 9]
        assert near.any()
        added = fr.irradiance - plain.irradiance
        r, c = np.unravel_index(np.argmax(np.where(
            np.hypot(*np.mgrid[0:120, 0:160] - np.array([row, col])[:, None, None]) < 6,
            added, -1)), added.shape)
        assert abs(r - row) <= 1 and abs(c - col) <= 1  # brightest where the hit projects


def test_dot_size_and_brightness_fall_with_distance() -> None:
    body = Pose.from_xyz_rpy(0.0, 0.0, 0.2)
    cam2world = body.compose(CAM2BODY)
    energy = []
    for wall_x in (0.6, 3.0):
        sc = scene(wall_x)
        dots = cast_laser_dots(sc, POINTERS[:1], body)
        added = (render(sc, CAM, cam2world, laser_dots=dots).irradiance
                 - render(sc, CAM, cam2world).irradiance)
        energy.append(added.sum())
    assert energy[0] > 4 * energy[1]


def test_occluded_dot_is_hidden() -> None:
    body = Pose.from_xyz_rpy(0.0, 0.0, 0.2)
    cam2world = body.compose(CAM2BODY)
    sc = scene(1.5, blocker=False)
    dots = cast_laser_dots(sc, POINTERS, body)  # beams reach the wall
    blocked = scene(1.5, blocker=True)  # a post between camera and the first dot only
    depth = render(blocked, CAM, cam2world).depth
    uv, _ = CAM.project(np.array([d.point for d in dots]), cam2world)
    hidden = [not dot_visible(d, CAM, cam2world, depth) for d in dots]
    fr = render(blocked, CAM, cam2world, rgb=True, laser_dots=dots)
    plain = render(blocked, CAM, cam2world, rgb=True)
    for (col, row), is_hidden in zip(uv, hidden, strict=True):
        patch = (slice(round(row) - 5, round(row) + 6), slice(round(col) - 5, round(col) + 6))
        changed = not np.array_equal(fr.rgb[patch], plain.rgb[patch])
        assert changed != is_hidden
    assert any(hidden) and not all(hidden)


def test_dot_behind_camera_or_outside_not_drawn() -> None:
    body = Pose.from_xyz_rpy(0.0, 0.0, 0.2)
    sc = scene(1.5)
    dots = cast_laser_dots(sc, POINTERS, body)
    backwards = body.compose(Pose.from_xyz_rpy(0, 0, 0, 0, 0, np.pi)).compose(CAM2BODY)
    fr = render(sc, CAM, backwards, rgb=True, laser_dots=dots)
    plain = render(sc, CAM, backwards, rgb=True)
    assert np.array_equal(fr.rgb, plain.rgb)


def test_bad_pointer() -> None:
    with pytest.raises(ConfigError, match="power_mw"):
        LaserPointer(power_mw=0.0)
    with pytest.raises(ConfigError, match="color"):
        LaserPointer(color=(2.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="direction"):
        LaserPointer.from_ray([0, 0, 0], [0, 0, 0])
