"""Vehicle models: kinematic cars, a differential rover, a multirotor and an off-road car.

Every model has a frozen params dataclass (documented defaults, range-checked with
:func:`focalnav.core.config.param`), and the small stateful interface ::

    vehicle.reset(state, *, seed=None) -> VehicleState
    vehicle.step(command, dt) -> VehicleState

States are :class:`VehicleState` (frozen; world frame ENU z-up, body frame x-forward, y-left,
z-up; see :mod:`focalnav.core.geometry`). Commands are small frozen dataclasses validated on
construction (NaN or infinite values raise :class:`~focalnav.core.errors.InputError`).

Reference points: a car's position is the middle of its rear axle on the ground (so a
kinematic bicycle at constant steer drives a circle of radius ``wheelbase / tan(steer)`` about
a point on the rear-axle line); the rover's is the middle of its wheel axle; the multirotor's
is its centre of mass. ``vehicle.footprint`` gives the shape used by
:mod:`focalnav.world.collision`.

All randomness (wind gusts, terrain roughness) comes from the seed given to ``reset``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from focalnav.core.config import from_mapping, param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import Pose, euler_to_matrix, quat_wxyz_from_matrix, wrap_angle
from focalnav.core.rng import RngLike, as_generator
from focalnav.world.collision import CircleFootprint, Footprint, RectFootprint

#: Standard gravity (m/s^2).
GRAVITY = 9.80665

Vec3 = tuple[float, float, float]


def _vec3(name: str, value: Any) -> Vec3:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"VehicleState.{name} must be 3 numbers, got {value!r}") from None
    if arr.shape != (3,):
        raise InputError(f"VehicleState.{name} must be 3 numbers, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError(f"VehicleState.{name} must be finite, got {tuple(arr)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class VehicleState:
    """The state of a vehicle at one instant.

    Attributes
    ----------
    t : float, s
    position : (x, y, z), m, world frame; the vehicle's reference point (see module docs)
    roll, pitch, yaw : float, rad; ``body2world = Rz(yaw) Ry(pitch) Rx(roll)``
    velocity_body : (vx, vy, vz), m/s, body frame
    angular_velocity_body : (p, q, r), rad/s, body frame (what a gyro measures)
    acceleration_world : (ax, ay, az), m/s^2, world frame, kinematic (gravity not included)
    yaw_rate : float, rad/s, d(yaw)/dt
    speed : float, m/s; signed forward speed for ground vehicles (negative reversing), the
        norm of the velocity for the multirotor
    steering : float, rad, front-wheel steering angle (0 for unsteered vehicles), + is left
    """

    t: float = 0.0
    position: Vec3 = (0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    velocity_body: Vec3 = (0.0, 0.0, 0.0)
    angular_velocity_body: Vec3 = (0.0, 0.0, 0.0)
    acceleration_world: Vec3 = (0.0, 0.0, 0.0)
    yaw_rate: float = 0.0
    speed: float = 0.0
    steering: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "velocity_body", "angular_velocity_body", "acceleration_world"):
            object.__setattr__(self, name, _vec3(name, getattr(self, name)))
        for name in ("t", "roll", "pitch", "yaw", "yaw_rate", "speed", "steering"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InputError(f"VehicleState.{name} must be a number, got {value!r}") from None
            if not math.isfinite(value):
                raise InputError(f"VehicleState.{name} must be finite, got {value}")
            object.__setattr__(self, name, value)

    @property
    def position_xyz(self) -> np.ndarray:
        """ndarray of shape (3,), float64, m, world frame."""
        return np.array(self.position)

    @property
    def rotation(self) -> np.ndarray:
        """body2world rotation matrix (3, 3)."""
        return euler_to_matrix(self.roll, self.pitch, self.yaw)

    @property
    def body2world(self) -> Pose:
        return Pose(self.rotation, np.array(self.position))

    @property
    def quat_wxyz(self) -> np.ndarray:
        """ndarray of shape (4,), body2world rotation as (w, x, y, z)."""
        return quat_wxyz_from_matrix(self.rotation)

    @property
    def velocity_world(self) -> np.ndarray:
        """ndarray of shape (3,), m/s, world frame."""
        return self.rotation @ np.array(self.velocity_body)

    def replace(self, **changes: Any) -> VehicleState:
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- commands
def _check_finite(obj: Any) -> None:
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise InputError(f"{type(obj).__name__}.{f.name} must be a number, got {value!r}") from None
        if not math.isfinite(value):
            raise InputError(f"{type(obj).__name__}.{f.name} must be finite, got {value}")
        object.__setattr__(obj, f.name, value)


@dataclass(frozen=True)
class CarCommand:
    """Steering angle (rad, + left, clipped to the servo limit) and target speed (m/s,
    negative reverses); for :class:`AckermannCar` and :class:`OffroadCar`."""

    steer: float = 0.0
    speed: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)


@dataclass(frozen=True)
class WheelCommand:
    """Left and right wheel surface speeds (m/s) for :class:`DiffRover`."""

    left: float = 0.0
    right: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)


@dataclass(frozen=True)
class TwistCommand:
    """Forward speed ``v`` (m/s) and yaw rate ``omega`` (rad/s, + left) for :class:`DiffRover`."""

    v: float = 0.0
    omega: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)


@dataclass(frozen=True)
class MultirotorCommand:
    """Velocity setpoint (m/s, world frame) and yaw-rate setpoint (rad/s) for
    :class:`Multirotor` (what a PX4/ArduPilot offboard velocity command carries)."""

    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    yaw_rate: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self)


class Vehicle(Protocol):
    """What :func:`focalnav.world.sim.simulate` needs of a vehicle."""

    params: Any

    @property
    def footprint(self) -> Footprint: ...

    @property
    def state(self) -> VehicleState: ...

    def reset(self, state: VehicleState, *, seed: RngLike = None) -> VehicleState: ...

    def step(self, command: Any, dt: float) -> VehicleState: ...


def _check_dt(dt: float) -> float:
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise InputError(f"dt must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"dt must be a finite number of seconds > 0, got {dt}")
    return dt


def _check_command(command: Any, types: tuple[type, ...], vehicle: str) -> None:
    if not isinstance(command, types):
        names = " or ".join(t.__name__ for t in types)
        raise InputError(f"{vehicle} needs a {names}, got {type(command).__name__}")


def _check_state(state: Any) -> VehicleState:
    if not isinstance(state, VehicleState):
        raise InputError(f"reset needs a VehicleState, got {type(state).__name__}")
    return state


def _euler_rates_to_body(roll: float, pitch: float, droll: float, dpitch: float,
                         dyaw: float) -> Vec3:
    """Body angular velocity (p, q, r) from Euler-angle rates (z-y'-x'' convention)."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return (droll - sp * dyaw, cr * dpitch + sr * cp * dyaw, -sr * dpitch + cr * cp * dyaw)


def _lag(value: float, target: float, dt: float, tau: float) -> tuple[float, float]:
    """Exact first-order lag over ``dt``: (new value, integral of the value over dt)."""
    a = math.exp(-dt / tau)
    new = target + (value - target) * a
    integral = target * dt + (value - target) * tau * (1.0 - a)
    return new, integral


def _arc(x: float, y: float, yaw: float, distance: float, dyaw: float) -> tuple[float, float, float]:
    """Move ``distance`` along a circular arc turning by ``dyaw`` (exact)."""
    chord = distance if abs(dyaw) < 1e-12 else distance * math.sin(dyaw / 2) / (dyaw / 2)
    mid = yaw + dyaw / 2
    return x + chord * math.cos(mid), y + chord * math.sin(mid), float(wrap_angle(yaw + dyaw))


# --------------------------------------------------------------------------- cars
@dataclass(frozen=True)
class AckermannParams:
    """A 1/10-scale electric RC car (the proximity paper's platform; dimensions of a typical
    1/10 touring/short-course chassis, not measured from the paper's car)."""

    wheelbase: float = param(0.26, "front-to-rear axle distance (m)", gt=0, le=5)
    length: float = param(0.43, "body length (m)", gt=0, le=10)
    width: float = param(0.20, "body width (m)", gt=0, le=5)
    height: float = param(0.15, "top of the body above the ground (m), camera included", gt=0, le=5)
    rear_overhang: float = param(0.08, "body behind the rear axle (m)", ge=0, le=5)
    ground_clearance: float = param(0.02, "obstacles lower than this are driven over (m)", ge=0, le=1)
    max_steer: float = param(0.44, "steering servo limit (rad, ~25 deg) either side", gt=0, lt=1.5)
    steer_rate: float = param(4.0, "steering servo slew rate (rad/s)", gt=0)
    speed_tau: float = param(0.3, "throttle -> speed first-order time constant (s)", gt=0, le=10)
    max_speed: float = param(3.0, "top forward speed (m/s); the paper drove 0.64-1.87 m/s", gt=0, le=50)
    max_reverse_speed: float = param(1.0, "top reverse speed (m/s)", ge=0, le=50)


@dataclass(frozen=True)
class OffroadParams:
    """A 1/5-scale off-road buggy (the vofail paper's Losi XL-E based car; dimensions of that
    class of chassis) with a terrain-roughness excitation of pitch, roll and heave.

    The roughness processes are first-order Gauss-Markov in *travelled distance* (correlation
    length ``roughness_length``), so a car standing still does not shake."""

    wheelbase: float = param(0.72, "front-to-rear axle distance (m)", gt=0, le=10)
    length: float = param(1.05, "body length (m)", gt=0, le=10)
    width: float = param(0.48, "body width (m)", gt=0, le=5)
    height: float = param(0.45, "body height above the ground (m), without the GPS mast", gt=0, le=5)
    rear_overhang: float = param(0.17, "body behind the rear axle (m)", ge=0, le=5)
    ground_clearance: float = param(0.08, "obstacles lower than this are driven over (m)", ge=0, le=1)
    max_steer: float = param(0.45, "steering limit (rad) either side", gt=0, lt=1.5)
    steer_rate: float = param(3.0, "steering servo slew rate (rad/s)", gt=0)
    speed_tau: float = param(0.6, "throttle -> speed first-order time constant (s)", gt=0, le=20)
    max_speed: float = param(6.0, "top forward speed (m/s) (the paper drove slowly)", gt=0, le=50)
    max_reverse_speed: float = param(2.0, "top reverse speed (m/s)", ge=0, le=50)
    roughness_pitch: float = param(0.02, "terrain pitch excitation std (rad)", ge=0, le=0.5)
    roughness_roll: float = param(0.02, "terrain roll excitation std (rad)", ge=0, le=0.5)
    roughness_heave: float = param(0.01, "terrain heave (z) excitation std (m)", ge=0, le=0.5)
    roughness_length: float = param(0.5, "correlation length of the roughness (m)", gt=0, le=100)


class _Bicycle:
    """Kinematic bicycle about the rear axle: steering servo (limit, slew rate), speed as a
    first-order lag of the commanded speed, exact arc integration over each step."""

    _name = "car"

    def __init__(self, params: Any) -> None:
        validate(params)
        self.params = params
        self._state = VehicleState()

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def footprint(self) -> RectFootprint:
        p = self.params
        return RectFootprint(length=p.length, width=p.width, offset_x=p.length / 2 - p.rear_overhang,
                             z_min=0.0, z_max=p.height, step_height=p.ground_clearance)

    def reset(self, state: VehicleState, *, seed: RngLike = None) -> VehicleState:
        state = _check_state(state)
        p = self.params
        steer = float(np.clip(state.steering, -p.max_steer, p.max_steer))
        kappa = math.tan(steer) / p.wheelbase
        self._state = state.replace(steering=steer, velocity_body=(state.speed, 0.0, 0.0),
                                    yaw_rate=state.speed * kappa,
                                    angular_velocity_body=(0.0, 0.0, state.speed * kappa))
        return self._state

    def _planar_step(self, command: CarCommand, dt: float) -> tuple[float, ...]:
        """(x, y, yaw, curvature, distance, speed, steer, longitudinal acceleration) after
        ``dt``."""
        p, s = self.params, self._state
        target = float(np.clip(command.steer, -p.max_steer, p.max_steer))
        dmax = p.steer_rate * dt
        steer = s.steering + float(np.clip(target - s.steering, -dmax, dmax))
        v_target = float(np.clip(command.speed, -p.max_reverse_speed, p.max_speed))
        speed, distance = _lag(s.speed, v_target, dt, p.speed_tau)
        kappa = math.tan(steer) / p.wheelbase
        x, y, yaw = _arc(s.position[0], s.position[1], s.yaw, distance, distance * kappa)
        accel = (v_target - speed) / p.speed_tau
        return x, y, yaw, kappa, distance, speed, steer, accel

    def step(self, command: CarCommand, dt: float) -> VehicleState:
        _check_command(command, (CarCommand,), type(self).__name__)
        dt = _check_dt(dt)
        x, y, yaw, kappa, _, speed, steer, accel = self._planar_step(command, dt)
        r = speed * kappa
        c, sn = math.cos(yaw), math.sin(yaw)
        lat = speed * r
        s = self._state
        self._state = VehicleState(
            t=s.t + dt, position=(x, y, s.position[2]), roll=0.0, pitch=0.0, yaw=yaw,
            velocity_body=(speed, 0.0, 0.0), angular_velocity_body=(0.0, 0.0, r),
            acceleration_world=(c * accel - sn * lat, sn * accel + c * lat, 0.0),
            yaw_rate=r, speed=speed, steering=steer)
        return self._state


class AckermannCar(_Bicycle):
    """A 1/10-scale RC car as a kinematic bicycle (flat ground: roll = pitch = 0, z kept).

    Each step the steering moves toward the (clipped) command at most ``steer_rate * dt``,
    the speed follows the (clipped) target with time constant ``speed_tau`` (exactly, so
    ``v(t) = v_cmd (1 - exp(-t / tau))`` from rest), and the pose moves along the exact arc of
    curvature ``tan(steer) / wheelbase``.
    """

    def __init__(self, params: AckermannParams | None = None) -> None:
        super().__init__(params or AckermannParams())


class OffroadCar(_Bicycle):
    """A 1/5-scale off-road car: the bicycle model of :class:`AckermannCar` with larger
    dimensions, plus seeded terrain roughness exciting pitch, roll and heave (z) as it drives.
    The gyro rates include the roughness motion."""

    def __init__(self, params: OffroadParams | None = None) -> None:
        super().__init__(params or OffroadParams())
        self._rng = as_generator(0)
        self._ground_z = 0.0
        self._rough = np.zeros(3)  # pitch, roll, heave

    def reset(self, state: VehicleState, *, seed: RngLike = None) -> VehicleState:
        self._rng = as_generator(seed)
        state = _check_state(state)
        self._ground_z = state.position[2]
        self._rough = np.zeros(3)
        return super().reset(state.replace(roll=0.0, pitch=0.0), seed=seed)

    def step(self, command: CarCommand, dt: float) -> VehicleState:
        _check_command(command, (CarCommand,), type(self).__name__)
        dt = _check_dt(dt)
        p, s = self.params, self._state
        x, y, yaw, kappa, distance, speed, steer, accel = self._planar_step(command, dt)
        phi = math.exp(-abs(distance) / p.roughness_length)
        std = np.array([p.roughness_pitch, p.roughness_roll, p.roughness_heave])
        noise = self._rng.standard_normal(3)
        self._rough = phi * self._rough + math.sqrt(max(1.0 - phi * phi, 0.0)) * std * noise
        pitch, roll, heave = (float(v) for v in self._rough)
        r = speed * kappa
        dyaw = float(wrap_angle(yaw - s.yaw))
        omega = _euler_rates_to_body(roll, pitch, (roll - s.roll) / dt, (pitch - s.pitch) / dt, dyaw / dt)
        rot = euler_to_matrix(roll, pitch, yaw)
        c, sn = math.cos(yaw), math.sin(yaw)
        v_world = np.array([c * speed, sn * speed, (self._ground_z + heave - s.position[2]) / dt])
        lat = speed * r
        self._state = VehicleState(
            t=s.t + dt, position=(x, y, self._ground_z + heave), roll=roll, pitch=pitch, yaw=yaw,
            velocity_body=tuple(rot.T @ v_world), angular_velocity_body=omega,
            acceleration_world=(c * accel - sn * lat, sn * accel + c * lat, 0.0),
            yaw_rate=dyaw / dt, speed=speed, steering=steer)
        return self._state


# --------------------------------------------------------------------------- rover
@dataclass(frozen=True)
class DiffRoverParams:
    """A small differential-drive (or tracked) rover: the proximity paper's autonomous rover
    (0.64-0.74 m/s) and the laser paper's tracked robot."""

    track_width: float = param(0.22, "distance between the left and right wheels (m)", gt=0, le=5)
    length: float = param(0.30, "body length (m), centred on the axle", gt=0, le=5)
    width: float = param(0.26, "body width (m)", gt=0, le=5)
    height: float = param(0.15, "body height (m)", gt=0, le=5)
    ground_clearance: float = param(0.015, "obstacles lower than this are driven over (m)", ge=0, le=1)
    max_wheel_speed: float = param(1.0, "top wheel surface speed (m/s)", gt=0, le=20)
    wheel_tau: float = param(0.1, "wheel speed first-order time constant (s)", gt=0, le=10)


class DiffRover:
    """Differential drive: each wheel's speed follows its command with time constant
    ``wheel_tau`` (exactly); the body moves along the exact arc of the two wheels' travel.
    A :class:`TwistCommand` is turned into wheel speeds ``v -/+ omega * track / 2``; wheel
    commands beyond ``max_wheel_speed`` are scaled down together, keeping the curvature."""

    def __init__(self, params: DiffRoverParams | None = None) -> None:
        self.params = params or DiffRoverParams()
        validate(self.params)
        self._state = VehicleState()
        self._wheels = (0.0, 0.0)

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """(left, right) wheel surface speeds (m/s)."""
        return self._wheels

    @property
    def footprint(self) -> RectFootprint:
        p = self.params
        return RectFootprint(length=p.length, width=p.width, offset_x=0.0, z_min=0.0,
                             z_max=p.height, step_height=p.ground_clearance)

    def reset(self, state: VehicleState, *, seed: RngLike = None) -> VehicleState:
        state = _check_state(state)
        half = self.params.track_width / 2
        self._wheels = (state.speed - state.yaw_rate * half, state.speed + state.yaw_rate * half)
        self._state = state.replace(roll=0.0, pitch=0.0, steering=0.0,
                                    velocity_body=(state.speed, 0.0, 0.0),
                                    angular_velocity_body=(0.0, 0.0, state.yaw_rate))
        return self._state

    def step(self, command: WheelCommand | TwistCommand, dt: float) -> VehicleState:
        _check_command(command, (WheelCommand, TwistCommand), "DiffRover")
        dt = _check_dt(dt)
        p, s = self.params, self._state
        b = p.track_width
        if isinstance(command, TwistCommand):
            left, right = command.v - command.omega * b / 2, command.v + command.omega * b / 2
        else:
            left, right = command.left, command.right
        peak = max(abs(left), abs(right))
        if peak > p.max_wheel_speed:
            left, right = left * p.max_wheel_speed / peak, right * p.max_wheel_speed / peak
        wl, sl = _lag(self._wheels[0], left, dt, p.wheel_tau)
        wr, sr = _lag(self._wheels[1], right, dt, p.wheel_tau)
        self._wheels = (wl, wr)
        x, y, yaw = _arc(s.position[0], s.position[1], s.yaw, (sl + sr) / 2, (sr - sl) / b)
        v, omega = (wl + wr) / 2, (wr - wl) / b
        accel = ((left - wl) + (right - wr)) / (2 * p.wheel_tau)
        c, sn = math.cos(yaw), math.sin(yaw)
        lat = v * omega
        self._state = VehicleState(
            t=s.t + dt, position=(x, y, s.position[2]), yaw=yaw, velocity_body=(v, 0.0, 0.0),
            angular_velocity_body=(0.0, 0.0, omega),
            acceleration_world=(c * accel - sn * lat, sn * accel + c * lat, 0.0),
            yaw_rate=omega, speed=v)
        return self._state


# --------------------------------------------------------------------------- multirotor
@dataclass(frozen=True)
class MultirotorParams:
    """A ~1 kg quadrotor, 400 mm between rotors (the odometry paper's custom platform).

    Velocity loop: the commanded acceleration is ``(v_sp - v) / velocity_tau`` clipped to
    ``max_accel`` horizontally and ``max_vertical_accel`` vertically; the thrust (attitude)
    loop follows it with time constant ``attitude_tau``. Attitude from the horizontal thrust
    acceleration ``a`` expressed in the yaw-aligned heading frame (forward f, left l):
    ``pitch = atan(a_f / g)`` (positive pitch is nose down, tilting thrust forward),
    ``roll = -atan(a_l / g)`` (positive roll tilts thrust to the right) -- the small-angle
    multirotor relation, exact for single-axis tilts. Wind gusts are a seeded horizontal
    Ornstein-Uhlenbeck disturbance acceleration (std ``gust_accel_std``, time constant
    ``gust_tau``) that the velocity loop then corrects, so gusts show up in roll and pitch.
    """

    radius: float = param(0.30, "collision radius incl. propellers (m)", gt=0, le=5)
    half_height: float = param(0.10, "collision half height (m)", gt=0, le=5)
    max_speed: float = param(10.0, "horizontal speed limit of the vehicle (m/s)", gt=0, le=50)
    max_climb_rate: float = param(3.0, "vertical speed limit (m/s)", gt=0, le=20)
    max_accel: float = param(4.0, "horizontal acceleration limit (m/s^2, ~22 deg tilt)", gt=0, le=30)
    max_vertical_accel: float = param(3.0, "vertical acceleration limit (m/s^2)", gt=0, le=30)
    velocity_tau: float = param(0.8, "velocity-loop time constant (s)", gt=0, le=20)
    attitude_tau: float = param(0.08, "thrust/attitude-loop time constant (s)", gt=0, le=5)
    max_yaw_rate: float = param(1.0, "yaw-rate limit (rad/s)", gt=0, le=10)
    yaw_tau: float = param(0.15, "yaw-rate first-order time constant (s)", gt=0, le=10)
    gust_accel_std: float = param(0.0, "wind-gust disturbance std (m/s^2); 0 = calm", ge=0, le=20)
    gust_tau: float = param(2.0, "wind-gust correlation time (s)", gt=0, le=600)


class Multirotor:
    """Point-mass multirotor with a velocity loop, attitude from the thrust direction, a
    first-order yaw-rate response and optional seeded wind gusts (see :class:`MultirotorParams`).
    Integration is semi-implicit Euler (run it at 100-200 Hz)."""

    def __init__(self, params: MultirotorParams | None = None) -> None:
        self.params = params or MultirotorParams()
        validate(self.params)
        self._state = VehicleState()
        self._rng = as_generator(0)
        self._thrust = np.zeros(3)  # commanded (thrust) acceleration, world frame
        self._gust = np.zeros(3)
        self._v = np.zeros(3)

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def footprint(self) -> CircleFootprint:
        p = self.params
        return CircleFootprint(radius=p.radius, z_min=-p.half_height, z_max=p.half_height,
                               step_height=-p.half_height)

    def reset(self, state: VehicleState, *, seed: RngLike = None) -> VehicleState:
        state = _check_state(state)
        self._rng = as_generator(seed)
        self._v = state.velocity_world
        self._thrust = np.array(state.acceleration_world)
        self._gust = np.zeros(3)
        roll, pitch = self._tilt(state.yaw)
        self._state = state.replace(roll=roll, pitch=pitch, steering=0.0,
                                    speed=float(np.linalg.norm(self._v)))
        rot = self._state.rotation
        self._state = self._state.replace(velocity_body=tuple(rot.T @ self._v))
        return self._state

    def _tilt(self, yaw: float) -> tuple[float, float]:
        c, s = math.cos(yaw), math.sin(yaw)
        a_f = c * self._thrust[0] + s * self._thrust[1]
        a_l = -s * self._thrust[0] + c * self._thrust[1]
        return -math.atan(a_l / GRAVITY), math.atan(a_f / GRAVITY)

    def step(self, command: MultirotorCommand, dt: float) -> VehicleState:
        _check_command(command, (MultirotorCommand,), "Multirotor")
        dt = _check_dt(dt)
        p, s = self.params, self._state
        v_sp = np.array([command.vx, command.vy, command.vz])
        h = math.hypot(v_sp[0], v_sp[1])
        if h > p.max_speed:
            v_sp[:2] *= p.max_speed / h
        v_sp[2] = float(np.clip(v_sp[2], -p.max_climb_rate, p.max_climb_rate))
        a_cmd = (v_sp - self._v) / p.velocity_tau
        ah = math.hypot(a_cmd[0], a_cmd[1])
        if ah > p.max_accel:
            a_cmd[:2] *= p.max_accel / ah
        a_cmd[2] = float(np.clip(a_cmd[2], -p.max_vertical_accel, p.max_vertical_accel))
        self._thrust = a_cmd + (self._thrust - a_cmd) * math.exp(-dt / p.attitude_tau)
        if p.gust_accel_std > 0:
            phi = math.exp(-dt / p.gust_tau)
            noise = np.zeros(3)
            noise[:2] = self._rng.standard_normal(2)
            self._gust = phi * self._gust + math.sqrt(1 - phi * phi) * p.gust_accel_std * noise
        accel = self._thrust + self._gust
        v_new = self._v + accel * dt
        pos = np.array(s.position) + 0.5 * (self._v + v_new) * dt
        self._v = v_new
        yaw_rate_sp = float(np.clip(command.yaw_rate, -p.max_yaw_rate, p.max_yaw_rate))
        r_new, dyaw = _lag(s.yaw_rate, yaw_rate_sp, dt, p.yaw_tau)
        yaw = float(wrap_angle(s.yaw + dyaw))
        roll, pitch = self._tilt(yaw)
        omega = _euler_rates_to_body(roll, pitch, (roll - s.roll) / dt, (pitch - s.pitch) / dt, dyaw / dt)
        rot = euler_to_matrix(roll, pitch, yaw)
        self._state = VehicleState(
            t=s.t + dt, position=tuple(pos), roll=roll, pitch=pitch, yaw=yaw,
            velocity_body=tuple(rot.T @ v_new), angular_velocity_body=omega,
            acceleration_world=tuple(accel), yaw_rate=r_new, speed=float(np.linalg.norm(v_new)))
        return self._state


def rectangle_waypoints(length: float = 50.0, width: float = 25.0, altitude: float = 5.0, *,
                        origin_xy: tuple[float, float] = (0.0, 0.0), yaw: float = 0.0,
                        laps: int = 1) -> np.ndarray:
    """Corners of a ``length`` x ``width`` m rectangle at ``altitude`` m, flown counter-clockwise
    from ``origin_xy`` (first leg along heading ``yaw``), closed, repeated ``laps`` times.

    Returns
    -------
    ndarray of shape (4 * laps + 1, 3), float64, m, world frame (the first corner repeated last)
    """
    if not (length > 0 and width > 0 and laps >= 1):
        raise InputError(f"rectangle needs length, width > 0 and laps >= 1, got {length}, {width}, {laps}")
    local = np.array([[0.0, 0.0], [length, 0.0], [length, width], [0.0, width]])
    c, s = math.cos(yaw), math.sin(yaw)
    xy = local @ np.array([[c, s], [-s, c]]) + np.asarray(origin_xy, dtype=float)
    corners = np.column_stack([xy, np.full(4, float(altitude))])
    return np.vstack([np.tile(corners, (laps, 1)), corners[:1]])


class MultirotorWaypointController:
    """Fly through waypoints at up to ``speed`` m/s, stop at each, yaw to the heading of the next
    leg, then go on -- the odometry paper's automated rectangle with a 90 deg yaw at each corner.

    A plain callable for :func:`focalnav.world.sim.simulate`:
    ``controller(t, state, readings) -> MultirotorCommand``; ``reset()`` restarts the mission.
    Between waypoints the velocity setpoint points at the target with magnitude
    ``min(speed, sqrt(2 * decel * distance), distance * gain)`` (so it arrives without
    overshoot); the yaw is held at the current leg's heading (the vehicle flies nose first).

    Parameters
    ----------
    waypoints : array_like of shape (K, 3), m, world frame
    yaws : array_like of shape (K,), rad, optional
        Heading to take at each waypoint; default: the heading of the leg that leaves it (the
        last waypoint keeps the last leg's heading).
    """

    def __init__(self, waypoints: Sequence[Sequence[float]] | np.ndarray, *,
                 yaws: Sequence[float] | np.ndarray | None = None, speed: float = 3.0,
                 acceptance_radius: float = 0.3, yaw_tolerance: float = math.radians(2.0),
                 yaw_rate: float = 0.8, yaw_gain: float = 2.0, decel: float = 1.5,
                 gain: float = 1.5) -> None:
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) < 1 or not np.isfinite(wp).all():
            raise InputError(f"waypoints must be a finite (K, 3) array, got shape {wp.shape}")
        for name, value in (("speed", speed), ("acceptance_radius", acceptance_radius),
                            ("yaw_tolerance", yaw_tolerance), ("yaw_rate", yaw_rate),
                            ("yaw_gain", yaw_gain), ("decel", decel), ("gain", gain)):
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"{name} must be > 0, got {value}")
        self.waypoints = wp
        if yaws is None:
            legs = np.diff(wp[:, :2], axis=0)
            heads = np.arctan2(legs[:, 1], legs[:, 0]) if len(legs) else np.zeros(0)
            yaws = np.append(heads, heads[-1] if len(heads) else 0.0)
        self.yaws = np.asarray(yaws, dtype=float).reshape(-1)
        if self.yaws.shape != (len(wp),) or not np.isfinite(self.yaws).all():
            raise InputError(f"yaws must be {len(wp)} finite angles, got shape {self.yaws.shape}")
        self.speed, self.acceptance_radius, self.yaw_tolerance = speed, acceptance_radius, yaw_tolerance
        self.yaw_rate, self.yaw_gain, self.decel, self.gain = yaw_rate, yaw_gain, decel, gain
        self.reset()

    def reset(self) -> None:
        self.index = 0
        self.turning = False
        self._hold_yaw: float | None = None
        self.reached_times: list[float] = []

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def __call__(self, t: float, state: VehicleState, readings: Any = None) -> MultirotorCommand:
        if self._hold_yaw is None:
            self._hold_yaw = state.yaw
        target_index = min(self.index, len(self.waypoints) - 1)
        offset = self.waypoints[target_index] - state.position_xyz
        dist = float(np.linalg.norm(offset))
        if not self.done and not self.turning and dist < self.acceptance_radius:
            self.turning = True
            self.reached_times.append(float(t))
            self._hold_yaw = float(self.yaws[self.index])
        yaw_err = float(wrap_angle(self._hold_yaw - state.yaw))
        if self.turning and abs(yaw_err) < self.yaw_tolerance:
            self.turning = False
            self.index += 1
        if self.turning or self.done:  # hover on the waypoint
            vel = offset * self.gain
        else:
            mag = min(self.speed, math.sqrt(2 * self.decel * dist), dist * self.gain)
            vel = offset / max(dist, 1e-12) * mag
        yaw_rate = float(np.clip(self.yaw_gain * yaw_err, -self.yaw_rate, self.yaw_rate))
        return MultirotorCommand(float(vel[0]), float(vel[1]), float(vel[2]), yaw_rate)


