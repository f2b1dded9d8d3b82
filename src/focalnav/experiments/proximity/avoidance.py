"""``proximity-avoidance-v6``: closed-loop obstacle avoidance (proximity paper IV-B, Fig. 9).

v6 (replaces v5, kept as :data:`EXPERIMENT_V5`, unregistered): the trials run on the held-out
seeds :data:`HELDOUT_SEEDS_V6` (200-229; v5's 100-129 and 0-29 are tuning data), and the car's
networks trials hold the direction of their centre turn while the centre reads below the
threshold (:data:`CAR_HOLD_TURN`, :class:`~focalnav.systems.proximity.avoid.TurnHold`; chosen
on tuning seeds: head-on, the side networks' noise flipped the turn from step to step); every
other trial is v5's on the new seeds.

v5 (replaced v4): the trials run on the held-out seeds :data:`HELDOUT_SEEDS_V5` (100-129;
v4's 0-29 are tuning data), and the car's networks trials react with the car's own rule
(:data:`CAR_REACT_M`, :data:`CAR_STEER_GAIN`, chosen on tuning seeds); everything else as v4
(:data:`EXPERIMENT_V4` stays as an unregistered object).

v4 (replaced v3): the networks in the loop are the mean over initialisation samples and mirror
twins of N = 12 networks (:data:`ENSEMBLE_NETS`, those of ``proximity-approach-v3``); the
baselines' trials are unchanged.

v3 (replaces v2): the test room ``proximity-test-room-v2`` (its own textures and light),
networks trained on chip set-up v2 data (:data:`~focalnav.experiments.proximity.mn.V2_FULL_SPEC`,
those of ``proximity-approach-v2``), their features in the loop on the same set-up.

v2 (replaced v1, whose single ``collided`` counted walls as well as the container): collisions
with the container and with walls are separate metrics, a false-positive measure (lateral
deviation and heading change while the container is more than 1 m away) is reported for
every mode, and two more baselines run the same trials: no reaction and an IR sensor that
sees the container (upper bound). Speeds are the set-point profiles' (the car's throttle is
scripted), reported but not compared with the paper.

Each trial runs :func:`focalnav.systems.proximity.avoid.run_avoidance_trial`: the RC car or the
differential rover starts at (-2.5, 0) in ``proximity-test-room-v2`` with a seeded y / heading
jitter and drives at the IR-dark container, the reactive controller (state-less but for v6's
car turn hold) fed either by the three proximity networks (mask 1111), by the true IR sensors
(the oracle, which cannot see the container), or -- a conventional baseline -- by the
optic-flow balance controller on the same camera, by no reaction, or by an IR that sees the
container. Metrics per mode: container_collided (0/1; the paper's 2/30 for the car and 0/30
for the rover as a rate), wall_collided, box_collided (v6; one of test room v2's two boxes: a
run stops at its first collision, so at most one of the three is 1), fp_lateral (m) and
fp_heading (rad) before the container came within 1 m, min/max/mean speed in the measured
zone x in (-1, 1) m.

Free roaming (paper IV-C): the vehicles also roam ``proximity-free-roam-v1`` (boxes, chairs with
thin legs, low steps) with the networks in the loop until the first collision or the end of
the run; each such trial reports the distance driven, the time to the first collision and,
in its note, what it hit (the paper: chair legs and low steps are missed).

Profiles
--------
- ``quick``: networks (N = 4, trainbr 10 epochs) trained on a tiny v2 data set (the 2
  training trials of 3 s of :data:`~focalnav.experiments.proximity.mn.V2_QUICK_SPEC`;
  collected once per process); 3 trials per vehicle and mode; car runs 4 s, rover 6 s, long
  enough to get past the container; one 10 s free-roaming run per vehicle (v6: 2 trials per vehicle and mode, not 3). The networks are
  far too poorly trained to avoid anything: a smoke test, not a replication (v4: one sample
  with its mirror twin).
- ``full``: networks (N = 12, trainbr 40 epochs; v4: samples 0-1 and their mirror twins
  averaged per sensor) trained on the v2 data set (16 trials of 12-24 s, 10 for training); 30 trials per vehicle and mode, car 6 s, rover 8 s; 5
  free-roaming runs of 60 s per vehicle. 40 epochs, not MATLAB's default maximum of 1000: an
  epoch of Levenberg-Marquardt on 20 sequences of ~800 steps costs ~3-4 s of CPU at N = 12.

Host time: each trial with the networks in the loop (approach and free roaming) also reports
where its loop's time went, per simulated step (``loop_render_ms``, ``loop_features_ms``,
``loop_networks_ms``, ``loop_rest_ms``, ``loop_total_ms``: CPU ms; ``loop_realtime``: real-time
factor at 50 Hz from CPU time, ``loop_realtime_wall`` from wall time), from
:class:`~focalnav.systems.proximity.avoid.StageTimes`. Their notes start with "host time": they
differ between any two runs and machines and are not results (the backend-equality checks skip
their values). Adding them changed no simulated output, so the id stays v4.

Set ``FOCALNAV_CACHE_DIR`` (``focalnav reproduce --cache DIR``) to keep the data set and the
trained networks between runs (:mod:`focalnav.core.cache`).
"""

