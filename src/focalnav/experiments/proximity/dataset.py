"""``proximity-dataset-v1``: collecting the proximity paper's training data set.

Each trial is one trial of the data set (:func:`focalnav.systems.proximity.data.trial_plan`):
the scripted "human" driver drives the RC car in a training room at 50 Hz while the ``ppa``
camera is rendered and the 40 on-sensor features computed, next to the three IR sensors.
The trial is written to a temporary folder and read back (``roundtrip``), and reports:

- ``steps``, ``duration`` (simulated s), ``collisions`` (0/1: a collision ends the trial);
- per IR sensor (left +30 deg, centre, right -30 deg): mean and min distance reading (m) and
  the fraction of steps with a reading < 0.8 m (an obstacle within the sensor's range), and
  ``obstacle_in_range`` for any of the three;
- ``mean_speed`` (m/s; the paper drove 0.9-1.9 m/s), ``reversals`` of the driver;
- the mean of each feature type's block (parallax steps, band-pass fill, static and dynamic
  corner counts);
- ``sim_time_per_s``: host seconds per simulated second of driving.

Profiles: ``quick`` 4 trials of 3-5 s (both rooms, 2 train / 2 test); ``full`` the paper's
50 trials of 10-50 s (25 train / 25 test).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.proximity.data import DatasetSpec, feature_type_means, trial_plan
from focalnav.systems.proximity.trial import (
    IR_NAMES,
    collect_trial,
    load_trial,
    mirror_trial,
    save_trial,
)

IR_RANGE_M = 0.8
QUICK = DatasetSpec(n_trials=4, n_train=2, min_duration_s=3.0, max_duration_s=5.0)
FULL = DatasetSpec()


def _trials(profile: str) -> Sequence[Trial]:
    spec = QUICK if profile == "quick" else FULL
    return [Trial(key=f"trial-{p.index:03d}",
                  params={"scenario": p.scenario_id, "duration_s": p.duration_s, "split": p.split,
                          "index": p.index, "rate_hz": spec.rate_hz, "error": spec.error},
                  seed=p.seed)
            for p in trial_plan(spec)]


def _run_trial(trial: Trial) -> list[Metric]:
    p = trial.params
    start = time.perf_counter()
    data = collect_trial(p["scenario"], seed=trial.seed, duration_s=float(p["duration_s"]),
                         rate_hz=float(p.get("rate_hz", 50.0)), error=int(p.get("error", 0)))
    wall = time.perf_counter() - start
    with tempfile.TemporaryDirectory(prefix="proximity-dataset-") as tmp:
        back = load_trial(save_trial(Path(tmp) / "trial.npz", data))
    simulated = float(data.timestamps[-1] - data.timestamps[0]) if len(data) > 1 else 0.0
    metrics = [
        Metric("steps", float(len(data)), "steps"),
        Metric("duration", simulated, "s"),
        Metric("collisions", float(data.collided), "count", note="a collision ends the trial"),
        Metric("mean_speed", float(data.speed.mean()), "m/s", note="paper: driven at 0.9-1.9 m/s"),
        Metric("reversals", float(data.info.get("reversals", 0)), "count"),
        Metric("obstacle_in_range", float(np.mean((data.ir < IR_RANGE_M).any(axis=1))), "fraction",
               note="steps with any IR reading < 0.8 m"),
    ]
    for col, name in enumerate(IR_NAMES):
        ir = data.ir[:, col]
        metrics += [Metric(f"{name}/mean", float(ir.mean()), "m"),
                    Metric(f"{name}/min", float(ir.min()), "m"),
                    Metric(f"{name}/in_range", float(np.mean(ir < IR_RANGE_M)), "fraction")]
    for kind, value in feature_type_means(data.features).items():
        metrics.append(Metric(f"feature_mean/{kind}", value, ""))
    mirrored = mirror_trial(data)
    metrics += [
        Metric("roundtrip", float(back.equals(data)), "bool", note="NPZ write + read back, bit for bit"),
        Metric("mirror_involution", float(mirror_trial(mirrored).equals(data)), "bool"),
        Metric("sim_time_per_s", wall / simulated if simulated > 0 else float("nan"), "s/s",
               note="host time per simulated second (render + features + driver), one core"),
    ]
    return metrics


EXPERIMENT = register(Experiment(
    id="proximity-dataset-v1",
    title="Proximity training data: features and IR readings while driving the training rooms",
    summary=("Drives the RC car through the two training rooms with a scripted 'human' driver "
             "(reaction delay, steering noise, random navigation plan so yaw does not give the "
             "obstacles away) at 50 Hz, logging the 40 on-sensor features of the rendered "
             "camera, the three IR proximity sensors (+30, 0, -30 deg) and ground truth. The "
             "paper collected 50 trials of 10-50 s (25 train, 25 test), mirrored left-right "
             "to 100 sequences; this experiment reports per-trial statistics of that data."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run_trial,
    departures=(
        "A scripted driver (gap-following arcs toward seeded random goals, 0.25 s reaction "
        "delay, OU steering noise, seeded 0.9-1.9 m/s throttle) stands in for the paper's "
        "human driver; it sees true ray-cast distances, not the IR sensors.",
        "The rooms, boxes and lighting are rendered (focalnav.world), not the paper's real "
        "rooms; the box layout changes with each trial's seed.",
        "A collision ends a trial (the paper's trials were driven without crashes).",
        "The IR sensors are a simulated Sharp GP2Y0A21 model (focalnav.world.sensors).",
    ),
))
