"""The simulation loop: determinism, per-sensor seeding, frames, controllers, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.world.episode import load_episode, save_episode
from focalnav.world.scene import Box, GroundPlane, Scene
from focalnav.world.sensors import (
    GPS,
    IMU,
    GPSConfig,
    IRProximity,
    IRProximityConfig,
    MotionCapture,
    Sonar,
)
from focalnav.world.sim import CarWaypointController, ConstantController, sensor_rng, simulate
from focalnav.world.vehicles import (
    AckermannCar,
    CarCommand,
    DiffRover,
    Multirotor,
    MultirotorParams,
    MultirotorWaypointController,
    OffroadCar,
    VehicleState,
    rectangle_waypoints,
)


def room():
    return Scene((GroundPlane(), Box((3.0, 0.0, 0.5), (0.2, 6.0, 1.0), object_id=5),
                  Box((0.0, 2.5, 0.5), (8.0, 0.2, 1.0), object_id=6)), name="test-room")


def car_sensors():
    out = {f"ir-{n}": IRProximity(IRProximityConfig(mount_rpy_deg=(0, 0, a))) for n, a in
           (("left", 30), ("centre", 0), ("right", -30))}
    out.update(imu=IMU(), gps=GPS(), mocap=MotionCapture(), sonar=Sonar())
    return out


def run(seed=0, sensors=None, **kw):
    return simulate(room(), AckermannCar(), VehicleState(), ConstantController(CarCommand(0.3, 1.2)),
                    rate_hz=50, duration_s=3.0, sensors=car_sensors() if sensors is None else sensors,
                    seed=seed, **kw)


def test_same_seed_same_episode_bit_for_bit(tmp_path):
    a, b = run(7), run(7)
    assert a.equals(b)
    assert len(a) == 151 and a.timestamps[-1] == pytest.approx(3.0)
    c = run(8)
    assert not a.equals(c)
    np.testing.assert_array_equal(a.positions_xyz, c.positions_xyz)  # the car has no randomness
    for key in ("ir-centre.voltage_v", "imu.gyro_body", "gps.position_xyz", "mocap.position_xyz"):
        assert not np.array_equal(a.readings[key], c.readings[key])
    np.testing.assert_array_equal(a.readings["ir-centre.true_distance_m"], c.readings["ir-centre.true_distance_m"])
    assert load_episode(save_episode(tmp_path / "a.npz", a)).equals(a)


def test_adding_a_sensor_keeps_the_others_noise():
    base = car_sensors()
    a = run(3, sensors=base)
    more = {"extra": IMU(), **car_sensors(), "gps2": GPS()}  # new ones before and after
    b = run(3, sensors=more)
    for key, arr in a.readings.items():
        np.testing.assert_array_equal(b.readings[key], arr)
    assert sensor_rng(3, "imu").random() == sensor_rng(3, "imu").random()
    assert sensor_rng(3, "imu").random() != sensor_rng(3, "extra").random()


def test_recorded_fields_and_rates():
    ep = run(0)
    n = len(ep)
    assert ep.readings["imu.gyro_body"].shape == (n, 3)
    assert ep.readings["gps.fresh"].dtype == bool and ep.readings["gps.fresh"].sum() == 16  # 5 Hz, 3 s
    assert ep.truth["rpy"].shape == (n, 3) and ep.truth["collision.collided"].dtype == bool
    assert np.isnan(ep.truth["command.steer"][-1]) and ep.truth["command.steer"][0] == 0.3
    # the applied steering approaches the command at the servo rate
    assert ep.truth["steering"][-1] == pytest.approx(0.3)
    # quaternions and positions agree with the recorded yaw
    yaw = ep.truth["rpy"][:, 2]
    np.testing.assert_allclose(ep.quat_wxyz[:, 0], np.cos(yaw / 2), atol=1e-12)
    np.testing.assert_allclose(ep.quat_wxyz[:, 3], np.sin(yaw / 2), atol=1e-12)
    meta = ep.metadata
    assert meta["scenario"] == "test-room" and meta["seed"] == 0 and meta["rate_hz"] == 50.0
    assert meta["sensors"]["ir-left"]["config"]["mount_rpy_deg"] == [0, 0, 30]
    assert meta["vehicle_params"]["type"] == "AckermannParams"


def test_frames_every_k_steps():
    calls = []

    def frame_fn(t, state):
        calls.append(t)
        return {"ppa": np.full((4, 5), state.position[0], np.float32),
                "rgb": np.zeros((4, 5, 3), np.uint8)}

    ep = run(0, sensors={}, frame_fn=frame_fn, frame_every=10)
    assert len(calls) == 16 and ep.frames["ppa"].shape == (16, 4, 5) and ep.frames["rgb"].shape == (16, 4, 5, 3)
    np.testing.assert_array_equal(ep.frame_timestamps, ep.timestamps[::10])
    np.testing.assert_allclose(ep.frames["ppa"][:, 0, 0], ep.positions_xyz[::10, 0].astype(np.float32))


def test_stop_on_collision_or_continue():
    crash = simulate(room(), AckermannCar(), VehicleState(), ConstantController(CarCommand(0.0, 2.0)),
                     rate_hz=50, duration_s=5.0, seed=0)
    assert crash.metadata["stopped_on_collision"] and crash.metadata["collision_object_id"] == 5
    assert len(crash) < 251 and crash.truth["collision.collided"][-1]
    go_on = simulate(room(), AckermannCar(), VehicleState(), ConstantController(CarCommand(0.0, 2.0)),
                     rate_hz=50, duration_s=5.0, seed=0, stop_on_collision=False)
    assert len(go_on) == 251 and go_on.metadata["collided"] and not go_on.metadata["stopped_on_collision"]
    off = simulate(room(), AckermannCar(), VehicleState(), ConstantController(CarCommand(0.0, 2.0)),
                   rate_hz=50, duration_s=5.0, seed=0, footprint=None)
    assert len(off) == 251 and "collision.collided" not in off.truth and not off.metadata["collided"]


def test_car_waypoint_controller_follows_a_route():
    route = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.5), (0.0, 1.5)]
    ctrl = CarWaypointController(route, speed=1.0, lookahead=0.4)
    ep = simulate(Scene((GroundPlane(),)), AckermannCar(), VehicleState(), ctrl, rate_hz=50, duration_s=12.0)
    assert ctrl.done
    dist_to_goal = np.linalg.norm(ep.positions_xyz[:, :2] - route[-1], axis=1)
    assert dist_to_goal.min() < 0.2
    for corner in route[1:3]:  # passes near the corners (pure pursuit cuts them a little)
        assert np.linalg.norm(ep.positions_xyz[:, :2] - corner, axis=1).min() < 0.35
    rover_ctrl = CarWaypointController(route, speed=0.7, lookahead=0.4, rover=True)
    ep = simulate(Scene((GroundPlane(),)), DiffRover(), VehicleState(), rover_ctrl, rate_hz=50, duration_s=15.0)
    assert rover_ctrl.done and np.linalg.norm(ep.positions_xyz[-1, :2] - route[-1]) < 0.3


def test_multirotor_mission_with_gusts_is_seeded():
    wps = rectangle_waypoints(8.0, 4.0, 5.0)

    def fly(seed):
        return simulate(Scene((GroundPlane(),)), Multirotor(MultirotorParams(gust_accel_std=0.5)),
                        VehicleState(position=(0, 0, 5)), MultirotorWaypointController(wps),
                        rate_hz=200, duration_s=4.0, seed=seed,
                        sensors={"imu": IMU(), "gps": GPS(GPSConfig.rtk())})

    a, b, c = fly(1), fly(1), fly(2)
    assert a.equals(b) and not np.array_equal(a.positions_xyz, c.positions_xyz)
    assert a.readings["gps.fresh"].sum() == 41  # 10 Hz RTK over 4 s
    assert a.metadata["collided"] is False
    assert np.all(np.abs(a.truth["rpy"][:, :2]) < math.radians(30))


def test_offroad_at_15_hz():
    ep = simulate(Scene((GroundPlane(),)), OffroadCar(), VehicleState(), ConstantController(CarCommand(0.05, 2.0)),
                  rate_hz=15, duration_s=10.0, seed=5, sensors={"gps": GPS(GPSConfig.rtk()), "imu": IMU()})
    assert len(ep) == 151 and np.std(ep.truth["rpy"][50:, 1]) > 0.005


def test_bad_input():
    car, s0, ctrl = AckermannCar(), VehicleState(), ConstantController(CarCommand(0.0, 1.0))
    for kw, match in (({"rate_hz": 0}, "rate_hz"), ({"rate_hz": float("nan")}, "rate_hz"),
                      ({"duration_s": -1}, "duration_s"), ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
                      ({"frame_every": 0}, "frame_every"), ({"footprint": "box"}, "footprint"),
                      ({"sensors": {"a.b": IMU()}}, "sensor names"), ({"sensors": {"x": 3}}, "read")):
        args = {"rate_hz": 50, "duration_s": 1.0, **kw}
        with pytest.raises(InputError, match=match):
            simulate(room(), car, s0, ctrl, **args)
    with pytest.raises(InputError, match="initial_state"):
        simulate(room(), car, (0, 0, 0), ctrl, rate_hz=50, duration_s=1.0)
    with pytest.raises(InputError, match="CarCommand"):
        simulate(room(), car, s0, lambda t, s, r: "left", rate_hz=50, duration_s=1.0)
    with pytest.raises(InputError):
        simulate(room(), car, s0, lambda t, s, r: CarCommand(float("nan"), 1.0), rate_hz=50, duration_s=1.0)
    with pytest.raises(InputError, match="frame_fn"):
        simulate(room(), car, s0, ctrl, rate_hz=50, duration_s=1.0, frame_fn=lambda t, s: np.zeros((2, 2)))
    with pytest.raises(InputError, match="waypoints"):
        CarWaypointController([[0.0, float("nan")]])


def test_moving_obstacle_scene():
    def scene_at(t):  # a wall sliding toward the standing car at 1 m/s
        return Scene((GroundPlane(), Box((3.0 - t, 0.0, 0.5), (0.2, 4.0, 1.0), object_id=21)))

    sensors = {"ir": IRProximity(IRProximityConfig(noise_v=0.0))}
    ep = simulate(scene_at, AckermannCar(), VehicleState(), ConstantController(CarCommand(0.0, 0.0)),
                  rate_hz=50, duration_s=5.0, sensors=sensors)
    true_d = ep.readings["ir.true_distance_m"]
    assert np.isinf(true_d[0])  # beyond the IR cutoff at first
    np.testing.assert_allclose(true_d[70:100], 3.0 - ep.timestamps[70:100] - 0.1 - 0.2, atol=1e-9)
    assert ep.metadata["collided"] and ep.metadata["collision_object_id"] == 21
    front = 0.43 - 0.08
    assert ep.timestamps[-1] == pytest.approx(3.0 - 0.1 - front, abs=0.021)
    with pytest.raises(InputError, match="scene"):
        simulate(lambda t: None, AckermannCar(), VehicleState(), ConstantController(CarCommand()),
                 rate_hz=50, duration_s=1.0)
