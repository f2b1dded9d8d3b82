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


@pytest.mark.parametrize("scenario", [ROOM_A, ROOM_B])
def test_driver_avoids_collisions(scenario: str) -> None:
    # the driver alone (no rendering): seeded 20 s runs from random headings
    sc = get_scenario(scenario)
    collisions, yaw_spread = 0, []
    for seed in range(3):
        scene = sc.scene(seed)
        vehicle = make_vehicle(sc.vehicle)
        yaw = float(np.random.default_rng(seed).uniform(-np.pi, np.pi))
        driver = HumanDriver(scene, seed=seed, params=vehicle.params)
        ep = simulate(scene, vehicle, VehicleState(position=sc.start[:3], yaw=yaw), driver,
                      rate_hz=50, duration_s=20.0, seed=seed)
        collisions += bool(ep.metadata["collided"])
        speed = ep.truth["speed"][50:]
        assert 0.7 < speed.mean() < 1.9
        assert len(driver.goals) >= 3  # replanned as goals were reached
        yaw_spread.append(np.ptp(np.unwrap(ep.truth["rpy"][:, 2])))
    assert collisions == 0
    assert min(yaw_spread) > np.pi  # it turns around the room, not along one route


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