from __future__ import annotations

import functools
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.control.reactive import DEFAULT, ReactiveConfig
from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.proximity.mn import (
    V2_FULL_SPEC,
    V2_QUICK_SPEC,
    _spec_from,
    _spec_params,
    trained_net,
)
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.proximity.avoid import (
    BASELINE_MODES,
    FALSE_POSITIVE_RANGE_M,
    MODES,
    AvoidanceTrial,
    false_positive_measures,
    object_kind,
    run_avoidance_trial,
)
from focalnav.systems.proximity.data import DatasetSpec
from focalnav.systems.proximity.features import feature_setup

SCENARIO = "proximity-test-room-v2"
FREE_ROAM = "proximity-free-roam-v1"
#: Layout seed of the free-roam room every free-roaming trial drives: one with a chair (thin
#: legs) and two low steps besides five boxes (the paper's failure cases; many seeds place none).
FREE_ROAM_SCENE_SEED = 22
PROFILES = {
    "quick": {"spec": V2_QUICK_SPEC, "n_hidden": 4, "epochs": 10, "trials": 3,
              "duration": {"car": 4.0, "rover": 6.0}, "roam_trials": 1, "roam_s": 10.0},
    "full": {"spec": V2_FULL_SPEC, "n_hidden": 12, "epochs": 40, "trials": 30,
             "duration": {"car": 6.0, "rover": 8.0}, "roam_trials": 5, "roam_s": 60.0},
}
#: The networks of v4 (and of ``proximity-approach-v3``): per sensor the mean of the mask-1111
#: networks of ``samples`` initialisations and their mirror twins (:func:`ensemble_avoidance_nets`).
#: Chosen on tuning data only (issue 24: proximity-approach-v2's courses and the held-out
#: training-room trials), before any predictor ran on v3's held-out courses, by the rule "most
#: of the six approach targets met on v2's courses, ties by held-out-trial Spearman": N = 12,
#: samples 0-1 with twins met all six; N = 4, samples 0-2 with twins ranked as well but gave
#: 14-21% false alarms (docs/proximity.md).
ENSEMBLE_NETS = {
    "quick": {"n_hidden": 4, "epochs": 10, "samples": 1, "mirrored": True},
    "full": {"n_hidden": 12, "epochs": 40, "samples": 2, "mirrored": True},
}
PROFILES_V4 = {k: {**PROFILES[k], **ENSEMBLE_NETS[k]} for k in PROFILES}
#: Held-out closed-loop seeds of ``proximity-avoidance-v5`` (issue 24, third pass; start jitter,
#: chip and sensor noise): fixed and committed before any trial ran on them. Seeds 0-29 (v2-v4's)
#: are tuning data since v4's numbers were looked at. The quick profile keeps the first 3.
HELDOUT_SEEDS_V5 = tuple(range(100, 130))
#: Held-out closed-loop seeds of ``proximity-avoidance-v6`` (issue 24, fourth pass): fixed and
#: committed before any trial ran on them (52d36af, 12:38 UTC, stop 30). v5's 100-129 and v2-v4's 0-29
#: were looked at and are tuning data from now on.
HELDOUT_SEEDS_V6 = tuple(range(200, 230))
#: Paper Fig. 9 (collisions as a rate per trial; speeds in m/s in x in (-1, 1)).
PAPER = {"car": {"container_collided": 2 / 30, "min_speed": 0.90, "max_speed": 1.87, "mean_speed": 1.15},
         "rover": {"container_collided": 0.0, "min_speed": 0.64, "max_speed": 0.74, "mean_speed": 0.71}}


