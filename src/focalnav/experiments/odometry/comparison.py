"""``odometry-comparison-v3``: on-sensor VO, PX4FLOW-style flow, on-sensor VO with target
correction and an OpenCV VO on the same flight (the VO paper's Table 2, Figs. 9-11), and the
long complex path (Fig. 12). Every system is assessed against the truth (primary) and GPS
(``<system>.vs_gps.*``, as the paper), beside the no-motion and plan dead-reckoning baselines
and the GPS's own error (``odometry-circuits-v2``'s :func:`span_metrics`).

v2 (replaces v1): key-frame headings, constant-velocity search start and sub-step refinement,
truth as the primary reference, the baselines, chip error level 1, the real lens and IMU
errors of ``odometry-circuits-v2`` (``LENS``, ``IMU_ERRORS``).

v3 (replaces v2; the OpenCV VO's numbers change, the other systems' do not): the OpenCV VO
baseline no longer integrates a key-frame fit with fewer inliers than its own threshold (it
re-keys on the last well-fitted frame instead: :mod:`focalnav.systems.odometry.opencv_vo`);
through the v2 lens that bug made its track 1.4-2.5x too long.

Trials
------
- ``rectangle-target``: the rectangle of ``odometry-rectangle-v1`` with its ~1 m ring target
  by the (50, 0) corner. Every frame runs the alignment VO and then, on the same chip, target
  extraction by repeated flood-and-invert; the PX4FLOW-style sensor (central 64 x 64 crop,
  gyro-compensated, rangefinder-scaled) and the OpenCV VO (KLT + 4-DOF fit, every 4th frame)
  see the same frames. While the target is detected the VO position is reset to the one its
  known location implies.
- ``complex``: ``odometry-complex-v1``'s ~790 m path, on-sensor VO only.

Profiles: ``quick`` (a smoke test) flies one circuit at 50 Hz (OpenCV VO on every 4th frame) and
the first leg of the complex path (~76 m) at 50 Hz; ``full`` flies two circuits (the paper's Table 2
flight is ~316 m) and the whole complex path, at 200 Hz (OpenCV VO on every 4th frame).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.odometry.circuits import (
    BASELINES,
    IMU_ERRORS,
    LENS,
    baseline_tracks,
    calibration,
    plot_tracks,
    span_metrics,
    write_tracks,
)
from focalnav.experiments.registry import Experiment, Metric, Trial, register

PROFILES = {
    "quick": {"laps": 1, "rate": 50.0, "complex_legs": 1, "heights": (4.0, 6.0), "leg": 20.0, "cv_every": 4},
    "full": {"laps": 2, "rate": 200.0, "complex_legs": 0, "heights": (3.0, 4.0, 5.0, 6.0, 7.0), "leg": 40.0,
             "cv_every": 4},
}
#: Table 2: system -> (track length diff %, mean error m, end m, end %).
PAPER = {"vo": (-3.79, 1.27, 0.98, 0.31), "px4flow": (-1.76, 1.54, 2.10, 0.67), "vo-target": (-2.58, 1.57, 1.59, 0.51)}
#: Fig. 12 / conclusions: ~790 m, end point just over 15 m, error below 20 m throughout.
PAPER_COMPLEX = {"end_point_m": 15.0, "max_error_m": 20.0, "track_length_m": 790.0}
SYSTEMS = ("vo", "px4flow", "vo-target", "opencv")
#: Chip error level of both trials (analogue capture and edges; the alignment is digital).
NOISE_LEVEL = 1
LABELS = {"vo": "SCAMP-5 (on-sensor VO)", "px4flow": "PX4FLOW-style", "vo-target": "SCAMP-5 w/ target correction",
          "opencv": "OpenCV VO (KLT + 4-DOF)"}


def _trials(profile: str) -> Sequence[Trial]:
    p = PROFILES["quick" if profile == "quick" else "full"]
    common = {"frame_rate_hz": p["rate"], "calibration_heights_m": list(p["heights"]), "calibration_leg_m": p["leg"]}
    return [Trial(key="rectangle-target", seed=10, params={**common, "laps": p["laps"], "opencv_every": p["cv_every"]}),
            Trial(key="complex", seed=11, params={**common, "complex_legs": p["complex_legs"]})]


def _key(trial: Trial) -> tuple:
    p = trial.params
    return (trial.key, float(p["frame_rate_hz"]), tuple(float(h) for h in p["calibration_heights_m"]),
            float(p["calibration_leg_m"]), int(p.get("laps", 0)), int(p.get("complex_legs", 0)),
            int(p.get("opencv_every", 4)), int(trial.seed))


@functools.lru_cache(maxsize=4)
def _run(key: str, rate: float, heights: tuple[float, ...], leg: float, laps: int, complex_legs: int,
         opencv_every: int, seed: int):
    from focalnav.systems.odometry import mission
    from focalnav.systems.odometry import vo as od
    from focalnav.systems.odometry.evaluate import tracks
    from focalnav.world.render import LensModel
    from focalnav.world.scenarios import get_scenario
    from focalnav.world.vehicles import rectangle_waypoints

    cal = calibration(heights, rate, leg, NOISE_LEVEL)
    cfg = od.OdometryConfig(noise_level=NOISE_LEVEL)
    hard = {"imu": IMU_ERRORS, "lens": LensModel(**LENS)}
    if key == "rectangle-target":
        sc = get_scenario("odometry-rectangle-v1")
        wp = rectangle_waypoints(laps=laps)
        flight = mission.fly(sc.id, waypoints=wp, start=(0.0, 0.0, 5.0, 0.0), frame_rate_hz=rate, seed=seed,
                             **hard)
        meas = od.measure(flight, cfg, target=True, px4flow=True, opencv_every=opencv_every)
        trk = tracks(flight, meas, cal, target_xy=sc.ground_field.target_xy)
    else:
        sc = get_scenario("odometry-complex-v1")
        wp = np.array(sc.waypoints)[:complex_legs] if complex_legs else np.array(sc.waypoints)
        flight = mission.fly(sc.id, waypoints=wp, frame_rate_hz=rate, seed=seed, **hard)
        meas = od.measure(flight, cfg)
        trk = tracks(flight, meas, cal)
    trk.update(baseline_tracks(flight, wp, sc.speed_mps))
    return flight, meas, trk


def _run_trial(trial: Trial) -> list[Metric]:
    flight, meas, trk = _run(*_key(trial))
    out: list[Metric] = []
    if trial.key == "rectangle-target":
        for k, name in enumerate(SYSTEMS):
            if name not in trk:
                out.append(Metric(f"{name}.mean_abs_error_m", float("nan"), "m", note="no detection / not run"))
                continue
            note = f"Table 2, {LABELS[name]}" if name in PAPER else LABELS[name] + " (not in the paper)"
            m = span_metrics(name, flight, trk, name, PAPER.get(name), note)
            # the baselines and the GPS's error are the same for every system: once
            out += m if k == 0 else [x for x in m if not x.name.startswith(tuple(f"{name}.{b}." for b in
                                                                                 (*BASELINES, "gps")))]
        detected = meas.target_bbox[:, 0] >= 0
        tchip = meas.target_chip_time_s[1:]
        both = meas.vo_chip_time_s[1:] + tchip
        out += [Metric("target_detections", float(detected.sum()), "frames", note="frames with the target extracted"),
                Metric("target_passes", float(np.sum(np.diff(detected.astype(int)) == 1) + detected[0]), "",
                       note="separate sightings (the paper: twice)"),
                Metric("vo_plus_target_chip_rate_hz", 1.0 / float(both.mean()), "Hz",
                       note="both algorithms per frame on one chip (paper: both at 200 Hz, ~400 Hz combined)")]
    else:
        from focalnav.systems.odometry import vo as od

        full = trial.params.get("complex_legs", 0) == 0
        paper = (None, None, PAPER_COMPLEX["end_point_m"], 2.5) if full else None
        out += span_metrics("complex", flight, trk, "vo", paper, "Fig. 12 / conclusions")
        e = od.evaluate(flight, trk["vo"])
        out += [Metric("complex.track_length_m", e.vs_truth.ref_length_m, "m",
                       PAPER_COMPLEX["track_length_m"] if full else None, "true track length (Fig. 12: ~790 m)"),
                Metric("complex.max_error_m", e.vs_truth.max_error_m, "m", PAPER_COMPLEX["max_error_m"] if full
                       else None, "Fig. 12: below 20 m (vs GPS); here vs the truth"),
                Metric("complex.vs_gps.max_error_m", e.vs_gps.max_error_m, "m",
                       PAPER_COMPLEX["max_error_m"] if full else None, "Fig. 12: below 20 m; vs GPS")]
    out.append(Metric("saturated_frames", float(meas.vo_saturated.sum()), "frames",
                      note="frames whose search still moved in its last iteration (motion possibly under-read)"))
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    trials = {(r.trial_key, r.seed): r.params for r in rows}
    out: list[Path] = []
    for (key, seed), params in sorted(trials.items()):
        flight, _meas, trk = _run(*_key(Trial(key=key, params=params, seed=seed)))
        write_tracks(flight, trk, out_dir, key)
        names = SYSTEMS if key == "rectangle-target" else ("vo",)
        title = ("Table 2 flight: all systems vs truth and GPS (Figs. 10-11)" if key == "rectangle-target"
                 else "complex path, on-sensor VO vs truth and GPS (Fig. 12)")
        caption = ("The Table 2 flight processed by every system (cf. paper Figs. 10-11)." if key == "rectangle-target"
                   else "The complex path (cf. paper Fig. 12), on-sensor VO only.")
        out.append(plot_tracks(flight, trk, out_dir / f"odometry-comparison-{key}.png", title, names,
                               caption=caption))
    return out


EXPERIMENT = register(Experiment(
    id="odometry-comparison-v3",
    title="On-sensor VO vs PX4FLOW-style, target correction and OpenCV VO; complex path (VO paper Table 2, Fig. 12)",
    summary=("The same multirotor flights processed by four systems: the on-sensor alignment VO, a "
             "PX4FLOW-style block-matching flow sensor with its gyro compensation and the rangefinder, "
             "the on-sensor VO reset by on-chip target extraction (flood-and-invert of the ring target by a "
             "corner), and a conventional OpenCV VO. Paper Table 2: SCAMP-5 -3.79 %, 1.27 m, 0.98 m / "
             "0.31 %; PX4FLOW -1.76 %, 1.54 m, 2.10 m / 0.67 %; SCAMP-5 with target correction -2.58 %, "
             "1.57 m, 1.59 m / 0.51 %. Fig. 12: ~790 m complex path, end point just over 15 m, error below "
             "20 m (all against GPS). Here against the truth first, GPS beside it, with no-motion and plan "
             "dead-reckoning baselines and the GPS's own error."),
    paper="ppa-visual-odometry-uas",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "The PX4FLOW-style sensor runs the firmware's algorithm on the central 64 x 64 crop of the PPA "
        "camera's frames (12.8 deg field of view, unbinned) at the PPA frame rate: the real sensor's 16 mm "
        "lens (5.5 deg) would see texture finer than our 2-4 cm ground images.",
        "Target correction resets the position to the one implied by the target's known location and its "
        "pixel position (the paper assumed zero error at detection); detections must leave a survivor box "
        "of 6-90 px.",
        "The OpenCV VO runs on every 4th frame (50 Hz) in the full profile, every 4th of 50 (12.5 Hz) quick, with its own constant "
        "scale factor; not in the paper.",
        "Baseline scale factors and f(h) come from the calibration flights (seeds 1000+), as in "
        "odometry-circuits-v2; GPS, flight simulation, lens and IMU errors as there; chip error level 1.",
        "Quick profile: one circuit and the first leg (~76 m) of the complex path at 50 Hz; full: "
        "two circuits and the whole ~790 m path at 200 Hz.",
    ),
))
