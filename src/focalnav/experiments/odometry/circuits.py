"""``odometry-circuits-v2``: the 50 x 25 m rectangle flown four times at 5 m AGL and 3 m/s with
a 90 deg yaw at each corner (the VO paper's Table 1 and Fig. 8).

One trial flies the four circuits in ``odometry-rectangle-v1``'s field, renders every frame of
the downward 256 x 256 camera, runs the on-sensor alignment VO on the simulated chip and
post-processes it with the IMU and rangefinder (eqs. 1-5) using f(h) fitted on separate
calibration flights (straight legs at other seeds and heights). Each circuit is assessed on its
own (its track re-anchored at the known start corner) and all four combined: track length
difference %, mean absolute error, end-point distance (m and % of the track length) against
the **truth** (the primary reference; ``<span>.vs_gps.*`` beside it against GPS, as the paper),
next to the baselines that expose a method doing nothing useful: ``no_motion`` (the estimate
held at the start -- on a closed circuit its end-point error is small by construction) and
``plan`` (dead reckoning from the mission plan: the waypoints at the commanded speed with the
corner yaw pauses, no sensor), and the GPS's own error against the truth (``gps.*``).

v2 (replaces v1): the key-frame headings of the chip's rotation fused with the IMU yaw (v1
rotated each increment by the current IMU yaw), the constant-velocity search start and
sub-step refinement, truth as the primary reference, the baselines, chip error level 1, a real
lens (distortion, vignetting: ``LENS``) and IMU attitude biases, drift and latency
(``IMU_ERRORS``), on the evaluated and the calibration flights alike.

Profiles
--------
- ``quick`` (a smoke test): 1 circuit at 50 Hz, calibration at 4 and 6 m on 20 m legs at 50 Hz,
  chip error level 1 (the VO's search starts from the predicted shift, so 50 Hz's larger
  steps stay inside its range).
- ``full``: the paper's 4 circuits at 200 Hz, calibration at 3-7 m on 40 m legs at 200 Hz, at
  chip error levels 1 and 3.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register

PROFILES = {
    "quick": {"laps": 1, "rate": 50.0, "heights": (4.0, 6.0), "leg": 20.0, "levels": (1,)},
    "full": {"laps": 4, "rate": 200.0, "heights": (3.0, 4.0, 5.0, 6.0, 7.0), "leg": 40.0, "levels": (1, 3)},
}
#: The harder hardware of v2 (issue 21 part 5; our choices, the paper states none): IMU attitude
#: biases, a slow yaw drift and a 10 ms attitude latency (2 frames at 200 Hz)...
IMU_ERRORS = {"attitude_bias_std_deg": 0.2, "yaw_bias_std_deg": 1.0, "yaw_drift_std_deg_per_min": 0.5,
              "attitude_delay_s": 0.01}
#: ...and a real lens: mild barrel distortion (k1 -0.1: ~4.5 % at the corners of the 50 deg
#: field) and the natural cos^4 vignetting (0.48 at the corners).
LENS = {"k1": -0.1, "k2": 0.0, "vignetting_power": 4.0}
#: Table 1 (after scaling): circuit -> (track length diff %, mean abs error m, end m, end %).
PAPER = {"1": (-5.12, 1.63, 0.61, 0.39), "2": (-3.01, 1.30, 1.07, 0.69), "3": (-3.40, 1.38, 1.43, 0.92),
         "4": (-4.15, 2.81, 3.76, 2.47), "combined": (-3.90, 1.63, 3.53, 0.57)}


def _trials(profile: str) -> Sequence[Trial]:
    p = PROFILES["quick" if profile == "quick" else "full"]
    return [Trial(key=f"circuits/level{lv}", seed=0,
                  params={"laps": p["laps"], "frame_rate_hz": p["rate"], "calibration_heights_m": list(p["heights"]),
                          "calibration_leg_m": p["leg"], "noise_level": lv})
            for lv in p["levels"]]


@functools.lru_cache(maxsize=8)
def calibration(heights: tuple[float, ...], rate: float, leg: float, noise_level: int, baselines: bool = True):
    from focalnav.systems.odometry import vo as od
    from focalnav.systems.odometry.evaluate import calibrate
    from focalnav.world.render import LensModel

    return calibrate(heights, frame_rate_hz=rate, leg_m=leg, config=od.OdometryConfig(noise_level=noise_level),
                     baselines=baselines, imu=IMU_ERRORS, lens=LensModel(**LENS))


@functools.lru_cache(maxsize=4)
def _run(laps: int, rate: float, heights: tuple[float, ...], leg: float, noise_level: int, seed: int):
    from focalnav.systems.odometry import mission
    from focalnav.systems.odometry import vo as od
    from focalnav.systems.odometry.evaluate import tracks
    from focalnav.world.render import LensModel
    from focalnav.world.vehicles import rectangle_waypoints

    cal = calibration(heights, rate, leg, noise_level)  # shared with comparison-v3
    wp = rectangle_waypoints(laps=laps)
    flight = mission.fly(waypoints=wp, start=(0.0, 0.0, 5.0, 0.0), frame_rate_hz=rate, seed=seed,
                         imu=IMU_ERRORS, lens=LensModel(**LENS))
    meas = od.measure(flight, od.OdometryConfig(noise_level=noise_level))
    trk = tracks(flight, meas, cal)
    trk.update(baseline_tracks(flight, wp, SPEED_MPS))
    return flight, meas, cal, trk


#: The rectangle mission's commanded speed (m/s; the controller's default, as the paper's 3 m/s).
SPEED_MPS = 3.0
#: The baselines a headline number stands beside (track names of :func:`baseline_tracks`).
BASELINES = ("no_motion", "plan")


def baseline_tracks(flight, waypoints, speed_mps: float) -> dict[str, np.ndarray]:
    """The no-motion and plan dead-reckoning tracks (F, 2) of one flight."""
    from focalnav.systems.odometry import vo as od

    return {"no_motion": od.held_track(flight), "plan": od.planned_track(flight, waypoints, speed_mps)}


def _key(trial: Trial) -> tuple:
    p = trial.params
    return (int(p["laps"]), float(p["frame_rate_hz"]), tuple(float(h) for h in p["calibration_heights_m"]),
            float(p["calibration_leg_m"]), int(p["noise_level"]), int(trial.seed))


def span_metrics(prefix: str, flight, trk: dict, name: str, paper: tuple | None, note: str, *,
                 t0: float | None = None, t1: float | None = None, reanchor: bool = False) -> list[Metric]:
    """Track ``name``'s errors over [t0, t1]: against the truth (``prefix.*``, the primary
    reference) and GPS (``prefix.vs_gps.*``), the paper's figures (measured against GPS) on
    both; then each baseline's and the GPS's own errors against the truth beside them."""
    from focalnav.systems.odometry import vo as od

    e = od.evaluate(flight, trk[name], t0=t0, t1=t1, reanchor=reanchor)
    pp = paper or (None, None, None, None)
    out: list[Metric] = []
    for ref, tag, what in ((e.vs_truth, "", "vs the truth"), (e.vs_gps, ".vs_gps", "vs GPS")):
        n = f"{note} (paper: vs GPS); here {what}"
        # The paper measured against GPS, so the vs-GPS error of the circuits combined is the
        # comparable headline; the truth rows above it are the primary reference.
        headline = ("circuits combined: mean abs. error vs GPS (the paper's reference)"
                    if prefix == "combined" and tag == ".vs_gps" and name == "vo" else "")
        out += [Metric(f"{prefix}{tag}.length_diff_pct", ref.length_diff_pct, "%", pp[0], n),
                Metric(f"{prefix}{tag}.mean_abs_error_m", ref.mean_abs_error_m, "m", pp[1], n,
                       better="lower", headline=headline),
                Metric(f"{prefix}{tag}.end_point_m", ref.end_point_m, "m", pp[2], n, better="lower"),
                Metric(f"{prefix}{tag}.end_point_pct", ref.end_point_pct, "%", pp[3], n,
                       better="lower")]
    for base in BASELINES:
        b = od.evaluate(flight, trk[base], t0=t0, t1=t1, reanchor=reanchor).vs_truth
        why = BASELINE_NOTES[base]
        out += [Metric(f"{prefix}.{base}.mean_abs_error_m", b.mean_abs_error_m, "m", note=why),
                Metric(f"{prefix}.{base}.end_point_pct", b.end_point_pct, "%", note=why)]
    g = od.gps_errors(flight, t0=t0, t1=t1)
    out += [Metric(f"{prefix}.gps.mean_abs_error_m", g.mean_abs_error_m, "m",
                   note="the simulated GPS's own error vs the truth (the floor of any comparison against GPS)")]
    return out


BASELINE_NOTES = {
    "no_motion": "baseline: the estimate held at the start (vs the truth)",
    "plan": "baseline: dead reckoning from the mission plan, no sensor (vs the truth)",
}


def _run_trial(trial: Trial) -> list[Metric]:
    from focalnav.systems.odometry import vo as od

    flight, meas, cal, trk = _run(*_key(trial))
    out: list[Metric] = []
    spans = od.circuit_spans(flight)
    for k, (t0, t1) in enumerate(spans, start=1):
        out += span_metrics(f"circuit{k}", flight, trk, "vo", PAPER.get(str(k)), f"Table 1, circuit {k}",
                            t0=t0, t1=t1, reanchor=True)
    out += span_metrics("combined", flight, trk, "vo", PAPER["combined"], "Table 1, circuits combined")
    e1 = od.evaluate(flight, trk["vo-eq1"])
    lit = "eqs. (1), (3) applied literally in the body frame (wrong during the corner yaw turns)"
    out += [Metric("combined.eq1_literal.mean_abs_error_m", e1.vs_truth.mean_abs_error_m, "m", PAPER["combined"][1],
                   lit + "; vs the truth"),
            Metric("combined.eq1_literal.end_point_pct", e1.vs_truth.end_point_pct, "%", PAPER["combined"][3],
                   lit + "; vs the truth"),
            Metric("combined.eq1_literal.vs_gps.mean_abs_error_m", e1.vs_gps.mean_abs_error_m, "m",
                   PAPER["combined"][1], lit + "; vs GPS")]
    chip = meas.vo_chip_time_s[1:]
    e = od.evaluate(flight, trk["vo"])
    out += [
        Metric("track_length_m", e.vs_truth.ref_length_m, "m", 620.0 if len(spans) == 4 else None,
               "true track length at the GPS fix times (paper: ~620 m of GPS track for 4 circuits)"),
        Metric("vo_chip_time_us", 1e6 * float(chip.mean()), "us", note="estimated chip time per frame (HDR capture, edges, alignment)"),
        Metric("vo_chip_rate_hz", 1.0 / float(chip.mean()), "Hz", note="paper: > 1000 Hz possible"),
        Metric("key_frames", float(meas.vo_new_key.sum()), "", note="key-frames taken"),
        Metric("saturated_frames", float(meas.vo_saturated.sum()), "frames",
               note="frames whose search still moved in its last iteration (motion possibly under-read)"),
        Metric("f_h_at_5m", float(cal.f_of_h(np.array([5.0]))[0]), "", note="fitted scaling f(5 m)"),
        Metric("frames", float(len(meas.frame_times)), "", note=f"frames at {flight.frame_rate_hz:g} Hz"),
    ]
    return out


def write_tracks(flight, trk: dict, out_dir: Path, stem: str) -> list[Path]:
    """Each estimated track as TUM (and the GPS reference; the truth is the ``truth`` track)
    under ``out_dir/tracks``."""
    from focalnav.core.trajectory import write_trajectory
    from focalnav.systems.odometry.evaluate import as_trajectory, gps_trajectory

    d = out_dir / "tracks"
    d.mkdir(parents=True, exist_ok=True)
    paths = [write_trajectory(d / f"{stem}-gps.tum", gps_trajectory(flight))]
    for name, xy in trk.items():
        paths.append(write_trajectory(d / f"{stem}-{name}.tum", as_trajectory(flight, xy)))
    return paths


def plot_tracks(flight, trk: dict, path: Path, title: str, names: Sequence[str] = ("vo",),
                caption: str = "") -> Path:
    """Tracks with the truth and GPS (left) and the error against the truth vs distance
    travelled (right); ``caption`` goes before the figure's reading guide."""
    from focalnav.experiments.figures import new_figure, save_png

    fig = new_figure(9.0, 3.8)
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    ax.plot(flight.gps_xyz[:, 0], flight.gps_xyz[:, 1], ".", ms=1.5, color="tab:gray", label="GPS")
    ft = flight.frame_times
    truth = trk["truth"]
    ax.plot(truth[:, 0], truth[:, 1], lw=0.7, color="k", label="truth")
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(truth, axis=0).T))])
    gps_at = np.stack([np.interp(ft, flight.gps_times, flight.gps_xyz[:, i]) for i in range(2)], axis=1)
    ax2.plot(dist, np.hypot(*(gps_at - truth).T), lw=0.6, color="tab:gray", label="GPS")
    for name in (*names, "plan"):
        if name not in trk:
            continue
        ax.plot(trk[name][:, 0], trk[name][:, 1], lw=0.9, label=name)
        ax2.plot(dist, np.hypot(*(trk[name] - truth).T), lw=0.8, label=name)
    ax.set_aspect("equal", adjustable="datalim")  # a long thin path keeps a readable box
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(fontsize=6)
    ax.set_title(title, fontsize=8)
    ax2.set_xlabel("distance travelled (m)")
    ax2.set_ylabel("|estimate - truth| (m)")
    ax2.legend(fontsize=6)
    guide = ("Left: top view of the flown track (truth, black), the GPS fixes (grey dots), each estimate "
             "and the plan dead-reckoning baseline, equal scale on both axes. Right: each track's "
             "horizontal distance from the truth against the distance flown; an estimate is useful where "
             "its line stays below the GPS's own error (grey) and the plan baseline.")
    return save_png(fig, path, caption=f"{caption} {guide}".strip())


