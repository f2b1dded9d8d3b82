"""Sensor models: noise statistics over many draws, range limits, IR-dark surfaces, rates, bias."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.config import from_mapping
from focalnav.core.errors import ConfigError, FocalnavError, InputError
from focalnav.core.geometry import Pose, matrix_from_quat_wxyz
from focalnav.world.scene import Box, Cylinder, GroundPlane, Material, Scene
from focalnav.world.sensors import (
    GPS,
    IMU,
    GPSConfig,
    IMUConfig,
    IRProximity,
    IRProximityConfig,
    LaserRangefinder,
    LaserRangefinderConfig,
    MotionCapture,
    Sonar,
    SonarConfig,
    make_sensor,
)
from focalnav.world.vehicles import GRAVITY, VehicleState

N = 2000


def mean_ok(samples, expected, std, k=4.0):
    """Sample mean within k standard errors of ``expected``."""
    return abs(np.mean(samples) - expected) <= k * std / math.sqrt(len(samples))


def std_ok(samples, expected, k=4.0):
    """Sample std within k standard errors (sigma / sqrt(2 n)) of ``expected``."""
    return abs(np.std(samples, ddof=1) - expected) <= k * expected / math.sqrt(2 * len(samples))


def wall_scene(distance, *, ir_dark=False, x0=0.2):
    """A wall whose face is ``distance`` m in front of the default IR mount (x = 0.2)."""
    box = Box((x0 + distance + 0.05, 0.0, 0.5), (0.1, 3.0, 1.0),
              material=Material(ir_dark=ir_dark), object_id=7)
    return Scene((GroundPlane(), box))


def read_many(sensor, scene, state, n=N, seed=0):
    rng = np.random.default_rng(seed)
    sensor.reset(rng)
    return [sensor.read(scene, state, rng) for _ in range(n)]


def test_ir_noise_statistics_and_curve():
    cfg = IRProximityConfig()
    for d in (0.15, 0.4, 0.7):
        readings = read_many(IRProximity(cfg), wall_scene(d), VehicleState())
        v = np.array([r.voltage_v for r in readings])
        assert readings[0].true_distance_m == pytest.approx(d)
        assert all(r.in_range for r in readings)
        assert mean_ok(v, cfg.voltage(d), cfg.noise_v)
        assert std_ok(v, cfg.noise_v)
        dist = np.array([r.distance_m for r in readings])
        assert abs(np.median(dist) - d) < 0.01 * (1 + 10 * d)  # the inverse curve is unbiased at the median
    # datasheet-like values of the voltage curve
    assert cfg.voltage(0.10) == pytest.approx(2.3, abs=0.05)
    assert cfg.voltage(0.80) == pytest.approx(0.40, abs=0.03)
    assert cfg.distance(cfg.voltage(0.33)) == pytest.approx(0.33)


def test_ir_range_limits_saturate():
    cfg = IRProximityConfig()
    far = read_many(IRProximity(cfg), wall_scene(1.2), VehicleState(), n=500)
    assert all(r.distance_m == cfg.max_range_m and not r.in_range for r in far)
    assert np.mean([r.voltage_v for r in far]) == pytest.approx(cfg.voltage(1.2), abs=0.005)
    near = read_many(IRProximity(cfg), wall_scene(0.04), VehicleState(), n=500)
    v = np.array([r.voltage_v for r in near])
    assert mean_ok(v, cfg.voltage(cfg.min_range_m), cfg.noise_v)
    assert all(cfg.min_range_m <= r.distance_m < 0.12 and not r.in_range for r in near)
    nothing = read_many(IRProximity(cfg), Scene((GroundPlane(),)), VehicleState(), n=500)
    assert all(r.distance_m == cfg.max_range_m and math.isinf(r.true_distance_m) for r in nothing)
    assert mean_ok([r.voltage_v for r in nothing], cfg.c, cfg.noise_v)
    clean = IRProximity(IRProximityConfig(noise_v=0.0))
    assert clean.read(wall_scene(0.5), VehicleState()).distance_m == pytest.approx(0.5)


def test_ir_dark_surface_unseen_normal_box_seen():
    ir = IRProximity(IRProximityConfig(noise_v=0.0))
    seen = ir.read(wall_scene(0.3), VehicleState())
    assert seen.in_range and seen.distance_m == pytest.approx(0.3)
    unseen = ir.read(wall_scene(0.3, ir_dark=True), VehicleState())
    assert not unseen.in_range and math.isinf(unseen.true_distance_m)
    assert unseen.distance_m == ir.config.max_range_m
    # an IR-dark container in front of a visible wall: the sensor sees the wall behind it
    wall = Box((0.2 + 0.6 + 0.05, 0.0, 0.5), (0.1, 3.0, 1.0), object_id=8)
    container = Box((0.2 + 0.3 + 0.1, 0.0, 0.2), (0.2, 0.3, 0.4), material=Material(ir_dark=True), object_id=40)
    through = ir.read(Scene((GroundPlane(), wall, container)), VehicleState())
    assert through.true_distance_m == pytest.approx(0.6)


def test_ir_mount_angles_follow_body_pose():
    # a pole at +30 deg (left) from a sensor at the body origin; vehicle yawed by 90 deg
    yaw = math.pi / 2
    r = 0.4
    bearing = yaw + math.radians(30)
    pole = Cylinder((r * math.cos(bearing), r * math.sin(bearing)), 0.05, 0.0, 1.0)
    scene = Scene((pole,))
    state = VehicleState(yaw=yaw)
    left = IRProximity(IRProximityConfig(mount_xyz=(0, 0, 0.08), mount_rpy_deg=(0, 0, 30), noise_v=0.0))
    right = IRProximity(IRProximityConfig(mount_xyz=(0, 0, 0.08), mount_rpy_deg=(0, 0, -30), noise_v=0.0))
    assert left.read(scene, state).true_distance_m == pytest.approx(r - 0.05)
    assert math.isinf(right.read(scene, state).true_distance_m)
    # the same mount given as a Pose (as scenarios.SensorMount does)
    posed = IRProximity(IRProximityConfig(noise_v=0.0), sensor2body=Pose.from_xyz_rpy(0, 0, 0.08, yaw=math.radians(30)))
    assert posed.read(scene, state).true_distance_m == pytest.approx(r - 0.05)


def test_imu_noise_bias_and_specific_force():
    cfg = IMUConfig()
    imu = IMU(cfg)
    state = VehicleState(angular_velocity_body=(0.1, -0.2, 0.3), roll=0.1, pitch=-0.05, yaw=1.0)
    readings = read_many(imu, None, state)
    gyro = np.array([r.gyro_body for r in readings])
    accel = np.array([r.accel_body for r in readings])
    rpy = np.array([r.rpy for r in readings])
    bias = imu.gyro_bias
    for axis in range(3):
        assert mean_ok(gyro[:, axis], state.angular_velocity_body[axis] + bias[axis], cfg.gyro_noise)
        assert std_ok(gyro[:, axis], cfg.gyro_noise)
        assert std_ok(accel[:, axis], cfg.accel_noise)
    expected = state.rotation.T @ np.array([0.0, 0.0, GRAVITY]) + imu.accel_bias
    for axis in range(3):
        assert mean_ok(accel[:, axis], expected[axis], cfg.accel_noise)
    assert std_ok(rpy[:, 0], math.radians(cfg.attitude_noise_deg))
    assert std_ok(rpy[:, 2], math.radians(cfg.yaw_noise_deg))
    assert mean_ok(rpy[:, 1], state.pitch, math.radians(cfg.attitude_noise_deg))
    # the bias is constant within an episode and distributed N(0, bias std) across episodes
    biases = []
    for seed in range(600):
        imu.reset(np.random.default_rng(seed))
        biases.append(imu.gyro_bias.copy())
    biases = np.array(biases)
    assert std_ok(biases[:, 0], cfg.gyro_bias_std) and mean_ok(biases[:, 1], 0.0, cfg.gyro_bias_std)
    # at rest on level ground the accelerometer reads +g on body z
    level = IMU(IMUConfig(accel_noise=0.0, accel_bias_std=0.0))
    level.reset(1)
    np.testing.assert_allclose(level.read(None, VehicleState(), 0).accel_body, [0, 0, GRAVITY])


def test_laser_rangefinder_height_noise_and_limits():
    cfg = LaserRangefinderConfig()
    lrf = LaserRangefinder(cfg)
    scene = Scene((GroundPlane(),))
    state = VehicleState(position=(3.0, -2.0, 5.0))
    r = np.array([x.range_m for x in read_many(lrf, scene, state)])
    assert mean_ok(r, 5.0 - 0.05, cfg.noise_m) and std_ok(r, cfg.noise_m)
    clean = LaserRangefinder(LaserRangefinderConfig(noise_m=0.0))
    tilted = clean.read(scene, VehicleState(position=(0, 0, 5.0), roll=0.2))
    assert tilted.range_m == pytest.approx((5.0 - 0.05 * math.cos(0.2)) / math.cos(0.2))
    high = clean.read(scene, VehicleState(position=(0, 0, 60.0)))
    assert high.range_m == cfg.max_range_m and not high.valid
    box = Box((0.0, 0.0, 0.5), (2.0, 2.0, 1.0))  # a 1 m crate below
    assert clean.read(Scene((GroundPlane(), box)), state.replace(position=(0, 0, 5.0))).range_m == pytest.approx(3.95)


def test_gps_rate_and_noise():
    cfg = GPSConfig(rate_hz=5.0)
    gps = GPS(cfg)
    gps.reset(0)
    rng = np.random.default_rng(1)
    rate = 50
    reads = [gps.read(None, VehicleState(t=k / rate), rng) for k in range(rate * 10 + 1)]
    fresh = np.array([r.fresh for r in reads])
    assert fresh.sum() == 51 and fresh[::10].all()
    assert all(np.array_equal(reads[k].position_xyz, reads[k - (k % 10)].position_xyz) for k in range(len(reads)))
    # noise statistics over many fixes (one fix per read at a high rate)
    for config, h_std in ((GPSConfig(rate_hz=100.0), 2.0), (GPSConfig.rtk(rate_hz=100.0), 0.3)):
        gps = GPS(config, sensor2body=Pose.from_xyz_rpy(0.0, 0.0, 0.5))
        gps.reset(0)
        pos = np.array([gps.read(None, VehicleState(t=k / 100, position=(10.0, 20.0, 1.0)), rng).position_xyz
                        for k in range(N)])
        assert mean_ok(pos[:, 0], 10.0, h_std) and mean_ok(pos[:, 2], 1.5, config.vertical_std_m)
        assert std_ok(pos[:, 1], h_std) and std_ok(pos[:, 2], config.vertical_std_m)
    # Gauss-Markov error: lag-1 correlation exp(-dt / tau)
    gps = GPS(GPSConfig(rate_hz=10.0, correlation_time_s=2.0))
    gps.reset(0)
    x = np.array([gps.read(None, VehicleState(t=k / 10), rng).position_xyz[0] for k in range(4000)])
    corr = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert corr == pytest.approx(math.exp(-0.1 / 2.0), abs=0.02)


def test_sonar_cone_noise_and_limits():
    cfg = SonarConfig()  # rear mount at x = -0.12, looking backwards
    wall = Box((-0.12 - 1.0 - 0.05, 0.0, 0.5), (0.1, 4.0, 1.0))
    scene = Scene((GroundPlane(), wall))
    r = np.array([x.range_m for x in read_many(Sonar(cfg), scene, VehicleState(position=(0, 0, 0)))])
    assert mean_ok(r, 1.0, cfg.noise_m) and std_ok(r, cfg.noise_m)
    clean = Sonar(SonarConfig(noise_m=0.0, mount_xyz=(0, 0, 0.1), mount_rpy_deg=(0, 0, 0)))
    assert len(clean.directions_sensor) == 1 + 2 * cfg.n_rays

    def pole_at(deg, dist=1.0):  # a 0.2 m wide post, about +-5.7 deg seen from 1 m
        a = math.radians(deg)
        return Scene((GroundPlane(), Cylinder((dist * math.cos(a), dist * math.sin(a)), 0.1, 0.0, 1.0)))

    assert clean.read(pole_at(0), VehicleState()).valid
    assert clean.read(pole_at(12), VehicleState()).valid  # inside the 15 deg cone
    assert not clean.read(pole_at(30), VehicleState()).valid  # outside it
    far = clean.read(pole_at(0, 6.0), VehicleState())
    assert far.range_m == cfg.max_range_m and not far.valid
    # the ground is ignored by default, seen when asked for
    down = SonarConfig(noise_m=0.0, mount_xyz=(0, 0, 0.1), mount_rpy_deg=(0, 30, 0))
    assert not Sonar(down).read(Scene((GroundPlane(),)), VehicleState()).valid
    with_ground = from_mapping(SonarConfig, {"noise_m": 0.0, "mount_xyz": [0, 0, 0.1],
                                             "mount_rpy_deg": [0, 30, 0], "ignore_ground": False})
    assert Sonar(with_ground).read(Scene((GroundPlane(),)), VehicleState()).valid
    # sonar sees IR-dark surfaces
    dark = Box((1.05, 0.0, 0.5), (0.1, 2.0, 1.0), material=Material(ir_dark=True))
    assert clean.read(Scene((dark,)), VehicleState()).range_m == pytest.approx(1.0)


def test_motion_capture_tiny_noise():
    mocap = MotionCapture()
    state = VehicleState(position=(1.0, 2.0, 0.5), roll=0.1, pitch=0.2, yaw=-2.0)
    readings = read_many(mocap, None, state)
    pos = np.array([r.position_xyz for r in readings])
    assert std_ok(pos[:, 0], mocap.config.position_noise_m) and mean_ok(pos[:, 1], 2.0, mocap.config.position_noise_m)
    angles = []
    for r in readings:
        rel = matrix_from_quat_wxyz(r.quat_wxyz) @ state.rotation.T
        angles.append(math.acos(np.clip((np.trace(rel) - 1) / 2, -1, 1)))
    # the angle of a 3-D isotropic Gaussian rotation vector: RMS sigma sqrt(3)
    rms = math.sqrt(np.mean(np.square(angles)))
    assert rms == pytest.approx(math.radians(mocap.config.angle_noise_deg) * math.sqrt(3), rel=0.05)


def test_rate_hold_and_determinism():
    imu = IMU(IMUConfig(rate_hz=10.0))
    imu.reset(0)
    rng = np.random.default_rng(0)
    reads = [imu.read(None, VehicleState(t=k / 50), rng) for k in range(50)]
    gyro = np.array([r.gyro_body for r in reads])
    changes = np.flatnonzero(np.any(np.diff(gyro, axis=0) != 0, axis=1)) + 1
    np.testing.assert_array_equal(changes, np.arange(5, 50, 5))
    a = [r.voltage_v for r in read_many(IRProximity(), wall_scene(0.3), VehicleState(), n=50, seed=3)]
    b = [r.voltage_v for r in read_many(IRProximity(), wall_scene(0.3), VehicleState(), n=50, seed=3)]
    c = [r.voltage_v for r in read_many(IRProximity(), wall_scene(0.3), VehicleState(), n=50, seed=4)]
    assert a == b and a != c


def test_bad_config_and_input():
    with pytest.raises(ConfigError, match="unknown config key noise"):
        from_mapping(IRProximityConfig, {"noise": 0.1})
    with pytest.raises(ConfigError, match="noise_v"):
        IRProximityConfig(noise_v=-0.1)
    with pytest.raises(ConfigError, match="max_range_m"):
        IRProximityConfig(min_range_m=0.5, max_range_m=0.3)
    with pytest.raises(ConfigError, match="rate_hz"):
        from_mapping(GPSConfig, {"rate_hz": 0})
    with pytest.raises(ConfigError, match="cone_half_angle_deg"):
        make_sensor("sonar", cone_half_angle_deg=95.0)
    with pytest.raises(ConfigError, match="unknown sensor kind"):
        make_sensor("radar")
    with pytest.raises(FocalnavError):
        make_sensor("imu", gyro_noise=float("nan"))
    with pytest.raises(InputError):
        IRProximity().read(wall_scene(0.3), "not a state")
    with pytest.raises(InputError):
        IRProximity(sensor2body="up")  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        IMU(GPSConfig())  # type: ignore[arg-type]


def test_make_sensor_kinds():
    assert make_sensor("gps-rtk").config.horizontal_std_m == 0.3
    assert make_sensor("gps", rate_hz=10.0).config.rate_hz == 10.0
    ir = make_sensor("ir", sensor2body=Pose.from_xyz_rpy(0.2, 0, 0.08, yaw=0.5), noise_v=0.0)
    assert isinstance(ir, IRProximity) and ir.config.noise_v == 0.0
    np.testing.assert_allclose(ir.sensor2body.rpy, (0, 0, 0.5))
    for kind in ("imu", "rangefinder", "sonar", "mocap"):
        make_sensor(kind)


def test_range_caster_matches_raycast():
    from focalnav.world.rangecast import RangeCaster
    from focalnav.world.raycast import raycast

    rng = np.random.default_rng(0)
    prims = [GroundPlane(), GroundPlane(height=3.0, material=Material(ir_dark=True), object_id=9)]
    for k in range(12):
        prims.append(Box(tuple(rng.uniform([-3, -3, 0.2], [3, 3, 1.5])), tuple(rng.uniform(0.1, 1.0, 3)),
                         yaw=float(rng.uniform(-3, 3)), material=Material(ir_dark=bool(k % 3 == 0)), object_id=10 + k))
        prims.append(Cylinder(tuple(rng.uniform(-3, 3, 2)), float(rng.uniform(0.02, 0.4)), 0.0,
                              float(rng.uniform(0.3, 2.0)), material=Material(ir_dark=bool(k % 4 == 0)), object_id=30 + k))
    scene = Scene(tuple(prims))
    origins = rng.uniform([-3, -3, 0.05], [3, 3, 2.0], (3000, 3))
    dirs = rng.normal(size=(3000, 3))
    caster = RangeCaster(scene)
    for dark in (False, True):
        ref = raycast(scene, origins, dirs, max_distance=5.0, skip_ir_dark=dark).distance
        got = caster.distances(origins, dirs, max_distance=5.0, skip_ir_dark=dark)
        np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-12, atol=1e-12)
    no_ground = Scene(tuple(p for p in prims if not isinstance(p, GroundPlane)))
    ref = raycast(no_ground, origins, dirs).distance
    got = caster.distances(origins, dirs, skip_ground=True)
    np.testing.assert_array_equal(np.isinf(got), np.isinf(ref))
    np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-12, atol=1e-12)
    with pytest.raises(InputError):
        caster.distances(origins[:2], np.zeros((2, 3)))
