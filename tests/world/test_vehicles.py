"""Vehicle kinematics against closed forms; limits; multirotor mission; bad input."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from focalnav.core.config import from_mapping
from focalnav.core.errors import ConfigError, FocalnavError, InputError
from focalnav.world.vehicles import (
    GRAVITY,
    AckermannCar,
    AckermannParams,
    CarCommand,
    DiffRover,
    DiffRoverParams,
    Multirotor,
    MultirotorCommand,
    MultirotorParams,
    MultirotorWaypointController,
    OffroadCar,
    TwistCommand,
    VehicleState,
    WheelCommand,
    make_vehicle,
    rectangle_waypoints,
)


def drive(vehicle, command, dt, n):
    return [vehicle.step(command, dt) for _ in range(n)]


def test_constant_steer_circle_radius_is_wheelbase_over_tan_steer():
    p = AckermannParams()
    steer, v = 0.3, 1.5
    car = AckermannCar(p)
    car.reset(VehicleState(speed=v, steering=steer))
    radius = p.wheelbase / math.tan(steer)
    states = drive(car, CarCommand(steer, v), 0.02, 400)
    xy = np.array([s.position[:2] for s in states])
    # circle centred on the rear-axle line, left of the start (heading +x, turning left)
    r = np.hypot(xy[:, 0], xy[:, 1] - radius)
    np.testing.assert_allclose(r, radius, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([s.yaw_rate for s in states], v * math.tan(steer) / p.wheelbase, rtol=1e-12)
    # after one revolution's time, back at the start
    period = 2 * math.pi * radius / v
    car.reset(VehicleState(speed=v, steering=steer))
    n = 1000
    end = drive(car, CarCommand(steer, v), period / n, n)[-1]
    np.testing.assert_allclose(end.position, (0, 0, 0), atol=1e-9)


def test_speed_lag_time_constant():
    p = AckermannParams(speed_tau=0.3)
    car = AckermannCar(p)
    car.reset(VehicleState())
    dt = 0.02
    states = drive(car, CarCommand(0.0, 2.0), dt, 100)
    t = np.array([s.t for s in states])
    np.testing.assert_allclose([s.speed for s in states], 2.0 * (1 - np.exp(-t / 0.3)), rtol=1e-12)
    # distance travelled is the integral of the lag
    expected_x = 2.0 * (t - 0.3 * (1 - np.exp(-t / 0.3)))
    np.testing.assert_allclose([s.position[0] for s in states], expected_x, rtol=1e-12)


def test_car_limits_respected():
    p = AckermannParams()
    car = AckermannCar(p)
    car.reset(VehicleState())
    dt = 0.02
    states = drive(car, CarCommand(1.2, 10.0), dt, 200)
    steer = np.array([0.0] + [s.steering for s in states])
    assert np.all(np.abs(np.diff(steer)) <= p.steer_rate * dt + 1e-12)
    assert steer.max() == pytest.approx(p.max_steer)
    assert max(s.speed for s in states) <= p.max_speed
    assert states[-1].speed == pytest.approx(p.max_speed, rel=1e-4)
    rev = drive(car, CarCommand(0.0, -5.0), dt, 300)
    assert min(s.speed for s in rev) >= -p.max_reverse_speed
    assert rev[-1].speed == pytest.approx(-p.max_reverse_speed, rel=1e-4)


def test_car_acceleration_and_body2world():
    car = AckermannCar()
    car.reset(VehicleState(speed=1.0, steering=0.2, yaw=0.5))
    s = car.step(CarCommand(0.2, 1.0), 0.02)
    # steady turn: centripetal acceleration v^2 kappa to the left of the heading
    left = np.array([-math.sin(s.yaw), math.cos(s.yaw), 0.0])
    np.testing.assert_allclose(s.acceleration_world, left * s.speed * s.yaw_rate, atol=1e-12)
    np.testing.assert_allclose(s.body2world.apply([1.0, 0.0, 0.0]) - s.position_xyz,
                               [math.cos(s.yaw), math.sin(s.yaw), 0.0], atol=1e-12)
    np.testing.assert_allclose(s.velocity_world, s.speed * np.array([math.cos(s.yaw), math.sin(s.yaw), 0]))


def test_diff_rover_twist_and_wheel_limits():
    p = DiffRoverParams()
    rover = DiffRover(p)
    rover.reset(VehicleState(speed=0.7, yaw_rate=0.5))
    states = drive(rover, TwistCommand(0.7, 0.5), 0.02, 300)
    radius = 0.7 / 0.5
    xy = np.array([s.position[:2] for s in states])
    np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1] - radius), radius, rtol=1e-12)
    rover.reset(VehicleState())
    states = drive(rover, WheelCommand(3.0, 1.5), 0.02, 200)
    left, right = rover.wheel_speeds
    assert max(abs(left), abs(right)) <= p.max_wheel_speed + 1e-12
    assert right / left == pytest.approx(0.5, rel=1e-6)  # scaled together: curvature kept
    assert states[-1].yaw_rate == pytest.approx((right - left) / p.track_width)


def test_offroad_roughness_seeded_and_bounded():
    def run(seed):
        car = OffroadCar()
        car.reset(VehicleState(), seed=seed)
        return drive(car, CarCommand(0.1, 3.0), 1 / 15, 600)

    a, b, c = run(1), run(1), run(2)
    pitch_a = np.array([s.pitch for s in a])
    assert np.array_equal(pitch_a, [s.pitch for s in b])
    assert not np.array_equal(pitch_a, [s.pitch for s in c])
    std = OffroadCar().params.roughness_pitch
    assert 0.5 * std < pitch_a[100:].std() < 1.5 * std
    # standing still: no shaking
    car = OffroadCar()
    car.reset(VehicleState(position=(0, 0, 0.1)), seed=3)
    still = drive(car, CarCommand(0.0, 0.0), 0.1, 10)
    assert all(s.pitch == 0 and s.roll == 0 and s.position[2] == 0.1 for s in still)


def test_multirotor_rectangle_mission():
    corners = rectangle_waypoints(12.0, 6.0, 5.0)
    ctrl = MultirotorWaypointController(corners, speed=3.0)
    quad = Multirotor()
    state = quad.reset(VehicleState(position=(0.0, 0.0, 5.0)))
    dt = 1 / 50
    states = [state]
    for k in range(50 * 60):
        state = quad.step(ctrl(k * dt, state), dt)
        states.append(state)
        if ctrl.done:
            break
    assert ctrl.done
    pos = np.array([s.position for s in states])
    for c in corners:
        assert np.min(np.linalg.norm(pos - c, axis=1)) < ctrl.acceptance_radius
    speeds = np.array([np.linalg.norm(s.velocity_world[:2]) for s in states])
    assert 2.8 < speeds.max() <= 3.0 + 0.05
    np.testing.assert_allclose(pos[:, 2], 5.0, atol=0.05)
    # yaw on each leg's middle: the leg's heading, turning +90 deg at each corner
    headings = []
    for a, b in itertools.pairwise(corners):
        mid = (a + b) / 2
        k = int(np.argmin(np.linalg.norm(pos - mid, axis=1)))
        headings.append(states[k].yaw)
    turns = np.rad2deg(np.diff(np.unwrap(headings)))
    np.testing.assert_allclose(turns, 90.0, atol=3.0)
    assert len(ctrl.reached_times) == len(corners)


def test_multirotor_roll_pitch_sign_convention():
    quad = Multirotor()
    quad.reset(VehicleState(position=(0, 0, 5), yaw=0.0))
    s = drive(quad, MultirotorCommand(vx=3.0), 0.01, 20)[-1]
    assert s.pitch > 0.05  # nose down to accelerate forward
    assert abs(s.roll) < 1e-9
    thrust = s.rotation[:, 2]  # body z in the world: tilted toward the acceleration
    assert thrust[0] > 0
    assert s.pitch == pytest.approx(math.atan(s.acceleration_world[0] / GRAVITY), abs=1e-9)
    quad.reset(VehicleState(position=(0, 0, 5), yaw=0.0))
    s = drive(quad, MultirotorCommand(vy=3.0), 0.01, 20)[-1]
    assert s.roll < -0.05  # left acceleration: roll left (negative about +x)
    assert s.rotation[1, 2] > 0
    # the same in a yawed heading: pitch follows the body-forward acceleration
    quad.reset(VehicleState(position=(0, 0, 5), yaw=math.pi / 2))
    s = drive(quad, MultirotorCommand(vy=3.0), 0.01, 20)[-1]
    assert s.pitch > 0.05 and abs(s.roll) < 1e-6
    # gyro rates: pitching up over the run shows as +q
    quad.reset(VehicleState(position=(0, 0, 5)))
    s1 = quad.step(MultirotorCommand(vx=3.0), 0.01)
    assert s1.angular_velocity_body[1] > 0


def test_multirotor_gusts_seeded():
    def run(seed):
        quad = Multirotor(MultirotorParams(gust_accel_std=1.0))
        quad.reset(VehicleState(position=(0, 0, 5)), seed=seed)
        return np.array([s.position for s in drive(quad, MultirotorCommand(), 0.01, 300)])

    a, b, c = run(4), run(4), run(5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.abs(a[:, :2]).max() > 1e-3  # pushed around
    calm = Multirotor()
    calm.reset(VehicleState(position=(0, 0, 5)), seed=4)
    assert drive(calm, MultirotorCommand(), 0.01, 50)[-1].position == (0.0, 0.0, 5.0)


def test_bad_commands_and_params():
    with pytest.raises(InputError):
        CarCommand(float("nan"), 1.0)
    with pytest.raises(InputError):
        MultirotorCommand(vx=float("inf"))
    with pytest.raises(InputError):
        TwistCommand("fast", 0.0)  # type: ignore[arg-type]
    car = AckermannCar()
    car.reset(VehicleState())
    with pytest.raises(InputError, match="CarCommand"):
        car.step(TwistCommand(1.0, 0.0), 0.02)
    with pytest.raises(InputError, match="dt"):
        car.step(CarCommand(0.0, 1.0), 0.0)
    with pytest.raises(InputError):
        VehicleState(position=(0.0, float("nan"), 0.0))
    with pytest.raises(InputError):
        VehicleState(position=(0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="max_speed"):
        AckermannCar(AckermannParams(max_speed=-1.0))
    with pytest.raises(ConfigError, match="unknown config key wheelbse"):
        from_mapping(AckermannParams, {"wheelbse": 0.3})
    with pytest.raises(ConfigError, match="max_steer"):
        from_mapping(AckermannParams, {"max_steer": 2.0})
    with pytest.raises(ConfigError, match="unknown vehicle"):
        make_vehicle("hovercraft")
    with pytest.raises(FocalnavError):
        make_vehicle("multirotor", gust_tau=0.0)
    with pytest.raises(ConfigError):
        MultirotorWaypointController(rectangle_waypoints(), speed=0.0)
    with pytest.raises(InputError):
        MultirotorWaypointController([[0, 0]])


def test_make_vehicle_kinds():
    for kind, cls in (("ackermann-car", AckermannCar), ("diff-rover", DiffRover),
                      ("multirotor", Multirotor), ("offroad-car", OffroadCar)):
        assert isinstance(make_vehicle(kind), cls)
    assert make_vehicle("ackermann-car", wheelbase=0.3).params.wheelbase == 0.3
