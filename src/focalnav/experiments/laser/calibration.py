"""``laser-calibration-v2``: the laser paper's Table 1 and the error of each ranging method.

Two kinds of trial:

- ``table1/<method>``: each method (:data:`focalnav.systems.laser.calibration.METHODS`) fitted to the
  paper's Table 1 (shipped as ``focalnav/data/laser_table1.csv``). Metrics: the largest error
  at the nodes (the faithful Lagrange polynomial must give the table back exactly), the
  leave-one-out error (each inner node held out, the method refitted on the other eleven and
  asked for it; relative rms, %), and the largest overshoot between nodes (how far the curve
  leaves the range of the two neighbouring nodes' distances, m: the degree-11 polynomial's
  oscillation on the uneven table).
- ``sim/<detector>/<lighting>``: the paper's calibration procedure on the simulated robot
  (:func:`focalnav.systems.laser.sim.measure_table`: a wall at each of Table 1's twelve
  distances, the dot positions by ``detector``), then held-out measurements: walls at seeded
  random distances across 0.06-1.4 m, turned by up to +-0.25 rad (so the two dots see
  different distances), in normal or bad lighting, noisy webcam frames. For every method:
  relative rms error (%) over the dots it ranged, how many it ranged, how many it flagged out
  of range, and miscalculated dots (missing, flagged, or more than 10 % off).

Profiles: ``quick`` 16 walls x 1 frame per trial; ``full`` 120 walls x 2 frames.

v1 -> v2: the robust detector was rewritten (a saturated core with a laser-red halo on all four
sides and an ordinary surface beyond, counted on integral images; it reports "no dot" on a
photo without lasers and takes a few ms per 640 x 480 frame), so the ``sim/robust/*`` rows
change; the leave-one-out and overshoot helpers moved to the library
(:func:`focalnav.systems.laser.calibration.loo_errors`, :func:`~focalnav.systems.laser.calibration.overshoot`).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.laser.calibration import (
    METHODS,
    Calibration,
    loo_errors,
    overshoot,
    paper_table,
)
from focalnav.systems.laser.detect import DETECTORS
from focalnav.systems.laser.sim import WebcamConfig, measure_table, wall_detections

PROFILES = {"quick": {"walls": 16, "frames": 1}, "full": {"walls": 120, "frames": 2}}
LIGHTING = {"normal": 1.0, "dark": 0.35}
#: Relative error beyond which a ranged dot counts as miscalculated.
MISCALC_REL = 0.10
#: The paper's headline: rms error 3.63 % (after correcting 5 bad table entries).
PAPER_RMS_PCT = 3.63


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    out = [Trial(key=f"table1/{m}", params={"method": m}) for m in METHODS]
    for det in DETECTORS:
        for k, light in enumerate(LIGHTING):
            out.append(Trial(key=f"sim/{det}/{light}", seed=11 + k,
                             params={"detector": det, "lighting": light, **prof}))
    return out


@functools.lru_cache(maxsize=4)
def sim_table(detector: str) -> tuple[np.ndarray, np.ndarray]:
    """The simulated rig's 12-point table measured with ``detector`` (cached)."""
    return measure_table(detector, n_frames=3, rng=2024)


@functools.lru_cache(maxsize=16)
def held_out(detector: str, lighting: str, walls: int, frames: int, seed: int) -> dict[str, np.ndarray]:
    """Held-out wall measurements: true front distances (N, 2) and positions (N, 2)."""
    rng = np.random.default_rng(seed)
    truth, pos = [], []
    for _ in range(walls):
        d = float(rng.uniform(0.06, 1.4))
        yaw = float(rng.uniform(-0.25, 0.25))
        tex = str(rng.choice(["flat", "noise", "brick"]))
        dets, frame = wall_detections(d, detector, n_frames=frames, rng=rng, yaw=yaw, texture=tex,
                                      brightness=LIGHTING[lighting], webcam=WebcamConfig())
        for det in dets:
            truth.append(frame.true_distance_m)
            pos.append(det.positions)
    return {"truth": np.array(truth), "positions": np.array(pos)}


def score(cal: Calibration, truth: np.ndarray, positions: np.ndarray) -> dict[str, float]:
    """Relative rms error (%) over ranged dots; counts of ranged, flagged, miscalculated."""
    truth = np.ravel(truth)
    est = [cal.estimate(float(p)) for p in np.ravel(positions)]
    dist = np.array([e.distance_m for e in est])
    ok = np.array([e.ok for e in est])
    flagged = np.array([e.status in ("near", "far") for e in est])
    rel = (dist - truth) / truth
    mis = ~ok | (np.abs(np.where(ok, rel, 0.0)) > MISCALC_REL)
    return {"rms_pct": float(100 * np.sqrt(np.mean(rel[ok] ** 2))) if ok.any() else float("nan"),
            "ranged": float(ok.sum()), "flagged": float(flagged.sum()),
            "miscalculated": float(mis.sum()), "dots": float(truth.size)}


