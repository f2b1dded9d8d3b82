"""Proximity system, part 2a: the training data set (``proximity-dataset-v1``).

The proximity paper logged the 40 on-sensor features and three IR proximity sensors while a
person drove the RC car around the training rooms; the car's yaw followed a random plan so
that it would not give the obstacles away. Here a scripted "human" (:class:`HumanDriver`)
drives the car instead:

- **what it sees**: the true distances along a horizontal fan of rays (31 rays over +-90 deg,
  at the IR sensors' height, cast with :class:`~focalnav.world.rangecast.RangeCaster`; IR-dark
  surfaces are *seen*, as a person sees them). It does **not** use the IR readings passed to
  the controller, so the data set's targets do not drive its own inputs.
- **reaction delay**: it acts on what it saw ``reaction_s`` (default 0.25 s) ago;
- **noise**: a seeded Ornstein-Uhlenbeck steering wobble (std ``steer_noise_rad``) and a
  seeded, slowly varying throttle between ``min_speed`` and ``max_speed`` (0.9-1.9 m/s),
  slowed near obstacles;
- **plan**: seeded random goal points in the room's free space, replanned when reached (or
  after ``replan_s``); it heads for the goal through the free direction of the fan nearest
  to it (a gap follower), so yaw follows the plan, not only the obstacles. With probability
  ``near_goal_p`` (default 0.5) a goal is placed ``near_goal_m`` (0.3-0.5 m) from a box or
  wall, so the car drives up to obstacles and the IR sensors see them often enough to learn
  from (about 23% of steps with some reading < 0.8 m over seeded 10 s runs, 15% without;
  ``near_goal_p=0`` gives the earlier open-space plan). When boxed in
  (free distance ahead < ``stuck_m``) it reverses for ``reverse_s`` with the wheel turned.

:func:`collect_trial` drives one trial at 50 Hz, renders the ``ppa`` camera every step, runs
:class:`~focalnav.systems.proximity.ProximityFeatures` on it and records features, IR
readings and ground truth with the same timestamps (IR and camera read the state of the same
step). A collision ends the trial (``stop_on_collision``), as it would end a real run; the
last step is then flagged in ``collisions``.

On disk (:func:`collect_dataset`): one NPZ per trial (``trial-<index>.npz``, no pickle, atomic
temp file + :func:`os.replace`) and ``manifest.json`` with the spec and the trial plan.
Collection is resumable: valid trial files are loaded, missing ones collected. A file that
is corrupt, or whose contents do not match the plan, raises :class:`InputError` naming it
(delete it and rerun to recollect it): nothing the user may want is overwritten silently.
"""

from __future__ import annotations

import json
import math
import time
import zipfile
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import wrap_angle
from focalnav.core.imageio import write_npz, write_text_atomic
from focalnav.systems.proximity import FEATURE_TYPES, ProximityFeatures, mirror
from focalnav.world.rangecast import RangeCaster
from focalnav.world.scenarios import get_scenario
from focalnav.world.scene import Box, Scene
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import simulate
from focalnav.world.vehicles import AckermannParams, CarCommand, VehicleState, make_vehicle

#: IR sensors in data-set column order: left (+30 deg), centre (0 deg), right (-30 deg).
IR_NAMES = ("ir-left", "ir-centre", "ir-right")
SCENARIOS = ("proximity-train-room-a-v1", "proximity-train-room-b-v1")
FORMAT = "focalnav-proximity-trial"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


# --------------------------------------------------------------------------- the driver
@dataclass(frozen=True)
class DriverConfig:
    """Parameters of :class:`HumanDriver` (stated choices; the paper's driver was a person)."""

    reaction_s: float = 0.25
    steer_noise_rad: float = 0.06
    steer_noise_tau_s: float = 0.5
    min_speed: float = 0.9
    max_speed: float = 1.9
    speed_tau_s: float = 2.0
    memory_s: float = 1.5
    horizon_m: float = 1.6
    margin_m: float = 0.08
    reverse_speed: float = 0.6
    n_rays: int = 31
    fov_deg: float = 180.0
    eye_xyz: tuple[float, float, float] = (0.2, 0.0, 0.08)
    see_m: float = 3.0
    slow_m: float = 0.8
    stuck_m: float = 0.5
    reverse_s: float = 0.8
    goal_reached_m: float = 0.6
    replan_s: float = 8.0
    goal_margin_m: float = 0.6
    lookahead_m: float = 0.8
    near_goal_p: float = 0.5
    near_goal_m: tuple[float, float] = (0.3, 0.5)

    def __post_init__(self) -> None:
        if not (0 <= self.reaction_s <= 2 and self.steer_noise_rad >= 0 and self.n_rays >= 3
                and 0 < self.min_speed <= self.max_speed and self.see_m > 0
                and 0 <= self.near_goal_p <= 1 and 0 < self.near_goal_m[0] <= self.near_goal_m[1]):
            raise InputError(f"invalid DriverConfig: {self}")


