"""``proximity-mn-study-v3``: the proximity paper's M-N study (III-B, Fig. 7 and 8).

v3 (replaces v2): chip set-up v2 and the v2 data set (:data:`V2_FULL_SPEC`, a driver that goes
near obstacles more often), a full profile sized for a 2-core machine. v2 had added, beside
every network's test MSE, the constant predictor's (the training set's mean target for that
side, the baseline a network that learnt nothing scores) and the in-range MSE of both (pooled
over the test steps whose true distance is below 0.8 m, where an obstacle is within the IR
range: the targets sit at the 0.8 m maximum most of the time, so the plain MSE rewards
predicting "far").

Each trial trains one proximity network (:func:`focalnav.systems.proximity.train.train_proximity_nets`):
feature mask M (which of parallax, band-pass, static corners, dynamic corners feed the
network), N hidden units, a network-initialisation sample and a side (left or right IR
sensor), on the training trials of the collected data set plus their mirrored copies, with the
3-step phase lead; it reports the mean test MSE (m^2) over the (mirrored-augmented) test
sequences, the train MSE, epochs and training time.

The data set is collected once per process (cached by its :class:`DatasetSpec`, in a
temporary folder).

Profiles
--------
- ``quick``: 4 trials of 3 s (2 train, 2 test; :data:`V2_QUICK_SPEC`), masks 1000, 0100,
  0010, 0001, 1111, N in {4, 12}, 1 sample, left network, trainbr 30 epochs (10 trainings).
  A smoke test: too little data to rank the masks.
- ``full``: the v2 data set (16 trials of 12-24 s, 10 train / 6 test), masks 1111 and 1000,
  N = 12, left and right, 1 sample, trainbr 40 epochs (4 trainings; the 1111 networks are
  those of ``proximity-approach-v2``). The paper's design (:data:`PAPER_DESIGN`: all 15
  masks, N = 4..16, 3 samples, 1000 epochs, 630 trainings on 50 trials of 10-50 s) would take
  days on one core.
"""

from __future__ import annotations

import dataclasses
import functools
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.core.cache import cache_entry
from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.proximity.data import Dataset, DatasetSpec, collect_dataset
from focalnav.systems.proximity.driver import DriverConfig
from focalnav.systems.proximity.train import (
    ALL_MASKS,
    TrainedProximityNet,
    constant_predictor,
    error_summary,
    load_trained_net,
    network_predictions,
    predict,
    save_trained_net,
    train_proximity_nets,
)

QUICK_SPEC = DatasetSpec(n_trials=6, n_train=3, min_duration_s=4.0, max_duration_s=6.0)
FULL_SPEC = DatasetSpec()
#: The driver of the v2 data sets: goals beside obstacles 80% of the time (default 50%), so
#: more steps fall within the IR range (measured on driver-only runs, seeds 101-103 of both
#: training rooms: 19/16/16% of steps in range left/centre/right vs 15/13/12%).
V2_DRIVER = DriverConfig(near_goal_p=0.8)
#: Data sets on chip set-up v2 (issue 24), error level 0. The "full" one is sized for a 2-core
#: machine (16 trials of 12-24 s, 280 s of driving, 10 train / 6 test; the paper's 50 trials
#: of 10-50 s would take hours here); seed 24 was fixed before any of it was collected.
V2_QUICK_SPEC = DatasetSpec(n_trials=4, n_train=2, min_duration_s=3.0, max_duration_s=3.0, features="v2",
                            driver=V2_DRIVER, seed=24)
V2_FULL_SPEC = DatasetSpec(n_trials=16, n_train=10, min_duration_s=12.0, max_duration_s=24.0, features="v2",
                           driver=V2_DRIVER, seed=24)
#: v3 (chip set-up v2). ``full`` is sized for a 2-core machine: the mask using all four
#: feature types and parallax alone (the pair of the paper's Fig. 8) at N = 12, left and right,
#: 40 trainbr epochs; the paper's 15 masks x 7 sizes x 3 samples (630 trainings) are days here.
PROFILES = {
    "quick": {"spec": V2_QUICK_SPEC, "masks": ("1000", "0100", "0010", "0001", "1111"), "hidden": (4, 12),
              "samples": 1, "sides": ("left",), "epochs": 30, "trainer": "trainbr"},
    "full": {"spec": V2_FULL_SPEC, "masks": ("1111", "1000"), "hidden": (12,), "samples": 1,
             "sides": ("left", "right"), "epochs": 40, "trainer": "trainbr"},
}
#: The paper's full design on the v1 data set (not run here; for a machine with the time).
PAPER_DESIGN = {"spec": FULL_SPEC, "masks": ALL_MASKS, "hidden": tuple(range(4, 17, 2)), "samples": 3,
                "sides": ("left", "right"), "epochs": 1000, "trainer": "trainbr"}


