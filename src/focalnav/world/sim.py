"""A deterministic fixed-rate simulation loop, and simple scripted controllers.

:func:`simulate` steps a vehicle through a static scene at ``rate_hz``. At every step k
(``t = t0 + k dt``, the vehicle's own clock) it: checks the footprint for collisions, reads every
sensor, renders frames (every ``frame_every`` steps, through ``frame_fn``), records, stops if
it collided and ``stop_on_collision``, asks the controller for a command and steps the
vehicle. Sensors read the state of the same step; the command acts over the next ``dt``.

Seeding: the vehicle's and each sensor's generator come from
``numpy.random.SeedSequence(seed, spawn_key=...)`` -- the vehicle's key is ``(0,)``, a sensor's
``(1, crc32(name))`` -- so the noise of one sensor depends only on the seed and its name:
adding, removing or reordering other sensors does not change it. Same seed, same episode bit
for bit.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from focalnav.core.config import to_mapping
from focalnav.core.errors import InputError
from focalnav.core.geometry import wrap_angle
from focalnav.world.collision import CircleFootprint, CollisionChecker, Footprint, RectFootprint
from focalnav.world.episode import Episode
from focalnav.world.scene import Scene
from focalnav.world.sensors import reading_fields
from focalnav.world.vehicles import CarCommand, TwistCommand, VehicleState

Controller = Callable[[float, VehicleState, Mapping[str, Any]], Any]
FrameFn = Callable[[float, VehicleState], Mapping[str, np.ndarray]]

_DEFAULT = object()


def component_seed(seed: int, *key: int) -> np.random.Generator:
    """The generator of one component of a run: ``SeedSequence(seed, spawn_key=key)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def sensor_rng(seed: int, name: str) -> np.random.Generator:
    """The generator :func:`simulate` gives sensor ``name`` for ``seed``."""
    return component_seed(seed, 1, zlib.crc32(name.encode("utf-8")))


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _positive(name: str, value: Any) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a finite number > 0, got {value}")
    return value


def _columns(prefix: str, reading: Any) -> dict[str, Any]:
    out = {}
    for name, value in reading_fields(reading).items():
        out[f"{prefix}.{name}" if name else prefix] = value
    return out


