"""The proximity data set's scripted driver: collision-free seeded drives, reaction delay."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.systems.proximity.driver import DriverConfig, HumanDriver
from focalnav.world.scenarios import get_scenario
from focalnav.world.sim import simulate
from focalnav.world.vehicles import VehicleState, make_vehicle

ROOM_A = "proximity-train-room-a-v1"
ROOM_B = "proximity-train-room-b-v1"


@pytest.fixture(scope="module")
def drives() -> dict:
    """The driver alone (no rendering, no sensors): seeded 20 s runs from random headings, seeds
    0-2 in both training rooms; {(scenario, seed): (episode, driver, scene, scenario object)}.
    Shared by the tests below (each run costs ~4 ms of CPU per step)."""
    out = {}
    for scenario in (ROOM_A, ROOM_B):
        sc = get_scenario(scenario)
        for seed in range(3):
            scene = sc.scene(seed)
            vehicle = make_vehicle(sc.vehicle)
            yaw = float(np.random.default_rng(seed).uniform(-np.pi, np.pi))
            driver = HumanDriver(scene, seed=seed, params=vehicle.params)
            ep = simulate(scene, vehicle, VehicleState(position=sc.start[:3], yaw=yaw), driver,
                          rate_hz=50, duration_s=20.0, seed=seed)
            out[scenario, seed] = (ep, driver, scene, sc)
    return out


@pytest.mark.parametrize("scenario", [ROOM_A, ROOM_B])
def test_driver_avoids_collisions(scenario: str, drives: dict) -> None:
    # seeded 20 s runs from random headings
    collisions, yaw_spread = 0, []
    for seed in range(3):
        ep, driver, _, _ = drives[scenario, seed]
        collisions += bool(ep.metadata["collided"])
        speed = ep.truth["speed"][50:]
        assert 0.7 < speed.mean() < 1.9
        assert len(driver.goals) >= 3  # replanned as goals were reached
        yaw_spread.append(np.ptp(np.unwrap(ep.truth["rpy"][:, 2])))
    assert collisions == 0
    assert min(yaw_spread) > np.pi  # it turns around the room, not along one route


def test_driver_sees_obstacles_within_ir_range(drives: dict) -> None:
    # the first 10 s of each run: an obstacle within IR range (< 0.8 m along one of the three IR
    # rays: the distance the IR sensors measure, noise-free) on >= 20% of the steps
    from focalnav.systems.proximity.trial import IR_NAMES
    from focalnav.world.rangecast import RangeCaster

    fractions = []
    for ep, _, scene, sc in drives.values():
        first = np.flatnonzero(np.asarray(ep.timestamps) < 10.0)
        assert len(first) >= 499
        mounts = {m.name: m for m in sc.sensors}
        origins, dirs = [], []
        for k in first:
            body = VehicleState(position=tuple(ep.positions_xyz[k]), yaw=float(ep.truth["rpy"][k, 2])).body2world
            for n in IR_NAMES:
                ray = body.compose(mounts[n].sensor2body)
                origins.append(ray.translation)
                dirs.append(ray.rotation[:, 0])
        d = RangeCaster(scene).distances(np.array(origins), np.array(dirs), max_distance=5.0, skip_ground=True,
                                         skip_ir_dark=True).reshape(len(first), 3)
        fractions.append(float(np.mean((d < 0.8).any(axis=1))))
    assert np.mean(fractions) >= 0.2, fractions


def test_driver_reaction_delay() -> None:
    # a wall appears only to a driver with no delay within the first steps
    sc = get_scenario(ROOM_A)
    scene = sc.scene(0)
    st = VehicleState(position=(2.4, 0.0, 0.0), yaw=0.0)  # 0.5 m from the +x wall, facing it
    quick = HumanDriver(scene, seed=0, config=DriverConfig(reaction_s=0.0))
    slow = HumanDriver(scene, seed=0, config=DriverConfig(reaction_s=0.25))
    far = VehicleState(position=(-1.0, 0.0, 0.0), yaw=np.pi)
    for drv in (quick, slow):
        drv(0.0, far, {})  # first look: open space behind
    cq = quick(0.02, st, {})
    cs = slow(0.02, st, {})
    assert cq.speed < 0 or abs(cq.steer) > abs(cs.steer) or cq.speed < cs.speed


def test_near_goal_reach_radius() -> None:
    # a goal 0.4 m ahead beside an obstacle: reached (replanned) under the default 0.6 m radius,
    # kept under near_goal_reached_m = 0.15 until the car is that close
    sc = get_scenario(ROOM_A)
    scene = sc.scene(0)
    state = VehicleState(position=sc.start[:3], yaw=0.0)
    goal = np.array(state.position[:2]) + np.array([0.4, 0.0])
    kept = {}
    for name, cfg in {"default": DriverConfig(), "near": DriverConfig(near_goal_reached_m=0.15)}.items():
        driver = HumanDriver(scene, seed=0, config=cfg, params=make_vehicle(sc.vehicle).params)
        driver._goal, driver._goal_t, driver._goal_near = goal.copy(), 0.0, True
        driver(0.0, state)
        kept[name] = bool(np.array_equal(driver._goal, goal))
    assert kept == {"default": False, "near": True}
    # a goal in open space keeps the default radius whatever near_goal_reached_m says
    driver = HumanDriver(scene, seed=0, config=DriverConfig(near_goal_reached_m=0.15),
                         params=make_vehicle(sc.vehicle).params)
    driver._goal, driver._goal_t, driver._goal_near = goal.copy(), 0.0, False
    driver(0.0, state)
    assert not np.array_equal(driver._goal, goal)
    with pytest.raises(Exception, match="invalid DriverConfig"):
        DriverConfig(near_goal_reached_m=0.0)