#: Bumped when the collected data would change for the same spec (driver, renderer, features).
DATASET_CACHE_VERSION = "proximity-dataset-1"


@functools.lru_cache(maxsize=4)
def dataset(spec: DatasetSpec) -> Dataset:
    """The data set of ``spec``, collected once per process: into the on-disk cache when one
    is set (:mod:`focalnav.core.cache`; collection resumes there trial by trial), else into a
    temporary folder."""
    entry = cache_entry("proximity-dataset", {"version": DATASET_CACHE_VERSION, "spec": spec.to_json()})
    if entry is not None:
        return collect_dataset(spec, entry / "data")
    with tempfile.TemporaryDirectory(prefix="proximity-mn-") as tmp:
        return collect_dataset(spec, Path(tmp))


def _spec_params(spec: DatasetSpec) -> dict:
    """Trial params naming ``spec``; the chip set-up, error level and driver appear only where
    they differ from the first data set's, so earlier experiments keep their params."""
    d = {"n_trials": spec.n_trials, "n_train": spec.n_train, "min_duration_s": spec.min_duration_s,
         "max_duration_s": spec.max_duration_s, "data_seed": spec.seed}
    if spec.features != "v1":
        d["features"] = spec.features
    if spec.error:
        d["error"] = spec.error
    if spec.driver is not None:  # the driver's fields that differ from the defaults
        default = DriverConfig()
        d["driver"] = {f.name: getattr(spec.driver, f.name) for f in dataclasses.fields(DriverConfig)
                       if getattr(spec.driver, f.name) != getattr(default, f.name)}
    if spec.scenarios != DatasetSpec().scenarios:
        d["data_scenarios"] = list(spec.scenarios)
    return d


def _spec_from(params) -> DatasetSpec:
    driver = None
    if "driver" in params:
        driver = DriverConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in dict(params["driver"]).items()})
    return DatasetSpec(n_trials=int(params["n_trials"]), n_train=int(params["n_train"]),
                       min_duration_s=float(params["min_duration_s"]), max_duration_s=float(params["max_duration_s"]),
                       seed=int(params.get("data_seed", 0)), features=str(params.get("features", "v1")),
                       error=int(params.get("error", 0)), driver=driver,
                       **({"scenarios": tuple(params["data_scenarios"])} if "data_scenarios" in params else {}))


def _trials(profile: str) -> Sequence[Trial]:
    prof = PROFILES["quick" if profile == "quick" else "full"]
    out = []
    for side in prof["sides"]:
        for mask in prof["masks"]:
            for n in prof["hidden"]:
                for sample in range(prof["samples"]):
                    out.append(Trial(key=f"{side}-M{mask}-N{n:02d}-s{sample}",
                                     params={"mask": mask, "n_hidden": n, "sample": sample, "side": side,
                                             "epochs": prof["epochs"], "trainer": prof["trainer"],
                                             **_spec_params(prof["spec"])},
                                     seed=sample))
    return out


#: Bumped when training would give another network for the same arguments.
TRAINING_CACHE_VERSION = "proximity-training-1"


def trained_net_entry(spec: DatasetSpec, mask: str, n_hidden: int, sample: int, side: str, epochs: int,
                      trainer: str) -> Path | None:
    """The cache folder of one training (None when the cache is off); its ``net.json`` is
    the trained network once it exists."""
    key = {"version": TRAINING_CACHE_VERSION, "data": DATASET_CACHE_VERSION, "spec": spec.to_json(),
           "mask": mask, "n_hidden": n_hidden, "sample": sample, "side": side, "epochs": epochs,
           "trainer": trainer}
    return cache_entry("proximity-net", key)