class HumanDriver:
    """A scripted "human" driver for the RC car: ``driver(t, state, readings) -> CarCommand``.

    Parameters
    ----------
    scene : Scene, the room it drives in (it casts its own rays: what a person sees)
    seed : seed of its plan, noise and throttle profile
    config : DriverConfig
    params : AckermannParams of the car (steering limit, wheelbase)

    ``reversals`` counts the escape manoeuvres, ``goals`` the plan's goal points so far.
    """

    def __init__(self, scene: Scene, *, seed: int = 0, config: DriverConfig | None = None,
                 params: AckermannParams | None = None) -> None:
        self.scene = scene
        self.seed = int(seed)
        self.config = config or DriverConfig()
        self.params = params or AckermannParams()
        self._caster = RangeCaster(scene)
        cfg = self.config
        self._angles = np.deg2rad(np.linspace(-cfg.fov_deg / 2, cfg.fov_deg / 2, cfg.n_rays))
        self._bounds = _free_bounds(scene)
        self._boxes = [p for p in scene.primitives if isinstance(p, Box)]
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(7,)))
        self._seen: deque[tuple[float, np.ndarray]] = deque()  # (time, world points seen)
        self._noise = 0.0
        self._speed_level = float(self._rng.uniform(0, 1))
        self._goal: np.ndarray | None = None
        self._goal_t = 0.0
        self._reverse_until = -1.0
        self._reverse_steer = 0.0
        self._last_t: float | None = None
        self.reversals = 0
        self.goals: list[tuple[float, float]] = []

    # ------------------------------------------------------------------ perception
    def look(self, state: VehicleState) -> np.ndarray:
        """True distances (m, capped at ``see_m``) along the fan of rays, body angles
        ``self._angles`` (rad, + left), from the eye point."""
        cfg = self.config
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        ex, ey, ez = cfg.eye_xyz
        x, y = state.position[0], state.position[1]
        origin = np.array([x + c * ex - s * ey, y + s * ex + c * ey, state.position[2] + ez])
        a = state.yaw + self._angles
        dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        d = self._caster.distances(np.broadcast_to(origin, dirs.shape), dirs,
                                   max_distance=cfg.see_m, skip_ground=True)
        return np.minimum(d, cfg.see_m)

    # ------------------------------------------------------------------ plan
    def _new_goal(self, p: np.ndarray, t: float) -> None:
        x0, x1, y0, y1 = self._bounds
        cfg = self.config
        m = cfg.goal_margin_m
        best = None
        tall = [b for b in self._boxes if b.size[2] > self.params.ground_clearance]
        if cfg.near_goal_p > 0 and self._rng.uniform() < cfg.near_goal_p:
            # a goal beside a box or wall: the car drives up to it (obstacles within IR range)
            lo, hi = cfg.near_goal_m
            for _ in range(200):
                g = np.array([self._rng.uniform(x0 + lo, x1 - lo), self._rng.uniform(y0 + lo, y1 - lo)])
                if np.linalg.norm(g - p) < 1.5:
                    continue
                d = min(_box_distance(b, g) for b in tall) if tall else np.inf
                if lo <= d <= hi:
                    best = g
                    break
        for _ in range(0 if best is not None else 50):
            g = np.array([self._rng.uniform(x0 + m, x1 - m), self._rng.uniform(y0 + m, y1 - m)])
            if np.linalg.norm(g - p) < 1.5:
                continue
            if all(_box_distance(b, g) > m for b in self._boxes if b.size[2] > self.params.ground_clearance):
                best = g
                break
        if best is None:
            best = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        self._goal, self._goal_t = best, t
        self.goals.append((float(best[0]), float(best[1])))

    # ------------------------------------------------------------------ control
    def _points(self, state: VehicleState, distances: np.ndarray) -> np.ndarray:
        """World (x, y) of the surfaces a look hit (rays that ran out of sight dropped)."""
        cfg = self.config
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        ex, ey, _ = cfg.eye_xyz
        ox, oy = state.position[0] + c * ex - s * ey, state.position[1] + s * ex + c * ey
        hit = distances < cfg.see_m - 1e-9
        a = state.yaw + self._angles[hit]
        return np.column_stack([ox + distances[hit] * np.cos(a), oy + distances[hit] * np.sin(a)])

    def _arcs(self, state: VehicleState, steers: np.ndarray, lengths: np.ndarray,
              points: np.ndarray) -> np.ndarray:
        """Clearance (m) of the car's body to ``points`` at each distance ``lengths`` (signed:
        negative = backwards) along the arc of each steering angle: (n_steers, n_lengths)."""
        par = self.params
        if len(points) == 0:
            return np.full((len(steers), len(lengths)), np.inf)
        k = np.tan(steers)[:, None] / par.wheelbase
        s = lengths[None, :]
        dyaw = k * s
        small = np.abs(dyaw) < 1e-9
        chord = np.where(small, s, s * np.sinc(dyaw / (2 * np.pi)))
        mid = state.yaw + dyaw / 2
        x = state.position[0] + chord * np.cos(mid)
        y = state.position[1] + chord * np.sin(mid)
        yaw = state.yaw + dyaw
        front = par.length - par.rear_overhang
        offs = np.linspace(-par.rear_overhang + par.width / 2, front - par.width / 2, 3)
        step = (offs[1] - offs[0]) / 2
        radius = math.hypot(par.width / 2, step)
        cx = x[..., None] + np.cos(yaw)[..., None] * offs
        cy = y[..., None] + np.sin(yaw)[..., None] * offs
        d2 = (cx[..., None] - points[:, 0]) ** 2 + (cy[..., None] - points[:, 1]) ** 2
        return np.sqrt(d2.min(axis=(-1, -2))) - radius

    def __call__(self, t: float, state: VehicleState, readings: Mapping[str, Any] | None = None) -> CarCommand:
        cfg, par = self.config, self.params
        dt = 0.02 if self._last_t is None else max(t - self._last_t, 1e-6)
        self._last_t = t
        self._seen.append((t, self._points(state, self.look(state))))
        while len(self._seen) > 1 and self._seen[0][0] < t - cfg.reaction_s - cfg.memory_s:
            self._seen.popleft()
        # what it saw up to reaction_s ago, remembered for memory_s (world points)
        looks = [pts for (ts, pts) in self._seen if ts <= t - cfg.reaction_s + 1e-9] or [self._seen[0][1]]
        points = np.concatenate(looks[::-1][::3])
        p = np.array(state.position[:2], float)
        if self._goal is None or np.linalg.norm(self._goal - p) < cfg.goal_reached_m or \
                t - self._goal_t > cfg.replan_s:
            self._new_goal(p, t)
        assert self._goal is not None
        # noise processes (exact OU discretisation)
        a = math.exp(-dt / cfg.steer_noise_tau_s)
        self._noise = a * self._noise + cfg.steer_noise_rad * math.sqrt(1 - a * a) * self._rng.standard_normal()
        b = math.exp(-dt / cfg.speed_tau_s)
        self._speed_level = float(np.clip(b * self._speed_level + (1 - b) * 0.5
                                          + 0.35 * math.sqrt(1 - b * b) * self._rng.standard_normal(), 0, 1))
        steers = np.linspace(-par.max_steer, par.max_steer, 9)
        if t < self._reverse_until:
            back = self._arcs(state, np.array([self._reverse_steer]), -np.linspace(0.05, 0.3, 6), points)
            if back.min() > cfg.margin_m / 2:
                return CarCommand(self._reverse_steer, -cfg.reverse_speed)
            self._reverse_until = -1.0
        lengths = np.linspace(0.1, cfg.horizon_m, 15)
        clear = self._arcs(state, steers, lengths, points)
        blocked = clear < cfg.margin_m
        free = np.where(blocked.any(axis=1), lengths[np.argmax(blocked, axis=1)] - lengths[0], cfg.horizon_m)
        if free.max() < cfg.stuck_m:
            back = self._arcs(state, steers[[0, -1]], -np.linspace(0.05, 0.4, 8), points).min(axis=1)
            if back.max() > cfg.margin_m / 2:
                self._reverse_until = t + cfg.reverse_s
                # reversing with the wheel turned away from the goal points the nose to it
                g = self._goal - p
                bearing = float(wrap_angle(math.atan2(g[1], g[0]) - state.yaw))
                pick = 0 if bearing > 0 else 1
                if back[pick] <= cfg.margin_m / 2:
                    pick = 1 - pick
                self._reverse_steer = float(steers[[0, -1]][pick])
                self.reversals += 1
                return CarCommand(self._reverse_steer, -cfg.reverse_speed)
        g = self._goal - p
        bearing = float(wrap_angle(math.atan2(g[1], g[0]) - state.yaw))
        want = math.atan(2 * par.wheelbase * math.sin(bearing) / cfg.lookahead_m)
        if abs(bearing) > math.pi / 2:
            want = math.copysign(par.max_steer, bearing)
        # a person keeps to the way it wants unless that runs into something
        min_clear = np.where(np.isfinite(clear), clear, 10.0).min(axis=1)
        score = (free / cfg.horizon_m) * 3.0 + np.minimum(min_clear, 0.6) - np.abs(steers - want) / par.max_steer
        pick = int(np.argmax(score))
        steer = float(np.clip(steers[pick] + self._noise, -par.max_steer, par.max_steer))
        speed = cfg.min_speed + (cfg.max_speed - cfg.min_speed) * self._speed_level
        room = float(free[pick])
        if room < cfg.slow_m:
            speed = cfg.min_speed * max(room / cfg.slow_m, 0.4)
        return CarCommand(steer, float(speed))


