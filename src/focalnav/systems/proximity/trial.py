"""Proximity system, part 2a: one logged trial of the training data set.

:func:`collect_trial` drives one trial at 50 Hz, renders the ``ppa`` camera every step, runs
:class:`~focalnav.systems.proximity.features.ProximityFeatures` on it and records features, IR
readings and ground truth with the same timestamps (IR and camera read the state of the same
step). A collision ends the trial (``stop_on_collision``), as it would end a real run; the
last step is then flagged in ``collisions``.

On disk (:func:`save_trial`, :func:`load_trial`): one NPZ per trial (no pickle, atomic temp
file + :func:`os.replace`); a corrupt or foreign file raises :class:`InputError` naming it.
"""

from __future__ import annotations

import json
import time
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import write_npz
from focalnav.systems.proximity.driver import DriverConfig, HumanDriver
from focalnav.systems.proximity.features import ProximityFeatureConfig, ProximityFeatures, mirror
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import simulate
from focalnav.world.vehicles import VehicleState, make_vehicle

#: IR sensors in data-set column order: left (+30 deg), centre (0 deg), right (-30 deg).
IR_NAMES = ("ir-left", "ir-centre", "ir-right")
FORMAT = "focalnav-proximity-trial"
FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class ProximityTrial:
    """One logged drive.

    Attributes
    ----------
    scenario_id, seed : the room and the seed of everything (layout, driver, sensor noise, chip)
    rate_hz, duration_s : loop rate (Hz) and requested length (s); a collision ends it sooner
    error : analog error level of the feature pipeline
    timestamps : (T,) float64 s; features, IR and truth rows share them
    features : (T, 40) float32, the pipeline's vectors (order of :mod:`focalnav.systems.proximity.features`)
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


def camera_irradiance(scenario, mount, body2world, t: float, *, seed: int) -> np.ndarray:
    """Linear irradiance (H, W) float32 of single camera ``mount`` of ``scenario`` at
    ``body2world`` and time ``t`` (s): ``render_views(...)[mount.name].irradiance`` without the
    colour image render_views also makes (the loops here use only the irradiance; equal bit for
    bit, tested). Scenarios with a ground field, lasers or a stereo mount go through
    render_views."""
    from focalnav.world.preview import render_views

    if scenario.ground_field is not None or scenario.lasers or mount.baseline_m:
        return render_views(scenario, mount, body2world, t, seed=seed)[mount.name].irradiance
    from focalnav.world.camera import Camera
    from focalnav.world.render import render_irradiance

    camera = Camera(mount.width, mount.height, mount.fov_deg)
    return render_irradiance(scenario.scene(seed, t), camera, body2world.compose(mount.cam2body))


def collect_trial(scenario_id: str, *, seed: int, duration_s: float, rate_hz: float = 50.0,
                  error: int = 0, start_yaw: float | None = None,
                  driver_config: DriverConfig | None = None,
                  feature_config: ProximityFeatureConfig | None = None) -> ProximityTrial:
    """Drive the RC car in ``scenario_id`` (layout ``seed``) with :class:`HumanDriver` and log it.

    The car starts at the scenario's start point (kept clear of boxes) facing ``start_yaw``
    (default: a seeded random heading). Each step renders the scenario's ``ppa`` camera and
    feeds it to a :class:`ProximityFeatures` pipeline (``feature_config``, default the v1
    set-up; error level ``error``, chip noise from ``seed``). Same arguments, same arrays bit for bit.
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
    pipeline = ProximityFeatures(feature_config, error=error)
    pipeline.reset(seed=seed)
    vectors: list[np.ndarray] = []

    def frame_fn(t: float, st: VehicleState) -> dict[str, np.ndarray]:
        irradiance = camera_irradiance(sc, cam, st.body2world, t, seed=seed)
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


__all__ = ["IR_NAMES", "ProximityTrial", "camera_irradiance", "collect_trial", "load_trial", "mirror_trial", "save_trial"]