# --------------------------------------------------------------------------- registry
VEHICLE_PARAMS: dict[str, type] = {"ackermann-car": AckermannParams, "diff-rover": DiffRoverParams,
                                   "multirotor": MultirotorParams, "offroad-car": OffroadParams}
_VEHICLE_CLASSES: dict[str, type] = {"ackermann-car": AckermannCar, "diff-rover": DiffRover,
                                     "multirotor": Multirotor, "offroad-car": OffroadCar}


def make_vehicle(kind: str, params: Any = None, **overrides: Any) -> Any:
    """A vehicle by kind (``ackermann-car``, ``diff-rover``, ``multirotor``, ``offroad-car``;
    the names :mod:`focalnav.world.scenarios` uses), with ``params`` or default params changed
    by ``overrides`` (unknown keys and out-of-range values raise ConfigError)."""
    if kind not in _VEHICLE_CLASSES:
        raise ConfigError(f"unknown vehicle {kind!r} (known: {', '.join(_VEHICLE_CLASSES)})")
    cls = VEHICLE_PARAMS[kind]
    if params is None or overrides:
        base = dataclasses.asdict(params) if params is not None else {}
        params = from_mapping(cls, {**base, **overrides})
    elif not isinstance(params, cls):
        raise ConfigError(f"vehicle {kind!r} needs {cls.__name__}, got {type(params).__name__}")
    return _VEHICLE_CLASSES[kind](params)


__all__ = ["GRAVITY", "VEHICLE_PARAMS", "AckermannCar", "AckermannParams", "CarCommand",
           "DiffRover", "DiffRoverParams", "Multirotor", "MultirotorCommand", "MultirotorParams",
           "MultirotorWaypointController", "OffroadCar", "OffroadParams", "TwistCommand", "Vehicle",
           "VehicleState", "WheelCommand", "make_vehicle", "rectangle_waypoints"]