def simulate(scene: Scene | Callable[[float], Scene], vehicle: Any, initial_state: VehicleState, controller: Controller, *,
             rate_hz: float, duration_s: float, sensors: Mapping[str, Any] | None = None,
             seed: int = 0, frame_fn: FrameFn | None = None, frame_every: int = 1,
             stop_on_collision: bool = True, footprint: Footprint | object | None = _DEFAULT,
             metadata: Mapping[str, Any] | None = None) -> Episode:
    """Run ``vehicle`` from ``initial_state`` for ``duration_s`` at ``rate_hz`` and record it.

    Parameters
    ----------
    scene : Scene, or a callable ``scene(t) -> Scene`` for moving obstacles (e.g.
        ``scenario.scene`` bound to a seed); collisions and sensors use the scene at each step
    vehicle : a vehicle of :mod:`focalnav.world.vehicles` (``reset``, ``step``, ``footprint``)
    initial_state : VehicleState
    controller : callable ``(t, state, readings) -> command``
        ``readings`` maps sensor names to this step's readings. If it has ``reset()`` that is
        called first.
    rate_hz, duration_s : the loop rate (Hz) and length (s); ``round(duration_s * rate_hz) + 1``
        steps are recorded (t = 0 .. duration) unless a collision stops the run.
    sensors : mapping name -> sensor (``reset(rng)`` and ``read(scene, state, rng)``)
    seed : int, the seed of all randomness of the run (vehicle disturbances and sensor noise)
    frame_fn : callable ``(t, state) -> {camera name: image array}``, optional
        Called every ``frame_every`` steps (from step 0); plug the renderer in here.
    stop_on_collision : bool, end the episode at the first step in collision (recorded)
    footprint : RectFootprint, CircleFootprint or None
        Default: ``vehicle.footprint``; None turns collision checks off.
    metadata : extra JSON-compatible metadata (e.g. ``{"scenario": "proximity-train-v1"}``)

    Returns
    -------
    Episode
        ``truth`` holds ``rpy`` (N, 3), ``velocity_body`` (N, 3), ``angular_velocity_body``
        (N, 3), ``acceleration_world`` (N, 3), ``yaw_rate``, ``speed``, ``steering`` (N,),
        ``collision.collided`` (N,) bool, ``collision.object_id`` (N,) int64,
        ``collision.signed_distance_m`` (N,) (inf where nothing counts; all absent without a
        footprint) and ``command.<field>`` (N,) for dataclass commands (NaN on the last step).
    """
    seed = _check_seed(seed)
    rate_hz = _positive("rate_hz", rate_hz)
    duration_s = _positive("duration_s", duration_s)
    if isinstance(frame_every, bool) or not isinstance(frame_every, (int, np.integer)) or frame_every < 1:
        raise InputError(f"frame_every must be an integer >= 1, got {frame_every!r}")
    scene_at = scene if callable(scene) and not isinstance(scene, Scene) else None
    if scene_at is None and not isinstance(scene, Scene):
        raise InputError(f"scene must be a Scene or a callable t -> Scene, got {type(scene).__name__}")
    if not isinstance(initial_state, VehicleState):
        raise InputError(f"initial_state must be a VehicleState, got {type(initial_state).__name__}")
    if not callable(controller):
        raise InputError("controller must be callable as controller(t, state, readings)")
    sensors = dict(sensors or {})
    for name, sensor in sensors.items():
        if not isinstance(name, str) or not name or "/" in name or "." in name:
            raise InputError(f"sensor names must be non-empty strings without '/' or '.', got {name!r}")
        if not hasattr(sensor, "read"):
            raise InputError(f"sensor {name!r} has no read(scene, state, rng) method")
    if footprint is _DEFAULT:
        footprint = getattr(vehicle, "footprint", None)
    if footprint is not None and not isinstance(footprint, (RectFootprint, CircleFootprint)):
        raise InputError(f"footprint must be a RectFootprint, CircleFootprint or None, got {type(footprint).__name__}")
    if scene_at is not None:
        scene = scene_at(float(initial_state.t))
        if not isinstance(scene, Scene):
            raise InputError(f"scene(t) must return a Scene, got {type(scene).__name__}")
    checker = CollisionChecker(scene, footprint) if footprint is not None else None

    dt = 1.0 / rate_hz
    n_steps = round(duration_s * rate_hz) + 1
    state = vehicle.reset(initial_state, seed=component_seed(seed, 0))
    rngs = {name: sensor_rng(seed, name) for name in sensors}
    for name, sensor in sensors.items():
        if hasattr(sensor, "reset"):
            sensor.reset(rngs[name])
    if hasattr(controller, "reset"):
        controller.reset()

    times, positions, quats = [], [], []
    truth: dict[str, list[Any]] = {k: [] for k in ("rpy", "velocity_body", "angular_velocity_body",
                                                    "acceleration_world", "yaw_rate", "speed", "steering")}
    if checker is not None:
        truth.update({"collision.collided": [], "collision.object_id": [], "collision.signed_distance_m": []})
    reading_cols: dict[str, list[Any]] = {}
    commands: list[Any] = []
    frames: dict[str, list[np.ndarray]] = {}
    frame_times: list[float] = []
    collided_at: float | None = None
    collision_object = 0

    for k in range(n_steps):
        t = state.t
        if scene_at is not None and k > 0:
            scene = scene_at(t)
            if not isinstance(scene, Scene):
                raise InputError(f"scene(t) must return a Scene, got {type(scene).__name__}")
            if checker is not None:
                checker = CollisionChecker(scene, checker.footprint)
        hit = checker.check(state) if checker is not None else None
        readings = {name: sensor.read(scene, state, rngs[name]) for name, sensor in sensors.items()}
        if frame_fn is not None and k % frame_every == 0:
            images = frame_fn(t, state)
            if not isinstance(images, Mapping):
                raise InputError(f"frame_fn must return a dict camera -> image, got {type(images).__name__}")
            if frames and set(images) != set(frames):
                raise InputError(f"frame_fn returned cameras {sorted(images)}, earlier {sorted(frames)}")
            for cam, img in images.items():
                frames.setdefault(cam, []).append(np.asarray(img))
            frame_times.append(t)

        times.append(t)
        positions.append(state.position)
        quats.append(state.quat_wxyz)
        truth["rpy"].append((state.roll, state.pitch, state.yaw))
        for key in ("velocity_body", "angular_velocity_body", "acceleration_world", "yaw_rate", "speed", "steering"):
            truth[key].append(getattr(state, key))
        if hit is not None:
            truth["collision.collided"].append(hit.collided)
            truth["collision.object_id"].append(hit.object_id)
            truth["collision.signed_distance_m"].append(hit.signed_distance_m)
        for name, reading in readings.items():
            for key, value in _columns(name, reading).items():
                reading_cols.setdefault(key, []).append(value)

        if hit is not None and hit.collided and collided_at is None:
            collided_at, collision_object = t, hit.object_id
            if stop_on_collision:
                break
        if k == n_steps - 1:
            break
        command = controller(t, state, readings)
        commands.append(command)
        state = vehicle.step(command, dt)

    n = len(times)
    truth_arrays = {k: np.array(v, dtype=bool if k == "collision.collided" else
                                np.int64 if k == "collision.object_id" else float)
                    for k, v in truth.items()}
    truth_arrays.update(_command_columns(commands, n))
    readings_arrays = {k: np.array(v) for k, v in reading_cols.items()}
    meta: dict[str, Any] = {
        "scenario": scene.name, "seed": seed, "rate_hz": rate_hz, "duration_s": duration_s,
        "n_steps": n, "vehicle": type(vehicle).__name__,
        "vehicle_params": _plain(getattr(vehicle, "params", None)),
        "sensors": {name: {"type": type(s).__name__, "config": _plain(getattr(s, "config", None))}
                    for name, s in sensors.items()},
        "footprint": _plain(footprint), "collided": collided_at is not None,
        "collision_time_s": collided_at, "collision_object_id": collision_object,
        "stopped_on_collision": bool(stop_on_collision and collided_at is not None),
        "frame_every": int(frame_every)}
    meta.update(dict(metadata or {}))
    return Episode(timestamps=np.array(times), positions_xyz=np.array(positions),
                   quat_wxyz=np.array(quats), readings=readings_arrays, truth=truth_arrays,
                   frames={cam: np.stack(imgs) for cam, imgs in frames.items()},
                   frame_timestamps=np.array(frame_times, dtype=float), metadata=meta)


