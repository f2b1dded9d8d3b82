"""``proximity-approach-v2``: do the proximity networks measure distance? (open-loop approaches)

v2 (replaces v1, which ran chip set-up v1 in ``proximity-test-room-v1``, whose textures are
training room B's, with the networks of ``proximity-avoidance-v2``): chip set-up v2
(:data:`~focalnav.systems.proximity.features.FEATURE_SETUPS`), the test room
``proximity-test-room-v2`` (its own walls, floor and light, two boxes), networks trained on the
v2 data set (:data:`~focalnav.experiments.proximity.mn.V2_FULL_SPEC`; a driver that goes near
obstacles more often), and a linear (ridge) read-out beside them.

Three networks (mask 1111, N hidden units, trainbr; left / centre / right) read the features
recorded while the vehicle is moved straight at the container, the walls and a box of the
test room at several headings and speeds
(:func:`focalnav.systems.proximity.approach.approach_courses`, fixed before any result was
seen); no controller is in the loop. Per predictor and side it reports the Spearman
correlation of the output with the true distance (IR rays that see the IR-dark container too)
over the steps with the true distance in 0.1-0.8 m, and the false-alarm rate: the share of
steps with the true distance above 1 m at which the output reads below 0.7 m (the reactive
controller's threshold). Beside the networks, in the same table:

- ``constant``: the training mean of each side (what a network that learnt nothing would
  output): no correlation, and a false alarm at every far step if the mean is below 0.7 m;
- ``nearest-neighbour``: the training target of the nearest training feature vectors
  (standardised 40 features, 5 neighbours averaged): a lookup without any dynamics;
- ``linear``: ridge regression (lambda 10 on standardised features) of the led target on the
  40 features of the same step: a read-out without dynamics or hidden units.

Profiles
--------
- ``quick``: networks N = 4, 10 trainbr epochs on 6 s of v2 data, three approaches at 0.7 m/s
  (under 2 minutes): a smoke test, not a result.
- ``full``: networks N = 12, 40 trainbr epochs on the v2 data set (16 trials, 280 s of
  driving), 12 approaches at 0.7 and 1.2 m/s. Acceptance of issue 24: centre Spearman >= 0.7,
  left/right >= 0.5, false-alarm rate <= 10%.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from focalnav.experiments.proximity.avoidance import (
    ENSEMBLE_NETS,
    avoidance_nets,
    ensemble_avoidance_nets,
)
from focalnav.experiments.proximity.mn import (
    V2_FULL_SPEC,
    V2_QUICK_SPEC,
    _spec_from,
    _spec_params,
    dataset,
)
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.proximity.approach import (
    ALARM_M,
    FAR_M,
    HELDOUT_V3_SCENARIO,
    HELDOUT_V4_SCENARIO,
    SPEARMAN_RANGE_M,
    Approach,
    approach_courses,
    approach_scores,
    drive_approach,
    heldout_courses_v3,
    heldout_courses_v4,
    network_outputs,
)
from focalnav.systems.proximity.data import Dataset, DatasetSpec
from focalnav.systems.proximity.features import feature_setup
from focalnav.systems.proximity.train import SIDES, constant_predictor

SCENARIO = "proximity-test-room-v2"
PREDICTORS = ("networks", "constant", "nearest-neighbour", "linear")
NEIGHBOURS = 5
RIDGE_LAMBDA = 10.0
PROFILES = {
    "quick": {"spec": V2_QUICK_SPEC, "n_hidden": 4, "epochs": 10},
    "full": {"spec": V2_FULL_SPEC, "n_hidden": 12, "epochs": 40},
}


def _trials(profile: str) -> Sequence[Trial]:
    quick = profile == "quick"
    prof = PROFILES["quick" if quick else "full"]
    common = {"n_hidden": prof["n_hidden"], "epochs": prof["epochs"], "scenario": SCENARIO, "quick_courses": quick,
              **_spec_params(prof["spec"])}
    return [Trial(key=p, seed=0, params={"predictor": p, **common}) for p in PREDICTORS]


@functools.lru_cache(maxsize=4)
def approaches(scenario: str, quick: bool, setup: str = "v1", error: int = 0) -> tuple[Approach, ...]:
    """The driven approaches on chip set-up ``setup`` at error level ``error`` (rendered once
    per process)."""
    cfg = feature_setup(setup)
    return tuple(drive_approach(c, scenario=scenario, feature_config=cfg, error=error)
                 for c in approach_courses(scenario, quick=quick))


def nearest_neighbour_outputs(data: Dataset, features: np.ndarray, *, k: int = NEIGHBOURS) -> np.ndarray:
    """(T, 3) m: for each row of ``features`` (T, 40) the mean IR reading (left, centre, right)
    of the ``k`` nearest training steps (features standardised by the training set's mean and
    std; mirrored copies included)."""
    from scipy.spatial import cKDTree

    train = data.augmented().train
    x = np.concatenate([t.features for t in train]).astype(np.float64)
    y = np.concatenate([t.ir for t in train])
    mu, sd = x.mean(axis=0), x.std(axis=0)
    sd[sd == 0] = 1.0
    _, idx = cKDTree((x - mu) / sd).query((np.asarray(features, np.float64) - mu) / sd, k=k)
    return y[idx].mean(axis=1) if k > 1 else y[idx]


def linear_outputs(data: Dataset, features: np.ndarray, *, lead: int = 3, lam: float = RIDGE_LAMBDA) -> np.ndarray:
    """(T, 3) m: ridge regression (``lam`` on features standardised by the training set) of
    each side's IR reading ``lead`` steps ahead on the 40 features of a step, fitted on the
    training set with its mirrored copies; applied to each row of ``features`` (T, 40)."""
    train = data.augmented().train
    x = np.concatenate([t.features[:len(t) - lead] for t in train]).astype(np.float64)
    y = np.concatenate([t.ir[lead:] for t in train])
    mu, sd = x.mean(axis=0), x.std(axis=0)
    sd[sd == 0] = 1.0
    a = (x - mu) / sd
    c = y.mean(axis=0)
    w = np.linalg.solve(a.T @ a + lam * np.eye(a.shape[1]), a.T @ (y - c))
    return ((np.asarray(features, np.float64) - mu) / sd) @ w + c


def _outputs(predictor: str, spec: DatasetSpec, n_hidden: int, epochs: int, runs: Sequence[Approach]) -> list[np.ndarray]:
    if predictor == "networks":
        nets = avoidance_nets(spec, n_hidden, epochs)
        return [network_outputs(nets, a) for a in runs]
    data = dataset(spec)
    if predictor == "constant":
        aug = data.augmented()
        const = np.array([constant_predictor(aug.train, side=s) for s in SIDES])
        return [np.broadcast_to(const, (len(a.timestamps), 3)) for a in runs]
    if predictor == "linear":
        return [linear_outputs(data, a.features) for a in runs]
    return [nearest_neighbour_outputs(data, a.features) for a in runs]


#: The command that reproduces the shipped network set (written into the file).
EXPORT_COMMAND = ("FOCALNAV_CACHE_DIR=cache .venv/bin/python -c \"from focalnav.experiments.proximity.approach "
                  "import export_networks; export_networks('src/focalnav/data/proximity/networks-v2.json', "
                  "overwrite=True)\"")


def export_networks(path, *, overwrite: bool = False):
    """Write the full profile's three networks (mask 1111, N = 12, 40 trainbr epochs on
    :data:`V2_FULL_SPEC`; trained, or loaded from the cache when ``FOCALNAV_CACHE_DIR`` holds
    them) as a checksummed network set (:func:`~focalnav.systems.proximity.networks.save_network_set`)
    with chip set-up v2 and error level 0. Returns the path."""
    from focalnav.systems.proximity.networks import save_network_set

    prof = PROFILES["full"]
    spec = prof["spec"]
    nets = avoidance_nets(spec, prof["n_hidden"], prof["epochs"])
    return save_network_set(nets, path, setup=spec.features, error=spec.error, produced_by=EXPORT_COMMAND,
                            overwrite=overwrite)


def _run(trial: Trial) -> list[Metric]:
    p = trial.params
    predictor = str(p["predictor"])
    spec = _spec_from(p)
    runs = approaches(str(p["scenario"]), bool(p["quick_courses"]), spec.features, spec.error)
    outs = _outputs(predictor, spec, int(p["n_hidden"]), int(p["epochs"]), runs)
    return _score_metrics(runs, outs, predictor, predictor)


def _score_metrics(runs: Sequence[Approach], outs: Sequence[np.ndarray], what: str, predictor: str) -> list[Metric]:
    """Per side: Spearman, false-alarm rate and mean outputs of ``outs`` over ``runs``;
    ``what`` describes the predictor in the Spearman note."""
    lo, hi = SPEARMAN_RANGE_M
    metrics = []
    for side, col in SIDES.items():
        sc = approach_scores(runs, outs, col)
        target = 0.7 if side == "centre" else 0.5
        metrics += [
            Metric(f"{side}_spearman", sc.spearman, "",
                   note=f"{what}: output vs true distance over {sc.n_in_range} steps with {lo}-{hi} m; "
                        f"issue-24 target >= {target} (full profile); NaN: constant output"),
            Metric(f"{side}_false_alarm_rate", sc.false_alarm_rate, "fraction",
                   note=f"{predictor}: output < {ALARM_M} m over {sc.n_far} steps with true distance > {FAR_M} m"),
            Metric(f"{side}_mean_output_in_range", sc.mean_output_in_range, "m"),
            Metric(f"{side}_mean_output_far", sc.mean_output_far, "m"),
        ]
    return metrics


EXPERIMENT = register(Experiment(
    id="proximity-approach-v2",
    title="Proximity networks on straight approaches: does the output follow distance?",
    summary=("Open loop: the vehicle is moved straight at the IR-dark container and the walls of the "
             "test room at several headings and speeds; the networks (mask 1111) read the features. "
             "Per side: Spearman correlation of output and true distance (0.1-0.8 m) and the "
             "false-alarm rate (output < 0.7 m while the true distance > 1 m), beside a constant "
             "predictor (training mean), a nearest-neighbour lookup and a linear read-out. Chip "
             "set-up v2, test room v2, error level 0. The paper gives no such numbers; the quick "
             "profile is a smoke test."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run,
    departures=(
        "Not in the paper: it shows one estimate trace (Fig. 8) and the closed loop; this "
        "experiment measures the estimate against distance directly.",
        "True distance: along each IR sensor's ray to the first surface, the IR-dark container "
        "included (the IR sensors used for training cannot see it).",
        "The quick profile's networks (N = 4, 10 epochs, 6 s of data) are far too weak to "
        "follow distance; only the full profile's numbers mean anything.",
        "The full profile's data set is 16 trials of 12-24 s (280 s of driving), not the "
        "paper's 50 trials of 10-50 s: sized to run on a 2-core machine.",
        "Error level 0 (a noise-free chip): a level-1 step costs ~7x a level-0 one (104 vs "
        "15 ms on an idle core, most of it the noisy 231-candidate egomotion search); the "
        "level-1 data set did not fit the session that produced the shipped networks.",
        "v2 replaces v1 (chip set-up v1, test room v1 with training room B's textures, "
        "networks of proximity-avoidance-v2).",
    ),
))


# ---------------------------------------------------------------------------- v3
#: ``proximity-approach-v3`` (issue 24): the held-out approach set
#: (:func:`~focalnav.systems.proximity.approach.heldout_courses_v3`, committed before any
#: predictor ran on it), and networks averaged over initialisation samples and their mirror
#: twins (:func:`~focalnav.experiments.proximity.avoidance.ensemble_avoidance_nets`), chosen on
#: tuning data only (the held-out training-room trials and v2's approaches). Beside them the v2
#: networks as shipped (``networks-v2``), the constant, the nearest neighbour and the linear
#: read-out, on the same approaches.
PREDICTORS_V3 = ("networks", "networks-v2", "constant", "nearest-neighbour", "linear")
PROFILES_V3 = {"quick": {"spec": V2_QUICK_SPEC, **ENSEMBLE_NETS["quick"]},
               "full": {"spec": V2_FULL_SPEC, **ENSEMBLE_NETS["full"]}}


#: Held-out approach sets by trial-parameter name: (scenario, course function).
HELDOUT_COURSES = {"heldout-v3": (HELDOUT_V3_SCENARIO, heldout_courses_v3),
                   "heldout-v4": (HELDOUT_V4_SCENARIO, heldout_courses_v4)}


def _trials_v3(profile: str, courses: str = "heldout-v3") -> Sequence[Trial]:
    quick = profile == "quick"
    prof = PROFILES_V3["quick" if quick else "full"]
    common = {"n_hidden": prof["n_hidden"], "epochs": prof["epochs"], "samples": prof["samples"],
              "mirrored": prof["mirrored"], "courses": courses, "quick_courses": quick,
              **_spec_params(prof["spec"])}
    return [Trial(key=p, seed=0, params={"predictor": p, **common}) for p in PREDICTORS_V3]


@functools.lru_cache(maxsize=4)
def heldout_approaches(courses: str, quick: bool, setup: str = "v2", error: int = 0) -> tuple[Approach, ...]:
    """The held-out approaches ``courses`` (a key of :data:`HELDOUT_COURSES`) on chip set-up
    ``setup`` (rendered once per process)."""
    scenario, course_fn = HELDOUT_COURSES[courses]
    cfg = feature_setup(setup)
    return tuple(drive_approach(c, scenario=scenario, feature_config=cfg, error=error) for c in course_fn(quick=quick))


def heldout_approaches_v3(quick: bool, setup: str = "v2", error: int = 0) -> tuple[Approach, ...]:
    """The held-out approaches of v3 on chip set-up ``setup`` (rendered once per process)."""
    return heldout_approaches("heldout-v3", quick, setup, error)


def _run_v3(trial: Trial) -> list[Metric]:
    from focalnav.systems.proximity.networks import default_network_set_path, load_network_set

    p = trial.params
    predictor = str(p["predictor"])
    spec = _spec_from(p)
    courses = str(p.get("courses", "heldout-v3"))
    if courses == "heldout-v3":  # through the v3 name, which tests replace
        runs = heldout_approaches_v3(bool(p["quick_courses"]), spec.features, spec.error)
    else:
        runs = heldout_approaches(courses, bool(p["quick_courses"]), spec.features, spec.error)
    if predictor == "networks":
        nets = ensemble_avoidance_nets(spec, int(p["n_hidden"]), int(p["epochs"]), int(p["samples"]),
                                       bool(p["mirrored"]))
        outs = [network_outputs(nets, a) for a in runs]
        what = (f"networks: mean of {len(nets[0].members)} (N = {p['n_hidden']}, samples 0-{int(p['samples']) - 1}"
                f"{', with mirror twins' if p['mirrored'] else ''})")
    elif predictor == "networks-v2":
        shipped = load_network_set(default_network_set_path().with_name("networks-v2.json"))  # not the default
        outs = [network_outputs(shipped.networks, a) for a in runs]
        what = "networks-v2: the shipped networks-v2.json (N = 12, sample 0, as in proximity-approach-v2)"
    else:
        outs = _outputs(predictor, spec, 0, 0, runs)
        what = predictor
    return _score_metrics(runs, outs, what, predictor)


#: v3 is no longer registered (replaced by v4, whose held-out set is new; v3's courses were
#: looked at): kept as an object so its trials can still be run by hand.
EXPERIMENT_V3 = Experiment(
    id="proximity-approach-v3",
    title="Proximity networks on held-out straight approaches: does the output follow distance?",
    summary=("Open loop on a held-out approach set (fixed before any predictor ran on it): the vehicle "
             "is moved straight at or past the IR-dark container, at two walls and a box of test room "
             "v2 at headings and speeds that proximity-approach-v2 did not use. Per side: Spearman "
             "correlation of output and true distance (0.1-0.8 m) and the false-alarm rate (output < "
             "0.7 m while the true distance > 1 m), for the networks (mean over initialisation samples "
             "and mirror twins), the shipped v2 networks, a constant, a nearest-neighbour lookup and a "
             "linear read-out. Chip set-up v2, error level 0; the quick profile is a smoke test."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials_v3,
    run_trial=_run_v3,
    departures=(
        "Not in the paper: it shows one estimate trace (Fig. 8) and the closed loop; this "
        "experiment measures the estimate against distance directly.",
        "The networks are averaged over initialisation samples and their mirror twins (the "
        "paper runs one network per sensor): one network of 166 s of training driving overfits, "
        "and which initialisation gives a good one is down to the draw.",
        "The quick profile's networks (N = 4, 10 epochs, 6 s of data, one sample) are far too "
        "weak to follow distance; only the full profile's numbers mean anything.",
        "v3 adds the held-out courses; v2's courses were looked at while the v3 networks were "
        "chosen, so they are tuning data now.",
    ),
)


# ---------------------------------------------------------------------------- v4
def _trials_v4(profile: str) -> Sequence[Trial]:
    return _trials_v3(profile, "heldout-v4")


EXPERIMENT_V4 = register(Experiment(
    id="proximity-approach-v4",
    title="Proximity networks on a second held-out set of straight approaches",
    summary=("Open loop on a new held-out approach set (heldout_courses_v4, fixed before any predictor "
             "ran on it; v3's held-out courses were looked at and are tuning data now): the vehicle is "
             "moved straight at the IR-dark container (also its far face), across its front, at two "
             "walls and a box of test room v2 at headings and speeds no earlier version used. Per side: "
             "Spearman correlation of output and true distance (0.1-0.8 m) and the false-alarm rate "
             "(output < 0.7 m while the true distance > 1 m), for the networks (mean over initialisation "
             "samples and mirror twins), the shipped v2 networks, a constant, a nearest-neighbour lookup "
             "and a linear read-out. Chip set-up v2, error level 0; the quick profile is a smoke test."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials_v4,
    run_trial=_run_v3,
    departures=(
        "Not in the paper: it shows one estimate trace (Fig. 8) and the closed loop; this "
        "experiment measures the estimate against distance directly.",
        "The networks are averaged over initialisation samples and their mirror twins (the "
        "paper runs one network per sensor): one network of 166 s of training driving overfits.",
        "The quick profile's networks (N = 4, 10 epochs, 6 s of data, one sample) are far too "
        "weak to follow distance; only the full profile's numbers mean anything.",
        "v4 replaces v3 (same predictors, v3's held-out courses; looked at, so tuning data now).",
    ),
))


#: The command that reproduces the v3 network set (written into the file).
EXPORT_COMMAND_V3 = ("FOCALNAV_CACHE_DIR=cache .venv/bin/python -c \"from focalnav.experiments.proximity.approach "
                     "import export_networks_v3; export_networks_v3('src/focalnav/data/proximity/networks-v3.json', "
                     "overwrite=True)\"")


def export_networks_v3(path, *, overwrite: bool = False):
    """Write the full profile's v3 networks (per sensor the mean of :data:`ENSEMBLE_NETS`
    ``["full"]``'s networks on :data:`V2_FULL_SPEC`; trained, or loaded from the cache when
    ``FOCALNAV_CACHE_DIR`` holds them) as a version-2 network set with chip set-up v2 and
    error level 0. Returns the path."""
    from focalnav.systems.proximity.networks import save_network_set

    prof = PROFILES_V3["full"]
    spec = prof["spec"]
    nets = ensemble_avoidance_nets(spec, prof["n_hidden"], prof["epochs"], prof["samples"], prof["mirrored"])
    return save_network_set(nets, path, setup=spec.features, error=spec.error, produced_by=EXPORT_COMMAND_V3,
                            overwrite=overwrite)
