"""Laser system, closed loop: the paper's robot on its obstacle course (section 4.2, Fig. 3-4).

A run drives the diff-rover of ``laser-course-v2`` (normal lighting) or
``laser-course-dark-v2`` (a third of the light; both with the pointers turned outwards)
around the course's looping route at 0.3 m/s, with :data:`N_OBJECTS` extra obstacles placed on the route itself (seeded; the
scenario's own boxes keep clear of the route, so without them the robot would meet little but
walls). At each 15 Hz step the webcam frame is rendered through the webcam model
(:mod:`focalnav.systems.laser.sim`), the two dots are detected and ranged by a
:class:`Pipeline` (detector + calibration), and :class:`~focalnav.systems.laser.controller.LaserAvoidController`
decides (0.3 m stop threshold, turn from the two distances, back up on equal ones, side and
rear sonar; with ``decision.memory_s > 0`` also from its memory of the obstacles ranged, given
the beams and sonar mounts of the rig). The run ends at a collision or after ``duration_s``.

Dynamics (:class:`Dynamics`, off by default: the paper's static course at the scenario's
15 Hz): obstacles that move (the first ``moving`` of the route's obstacles sway to and fro
across the route), obstacles that appear suddenly (a box dropped ahead of the robot at a
seeded moment), a camera frame rate (the loop runs at the camera's rate; the paper's webcam
gives 30 fps) and a command latency (each command reaches the robot ``latency_s`` later, as
over the paper's Wi-Fi link to the base station; the robot keeps its last command meanwhile).

Waypoints: every ``waypoint_every_s`` the true front distance of each visible dot whose hit
point lies within the calibrated distances is recorded with the pipeline's estimate (the
paper's Fig. 4). A waypoint is *miscalculated* when one of its dots has no estimate (missing
or flagged out of range) or one more than :data:`MISCALC_REL` off.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.systems.laser.calibration import Calibration, RigCalibration
from focalnav.systems.laser.controller import Beam, LaserAvoidController, LaserDecisionConfig
from focalnav.systems.laser.detect import detect_dots
from focalnav.systems.laser.sim import (
    FRONT_X,
    SCENARIOS,
    WebcamConfig,
    measure_rig,
    render_laser_frame,
    rig,
)
from focalnav.world.drive import route_controller
from focalnav.world.scenarios import get_scenario
from focalnav.world.scene import Box, Material, Scene
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import component_seed, simulate
from focalnav.world.vehicles import TwistCommand, VehicleState, make_vehicle

#: Obstacles added on the route in each run (ids 100, 101, ...).
N_OBJECTS = 3
#: Objects with ids below this are the room's walls (not counted as obstacles).
FIRST_OBSTACLE_ID = 20
#: A dot's relative error beyond which a waypoint counts as miscalculated.
MISCALC_REL = 0.10
#: A course obstacle counts as encountered once a dot lands on it closer than this (m).
ENCOUNTER_M = 0.6


@dataclass(frozen=True, eq=False)
class Pipeline:
    """Detector + calibration: what turns a frame into two distances.

    Attributes
    ----------
    name : str, e.g. ``"faithful"`` or ``"best"``
    detector : "faithful" or "robust"
    calibration : RigCalibration, each pointer's own table (and image line); a single
        Calibration is taken as both pointers' (:meth:`RigCalibration.mirrored`)
    beams : the robot's laser layout it was calibrated with (:data:`sim.BEAMS`)
    use_lines : whether the robust detector keeps to each pointer's calibrated image line
    """

    name: str
    detector: str
    calibration: RigCalibration
    beams: str = "scenario"
    use_lines: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.calibration, Calibration):
            object.__setattr__(self, "calibration", RigCalibration.mirrored(self.calibration))

    def distances(self, rgb: np.ndarray) -> tuple[tuple[float, float], tuple[str, str], tuple[float, float]]:
        """((d_left, d_right) m, failing safe: 0 for a dot nearer than calibrated, inf for no
        obstacle in range; (status_l, status_r); (est_l, est_r) m, NaN unless ranged)."""
        lines = self.calibration.lines if self.use_lines and self.detector == "robust" else None
        det = detect_dots(rgb, self.detector, **({"lines": lines} if lines is not None else {}))
        ests = self.calibration.estimates(det.positions)
        out = self.calibration.obstacle_distances(ests)
        return (out[0], out[1]), (ests[0].status, ests[1].status), (ests[0].distance_m, ests[1].distance_m)


def make_pipeline(name: str, detector: str, method: str, *, rng: int = 2024, beams: str = "scenario",
                  use_lines: bool = True) -> Pipeline:
    """A pipeline calibrated on the simulated rig (``beams``) by the paper's procedure with
    ``detector``, one table per pointer (:func:`~focalnav.systems.laser.sim.measure_rig`)."""
    fc = measure_rig(detector, method, n_frames=3, rng=rng, beams=beams)
    return Pipeline(name, detector, fc.calibration, beams, use_lines)


def course_objects(seed: int, n: int = N_OBJECTS) -> tuple[Box, ...]:
    """``n`` seeded obstacles on the laser course's route, >= 2 m apart along it and >= 1.2 m
    from the start."""
    sc = get_scenario(SCENARIOS["normal"])
    pts = np.array([sc.start[:2], *[w[:2] for w in sc.waypoints], sc.start[:2]], float)
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(71,)))
    chosen: list[float] = []

    def at(s: float) -> tuple[np.ndarray, np.ndarray]:
        j = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lengths) - 1))
        d = seg[j] / lengths[j]
        return pts[j] + (s - cum[j]) * d, d

    tries = 0
    while len(chosen) < n and tries < 1000:
        tries += 1
        s = float(rng.uniform(1.2, cum[-1] - 1.2))
        # >= 2 m apart along the route and >= 1.2 m from the start (the route passes it twice)
        if all(abs(s - c) >= 2.0 for c in chosen) and np.hypot(*(at(s)[0] - pts[0])) >= 1.2:
            chosen.append(s)
    boxes = []
    for k, s in enumerate(sorted(chosen)):
        c, d = at(s)
        p = c + np.array([-d[1], d[0]]) * float(rng.uniform(-0.1, 0.1))
        size = rng.uniform(0.2, 0.35, 2)
        height = float(rng.uniform(0.25, 0.5))
        colour = tuple(float(c) for c in rng.uniform(0.3, 1.0, 3))
        boxes.append(Box((float(p[0]), float(p[1]), height / 2), (float(size[0]), float(size[1]), height),
                         yaw=float(rng.uniform(0, np.pi)),
                         material=Material(texture=str(rng.choice(["flat", "noise", "checker"])),
                                           texture_scale_m=0.5, albedo=float(rng.uniform(0.4, 0.9)),
                                           color=colour),
                         object_id=100 + k))
    return tuple(boxes)


@dataclass(frozen=True)
class Dynamics:
    """What moves and how fast the loop is (see the module docstring).

    Attributes
    ----------
    moving : int, how many of the route's obstacles move (each sways across the route:
        seeded direction, amplitude ``sway_m``, period ``sway_period_s``)
    appearing : int, obstacles that appear suddenly, each at a seeded time in the middle
        half of the run, ``appear_ahead_m`` ahead of the robot (front to face, +-10 cm)
    camera_fps : float or None, the camera's frame rate = the loop rate (None: the
        scenario's, 15 Hz)
    latency_s : float, s from a frame to its command taking effect
    """

    moving: int = param(0, "obstacles that move", ge=0, le=N_OBJECTS)
    appearing: int = param(0, "obstacles that appear suddenly", ge=0, le=3)
    camera_fps: float | None = param(None, "camera frame rate = loop rate (Hz; None: the scenario's)", gt=0, le=120)
    latency_s: float = param(0.0, "command latency (s)", ge=0, le=2)
    sway_m: float = param(0.3, "a moving obstacle's sway amplitude (m)", gt=0, le=1)
    sway_period_s: float = param(10.0, "a moving obstacle's sway period (s)", gt=0, le=120)
    appear_ahead_m: float = param(0.6, "how far ahead of the robot's front an obstacle appears (m)", gt=0, le=3)

    def __post_init__(self) -> None:
        validate(self)


def _moving_scene(base: Scene, objects: tuple[Box, ...], dyn: Dynamics, seed: int, duration_s: float,
                  pose_now) -> tuple[Scene | object, tuple[Box, ...]]:
    """The scene of a run (a Scene, or a callable t -> Scene when something moves or appears)
    and the boxes that appear (their final places, filled in during the run)."""
    if not dyn.moving and not dyn.appearing:
        return base.with_primitives(*objects), ()
    gen = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(72,)))
    still = objects[dyn.moving:]
    movers = objects[:dyn.moving]
    heading = gen.uniform(0, np.pi, len(movers))
    phase = gen.uniform(0, 2 * np.pi, len(movers))
    t_appear = np.sort(gen.uniform(0.25, 0.75, dyn.appearing)) * duration_s
    lateral = gen.uniform(-0.1, 0.1, dyn.appearing)
    sizes = gen.uniform(0.2, 0.3, (dyn.appearing, 2))
    appeared: list[Box] = []
    static = base.with_primitives(*still)
    cache: dict[float, Scene] = {}

    def scene_at(t: float) -> Scene:
        if t in cache:
            return cache[t]
        while len(appeared) < dyn.appearing and t + 1e-9 >= t_appear[len(appeared)]:
            k = len(appeared)
            body2world = pose_now()
            local = np.array([[FRONT_X + dyn.appear_ahead_m + sizes[k, 0] / 2, lateral[k], 0.2]])
            c = body2world.apply(local)[0]
            yaw = math.atan2(body2world.rotation[1, 0], body2world.rotation[0, 0])
            appeared.append(Box((float(c[0]), float(c[1]), 0.2), (float(sizes[k, 0]), float(sizes[k, 1]), 0.4),
                                yaw=yaw, material=Material(texture="noise", texture_scale_m=0.5, albedo=0.7,
                                                           color=(0.5, 0.6, 0.8)),
                                object_id=100 + len(objects) + k))
        moved = []
        for b, h, ph in zip(movers, heading, phase, strict=True):
            off = dyn.sway_m * math.sin(2 * math.pi * t / dyn.sway_period_s + ph)
            moved.append(dataclasses.replace(b, center=(b.center[0] + off * math.cos(h),
                                                        b.center[1] + off * math.sin(h), b.center[2])))
        cache.clear()  # one instant at a time: the loop asks each t once or twice
        cache[t] = static.with_primitives(*moved, *appeared)
        return cache[t]

    return scene_at, appeared


class _DelayedCommands:
    """A controller whose commands take effect ``latency_s`` later (the robot keeps its last
    command, a standstill at first)."""

    def __init__(self, controller, latency_s: float, idle) -> None:
        self.controller, self.latency_s, self.idle = controller, float(latency_s), idle
        self.queue: list[tuple[float, object]] = []
        self.current = idle

    def reset(self) -> None:
        self.controller.reset()
        self.queue, self.current = [], self.idle

    def __call__(self, t: float, state, readings):
        self.queue.append((t + self.latency_s, self.controller(t, state, readings)))
        while self.queue and self.queue[0][0] <= t + 1e-9:
            self.current = self.queue.pop(0)[1]
        return self.current


@dataclass(frozen=True, eq=False)
class LaserRun:
    """One avoidance run.

    Attributes
    ----------
    pipeline : str; lighting : "normal" or "dark"; seed : int
    collided : bool; collision_object : int (0 if none)
    duration_s : float, s actually driven
    trajectory : ndarray (T, 3) float64, (x m, y m, yaw rad), world frame
    timestamps : ndarray (T,) float64, s
    waypoints_xy : ndarray (N, 2) float64, m, robot position at each waypoint
    waypoint_times : ndarray (N,) float64, s
    actual_m : ndarray (N, 2) float64, true front distance of each dot (NaN: not counted)
    estimated_m : ndarray (N, 2) float64, the pipeline's estimate (NaN: missing / flagged)
    decisions : int, avoidance decisions taken
    encountered : tuple of int, obstacle ids a dot landed on within :data:`ENCOUNTER_M`
    objects : tuple of Box, the obstacles added on the route (where they started) and those
        that appeared (where they appeared)
    """

    pipeline: str
    lighting: str
    seed: int
    collided: bool
    collision_object: int
    duration_s: float
    trajectory: np.ndarray
    timestamps: np.ndarray
    waypoints_xy: np.ndarray
    waypoint_times: np.ndarray
    actual_m: np.ndarray
    estimated_m: np.ndarray
    decisions: int
    encountered: tuple[int, ...]
    objects: tuple[Box, ...]

    @property
    def counted(self) -> np.ndarray:
        """(N, 2) bool: the dot measurements that count."""
        return np.isfinite(self.actual_m)

    @property
    def relative_errors(self) -> np.ndarray:
        """Relative errors of the counted, estimated dots (1-D)."""
        ok = self.counted & np.isfinite(self.estimated_m)
        return ((self.estimated_m - self.actual_m) / self.actual_m)[ok]

    @property
    def miscalculated(self) -> np.ndarray:
        """(N,) bool per waypoint (see the module docstring)."""
        c = self.counted
        with np.errstate(invalid="ignore"):
            bad = c & (~np.isfinite(self.estimated_m)
                       | (np.abs(self.estimated_m - self.actual_m) > MISCALC_REL * self.actual_m))
        return bad.any(axis=1)

    @property
    def objects_avoided(self) -> tuple[int, ...]:
        return tuple(o for o in self.encountered if o != self.collision_object)


def run_laser_trial(pipeline: Pipeline, *, lighting: str = "normal", seed: int = 0,
                    duration_s: float = 40.0, waypoint_every_s: float = 1.0,
                    decision: LaserDecisionConfig | None = None,
                    webcam: WebcamConfig | None = None, n_objects: int = N_OBJECTS,
                    dynamics: Dynamics | None = None, react: bool = True) -> LaserRun:
    """Run one avoidance trial (see the module docstring; ``dynamics``: :class:`Dynamics`).

    ``react=False`` is the do-nothing baseline: the robot follows its route and the pipeline
    still ranges the dots (waypoints are scored), but no decision is ever taken."""
    if lighting not in SCENARIOS:
        raise InputError(f"lighting must be one of {sorted(SCENARIOS)}, got {lighting!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError(f"duration_s must be > 0, got {duration_s}")
    sc = get_scenario(SCENARIOS[lighting])
    objects = course_objects(seed, n_objects)
    dyn = dynamics or Dynamics()
    if dyn.moving > len(objects):
        raise InputError(f"dynamics.moving = {dyn.moving} but the run has {len(objects)} obstacles")
    latest_pose = {"pose": None}
    base = sc.scene(seed)
    scene, appeared = _moving_scene(base, objects, dyn, seed, duration_s, lambda: latest_pose["pose"])
    webcam = webcam or WebcamConfig()
    gain = webcam.gain(base.lighting.brightness)
    rate_hz = sc.rate_hz if dyn.camera_fps is None else float(dyn.camera_fps)
    mount, pointers = rig(sc, beams=pipeline.beams)
    veh = make_vehicle(sc.vehicle)
    start_rng = component_seed(seed, 41)
    x0, y0, _, yaw0 = sc.start
    state = VehicleState(position=(x0, y0 + float(start_rng.uniform(-0.15, 0.15)), 0.0),
                         yaw=yaw0 + float(start_rng.uniform(-0.2, 0.2)))
    sensors = {m.name: make_sensor(m.kind, sensor2body=m.sensor2body, rate_hz=m.rate_hz)
               for m in sc.sensors if m.kind == "sonar"}
    cam_rng = component_seed(seed, 42)
    lo, hi = float(pipeline.calibration.distances_m.min()), float(pipeline.calibration.distances_m.max())
    latest = {"d": (math.inf, math.inf)}
    wp_xy: list[tuple[float, float]] = []
    wp_t: list[float] = []
    actual: list[tuple[float, float]] = []
    estimated: list[tuple[float, float]] = []
    encountered: set[int] = set()
    next_wp = [0.0]

    def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
        latest_pose["pose"] = st.body2world
        now = scene(t) if callable(scene) else scene
        frame = render_laser_frame(now, mount, pointers, st.body2world, webcam=webcam, rng=cam_rng, gain=gain)
        d, _, est = pipeline.distances(frame.rgb)
        latest["d"] = d
        for k in range(2):
            oid = int(frame.object_ids[k])
            if oid >= FIRST_OBSTACLE_ID and frame.true_distance_m[k] < ENCOUNTER_M:
                encountered.add(oid)
        if t + 1e-9 >= next_wp[0]:
            next_wp[0] += waypoint_every_s
            true = np.where(frame.visible & (frame.true_distance_m >= lo) & (frame.true_distance_m <= hi),
                            frame.true_distance_m, np.nan)
            if np.isfinite(true).any():
                wp_xy.append((float(st.position[0]), float(st.position[1])))
                wp_t.append(float(t))
                actual.append((float(true[0]), float(true[1])))
                estimated.append((float(est[0]), float(est[1])))
        return {}

    cruise = route_controller(sc, veh)
    beams = [Beam((float(q.origin[0]), float(q.origin[1])), (float(q.direction[0]), float(q.direction[1])))
             for q in pointers]
    sonar_mounts = {m.name: (float(m.sensor2body.translation[0]), float(m.sensor2body.translation[1]),
                             math.atan2(m.sensor2body.rotation[1, 0], m.sensor2body.rotation[0, 0]))
                    for m in sc.sensors if m.kind == "sonar"}
    ctrl = LaserAvoidController(cruise, lambda: latest["d"], lambda v, w: TwistCommand(v=v, omega=w),
                                decision, rng=component_seed(seed, 43), beams=beams,
                                sonar_mounts=sonar_mounts)
    if not react:
        ctrl_run = cruise
    elif dyn.latency_s > 0:
        ctrl_run = _DelayedCommands(ctrl, dyn.latency_s, TwistCommand(v=0.0, omega=0.0))
    else:
        ctrl_run = ctrl
    if callable(scene):  # the first instant's appearing obstacles need the starting pose
        latest_pose["pose"] = state.body2world
    ep = simulate(scene, veh, state, ctrl_run, rate_hz=rate_hz, duration_s=duration_s, sensors=sensors,
                  seed=seed, frame_fn=frame_fn, frame_every=1, stop_on_collision=True,
                  metadata={"scenario": sc.id})
    xy = np.asarray(ep.positions_xyz)[:, :2]
    traj = np.column_stack([xy, np.asarray(ep.truth["rpy"])[:, 2]]).astype(np.float64)
    hits = np.asarray(ep.truth["collision.collided"], dtype=bool)
    objs = np.asarray(ep.truth["collision.object_id"])
    collided = bool(hits.any())
    cobj = int(objs[hits][0]) if collided else 0
    if collided and cobj >= FIRST_OBSTACLE_ID:
        encountered.add(cobj)
    ts = np.asarray(ep.timestamps, dtype=np.float64)
    return LaserRun(
        pipeline=pipeline.name, lighting=lighting, seed=seed, collided=collided, collision_object=cobj,
        duration_s=float(ts[-1] - ts[0]), trajectory=traj, timestamps=ts,
        waypoints_xy=np.array(wp_xy, float).reshape(-1, 2), waypoint_times=np.array(wp_t, float),
        actual_m=np.array(actual, float).reshape(-1, 2), estimated_m=np.array(estimated, float).reshape(-1, 2),
        decisions=len(ctrl.decisions), encountered=tuple(sorted(encountered)), objects=(*objects, *appeared))


__all__ = ["ENCOUNTER_M", "FIRST_OBSTACLE_ID", "MISCALC_REL", "N_OBJECTS", "Dynamics", "LaserRun", "Pipeline",
           "course_objects", "make_pipeline", "run_laser_trial"]
