"""Sensor models: Sharp GP2 IR proximity, IMU, laser rangefinder, GPS, sonar, motion capture.

Every sensor has a frozen config dataclass (documented, range-checked defaults), and ::

    sensor.reset(rng)                         # draw per-episode constants (biases), clear holds
    sensor.read(scene, state, rng) -> reading # a frozen, typed reading with unit-named fields

``state`` is a :class:`~focalnav.world.vehicles.VehicleState`; ``rng`` a numpy Generator, an
int seed or None (seed 0). A sensor that looks somewhere (IR, rangefinder, sonar) is mounted
by a ``sensor2body`` pose and looks along its own +x axis (the convention of
:class:`focalnav.world.scenarios.SensorMount`); give the pose to the constructor or set
``mount_xyz`` / ``mount_rpy_deg`` in the config.

Rates: with ``rate_hz > 0`` a sensor samples when ``state.t`` reaches its next sample time
(``t0 + k / rate_hz``, t0 the first read) and returns the held sample in between, so one fast
simulation loop can carry slower sensors; ``rate_hz = 0`` samples at every read.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from focalnav.core.config import from_mapping, param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from focalnav.core.rng import RngLike, as_generator
from focalnav.world.rangecast import RangeCaster
from focalnav.world.scene import Scene

GRAVITY = 9.80665
_TIME_EPS = 1e-9


def _readonly(values: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(shape)
    arr.flags.writeable = False
    return arr


def _state_pose(state: Any) -> Pose:
    try:
        return state.body2world
    except AttributeError:
        raise InputError(f"sensors read a VehicleState, got {type(state).__name__}") from None


class _Sensor:
    """Shared mount, rate-hold and reset logic."""

    config_class: ClassVar[type]

    def __init__(self, config: Any = None, *, sensor2body: Pose | None = None) -> None:
        config = self.config_class() if config is None else config
        if not isinstance(config, self.config_class):
            raise ConfigError(f"{type(self).__name__} needs a {self.config_class.__name__}, got {type(config).__name__}")
        validate(config)
        self.config = config
        if sensor2body is not None and not isinstance(sensor2body, Pose):
            raise InputError(f"sensor2body must be a Pose, got {type(sensor2body).__name__}")
        if sensor2body is None and hasattr(config, "mount_xyz"):
            roll, pitch, yaw = np.deg2rad(config.mount_rpy_deg)
            sensor2body = Pose.from_xyz_rpy(*config.mount_xyz, roll=roll, pitch=pitch, yaw=yaw)
        self.sensor2body = sensor2body if sensor2body is not None else Pose()
        self._held: Any = None
        self._t0: float | None = None
        self._next_k = 0
        self._caster: RangeCaster | None = None

    def _cast(self, scene: Scene, origins: np.ndarray, directions: np.ndarray, **kw: Any) -> np.ndarray:
        """Distances (N,) of rays in ``scene`` (arrays of the scene cached between reads)."""
        if not isinstance(scene, Scene):
            raise InputError(f"{type(self).__name__} needs a Scene, got {type(scene).__name__}")
        if self._caster is None or self._caster.scene is not scene:
            self._caster = RangeCaster(scene)
        return self._caster.distances(origins, directions, **kw)

    def reset(self, rng: RngLike = None) -> None:
        """Forget held samples (and, for sensors with biases, draw new ones from ``rng``)."""
        self._held, self._t0, self._next_k = None, None, 0

    def _due(self, t: float) -> bool:
        rate = float(getattr(self.config, "rate_hz", 0.0))
        if self._held is None or rate <= 0:
            if self._t0 is None:
                self._t0 = t
            self._next_k = 1
            return True
        if t + _TIME_EPS >= self._t0 + self._next_k / rate:
            self._next_k = math.floor((t - self._t0) * rate + _TIME_EPS) + 1
            return True
        return False

    def read(self, scene: Scene, state: Any, rng: RngLike = None) -> Any:
        """The reading at ``state`` (a VehicleState) in ``scene``, noise drawn from ``rng``."""
        t = getattr(state, "t", None)
        if not isinstance(t, float):
            raise InputError(f"sensors read a VehicleState, got {type(state).__name__}")
        if self._due(t):
            self._held = self._measure(scene, state, as_generator(rng))
            return self._held
        return self._stale(self._held)

    def _stale(self, held: Any) -> Any:
        return held

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> Any:
        raise NotImplementedError

    def _ray(self, state: Any) -> tuple[np.ndarray, np.ndarray]:
        """World origin (3,) and direction (3,) of the sensor's +x axis."""
        sensor2world = _state_pose(state).compose(self.sensor2body)
        return sensor2world.translation, sensor2world.rotation[:, 0]