def _free_bounds(scene: Scene) -> tuple[float, float, float, float]:
    """The interior of the room (x0, x1, y0, y1): inside the wall boxes (object ids 10-13
    in the scenario builders; otherwise the extent of all boxes)."""
    walls = [p for p in scene.primitives if isinstance(p, Box) and 10 <= p.object_id <= 13]
    boxes = walls or [p for p in scene.primitives if isinstance(p, Box)]
    if not boxes:
        return (-3.0, 3.0, -3.0, 3.0)
    if walls:
        xs = sorted(b.center[0] for b in walls if b.size[0] < b.size[1])
        ys = sorted(b.center[1] for b in walls if b.size[1] < b.size[0])
        if len(xs) == 2 and len(ys) == 2:
            return (xs[0] + 0.05, xs[1] - 0.05, ys[0] + 0.05, ys[1] - 0.05)
    cx = [b.center[0] for b in boxes]
    cy = [b.center[1] for b in boxes]
    return (min(cx), max(cx), min(cy), max(cy))


def _box_distance(box: Box, p: np.ndarray) -> float:
    """Distance (m) from point p (x, y) to the footprint of a (yawed) box."""
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    dx, dy = p[0] - box.center[0], p[1] - box.center[1]
    qx, qy = abs(c * dx + s * dy) - box.size[0] / 2, abs(-s * dx + c * dy) - box.size[1] / 2
    return float(math.hypot(max(qx, 0), max(qy, 0)) + min(max(qx, qy), 0))


