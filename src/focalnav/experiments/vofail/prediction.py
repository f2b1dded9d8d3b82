"""``vofail-prediction-v6``: predict good or poor VO tracking from distant image patches on
courses never seen in training (the VO-failure paper's Sec. IV, Table I, Figs. 7-8): the
ResNeXt-style CNN beside every baseline in one table. Replaces ``vofail-prediction-v5`` (trained
on courses 1-6 only, validated on 7, 8, 101-103, 201-203, tested on 301-303, of which 303 holds
one class only; v6 trains on 1-6, 201-203 and 301-303 -- the local label's CNN on 1-6 only --,
validates on 7, 8, 101-103, adds a photometric jitter -- offset and gamma -- to the paper's
label CNN's augmentation, and tests on 401-404, drawn by a rule fixed beforehand), which replaced ``vofail-prediction-v4`` (the
same labels and data; a single CNN early-stopped on the pooled validation courses 7, 8,
101-103; its test courses 201-203 were looked at, so v5 validates on them too and tests on
301-303), which replaced ``vofail-prediction-v3`` (v3's labels; test courses 101-103) and
``vofail-prediction-v2`` (whose test places were near-copies of training places on one
repeating course).

One trial is one label x one training seed. It takes the ``vofail-dataset-v6`` patches of the
training courses (a seeded subset), validates on the validation courses, and scores on each
held-out test course: balanced accuracy (the headline: the classes are unbalanced), accuracy,
ROC AUC and the class balance, for

- the CNN (:mod:`focalnav.learn.vofail_cnn`),
- the training majority class,
- nearest neighbour on block-averaged patch pixels (no learning),
- grey histogram + gradient energy at two scales + class-balanced logistic regression,
- the per-region lookup: an **oracle reference**, told the terrain class of each test patch.

Labels: ``since-restart`` (the paper's: VO error since the last restart < 1 m; v4/v5 restart at
1 m and where the VO is lost, see :mod:`focalnav.systems.vofail.courses_v4`; the headline) and
``local`` (the VO error over the 5 m driven while the place was 2.5-7.5 m ahead < 0.5 m). With
``place_split`` (v5: training seed 0 of the full profile; off in v6) the trial also gives the second, easier
number: a within-course split of the training courses by 10 m road blocks (dealt per terrain,
5 m guard), trained and tested on the same courses.

The figures step writes each seed-0 CNN as ``vofail-prediction-v6-<label>-model.npz`` for
``focalnav vofail predict``.

CNN training: class balance by noisy minority oversampling (the paper), each batch augmented
(random left-right flip, brightness gain 0.8-1.2: the courses' sun level varies; v6 adds, on
the paper's label only (:data:`LABEL_CHOICES`), a grey offset of +-20 and a gamma 1/1.4..1.4, within-course lighting shift being the suspected
cross-course gap), cosine
learning-rate decay, and per network the weights of the epoch (from ``min_epoch`` on) with the
best validation score kept (early stopping). v5 (chosen on validation courses, see
docs/vofail.md): the validation score is the **mean of the per-course balanced accuracies**
(v4 pooled the courses, which kept a model that rated all of one course good), early stopping
starts at epoch 2 (a first epoch that rates nearly everything one class scored well on the
pooled set), and p(good) is averaged over each patch and its mirror. The CNN of one training
seed can be the mean of ``members`` independently initialised networks trained on the same
patches (an ensemble of the same architecture); the full profile keeps one network, as this
shared 2-core machine had no CPU time for more. The baselines see the same patches; the
texture + logistic model standardises its features, the nearest neighbour needs no tuning.

Profiles
--------
- ``quick`` (smoke test; training courses only): train on 25 m of course 2, validate on course
  1, "test" on course 3; 800 patches, 3 epochs, one network, both labels, one seed.
- ``full``: 100 m of training courses 1-6, 201-203, 301-303, validation 7, 8, 101-103,
  held-out test 401-404 (fixed before any v6 run); 4000 training patches (seeded subset of
  ~57,000), 5 epochs
  from lr 2e-3 (cosine; sized for the shared 2-core CPU), one network per seed, training seeds
  0, 1, 2, both labels.
"""

