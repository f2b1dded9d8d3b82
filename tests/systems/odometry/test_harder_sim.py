"""The harder simulation of issue 21 part 5: a real lens (distortion, vignetting) and IMU
attitude bias, drift and delay -- each an option, off by default (then bit-identical)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from focalnav.core.errors import ConfigError
from focalnav.world.camera import Camera
from focalnav.world.render import LensModel, render_through_lens
from focalnav.world.sensors import IMU, IMUConfig
from focalnav.world.vehicles import VehicleState


def _ramp(axis):
    """An ideal renderer whose irradiance is the pixel's column (axis 1) or row (axis 0): a
    linear ramp, which bilinear resampling reproduces exactly."""
    def render(cam):
        cols, rows = np.meshgrid(np.arange(cam.width, dtype=np.float32), np.arange(cam.height, dtype=np.float32))
        return cols if axis == 1 else rows
    return render


def test_lens_distortion_matches_opencv_projection():
    """Points projected by OpenCV's forward model (cv2.projectPoints, k1/k2) land where our
    distorted image shows the ideal image's content of that ray (within 0.02 px)."""
    cam = Camera(256, 256, 50.0)
    lens = LensModel(k1=-0.12, k2=0.02)
    img_x = render_through_lens(_ramp(1), cam, lens)
    img_y = render_through_lens(_ramp(0), cam, lens)
    rng = np.random.default_rng(3)
    xu = rng.uniform(-0.4, 0.4, (200, 2))  # undistorted normalised coordinates inside the frame
    obj = np.column_stack([xu, np.ones(len(xu))]).astype(np.float64)
    K = cam.K
    proj, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, np.array([lens.k1, lens.k2, 0.0, 0.0]))
    pd = proj[:, 0, :]
    inside = (pd.min(axis=1) > 1) & (pd.max(axis=1) < 254)
    pd, xu = pd[inside], xu[inside]
    # the wide ideal render's pixel of each ray: u f + cx + pad, read back from our image
    got_x = cv2.remap(img_x, pd[:, 0].astype(np.float32)[None], pd[:, 1].astype(np.float32)[None],
                      cv2.INTER_LINEAR)[0]
    got_y = cv2.remap(img_y, pd[:, 0].astype(np.float32)[None], pd[:, 1].astype(np.float32)[None],
                      cv2.INTER_LINEAR)[0]
    pad = got_x[0] - (xu[0, 0] * cam.focal_px + cam.principal_point[0])
    np.testing.assert_allclose(got_x, xu[:, 0] * cam.focal_px + cam.principal_point[0] + pad, atol=0.02)
    np.testing.assert_allclose(got_y, xu[:, 1] * cam.focal_px + cam.principal_point[1] + pad, atol=0.02)
    assert pad >= 2 and abs(pad - round(pad)) < 0.02  # the wide render's whole-pixel margin


def test_vignetting_is_cos_power():
    cam = Camera(64, 48, 50.0)
    out = render_through_lens(lambda c: np.ones((c.height, c.width), np.float32), cam, LensModel(vignetting_power=4))
    xn, yn = cam.normalized_coords()
    expect = (1 / np.sqrt(1 + xn[None, :] ** 2 + yn[:, None] ** 2)) ** 4
    np.testing.assert_allclose(out, expect, rtol=1e-5)
    assert out.min() < 0.7 < out.max()


def test_ideal_lens_is_unchanged_and_bad_lens_refused():
    cam = Camera(32, 32, 50.0)
    a = np.random.default_rng(0).random((32, 32)).astype(np.float32)
    np.testing.assert_array_equal(render_through_lens(lambda c: a, cam, LensModel()), a)
    for bad in ({"k1": math.nan}, {"k1": 2.0}, {"vignetting_power": -1.0}):
        with pytest.raises(ConfigError):
            LensModel(**bad)


def _states(n=400, rate=100.0):
    t = np.arange(n) / rate
    yaw = 0.8 * np.sin(0.5 * t) + 3.0  # crosses +-pi
    return [VehicleState(position=(0.0, 0.0, 5.0), roll=0.05 * math.sin(k / 20), pitch=0.02, yaw=float(yaw[k]),
                         t=float(t[k])) for k in range(n)]


def _read(cfg, states, seed=4):
    imu = IMU(cfg)
    imu.reset(seed)
    rng = np.random.default_rng(seed + 100)
    return np.array([imu.read(None, s, rng).rpy for s in states]), imu


def test_imu_default_is_unchanged():
    """With every new option off, the attitude is the truth plus the old noise draw (the 7th-9th
    normal draws of each read, after gyro and accelerometer noise)."""
    states = _states(50)
    rpy, _ = _read(IMUConfig(), states)
    rng = np.random.default_rng(104)
    cfg = IMUConfig()
    std = np.deg2rad([cfg.attitude_noise_deg, cfg.attitude_noise_deg, cfg.yaw_noise_deg])
    for k, s in enumerate(states):
        rng.standard_normal(3), rng.standard_normal(3)
        want = np.array([s.roll, s.pitch, s.yaw]) + std * rng.standard_normal(3)
        want[2] = (want[2] + np.pi) % (2 * np.pi) - np.pi
        np.testing.assert_array_equal(rpy[k], want)