def _mount(xyz: tuple[float, float, float], rpy_deg: tuple[float, float, float], what: str) -> tuple[Any, Any]:
    return (param(xyz, f"{what} position in the body frame (m)"),
            param(rpy_deg, f"{what} orientation in the body frame (roll, pitch, yaw deg); the sensor looks along its +x"))


# --------------------------------------------------------------------------- IR proximity
_IR_XYZ, _IR_RPY = _mount((0.2, 0.0, 0.08), (0.0, 0.0, 0.0), "sensor")


@dataclass(frozen=True)
class IRProximityConfig:
    """A Sharp GP2Y0A21YK0F-like IR triangulation sensor (the proximity paper's 'Sharp GP2',
    effective range 80 cm).

    Voltage model ``V(d) = a / (d + b) + c`` (d in m) with ``a = 0.2772 V m``, ``b = 0.02435 m``,
    ``c = 0.0676 V``: a least-squares fit to the datasheet's typical curve (10 cm 2.3 V, 20 cm
    1.3 V, 30 cm 0.92 V, 50 cm 0.6 V, 80 cm 0.4 V; residuals < 0.02 V). Closer than
    ``min_range_m`` the output is held at ``V(min_range_m)`` (the real curve folds over below
    ~7 cm; this model saturates instead). Beyond ``max_range_m`` the voltage keeps falling
    along the curve (to ``c`` when nothing is hit within ``cutoff_range_m``). Gaussian noise of
    ``noise_v`` is added to the voltage, which is then clipped to ``[0, v_max]``; the distance
    estimate inverts the curve and is clipped to ``[min_range_m, max_range_m]`` (readings
    saturate at 80 cm). IR-dark surfaces are not seen (the ray passes them). One ray
    (the GP2's beam is a few cm wide); the GP2's own 38 ms update period is not modelled.
    """

    mount_xyz: tuple[float, float, float] = _IR_XYZ
    mount_rpy_deg: tuple[float, float, float] = _IR_RPY
    a: float = param(0.27719, "curve numerator (V m)", gt=0)
    b: float = param(0.024351, "curve offset (m)", ge=0)
    c: float = param(0.067588, "curve floor (V)", ge=0)
    v_max: float = param(3.3, "ADC full scale (V)", gt=0)
    min_range_m: float = param(0.10, "near end of the valid range (m)", gt=0)
    max_range_m: float = param(0.80, "far end of the valid range (m)", gt=0)
    cutoff_range_m: float = param(1.5, "farther surfaces give no signal (m)", gt=0)
    noise_v: float = param(0.02, "voltage noise std (V)", ge=0, le=1)
    rate_hz: float = param(0.0, "sample rate (Hz); 0 = every read", ge=0)

    def __post_init__(self) -> None:
        validate(self)
        if not self.min_range_m < self.max_range_m <= self.cutoff_range_m:
            raise ConfigError("IRProximityConfig: need min_range_m < max_range_m <= cutoff_range_m")

    def voltage(self, distance_m: np.ndarray | float) -> np.ndarray | float:
        """Noise-free output voltage (V) at ``distance_m`` (m; inf -> the floor ``c``)."""
        d = np.maximum(np.asarray(distance_m, dtype=float), self.min_range_m)
        v = self.a / (d + self.b) + self.c
        return float(v) if np.ndim(v) == 0 else v

    def distance(self, voltage_v: np.ndarray | float) -> np.ndarray | float:
        """Distance estimate (m) of a voltage, clipped to the valid range."""
        v = np.asarray(voltage_v, dtype=float)
        with np.errstate(divide="ignore"):
            d = self.a / np.maximum(v - self.c, 1e-12) - self.b
        d = np.clip(d, self.min_range_m, self.max_range_m)
        return float(d) if np.ndim(d) == 0 else d