def _trials(profile: str, profiles: dict | None = None) -> Sequence[Trial]:
    prof = (profiles or PROFILES)["quick" if profile == "quick" else "full"]
    out = []
    common = {"n_hidden": prof["n_hidden"], "epochs": prof["epochs"], **_spec_params(prof["spec"])}
    if "samples" in prof:  # v4: the networks are a mean over samples and mirror twins
        common.update(samples=prof["samples"], mirrored=prof["mirrored"])
    # v5: the car's reaction threshold and steering gain for the ensemble, on the trials they
    # act in only (the car's networks trials), so the other trials' params do not depend on them
    car = {k: prof[k] for k in ("car_react_m", "car_steer_gain", "car_side_margin_m", "car_hold_turn") if k in prof}
    # v5: held-out seeds (keys name the seed); v2-v4: seeds 0 .. trials - 1
    first = prof.get("first_seed", 0)
    width = 3 if first else 2
    for vehicle in ("car", "rover"):
        for mode in MODES:
            for k in range(first, first + prof["trials"]):
                extra = car if (vehicle, mode) == ("car", "networks") else {}
                out.append(Trial(key=f"{vehicle}/{mode}/{k:0{width}d}", seed=k,
                                 params={"vehicle": vehicle, "mode": mode, "duration_s": prof["duration"][vehicle],
                                         "scenario": SCENARIO, **common, **extra}))
    for vehicle in ("car", "rover"):
        for k in range(first, first + prof["roam_trials"]):
            out.append(Trial(key=f"free-roam/{vehicle}/{k:0{width}d}", seed=k,
                             params={"vehicle": vehicle, "mode": "networks", "duration_s": prof["roam_s"],
                                     "scenario": FREE_ROAM, **common, **(car if vehicle == "car" else {})}))
    return out


def avoidance_nets(spec: DatasetSpec, n_hidden: int, epochs: int, sample: int = 0):
    """The three networks (left, centre, right; mask 1111, trainbr) of initialisation ``sample``."""
    return tuple(trained_net(spec, "1111", n_hidden, sample, side, epochs, "trainbr")
                 for side in ("left", "centre", "right"))


@functools.lru_cache(maxsize=8)
def ensemble_avoidance_nets(spec: DatasetSpec, n_hidden: int, epochs: int, samples: int, mirrored: bool = True):
    """Left, centre and right :class:`~focalnav.systems.proximity.ensemble.EnsembleNet`: the mean
    of the :func:`avoidance_nets` of samples ``0 .. samples - 1`` (and, with ``mirrored``, of
    their mirror twins)."""
    from focalnav.systems.proximity.ensemble import ensemble_nets

    return ensemble_nets([avoidance_nets(spec, n_hidden, epochs, s) for s in range(samples)], mirrored=mirrored)


@functools.lru_cache(maxsize=256)
def _run(vehicle: str, mode: str, seed: int, duration_s: float, spec: DatasetSpec, n_hidden: int,
         epochs: int, scenario: str = "proximity-test-room-v1", samples: int = 1,
         mirrored: bool = False, car_react_m: float | None = None,
         car_steer_gain: float = 1.0, car_side_margin_m: float = 0.0,
         car_hold_turn: bool = False) -> AvoidanceTrial:
    if mode in BASELINE_MODES:
        models = mode
    elif samples == 1 and not mirrored:  # v3: one network per sensor
        models = avoidance_nets(spec, n_hidden, epochs)
    else:  # v4: the mean over samples and mirror twins
        models = ensemble_avoidance_nets(spec, n_hidden, epochs, samples, mirrored)
    # the networks' chip set-up and error level (those of their training data)
    chip = {"feature_config": feature_setup(spec.features), "error": spec.error}
    if car_react_m is not None and vehicle == "car" and mode == "networks":
        # v5: the car reacts to the ensemble's readings below its own threshold and with its
        # steering gains scaled (CAR_REACT_M, CAR_STEER_GAIN): the mean of several networks
        # reads flatter near an obstacle than one network did
        chip["config"] = ReactiveConfig(react_m=float(car_react_m), k_side_steer=DEFAULT.k_side_steer * car_steer_gain,
                                        k_centre_steer=DEFAULT.k_centre_steer * car_steer_gain)
        # v6: the centre turn keeps its first direction (TurnHold); tuning candidates B/C
        # tied near-equal side readings instead (tie_break_sides)
        chip["side_margin_m"] = float(car_side_margin_m)
        chip["hold_turn"] = bool(car_hold_turn)
    if scenario == FREE_ROAM:  # roam from the scenario's start, unjittered in y
        return run_avoidance_trial(vehicle, models, seed=seed, duration_s=duration_s, scenario=scenario,
                                   y_jitter_m=0.0, yaw_jitter_rad=3.14159, scene_seed=FREE_ROAM_SCENE_SEED, **chip)
    return run_avoidance_trial(vehicle, models, seed=seed, duration_s=duration_s, scenario=scenario, **chip)


