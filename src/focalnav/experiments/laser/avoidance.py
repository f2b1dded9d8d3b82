"""``laser-avoidance-v4``: the laser robot's obstacle-course runs (paper section 4.2, Table 2,
Fig. 3-4).

Each ``run/<pipeline>/<k>`` trial is one :func:`focalnav.systems.laser.avoid.run_laser_trial`
on the laser course (``laser-course-v2``: the pointers turned outwards) with three seeded
obstacles on the route, in normal lighting or (every fifth run) in bad lighting. Three
pipelines, all calibrated on the simulated robot by the paper's procedure (Table 1's twelve
distances), and a do-nothing baseline:

- ``faithful``: Algorithms 1-2 (colour range test, ``lo_x`` / ``hi_x``) and the global
  Lagrange polynomial; the paper's decisions;
- ``best_no_memory``: the robust detector (sub-pixel centroids) and monotone PCHIP, the most
  accurate pairing in ``laser-calibration-v2``; the paper's decisions (``laser-avoidance-v1``'s
  ``best``);
- ``best``: the same detector and PCHIP, the decisions also using the obstacle memory of
  :mod:`focalnav.systems.laser.controller` (ranged dots and side-sonar echoes of the last
  :data:`MEMORY_S` s; in-place turns and backing up checked against it). Ours, not the paper's;
- ``no_reaction``: the baseline. The robot drives its route blind (the robust detector and
  PCHIP still range the dots, so waypoints are scored, but no decision is taken): how many runs
  survive, and how many obstacles are "avoided", by the route alone.

v1 -> v2: the course scenario is ``laser-course-v2`` (the same course; its pointers are the
outward beams v1 already used, so those runs are unchanged), and the ``best`` row gained the
obstacle memory; v1's ``best`` is kept as ``best_no_memory``.

v2 -> v3: decisions fail safe (a dot nearer than the calibrated range counts as distance 0,
not the table's first distance); each pointer has its own table measured on the simulated rig
(:func:`focalnav.systems.laser.sim.measure_rig`), and the robust detector (rewritten: laser
profile tests) keeps to each pointer's calibrated image line.

v3 -> v4: the ``no_reaction`` baseline rows (the three pipelines' runs are unchanged).

``summary/<pipeline>`` pools that pipeline's runs (cached in the process; rerun otherwise)
into the paper's figures: runs without a collision (paper: 23 of 25, 92 %), obstacles
avoided (13 of 14, 92.8 %), waypoints (950), miscalculated waypoints (33) and the rms
relative error of the waypoint distances (3.63 % after the paper corrected five bad table
entries; 4.7 % before).

Profiles: ``quick`` 2 runs of 15 s per pipeline (the second dark; a smoke test: it was 4 runs
until 2026-12-17, cut to keep the whole quick profile under 8 minutes -- the full profile is
unchanged); ``full`` 25 runs of 40 s per pipeline (five dark), the paper's scale.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.laser.avoid import LaserRun, Pipeline, make_pipeline, run_laser_trial
from focalnav.systems.laser.controller import LaserDecisionConfig
from focalnav.systems.laser.sim import SCENARIOS

PROFILES = {"quick": {"runs": 2, "duration_s": 15.0}, "full": {"runs": 25, "duration_s": 40.0}}
#: name -> (detector, calibration method, obstacle memory s; 0 = the paper's decisions)
PIPELINES = {"faithful": ("faithful", "lagrange", 0.0), "best_no_memory": ("robust", "pchip", 0.0),
             "best": ("robust", "pchip", 8.0), "no_reaction": ("robust", "pchip", 0.0)}
MEMORY_S = PIPELINES["best"][2]
#: The pipelines that take no decision (do-nothing baselines, not compared with the paper).
BASELINES = ("no_reaction",)
#: Paper Table 2 and section 4.2.
PAPER = {"runs": 25, "success": 23, "objects": 14, "avoided": 13, "waypoints": 950,
         "miscalculated": 33, "rms_pct": 3.63, "rms_uncorrected_pct": 4.7}


def lighting_of(k: int) -> str:
    """Every fifth run (k = 4, 9, ...) in bad lighting; the quick profile's last run too."""
    return "dark" if k % 5 == 4 else "normal"


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    out = []
    for name in PIPELINES:
        for k in range(prof["runs"]):
            light = "dark" if (profile == "quick" and k == prof["runs"] - 1) else lighting_of(k)
            out.append(Trial(key=f"run/{name}/{k:02d}", seed=k,
                             params={"pipeline": name, "lighting": light, "duration_s": prof["duration_s"],
                                     "memory_s": PIPELINES[name][2]}))
    for name in PIPELINES:
        runs = [{"seed": t.seed, "lighting": t.params["lighting"]} for t in out
                if t.params.get("pipeline") == name]
        out.append(Trial(key=f"summary/{name}", seed=0,
                         params={"summary": name, "runs": runs, "duration_s": prof["duration_s"]}))
    return out