@dataclass(frozen=True)
class IRReading:
    """distance_m: estimate (m), in [min_range_m, max_range_m]; voltage_v: noisy output (V);
    true_distance_m: noise-free distance along the ray to the first IR-visible surface (m, inf
    beyond ``cutoff_range_m``); in_range: the true distance is within the valid range."""

    distance_m: float
    voltage_v: float
    true_distance_m: float
    in_range: bool


class IRProximity(_Sensor):
    """IR proximity sensor (see :class:`IRProximityConfig`)."""

    config_class = IRProximityConfig

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> IRReading:
        cfg = self.config
        origin, direction = self._ray(state)
        true_d = float(self._cast(scene, origin, direction, max_distance=cfg.cutoff_range_m,
                                  skip_ir_dark=True)[0])
        v = float(cfg.voltage(true_d)) if math.isfinite(true_d) else cfg.c
        v = float(np.clip(v + cfg.noise_v * rng.standard_normal(), 0.0, cfg.v_max))
        return IRReading(distance_m=float(cfg.distance(v)), voltage_v=v, true_distance_m=true_d,
                         in_range=bool(cfg.min_range_m <= true_d <= cfg.max_range_m))


# --------------------------------------------------------------------------- IMU
@dataclass(frozen=True)
class IMUConfig:
    """A Pixhawk-class MEMS IMU with the flight controller's attitude estimate.

    Gyro and accelerometer: white noise per sample plus a constant bias per episode drawn at
    ``reset`` (N(0, bias std) per axis). The accelerometer measures specific force in the body
    frame, ``R^T (a_world - g_world)`` (reads +9.81 m/s^2 on z at rest). Attitude (roll, pitch,
    yaw) is the true attitude plus white noise of ``attitude_noise_deg`` (roll/pitch) and
    ``yaw_noise_deg`` (yaw, magnetometer-limited) -- the EKF output, not integrated gyro.
    The IMU sits at the body origin, aligned with the body axes.

    Optional (default off, which leaves every draw as before): a constant roll/pitch bias per
    episode (``attitude_bias_std_deg``, e.g. a mounting or accelerometer misalignment), a
    constant yaw bias (``yaw_bias_std_deg``, magnetometer hard-iron) and a yaw drift at a
    constant rate (``yaw_drift_std_deg_per_min``), each N(0, std) drawn at ``reset`` after the
    gyro and accelerometer biases; and a latency of the attitude estimate
    (``attitude_delay_s``: the attitude reported at t is the one at t - delay, linearly
    interpolated between reads -- an EKF lag or an unsynchronised clock).
    """

    gyro_noise: float = param(0.003, "gyro white-noise std per sample (rad/s)", ge=0)
    gyro_bias_std: float = param(0.002, "gyro constant-bias std (rad/s)", ge=0)
    accel_noise: float = param(0.03, "accelerometer white-noise std per sample (m/s^2)", ge=0)
    accel_bias_std: float = param(0.05, "accelerometer constant-bias std (m/s^2)", ge=0)
    attitude_noise_deg: float = param(0.1, "roll/pitch estimate noise std (deg)", ge=0)
    yaw_noise_deg: float = param(0.5, "yaw estimate noise std (deg)", ge=0)
    rate_hz: float = param(0.0, "sample rate (Hz); 0 = every read", ge=0)
    attitude_bias_std_deg: float = param(0.0, "roll/pitch estimate constant-bias std per episode (deg)", ge=0, le=30)
    yaw_bias_std_deg: float = param(0.0, "yaw estimate constant-bias std per episode (deg)", ge=0, le=180)
    yaw_drift_std_deg_per_min: float = param(0.0, "yaw estimate drift-rate std per episode (deg/min)", ge=0, le=360)
    attitude_delay_s: float = param(0.0, "latency of the attitude estimate (s)", ge=0, le=10)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True, eq=False)