# --------------------------------------------------------------------------- one trial
@dataclass(frozen=True, eq=False)
class ProximityTrial:
    """One logged drive.

    Attributes
    ----------
    scenario_id, seed : the room and the seed of everything (layout, driver, sensor noise, chip)
    rate_hz, duration_s : loop rate (Hz) and requested length (s); a collision ends it sooner
    error : analog error level of the feature pipeline
    timestamps : (T,) float64 s; features, IR and truth rows share them
    features : (T, 40) float32, the pipeline's vectors (order of :mod:`focalnav.systems.proximity`)
    ir : (T, 3) float64 m, IR distance readings, columns :data:`IR_NAMES` (left +30 deg,
        centre, right -30 deg), clipped to the sensor's 0.1-0.8 m
    ir_true : (T, 3) float64 m, the noise-free distance along each IR ray (inf: nothing within
        the sensor's 1.5 m cutoff)
    pose : (T, 3) float64, true (x m, y m, yaw rad) in the world frame
    speed : (T,) float64 m/s, true forward speed
    collisions : (T,) bool, the footprint touches an obstacle (only ever the last step)
    mirrored : bool, made by :func:`mirror_trial`
    """

    scenario_id: str
    seed: int
    rate_hz: float
    duration_s: float
    error: int
    timestamps: np.ndarray
    features: np.ndarray
    ir: np.ndarray
    ir_true: np.ndarray
    pose: np.ndarray
    speed: np.ndarray
    collisions: np.ndarray
    mirrored: bool = False
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        specs = {"timestamps": (np.float64, ()), "features": (np.float32, (40,)),
                 "ir": (np.float64, (3,)), "ir_true": (np.float64, (3,)), "pose": (np.float64, (3,)),
                 "speed": (np.float64, ()), "collisions": (np.bool_, ())}
        n = None
        for name, (dtype, tail) in specs.items():
            arr = np.array(getattr(self, name), dtype=dtype)
            n = len(arr) if n is None else n
            if arr.ndim == 0 or arr.shape != (n, *tail):
                raise InputError(f"ProximityTrial.{name} must have shape ({n}, {', '.join(map(str, tail))}), got {arr.shape}")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "info", json.loads(json.dumps(dict(self.info))))

    def __len__(self) -> int:
        return len(self.timestamps)

    @property
    def collided(self) -> bool:
        return bool(self.collisions.any())

    def equals(self, other: ProximityTrial) -> bool:
        """Bit-for-bit equality of all arrays and fields."""
        if not isinstance(other, ProximityTrial):
            return False
        for f in ("scenario_id", "seed", "rate_hz", "duration_s", "error", "mirrored"):
            if getattr(self, f) != getattr(other, f):
                return False
        return all(getattr(self, k).dtype == getattr(other, k).dtype and
                   getattr(self, k).shape == getattr(other, k).shape and
                   getattr(self, k).tobytes() == getattr(other, k).tobytes() for k in _ARRAYS)


