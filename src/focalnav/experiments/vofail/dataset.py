"""``vofail-dataset-v2``: stereo VO over the off-road course with restarts at 5 m error, the
VO error growth per ground region (the paper's premise), and the labelled patch data set (the
VO-failure paper's Sec. III-B/C, Fig. 4 analogue).

One trial records a drive of ``vofail-offroad-v2`` (400 m of shuffled 18-24 m regions; forward
stereo 320 x 240, 90 deg, 0.24 m baseline, 15 Hz), runs the feature-based OpenCV stereo VO
(the stated substitute for DSO) with Sim(3) calibration after 3 m and restarts from ground
truth at 5 m error, and cuts patches of later positions back-projected into earlier images
(every 10 cm, 30 cm apart, up to 10 m back).

Labels (a stated departure): a patch is good when the *local* VO error at its place -- the
position error of the VO over the 5 m driven while the place was 2.5-7.5 m ahead of the vehicle
(the ground the camera was then tracking), composed of the VO's own frame-to-frame motion
(metric, stereo) -- is below 0.5 m (10 % of the window). The
paper's label (error since the last restart < 1 m) is kept as ``VOFailConfig(label=
"since-restart")`` and its good fraction is reported beside ours: with a feature VO that drifts
gradually rather than failing outright like DSO, the error since a restart depends mostly on
how far the VO has driven since then, not on the place.

Per-region error growth: the VO error over the last 5 m driven per metre (windowed error / 5 m), averaged
over the frames whose whole neighbourhood -- the 5 m window behind and the 8 m ahead that the
camera tracks -- lies in one region ("interior" frames), and the since-restart error growth per
metre over all frames of the region.

Profiles
--------
- ``quick``: the first 120 m at seed 0 (gravel, low texture, buildings, grass, dark; ~35 s on one core).
- ``full``: the whole 400 m route at seeds 0, 1, 2 (camera noise and RANSAC draws differ).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.registry import Experiment, Metric, Trial, register

PROFILES = {"quick": {"distance_m": 120.0, "seeds": (0,)}, "full": {"distance_m": 400.0, "seeds": (0, 1, 2)}}
REGIONS = ("gravel", "low texture", "repetitive", "grass", "dark", "buildings")
#: The camera tracks the ground up to about this far ahead (m): frames whose window behind and
#: this much ahead lie in one region are that region's interior frames.
LOOKAHEAD_M = 8.0


def _trials(profile: str) -> Sequence[Trial]:
    p = PROFILES["quick" if profile == "quick" else "full"]
    return [Trial(key=f"drive/seed{s}", seed=s, params={"distance_m": p["distance_m"]}) for s in p["seeds"]]


@functools.lru_cache(maxsize=4)
def run_dataset(distance_m: float, seed: int):
    """(config, log, VO run, local errors (N,), patches, (train, val, test)) of one drive (cached).
    The local errors are the VO error over the last 5 m driven up to each frame; the patch
    labels use them 2.5 m later (:func:`focalnav.systems.vofail.patches.label_errors`)."""
    from focalnav.systems import vofail as vf

    cfg = vf.VOFailConfig(seed=seed, distance_m=distance_m)
    log = vf.record_drive(cfg)
    run = vf.run_vo(log, cfg)
    local = vf.windowed_errors(run.raw_cam2world, log.cam2world, log.path_m, cfg.local_window_m, run.restarted)
    patches = vf.cut_patches(log, vf.label_errors(log, run, cfg), run.restarts.sub_id, cfg)
    splits = vf.split_by_place(patches.target_path_m, block_m=cfg.block_m, rng=seed, strata=np.array(patches.region),
                               guard_m=cfg.guard_m)
    return cfg, log, run, local, patches, splits


def interior(cfg, log) -> np.ndarray:
    """(N,) bool: frames whose 5 m window behind and ``LOOKAHEAD_M`` ahead lie in one region."""
    from focalnav.systems.vofail.drive import ground_regions

    x = log.body_xyz[:, 0]
    here = np.array(log.regions)
    ok = np.asarray(log.path_m) >= cfg.local_window_m  # a whole window behind
    for d in np.arange(-cfg.local_window_m, LOOKAHEAD_M + 1e-9, 0.5):
        ok &= np.array(ground_regions(cfg.seed, x + d, cfg.scenario)) == here
    return ok


def region_growth(cfg, log, run, local) -> dict[str, dict[str, float]]:
    """Per region: frames, interior frames, tracked fraction, local error growth (m/m, interior
    frames) and since-restart error growth (m/m, all frames of the region)."""
    rr = run.restarts
    regions = np.array(log.regions)
    inner = interior(cfg, log) & np.isfinite(local)
    step_m = np.diff(log.path_m)
    same = rr.sub_id[1:] == rr.sub_id[:-1]
    growth = np.where(same & (step_m > 0), np.diff(rr.errors_m) / np.maximum(step_m, 1e-9), np.nan)
    out = {}
    for g in REGIONS:
        m = regions == g
        gm = growth[m[1:] & np.isfinite(growth)]
        li = local[m & inner] / cfg.local_window_m
        out[g] = {"frames": float(m.sum()), "interior_frames": float((m & inner).sum()),
                  "tracked": float(run.tracked[m].mean()) if m.any() else float("nan"),
                  "local_growth": float(li.mean()) if len(li) else float("nan"),
                  "restart_growth": float(gm.mean()) if len(gm) else float("nan")}
    return out


def _run_trial(trial: Trial) -> list[Metric]:
    cfg, log, run, local, ps, splits = run_dataset(float(trial.params["distance_m"]), int(trial.seed))
    rr = run.restarts
    d = rr.distance_m[rr.failed]
    out = [
        Metric("frames", float(len(log.times_s)), "", note="stereo pairs at 15 Hz"),
        Metric("sub_trajectories", float(rr.n_sub), "", note="VO runs between restarts"),
        Metric("failures", float(rr.failed.sum()), "", note="sub-trajectories ended by error > 5 m"),
        Metric("distance_before_error.median_m", float(np.median(d)) if len(d) else float("nan"), "m",
               note="Fig. 4 analogue, failed sub-trajectories"),
        Metric("distance_before_error.max_m", float(rr.distance_m.max()), "m", note="longest sub-trajectory"),
        Metric("vo_error.mean_m", float(rr.errors_m.mean()), "m", note="since restart, after Sim(3) calibration"),
        Metric("local_error.median_m", float(np.nanmedian(local)) if np.isfinite(local).any() else float("nan"),
               "m", note=f"VO error over the last {cfg.local_window_m:g} m driven"),
        Metric("vo_rate_fps", len(log.times_s) / max(run.seconds, 1e-9), "frames/s", note="stereo VO, this machine"),
    ]
    for g, v in region_growth(cfg, log, run, local).items():
        key = g.replace(" ", "_")
        out.append(Metric(f"region.{key}.frames", v["frames"], "", note="frames with this ground underneath"))
        if not v["frames"]:
            continue
        out += [Metric(f"region.{key}.interior_frames", v["interior_frames"], "",
                       note=f"window behind and {LOOKAHEAD_M:g} m ahead in this region"),
                Metric(f"region.{key}.tracked", v["tracked"], "", note="fraction of frames PnP tracked"),
                Metric(f"region.{key}.local_error_growth", v["local_growth"], "m/m",
                       note=f"VO error over {cfg.local_window_m:g} m / {cfg.local_window_m:g} m, interior frames"),
                Metric(f"region.{key}.error_growth", v["restart_growth"], "m/m",
                       note="growth of the error since restart per metre, all frames")]
    good_restart = rr.errors_m[ps.target_frame] < cfg.good_m
    out += [
        Metric("patches", float(len(ps)), "", 600000.0, "paper: ~600,000 patches from many real drives",
                   scale="total"),
        Metric("patches.good_fraction", float(ps.good.mean()) if len(ps) else float("nan"), "",
               note=f"local label: error over the last {cfg.local_window_m:g} m < {cfg.local_good_m:g} m"),
        Metric("patches.good_fraction.since_restart", float(good_restart.mean()) if len(ps) else float("nan"), "",
               note=f"the paper's label: error since restart < {cfg.good_m:g} m"),
        Metric("patches.label_agreement", float((good_restart == ps.good).mean()) if len(ps) else float("nan"), "",
               note="fraction of patches where both labels agree"),
    ]
    for name, idx in zip(("train", "val", "test"), splits, strict=True):
        out.append(Metric(f"split.{name}.patches", float(len(idx)), "",
                          note=f"place-disjoint {cfg.block_m:g} m blocks, stratified by region, {cfg.guard_m:g} m guard"))
        out.append(Metric(f"split.{name}.good_fraction", float(ps.good[idx].mean()) if len(idx) else float("nan"), ""))
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    trials = {(r.trial_key, r.seed): r.params for r in rows if r.metric == "frames"}
    out: list[Path] = []
    for (key, seed), params in sorted(trials.items()):
        cfg, log, run, local, _ps, _splits = run_dataset(float(params["distance_m"]), int(seed))
        rr = run.restarts
        fig = new_figure(12.0, 3.6)
        ax, ax2, ax3 = (fig.add_subplot(1, 3, i) for i in (1, 2, 3))
        d, frac = rr.distance_before_error()
        ax.step(d, frac, where="post")
        ax.set_xlabel("distance before error > 5 m (m)")
        ax.set_ylabel("fraction of sub-trajectories")
        ax.set_title("distance before VO error (Fig. 4 analogue)", fontsize=8)
        path = log.path_m
        regions = np.array(log.regions)
        for g in REGIONS:
            m = regions == g
            ax2.plot(path[m], local[m], ".", ms=2, label=g)
        ax2.axhline(cfg.local_good_m, color="k", lw=0.5)
        ax2.set_xlabel("distance along route (m)")
        ax2.set_ylabel(f"VO error over the last {cfg.local_window_m:g} m (m)")
        ax2.legend(fontsize=6)
        growth = region_growth(cfg, log, run, local)
        names = [g for g in REGIONS if np.isfinite(growth[g]["local_growth"])]
        ax3.bar(range(len(names)), [growth[g]["local_growth"] for g in names])
        ax3.set_xticks(range(len(names)), names, rotation=30, fontsize=7)
        ax3.set_xlabel("region")
        ax3.set_ylabel("local VO error growth (m/m)")
        ax3.set_title("error growth per region (interior frames)", fontsize=8)
        out.append(save_png(fig, out_dir / f"vofail-dataset-{key.replace('/', '-')}.png", caption=(
            f"One drive of the off-road course (seed {seed}). Left: the fraction of VO sub-trajectories "
            "that lasted at least a given distance before their error passed 5 m and VO restarted (cf. "
            "paper Fig. 4; further right is better). Middle: the VO error accumulated over the last "
            f"{cfg.local_window_m:g} m at each point of the route, coloured by region; the black line is "
            "the good/poor label threshold. Right: the mean local error growth per region, the premise "
            "the CNN learns (low texture and moving grass should grow fastest).")))
    return out


EXPERIMENT = register(Experiment(
    id="vofail-dataset-v2",
    title="Stereo VO with restarts, error growth per region and labelled patches, off-road (VO-failure paper Sec. III, Fig. 4)",
    summary=("The off-road car drives the vofail-offroad-v2 course (400 m of shuffled regions: gravel, low and "
             "repetitive texture, wind-moved grass, dark ground, gravel beside buildings) with a forward stereo "
             "camera at 15 Hz. A feature-based stereo VO runs over it; each sub-trajectory is Sim(3)-calibrated "
             "to ground truth after 3 m and restarted from ground truth when its error exceeds 5 m. The VO error "
             "growth is measured per region (the paper's premise: fastest on low texture and moving grass, "
             "slowest near buildings). Later true positions are back-projected into earlier images (every "
             "10 cm, 30 cm apart, up to 10 m back) and patches cut there are labelled good when the local VO "
             "error (over the 5 m driven while the place was 2.5-7.5 m ahead) is below 0.5 m. The paper "
             "reports ~600,000 patches."),
    paper="predicting-vo-failure-offroad",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "DSO is not available: a feature-based stereo VO with OpenCV (ORB, row-constrained stereo "
        "triangulation, frame-to-frame matching, solvePnPRansac + LM refinement, matching over the whole "
        "image when the predicted window fails) stands in; like a lost tracker it holds its pose when "
        "fewer than 15 PnP inliers remain.",
        "Labels: good when the VO error over the 5 m driven while the place was 2.5-7.5 m ahead of the "
        "vehicle (composed from the VO's frame-to-frame motion, metric from stereo) is below 0.5 m, not "
        "when the error since the last restart at the time the place is reached is below 1 m: that error "
        "depends mostly on the drift accumulated since the restart, not on the place (our VO drifts "
        "gradually rather than diverging like DSO); and the window is the one in which the camera "
        "tracked the ground around the place (it tracks ground ~2.5-10 m ahead), not the 5 m just "
        "before it. The paper's label is kept (VOFailConfig label='since-restart') and its good "
        "fraction reported.",
        "Course: plain ground is a fine gravel on which the VO tracks but drifts a little (so facades "
        "beside the track measurably help), and every buildings stretch is flanked by 12 m of plain "
        "gravel, so that no low-texture or grass place is tracked on facades ahead of it that its "
        "patches do not show.",
        "Simulated drive: kinematic route poses on a straight 400 m route at 4 m/s, rendered by the "
        "project's rasteriser with 2 grey levels of Gaussian read noise; ground truth is exact (the "
        "paper's RTK GPS is ~30 cm). One fixed layout of regions (the scenario's moving grass cannot "
        "depend on the seed); seeds vary camera noise and RANSAC.",
        "On the straight route the Umeyama rotation is undetermined (collinear points); the calibration "
        "then keeps the VO's start orientation and fits scale and translation.",
        "Patches are 16 x 96 px (rows x cols) on 320 x 240 images (the paper's 100 x 600 on 800 x 600, "
        "scaled); patches near the image border are edge-padded.",
        "Splits: whole 10 m blocks of road (by the patch's target position) go to train, validation or "
        "test, so no place is in two splits; blocks are dealt per ground region (every split sees every "
        "region) and training/validation patches within 5 m of a held-out block are dropped (a patch seen "
        "from afar shows a few metres of ground either side of its target).",
        "Quick profile: the first 120 m (five regions; repetitive texture starts at 120.5 m) at one seed; full: the whole "
        "route at three seeds.",
    ),
))