class IMUReading:
    """gyro_body : (3,) rad/s; accel_body : (3,) m/s^2 specific force; rpy : (3,) rad
    (roll, pitch, yaw) attitude estimate."""

    gyro_body: np.ndarray
    accel_body: np.ndarray
    rpy: np.ndarray


class IMU(_Sensor):
    """IMU (see :class:`IMUConfig`)."""

    config_class = IMUConfig

    def __init__(self, config: IMUConfig | None = None, *, sensor2body: Pose | None = None) -> None:
        super().__init__(config, sensor2body=sensor2body)
        self.gyro_bias = np.zeros(3)
        self.accel_bias = np.zeros(3)
        self.attitude_bias = np.zeros(3)  # rad, roll / pitch / yaw (optional, see IMUConfig)
        self.yaw_drift_rate = 0.0  # rad/s
        self._history: list[tuple[float, float, float, float]] = []  # (t, roll, pitch, unwrapped yaw)

    def reset(self, rng: RngLike = None) -> None:
        super().reset(rng)
        g = as_generator(rng)
        cfg = self.config
        self.gyro_bias = cfg.gyro_bias_std * g.standard_normal(3)
        self.accel_bias = cfg.accel_bias_std * g.standard_normal(3)
        # drawn only when asked for, so that the default keeps every later draw as it was
        self.attitude_bias = np.zeros(3)
        if cfg.attitude_bias_std_deg:
            self.attitude_bias[:2] = np.deg2rad(cfg.attitude_bias_std_deg) * g.standard_normal(2)
        if cfg.yaw_bias_std_deg:
            self.attitude_bias[2] = np.deg2rad(cfg.yaw_bias_std_deg) * g.standard_normal()
        self.yaw_drift_rate = (np.deg2rad(cfg.yaw_drift_std_deg_per_min) / 60.0 * g.standard_normal()
                               if cfg.yaw_drift_std_deg_per_min else 0.0)
        self._history = []

    def _true_attitude(self, state: Any) -> np.ndarray:
        """(roll, pitch, yaw) at ``state.t - attitude_delay_s`` (the first read's before it)."""
        delay = self.config.attitude_delay_s
        now = np.array([state.roll, state.pitch, state.yaw], float)
        if not delay:
            return now
        h = self._history
        if h:
            now[2] = h[-1][3] + (now[2] - h[-1][3] + np.pi) % (2 * np.pi) - np.pi  # unwrap against the last
        h.append((float(state.t), *now))
        want = float(state.t) - delay
        while len(h) > 2 and h[1][0] <= want:
            del h[0]  # keep one read at or before the wanted time
        ts = np.array([x[0] for x in h])
        return np.array([np.interp(want, ts, [x[i] for x in h]) for i in (1, 2, 3)])

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> IMUReading:
        cfg = self.config
        rot = _state_pose(state).rotation
        specific = rot.T @ (np.asarray(state.acceleration_world) - np.array([0.0, 0.0, -GRAVITY]))
        gyro = np.asarray(state.angular_velocity_body) + self.gyro_bias + cfg.gyro_noise * rng.standard_normal(3)
        accel = specific + self.accel_bias + cfg.accel_noise * rng.standard_normal(3)
        att_std = np.deg2rad([cfg.attitude_noise_deg, cfg.attitude_noise_deg, cfg.yaw_noise_deg])
        rpy = self._true_attitude(state) + att_std * rng.standard_normal(3)
        if self.yaw_drift_rate or self.attitude_bias.any():
            rpy = rpy + self.attitude_bias
            rpy[2] += self.yaw_drift_rate * (float(state.t) - (self._t0 if self._t0 is not None else float(state.t)))
        rpy[2] = (rpy[2] + np.pi) % (2 * np.pi) - np.pi
        return IMUReading(_readonly(gyro, (3,)), _readonly(accel, (3,)), _readonly(rpy, (3,)))


# --------------------------------------------------------------------------- rangefinders
@dataclass(frozen=True)
class RangeReading:
    """range_m: measured range (m), clipped to [min, max]; valid: a surface was found within
    the sensor's range."""

    range_m: float
    valid: bool