@functools.lru_cache(maxsize=64)
def trained_net(spec: DatasetSpec, mask: str, n_hidden: int, sample: int, side: str, epochs: int,
                trainer: str) -> TrainedProximityNet:
    """One trained proximity network, trained once per process; with the on-disk cache set
    (:mod:`focalnav.core.cache`) a network trained before (in an interrupted run, or by
    another experiment) is loaded instead of retrained."""
    entry = trained_net_entry(spec, mask, n_hidden, sample, side, epochs, trainer)
    if entry is not None and (entry / "net.json").exists():
        return load_trained_net(entry / "net.json")
    model = train_proximity_nets(dataset(spec), mask=mask, n_hidden=n_hidden, sample=sample, side=side,
                                 epochs=epochs, trainer=trainer)
    if entry is not None:
        save_trained_net(model, entry / "net.json")
    return model



def _key(p) -> tuple:
    return (_spec_from(p), str(p["mask"]), int(p["n_hidden"]), int(p["sample"]), str(p["side"]),
            int(p["epochs"]), str(p["trainer"]))


#: True distance (m) below which a test step counts as in range (the IR sensor's 0.8 m).
IN_RANGE_M = 0.8


def baseline_errors(model: TrainedProximityNet, data: Dataset) -> dict[str, float]:
    """The network's and the constant predictor's errors on ``data.augmented().test``:
    ``test_mse``, ``in_range_test_mse``, ``constant_test_mse``, ``constant_in_range_mse``,
    ``constant`` (m, the training mean) and ``in_range_fraction``."""
    aug = data.augmented()
    const = constant_predictor(aug.train, side=model.side, lead=model.lead)
    kw = {"side": model.side, "lead": model.lead, "in_range_m": IN_RANGE_M}
    net = error_summary(network_predictions(model, aug.test), aug.test, **kw)
    flat = error_summary([np.full(len(t) - model.lead, const) for t in aug.test], aug.test, **kw)
    return {"test_mse": net.mean_mse, "in_range_test_mse": net.in_range_mse, "constant_test_mse": flat.mean_mse,
            "constant_in_range_mse": flat.in_range_mse, "constant": const, "in_range_fraction": net.in_range_fraction}


def _run_trial(trial: Trial) -> list[Metric]:
    m = trained_net(*_key(trial.params))
    e = baseline_errors(m, dataset(_spec_from(trial.params)))
    return [
        Metric("test_mse", m.mean_test_mse, "m^2", note="mean over the test sequences (with mirrored copies)"),
        Metric("constant_test_mse", e["constant_test_mse"], "m^2",
               note=f"baseline: constant {e['constant']:.3f} m (the training mean), same sequences"),
        Metric("test_mse_vs_constant", m.mean_test_mse / e["constant_test_mse"], "ratio",
               note="network / constant predictor; < 1 = better than predicting the mean"),
        Metric("in_range_test_mse", e["in_range_test_mse"], "m^2",
               note=f"pooled over the test steps with true distance < {IN_RANGE_M} m"),
        Metric("constant_in_range_mse", e["constant_in_range_mse"], "m^2",
               note="baseline: the constant predictor on the same in-range steps"),
        Metric("in_range_fraction", e["in_range_fraction"], "fraction",
               note=f"test steps with true distance < {IN_RANGE_M} m"),
        Metric("test_mse_std", float(np.std(m.test_mse)), "m^2", note="std over the test sequences"),
        Metric("train_mse", m.train_mse, "m^2"),
        Metric("epochs", float(m.epochs), "epochs"),
        Metric("train_time", m.train_s, "s", note="one core"),
    ]