@functools.lru_cache(maxsize=4)
def _calibrated(detector: str, method: str) -> Pipeline:
    return make_pipeline(f"{detector}+{method}", detector, method)


def pipeline(name: str) -> Pipeline:
    detector, method, _ = PIPELINES[name]
    return dataclasses.replace(_calibrated(detector, method), name=name)


def reacts(name: str) -> bool:
    """Whether pipeline ``name`` takes avoidance decisions (False for the baselines)."""
    return name not in BASELINES


def decisions(name: str) -> LaserDecisionConfig:
    """The decision settings of pipeline ``name`` (the defaults, with its memory)."""
    return LaserDecisionConfig(memory_s=PIPELINES[name][2])


@functools.lru_cache(maxsize=256)
def run(name: str, lighting: str, seed: int, duration_s: float) -> LaserRun:
    return run_laser_trial(pipeline(name), lighting=lighting, seed=seed, duration_s=duration_s,
                           decision=decisions(name), react=reacts(name))


def pooled(runs: Sequence[LaserRun]) -> dict[str, float]:
    """The paper's figures over a set of runs."""
    rel = np.concatenate([r.relative_errors for r in runs]) if runs else np.zeros(0)
    n_wp = sum(len(r.waypoint_times) for r in runs)
    mis = sum(int(r.miscalculated.sum()) for r in runs)
    enc = sum(len(r.encountered) for r in runs)
    avoided = sum(len(r.objects_avoided) for r in runs)
    ok = sum(not r.collided for r in runs)
    return {"runs": float(len(runs)), "success": float(ok),
            "success_pct": 100.0 * ok / len(runs) if runs else float("nan"),
            "objects": float(enc), "avoided": float(avoided),
            "avoided_pct": 100.0 * avoided / enc if enc else float("nan"),
            "waypoints": float(n_wp), "miscalculated": float(mis),
            "miscalculated_pct": 100.0 * mis / n_wp if n_wp else float("nan"),
            "rms_pct": float(100 * np.sqrt(np.mean(rel ** 2))) if rel.size else float("nan")}


def _by_lighting(runs: Sequence[LaserRun], sfx: str) -> list[Metric]:
    """Success, obstacles, waypoints, miscalculated and rms of the normal- and the
    bad-lighting runs apart."""
    out = []
    for light in ("normal", "dark"):
        sub = [r for r in runs if r.lighting == light]
        s = pooled(sub)
        what = f"{light}-lighting runs"
        out += [Metric(f"success_{light}{sfx}", s["success"], "", note=f"{what} without a collision, of {len(sub)}"),
                Metric(f"avoided_{light}{sfx}", s["avoided"], "",
                       note=f"obstacles avoided in {what}, of {int(s['objects'])} met"),
                Metric(f"waypoints_{light}{sfx}", s["waypoints"], "", note=what),
                Metric(f"miscalculated_{light}{sfx}", s["miscalculated"], "", note=what),
                Metric(f"rms_pct_{light}{sfx}", s["rms_pct"], "%", note=what)]
    return out