def _run_trial(trial: Trial) -> list[Metric]:
    p = trial.params
    if "method" in p:
        pos, dist = paper_table()
        cal = Calibration.fit(pos, dist, str(p["method"]))
        node_err = float(np.max(np.abs(cal.distance(pos) - dist)))
        loo = loo_errors(pos, dist, cal.method)
        out = [Metric("node_max_error", node_err, "m",
                      note="0 for the interpolants; the triangulation model is a fit"),
               Metric("loo_rms_pct", float(100 * np.sqrt(np.nanmean(loo ** 2))), "%",
                      note="each inner node of Table 1 held out"),
               Metric("loo_max_pct", float(100 * np.nanmax(np.abs(loo))), "%"),
               Metric("overshoot", overshoot(cal), "m", note="curve outside its two nodes' range")]
        if cal.method == "triangulation":
            out.append(Metric("fit_rms_pct", 100 * cal.fit_rms, "%", note="residual at the nodes"))
        return out
    det, light = str(p["detector"]), str(p["lighting"])
    tp, td = sim_table(det)
    data = held_out(det, light, int(p["walls"]), int(p["frames"]), int(trial.seed))
    vis = np.isfinite(data["positions"])
    out = [Metric("detected_pct", float(100 * vis.mean()), "%", note="dots found in held-out frames")]
    for method in METHODS:
        s = score(Calibration.fit(tp, td, method), data["truth"], data["positions"])
        paper = PAPER_RMS_PCT if method == "lagrange" else None
        out += [Metric(f"rms_pct_{method}", s["rms_pct"], "%", paper=paper, better="lower",
                       note="paper: 3.63 % over 950 waypoints" if paper else ""),
                Metric(f"ranged_{method}", s["ranged"], "dots", note=f"of {int(s['dots'])}"),
                Metric(f"miscalculated_{method}", s["miscalculated"], "dots",
                       note=f"missing, flagged or > {MISCALC_REL:.0%} off")]
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    paths = []
    pos, dist = paper_table()
    fig = new_figure(8.0, 3.6)
    ax = fig.add_subplot(1, 2, 1)
    x = np.linspace(pos[0], pos[-1], 600)
    for method in METHODS:
        ax.plot(x, Calibration.fit(pos, dist, method).distance(x), lw=1, label=method)
    ax.plot(pos, dist, "ko", ms=3, label="Table 1")
    ax.set_xlabel("pixel position (px)")
    ax.set_ylabel("distance (m)")
    ax.set_title("paper's Table 1 and the estimators", fontsize=8)
    ax.legend(fontsize=6)
    ax2 = fig.add_subplot(1, 2, 2)
    markers = {"faithful": "s", "robust": "o"}
    for det in DETECTORS:
        try:
            tp, td = sim_table(det)
        except Exception:  # pragma: no cover - figure-only
            continue
        ax2.plot(tp, td, markers[det], ms=3, label=f"sim table ({det} detector)")
        xs = np.linspace(tp[0], tp[-1], 400)
        for method in ("lagrange", "pchip"):
            ax2.plot(xs, Calibration.fit(tp, td, method).distance(xs), lw=0.8,
                     label=f"{det}: {method}")
    ax2.set_ylim(-0.2, 1.8)
    ax2.set_xlabel("pixel position (px)")
    ax2.set_ylabel("distance (m)")
    ax2.set_title("simulated rig, Table 1's distances", fontsize=8)
    ax2.legend(fontsize=5)
    paths.append(save_png(fig, out_dir / "laser-calibration-table1.png", caption=(
        "Distance as a function of the laser dot's pixel position. Left: the paper's Table 1 "
        "(black dots) and the curve each estimator fits through it; curves that swing between the "
        "dots show where an estimator would mis-range. Right: the same calibration made on the "
        "simulated rig at Table 1's distances with each dot detector, and the Lagrange and PCHIP "
        "fits through it.")))
    return paths


EXPERIMENT = register(Experiment(
    id="laser-calibration-v2",
    title="Laser ranging: Table 1 calibration and the error of each estimator",
    summary=("The laser paper turns a dot's pixel position into a distance with a global "
             "Lagrange polynomial through its 12-point Table 1 (uneven nodes, 0.06-1.4 m). We "
             "fit it and three better estimators (local cubic Lagrange, monotone PCHIP, the "
             "triangulation model D = h / tan(a x + b)) to Table 1 (leave-one-out errors) and "
             "to the same procedure on the simulated robot, then score each on held-out noisy "
             "frames of walls at random distances in normal and bad lighting, with the "
             "faithful (Algorithms 1-2) and the robust detector. Paper: rms error 3.63 %."),
    paper="laser-pointer-monocular-navigation",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "The simulated robot is not the paper's: its table has Table 1's distances but its own "
        "pixel positions (the paper's rig geometry is not given); with its outward-turned "
        "beams the dots leave the picture below about 0.064 m, so Table 1's 0.06 m point is "
        "missing from the simulated table (11 points).",
        "The webcam (bloom, gamma 2.2, noise, converged auto-exposure) is our model; the "
        "renderer's dots alone have halos too thin for Algorithm 1's neighbour test.",
        "Held-out errors are per dot on static walls; the paper's 3.63 % is over waypoints of "
        "its runs (laser-avoidance-v4 measures that).",
    ),
))
