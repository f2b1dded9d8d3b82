"""``vofail-prediction-v2``: predict good or poor VO tracking from distant image patches (the
VO-failure paper's Sec. IV, Table I, Figs. 7-8): the ResNeXt-style CNN against a majority-class
baseline and texture statistics + logistic regression, on places never seen in training.

One trial builds the ``vofail-dataset-v2`` patches of one or more drives, splits them by whole
road blocks (10 m; the same blocks for every seed, so no place leaks), trains the CNN on (a
seeded subset of) the training patches, validates each epoch, and reports test accuracy,
balanced accuracy, ROC AUC and the confusion matrix of all three classifiers. The labels are
vofail-dataset-v2's local ones (VO error over the 5 m driven while the place was 2.5-7.5 m
ahead < 0.5 m); trial
``cnn-paper-label`` (full profile) trains on the paper's label (error since restart < 1 m)
instead, for comparison. The figures step writes the trained CNN as an NPZ model file
(``vofail-prediction-<trial>-model.npz``, no pickle) for ``focalnav vofail predict``.

Profiles
--------
- ``quick``: the first 120 m at seed 0 (a smoke test: few places, 5 m blocks, 2 m guard); 1500
  training patches, 6 epochs at lr 1e-3 (the paper's 1e-4 learns too little in 6 epochs).
- ``full``: the whole 400 m route at seeds 0, 1, 2 (10 m blocks, 5 m guard); 20,000 training
  patches, 12 epochs at the paper's lr 1e-4; ``cnn-paper-label``: 10,000 patches, 6 epochs.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.experiments.registry import (
    Experiment,
    Metric,
    Trial,
    TrialSkipped,
    install_hint,
    register,
)

PROFILES = {
    "quick": {"distance_m": 120.0, "seeds": [0], "n_train": 1500, "n_eval": 1500, "epochs": 6, "lr": 1e-3,
              "label": "local", "block_m": 5.0, "guard_m": 2.0},
    "full": {"distance_m": 400.0, "seeds": [0, 1, 2], "n_train": 20000, "n_eval": 10000, "epochs": 12, "lr": 1e-4,
             "label": "local", "block_m": 10.0, "guard_m": 5.0},
}
PAPER_TEST_ACCURACY = 0.86
LABELS = ("local", "since-restart")


def _trials(profile: str) -> Sequence[Trial]:
    p = PROFILES["quick" if profile == "quick" else "full"]
    trials = [Trial(key="cnn", seed=0, params={**p, "profile": "quick" if profile == "quick" else "full"})]
    if profile != "quick":
        trials.append(Trial(key="cnn-paper-label", seed=0,
                            params={**p, "profile": "full", "label": "since-restart", "n_train": 10000, "epochs": 6}))
    return trials


def _subset(idx: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return np.sort(rng.choice(idx, n, replace=False)) if len(idx) > n else idx


@functools.lru_cache(maxsize=2)
def run_prediction(distance_m: float, seeds: tuple[int, ...], n_train: int, n_eval: int, epochs: int,
                   lr: float, seed: int, label: str = "local", block_m: float = 10.0, guard_m: float = 5.0):
    """(patches x, labels y, (train, val, test) indices, trained CNN, {name: p_good on test},
    {cnn.train, cnn.val: p_good}) (cached). ``label``: ``local`` (vofail-dataset-v2's) or
    ``since-restart`` (the paper's: error since the last restart < 1 m)."""
    from focalnav.experiments.vofail.dataset import run_dataset
    from focalnav.learn import vofail_cnn as vc
    from focalnav.systems.vofail.patches import split_by_place

    if label not in LABELS:
        raise InputError(f"label must be one of {LABELS}, got {label!r}")
    xs, ys, ss, rs = [], [], [], []
    for s in seeds:
        cfg, _log, run, _local, ps, _splits = run_dataset(distance_m, s)
        xs.append(ps.patches)
        ys.append(ps.good if label == "local" else run.restarts.errors_m[ps.target_frame] < cfg.good_m)
        ss.append(ps.target_path_m)
        rs.append(np.array(ps.region))
    x, y, s_m, region = np.concatenate(xs), np.concatenate(ys), np.concatenate(ss), np.concatenate(rs)
    # the same blocks for every seed (the layout is shared), dealt per region, guarded
    tr, va, te = split_by_place(s_m, block_m=block_m, rng=0, strata=region, guard_m=guard_m)
    if min(len(tr), len(va), len(te)) == 0 or y[tr].all() or not y[tr].any():
        raise InputError(f"a {distance_m:g} m drive gives too few places for train/val/test splits with both "
                         f"labels in training ({len(tr)}/{len(va)}/{len(te)} patches); drive farther")
    rng = np.random.default_rng(seed)
    tr, va, te = _subset(tr, n_train, rng), _subset(va, n_eval, rng), _subset(te, n_eval, rng)
    logit = vc.fit_logistic(vc.texture_features(x[tr]), y[tr])
    preds = {"logistic": logit.predict_proba(vc.texture_features(x[te])),
             "majority": vc.majority_predict(y[tr], len(te)).astype(float)}
    extra: dict[str, np.ndarray] = {}
    model = None
    if have_torch():  # without PyTorch (an extra) the baselines still run; the CNN rows say why not
        ccfg = vc.CNNConfig(width=16, cardinality=4, blocks=2, epochs=epochs, lr=lr, seed=seed)  # CPU-sized
        model = vc.train_cnn(x[tr], y[tr], x[va], y[va], ccfg)
        preds["cnn"] = model.predict_proba(x[te])
        extra = {"cnn.train": model.predict_proba(x[tr]), "cnn.val": model.predict_proba(x[va])}
    extra["region"] = region
    return x, y, (tr, va, te), model, preds, extra


def have_torch() -> bool:
    """Whether PyTorch (``pip install 'focalnav[torch]'``) is importable."""
    import importlib.util

    return importlib.util.find_spec("torch") is not None


NO_TORCH = "not run: PyTorch is not installed; " + install_hint("torch")


def _key(trial: Trial) -> tuple:
    p = trial.params
    return (float(p["distance_m"]), tuple(int(s) for s in p["seeds"]), int(p["n_train"]), int(p["n_eval"]),
            int(p["epochs"]), float(p["lr"]), int(trial.seed), str(p.get("label", "local")),
            float(p.get("block_m", 10.0)), float(p.get("guard_m", 5.0)))


def _run_trial(trial: Trial) -> list[Metric]:
    from focalnav.learn.vofail_cnn import classification_metrics

    _x, y, (tr, va, te), model, preds, extra = run_prediction(*_key(trial))
    p = trial.params
    out = [Metric("patches.train", float(len(tr)), "",
                  note=f"place-disjoint {p.get('block_m', 10.0):g} m blocks dealt by region, "
                       f"{p.get('guard_m', 5.0):g} m guard (subset)"),
           Metric("patches.val", float(len(va)), ""), Metric("patches.test", float(len(te)), ""),
           Metric("test.good_fraction", float(y[te].mean()), "", note="label balance of the test places")]
    if model is None:
        nan = float("nan")
        out += [Metric("cnn.test.accuracy", nan, "", PAPER_TEST_ACCURACY, NO_TORCH, better="higher",
                       headline="CNN test accuracy on unseen places (paper: 86 %)"),
                Metric("cnn.test.balanced_accuracy", nan, "", note=NO_TORCH),
                Metric("cnn.test.roc_auc", nan, "", note=NO_TORCH)]
    for name in ("cnn", "logistic", "majority"):
        if name not in preds:
            continue
        m = classification_metrics(y[te], preds[name])
        paper = PAPER_TEST_ACCURACY if name == "cnn" else None
        out += [Metric(f"{name}.test.accuracy", m["accuracy"], "", paper, "paper: 86 % test accuracy (CNN)",
                       better="higher" if paper is not None else "",
                       headline="CNN test accuracy on unseen places (paper: 86 %)" if paper is not None else ""),
                Metric(f"{name}.test.balanced_accuracy", m["balanced_accuracy"], ""),
                Metric(f"{name}.test.roc_auc", m["roc_auc"], "")]
        if name == "cnn":
            out += [Metric(f"cnn.test.{k}", float(m[k]), "", note="confusion matrix, positive = good")
                    for k in ("tp", "fn", "fp", "tn")]
    region = extra["region"][te]
    for g in sorted(set(region.tolist())):
        m = region == g
        key = str(g).replace(" ", "_")
        out += [Metric(f"region.{key}.test_patches", float(m.sum()), ""),
                Metric(f"region.{key}.test_good_fraction", float(y[te][m].mean()), "")]
        for name in ("cnn", "logistic"):
            if name in preds:
                out.append(Metric(f"region.{key}.{name}.accuracy", float(((preds[name][m] >= 0.5) == y[te][m]).mean()),
                                  "", note="test accuracy on this region's places"))
    if model is None:  # the baselines ran; the CNN is skipped, not failed
        raise TrialSkipped(install_hint("torch") + " to train the CNN", out)
    for split, idx in (("train", tr), ("val", va)):
        out.append(Metric(f"cnn.{split}.accuracy", classification_metrics(y[idx], extra[f"cnn.{split}"])["accuracy"], ""))
    out.append(Metric("cnn.final_train_loss", model.train_loss[-1], "", note="label-smoothed cross-entropy"))
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    trials = {(r.trial_key, r.seed): r.params for r in rows if r.metric == "patches.train"}
    out: list[Path] = []
    for (key, seed), params in sorted(trials.items()):
        x, y, (_tr, _va, te), model, preds, _extra = run_prediction(*_key(Trial(key=key, params=params, seed=seed)))
        if model is None:  # no PyTorch: no CNN to draw
            continue
        fig = new_figure(5.0, 3.2)
        ax = fig.add_subplot(1, 1, 1)
        ep = np.arange(1, len(model.train_loss) + 1)
        ax.plot(ep, model.train_loss, label="train loss")
        ax.plot(ep, model.val_accuracy, label="validation accuracy")
        ax.set_xlabel("epoch")
        ax.set_ylabel("loss (cross-entropy) / accuracy (fraction)")
        ax.legend(fontsize=7)
        ax.set_title("CNN training curve (Fig. 7 analogue)", fontsize=8)
        out.append(save_png(fig, out_dir / f"vofail-prediction-{key}-training.png", caption=(
            "The failure-prediction CNN's training (cf. paper Fig. 7): training loss per epoch and the "
            "accuracy on the validation patches; the validation accuracy should rise and level off "
            "above the majority-class rate given in the table.")))
        p = preds["cnn"]
        order = np.argsort(p)
        fig = new_figure(8.0, 3.2)
        for j, (title, pick) in enumerate((("predicted poor", order[:4]), ("predicted good", order[::-1][:4]))):
            for i, k in enumerate(pick):
                ax = fig.add_subplot(4, 2, 2 * i + j + 1)
                ax.imshow(x[te[k]], cmap="gray", vmin=0, vmax=255)
                ax.set_axis_off()
                ax.set_title(f"{title} p={p[k]:.2f} label={'good' if y[te[k]] else 'poor'}", fontsize=6)
        out.append(save_png(fig, out_dir / f"vofail-prediction-{key}-examples.png", caption=(
            "Test patches the CNN is surest about (cf. paper Fig. 8): left column the four with the "
            "lowest predicted probability of good VO, right column the four with the highest; each "
            "title gives the prediction p and the patch's label from the later VO error.")))
        # the file records what the model was trained on, for focalnav vofail predict's warnings
        from focalnav.experiments.vofail.dataset import run_dataset
        from focalnav.systems.vofail.patches import training_info

        cfg, log = run_dataset(float(params["distance_m"]), int(params["seeds"][0]))[:2]
        info = training_info(log, x[_tr], str(params.get("label", "local")), cfg,
                             profile=str(params.get("profile", "unknown")))
        model.with_info(info).save(out_dir / f"vofail-prediction-{key}-model.npz")
    return out


EXPERIMENT = register(Experiment(
    id="vofail-prediction-v2",
    title="Predicting VO failure from distant patches: ResNeXt-style CNN vs baselines (VO-failure paper Sec. IV, Figs. 7-8)",
    summary=("Patches of vofail-dataset-v2 (later vehicle positions back-projected into earlier images, "
             "labelled good when the stereo VO error over the 5 m driven while the place was 2.5-7.5 m ahead "
             "was below 0.5 m) "
             "train a small ResNeXt-style "
             "CNN (grouped convolutions, global average pooling, dropout, label smoothing 0.1, Adam with "
             "weight decay 1e-4, noisy minority oversampling). It is compared with the majority class and "
             "texture statistics + logistic regression on test places never seen in training. The paper "
             "reports 86 % test accuracy on ~150,000 real test patches."),
    paper="predicting-vo-failure-offroad",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "Data: the simulated vofail-dataset-v2 (stereo ORB VO standing in for DSO), not the paper's "
        "real off-road drives; far fewer patches.",
        "Labels: the local VO error over the 5 m driven while the place was 2.5-7.5 m ahead (< 0.5 m = "
        "good), not the "
        "error since the last restart (< 1 m), which with our gradually drifting feature VO depends on "
        "the history since the restart more than on the place; the full profile's trial "
        "cnn-paper-label trains and tests on the paper's label for comparison.",
        "The CNN is a small ResNeXt-style net (16-channel stem, 2 blocks of cardinality 4) sized for a "
        "CPU, on 16 x 96 grey patches; the paper's network depth and input size are larger.",
        "Quick profile: 1500 training patches, 6 epochs at lr 1e-3 (the paper's 1e-4 needs far more "
        "epochs) on the first 120 m; the full profile uses the paper's lr 1e-4 for 12 epochs on 20,000 "
        "patches of three drives (CPU time). Batch size 64 (paper 256) for more updates per epoch; "
        "plain dropout (paper: concrete dropout); no pre-training (paper: SE-ResNeXt-50 ImageNet weights).",
        "The logistic baseline weights the classes equally (balanced); the majority baseline predicts "
        "the training majority.",
    ),
))