def _key(trial_params, seed: int) -> tuple:
    p = trial_params
    return (str(p["vehicle"]), str(p["mode"]), int(seed), float(p["duration_s"]), _spec_from(p),
            int(p["n_hidden"]), int(p["epochs"]), str(p.get("scenario", "proximity-test-room-v1")),
            int(p.get("samples", 1)), bool(p.get("mirrored", False)),
            None if p.get("car_react_m") is None else float(p["car_react_m"]), float(p.get("car_steer_gain", 1.0)),
            # v6's rule only where a trial has it, so v2-v5's keys (and path caches) stay
            *((float(p.get("car_side_margin_m", 0.0)), bool(p.get("car_hold_turn", False)))
              if "car_side_margin_m" in p or "car_hold_turn" in p else ()))


#: Host-time metrics of a networks trial: name -> (StageTimes attribute, unit, what).
HOST_TIME_METRICS = {
    "loop_render_ms": ("render_ms", "ms", "rendering the ppa camera"),
    "loop_features_ms": ("features_ms", "ms", "the 40 on-sensor features (PPA simulation)"),
    "loop_networks_ms": ("networks_ms", "ms", "stepping the three proximity networks"),
    "loop_rest_ms": ("rest_ms", "ms", "physics, collisions, controller and bookkeeping"),
    "loop_total_ms": ("total_ms", "ms", "the whole loop"),
    "loop_realtime": ("realtime_cpu", "x", "real-time factor at the loop rate (CPU time)"),
    "loop_realtime_wall": ("realtime_wall", "x", "real-time factor at the loop rate (wall time)"),
}


def _host_time_metrics(a: AvoidanceTrial) -> list[Metric]:
    """The loop's per-stage host time of a networks trial (notes start with "host time")."""
    st = a.stage_times
    if st is None or a.mode != "networks":
        return []
    out = []
    for name, (attr, unit, what) in HOST_TIME_METRICS.items():
        clock = "" if unit == "x" else ", CPU time per step"
        out.append(Metric(name, float(getattr(st, attr)), unit,
                          note=f"host time: {what}{clock} (differs between runs)"))
    return out


def _free_roam_metrics(a: AvoidanceTrial) -> list[Metric]:
    kind = object_kind(a.collision_object)
    t_end = float(a.timestamps[-1]) if len(a.timestamps) else 0.0
    return [
        Metric("roam_collided", float(a.collided), "",
               note=f"hit a {kind} at t = {t_end:.1f} s" if a.collided else "no collision"),
        Metric("roam_distance", a.distance, "m", note="driven before the first collision or the end"),
        Metric("roam_time", t_end, "s"),
        Metric("roam_hit_chair_leg", float(kind == "chair leg"), "", note="paper IV-C: chair legs are missed"),
        Metric("roam_hit_low_step", float(kind == "low step"), "", note="paper IV-C: low steps are missed"),
        *_host_time_metrics(a),
    ]


#: Metric-name prefix of each mode: the baselines' collision metrics get names of their own so
#: that the report's paper-vs-ours table shows them beside the networks' row.
MODE_PREFIX = {"networks": "", "oracle": "oracle_", "optic-flow": "flow_", "ir-seeing": "irsee_", "none": "none_"}
COLLIDED_METRICS = tuple(f"{p}container_collided" for p in MODE_PREFIX.values())
_BASELINE_WHAT = {"oracle": "true IR sensors (blind to the IR-dark container)",
                  "optic-flow": "optic-flow balance",
                  "ir-seeing": "an IR sensor that sees the container (upper bound)",
                  "none": "no reaction (keeps its course)"}


#: Cache kind of a trial's path (for the figures of a run whose trials ran in worker processes).
PATH_CACHE_KIND = "proximity-avoidance-path"
#: Bump when a trial's path for the same key changes (vehicle, controller, world, networks code),
#: so that a cache kept from older code is not drawn beside new metrics.
PATH_CACHE_VERSION = 1


