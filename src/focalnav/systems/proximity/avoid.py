"""Proximity system, part 3: closed-loop obstacle avoidance (paper IV-B, Fig. 9).

A vehicle starts at ``proximity-test-room-v1``'s start (-2.5, 0) facing +x, with a seeded
jitter of its lateral position and heading, and drives towards the IR-dark container at the
origin. At each 50 Hz step:

- ``"networks"`` mode: the ``ppa`` camera is rendered, :class:`ProximityFeatures` computes the
  40 features, and the three proximity networks (left, centre, right; their own feature
  masks) are stepped once each; their outputs (m) are the readings;
- ``"oracle"`` mode: the true IR sensors' readings (m) are used instead (they cannot see the
  IR-dark container, only the walls);
- ``"ir-seeing"`` mode (an upper bound): the noise-free distance along each IR ray to the
  first surface *including* IR-dark ones, clipped to the sensor's 0.1-0.8 m: an IR sensor
  that sees the container;
- ``"none"`` mode (no reaction): the controller always reads "nothing near" (the car keeps
  its course; the rover drives straight at full speed), the baseline that shows what a
  method that does nothing scores;
- ``"optic-flow"`` mode (a conventional baseline): dense optic flow between consecutive
  camera frames, de-rotated by the gyro, gives translational nearness left, ahead and right
  (:mod:`focalnav.systems.proximity.flow`) and the optic-flow balance controller
  (:func:`focalnav.control.reactive.flow_car_steer` / ``flow_rover_twist``) steers from it;

and the state-less reactive controller (:mod:`focalnav.control.reactive`) turns them into a
command: steering for the RC car (throttle from the manual speed profile), (v, omega) for the
differential rover. The run stops at the first collision; :attr:`AvoidanceTrial.collision_kind`
says whether it hit the container or a wall.

False positives (:func:`false_positive_measures`): how far the vehicle left its start line
(lateral deviation, m) and turned away from its start heading (rad) while the container was
still more than 1 m away: a reaction there is a false alarm, since the IR range is 0.8 m.

:func:`run_avoidance_trial` also drives other scenarios from a given start (the free-roaming
run of the paper's IV-C uses ``proximity-free-roam-v1``); :func:`object_kind` names what a
collision hit there (wall, box, chair leg, low step, container).

Host time: each trial measures where its loop's time goes (:class:`StageTimes`, in
:attr:`AvoidanceTrial.stage_times`): a few clock reads per step around the render, feature and
network calls and around the whole simulated run. The clocks only read; the simulated output is
the same bit for bit with them (tested).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from focalnav.control.reactive import (
    DEFAULT,
    FLOW_DEFAULT,
    FlowBalanceConfig,
    ReactiveConfig,
    car_speed_profile,
    car_steer,
    flow_car_steer,
    flow_rover_twist,
    rover_twist,
    turn_terms,
)
from focalnav.core.errors import InputError
from focalnav.systems.proximity.data import Dataset
from focalnav.systems.proximity.features import (
    ProximityFeatureConfig,
    ProximityFeatures,
    mask_features,
)
from focalnav.systems.proximity.train import TrainedProximityNet, train_proximity_nets
from focalnav.systems.proximity.trial import IR_NAMES, camera_irradiance
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import simulate
from focalnav.world.vehicles import CarCommand, TwistCommand, VehicleState, make_vehicle

SCENARIO = "proximity-test-room-v1"
VEHICLES = {"car": "ackermann-car", "rover": "diff-rover"}
#: The measured zone of the paper's Fig. 9 (x, m).
ZONE_X = (-1.0, 1.0)
MODES = ("networks", "oracle", "optic-flow", "ir-seeing", "none")
#: Modes that need no networks (baselines).
BASELINE_MODES = ("oracle", "optic-flow", "ir-seeing", "none")
#: A reaction while the container is farther than this (m) is a false alarm (IR range 0.8 m).
FALSE_POSITIVE_RANGE_M = 1.0
CONTAINER_ID = 40
#: Object-id ranges of the scenarios (world.scenarios): what a collision hit.
_OBJECT_KINDS = ((10, 20, "wall"), (20, 40, "box"), (40, 50, "container"), (50, 60, "chair leg"),
                 (60, 70, "low step"))


def object_kind(object_id: int) -> str:
    """What the scene object ``object_id`` is ("wall", "box", "container", "chair leg",
    "low step"; "none" for 0, "other" otherwise)."""
    if object_id == 0:
        return "none"
    for lo, hi, kind in _OBJECT_KINDS:
        if lo <= object_id < hi:
            return kind
    return "other"


#: Stages of :class:`StageTimes`, in loop order.
STAGES = ("render", "features", "networks", "rest")


@dataclass(frozen=True)
class StageTimes:
    """Host time of one trial's closed loop, per simulated step (ms), by stage.

    Stage times are the process's CPU time (:func:`time.process_time`: the work done, not the
    time spent waiting for a core on a shared machine); ``wall_ms`` is elapsed time
    (:func:`time.perf_counter`) of the same loop.

    Attributes
    ----------
    render_ms : rendering the ``ppa`` camera's irradiance (networks and optic-flow modes; else 0)
    features_ms : the 40 on-sensor features (networks mode) or the dense optic flow
        (optic-flow mode); else 0
    networks_ms : stepping the three proximity networks (networks mode; else 0)
    rest_ms : everything else of the loop: vehicle dynamics, collision checks, IR sensors,
        controller, bookkeeping (``total_ms`` minus the three stages above)
    total_ms : the whole simulated run (:func:`~focalnav.world.sim.simulate`), CPU time
    wall_ms : the same run, wall time
    steps : int, simulated steps; rate_hz : the loop rate (Hz)
    """

    render_ms: float
    features_ms: float
    networks_ms: float
    rest_ms: float
    total_ms: float
    wall_ms: float
    steps: int
    rate_hz: float

    @classmethod
    def from_seconds(cls, spent: dict[str, float], total_s: float, wall_s: float, steps: int,
                     rate_hz: float) -> StageTimes:
        """From seconds summed over ``steps`` steps (``spent``: render, features, networks)."""
        per = 1e3 / max(int(steps), 1)
        staged = spent["render"] + spent["features"] + spent["networks"]
        return cls(render_ms=spent["render"] * per, features_ms=spent["features"] * per,
                   networks_ms=spent["networks"] * per, rest_ms=(total_s - staged) * per,
                   total_ms=total_s * per, wall_ms=wall_s * per, steps=int(steps), rate_hz=float(rate_hz))

    @property
    def realtime_cpu(self) -> float:
        """Real-time factor at the loop rate from CPU time: simulated / host seconds (> 1 is
        faster than real time)."""
        return (1e3 / self.rate_hz) / self.total_ms if self.total_ms > 0 else float("inf")

    @property
    def realtime_wall(self) -> float:
        """Real-time factor at the loop rate from wall time."""
        return (1e3 / self.rate_hz) / self.wall_ms if self.wall_ms > 0 else float("inf")


@dataclass(frozen=True, eq=False)
class AvoidanceTrial:
    """One avoidance run.

    Attributes
    ----------
    vehicle : "car" or "rover"; mode : "networks", "oracle" or "optic-flow"; seed : int
    collided : bool, the run ended in a collision; collision_object : int (0 if none)
    min_speed, max_speed, mean_speed : float, m/s, over the steps with x in ZONE_X (NaN if none)
    passed : bool, the vehicle reached x >= ZONE_X[1]
    trajectory : ndarray (T, 3) float64, (x m, y m, yaw rad), world frame
    timestamps : ndarray (T,) float64, s
    readings : ndarray (T, 3) float64, what the controller saw (left, centre, right): distances
        (m) in the networks and oracle modes, flow nearness (1/s) in the optic-flow mode
    start : (x, y, yaw) of the start
    scenario : str, the scenario driven
    distance : float, m, path length driven
    stage_times : :class:`StageTimes`, host time of the loop per step by stage (differs between
        runs; not part of the simulated result)
    """

    vehicle: str
    mode: str
    seed: int
    collided: bool
    collision_object: int
    min_speed: float
    max_speed: float
    mean_speed: float
    passed: bool
    trajectory: np.ndarray
    timestamps: np.ndarray
    readings: np.ndarray
    start: tuple[float, float, float]
    scenario: str = SCENARIO
    distance: float = float("nan")
    stage_times: StageTimes | None = None

    @property
    def collision_kind(self) -> str:
        """What the collision hit: "container", "wall", "box", ... or "none"."""
        return object_kind(self.collision_object)

    @property
    def container_collided(self) -> bool:
        return self.collided and self.collision_kind == "container"

    @property
    def wall_collided(self) -> bool:
        return self.collided and self.collision_kind == "wall"

    @property
    def box_collided(self) -> bool:
        return self.collided and self.collision_kind == "box"


def container_distance(trajectory: np.ndarray, scene) -> np.ndarray:
    """Distance (m) in the ground plane from each (x, y) of ``trajectory`` (T, >= 2) to the
    footprint of the container (object id 40) of ``scene``; inf for every step if the scene
    has none."""
    from focalnav.world.scene import Box

    xy = np.asarray(trajectory, dtype=np.float64)[:, :2]
    boxes = [p for p in scene.primitives if isinstance(p, Box) and p.object_id == CONTAINER_ID]
    if not boxes:
        return np.full(len(xy), np.inf)
    box = boxes[0]
    c, sn = np.cos(box.yaw), np.sin(box.yaw)
    rel = xy - np.asarray(box.center[:2])
    local = np.column_stack([c * rel[:, 0] + sn * rel[:, 1], -sn * rel[:, 0] + c * rel[:, 1]])
    out = np.maximum(np.abs(local) - np.asarray(box.size[:2]) / 2, 0.0)
    return np.hypot(out[:, 0], out[:, 1])


def false_positive_measures(trial: AvoidanceTrial, scene, *,
                            range_m: float = FALSE_POSITIVE_RANGE_M) -> tuple[float, float]:
    """(lateral deviation m, heading change rad): the largest distance from the start line
    (the start point along the start heading) and the largest |yaw - start yaw| over the steps
    before the vehicle first came within ``range_m`` of the container (all steps if it never
    did). 0 for a vehicle that held its course until the container was near."""
    d = container_distance(trial.trajectory, scene)
    near = np.flatnonzero(d <= range_m)
    n = int(near[0]) if near.size else len(d)
    if n == 0:
        return 0.0, 0.0
    x0, y0, yaw0 = trial.start
    xy = trial.trajectory[:n, :2] - [x0, y0]
    lateral = np.abs(-np.sin(yaw0) * xy[:, 0] + np.cos(yaw0) * xy[:, 1])
    turn = np.abs((trial.trajectory[:n, 2] - yaw0 + np.pi) % (2 * np.pi) - np.pi)
    return float(lateral.max()), float(turn.max())


def train_avoidance_nets(dataset: Dataset, *, mask: str = "1111", n_hidden: int = 12, sample: int = 0,
                         epochs: int = 1000, trainer: str = "trainbr") -> tuple[TrainedProximityNet, ...]:
    """The three networks (left, centre, right) for :func:`run_avoidance_trial`."""
    return tuple(train_proximity_nets(dataset, mask=mask, n_hidden=n_hidden, sample=sample, side=side,
                                      epochs=epochs, trainer=trainer) for side in ("left", "centre", "right"))


def tie_break_sides(readings: np.ndarray, margin_m: float) -> np.ndarray:
    """``readings`` (left, centre, right; m) with both side readings set to the larger of the
    two when they differ by less than ``margin_m`` (m); unchanged otherwise.

    The controller turns the centre intrusion towards the side that reads farther, left on a
    tie (:func:`~focalnav.control.reactive.turn_terms`). An IR sensor reads exactly its 0.8 m
    maximum on both sides of a head-on obstacle, so the tie holds and the turn keeps one
    direction; two networks' outputs differ by a few cm of noise there, and the turn flipped
    sides from step to step (issue 24, diagnosis on tuning seeds). Within the margin the
    sides count as a tie, as for the IR sensor."""
    r = np.array(readings, dtype=np.float64)
    if margin_m > 0 and abs(r[0] - r[2]) < margin_m:
        r[0] = r[2] = max(r[0], r[2])
    return r


class TurnHold:
    """The car's centre turn with its direction held (one bit of state per trial).

    The controller turns the centre intrusion towards the side that reads farther; with the
    networks' few cm of side noise at a head-on obstacle that direction flipped from step to
    step (issue 24, tuning seeds). Here it is chosen at the first step the centre reads below
    ``react_m`` and kept until the centre reads ``react_m`` or more again; the side term is the
    controller's own. ``steer(readings, config)`` replaces :func:`~focalnav.control.reactive.car_steer`."""

    def __init__(self) -> None:
        self.direction = 0

    def steer(self, readings, config: ReactiveConfig = DEFAULT) -> float:
        side, centre = turn_terms(readings, config)
        if readings[1] < config.react_m:
            if self.direction == 0:
                self.direction = 1 if centre >= 0 else -1
            centre = abs(centre) * self.direction
        else:
            self.direction = 0
        return float(np.clip(config.k_side_steer * side + config.k_centre_steer * centre,
                             -config.max_steer, config.max_steer))