_LRF_XYZ, _LRF_RPY = _mount((0.0, 0.0, -0.05), (0.0, 90.0, 0.0), "rangefinder")


@dataclass(frozen=True)
class LaserRangefinderConfig:
    """A downward laser rangefinder for height above ground (LIDAR-Lite v3 / LightWare class):
    one ray along the sensor +x (default mount: pitched 90 deg, so it looks along body -z),
    Gaussian noise ``noise_m``, ``max_range_m`` 40 m; no hit within range reads
    ``max_range_m`` with ``valid = False``."""

    mount_xyz: tuple[float, float, float] = _LRF_XYZ
    mount_rpy_deg: tuple[float, float, float] = _LRF_RPY
    noise_m: float = param(0.025, "range noise std (m)", ge=0)
    min_range_m: float = param(0.05, "minimum range (m)", ge=0)
    max_range_m: float = param(40.0, "maximum range (m)", gt=0)
    rate_hz: float = param(0.0, "sample rate (Hz); 0 = every read", ge=0)

    def __post_init__(self) -> None:
        validate(self)


class LaserRangefinder(_Sensor):
    """Laser rangefinder (see :class:`LaserRangefinderConfig`)."""

    config_class = LaserRangefinderConfig

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> RangeReading:
        cfg = self.config
        origin, direction = self._ray(state)
        d = float(self._cast(scene, origin, direction, max_distance=cfg.max_range_m)[0])
        noise = cfg.noise_m * rng.standard_normal()
        if not math.isfinite(d):
            return RangeReading(cfg.max_range_m, False)
        return RangeReading(float(np.clip(d + noise, cfg.min_range_m, cfg.max_range_m)), d >= cfg.min_range_m)


_SONAR_XYZ, _SONAR_RPY = _mount((-0.12, 0.0, 0.1), (0.0, 0.0, 180.0), "sonar")


@dataclass(frozen=True)
class SonarConfig:
    """An ultrasonic ranger (HC-SR04 / MaxBotix class; the laser robot's side and rear sonars).
    The beam is a cone of half-angle ``cone_half_angle_deg`` about the sensor +x, approximated
    by the axis ray plus ``n_rays`` rays on the cone's edge (and as many at half the angle);
    the reading is the nearest hit plus Gaussian noise, clipped to [min, max] (objects thinner
    than the gaps between rays can be missed off-axis); no hit reads
    ``max_range_m`` with ``valid = False``. The ground plane is ignored by default (floor
    echoes at grazing incidence are weak); sonar sees IR-dark surfaces."""

    mount_xyz: tuple[float, float, float] = _SONAR_XYZ
    mount_rpy_deg: tuple[float, float, float] = _SONAR_RPY
    cone_half_angle_deg: float = param(15.0, "beam half-angle (deg)", ge=0, lt=90)
    n_rays: int = param(6, "rays on each ring of the cone", ge=1, le=64)
    noise_m: float = param(0.01, "range noise std (m)", ge=0)
    min_range_m: float = param(0.02, "minimum range (m)", ge=0)
    max_range_m: float = param(4.0, "maximum range (m)", gt=0)
    ignore_ground: bool = param(True, "do not see the ground plane")
    rate_hz: float = param(0.0, "sample rate (Hz); 0 = every read", ge=0)

    def __post_init__(self) -> None:
        validate(self)