from __future__ import annotations

import functools
import logging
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
from focalnav.experiments.vofail.dataset import course, profile

logger = logging.getLogger(__name__)

#: ``members``: networks averaged per training seed; ``min_epoch``: the first epoch early
#: stopping may keep; ``flip``: p(good) averaged over each patch and its mirror (v5);
#: ``offset`` / ``gamma``: the photometric jitter of the augmentation (v6, CNNConfig.offset_jitter /
#: gamma_jitter, per label: :data:`LABEL_CHOICES`); ``place``: the place split of seed 0 (v6 full:
#: off, CPU time; v5 gave it).
PROFILES = {
    "quick": {"n_train": 800, "n_eval": 800, "epochs": 3, "lr": 2e-3, "members": 1, "min_epoch": 2, "flip": True,
              "place": False, "seeds": (0,)},
    "full": {"n_train": 4000, "n_eval": 2000, "epochs": 5, "lr": 2e-3, "members": 1, "min_epoch": 2, "flip": True,
             "place": False, "seeds": (0, 1, 2)},
}
_AUG = {"offset": 20.0, "gamma": 0.4}
_NO_AUG = {"offset": 0.0, "gamma": 0.0}
#: v6's per-label CNN choices, made on a seed-0 diagnosis on non-held-out courses (docs/vofail.md):
#: ``cnn_courses`` the CNN's training courses in the full profile (``"v6"``: every v6 training
#: course; ``"1-6"``: v5's), and the photometric jitter. The baselines always train on every v6
#: training course (they scored better with them).
LABEL_CHOICES = {"since-restart": {"cnn_courses": "v6", **_AUG},
                 "local": {"cnn_courses": "1-6", **_NO_AUG}}
PAPER_TEST_ACCURACY = 0.86
LABELS = ("since-restart", "local")
#: Methods in the table; the oracle is told the region and is not a baseline to beat.
METHODS = ("cnn", "nearest_neighbour", "texture_logistic", "majority", "region_oracle")
BASELINES = ("nearest_neighbour", "texture_logistic", "majority")
PLACE_BLOCK_M, PLACE_GUARD_M = 10.0, 5.0


def _trials(profile_name: str) -> Sequence[Trial]:
    name = "quick" if profile_name == "quick" else "full"
    p, courses = PROFILES[name], profile(name)
    from focalnav.systems.vofail.courses import TRAIN_COURSE_SEEDS

    def cnn_train(label: str) -> list[int]:
        return list(TRAIN_COURSE_SEEDS) if name == "full" and LABEL_CHOICES[label]["cnn_courses"] == "1-6" else []

    return [Trial(key=f"{label}/seed{s}", seed=s, params={
        **{k: v for k, v in p.items() if k not in ("seeds", "place")}, "label": label, "profile": name,
        "offset": LABEL_CHOICES[label]["offset"], "gamma": LABEL_CHOICES[label]["gamma"],
        "cnn_train": cnn_train(label), "distance_m": courses["distance_m"], "train": list(courses["train"]),
        "val": list(courses["val"]), "test": list(courses["test"]), "place_split": bool(p["place"]) and s == 0})
        for label in LABELS for s in p["seeds"]]


def have_torch() -> bool:
    """Whether PyTorch (``pip install 'focalnav[torch]'``) is importable."""
    import importlib.util

    return importlib.util.find_spec("torch") is not None


NO_TORCH = "not run: PyTorch is not installed; " + install_hint("torch")


