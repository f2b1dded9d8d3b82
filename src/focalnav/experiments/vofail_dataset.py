"""``vofail-dataset-v1``: stereo VO over the off-road course with restarts at 5 m error, and the
labelled patch data set (the VO-failure paper's Sec. III-B/C, Fig. 4 analogue).

One trial records a drive of ``vofail-offroad-v1`` (forward stereo 320 x 240, 90 deg, 0.24 m
baseline, 15 Hz), runs the feature-based OpenCV stereo VO (the stated substitute for DSO) with
Sim(3) calibration after 3 m and restarts from ground truth at 5 m error, and cuts patches of
later positions back-projected into earlier images (every 10 cm, 30 cm apart, up to 10 m back),
labelled good when the VO error there is below 1 m. Metrics: sub-trajectories, distance before
error, VO error, its growth per metre and tracked fraction per ground region, patch counts,
label balance and the place-disjoint split sizes.

Profiles
--------
- ``quick``: the first 100 m at seed 0 (about 15 s on one core).
- ``full``: the whole 195 m route at seeds 0, 1, 2 (scene layouts differ by seed).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register

PROFILES = {"quick": {"distance_m": 100.0, "seeds": (0,)}, "full": {"distance_m": 195.0, "seeds": (0, 1, 2)}}
REGIONS = ("gravel", "low texture", "repetitive", "grass", "dark")


def _trials(profile: str) -> Sequence[Trial]:
    p = PROFILES["quick" if profile == "quick" else "full"]
    return [Trial(key=f"drive/seed{s}", seed=s, params={"distance_m": p["distance_m"]}) for s in p["seeds"]]


@functools.lru_cache(maxsize=2)
def run_dataset(distance_m: float, seed: int):
    """(config, log, VO run, patches, (train, val, test)) of one drive (cached)."""
    from focalnav.systems import vofail as vf

    cfg = vf.VOFailConfig(seed=seed, distance_m=distance_m)
    log = vf.record_drive(cfg)
    run = vf.run_vo(log, cfg)
    patches = vf.cut_patches(log, run.restarts.errors_m, run.restarts.sub_id, cfg)
    splits = vf.split_by_place(patches.target_path_m, block_m=cfg.block_m, rng=seed)
    return cfg, log, run, patches, splits


def _run_trial(trial: Trial) -> list[Metric]:
    _cfg, log, run, ps, splits = run_dataset(float(trial.params["distance_m"]), int(trial.seed))
    rr = run.restarts
    d = rr.distance_m[rr.failed]
    out = [
        Metric("frames", float(len(log.times_s)), "", note="stereo pairs at 15 Hz"),
        Metric("sub_trajectories", float(rr.n_sub), "", note="VO runs between restarts"),
        Metric("failures", float(rr.failed.sum()), "", note="sub-trajectories ended by error > 5 m"),
        Metric("distance_before_error.median_m", float(np.median(d)) if len(d) else float("nan"), "m",
               note="Fig. 4 analogue, failed sub-trajectories"),
        Metric("distance_before_error.max_m", float(rr.distance_m.max()), "m", note="longest sub-trajectory"),
        Metric("vo_error.mean_m", float(rr.errors_m.mean()), "m", note="after Sim(3) calibration"),
        Metric("vo_rate_fps", len(log.times_s) / max(run.seconds, 1e-9), "frames/s", note="stereo VO, this machine"),
    ]
    regions = np.array(log.regions)
    # error growth per metre driven, frame to frame within a sub-trajectory (restarts excluded)
    step_m = np.diff(log.path_m)
    same = rr.sub_id[1:] == rr.sub_id[:-1]
    growth = np.where(same & (step_m > 0), np.diff(rr.errors_m) / np.maximum(step_m, 1e-9), np.nan)
    for g in REGIONS:
        m = regions == g
        key = g.replace(" ", "_")
        out.append(Metric(f"region.{key}.frames", float(m.sum()), "", note="frames with this ground underneath"))
        if m.any():
            out.append(Metric(f"region.{key}.vo_error_m", float(rr.errors_m[m].mean()), "m", note="mean VO error"))
            out.append(Metric(f"region.{key}.tracked", float(run.tracked[m].mean()), "",
                              note="fraction of frames PnP tracked"))
            gm = growth[m[1:] & np.isfinite(growth)]
            out.append(Metric(f"region.{key}.error_growth", float(gm.mean()) if len(gm) else float("nan"), "m/m",
                              note="mean VO error growth per metre driven over this ground"))
    out += [
        Metric("patches", float(len(ps)), "", 600000.0, "paper: ~600,000 patches from many real drives"),
        Metric("patches.good_fraction", float(ps.good.mean()) if len(ps) else float("nan"), "",
               note="error < 1 m at the later time"),
    ]
    for name, idx in zip(("train", "val", "test"), splits, strict=True):
        out.append(Metric(f"split.{name}.patches", float(len(idx)), "", note="place-disjoint 20 m blocks"))
        out.append(Metric(f"split.{name}.good_fraction", float(ps.good[idx].mean()) if len(idx) else float("nan"), ""))
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    trials = {(r.trial_key, r.seed): r.params for r in rows if r.metric == "frames"}
    out: list[Path] = []
    for (key, seed), params in sorted(trials.items()):
        _cfg, log, run, _ps, _splits = run_dataset(float(params["distance_m"]), int(seed))
        rr = run.restarts
        fig = new_figure(9.0, 3.6)
        ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
        d, frac = rr.distance_before_error()
        ax.step(d, frac, where="post")
        ax.set_xlabel("distance before error > 5 m (m)")
        ax.set_ylabel("fraction of sub-trajectories")
        ax.set_title("distance before VO error (Fig. 4 analogue)", fontsize=8)
        path = log.path_m
        regions = np.array(log.regions)
        for g in REGIONS:
            m = regions == g
            ax2.plot(path[m], rr.errors_m[m], ".", ms=2, label=g)
        ax2.axhline(1.0, color="k", lw=0.5)
        ax2.set_xlabel("distance along route (m)")
        ax2.set_ylabel("VO error (m)")
        ax2.legend(fontsize=6)
        out.append(save_png(fig, out_dir / f"vofail-dataset-{key.replace('/', '-')}.png"))
    return out


EXPERIMENT = register(Experiment(
    id="vofail-dataset-v1",
    title="Stereo VO with restarts at 5 m error and labelled patches, off-road (VO-failure paper Sec. III, Fig. 4)",
    summary=("The off-road car drives the vofail-offroad-v1 course (low and repetitive texture, moving grass, "
             "dark ground, buildings) with a forward stereo camera at 15 Hz. A feature-based stereo VO runs "
             "over it; each sub-trajectory is Sim(3)-calibrated to ground truth after 3 m and restarted from "
             "ground truth when its error exceeds 5 m. Later true positions are back-projected into earlier "
             "images (every 10 cm, 30 cm apart, up to 10 m back) and patches cut there are labelled good "
             "when the later VO error is below 1 m. The paper reports ~600,000 patches from its drives."),
    paper="predicting-vo-failure-offroad",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "DSO is not available: a feature-based stereo VO with OpenCV (ORB, row-constrained stereo "
        "triangulation, frame-to-frame matching, solvePnPRansac + LM refinement) stands in; like a lost "
        "tracker it holds its pose when fewer than 15 PnP inliers remain.",
        "Simulated drive: kinematic route poses on a straight 195 m route at 4 m/s, rendered by the "
        "project's ray caster with 2 grey levels of Gaussian read noise; ground truth is exact (the "
        "paper's RTK GPS is ~30 cm).",
        "On the straight route the Umeyama rotation is undetermined (collinear points); the calibration "
        "then keeps the VO's start orientation and fits scale and translation.",
        "Patches are 16 x 96 px (rows x cols) on 320 x 240 images, our reading of the paper's 100 x 600 "
        "on 800 x 600; patches near the image border are edge-padded.",
        "Splits: whole 20 m blocks of road (by the patch's target position) go to train, validation or "
        "test, so no place is in two splits.",
        "Quick profile: the first 100 m at one seed; full: the whole route at three seeds.",
    ),
))