_ARRAYS = ("timestamps", "features", "ir", "ir_true", "pose", "speed", "collisions")


def collect_trial(scenario_id: str, *, seed: int, duration_s: float, rate_hz: float = 50.0,
                  error: int = 0, start_yaw: float | None = None,
                  driver_config: DriverConfig | None = None) -> ProximityTrial:
    """Drive the RC car in ``scenario_id`` (layout ``seed``) with :class:`HumanDriver` and log it.

    The car starts at the scenario's start point (kept clear of boxes) facing ``start_yaw``
    (default: a seeded random heading). Each step renders the scenario's ``ppa`` camera and
    feeds it to a :class:`ProximityFeatures` pipeline (error level ``error``, chip noise from
    ``seed``). Same arguments, same arrays bit for bit.
    """
    sc = get_scenario(scenario_id)
    if sc.vehicle != "ackermann-car":
        raise InputError(f"scenario {scenario_id} is not an RC-car scenario (vehicle {sc.vehicle})")
    mounts = {m.name: m for m in sc.sensors}
    missing = [n for n in IR_NAMES if n not in mounts]
    cams = [m for m in sc.cameras if m.name == "ppa"]
    if missing or not cams:
        raise InputError(f"scenario {scenario_id} lacks the 'ppa' camera or IR sensors {missing}")
    cam = cams[0]
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    scene = sc.scene(seed)
    vehicle = make_vehicle(sc.vehicle)
    if start_yaw is None:
        start_yaw = float(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(8,))).uniform(-np.pi, np.pi))
    x, y, z, _ = sc.start
    state = VehicleState(position=(x, y, z), yaw=float(start_yaw))
    sensors = {n: make_sensor("ir", sensor2body=mounts[n].sensor2body, rate_hz=mounts[n].rate_hz) for n in IR_NAMES}
    driver = HumanDriver(scene, seed=seed, config=driver_config, params=getattr(vehicle, "params", None))
    pipeline = ProximityFeatures(error=error)
    pipeline.reset(seed=seed)
    vectors: list[np.ndarray] = []
    from focalnav.world.preview import render_views

    def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
        irradiance = render_views(sc, cam, st.body2world, t, seed=seed)[cam.name].irradiance
        vectors.append(pipeline.step(irradiance).vector)
        return {}  # features are kept here, not the frames (2500 x 256 KiB per trial)

    start = time.perf_counter()
    ep = simulate(scene, vehicle, state, driver, rate_hz=rate_hz, duration_s=duration_s,
                  sensors=sensors, seed=seed, frame_fn=frame_fn, frame_every=1,
                  stop_on_collision=True, metadata={"scenario": sc.id})
    wall = time.perf_counter() - start
    n = len(ep)
    return ProximityTrial(
        scenario_id=sc.id, seed=seed, rate_hz=float(rate_hz), duration_s=float(duration_s), error=int(error),
        timestamps=ep.timestamps, features=np.stack(vectors[:n]).astype(np.float32),
        ir=np.stack([ep.readings[f"{k}.distance_m"] for k in IR_NAMES], axis=1),
        ir_true=np.stack([ep.readings[f"{k}.true_distance_m"] for k in IR_NAMES], axis=1),
        pose=np.column_stack([ep.positions_xyz[:, 0], ep.positions_xyz[:, 1], ep.truth["rpy"][:, 2]]),
        speed=ep.truth["speed"], collisions=ep.truth["collision.collided"],
        info={"start_yaw": float(start_yaw), "reversals": driver.reversals, "goals": len(driver.goals),
              "wall_s": wall})


