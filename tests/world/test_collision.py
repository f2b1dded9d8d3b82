"""Footprint collisions: exact distances vs dense sampling, crash vs near miss, height bands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.config import from_mapping
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose
from focalnav.world.collision import (
    CircleFootprint,
    CollisionChecker,
    RectFootprint,
    check_collision,
)
from focalnav.world.scene import Box, Cylinder, GroundPlane, Scene
from focalnav.world.sim import ConstantController, simulate
from focalnav.world.vehicles import AckermannCar, CarCommand, VehicleState


def rect_outline(cx, cy, yaw, hx, hy, n=200):
    """Points densely sampled on a rectangle's boundary (n per edge)."""
    u = np.linspace(-1, 1, n)
    edges = [np.stack([u * hx, np.full(n, s * hy)], 1) for s in (-1, 1)]
    edges += [np.stack([np.full(n, s * hx), u * hy], 1) for s in (-1, 1)]
    pts = np.concatenate(edges)
    c, s = math.cos(yaw), math.sin(yaw)
    return pts @ np.array([[c, s], [-s, c]]) + (cx, cy)


def test_rect_rect_clearance_matches_sampling():
    rng = np.random.default_rng(0)
    fp = RectFootprint(length=0.5, width=0.3, offset_x=0.1, z_min=0.0, z_max=0.2)
    for _ in range(30):
        bx, by = rng.uniform(-1.5, 1.5, 2)
        box = Box((bx, by, 0.5), (rng.uniform(0.1, 1), rng.uniform(0.1, 1), 1.0), yaw=rng.uniform(-3, 3))
        x, y, yaw = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)
        res = check_collision(Scene((box,)), fp, (x, y, 0.0, yaw))
        vc = (x + math.cos(yaw) * 0.1, y + math.sin(yaw) * 0.1)
        a = rect_outline(*vc, yaw, 0.25, 0.15)
        b = rect_outline(bx, by, box.yaw, box.size[0] / 2, box.size[1] / 2)
        sampled = np.min(np.linalg.norm(a[:, None] - b[None], axis=2))
        if res.collided:
            assert res.penetration_m > 0
        else:
            assert res.clearance_m == pytest.approx(sampled, abs=3e-3)
            assert res.clearance_m <= sampled + 1e-12


def test_penetration_depth_axis_aligned():
    fp = RectFootprint(length=1.0, width=0.4, z_min=0.0, z_max=0.5)
    wall = Box((2.0, 0.0, 0.5), (0.2, 3.0, 1.0), object_id=9)
    res = check_collision(Scene((wall,)), fp, (1.45, 0.0, 0.0, 0.0))  # front at 1.95, wall face 1.9
    assert res.collided and res.object_id == 9 and res.primitive == 0
    assert res.penetration_m == pytest.approx(0.05)
    res = check_collision(Scene((wall,)), fp, (1.39, 0.0, 0.0, 0.0))  # 1 cm near miss
    assert not res.collided and res.clearance_m == pytest.approx(0.01)


def test_near_miss_one_centimetre_yawed_box_and_cylinder():
    yaw = 0.6
    box = Box((0.0, 0.0, 0.5), (1.0, 0.5, 1.0), yaw=yaw, object_id=4)
    # vehicle rectangle aligned with the box, 1 cm beyond its +x face
    fp = RectFootprint(length=0.4, width=0.2, z_min=0.0, z_max=0.3)
    for gap, hit in ((0.01, False), (-0.01, True)):
        d = 0.5 + 0.2 + gap
        res = check_collision(Scene((box,)), fp, (d * math.cos(yaw), d * math.sin(yaw), 0.0, yaw))
        assert res.collided is hit
        assert res.signed_distance_m == pytest.approx(gap, abs=1e-12)
    cyl = Cylinder((1.0, 1.0), 0.1, 0.0, 1.0, object_id=6)
    circle = CircleFootprint(radius=0.2, z_min=0.0, z_max=0.5, step_height=0.0)
    for gap, hit in ((0.01, False), (-0.01, True)):
        r = 0.3 + gap
        res = check_collision(Scene((cyl,)), circle, (1.0 + r / math.sqrt(2), 1.0 + r / math.sqrt(2), 0.0, 0.0))
        assert res.collided is hit and res.object_id == 6
        assert res.signed_distance_m == pytest.approx(gap, abs=1e-12)
    # rectangle against cylinder: the cylinder 1 cm from the long side
    res = check_collision(Scene((cyl,)), fp, (1.0, 1.0 - 0.1 - 0.1 - 0.01, 0.0, 0.0))
    assert not res.collided and res.clearance_m == pytest.approx(0.01)
    # corner case: the cylinder off the rectangle's corner, diagonal
    res = check_collision(Scene((cyl,)), fp, (1.0 - 0.2 - 0.1, 1.0 - 0.1 - 0.1, 0.0, 0.0))
    assert res.clearance_m == pytest.approx(math.hypot(0.1, 0.1) - 0.1)
    # circle footprint against a yawed box: the signed distance function
    res = check_collision(Scene((box,)), circle, Pose.from_xyz_rpy(0.0, 0.0, 0.0))
    assert res.collided and res.penetration_m == pytest.approx(0.25 + 0.2)