def start_pose(seed: int, *, y_jitter_m: float = 0.3, yaw_jitter_rad: float = 0.15,
               scenario: str = SCENARIO) -> tuple[float, float, float]:
    """Seeded start (x, y, yaw): the scenario's start plus uniform y and heading jitter."""
    sc = get_scenario(scenario)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(31,)))
    dy, dyaw = rng.uniform(-1.0, 1.0, size=2)
    return float(sc.start[0]), float(sc.start[1] + y_jitter_m * dy), float(sc.start[3] + yaw_jitter_rad * dyaw)


def run_avoidance_trial(vehicle: str, models: Sequence[TrainedProximityNet] | str, *, seed: int,
                        duration_s: float = 6.0, y_jitter_m: float = 0.3, yaw_jitter_rad: float = 0.15,
                        config: ReactiveConfig = DEFAULT, flow_config: FlowBalanceConfig = FLOW_DEFAULT,
                        rate_hz: float = 50.0, scenario: str = SCENARIO, scene_seed: int | None = None,
                        feature_config: ProximityFeatureConfig | None = None, error: int = 0,
                        side_margin_m: float = 0.0, hold_turn: bool = False) -> AvoidanceTrial:
    """Run one avoidance trial (see the module docstring).

    Parameters
    ----------
    vehicle : "car" (RC car) or "rover" (differential rover)
    models : a baseline mode name (:data:`BASELINE_MODES`) or three TrainedProximityNet in the
        order left, centre, right
    seed : non-negative int, the start jitter, chip noise and sensor noise
    duration_s : s, the run's length (it stops earlier at a collision)
    scenario : a scenario with the car's ``ppa`` camera and three IR sensors
    scene_seed : seed of the scene's layout (default: ``seed``), so that several trials can
        drive one room
    feature_config, error : the chip set-up and analog error level of the networks' features
        (default: the v1 set-up, level 0); they must match the networks' training data
    side_margin_m : m, networks mode only: side readings closer than this count as a tie before
        the controller (:func:`tie_break_sides`; 0: off); ``readings`` keep the networks' outputs
    hold_turn : car, networks mode only: the centre turn keeps its direction while the centre
        reads below the threshold (:class:`TurnHold`)
    """
    if vehicle not in VEHICLES:
        raise InputError(f"vehicle must be one of {sorted(VEHICLES)}, got {vehicle!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if not (np.isfinite(side_margin_m) and side_margin_m >= 0):
        raise InputError(f"side_margin_m must be a non-negative number of metres, got {side_margin_m!r}")
    if isinstance(models, str):
        if models not in BASELINE_MODES:
            raise InputError(f"models must be one of {BASELINE_MODES} or three networks, got {models!r}")
        mode, nets = models, ()
    else:
        nets = tuple(models)
        if len(nets) != 3 or [m.side for m in nets] != ["left", "centre", "right"]:
            raise InputError("models must be three networks with sides left, centre, right")
        mode = "networks"
    sc = get_scenario(scenario)
    scene_seed = seed if scene_seed is None else int(scene_seed)
    scene = sc.scene(scene_seed)
    veh = make_vehicle(VEHICLES[vehicle])
    x0, y0, yaw0 = start_pose(seed, y_jitter_m=y_jitter_m, yaw_jitter_rad=yaw_jitter_rad, scenario=scenario)
    state = VehicleState(position=(x0, y0, 0.0), yaw=yaw0)
    mounts = {m.name: m for m in sc.sensors}
    sensors = {n: make_sensor("ir", sensor2body=mounts[n].sensor2body, rate_hz=mounts[n].rate_hz) for n in IR_NAMES}
    seen: list[np.ndarray] = []
    # host CPU seconds by stage (StageTimes); a few process_time reads per step, nothing else
    spent = dict.fromkeys(("render", "features", "networks"), 0.0)
    clock = time.process_time
    latest = {"r": np.full(3, config.react_m + 0.1)}
    frame_fn = None
    seeing = None
    if mode == "ir-seeing":
        from focalnav.world.rangecast import RangeCaster

        caster = RangeCaster(scene)
        ir_cfg = sensors[IR_NAMES[0]].config

        def seeing(st: VehicleState) -> np.ndarray:
            rays = [st.body2world.compose(sensors[n].sensor2body) for n in IR_NAMES]
            d = caster.distances(np.array([r.translation for r in rays]), np.array([r.rotation[:, 0] for r in rays]),
                                 max_distance=ir_cfg.cutoff_range_m)
            return np.clip(d, ir_cfg.min_range_m, ir_cfg.max_range_m)

    if mode == "networks":
        cam = next(m for m in sc.cameras if m.name == "ppa")
        pipeline = ProximityFeatures(feature_config, error=error)
        pipeline.reset(seed=seed)
        for m in nets:
            m.net.reset()

        def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
            t0 = clock()
            irradiance = camera_irradiance(sc, cam, st.body2world, t, seed=scene_seed)
            t1 = clock()
            v = np.asarray(pipeline.step(irradiance).vector, dtype=np.float64)
            t2 = clock()
            latest["r"] = np.array([float(np.ravel(m.net.step(mask_features(v[None], m.mask)[0]))[0])
                                    for m in nets])
            t3 = clock()
            spent["render"] += t1 - t0
            spent["features"] += t2 - t1
            spent["networks"] += t3 - t2
            return {}

    elif mode == "optic-flow":
        from focalnav.systems.proximity.flow import flow_nearness

        cam = next(m for m in sc.cameras if m.name == "ppa")
        previous: dict[str, object] = {}
        latest["n"] = np.zeros(3)

        def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
            t0 = clock()
            irradiance = camera_irradiance(sc, cam, st.body2world, t, seed=scene_seed)
            spent["render"] += clock() - t0
            t0 = clock()
            if "image" in previous:
                dt = t - float(previous["t"])
                if dt > 0:
                    latest["n"] = flow_nearness(previous["image"], irradiance, dt=dt, yaw_rate=st.yaw_rate,
                                                fov_deg=cam.fov_deg).nearness
            previous["image"], previous["t"] = irradiance, t
            spent["features"] += clock() - t0
            return {}

    steer = TurnHold().steer if hold_turn and mode == "networks" else car_steer

    def controller(t: float, st: VehicleState, readings) -> CarCommand | TwistCommand:
        if mode == "optic-flow":
            n = latest["n"]
            seen.append(n)
            if vehicle == "car":
                return CarCommand(steer=flow_car_steer(n, flow_config, max_steer=config.max_steer),
                                  speed=car_speed_profile(t, config))
            v, w = flow_rover_twist(n, flow_config, reactive=config)
            return TwistCommand(v=v, omega=w)
        if mode == "oracle":
            r = np.array([readings[n].distance_m for n in IR_NAMES], dtype=np.float64)
        elif mode == "ir-seeing":
            r = seeing(st)
        elif mode == "none":
            r = np.full(3, config.react_m + 0.1)  # nothing is ever near: no reaction
        else:
            r = np.nan_to_num(latest["r"], nan=config.react_m + 0.1)
        seen.append(r)
        if mode == "networks" and side_margin_m > 0:
            r = tie_break_sides(r, side_margin_m)
        if vehicle == "car":
            return CarCommand(steer=steer(r, config), speed=car_speed_profile(t, config))
        v, w = rover_twist(r, config)
        return TwistCommand(v=v, omega=w)

    # only the oracle reads the IR sensors (each has its own seeded generator: leaving them out
    # of the other modes changes nothing else)
    wall0, cpu0 = time.perf_counter(), clock()
    ep = simulate(scene, veh, state, controller, rate_hz=rate_hz, duration_s=duration_s,
                  sensors=sensors if mode == "oracle" else None, seed=seed, frame_fn=frame_fn, stop_on_collision=True, metadata={"scenario": sc.id})
    cpu_s, wall_s = clock() - cpu0, time.perf_counter() - wall0
    xy = np.asarray(ep.positions_xyz)[:, :2]
    traj = np.column_stack([xy, np.asarray(ep.truth["rpy"])[:, 2]]).astype(np.float64)
    speed = np.abs(np.asarray(ep.truth["speed"], dtype=np.float64))
    hits = np.asarray(ep.truth["collision.collided"], dtype=bool)
    objs = np.asarray(ep.truth["collision.object_id"])
    in_zone = (traj[:, 0] > ZONE_X[0]) & (traj[:, 0] < ZONE_X[1])
    zs = speed[in_zone]
    rd = np.zeros((len(traj), 3))
    n = min(len(seen), len(traj))
    rd[:n] = np.asarray(seen[:n]).reshape(n, 3)
    if n < len(traj):
        rd[n:] = rd[n - 1] if n else np.nan
    return AvoidanceTrial(
        vehicle=vehicle, mode=mode, seed=seed, collided=bool(hits.any()),
        collision_object=int(objs[hits][0]) if hits.any() else 0,
        min_speed=float(zs.min()) if zs.size else float("nan"),
        max_speed=float(zs.max()) if zs.size else float("nan"),
        mean_speed=float(zs.mean()) if zs.size else float("nan"),
        passed=bool(traj[:, 0].max() >= ZONE_X[1]), trajectory=traj,
        timestamps=np.asarray(ep.timestamps, dtype=np.float64), readings=rd, start=(x0, y0, yaw0),
        scenario=sc.id, distance=float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0,
        stage_times=StageTimes.from_seconds(spent, cpu_s, wall_s, len(ep.timestamps), rate_hz))


__all__ = [
    "BASELINE_MODES",
    "CONTAINER_ID",
    "FALSE_POSITIVE_RANGE_M",
    "MODES",
    "SCENARIO",
    "STAGES",
    "VEHICLES",
    "ZONE_X",
    "AvoidanceTrial",
    "StageTimes",
    "TurnHold",
    "container_distance",
    "false_positive_measures",
    "object_kind",
    "run_avoidance_trial",
    "start_pose",
    "tie_break_sides",
    "train_avoidance_nets",
]