class Sonar(_Sensor):
    """Sonar (see :class:`SonarConfig`)."""

    config_class = SonarConfig

    def __init__(self, config: SonarConfig | None = None, *, sensor2body: Pose | None = None) -> None:
        super().__init__(config, sensor2body=sensor2body)
        cfg = self.config
        dirs = [np.array([1.0, 0.0, 0.0])]
        for frac in (0.5, 1.0):
            half = np.deg2rad(cfg.cone_half_angle_deg) * frac
            if half == 0:
                continue
            phi = 2 * np.pi * (np.arange(cfg.n_rays) + 0.5 * (frac == 0.5)) / cfg.n_rays
            dirs += list(np.stack([np.full_like(phi, np.cos(half)), np.sin(half) * np.cos(phi),
                                   np.sin(half) * np.sin(phi)], axis=1))
        self.directions_sensor = np.array(dirs)

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> RangeReading:
        cfg = self.config
        sensor2world = _state_pose(state).compose(self.sensor2body)
        dirs = sensor2world.rotate(self.directions_sensor)
        origins = np.broadcast_to(sensor2world.translation, dirs.shape)
        d = float(np.min(self._cast(scene, origins, dirs, max_distance=cfg.max_range_m,
                                    skip_ground=cfg.ignore_ground)))
        noise = cfg.noise_m * rng.standard_normal()
        if not math.isfinite(d):
            return RangeReading(cfg.max_range_m, False)
        return RangeReading(float(np.clip(d + noise, cfg.min_range_m, cfg.max_range_m)), d >= cfg.min_range_m)


# --------------------------------------------------------------------------- GPS
_GPS_XYZ, _GPS_RPY = _mount((0.0, 0.0, 0.1), (0.0, 0.0, 0.0), "antenna")


@dataclass(frozen=True)
class GPSConfig:
    """A GNSS receiver giving positions in the local world frame (ENU metres, not lat/lon).

    Fixes at ``rate_hz``; between fixes the last fix is held (``fresh = False``). The error is
    Gaussian per axis, ``horizontal_std_m`` (x, y) and ``vertical_std_m`` (z); with
    ``correlation_time_s > 0`` it is a first-order Gauss-Markov process (real GNSS errors
    wander slowly) with those stationary stds. Defaults: a standard single-frequency receiver
    (~2 m); :meth:`rtk` gives the vofail paper's RTK grade (~0.3 m). The antenna sits at
    ``mount_xyz`` in the body frame (lever arm)."""

    mount_xyz: tuple[float, float, float] = _GPS_XYZ
    mount_rpy_deg: tuple[float, float, float] = _GPS_RPY
    rate_hz: float = param(5.0, "fix rate (Hz)", gt=0, le=100)
    horizontal_std_m: float = param(2.0, "horizontal error std per axis (m)", ge=0)
    vertical_std_m: float = param(3.0, "vertical error std (m)", ge=0)
    correlation_time_s: float = param(0.0, "error correlation time (s); 0 = white", ge=0)

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def rtk(cls, **changes: Any) -> GPSConfig:
        """RTK grade: 0.3 m horizontal (the vofail paper's 30 cm), 0.5 m vertical, 10 Hz."""
        base = {"horizontal_std_m": 0.3, "vertical_std_m": 0.5, "rate_hz": 10.0}
        return from_mapping(cls, {**base, **changes})


@dataclass(frozen=True, eq=False)
class GPSReading:
    """position_xyz : (3,) m, world frame, of the last fix; fresh : a new fix this read;
    fix_time_s : time of that fix (s)."""

    position_xyz: np.ndarray
    fresh: bool
    fix_time_s: float


class GPS(_Sensor):
    """GPS (see :class:`GPSConfig`)."""

    config_class = GPSConfig

    def __init__(self, config: GPSConfig | None = None, *, sensor2body: Pose | None = None) -> None:
        super().__init__(config, sensor2body=sensor2body)
        self._error = np.zeros(3)
        self._last_fix: float | None = None

    def reset(self, rng: RngLike = None) -> None:
        super().reset(rng)
        self._error = np.zeros(3)
        self._last_fix = None

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> GPSReading:
        cfg = self.config
        std = np.array([cfg.horizontal_std_m, cfg.horizontal_std_m, cfg.vertical_std_m])
        noise = rng.standard_normal(3) * std
        t = float(state.t)
        if cfg.correlation_time_s > 0 and self._last_fix is not None:
            phi = math.exp(-(t - self._last_fix) / cfg.correlation_time_s)
            self._error = phi * self._error + math.sqrt(max(1 - phi * phi, 0.0)) * noise
        else:
            self._error = noise
        self._last_fix = t
        antenna = _state_pose(state).apply(self.sensor2body.translation)
        return GPSReading(_readonly(antenna + self._error, (3,)), True, t)

    def _stale(self, held: GPSReading) -> GPSReading:
        return GPSReading(held.position_xyz, False, held.fix_time_s)