def _path_entry(key: tuple):
    from focalnav.core.cache import cache_entry

    # the key of _run: the data set's spec as its JSON, the rest as it is
    return cache_entry(PATH_CACHE_KIND, {"version": PATH_CACHE_VERSION,
                                         "run": [None if k is key[4] else k for k in key], "spec": key[4].to_json()})


def _store_path(key: tuple, a: AvoidanceTrial) -> None:
    """With the cache on, keep the trial's path, so that the figures, drawn in the parent
    process, need not rerun trials that ran in worker processes."""
    entry = _path_entry(key)
    if entry is None:
        return
    from focalnav.core.output import write_atomic

    write_atomic(entry / "path.npz", lambda fh: np.savez(
        fh, trajectory=a.trajectory, collided=a.collided, collision_object=a.collision_object))


class _Path:
    """What the figures draw of a trial: its path and how it ended."""

    def __init__(self, trajectory, collided, collision_object, mode, vehicle):
        self.trajectory, self.collided, self.collision_object = trajectory, bool(collided), int(collision_object)
        self.mode, self.vehicle = mode, vehicle


def _trial_path(params, seed: int):
    """The trial's path from the cache (see :func:`_store_path`), else by running it (cached in
    this process when it ran the trial)."""
    key = _key(params, seed)
    entry = _path_entry(key)
    if entry is not None and (entry / "path.npz").exists():
        try:
            with open(entry / "path.npz", "rb") as fh, np.load(fh) as z:  # fh: closed on a bad zip too
                return _Path(z["trajectory"], z["collided"], z["collision_object"], key[1], key[0])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # unreadable entry: rerun
            pass
    return _run(*key)


def _run_trial(trial: Trial) -> list[Metric]:
    key = _key(trial.params, trial.seed)
    a = _run(*key)
    _store_path(key, a)
    if a.scenario == FREE_ROAM:
        return _free_roam_metrics(a)
    rate = "2/30" if a.vehicle == "car" else "0/30"
    if a.mode == "networks":
        what = f"{a.vehicle}, networks in the loop: 1 = hit the container; paper {rate} (Fig. 9) as a rate"
    else:
        what = f"{a.vehicle}, baseline: {_BASELINE_WHAT[a.mode]}; the paper value is the networks' {rate}"
    prefix = MODE_PREFIX[a.mode]
    from focalnav.world.scenarios import get_scenario

    lateral, turn = false_positive_measures(a, get_scenario(a.scenario).scene(a.seed))
    before = f"while the container was > {FALSE_POSITIVE_RANGE_M:.0f} m away"
    speed_note = f"{a.vehicle}, {a.mode}; set-point profile (scripted throttle), not compared with the paper"
    return [
        Metric(f"{prefix}container_collided", float(a.container_collided), "",
               paper=PAPER[a.vehicle]["container_collided"], note=what, better="lower"),
        Metric(f"{prefix}wall_collided", float(a.wall_collided), "", note=f"{a.vehicle}, {a.mode}: 1 = hit a wall"),
        # test room v2 has two boxes beside the walls: a run can end on one after the container
        Metric(f"{prefix}box_collided", float(a.box_collided), "",
               note=f"{a.vehicle}, {a.mode}: 1 = hit one of the room's boxes"),
        Metric(f"{prefix}fp_lateral", lateral, "m", note=f"{a.vehicle}, {a.mode}: largest distance from the start line {before}"),
        Metric(f"{prefix}fp_heading", turn, "rad", note=f"{a.vehicle}, {a.mode}: largest heading change {before}"),
        Metric(f"{prefix}min_speed", a.min_speed, "m/s", note=speed_note),
        Metric(f"{prefix}max_speed", a.max_speed, "m/s", note=speed_note),
        Metric(f"{prefix}mean_speed", a.mean_speed, "m/s", note=speed_note),
        Metric(f"{prefix}passed", float(a.passed), "", note="reached x >= 1 m"),
        *_host_time_metrics(a),
    ]


