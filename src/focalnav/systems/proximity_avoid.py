"""Proximity system, part 3: closed-loop obstacle avoidance (paper IV-B, Fig. 9).

A vehicle starts at ``proximity-test-room-v1``'s start (-2.5, 0) facing +x, with a seeded
jitter of its lateral position and heading, and drives towards the IR-dark container at the
origin. At each 50 Hz step:

- ``"networks"`` mode: the ``ppa`` camera is rendered, :class:`ProximityFeatures` computes the
  40 features, and the three proximity networks (left, centre, right; their own feature
  masks) are stepped once each; their outputs (m) are the readings;
- ``"oracle"`` mode: the true IR sensors' readings (m) are used instead (they cannot see the
  IR-dark container, only the walls);

and the state-less reactive controller (:mod:`focalnav.control.reactive`) turns them into a
command: steering for the RC car (throttle from the manual speed profile), (v, omega) for the
differential rover. The run stops at the first collision.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from focalnav.control.reactive import (
    DEFAULT,
    ReactiveConfig,
    car_speed_profile,
    car_steer,
    rover_twist,
)
from focalnav.core.errors import InputError
from focalnav.systems.proximity import ProximityFeatures, mask_features
from focalnav.systems.proximity_data import IR_NAMES, Dataset
from focalnav.systems.proximity_train import TrainedProximityNet, train_proximity_nets
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import simulate
from focalnav.world.vehicles import CarCommand, TwistCommand, VehicleState, make_vehicle

SCENARIO = "proximity-test-room-v1"
VEHICLES = {"car": "ackermann-car", "rover": "diff-rover"}
#: The measured zone of the paper's Fig. 9 (x, m).
ZONE_X = (-1.0, 1.0)


@dataclass(frozen=True, eq=False)
class AvoidanceTrial:
    """One avoidance run.

    Attributes
    ----------
    vehicle : "car" or "rover"; mode : "networks" or "oracle"; seed : int
    collided : bool, the run ended in a collision; collision_object : int (0 if none)
    min_speed, max_speed, mean_speed : float, m/s, over the steps with x in ZONE_X (NaN if none)
    passed : bool, the vehicle reached x >= ZONE_X[1]
    trajectory : ndarray (T, 3) float64, (x m, y m, yaw rad), world frame
    timestamps : ndarray (T,) float64, s
    readings : ndarray (T, 3) float64, m, what the controller saw (left, centre, right)
    start : (x, y, yaw) of the start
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


def train_avoidance_nets(dataset: Dataset, *, mask: str = "1111", n_hidden: int = 12, sample: int = 0,
                         epochs: int = 1000, trainer: str = "trainbr") -> tuple[TrainedProximityNet, ...]:
    """The three networks (left, centre, right) for :func:`run_avoidance_trial`."""
    return tuple(train_proximity_nets(dataset, mask=mask, n_hidden=n_hidden, sample=sample, side=side,
                                      epochs=epochs, trainer=trainer) for side in ("left", "centre", "right"))


def start_pose(seed: int, *, y_jitter_m: float = 0.3, yaw_jitter_rad: float = 0.15) -> tuple[float, float, float]:
    """Seeded start (x, y, yaw): the scenario's start plus uniform y and heading jitter."""
    sc = get_scenario(SCENARIO)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(31,)))
    dy, dyaw = rng.uniform(-1.0, 1.0, size=2)
    return float(sc.start[0]), float(sc.start[1] + y_jitter_m * dy), float(sc.start[3] + yaw_jitter_rad * dyaw)


def run_avoidance_trial(vehicle: str, models: Sequence[TrainedProximityNet] | str, *, seed: int,
                        duration_s: float = 6.0, y_jitter_m: float = 0.3, yaw_jitter_rad: float = 0.15,
                        config: ReactiveConfig = DEFAULT, rate_hz: float = 50.0) -> AvoidanceTrial:
    """Run one avoidance trial (see the module docstring).

    Parameters
    ----------
    vehicle : "car" (RC car) or "rover" (differential rover)
    models : "oracle", or three TrainedProximityNet in the order left, centre, right
    seed : non-negative int, the start jitter, chip noise and sensor noise
    duration_s : s, the run's length (it stops earlier at a collision)
    """
    if vehicle not in VEHICLES:
        raise InputError(f"vehicle must be one of {sorted(VEHICLES)}, got {vehicle!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if isinstance(models, str):
        if models != "oracle":
            raise InputError(f"models must be 'oracle' or three networks, got {models!r}")
        mode, nets = "oracle", ()
    else:
        nets = tuple(models)
        if len(nets) != 3 or [m.side for m in nets] != ["left", "centre", "right"]:
            raise InputError("models must be three networks with sides left, centre, right")
        mode = "networks"
    sc = get_scenario(SCENARIO)
    scene = sc.scene(seed)
    veh = make_vehicle(VEHICLES[vehicle])
    x0, y0, yaw0 = start_pose(seed, y_jitter_m=y_jitter_m, yaw_jitter_rad=yaw_jitter_rad)
    state = VehicleState(position=(x0, y0, 0.0), yaw=yaw0)
    mounts = {m.name: m for m in sc.sensors}
    sensors = {n: make_sensor("ir", sensor2body=mounts[n].sensor2body, rate_hz=mounts[n].rate_hz) for n in IR_NAMES}
    seen: list[np.ndarray] = []
    latest = {"r": np.full(3, config.react_m + 0.1)}
    frame_fn = None
    if mode == "networks":
        from focalnav.world.preview import render_views

        cam = next(m for m in sc.cameras if m.name == "ppa")
        pipeline = ProximityFeatures()
        pipeline.reset(seed=seed)
        for m in nets:
            m.net.reset()

        def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
            irradiance = render_views(sc, cam, st.body2world, t, seed=seed)[cam.name].irradiance
            v = np.asarray(pipeline.step(irradiance).vector, dtype=np.float64)
            latest["r"] = np.array([float(np.ravel(m.net.step(mask_features(v[None], m.mask)[0]))[0])
                                    for m in nets])
            return {}

    def controller(t: float, st: VehicleState, readings) -> CarCommand | TwistCommand:
        if mode == "oracle":
            r = np.array([readings[n].distance_m for n in IR_NAMES], dtype=np.float64)
        else:
            r = np.nan_to_num(latest["r"], nan=config.react_m + 0.1)
        seen.append(r)
        if vehicle == "car":
            return CarCommand(steer=car_steer(r, config), speed=car_speed_profile(t, config))
        v, w = rover_twist(r, config)
        return TwistCommand(v=v, omega=w)

    ep = simulate(scene, veh, state, controller, rate_hz=rate_hz, duration_s=duration_s, sensors=sensors,
                  seed=seed, frame_fn=frame_fn, stop_on_collision=True, metadata={"scenario": sc.id})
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
        timestamps=np.asarray(ep.timestamps, dtype=np.float64), readings=rd, start=(x0, y0, yaw0))


__all__ = ["SCENARIO", "VEHICLES", "ZONE_X", "AvoidanceTrial", "run_avoidance_trial", "start_pose",
           "train_avoidance_nets"]