# --------------------------------------------------------------------------- motion capture
@dataclass(frozen=True)
class MotionCaptureConfig:
    """Motion-capture ground truth (Vicon/OptiTrack class): the true body pose with a tiny
    Gaussian position noise and a tiny random rotation (rotation-vector noise)."""

    position_noise_m: float = param(0.0005, "position noise std per axis (m)", ge=0)
    angle_noise_deg: float = param(0.05, "rotation noise std per axis (deg)", ge=0)
    rate_hz: float = param(0.0, "sample rate (Hz); 0 = every read", ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True, eq=False)
class PoseReading:
    """position_xyz : (3,) m, world frame; quat_wxyz : (4,) body2world rotation."""

    position_xyz: np.ndarray
    quat_wxyz: np.ndarray


class MotionCapture(_Sensor):
    """Motion capture (see :class:`MotionCaptureConfig`)."""

    config_class = MotionCaptureConfig

    def _measure(self, scene: Scene, state: Any, rng: np.random.Generator) -> PoseReading:
        cfg = self.config
        pose = _state_pose(state)
        pos = pose.translation + cfg.position_noise_m * rng.standard_normal(3)
        rv = np.deg2rad(cfg.angle_noise_deg) * rng.standard_normal(3)
        angle = float(np.linalg.norm(rv))
        if angle > 0:
            axis = rv / angle
            q = np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])
            rot = matrix_from_quat_wxyz(q) @ pose.rotation
        else:
            rot = pose.rotation
        return PoseReading(_readonly(pos, (3,)), _readonly(quat_wxyz_from_matrix(rot), (4,)))


# --------------------------------------------------------------------------- registry
SENSOR_KINDS: dict[str, tuple[type, type]] = {
    "ir": (IRProximity, IRProximityConfig), "imu": (IMU, IMUConfig),
    "rangefinder": (LaserRangefinder, LaserRangefinderConfig), "gps": (GPS, GPSConfig),
    "gps-rtk": (GPS, GPSConfig), "sonar": (Sonar, SonarConfig),
    "mocap": (MotionCapture, MotionCaptureConfig)}


def make_sensor(kind: str, *, sensor2body: Pose | None = None, rate_hz: float | None = None,
                **config: Any) -> _Sensor:
    """A sensor by kind (``ir``, ``imu``, ``rangefinder``, ``gps``, ``gps-rtk``, ``sonar``,
    ``mocap``; the kinds of :class:`focalnav.world.scenarios.SensorMount`) with config
    overrides (unknown keys and out-of-range values raise ConfigError)."""
    if kind not in SENSOR_KINDS:
        raise ConfigError(f"unknown sensor kind {kind!r} (known: {', '.join(SENSOR_KINDS)})")
    sensor_cls, config_cls = SENSOR_KINDS[kind]
    if rate_hz is not None:
        config["rate_hz"] = rate_hz
    cfg = config_cls.rtk(**config) if kind == "gps-rtk" else from_mapping(config_cls, config)
    return sensor_cls(cfg, sensor2body=sensor2body)


def reading_fields(reading: Any) -> dict[str, Any]:
    """A reading as {field: value} (dataclass readings) or {"": value} (plain numbers)."""
    if dataclasses.is_dataclass(reading) and not isinstance(reading, type):
        return {f.name: getattr(reading, f.name) for f in dataclasses.fields(reading)}
    return {"": reading}


Sensor = _Sensor

__all__ = ["GPS", "IMU", "SENSOR_KINDS", "GPSConfig", "GPSReading", "IMUConfig", "IMUReading",
           "IRProximity", "IRProximityConfig", "IRReading", "LaserRangefinder",
           "LaserRangefinderConfig", "MotionCapture", "MotionCaptureConfig", "PoseReading",
           "RangeReading", "Sensor", "Sonar", "SonarConfig", "make_sensor", "reading_fields"]