def _figures(rows, out_dir: Path) -> list[Path]:
    trials = {(r.trial_key, r.seed): r.params for r in rows if r.metric in COLLIDED_METRICS}
    if not trials:
        return []
    fig = new_figure(8.0, 3.0)  # two 6 x 4 m top views side by side, legends to the right
    axes = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
    colors = {"networks": "tab:blue", "oracle": "tab:gray", "optic-flow": "tab:orange", "ir-seeing": "tab:green",
              "none": "tab:purple"}
    for ax, vehicle in zip(axes, ("car", "rover"), strict=True):
        labelled = set()
        for (_, seed), params in sorted(trials.items()):
            if params["vehicle"] != vehicle:
                continue
            a = _trial_path(params, seed)  # cache, this process's trials, else rerun
            lab = None if a.mode in labelled else a.mode
            labelled.add(a.mode)
            # no reaction drives straight on under the other lines: dashed and on top
            style = {"ls": "--", "zorder": 3} if a.mode == "none" else {}
            ax.plot(a.trajectory[:, 0], a.trajectory[:, 1], color=colors[a.mode], lw=0.8, label=lab, **style)
            if a.collided:
                ax.plot(a.trajectory[-1, 0], a.trajectory[-1, 1], "x", color="tab:red", ms=5, zorder=4)
        ax.fill([-0.25, 0.25, 0.25, -0.25], [-0.175, -0.175, 0.175, 0.175], color="k", alpha=0.7)
        for x in (-1.0, 1.0):
            ax.axvline(x, color="k", ls=":", lw=0.6)
        ax.set_xlim(-3.0, 3.0)
        ax.set_ylim(-2.0, 2.0)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{vehicle}: trajectories (x = collision)", fontsize=8)
        if labelled:
            ax.legend(fontsize=6)
    paths = [save_png(fig, out_dir / "proximity-avoidance-fig9.png", caption=(
        "Top view of the approach runs towards the IR-dark container (black rectangle) for the car and "
        "the rover (cf. paper Fig. 9): one line per run, coloured by controller (the networks, the "
        "oracle with true distances, the optic-flow and IR-seeing baselines, no reaction). Dotted "
        "lines at x = -1 and 1 m bound the approach; x marks a collision."))]
    roams = {(r.trial_key, r.seed): r.params for r in rows if r.metric == "roam_collided"}
    if roams:
        from matplotlib.patches import Circle, Rectangle

        from focalnav.world.scenarios import get_scenario
        from focalnav.world.scene import Box, Cylinder

        fig = new_figure(6.0, 4.6)
        ax = fig.add_subplot()
        scene = get_scenario(FREE_ROAM).scene(FREE_ROAM_SCENE_SEED)
        for prim in scene.primitives:
            if isinstance(prim, Box) and 10 <= prim.object_id < 20:  # walls
                lo = np.asarray(prim.center[:2]) - np.asarray(prim.size[:2]) / 2
                ax.add_patch(Rectangle(lo, prim.size[0], prim.size[1], color="k", alpha=0.8, lw=0))
            elif isinstance(prim, Cylinder) and prim.object_id >= 20:
                ax.add_patch(Circle(prim.center_xy, max(prim.radius, 0.03), color="tab:brown"))
            elif isinstance(prim, Box) and prim.object_id >= 20 and prim.z_range[0] < 0.3:
                c, (sx, sy) = np.asarray(prim.center[:2]), np.asarray(prim.size[:2]) / 2
                cy, sn = np.cos(prim.yaw), np.sin(prim.yaw)
                corners = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) @ np.array([[cy, sn], [-sn, cy]]) + c
                ax.fill(corners[:, 0], corners[:, 1], color="k", alpha=0.25 if prim.object_id >= 60 else 0.6, lw=0)
        n_hit = 0
        for (_, seed), params in sorted(roams.items()):
            a = _trial_path(params, seed)
            ax.plot(a.trajectory[:, 0], a.trajectory[:, 1], lw=0.8, label=f"{a.vehicle} {seed}")
            if a.collided:  # labels stacked above the mark, so nearby collisions stay readable
                ax.annotate(f"{a.vehicle} {seed}: {object_kind(a.collision_object)}", a.trajectory[-1, :2],
                            xytext=(4, 6 + 11 * n_hit), textcoords="offset points", fontsize=6, color="tab:red")
                n_hit += 1
                ax.plot(*a.trajectory[-1, :2], "x", color="tab:red", ms=5)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title("free roaming with the networks (grey: low steps; x: first collision)", fontsize=8)
        ax.legend(fontsize=6)
        paths.append(save_png(fig, out_dir / "proximity-free-roam.png", caption=(
            "Top view of the cluttered free-roaming space (walls black, boxes dark, low steps grey, "
            "chair legs brown) with the paths driven by the networks, one line per vehicle and seed; "
            "x marks the first collision, labelled with what was hit.")))
    return paths