def _subset(idx: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return np.sort(rng.choice(idx, n, replace=False)) if len(idx) > n else idx


def _pool(datas, label: str, parts=None):
    """Concatenated (x, y, region) of course data ``datas`` (with optional index arrays)."""
    parts = parts or [np.arange(len(d)) for d in datas]
    x = np.concatenate([d.patches[i] for d, i in zip(datas, parts, strict=True)])
    y = np.concatenate([d.labels(label)[i] for d, i in zip(datas, parts, strict=True)])
    r = np.concatenate([d.region[i] for d, i in zip(datas, parts, strict=True)])
    return x, y, r


def _fit_all(x, y, reg, xv, yv, gv, *, epochs: int, lr: float, seed: int, label: str, members: int = 1,
             min_epoch: int = 1, flip: bool = False, offset: float = 0.0, gamma: float = 0.0, xc=None, yc=None):
    """Fit every method on (x, y) (the CNN on (xc, yc) where given: its own training courses);
    returns {name: predict(x_test, region_test) -> p_good}, the CNN (None without PyTorch)."""
    from focalnav.learn import vofail_baselines as vb
    from focalnav.learn import vofail_cnn as vc

    logit = vc.fit_logistic(vb.texture_stat_features(x), y)
    preds = {
        "nearest_neighbour": lambda q, _r: vb.nearest_neighbour_proba(x, y, q, rng=seed),
        "texture_logistic": lambda q, _r: logit.predict_proba(vb.texture_stat_features(q)),
        "majority": lambda q, _r: vc.majority_predict(y, len(q)).astype(float),
        "region_oracle": lambda q, r: vb.region_lookup_proba(reg, y, r),
    }
    model = None
    if have_torch():
        cfg = vc.CNNConfig(width=16, cardinality=4, blocks=2, epochs=epochs, lr=lr, seed=seed, augment=True,
                           cosine_lr=True, keep_best=True, members=members, min_epoch=min(min_epoch, epochs),
                           flip_average=flip, offset_jitter=offset, gamma_jitter=gamma)
        model = _train_cached(x if xc is None else xc, y if yc is None else yc, xv, yv, gv, cfg, label)
        preds["cnn"] = lambda q, _r: model.predict_proba(q)
    return preds, model


def _train_cached(x, y, xv, yv, gv, cfg, label: str):
    """train_cnn, kept on disk under FOCALNAV_CACHE_DIR (a resumed run or the figures step in
    another process reuses it; the key hashes the training data)."""
    import hashlib
    from dataclasses import asdict

    from focalnav.core.cache import cache_entry
    from focalnav.learn import vofail_cnn as vc

    h = hashlib.sha256()
    for a in (x, y, xv, yv, gv):
        h.update(np.ascontiguousarray(a).tobytes())
    entry = cache_entry("vofail-cnn", {"version": 3, "config": asdict(cfg), "data": h.hexdigest(), "label": label})
    if entry is not None and (entry / "model.npz").exists():
        return vc.load_cnn(entry / "model.npz")
    model = vc.train_cnn(x, y, xv, yv, cfg, val_groups=gv)
    if entry is not None:
        model.save(entry / "model.npz")
    return model


@functools.lru_cache(maxsize=4)
def run_prediction(label: str, seed: int, train: tuple[int, ...], val: tuple[int, ...], test: tuple[int, ...],
                   distance_m: float, n_train: int, n_eval: int, epochs: int, lr: float, place_split: bool,
                   members: int = 1, min_epoch: int = 1, flip: bool = False, offset: float = 0.0,
                   gamma: float = 0.0, cnn_train: tuple[int, ...] = ()):
    """Everything one trial scores (cached): a dict with ``train`` / ``val`` index info, the
    CNN (or None), per test course ``{course: (y, region, {method: p_good})}``, the training
    patches and, with ``place_split``, ``place`` = (y, {method: p_good}) of the within-course
    split, and ``warnings`` (empty or one-class split parts)."""
    from focalnav.learn.vofail_baselines import split_warnings
    from focalnav.systems.vofail.patches import split_by_place

    if label not in LABELS:
        raise InputError(f"label must be one of {LABELS}, got {label!r}")
    rng = np.random.default_rng(seed)
    tr = [course(c, distance_m) for c in train]
    x, y, reg = _pool(tr, label)
    vals = [course(c, distance_m) for c in val]
    xv, yv, _ = _pool(vals, label)
    gv = np.concatenate([np.full(len(d), c, np.int64) for c, d in zip(val, vals, strict=True)])
    warns = split_warnings({"train": y, "val": yv})
    if not len(y) or y.all() or not y.any():
        raise InputError(f"the training courses {train} give {len(y)} patches with one class only ({label} label)")
    i, iv = _subset(np.arange(len(y)), n_train, rng), _subset(np.arange(len(yv)), n_eval, rng)
    cnn_opts = {"members": members, "min_epoch": min_epoch, "flip": flip, "offset": offset, "gamma": gamma}
    xc = yc = None
    if cnn_train and tuple(cnn_train) != tuple(train):  # v6: the CNN's own training courses (per label)
        xa, ya, _ = _pool([course(c, distance_m) for c in cnn_train], label)
        ic = _subset(np.arange(len(ya)), n_train, np.random.default_rng([seed, 1]))  # own stream: rng unchanged
        xc, yc = xa[ic], ya[ic]
    fits, model = _fit_all(x[i], y[i], reg[i], xv[iv], yv[iv], gv[iv], epochs=epochs, lr=lr, seed=seed, label=label,
                           xc=xc, yc=yc, **cnn_opts)
    per_course = {}
    for c in test:
        d = course(c, distance_m)
        j = _subset(np.arange(len(d)), n_eval, rng)
        yt, rt = d.labels(label)[j], d.region[j]
        warns += split_warnings({f"test course {c}": yt})
        per_course[c] = (yt, rt, {m: f(d.patches[j], rt) for m, f in fits.items()})
    out = {"n_train": len(i), "n_val": len(iv), "train_good": float(y[i].mean()), "model": model,
           "x_train": x[i] if xc is None else xc, "cnn_train": tuple(cnn_train) or tuple(train),
           "courses": per_course}
    if place_split:
        parts = [split_by_place(d.target_path_m, block_m=PLACE_BLOCK_M, rng=0, strata=d.region, guard_m=PLACE_GUARD_M)
                 for d in tr]
        px, py, pr = _pool(tr, label, [p[0] for p in parts])
        pvx, pvy, _ = _pool(tr, label, [p[1] for p in parts])
        pvg = np.concatenate([np.full(len(p[1]), c, np.int64) for c, p in zip(train, parts, strict=True)])
        ptx, pty, ptr = _pool(tr, label, [p[2] for p in parts])
        warns += split_warnings({"place train": py, "place test": pty})
        k, kv, kt = (_subset(np.arange(len(v)), n, rng) for v, n in ((py, n_train), (pvy, n_eval), (pty, 3 * n_eval)))
        pfits, _ = _fit_all(px[k], py[k], pr[k], pvx[kv], pvy[kv], pvg[kv], epochs=epochs, lr=lr, seed=seed,
                            label=label, **cnn_opts)
        out["place"] = (pty[kt], {m: f(ptx[kt], ptr[kt]) for m, f in pfits.items()})
    for w in warns:
        logger.warning("vofail-prediction-v6 (%s, seed %d): %s", label, seed, w)
    out["warnings"] = tuple(warns)
    return out


def _key(trial: Trial) -> tuple:
    p = trial.params
    return (str(p["label"]), int(trial.seed), tuple(p["train"]), tuple(p["val"]), tuple(p["test"]),
            float(p["distance_m"]), int(p["n_train"]), int(p["n_eval"]), int(p["epochs"]), float(p["lr"]),
            bool(p.get("place_split", False)), int(p.get("members", 1)), int(p.get("min_epoch", 1)),
            bool(p.get("flip", False)), float(p.get("offset", 0.0)), float(p.get("gamma", 0.0)),
            tuple(p.get("cnn_train", ())))


def summarise(per_course: dict) -> dict[str, dict[str, float]]:
    """method -> {balanced_accuracy, accuracy: mean over test courses; roc_auc: pooled}."""
    from focalnav.learn.vofail_cnn import classification_metrics

    out: dict[str, dict[str, float]] = {}
    methods = sorted({m for _y, _r, p in per_course.values() for m in p})
    for m in methods:
        ms = [classification_metrics(y, p[m]) for y, _r, p in per_course.values()]
        y_all = np.concatenate([y for y, _r, _p in per_course.values()])
        p_all = np.concatenate([p[m] for _y, _r, p in per_course.values()])
        out[m] = {"balanced_accuracy": float(np.nanmean([v["balanced_accuracy"] for v in ms])),
                  "accuracy": float(np.mean([v["accuracy"] for v in ms])),
                  "roc_auc": classification_metrics(y_all, p_all)["roc_auc"]}
    return out


def _run_trial(trial: Trial) -> list[Metric]:
    from focalnav.learn.vofail_cnn import classification_metrics

    r = run_prediction(*_key(trial))
    label = str(trial.params["label"])
    paper_label = label == "since-restart"
    out = [Metric("patches.train", float(r["n_train"]), "", note=f"seeded subset of training courses "
                  f"{', '.join(map(str, trial.params['train']))}"),
           Metric("patches.val", float(r["n_val"]), ""),
           Metric("cnn.train_courses", float(len(r["cnn_train"])), "", note="the CNN's training courses: "
                  + ", ".join(map(str, r["cnn_train"])) + " (the baselines: the courses of patches.train)"),
           Metric("train.good_fraction", r["train_good"], "", note=f"class balance, {label} label"),
           Metric("split_warnings", float(len(r["warnings"])), "", note="; ".join(r["warnings"])[:300])]
    for c, (y, _reg, preds) in r["courses"].items():
        out += [Metric(f"course{c}.patches", float(len(y)), "", note="held-out test course"),
                Metric(f"course{c}.good_fraction", float(y.mean()) if len(y) else float("nan"), "",
                       note="class balance")]
        for m, p in preds.items():
            v = classification_metrics(y, p)
            out += [Metric(f"course{c}.{m}.balanced_accuracy", v["balanced_accuracy"], ""),
                    Metric(f"course{c}.{m}.accuracy", v["accuracy"], "")]
    s = summarise(r["courses"])
    if "cnn" not in s:
        nan = float("nan")
        out += [Metric("cnn.test.balanced_accuracy", nan, "", note=NO_TORCH),
                Metric("cnn.test.accuracy", nan, "", note=NO_TORCH)]
    for m, v in s.items():
        tag = " (ORACLE reference: told the region)" if m == "region_oracle" else ""
        cnn_paper = m == "cnn" and paper_label
        out += [Metric(f"{m}.test.balanced_accuracy", v["balanced_accuracy"], "", better="higher" if m == "cnn" else "",
                       note="mean over the test courses" + tag,
                       headline="CNN balanced accuracy on held-out courses, paper's label" if cnn_paper else ""),
                Metric(f"{m}.test.accuracy", v["accuracy"], "", PAPER_TEST_ACCURACY if cnn_paper else None,
                       "paper: 86 % test accuracy (CNN, real data)" if cnn_paper else "mean over the test courses" + tag,
                       better="higher" if cnn_paper else ""),
                Metric(f"{m}.test.roc_auc", v["roc_auc"], "", note="pooled over the test courses" + tag)]
    if "cnn" in s:
        best = max(BASELINES, key=lambda m: s[m]["balanced_accuracy"])
        out.append(Metric("cnn.margin_over_best_baseline", s["cnn"]["balanced_accuracy"] - s[best]["balanced_accuracy"],
                          "", note=f"best non-oracle baseline: {best}; acceptance >= 0.03"))
    if "place" in r:
        y, preds = r["place"]
        out.append(Metric("place.test.patches", float(len(y)), "", note="within-course split of the training courses"))
        out.append(Metric("place.test.good_fraction", float(y.mean()) if len(y) else float("nan"), ""))
        for m, p in preds.items():
            out.append(Metric(f"place.{m}.balanced_accuracy", classification_metrics(y, p)["balanced_accuracy"], "",
                              note=f"{PLACE_BLOCK_M:g} m blocks dealt per terrain, {PLACE_GUARD_M:g} m guard, "
                                   "same courses as training (easier)"))
    if r["model"] is None:
        raise TrialSkipped(install_hint("torch") + " to train the CNN", out)
    out.append(Metric("cnn.final_train_loss", r["model"].train_loss[-1], "", note="label-smoothed cross-entropy"))
    out.append(Metric("cnn.final_val_accuracy", r["model"].val_accuracy[-1], "", note="validation courses"))
    m = r["model"]
    out.append(Metric("cnn.members", float(1 + len(m.members)), "", note="networks averaged (same data, own "
                                                                           "initialisation)"))
    if m.kept_epoch:
        kept = ", ".join(map(str, m.member_kept_epochs)) or str(m.kept_epoch)
        out.append(Metric("cnn.kept_epoch", float(m.kept_epoch), "", note="network 1's epoch with the best mean "
                          f"per-course validation balanced accuracy (early stopping); per network: {kept}"))
        if m.val_balanced_accuracy:
            out.append(Metric("cnn.kept_val_balanced_accuracy", m.val_balanced_accuracy[m.kept_epoch - 1], "",
                              note="validation courses, mean per-course balanced accuracy at that epoch (mean over "
                                   "the networks)"))
    return out


def _figures(rows, out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    vals: dict[tuple[str, str], list[float]] = {}
    params = {}
    for row in rows:
        name = row.metric.split(".")
        if len(name) == 3 and name[0].startswith("course") and name[2] == "balanced_accuracy" \
                and np.isfinite(row.value):
            vals.setdefault((str(row.params["label"]), name[1]), []).append(row.value)
        if row.metric == "patches.train":
            params[(row.trial_key, row.seed)] = row.params
    out: list[Path] = []
    if vals:
        fig = new_figure(8.0, 3.6)
        ax = fig.add_subplot(1, 1, 1)
        for j, label in enumerate(LABELS):
            ms = [m for m in METHODS if (label, m) in vals]
            xs = np.arange(len(ms)) + (j - 0.5) * 0.38
            ax.bar(xs, [np.mean(vals[label, m]) for m in ms], 0.36,
                   yerr=[np.std(vals[label, m]) if len(vals[label, m]) > 1 else 0.0 for m in ms], label=label)
            ax.set_xticks(np.arange(len(ms)), [m.replace("_", " ") for m in ms], fontsize=9)
        ax.axhline(0.5, color="k", lw=0.8)
        ax.set_xlabel("method (region oracle: told the terrain, a reference only)")
        ax.set_ylabel("balanced accuracy (fraction)")
        ax.legend(fontsize=9)
        out.append(save_png(fig, out_dir / "vofail-prediction-v6-table.png", caption=(
            "Balanced accuracy on the held-out test courses for each method and label: bar = mean over "
            "test courses x training seeds, error bar = their standard deviation; 0.5 (black line) is "
            "chance. The region oracle is told each patch's terrain class and is a reference, not a "
            "baseline. Labels: since-restart is the paper's (VO error since the last restart < 1 m), "
            "local the 5 m window label.")))
    from focalnav.systems.vofail.courses import CAMERA
    from focalnav.world.offroad import camera_rays

    _rays, f_px, pp = camera_rays(CAMERA["width"], CAMERA["height"], CAMERA["fov_deg"])

    for (key, seed), p in sorted(params.items()):
        if seed != 0:
            continue
        r = run_prediction(*_key(Trial(key=key, params=p, seed=seed)))
        model = r["model"]
        if model is None:
            continue
        fig = new_figure(5.0, 3.2)
        ax = fig.add_subplot(1, 1, 1)
        ep = np.arange(1, len(model.train_loss) + 1)
        ax.plot(ep, model.train_loss, label="train loss")
        ax.plot(ep, model.val_accuracy, label="validation accuracy")
        ax.set_xlabel("epoch")
        ax.xaxis.get_major_locator().set_params(integer=True)  # whole epochs only
        ax.set_ylabel("loss (cross-entropy) / accuracy (fraction)")
        ax.legend(fontsize=9)
        tag = str(p["label"])
        out.append(save_png(fig, out_dir / f"vofail-prediction-v6-{tag}-training.png", caption=(
            f"The failure-prediction CNN's training on the {tag} label (cf. paper Fig. 7): training loss "
            "per epoch and the accuracy on the validation courses.")))
        from focalnav.learn.vofail_cnn import ModelInfo, summarise_patches
        from focalnav.systems.vofail.courses_v4 import label_definition_v4

        cam = {"f_px": float(f_px), "pp_px": [float(v) for v in pp], "height_m": CAMERA["height_m"],
               "pitch_deg": CAMERA["pitch_deg"], "baseline_m": CAMERA["baseline_m"]}
        info = ModelInfo(label=tag, label_definition=label_definition_v4(tag, float(p["distance_m"])),
                         image_hw=(CAMERA["height"], CAMERA["width"]), camera=cam,
                         training_courses=tuple(int(c) for c in r["cnn_train"]), profile=str(p["profile"]),
                         data_summary=summarise_patches(r["x_train"]))
        model.with_info(info).save(out_dir / f"vofail-prediction-v6-{tag}-model.npz")
    return out


EXPERIMENT = register(Experiment(
    id="vofail-prediction-v6",
    title="Predicting VO failure on held-out off-road courses: CNN vs nearest neighbour, texture + logistic, "
          "majority and a region oracle (VO-failure paper Sec. IV, Fig. 7)",
    summary=("Patches of vofail-dataset-v6 (later positions back-projected into earlier images of procedural "
             "off-road courses) train a small ResNeXt-style CNN (paper's label: on "
             "courses 1-6, 201-203 and 301-303 with a photometric jitter; local label: on courses 1-6; the "
             "baselines on all 12) (validation 7, 8, 101-103; early stopping on the mean per-course "
             "balanced accuracy); it is scored on held-out courses 401-404, drawn by a rule fixed before any v6 "
             "run (each holds both classes of both labels), "
             "beside the training majority class, a nearest neighbour on patch pixels, grey histogram + gradient energy logistic regression and a "
             "per-region oracle reference, by balanced accuracy for the paper's label (VO error since the last "
             "restart < 1 m) and a local-window label, over three training seeds (v5's within-course "
             "place split gave a second, easier number; off in v6 for CPU time). The paper reports 86 % test accuracy."),
    paper="predicting-vo-failure-offroad",
    trials=_trials,
    run_trial=_run_trial,
    figures=_figures,
    departures=(
        "Data: simulated vofail-dataset-v6 courses (stereo ORB VO standing in for DSO), 100 m each; far "
        "fewer patches than the paper's ~600,000.",
        "The CNN is a small ResNeXt-style net (16-channel stem, 2 blocks of cardinality 4) on 16 x 96 grey "
        "patches, trained from scratch (paper: SE-ResNeXt-50 with ImageNet weights) for 5 epochs from lr 2e-3 "
        "(cosine decay; paper lr 1e-4; CPU time) on 4000 patches, batch 64, plain dropout, flip, brightness "
        "gain augmentation (v6, paper's label only: also a grey offset and gamma), the epoch (from the second) with the best mean per-course validation balanced accuracy "
        "kept, p(good) averaged over each patch and its mirror.",
        "Scored by balanced accuracy (mean over the test courses) as the headline, since the classes are "
        "unbalanced; accuracy beside it for the paper's 86 %.",
        "Quick profile (smoke test): 25 m of training courses 1-3 (train 2, validate 1, score 3); the "
        "held-out courses are never used outside the full profile.",
    ),
))