def _figures(rows, out_dir: Path) -> list[Path]:
    trials = {(r.trial_key, r.seed): r.params for r in rows if r.metric == "combined.mean_abs_error_m"}
    out: list[Path] = []
    for (key, seed), params in sorted(trials.items()):
        trial = Trial(key=key, params=params, seed=seed)
        flight, _meas, _cal, trk = _run(*_key(trial))
        stem = key.replace("/", "-")
        write_tracks(flight, trk, out_dir, stem)
        out.append(plot_tracks(flight, trk, out_dir / f"odometry-circuits-{stem}.png",
                               f"{params['laps']} circuits, on-sensor VO vs truth and GPS (Fig. 8)", ("vo", "vo-eq1"),
                               caption=f"{params['laps']} circuits of the rectangle (cf. paper Fig. 8); vo-eq1 applies "
                                       "eqs. (1), (3) literally in the body frame."))
    return out


EXPERIMENT = register(Experiment(
    id="odometry-circuits-v2",
    title="On-sensor VO on four 50 x 25 m circuits vs truth and GPS (VO paper Table 1, Fig. 8)",
    summary=("A multirotor flies the 50 x 25 m rectangle four times at 5 m AGL and 3 m/s, yawing 90 deg at "
             "each corner; the downward PPA runs key-frame image-alignment VO on the chip at 200 Hz, "
             "post-processed with IMU attitude, yaw and the laser rangefinder (eqs. 1-5) and a "
             "height-dependent f(h) fitted on separate calibration flights. Paper Table 1: per circuit "
             "-3.0 to -5.1 % track length, 1.30-2.81 m mean absolute error, end point 0.39-2.47 % of the "
             "track; combined -3.90 %, 1.63 m, 3.53 m / 0.57 % (all against GPS). Here against the truth "
             "first, GPS beside it, with no-motion and plan dead-reckoning baselines and the GPS's own error. "
             "Tracks are written as TUM files next to the figures."),
    paper="ppa-visual-odometry-uas",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "Simulated flight: point-mass multirotor with wind gusts (0.3 m/s^2), setpoints slew-limited to "
        "1.5 m/s^2; a flat field textured with scikit-image grass rendered by homography, seen through a lens "
        "with barrel distortion (k1 = -0.1) and cos^4 vignetting (LENS; not corrected by the VO, as the paper's).",
        "IMU: the attitude estimate with per-flight roll/pitch biases (0.2 deg std), a yaw bias (1 deg std), a "
        "yaw drift (0.5 deg/min std) and a 10 ms latency on top of its white noise (IMU_ERRORS; our choices).",
        "GPS: simulated consumer receiver, 0.8 m per axis Gauss-Markov error with a 60 s correlation time at "
        "5 Hz (the paper's GPS quality is not stated). Metrics are given against the truth (primary) and GPS "
        "(as the paper: <span>.vs_gps.*), with the GPS's own error beside them.",
        "The attitude correction of eq. (1) is applied as the change of the view-centre offset in the "
        "world frame (identical to eqs. 1, 3 while the yaw is constant); the literal body-frame form, "
        "which mistakes the tilt turning with the body during the corner yaw turns for motion, is "
        "reported as combined.eq1_literal.",
        "f(h) is fitted automatically (least squares against GPS on straight calibration legs) instead of "
        "by hand; one f(h) for both image axes.",
        "Each circuit is re-anchored at the known start corner; lengths are compared at the 5 Hz GPS "
        "fix times. World frame ENU instead of NED.",
        "The VO iterates up to 6 times a frame (stopping when no pair improves) and takes a new "
        "key-frame below strength 0.25; our choices (the paper gives no values).",
        "Chip error level 1 (quick) and 1, 3 (full): the capture and edges are analogue, the alignment "
        "digital; the paper's chip has no published error model.",
        "Quick profile: 2 circuits at 100 Hz with 2 calibration heights; the full profile flies the "
        "paper's 4 circuits at 200 Hz.",
    ),
))
