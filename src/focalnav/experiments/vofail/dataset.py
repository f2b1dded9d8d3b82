"""``vofail-dataset-v6``: stereo VO with the paper's restarts over procedural off-road courses
of the ``vofail-offroad-v3`` family, its drift per terrain class, and the labelled patches of
each course (the VO-failure paper's Sec. III-B/C, Fig. 4 analogue). Replaces
``vofail-dataset-v5`` (the same per-course data; v6 adds the held-out courses 401-404, drawn by
a rule fixed beforehand that each holds both classes of both labels, and trains on 1-6, 201-203
and 301-303, validating on 7, 8, 101-103), which replaced ``vofail-dataset-v4`` (the same per-course data, :func:`~focalnav.systems.vofail.courses_v4.course_data_v4`;
v5 adds the new held-out courses 301-303 and makes v4's looked-at test courses 201-203
validation courses), which replaced ``vofail-dataset-v3`` (whose VO held its pose when lost, so the paper's label stayed poor on
well-tracked ground after a bad patch; see :mod:`focalnav.systems.vofail.courses_v4`), which
replaced ``vofail-dataset-v2`` (one straight course whose ground repeated every 4 m).

One trial drives one course (:func:`focalnav.systems.vofail.courses_v4.course_data_v4`): the
forward stereo pair (320 x 240, 90 deg, 0.24 m baseline, 15 Hz, 4 m/s) over the course's
terrain regions (gravel, rock, dirt, sand, grass swaying in the wind, dark mud; 15-30 m each,
own look per region, lighting per course), the sub-pixel stereo VO (the stated substitute for
DSO) run once over the course, the paper's restarts applied to its frame-to-frame motion
(calibrated after 3 m with the scale fixed at 1, a stereo VO being metric; v4 restarts from the
truth past 1 m error -- the paper: 5 m -- and where the VO is lost, below 30 PnP inliers), and
patches of later places back-projected into earlier images (every 0.25 m, 0.6 m apart, up to
10 m back) with both labels: the paper's (error since the last restart
< 1 m) and the local-window label (the VO error over the 5 m driven while the place was
2.5-7.5 m ahead < 0.5 m).

Drift per region: the raw (uncalibrated, metric) VO's error over the last 10 m driven, in %
of the 10 m (= m per 100 m), at frames whose whole 10 m lies in one region; the docs give the
median per terrain class over the training courses 1-6.

Profiles
--------
- ``quick`` (smoke test): 25 m of training courses 2, 1, 3 standing in for train, validation
  and test (course 1's first 25 m is all good on the local label); the held-out courses are
  never driven in the quick profile.
- ``full``: 100 m of every course of the v6 splits: training 1-6, 201-203 (v4's test courses)
  and 301-303 (v5's), validation 7, 8, 101-103 (v3's test courses), held-out test 401-404.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.vofail.courses import (
    TEST_COURSE_SEEDS_V6,
    TRAIN_COURSE_SEEDS_V6,
    VAL_COURSE_SEEDS_V6,
)

#: Course seeds per profile and split (the full profile's are those fixed in
#: :mod:`focalnav.systems.vofail.courses`; the quick smoke test uses training courses only).
PROFILES = {
    "quick": {"distance_m": 25.0, "train": (2,), "val": (1,), "test": (3,)},
    "full": {"distance_m": 100.0, "train": TRAIN_COURSE_SEEDS_V6, "val": VAL_COURSE_SEEDS_V6,
             "test": TEST_COURSE_SEEDS_V6},
}
TERRAINS = ("gravel", "rock", "dirt", "sand", "grass", "mud")


def profile(name: str) -> dict:
    """The course seeds and distance of profile ``name`` (``quick`` or anything else = full)."""
    return PROFILES["quick" if name == "quick" else "full"]


def _trials(profile_name: str) -> Sequence[Trial]:
    p = profile(profile_name)
    return [Trial(key=f"course{c}", seed=0, params={"course": c, "distance_m": p["distance_m"], "role": role})
            for role in ("train", "val", "test") for c in p[role]]


@functools.lru_cache(maxsize=24)
def course(course_seed: int, distance_m: float):
    """:class:`~focalnav.systems.vofail.courses.CourseData` of one course with the v4 labels
    and its v6 split (cached in this process, and its drive and VO on disk under
    ``FOCALNAV_CACHE_DIR``)."""
    from dataclasses import replace

    from focalnav.systems.vofail.courses import course_split_v6
    from focalnav.systems.vofail.courses_v4 import course_data_v4

    return replace(course_data_v4(int(course_seed), float(distance_m)), split=course_split_v6(int(course_seed)))


def drift_by_terrain(datas) -> dict[str, tuple[float, int]]:
    """terrain -> (median drift % over all in-region frames of ``datas``, frames)."""
    out = {}
    for g in TERRAINS:
        v = np.concatenate([d.drift_pct[(d.frame_region == g) & np.isfinite(d.drift_pct)] for d in datas])
        out[g] = (float(np.median(v)) if len(v) else float("nan"), len(v))
    return out


def _run_trial(trial: Trial) -> list[Metric]:
    d = course(int(trial.params["course"]), float(trial.params["distance_m"]))
    fail = d.sub_distance_m[d.sub_failed]
    out = [
        Metric("frames", float(len(d.frame_path_m)), "", note="stereo pairs at 15 Hz"),
        Metric("sub_trajectories", float(len(d.sub_distance_m)), "", note="VO runs between restarts"),
        Metric("failures", float(d.sub_failed.sum()), "", note="sub-trajectories ended by error > 1 m or lost (v4)"),
        Metric("distance_before_error.median_m", float(np.median(fail)) if len(fail) else float("nan"), "m",
               note="Fig. 4 analogue, failed sub-trajectories"),
        Metric("vo_error.mean_m", float(d.errors_m.mean()), "m", note="since restart, after the 3 m calibration"),
        Metric("tracked_fraction", float(d.tracked.mean()), "", note="frames the VO tracked (not lost)"),
        Metric("calibrations.collinear_fallback", float(sum(m == "collinear-fallback" for m in d.calib_methods)), "",
               note=f"of {len(d.calib_methods)} calibrations (spread across the route < 5 % of along it)"),
        Metric("calibrations.scale_clipped", float(d.calib_clipped), "", note="v4 fixes the scale at 1: always 0"),
        Metric("vo_rate_fps", len(d.frame_path_m) / max(d.vo_seconds, 1e-9), "frames/s",
               note="stereo VO, the machine that drove the course (NaN: not recorded)"),
        Metric("patches", float(len(d)), "", note="every 0.25 m, from images 0.6 m apart up to 10 m back"),
        Metric("patches.good_fraction.since_restart", float(d.good_since_restart.mean()) if len(d) else float("nan"),
               "", note="the paper's label: error since restart < 1 m (headline label)"),
        Metric("patches.good_fraction.local", float(d.good_local.mean()) if len(d) else float("nan"), "",
               note="local label: error over the 5 m driven while the place was 2.5-7.5 m ahead < 0.5 m"),
        Metric("patches.label_agreement", float((d.good_local == d.good_since_restart).mean()) if len(d)
               else float("nan"), "", note="fraction of patches where both labels agree"),
    ]
    for g, (drift, n) in drift_by_terrain([d]).items():
        out.append(Metric(f"region.{g}.drift_frames", float(n), "", note="frames whose last 10 m lie in this terrain"))
        if n:
            out.append(Metric(f"region.{g}.drift_pct", drift, "%",
                              note="median raw VO error over the last 10 m / 10 m (m per 100 m)", better="lower"))
        m = d.region == g
        if m.any():
            out += [Metric(f"region.{g}.patches", float(m.sum()), ""),
                    Metric(f"region.{g}.good_fraction.since_restart", float(d.good_since_restart[m].mean()), ""),
                    Metric(f"region.{g}.good_fraction.local", float(d.good_local[m].mean()), "")]
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    params = {r.trial_key: r.params for r in rows if r.metric == "frames"}
    if not params:
        return []
    datas = {k: course(int(p["course"]), float(p["distance_m"])) for k, p in sorted(params.items())}
    train = [datas[k] for k, p in params.items() if p.get("role") == "train"]
    fig = new_figure(11.0, 3.6)
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    # one colour per split, one legend entry each: a legend of 21 courses squashed the axes to nothing
    colours = {"train": "tab:blue", "val": "tab:green", "test": "tab:red"}
    role_names = {"train": "training courses", "val": "validation courses", "test": "held-out test courses"}
    seen: set[str] = set()
    for k, d in datas.items():
        dist = np.sort(d.sub_distance_m[d.sub_failed])
        role = str(params[k].get("role", "train"))
        if len(dist):
            ax.step(dist, 1.0 - np.arange(len(dist)) / len(dist), where="post", color=colours.get(role, "tab:grey"),
                    lw=0.9, alpha=0.8, label=None if role in seen else role_names.get(role, role))
            seen.add(role)
    ax.set_xlabel("distance before error > 1 m or lost (m)")
    ax.set_ylabel("fraction of failed sub-trajectories")
    ax.set_title("distance before VO error (Fig. 4 analogue), one line per course", fontsize=9)
    if ax.get_lines():
        ax.legend(fontsize=9)
    else:  # an empty panel would read as a plotting failure
        ax.text(0.5, 0.5, "no sub-trajectory failed\n(VO error never over 1 m, never lost)",
                ha="center", va="center", transform=ax.transAxes, fontsize=9)
    drift = drift_by_terrain(train)
    names = [g for g in TERRAINS if drift[g][1]]
    ax2.bar(range(len(names)), [drift[g][0] for g in names])
    ax2.axhline(3.0, color="k", lw=0.8)
    ax2.set_xticks(range(len(names)), names, rotation=30, fontsize=9)
    ax2.set_xlabel("terrain class")
    ax2.set_ylabel("VO drift (% of 10 m driven)")
    ax2.set_yscale("log")
    ax2.set_title("drift per terrain, training courses", fontsize=9)
    return [save_png(fig, out_dir / "vofail-dataset-v6-drift.png", caption=(
        "Left: for each course (coloured by split), the fraction of VO sub-trajectories (ended by an error > 1 m or a "
        "lost frame and a restart from the truth; the paper restarts at 5 m) that lasted at least a given distance (cf. paper Fig. 4; further "
        "right is better). Right: the median drift of the raw stereo VO per terrain class over the "
        "training courses, as the error over the last 10 m driven in % of 10 m, at frames whose 10 m "
        "lay in one region (log scale; the black line is the 3 % acceptance for well-textured "
        "gravel, rock and dirt)."))]


EXPERIMENT = register(Experiment(
    id="vofail-dataset-v6",
    title="Stereo VO with restarts over procedural off-road courses: drift per terrain and patches with both labels "
          "(VO-failure paper Sec. III, Fig. 4)",
    summary=("Procedural off-road courses (vofail-offroad-v3: non-repeating ground in world coordinates, six terrain "
             "classes with their own look per region, sun level, cloud shadows, a tree line, an S-shaped route) "
             "are driven with a forward stereo camera at 15 Hz. A sub-pixel feature stereo VO runs over each; "
             "each sub-trajectory is calibrated after 3 m (scale fixed at 1: stereo is metric) and restarted from "
             "ground truth when its error exceeds 1 m (v4; the paper's protocol: 5 m) or the VO is lost (as DSO "
             "stops when it loses track). Later true positions are back-projected into earlier images and "
             "the patches labelled by the paper's label (error since restart < 1 m) and a local-window label. "
             "Training courses 1-6, 201-203, 301-303, validation 7, 8, 101-103, held-out test courses 401-404 (v6)."),
    paper="predicting-vo-failure-offroad",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "DSO is not available: a feature-based stereo VO with OpenCV (ORB, row-constrained stereo with "
        "parabola sub-pixel disparity, frame-to-frame matching, solvePnPRansac + LM) stands in; like a lost "
        "tracker it holds its pose below 15 PnP inliers; v4 runs it once per course and applies the restarts "
        "to its frame-to-frame motion (the same as restarting a frame-to-frame VO from the truth).",
        "Simulated courses (procedural ground, kinematic poses at 4 m/s, exact ground truth; the paper's RTK "
        "GPS is ~30 cm); 100 m per course in the full profile (CPU time), the paper's are km-long real drives.",
        "The calibration after 3 m fixes the scale at 1 (a metric stereo VO; the paper's monocular DSO needs "
        "Sim(3)) and on a nearly straight 3 m stretch keeps the start orientation (collinear fallback, counted "
        "per course). A lost VO (v4: below 30 PnP inliers) also ends its sub-trajectory and labels the frame poor.",
        "Restarts past 1 m error (the label's threshold) instead of the paper's 5 m: our VO recovers after "
        "losing track and would carry a 1-5 m offset over well-tracked ground (DSO diverges); chosen on "
        "training courses (docs/vofail.md).",
        "Patches 16 x 96 px on 320 x 240 images (the paper's 100 x 600 on 800 x 600, scaled), every 0.25 m "
        "from images 0.6 m apart (fewer near-copies than every 0.1 m / 0.3 m).",
        "A second label beside the paper's: the VO error over the 5 m driven while the place was 2.5-7.5 m "
        "ahead < 0.5 m (our VO drifts gradually, so the error since a restart depends on the history).",
        "Quick profile (smoke test): 25 m of training courses 1-3; full: 100 m of courses 1-8, 101-103, "
        "201-203, 301-303 and 401-404.",
    ),
))