def _trials_v4(profile: str) -> Sequence[Trial]:
    return _trials(profile, PROFILES_V4)


#: v4 is no longer registered (replaced by v5: held-out seeds, the car's threshold for the
#: ensemble); kept as an object so its trials can still be run by hand.
EXPERIMENT_V4 = Experiment(
    id="proximity-avoidance-v4",
    title="Proximity networks in the loop: reactive obstacle avoidance (paper IV-B, Fig. 9)",
    summary=("The RC car (manual throttle profile, ~0.9-1.9 m/s) and the differential rover "
             "(0.64-0.74 m/s) drive at an IR-dark container in the test room; a state-less "
             "reactive controller uses the three proximity networks' outputs as IR readings. "
             "Paper: car 2/30 collisions, rover 0/30 (speeds in x in (-1, 1) m: car 0.90/1.87/1.15, "
             "rover 0.64/0.74/0.71 m/s min/max/mean). Container and wall collisions are "
             "counted apart; false positives are the deviation from the course while the "
             "container is > 1 m away. Baselines in the same trials: no reaction, the true IR "
             "(blind to the container), an IR that sees it (upper bound), optic flow."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials_v4,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "The networks in the loop are, per sensor, the mean of the N = 12 networks of 2 "
        "initialisations and their mirror twins (ENSEMBLE_NETS; v3: one network per sensor, as "
        "in the paper): one network of 166 s of training driving overfits.",
        "The quick profile trains N = 4 networks for 10 trainbr epochs on 6 s of data: they "
        "do not avoid the container; only the full profile's networks are meant to.",
        "Controller gains, thresholds and the car's throttle profile are ours (the paper "
        "gives none); speeds are those set-points, so they are not compared with Fig. 9.",
        "v4 replaces v3 (one N = 12 network per sensor; its baselines' runs are the same); v3 "
        "replaced v2 (chip set-up v1 in test room v1); v2 replaced v1, whose collided counted "
        "wall hits as container hits.",
        "The full profile's networks are trained on 16 trials of 12-24 s (not 50 of 10-50 s) "
        "for 40 trainbr epochs (MATLAB's default maximum "
        "is 1000; the paper does not say how many it took).",
        "Starts are jittered (y +-0.3 m, heading +-0.15 rad) from the seed; quick runs are "
        "short (car 4 s, rover 6 s) and 3 per vehicle and mode.",
        "The optic-flow balance baseline (Farneback flow on the 256 x 256 camera downsampled to "
        "64 x 64, gyro de-rotation, balance + time-to-contact terms) is ours; the paper names "
        "optic-flow methods only as related work.",
        "Free roaming starts at the free-roam room's centre with a random heading from the seed "
        "and ends at the first collision, always in the room of layout seed 22 (one chair, two "
        "low steps, five boxes); the paper reports its failures only qualitatively.",
    ),
)


# ---------------------------------------------------------------------------- v5
#: The car's reaction threshold (m) for the ensemble's readings in v5 (the rover and every
#: baseline keep ReactiveConfig's 0.7 m). Chosen on tuning data only (issue 24, third pass:
#: v2's and v3's approach courses and the closed-loop seeds 0-29), before any trial ran on
#: :data:`HELDOUT_SEEDS_V5`; see docs/proximity.md for the rule. Tuning seeds 0-18, car,
#: networks: container / wall collisions 4 / 9 (T 0.70, gain 2, chosen), 4 / 9 (T 0.71, gain 3;
#: more steering far from anything), 5 / 8 (T 0.72, gain 2); v4's rule (0.70, gain 1) 5 / 11.
CAR_REACT_M = 0.7
#: The factor on the car's two steering gains (k_side_steer, k_centre_steer) in v5's networks
#: trials; chosen with :data:`CAR_REACT_M`.
CAR_STEER_GAIN = 2.0
_V5 = {"first_seed": HELDOUT_SEEDS_V5[0], "car_react_m": CAR_REACT_M, "car_steer_gain": CAR_STEER_GAIN}
PROFILES_V5 = {"quick": {**PROFILES_V4["quick"], **_V5}, "full": {**PROFILES_V4["full"], **_V5}}
assert PROFILES_V5["full"]["trials"] == len(HELDOUT_SEEDS_V5)


