"""``vofail-prediction-v1``: predict good or poor VO tracking from distant image patches (the
VO-failure paper's Sec. IV, Table I, Figs. 7-8): the ResNeXt-style CNN against a majority-class
baseline and texture statistics + logistic regression, on places never seen in training.

One trial builds the ``vofail-dataset-v1`` patches of one or more drives, splits them by whole
20 m road blocks (the same blocks for every seed, so no place leaks), trains the CNN on (a
seeded subset of) the training patches, validates each epoch, and reports test accuracy,
balanced accuracy, ROC AUC and the confusion matrix of all three classifiers.

Profiles
--------
- ``quick``: the first 100 m at seed 0; 1000 training patches, 5 epochs at lr 1e-3 (the paper's
  1e-4 learns too little in 5 epochs); about 40 s on one core.
- ``full``: the whole route at seeds 0, 1, 2; up to 40,000 training patches, 20 epochs at the
  paper's lr 1e-4.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.experiments.registry import Experiment, Metric, Trial, register

PROFILES = {
    "quick": {"distance_m": 100.0, "seeds": [0], "n_train": 1000, "n_eval": 2000, "epochs": 5, "lr": 1e-3},
    "full": {"distance_m": 195.0, "seeds": [0, 1, 2], "n_train": 40000, "n_eval": 40000, "epochs": 20, "lr": 1e-4},
}
PAPER_TEST_ACCURACY = 0.86


def _trials(profile: str) -> Sequence[Trial]:
    p = PROFILES["quick" if profile == "quick" else "full"]
    return [Trial(key="cnn", seed=0, params=dict(p))]


def _subset(idx: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return np.sort(rng.choice(idx, n, replace=False)) if len(idx) > n else idx


@functools.lru_cache(maxsize=2)
def run_prediction(distance_m: float, seeds: tuple[int, ...], n_train: int, n_eval: int, epochs: int,
                   lr: float, seed: int):
    """(patches x, labels y, (train, val, test) indices, trained CNN, {name: p_good on test}) (cached)."""
    from focalnav.experiments.vofail_dataset import run_dataset
    from focalnav.learn import vofail_cnn as vc
    from focalnav.systems.vofail import split_by_place

    xs, ys, ss = [], [], []
    for s in seeds:
        cfg, _log, _run, ps, _splits = run_dataset(distance_m, s)
        xs.append(ps.patches)
        ys.append(ps.good)
        ss.append(ps.target_path_m)
    x, y, s_m = np.concatenate(xs), np.concatenate(ys), np.concatenate(ss)
    tr, va, te = split_by_place(s_m, block_m=cfg.block_m, rng=0)  # same blocks for every seed
    if min(len(tr), len(va), len(te)) == 0 or y[tr].all() or not y[tr].any():
        raise InputError(f"a {distance_m:g} m drive gives too few places for train/val/test splits with both "
                         f"labels in training ({len(tr)}/{len(va)}/{len(te)} patches); drive farther")
    rng = np.random.default_rng(seed)
    tr, va, te = _subset(tr, n_train, rng), _subset(va, n_eval, rng), _subset(te, n_eval, rng)
    f = vc.texture_features(x)
    logit = vc.fit_logistic(f[tr], y[tr])
    preds = {"logistic": logit.predict_proba(f[te]), "majority": vc.majority_predict(y[tr], len(te)).astype(float)}
    extra: dict[str, np.ndarray] = {}
    model = None
    if have_torch():  # without PyTorch (an extra) the baselines still run; the CNN rows say why not
        ccfg = vc.CNNConfig(width=16, cardinality=4, blocks=2, epochs=epochs, lr=lr, seed=seed)
        model = vc.train_cnn(x[tr], y[tr], x[va], y[va], ccfg)
        preds["cnn"] = model.predict_proba(x[te])
        extra = {"cnn.train": model.predict_proba(x[tr]), "cnn.val": model.predict_proba(x[va])}
    return x, y, (tr, va, te), model, preds, extra


def have_torch() -> bool:
    """Whether PyTorch (``pip install 'focalnav[torch]'``) is importable."""
    import importlib.util

    return importlib.util.find_spec("torch") is not None


NO_TORCH = "not run: PyTorch is not installed (pip install 'focalnav[torch]')"


def _key(trial: Trial) -> tuple:
    p = trial.params
    return (float(p["distance_m"]), tuple(int(s) for s in p["seeds"]), int(p["n_train"]), int(p["n_eval"]),
            int(p["epochs"]), float(p["lr"]), int(trial.seed))


def _run_trial(trial: Trial) -> list[Metric]:
    from focalnav.learn.vofail_cnn import classification_metrics

    _x, y, (tr, va, te), model, preds, extra = run_prediction(*_key(trial))
    out = [Metric("patches.train", float(len(tr)), "", note="place-disjoint 20 m blocks (subset)"),
           Metric("patches.val", float(len(va)), ""), Metric("patches.test", float(len(te)), ""),
           Metric("test.good_fraction", float(y[te].mean()), "", note="label balance of the test places")]
    if model is None:
        nan = float("nan")
        out += [Metric("cnn.test.accuracy", nan, "", PAPER_TEST_ACCURACY, NO_TORCH),
                Metric("cnn.test.balanced_accuracy", nan, "", note=NO_TORCH),
                Metric("cnn.test.roc_auc", nan, "", note=NO_TORCH)]
    for name in ("cnn", "logistic", "majority"):
        if name not in preds:
            continue
        m = classification_metrics(y[te], preds[name])
        paper = PAPER_TEST_ACCURACY if name == "cnn" else None
        out += [Metric(f"{name}.test.accuracy", m["accuracy"], "", paper, "paper: 86 % test accuracy (CNN)"),
                Metric(f"{name}.test.balanced_accuracy", m["balanced_accuracy"], ""),
                Metric(f"{name}.test.roc_auc", m["roc_auc"], "")]
        if name == "cnn":
            out += [Metric(f"cnn.test.{k}", float(m[k]), "", note="confusion matrix, positive = good")
                    for k in ("tp", "fn", "fp", "tn")]
    if model is None:
        return out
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
        ax.legend(fontsize=7)
        ax.set_title("CNN training curve (Fig. 7 analogue)", fontsize=8)
        out.append(save_png(fig, out_dir / f"vofail-prediction-{key}-training.png"))
        p = preds["cnn"]
        order = np.argsort(p)
        fig = new_figure(8.0, 3.2)
        for j, (title, pick) in enumerate((("predicted poor", order[:4]), ("predicted good", order[::-1][:4]))):
            for i, k in enumerate(pick):
                ax = fig.add_subplot(4, 2, 2 * i + j + 1)
                ax.imshow(x[te[k]], cmap="gray", vmin=0, vmax=255)
                ax.set_axis_off()
                ax.set_title(f"{title} p={p[k]:.2f} label={'good' if y[te[k]] else 'poor'}", fontsize=6)
        out.append(save_png(fig, out_dir / f"vofail-prediction-{key}-examples.png"))
    return out


EXPERIMENT = register(Experiment(
    id="vofail-prediction-v1",
    title="Predicting VO failure from distant patches: ResNeXt-style CNN vs baselines (VO-failure paper Sec. IV, Figs. 7-8)",
    summary=("Patches of vofail-dataset-v1 (later vehicle positions back-projected into earlier images, "
             "labelled good when the stereo VO error there was below 1 m) train a small ResNeXt-style "
             "CNN (grouped convolutions, global average pooling, dropout, label smoothing 0.1, Adam with "
             "weight decay 1e-4, noisy minority oversampling). It is compared with the majority class and "
             "texture statistics + logistic regression on test places never seen in training. The paper "
             "reports 86 % test accuracy on ~150,000 real test patches."),
    paper="predicting-vo-failure-offroad",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "Data: the simulated vofail-dataset-v1 (stereo ORB VO standing in for DSO), not the paper's "
        "real off-road drives; far fewer patches.",
        "The CNN is a small ResNeXt-style net (16-channel stem, 2 blocks of cardinality 4) sized for a "
        "CPU, on 16 x 96 grey patches; the paper's network depth and input size are larger.",
        "Quick profile: 1000 training patches, 5 epochs at lr 1e-3 (the paper's 1e-4 needs far more "
        "epochs); the full profile uses lr 1e-4 for 20 epochs on up to 40,000 patches.",
        "The logistic baseline weights the classes equally (balanced); the majority baseline predicts "
        "the training majority.",
    ),
))