def _run_trial(trial: Trial) -> list[Metric]:
    p = trial.params
    if "summary" in p:
        name = str(p["summary"])
        runs = [run(name, str(r["lighting"]), int(r["seed"]), float(p["duration_s"])) for r in p["runs"]]
        s = pooled(runs)
        n = int(s["runs"])
        scale = "" if n == PAPER["runs"] else f" (paper over {PAPER['runs']} runs; ours over {n})"
        sfx = f"_{name}"
        listed = [
            Metric("success_pct" + sfx, s["success_pct"], "%", paper=100 * PAPER["success"] / PAPER["runs"], better="higher",
                   headline="runs without a collision (paper: 23 of 25)",
                   note=f"{int(s['success'])}/{n} runs without a collision; paper 23/25 (Table 2)"),
            Metric("avoided_pct" + sfx, s["avoided_pct"], "%", paper=100 * PAPER["avoided"] / PAPER["objects"], better="higher",
                   note=f"{int(s['avoided'])}/{int(s['objects'])} obstacles met; paper 13/14 (Table 2)"),
            Metric("waypoints" + sfx, s["waypoints"], "", paper=float(PAPER["waypoints"]), note="paper 950" + scale,
                   scale="total"),
            Metric("miscalculated" + sfx, s["miscalculated"], "", paper=float(PAPER["miscalculated"]), scale="total", better="lower",
                   note="paper 33 of 950" + scale),
            Metric("miscalculated_pct" + sfx, s["miscalculated_pct"], "%",
                   paper=100 * PAPER["miscalculated"] / PAPER["waypoints"], note="paper 33/950",
                   better="lower"),
            Metric("rms_pct" + sfx, s["rms_pct"], "%", paper=PAPER["rms_pct"], better="lower",
                   note="rms relative error of waypoint distances; paper 3.63 % (4.7 % before its table fix)"),
            *_by_lighting(runs, sfx),
        ]
        if reacts(name):
            return listed
        # a do-nothing baseline: shown beside the pipelines, never compared with the paper
        return [dataclasses.replace(m, paper=None, paper_kind="point", paper_high=None, scale="run",
                                    headline="", note=f"baseline, no reaction: {m.note}" if m.note
                                    else "baseline, no reaction") for m in listed]
    r = run(str(p["pipeline"]), str(p["lighting"]), int(trial.seed), float(p["duration_s"]))
    s = pooled([r])
    return [Metric("success", 0.0 if r.collided else 1.0, "", note="no collision in the run"),
            Metric("collision_object", float(r.collision_object), "", note="0 = none"),
            Metric("driven_s", r.duration_s, "s"),
            Metric("decisions", float(r.decisions), "", note="avoidance decisions taken"),
            Metric("objects", s["objects"], "", note="obstacles a dot landed on within 0.6 m"),
            Metric("avoided", s["avoided"], ""),
            Metric("waypoints", s["waypoints"], ""),
            Metric("miscalculated", s["miscalculated"], ""),
            Metric("rms_pct", s["rms_pct"], "%")]


def _box_outline(box) -> np.ndarray:
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    hx, hy = box.size[0] / 2, box.size[1] / 2
    pts = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy], [hx, hy]])
    return pts @ np.array([[c, s], [-s, c]]) + np.array(box.center[:2])


def _figures(rows, out_dir: Path) -> list[Path]:
    from focalnav.world.scenarios import get_scenario

    trials = {}
    for r in rows:
        if r.metric == "success" and "pipeline" in r.params:
            trials[(r.params["pipeline"], r.seed)] = r.params
    if not trials:
        return []
    names = [n for n in PIPELINES if any(k[0] == n for k in trials)]
    runs = {n: [run(n, str(p["lighting"]), seed, float(p["duration_s"]))
                for (pn, seed), p in sorted(trials.items()) if pn == n] for n in names}
    paths = []
    # Fig. 3: the paths of the first three runs
    fig = new_figure(5.4 * len(names), 3.6)  # room for the legend beside each square panel
    sc = get_scenario(SCENARIOS["normal"])
    for i, n in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        for b in sc.scene(0).boxes:
            if b.object_id >= 20:
                ax.plot(*_box_outline(b).T, color="0.5", lw=0.6)
        colours = ("tab:blue", "tab:orange", "tab:green")
        for r, col in zip(runs[n][:3], colours, strict=False):
            if r.seed != 0:
                for b in sc.scene(r.seed).boxes:
                    if b.object_id >= 20:
                        ax.plot(*_box_outline(b).T, color=col, lw=0.4, alpha=0.5)
            for b in r.objects:
                ax.fill(*_box_outline(b).T, color=col, alpha=0.35)
            ax.plot(r.trajectory[:, 0], r.trajectory[:, 1], color=col, lw=0.8, label=f"run {r.seed} ({r.lighting})")
            ax.plot(r.waypoints_xy[:, 0], r.waypoints_xy[:, 1], ".", color=col, ms=2)
            if r.collided:
                ax.plot(r.trajectory[-1, 0], r.trajectory[-1, 1], "x", color="tab:red", ms=7)
        ax.plot([-2.5, 2.5, 2.5, -2.5, -2.5], [-2.5, -2.5, 2.5, 2.5, -2.5], "k", lw=1)
        ax.set_aspect("equal")
        ax.set_xlim(-2.7, 2.7)
        ax.set_ylim(-2.7, 2.7)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{n}: paths of three runs (x = collision)", fontsize=8)
        ax.legend(fontsize=6, loc="lower right")
    paths.append(save_png(fig, out_dir / "laser-avoidance-fig3.png", caption=(
        "Top view of the 5 x 5 m course (black square) with the paths of the first three runs of each "
        "pipeline (cf. paper Fig. 3). Each colour is one run (seed): its line is the robot's path, dots "
        "the waypoints where it stopped to range, filled boxes the obstacles its dots landed on; outlined "
        "boxes are the obstacle layouts (grey: seed 0, coloured: that run's seed). x marks a collision.")))
    # Fig. 4: actual vs estimated waypoint distances
    fig = new_figure(4.0 * len(names), 3.6)
    for i, n in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        act = np.concatenate([r.actual_m for r in runs[n]]) if runs[n] else np.zeros((0, 2))
        est = np.concatenate([r.estimated_m for r in runs[n]]) if runs[n] else np.zeros((0, 2))
        a, e = act.ravel(), est.ravel()
        keep = np.isfinite(a)
        a, e = a[keep], e[keep]
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(e) | (np.abs(e - a) > 0.1 * a)
        ax.plot(a[~bad], e[~bad], "x", color="tab:blue", ms=3, label="estimated")
        ax.plot(a[bad & np.isfinite(e)], e[bad & np.isfinite(e)], "o", color="tab:red", ms=3,
                label="miscalculated (> 10 %)")
        ax.plot(a[~np.isfinite(e)], np.zeros(int((~np.isfinite(e)).sum())), "|", color="tab:red", ms=6,
                label="no estimate")
        ax.plot([0, 1.5], [0, 1.5], "k:", lw=0.8)
        ax.set_xlabel("actual distance (m)")
        ax.set_ylabel("estimated distance (m)")
        ax.set_title(f"{n}: waypoints, actual vs estimated", fontsize=8)
        ax.legend(fontsize=6)
    paths.append(save_png(fig, out_dir / "laser-avoidance-fig4.png", caption=(
        "Distance each laser dot gave at every waypoint against the true distance of the surface it hit, "
        "for all runs of each pipeline (cf. paper Fig. 4). Points on the dotted diagonal are exact; red "
        "circles are more than 10 % off (the paper's miscalculated), red ticks on the x axis are dots "
        "with no estimate.")))
    return paths