def _plain(obj: Any) -> Any:
    if obj is None:
        return None
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"type": type(obj).__name__, **to_mapping(obj)}
    return repr(obj)


def _command_columns(commands: Sequence[Any], n: int) -> dict[str, np.ndarray]:
    if not commands or not all(dataclasses.is_dataclass(c) for c in commands):
        return {}
    names: list[str] = []
    for c in commands:
        for f in dataclasses.fields(c):
            if f.name not in names:
                names.append(f.name)
    out = {}
    for name in names:
        col = np.full(n, np.nan)
        for i, c in enumerate(commands[:n]):
            col[i] = float(getattr(c, name, np.nan))
        out[f"command.{name}"] = col
    return out


# --------------------------------------------------------------------------- controllers
class ConstantController:
    """Always the same command: ``ConstantController(CarCommand(0.2, 1.0))``."""

    def __init__(self, command: Any) -> None:
        self.command = command

    def __call__(self, t: float, state: VehicleState, readings: Any = None) -> Any:
        return self.command


class CarWaypointController:
    """Pure-pursuit waypoint follower for the cars (``CarCommand``) or the rover
    (``TwistCommand``, ``rover=True``).

    Steers at the point ``lookahead`` m ahead along the polyline of ``waypoints``:
    ``steer = atan(2 L sin(alpha) / lookahead)`` (alpha: the bearing of that point in the body
    frame, L: ``wheelbase``); the rover gets ``omega = 2 v sin(alpha) / lookahead``. Speed
    ``speed`` until within ``goal_radius`` of the last waypoint (then 0), or around again with
    ``loop``.

    Parameters
    ----------
    waypoints : array_like of shape (K, 2) or (K, 3), m, world frame (z ignored)
    """

    def __init__(self, waypoints: Sequence[Sequence[float]] | np.ndarray, *, speed: float = 1.0,
                 lookahead: float = 0.6, wheelbase: float = 0.26, goal_radius: float = 0.2,
                 loop: bool = False, rover: bool = False) -> None:
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] not in (2, 3) or len(wp) < 1 or not np.isfinite(wp).all():
            raise InputError(f"waypoints must be a finite (K, 2) or (K, 3) array, got shape {wp.shape}")
        for name, value in (("speed", speed), ("lookahead", lookahead), ("wheelbase", wheelbase),
                            ("goal_radius", goal_radius)):
            _positive(name, value)
        self.waypoints = wp[:, :2]
        if loop:
            self.waypoints = np.vstack([self.waypoints, self.waypoints[:1]])
        self.speed, self.lookahead, self.wheelbase = float(speed), float(lookahead), float(wheelbase)
        self.goal_radius, self.loop, self.rover = float(goal_radius), bool(loop), bool(rover)
        self.reset()

    def reset(self) -> None:
        self.segment = 0
        self.done = False

    def _target(self, p: np.ndarray) -> np.ndarray:
        wp = self.waypoints
        if len(wp) == 1:
            return wp[0]
        # advance the segment while the next one is closer
        while self.segment < len(wp) - 2:
            a, b = wp[self.segment], wp[self.segment + 1]
            ab = b - a
            u = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0, 1))
            if u < 1.0 and np.linalg.norm(p - b) > self.lookahead:
                break
            self.segment += 1
        for i in range(self.segment, len(wp) - 1):
            b = wp[i + 1]
            if np.linalg.norm(b - p) >= self.lookahead:
                a = wp[i]
                ab = b - a
                # the point of segment i at distance `lookahead` from p, farthest along
                fa = a - p
                qa, qb, qc = ab @ ab, 2 * fa @ ab, fa @ fa - self.lookahead ** 2
                disc = qb * qb - 4 * qa * qc
                u = (-qb + math.sqrt(max(disc, 0.0))) / (2 * qa) if qa > 0 else 1.0
                return a + float(np.clip(u, 0.0, 1.0)) * ab
        return wp[-1]

    def __call__(self, t: float, state: VehicleState, readings: Any = None) -> CarCommand | TwistCommand:
        p = np.array(state.position[:2])
        if self.loop and self.segment >= len(self.waypoints) - 2 and \
                np.linalg.norm(p - self.waypoints[-1]) < self.lookahead:
            self.segment = 0
        if not self.loop and np.linalg.norm(p - self.waypoints[-1]) < self.goal_radius:
            self.done = True
        if self.done:
            return TwistCommand(0.0, 0.0) if self.rover else CarCommand(0.0, 0.0)
        target = self._target(p)
        d = target - p
        alpha = float(wrap_angle(math.atan2(d[1], d[0]) - state.yaw))
        dist = max(float(np.linalg.norm(d)), 1e-6)
        if self.rover:
            return TwistCommand(self.speed, 2 * self.speed * math.sin(alpha) / dist)
        return CarCommand(math.atan(2 * self.wheelbase * math.sin(alpha) / dist), self.speed)


__all__ = ["CarWaypointController", "ConstantController", "Controller", "FrameFn",
           "component_seed", "sensor_rng", "simulate"]