def _figures(rows, out_dir: Path) -> list[Path]:
    test = [r for r in rows if r.metric == "test_mse"]
    if not test:
        return []
    masks = sorted({r.params["mask"] for r in test}, key=lambda s: (-s.count("1"), s))
    hidden = sorted({int(r.params["n_hidden"]) for r in test})
    fig = new_figure(8.0, 3.6)
    ax = fig.add_subplot()
    width = 0.8 / len(hidden)
    for j, n in enumerate(hidden):
        vals = [[r.value for r in test if r.params["mask"] == mk and int(r.params["n_hidden"]) == n] for mk in masks]
        mean = [float(np.mean(v)) if v else np.nan for v in vals]
        # an error bar needs two samples at least; one sample gets none rather than a zero bar
        std = [float(np.std(v, ddof=1)) if len(v) > 1 else np.nan for v in vals]
        x_bars = np.arange(len(masks)) + (j - (len(hidden) - 1) / 2) * width
        ax.bar(x_bars, mean, width, yerr=None if np.isnan(std).all() else std, label=f"N = {n}", capsize=2)
    ax.set_xticks(np.arange(len(masks)), masks, fontsize=7, rotation=90)
    ax.set_xlabel("feature mask M (parallax, band-pass, static, dynamic corners)")
    const = [r.value for r in rows if r.metric == "constant_test_mse"]
    if const:
        ax.axhline(float(np.mean(const)), color="k", ls="--", lw=1, label="constant predictor")
    ax.set_ylabel("test MSE (m$^2$)")
    ax.legend(fontsize=7, ncols=min(len(hidden), 4))
    ax.set_title("proximity networks: test MSE per mask (cf. paper Fig. 7)")
    samples = max(len([r for r in test if r.params["mask"] == mk and int(r.params["n_hidden"]) == n])
                  for mk in masks for n in hidden)
    spread = ("bars are the mean over samples, error bars their standard deviation" if samples > 1
              else "one trained network per bar (this profile), so no error bars")
    paths = [save_png(fig, out_dir / "proximity-mn-fig7.png", caption=(
        "Test mean squared error of the distance estimate for each feature mask M (which of the four "
        "feature types the network sees: parallax, band-pass, static corners, dynamic corners) and "
        f"hidden-unit count N; {spread}. Lower is better; the dashed line is the constant predictor "
        "(the training mean), which a useful network must beat."))]
    # Fig. 8: sensor vs network for M = 1000 and 1111 at N = 12 (or what the profile has)
    n_pick = 12 if 12 in hidden else hidden[-1]
    picks = []
    for mk in ("1000", "1111"):
        cand = [r for r in test if r.params["mask"] == mk and int(r.params["n_hidden"]) == n_pick]
        if not cand:
            cand = [r for r in test if int(r.params["n_hidden"]) == n_pick and r.params["mask"] not in
                    [c.params["mask"] for c in picks]][:1]
        if cand:
            picks.append(min(cand, key=lambda r: (r.params["side"] != "left", int(r.params["sample"]))))
    fig = new_figure(8.0, 3.6)
    ax = fig.add_subplot()
    for k, r in enumerate(picks):
        model = trained_net(*_key(r.params))  # cached in the process that ran the trials; else retrained
        seq = dataset(_spec_from(r.params)).test[0]
        t, sensor, est = predict(model, seq)
        if k == 0:
            ax.plot(t, sensor, color="k", lw=1.2, label=f"IR sensor ({model.side})")
        ax.plot(t, est, lw=1.0, label=f"network M = {model.mask}, N = {model.n_hidden}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance (m)")
    ax.legend(fontsize=7)
    ax.set_title("proximity estimate on a test sequence (cf. paper Fig. 8)")
    paths.append(save_png(fig, out_dir / "proximity-mn-fig8.png", caption=(
        "One held-out test sequence: the simulated IR sensor's distance (black) and the estimates of "
        "networks trained with two feature masks, over time. A good network tracks the black line, "
        "including the dips when an obstacle comes close.")))
    return paths


EXPERIMENT = register(Experiment(
    id="proximity-mn-study-v3",
    title="Proximity networks: feature mask M x hidden units N (paper III-B, Fig. 7/8)",
    summary=("Trains layer-recurrent proximity networks (trainbr, 3-step phase lead, mirrored "
             "augmentation) on the collected proximity data set for each feature mask M and "
             "hidden size N and reports the test MSE (m^2) beside the constant predictor's "
             "(training mean) and the in-range MSE (true distance < 0.8 m). The paper found the mask using all "
             "four feature types (M = 1111) better than any single-feature mask, and larger N "
             "did not help (it gives no MSE numbers in the text, so no paper values here). Our "
             "ranking depends on the profile: the quick profile's tiny data set and few epochs "
             "are a smoke test, not a replication; read the full profile's results for ours."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "Data come from the simulated rooms and the scripted driver on chip set-up v2 "
        "(V2_FULL_SPEC), not the paper's recorded drives; 16 trials, not 50.",
        "The quick profile uses 4 trials of 3 s, 5 masks, N in {4, 12}, 1 sample, the left "
        "network and 30 trainbr epochs; the full profile trains 2 masks x N = 12 x 2 sides for 40 "
        "epochs, not the paper's 15 x 7 x 3 grid.",
        "Test MSE is averaged over the test sequences and their mirrored copies.",
        "v3 replaces v2 (chip set-up v1, the v1 data set and driver); v2 had added the "
        "constant-predictor and in-range MSEs to v1.",
        "Fig. 8 is redrawn by retraining the chosen networks when the figures are made in "
        "another process than the trials (deterministic, so the same networks).",
    ),
))