EXPERIMENT = register(Experiment(
    id="laser-avoidance-v4",
    title="Laser robot on its obstacle course: success, waypoints, distance error (Table 2, Fig. 3-4)",
    summary=("The tracked robot with a webcam and two red laser pointers drives around a 5 x 5 m "
             "course with obstacles on its route, in normal and bad lighting; it stops at 0.3 m "
             "and turns by the two dots' distances (backing up on equal ones, side and rear "
             "sonar). Three pipelines side by side: faithful (Algorithms 1-2 + global Lagrange), "
             "best_no_memory (robust detector + PCHIP) and best (robust + PCHIP, the decisions "
             "also using a short memory of the obstacles ranged), beside a no-reaction baseline "
             "(the robot driving its route blind). Paper: 23 of 25 runs "
             "succeeded, 13 of 14 objects avoided, 33 of 950 waypoints miscalculated, rms "
             "distance error 3.63 %."),
    paper="laser-pointer-monocular-navigation",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "The course, the robot's geometry and the webcam are simulated stand-ins (see "
        "laser-calibration-v2); three seeded obstacles are put on the route of each run, "
        "since the scenario's own boxes keep clear of it.",
        "The robot's two pointers are turned outwards (laser-course-v2, lateral slope +-0.15): "
        "laser-course-v1's beams converge within +-6 cm of the axis of a 26 cm wide robot, "
        "which leaves its front corners blind (about half the runs then end on a corner).",
        "Turn angles, back-up distance and speeds are ours: the paper gives only the 0.3 m "
        "threshold and the rules; turning on until both dots are clear of 0.45 m and holding a "
        "near dot's distance for 0.5 s when it vanishes are our additions.",
        "The best pipeline's obstacle memory is ours (the paper stores where it detects "
        "obstacles only for its map): the ranged dots and near side-sonar echoes of the last "
        f"{MEMORY_S:g} s, placed by the robot's pose (the simulator's, standing in for its "
        "odometry), count as dot readings when they lie in the robot's path; an in-place "
        "turn that would sweep the body over a remembered point goes the other way or backs "
        "up first (at most twice), and backing up stops before a remembered point behind. "
        "best_no_memory is the same pipeline without it (laser-avoidance-v1's best).",
        "A waypoint is taken every second of a run when a dot lands within the calibrated "
        "distances; 'miscalculated' means a dot not ranged or more than 10 % off (the paper "
        "does not define it). The rms error is relative, over the dots of all waypoints.",
        "Success means no collision during the run's fixed duration (the paper's runs ended "
        "at a goal). Obstacles counted are those a dot landed on within 0.6 m.",
        "The quick profile's 2 short runs per pipeline are a smoke test, not the paper's scale.",
    ),
))