def test_height_band_and_low_steps():
    fp = RectFootprint(length=0.4, width=0.2, z_min=0.0, z_max=0.15, step_height=0.02)
    low = Box((0.0, 0.0, 0.01), (1.0, 1.0, 0.02), object_id=3)  # top at 2 cm: driven over
    step = Box((0.0, 0.0, 0.015), (1.0, 1.0, 0.03), object_id=3)  # top at 3 cm: counts
    table_top = Box((0.0, 0.0, 0.7), (1.0, 1.0, 0.05), object_id=3)  # above the vehicle
    assert not check_collision(Scene((GroundPlane(), low)), fp, (0, 0, 0, 0)).collided
    assert check_collision(Scene((step,)), fp, (0, 0, 0, 0)).collided
    res = check_collision(Scene((GroundPlane(), table_top)), fp, (0, 0, 0, 0))
    assert not res.collided and res.object_id == 0 and math.isinf(res.signed_distance_m)
    legs = Cylinder((0.0, 0.0), 0.02, 0.0, 0.7, object_id=5)
    assert check_collision(Scene((table_top, legs)), fp, (0, 0, 0, 0)).object_id == 5
    # the multirotor at 5 m does not hit a 1 m box below it
    heli = CircleFootprint(radius=0.3, z_min=-0.1, z_max=0.1, step_height=-0.1)
    crate = Box((0.0, 0.0, 0.5), (1.0, 1.0, 1.0))
    assert not check_collision(Scene((crate,)), heli, (0, 0, 5.0, 0)).collided
    assert check_collision(Scene((crate,)), heli, (0, 0, 1.05, 0)).collided


def test_scripted_crash_into_wall_and_near_miss():
    car = AckermannCar()
    fp = car.footprint
    front = fp.offset_x + fp.length / 2
    wall = Box((3.0, 0.0, 0.5), (0.2, 4.0, 1.0), object_id=12)
    scene = Scene((GroundPlane(), wall))
    ep = simulate(scene, car, VehicleState(), ConstantController(CarCommand(0.0, 1.5)),
                  rate_hz=50, duration_s=6.0, seed=0)
    assert ep.metadata["collided"] and ep.metadata["collision_object_id"] == 12
    assert ep.truth["collision.collided"][-1] and not ep.truth["collision.collided"][:-1].any()
    assert ep.positions_xyz[-1, 0] + front >= 2.9 > ep.positions_xyz[-2, 0] + front
    # drive past the wall's end with 1 cm to spare: no collision
    side = Box((2.0, 0.5 + fp.width / 2 + 0.01, 0.5), (1.0, 1.0, 1.0), object_id=13)
    ep = simulate(Scene((GroundPlane(), side)), car, VehicleState(), ConstantController(CarCommand(0.0, 1.5)),
                  rate_hz=50, duration_s=4.0, seed=0)
    assert not ep.metadata["collided"]
    assert ep.truth["collision.signed_distance_m"].min() == pytest.approx(0.01, abs=1e-9)


def test_checker_reuse_and_bad_input():
    checker = CollisionChecker(Scene((Box((0, 0, 0.5), (1, 1, 1)),)), RectFootprint())
    assert checker.check(VehicleState(position=(0.0, 0.0, 0.0))).collided
    assert not checker.check(VehicleState(position=(3.0, 0.0, 0.0))).collided
    with pytest.raises(InputError):
        checker.check((0.0, 0.0))
    with pytest.raises(InputError):
        CollisionChecker(Scene(()), "car")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        RectFootprint(length=-1.0)
    with pytest.raises(ConfigError):
        RectFootprint(z_min=1.0, z_max=0.5)
    with pytest.raises(ConfigError, match="unknown config key"):
        from_mapping(CircleFootprint, {"radius": 0.2, "diameter": 0.4})