def test_imu_bias_drift_and_delay():
    states = _states()
    quiet = {"attitude_noise_deg": 0.0, "yaw_noise_deg": 0.0}
    base, _ = _read(IMUConfig(**quiet), states)
    biased, imu = _read(IMUConfig(**quiet, attitude_bias_std_deg=1.0, yaw_bias_std_deg=2.0,
                                  yaw_drift_std_deg_per_min=3.0), states)
    t = np.array([s.t for s in states])
    d = biased - base
    d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(d[:, :2], np.broadcast_to(imu.attitude_bias[:2], d[:, :2].shape), atol=1e-12)
    np.testing.assert_allclose(d[:, 2], imu.attitude_bias[2] + imu.yaw_drift_rate * t, atol=1e-12)
    assert abs(imu.yaw_drift_rate) > 0 and np.abs(imu.attitude_bias).min() > 0
    delayed, _ = _read(IMUConfig(**quiet, attitude_delay_s=0.05), states)
    # 5 reads later at 100 Hz, the delayed reading is the undelayed one (yaw wraps at +-pi)
    np.testing.assert_allclose(delayed[5:, :2], base[:-5, :2], atol=1e-9)
    dy = (delayed[5:, 2] - base[:-5, 2] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(dy, 0.0, atol=1e-9)
    with pytest.raises(ConfigError):
        IMUConfig(attitude_delay_s=-1.0)


# ------------------------------------------------------ uneven lighting, texture octave, clocks
def _leg(**kw):
    from focalnav.systems.odometry.mission import fly

    return fly(waypoints=np.array([[4.0, 0.0, 5.0]]), start=(0.0, 0.0, 5.0, 0.0), frame_rate_hz=50, seed=2, **kw)


def test_field_effects_and_clock_offsets_off_are_bit_identical():
    from focalnav.systems.odometry.mission import FieldEffects, render_frame

    plain, off = _leg(), _leg(field=FieldEffects(), clock_offsets={"imu": 0.0})
    assert off.field is None and off.clock_offsets == {}
    for name in ("imu_rpy", "imu_gyro", "range_m", "positions_xyz"):
        np.testing.assert_array_equal(getattr(off, name), getattr(plain, name))
    np.testing.assert_array_equal(render_frame(off, 40), render_frame(plain, 40))


def test_shadows_are_smooth_world_fixed_and_as_deep_as_asked():
    from focalnav.systems.odometry.mission import FieldEffects, field_ground
    from focalnav.world.preview import ground_image

    base = ground_image("odometry-rectangle-v1", 2).image
    lit = field_ground("odometry-rectangle-v1", 2, FieldEffects(shadow_depth=0.6, shadow_scale_m=6.0)).image
    ok = base > 0.05
    ratio = np.where(ok, lit / np.where(ok, base, 1), np.nan)
    r = ratio[ok]
    assert r.min() >= 0.4 - 1e-5 and r.max() <= 1 + 1e-5 and r.std() > 0.1  # 1 - 0.6 s, s in [0, 1]
    # smooth at the field's 2.5 cm pixels, uncorrelated beyond a few shadow sizes (6 m = 240 px)
    row = np.nan_to_num(ratio[1200], nan=float(np.nanmean(ratio[1200])))
    row = row - row.mean()
    corr = [float(row[:-lag] @ row[lag:] / (row @ row)) for lag in (10, 60, 1000)]
    assert corr[0] > 0.95 and corr[1] > 0.5 and abs(corr[2]) < 0.5


def test_coarse_octave_is_the_texture_tiled_larger():
    """The field with a coarse octave is (1 - w) field + w (the texture tiled coarse_factor times
    larger): w recovered by least squares against our own tiling by cv2.resize."""
    from focalnav.systems.odometry.mission import FieldEffects, field_ground
    from focalnav.world.preview import ground_image
    from focalnav.world.scenarios import get_scenario
    from focalnav.world.textures import get_texture

    spec = get_scenario("odometry-rectangle-v1").ground_field
    base = ground_image("odometry-rectangle-v1", 2)
    got = field_ground("odometry-rectangle-v1", 2, FieldEffects(coarse_weight=0.4, coarse_factor=5.0)).image
    tile = round(spec.texture_scale_m * 5.0 / base.metres_per_pixel)
    coarse = cv2.resize(get_texture(spec.texture).image, (tile, tile), interpolation=cv2.INTER_AREA)
    h, w = base.image.shape
    coarse = np.tile(coarse, (h // tile + 1, w // tile + 1))[:h, :w]
    inner = (got > 0.001) & (got < 0.999)  # away from the clip
    a = (coarse - base.image)[inner]
    w_hat = float(a @ (got - base.image)[inner] / (a @ a))
    assert w_hat == pytest.approx(0.4, abs=2e-3)


def test_clock_offsets_shift_the_sensor_readings():
    plain, late = _leg(), _leg(clock_offsets={"rangefinder": 0.05, "imu": -0.02})
    t = plain.times
    np.testing.assert_array_equal(late.positions_xyz, plain.positions_xyz)  # the same flight
    np.testing.assert_allclose(late.range_m, np.interp(t - 0.05, t, plain.range_m), atol=1e-12)
    np.testing.assert_allclose(late.imu_gyro[:, 1], np.interp(t + 0.02, t, plain.imu_gyro[:, 1]), atol=1e-12)
    d_yaw = np.angle(np.exp(1j * (late.imu_rpy[:, 2] - np.interp(t + 0.02, t, np.unwrap(plain.imu_rpy[:, 2])))))
    assert np.abs(d_yaw).max() < 1e-9
    with pytest.raises(ConfigError, match="unknown sensor"):
        _leg(clock_offsets={"gps": 0.1})