def mirror_trial(trial: ProximityTrial) -> ProximityTrial:
    """The left-right mirrored trial: features through :func:`mirror`, left and right IR
    columns swapped, and the ground truth of the world mirrored about its x axis
    (y -> -y, yaw -> -yaw). Mirroring twice gives the original back."""
    ir_swap = [2, 1, 0]
    pose = trial.pose.copy()
    pose[:, 1] = -pose[:, 1]
    pose[:, 2] = -pose[:, 2]
    return replace(trial, features=mirror(trial.features), ir=trial.ir[:, ir_swap],
                   ir_true=trial.ir_true[:, ir_swap], pose=pose, mirrored=not trial.mirrored)


# --------------------------------------------------------------------------- files
def save_trial(path: str | Path, trial: ProximityTrial) -> Path:
    """Write a trial as NPZ (no pickle) atomically: temp file in the folder, then os.replace."""
    path = Path(path)
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "scenario_id": trial.scenario_id,
            "seed": trial.seed, "rate_hz": trial.rate_hz, "duration_s": trial.duration_s,
            "error": trial.error, "mirrored": trial.mirrored, "info": dict(trial.info)}
    arrays = {k: getattr(trial, k) for k in _ARRAYS}
    arrays["metadata_json"] = np.array(json.dumps(meta, sort_keys=True))
    if not path.parent.is_dir():
        raise InputError(f"cannot write trial {path}: folder {path.parent} does not exist")
    return write_npz(path, arrays)