def _trials_v5(profile: str) -> Sequence[Trial]:
    return _trials(profile, PROFILES_V5)


#: v5 is no longer registered (replaced by v6: new held-out seeds, the car's turn hold);
#: kept as an object so its trials can still be run by hand.
EXPERIMENT_V5 = Experiment(
    id="proximity-avoidance-v5",
    title=EXPERIMENT_V4.title,
    summary=EXPERIMENT_V4.summary + (" v5: held-out start seeds 100-129; the car reacts to the ensemble's "
                                     "readings below its own threshold (CAR_REACT_M, chosen on tuning data)."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials_v5,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        *EXPERIMENT_V4.departures[:3],
        "v5 replaces v4: held-out start seeds 100-129 (v4's seeds 0-29 were looked at and are tuning "
        "data) and the car's reaction threshold for the ensemble (CAR_REACT_M, chosen on the tuning "
        "approaches and seeds; the rover and the baselines keep 0.7 m). v4 replaced v3 (one network "
        "per sensor); v3 replaced v2 (chip set-up v1 in test room v1); v2 replaced v1, whose "
        "collided counted wall hits as container hits.",
        *EXPERIMENT_V4.departures[4:],
    ),
)


# ---------------------------------------------------------------------------- v6
#: v6's car rule for its networks trials, on top of v5's CAR_REACT_M and CAR_STEER_GAIN: the
#: centre turn keeps the direction it took at the first step the centre read below the threshold
#: (:class:`~focalnav.systems.proximity.avoid.TurnHold`, candidate D), so a head-on container is
#: turned away from in one direction, as the IR sensor's exact 0.8 / 0.8 tie does; the side
#: networks' few cm of noise had flipped it from step to step. Chosen on the tuning seeds 0-29
#: and 100-129 by the rule written before the candidates ran (docs/proximity.md, fourth pass):
#: container / wall collisions in 60 tuning trials: A (v5's rule) 14 / 26, B (side-tie margin
#: 0.03 m) 0 / 39, C (0.06 m) 0 / 40, D (this) 0 / 32. The rover and every baseline keep the plain rule.
CAR_HOLD_TURN = True
_V6 = {"first_seed": HELDOUT_SEEDS_V6[0], "car_react_m": CAR_REACT_M, "car_steer_gain": CAR_STEER_GAIN,
       "car_hold_turn": CAR_HOLD_TURN}
# quick: 2 trials per vehicle and mode (v5: 3): the new seeds' quick car runs do not end early on
# the container as v5's did (4.1 vs 1.7 s CPU each), so 3 would add quick time; a smoke test either way
PROFILES_V6 = {"quick": {**PROFILES_V4["quick"], **_V6, "trials": 2}, "full": {**PROFILES_V4["full"], **_V6}}
assert PROFILES_V6["full"]["trials"] == len(HELDOUT_SEEDS_V6)


def _trials_v6(profile: str) -> Sequence[Trial]:
    return _trials(profile, PROFILES_V6)


EXPERIMENT = register(Experiment(
    id="proximity-avoidance-v6",
    title=EXPERIMENT_V4.title,
    summary=EXPERIMENT_V4.summary + (" v6: held-out start seeds 200-229; the car reacts to the ensemble's "
                                     "readings with v5's threshold and gains and holds the direction of its "
                                     "centre turn while the centre reads near (CAR_HOLD_TURN), chosen on "
                                     "tuning seeds."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials_v6,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        *EXPERIMENT_V4.departures[:3],
        "v6 replaces v5: held-out start seeds 200-229 (v5's 100-129 and v2-v4's 0-29 were looked at "
        "and are tuning data) and, for the car's networks trials, the centre turn's direction held while "
        "the centre reads below the threshold (CAR_HOLD_TURN: one bit of state; the paper's controller is "
        "state-less, but the networks' side outputs differ by a few cm of noise at a head-on container and "
        "the plain rule's turn flipped sides from step to step) beside v5's threshold and steering gains "
        "(CAR_REACT_M, CAR_STEER_GAIN), all chosen on tuning seeds; the rover and the baselines keep the "
        "plain rule at 0.7 m. v5 replaced v4 (held-out "
        "seeds, the car's threshold and gains); v4 replaced v3 (one network per sensor); v3 replaced v2 "
        "(chip set-up v1 in test room v1); v2 replaced v1, whose collided counted wall hits as "
        "container hits.",
        *EXPERIMENT_V4.departures[4:],
    ),
))
