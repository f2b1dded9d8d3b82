from __future__ import annotations

import re

import numpy as np
import pytest

from focalnav.core.errors import ConfigError
from focalnav.experiments.registry import ID_PATTERN
from focalnav.world.raycast import raycast
from focalnav.world.scenarios import SCENARIOS, get_scenario, list_scenarios, route_poses
from focalnav.world.scene import Box

PAPERS = {"proximity-estimation-on-sensor-features", "laser-pointer-monocular-navigation",
          "ppa-visual-odometry-uas", "predicting-vo-failure-offroad", "nn-stereo-obstacle-detection"}


def test_every_paper_has_a_scenario_and_ids_are_versioned() -> None:
    assert {s.paper for s in list_scenarios()} == PAPERS
    for s in list_scenarios():
        assert re.match(ID_PATTERN, s.id), s.id
    assert [s.id for s in list_scenarios()] == sorted(SCENARIOS)


@pytest.mark.parametrize("scenario_id", sorted(SCENARIOS))
def test_scenes_are_seeded_and_deterministic(scenario_id: str) -> None:
    s = get_scenario(scenario_id)
    assert s.scene(3) == s.scene(3)
    assert s.scene(0).ground is not None
    # the start is free: nothing within 0.25 m around the vehicle at its height
    x, y, z, _ = s.start
    angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    hits = raycast(s.scene(0), np.tile([x, y, z + 0.1], (16, 1)), dirs)
    assert hits.distance.min() > 0.25


def test_seeds_change_room_layouts() -> None:
    s = get_scenario("proximity-train-room-a-v1")
    assert s.scene(0) != s.scene(1)


def test_paper_specifics() -> None:
    test_room = get_scenario("proximity-test-room-v1").scene(0)
    dark = [p for p in test_room.primitives if p.material.ir_dark]
    assert len(dark) == 1 and isinstance(dark[0], Box)
    irs = [m for m in get_scenario("proximity-train-room-a-v1").sensors if m.kind == "ir"]
    assert sorted(round(np.degrees(m.sensor2body.rpy[2])) for m in irs) == [-30, 0, 30]
    rect = get_scenario("odometry-rectangle-v1")
    assert rect.route_length_m == pytest.approx(150.0)
    assert rect.speed_mps == 3.0 and rect.rate_hz == 200.0
    assert all(w[2] == 5.0 for w in rect.waypoints)
    assert get_scenario("odometry-complex-v1").route_length_m == pytest.approx(790, rel=0.02)
    assert get_scenario("vofail-offroad-v1").rate_hz == 15.0
    assert get_scenario("stereo-road-v1").cameras[0].baseline_m == 0.3
    assert len(get_scenario("laser-course-v1").lasers) == 2
    dark_course = get_scenario("laser-course-dark-v1").scene(0).lighting.brightness
    assert dark_course < get_scenario("laser-course-v1").scene(0).lighting.brightness


def test_moving_obstacles_move_and_grass_sways() -> None:
    road = get_scenario("stereo-road-v1")
    first = road.moving[0]
    assert first.at(0.0).center == first.at(first.t_start).center
    assert first.at(first.t_end).center != first.at(first.t_start).center
    assert first.at(first.t_end + 5).center == first.at(first.t_end).center
    assert len(road.scene(0, 3.0).primitives) == len(road.scene(0).primitives)
    tuft = get_scenario("vofail-offroad-v1").moving[0]
    xs = {round(tuft.at(t).center[0], 6) for t in np.linspace(0, 2, 9)}
    assert len(xs) > 3


def test_route_poses_follow_the_legs() -> None:
    rect = get_scenario("odometry-rectangle-v1")
    poses = route_poses(rect, np.array([0.0, 10.0, 20.0, 1000.0]))
    np.testing.assert_allclose(poses[1].translation, [30.0, 0.0, 5.0])
    np.testing.assert_allclose(poses[2].translation, [50.0, 10.0, 5.0])
    assert poses[2].rpy[2] == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(poses[3].translation, [0.0, 0.0, 5.0])  # the end of the path
    loop = get_scenario("proximity-train-room-a-v1")
    length = loop.route_length_m
    a, b = route_poses(loop, np.array([1.0, 1.0 + length / loop.speed_mps]))
    np.testing.assert_allclose(a.translation, b.translation, atol=1e-9)


def test_unknown_scenario() -> None:
    with pytest.raises(ConfigError, match="unknown scenario 'nope-v1' \\(known: laser-course-dark-v1"):
        get_scenario("nope-v1")


# the test room's route runs straight at the container on purpose: the vehicles must avoid it
ROUTED = [s.id for s in list_scenarios() if s.vehicle != "multirotor" and not s.id.startswith("proximity-test-room-")]


@pytest.mark.parametrize("scenario_id", ROUTED)
@pytest.mark.parametrize("seed", [0, 1])
def test_scripted_routes_are_collision_free(scenario_id: str, seed: int) -> None:
    from focalnav.world.collision import CollisionChecker
    from focalnav.world.vehicles import make_vehicle

    s = get_scenario(scenario_id)
    travel = s.route_length_m / s.speed_mps
    times = np.linspace(0, min(travel, s.duration_s), 120)
    footprint = make_vehicle(s.vehicle).footprint
    static = CollisionChecker(s.scene(seed), footprint) if not s.moving else None
    for t, pose in zip(times, route_poses(s, times), strict=True):
        checker = static or CollisionChecker(s.scene(seed, float(t)), footprint)
        result = checker.check(pose)
        assert not result.collided, (scenario_id, seed, float(t), result)


def test_test_room_route_meets_the_container() -> None:
    from focalnav.world.collision import CollisionChecker
    from focalnav.world.vehicles import make_vehicle

    s = get_scenario("proximity-test-room-v1")
    checker = CollisionChecker(s.scene(0), make_vehicle(s.vehicle).footprint)
    hits = [checker.check(p) for p in route_poses(s, np.linspace(0, 4.5, 40))]
    assert any(h.collided and h.object_id == 40 for h in hits)


def test_road_obstacles_enter_and_leave_each_sub_region() -> None:
    from focalnav.world.preview import render_views

    s = get_scenario("stereo-road-v1")
    mount = s.cameras[0]
    times = np.arange(0.0, 16.0, 0.5)
    seen = []
    for t, pose in zip(times, route_poses(s, times), strict=True):
        ids = render_views(s, mount, pose, float(t))["stereo-left"].object_id[120:, :]
        thirds = np.array_split(ids, 3, axis=1)  # left-front, front, right-front
        seen.append([bool((part >= 400).any()) for part in thirds])
    seen_arr = np.array(seen)
    assert seen_arr.any(axis=0).all(), "an obstacle enters every sub-region"
    assert (~seen_arr).any(axis=0).all(), "and every sub-region is clear at times"