def load_trial(path: str | Path) -> ProximityTrial:
    """Read a trial written by :func:`save_trial`; a missing, corrupt or foreign file raises
    InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"trial file not found: {path}")
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
        meta = json.loads(str(data.pop("metadata_json")[()]))
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ValueError("not a focalnav proximity trial")
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"unsupported format version {meta.get('format_version')!r}")
        return ProximityTrial(
            scenario_id=str(meta["scenario_id"]), seed=int(meta["seed"]), rate_hz=float(meta["rate_hz"]),
            duration_s=float(meta["duration_s"]), error=int(meta["error"]), mirrored=bool(meta["mirrored"]),
            info=meta.get("info", {}), **{k: data[k] for k in _ARRAYS})
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, TypeError, IndexError) as exc:
        raise InputError(f"corrupt or invalid trial file {path}: {exc} (delete it to recollect it)") from None


# --------------------------------------------------------------------------- the data set
@dataclass(frozen=True)
class DatasetSpec:
    """What to collect. Trial i drives ``scenarios[i % len(scenarios)]`` with seed
    ``SeedSequence(seed, spawn_key=(i,))`` for a duration drawn uniformly from
    [min_duration_s, max_duration_s] (rounded to 0.1 s); trials 0 .. n_train-1 are the
    training set, the rest the test set (both rooms in both sets). ``driver`` configures the
    scripted driver (default: :class:`DriverConfig`'s defaults)."""

    scenarios: tuple[str, ...] = SCENARIOS
    n_trials: int = 50
    n_train: int = 25
    min_duration_s: float = 10.0
    max_duration_s: float = 50.0
    rate_hz: float = 50.0
    error: int = 0
    seed: int = 0
    driver: DriverConfig | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        if self.driver is not None and not isinstance(self.driver, DriverConfig):
            raise InputError(f"DatasetSpec.driver must be a DriverConfig or None, got {type(self.driver).__name__}")
        if not self.scenarios:
            raise InputError("DatasetSpec.scenarios is empty")
        for s in self.scenarios:
            get_scenario(s)
        if not (self.n_trials >= 1 and 0 <= self.n_train <= self.n_trials):
            raise InputError(f"DatasetSpec: need n_trials >= 1 and 0 <= n_train <= n_trials, got {self.n_trials}, {self.n_train}")
        if not (0 < self.min_duration_s <= self.max_duration_s and self.rate_hz > 0 and self.seed >= 0):
            raise InputError(f"DatasetSpec: invalid durations, rate or seed: {self}")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        if self.driver is None:
            del d["driver"]  # the default driver: the same JSON as before the field existed
        else:
            d["driver"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["driver"].items()}
        return d

    @classmethod
    def from_json(cls, d: Any, *, source: str = "data set spec") -> DatasetSpec:
        """Inverse of :meth:`to_json`; bad data raises InputError naming ``source``."""
        try:
            d = dict(d)
            driver = d.pop("driver", None)
            if driver is not None:
                driver = DriverConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in dict(driver).items()})
            return cls(**{**d, "scenarios": tuple(d["scenarios"]), "driver": driver})
        except (TypeError, ValueError, KeyError) as exc:
            raise InputError(f"invalid spec in {source}: {exc}") from None


@dataclass(frozen=True)
class TrialPlan:
    index: int
    scenario_id: str
    seed: int
    duration_s: float
    split: str  # "train" or "test"

    @property
    def file_name(self) -> str:
        return f"trial-{self.index:03d}.npz"


def trial_plan(spec: DatasetSpec) -> list[TrialPlan]:
    """The trials of ``spec`` (see :class:`DatasetSpec`)."""
    out = []
    for i in range(spec.n_trials):
        ss = np.random.SeedSequence(spec.seed, spawn_key=(i,))
        rng = np.random.default_rng(ss)
        duration = round(float(rng.uniform(spec.min_duration_s, spec.max_duration_s)), 1)
        duration = min(max(duration, spec.min_duration_s), spec.max_duration_s)
        seed = int(ss.generate_state(1)[0] & 0x7FFFFFFF)
        out.append(TrialPlan(i, spec.scenarios[i % len(spec.scenarios)], seed, duration,
                             "train" if i < spec.n_train else "test"))
    return out


@dataclass(frozen=True, eq=False)
class Dataset:
    """Train and test trials; :meth:`augmented` adds their mirror images."""

    spec: DatasetSpec
    train: tuple[ProximityTrial, ...]
    test: tuple[ProximityTrial, ...]

    @property
    def trials(self) -> tuple[ProximityTrial, ...]:
        return self.train + self.test

    def __len__(self) -> int:
        return len(self.train) + len(self.test)

    def augmented(self) -> Dataset:
        """Originals followed by their mirrored copies, in each set (2 x the sequences)."""
        return Dataset(self.spec, self.train + tuple(mirror_trial(t) for t in self.train if not t.mirrored),
                       self.test + tuple(mirror_trial(t) for t in self.test if not t.mirrored))


def _matches(trial: ProximityTrial, plan: TrialPlan, spec: DatasetSpec) -> bool:
    return (trial.scenario_id == plan.scenario_id and trial.seed == plan.seed
            and trial.duration_s == plan.duration_s and trial.rate_hz == spec.rate_hz
            and trial.error == spec.error and not trial.mirrored)


def _read_manifest(out_dir: Path) -> dict[str, Any]:
    path = out_dir / MANIFEST
    try:
        manifest = json.loads(path.read_text())
        if manifest.get("format") != "focalnav-proximity-dataset" or not isinstance(manifest.get("spec"), dict):
            raise ValueError("not a focalnav proximity data set manifest")
        return manifest
    except (OSError, ValueError, AttributeError) as exc:
        raise InputError(f"cannot read data set manifest {path}: {exc}") from None


def _write_manifest(out_dir: Path, spec: DatasetSpec, plans: Sequence[TrialPlan]) -> None:
    manifest = {"format": "focalnav-proximity-dataset", "format_version": 1, "spec": spec.to_json(),
                "ir_columns": list(IR_NAMES),
                "trials": [{**asdict(p), "file": p.file_name} for p in plans]}
    write_text_atomic(out_dir / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))


Progress = Callable[[int, int, TrialPlan, str], None]


def collect_dataset(spec: DatasetSpec, out_dir: str | Path, *, progress: Progress | None = None) -> Dataset:
    """Collect (or resume collecting) ``spec`` into ``out_dir``.

    Valid trial files already there are loaded, not recollected; missing ones are collected
    and written atomically one by one, so an interrupted run resumes where it stopped.
    ``progress(i, n, plan, status)`` is called per trial with status ``"loaded"`` or
    ``"collected"``. A manifest of another spec, or a corrupt or mismatching trial file,
    raises InputError naming it (delete the file to recollect it).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if (out / MANIFEST).exists():
        old = _read_manifest(out)
        if old["spec"] != spec.to_json():
            raise InputError(f"{out} holds a data set of another spec ({old['spec']}); use another folder")
    plans = trial_plan(spec)
    _write_manifest(out, spec, plans)
    train: list[ProximityTrial] = []
    test: list[ProximityTrial] = []
    for plan in plans:
        path = out / plan.file_name
        if path.exists():
            trial = load_trial(path)
            if not _matches(trial, plan, spec):
                raise InputError(f"trial file {path} does not match the plan {plan} (delete it to recollect it)")
            status = "loaded"
        else:
            trial = collect_trial(plan.scenario_id, seed=plan.seed, duration_s=plan.duration_s,
                                  rate_hz=spec.rate_hz, error=spec.error, driver_config=spec.driver)
            save_trial(path, trial)
            status = "collected"
        (train if plan.split == "train" else test).append(trial)
        if progress is not None:
            progress(plan.index, len(plans), plan, status)
    return Dataset(spec, tuple(train), tuple(test))


def load_dataset(out_dir: str | Path) -> Dataset:
    """A complete data set written by :func:`collect_dataset`; missing or corrupt files raise
    InputError naming them (rerun collect_dataset to finish an interrupted one)."""
    out = Path(out_dir)
    manifest = _read_manifest(out)
    spec = DatasetSpec.from_json(manifest["spec"], source=str(out / MANIFEST))
    plans = trial_plan(spec)
    missing = [p.file_name for p in plans if not (out / p.file_name).exists()]
    if missing:
        raise InputError(f"data set {out} is incomplete: missing {', '.join(missing)} (rerun collect_dataset to resume)")
    train, test = [], []
    for plan in plans:
        trial = load_trial(out / plan.file_name)
        if not _matches(trial, plan, spec):
            raise InputError(f"trial file {out / plan.file_name} does not match the manifest's plan {plan}")
        (train if plan.split == "train" else test).append(trial)
    return Dataset(spec, tuple(train), tuple(test))


def feature_type_means(features: np.ndarray) -> dict[str, float]:
    """Mean of each feature type's block (over steps and receptive fields)."""
    n = features.shape[-1] // len(FEATURE_TYPES)
    return {k: float(features[..., i * n:(i + 1) * n].mean()) for i, k in enumerate(FEATURE_TYPES)}


__all__ = ["IR_NAMES", "SCENARIOS", "Dataset", "DatasetSpec", "DriverConfig", "HumanDriver",
           "ProximityTrial", "TrialPlan", "collect_dataset", "collect_trial", "feature_type_means",
           "load_dataset", "load_trial", "mirror_trial", "save_trial", "trial_plan"]
