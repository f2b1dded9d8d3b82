"""vofail-prediction-v6 on synthetic course data (the real data is vofail-dataset-v6's)."""

from __future__ import annotations

import numpy as np
import pytest
from tests.experiments.vofail.test_dataset import fake_course

from focalnav.core.errors import InputError
from focalnav.experiments.registry import Trial, TrialSkipped
from focalnav.experiments.vofail import prediction as vp
from focalnav.systems.vofail.courses import (
    TEST_COURSE_SEEDS_V6,
    TRAIN_COURSE_SEEDS,
    TRAIN_COURSE_SEEDS_V6,
    VAL_COURSE_SEEDS_V6,
)

# small (200 evaluation patches per course); min_epoch and the mirror average on
PARAMS = {"n_train": 400, "n_eval": 200, "epochs": 5, "lr": 3e-3, "label": "local", "profile": "quick",
          "distance_m": 80.0, "train": [1, 2], "val": [3, 6], "test": [4, 5], "place_split": False,
          "members": 1, "min_epoch": 2, "flip": True, "offset": 20.0, "gamma": 0.4}


@pytest.fixture
def synthetic(monkeypatch):
    monkeypatch.setattr(vp, "course", fake_course)
    vp.run_prediction.cache_clear()
    yield
    vp.run_prediction.cache_clear()


def test_profiles():
    full = vp._trials("full")
    assert [t.key for t in full] == [f"{lab}/seed{s}" for lab in ("since-restart", "local") for s in (0, 1, 2)]
    p = full[0].params
    assert (tuple(p["train"]), tuple(p["val"]), tuple(p["test"])) == (TRAIN_COURSE_SEEDS_V6, VAL_COURSE_SEEDS_V6,
                                                                       TEST_COURSE_SEEDS_V6)
    assert [t.params["place_split"] for t in full] == [False] * 6  # v6: off (CPU time)
    assert (p["offset"], p["gamma"], p["cnn_train"]) == (20.0, 0.4, [])  # the CNN trains on every course
    loc = full[3].params  # the local label's CNN: v5's courses 1-6 (the baselines: all v6 training courses)
    assert loc["cnn_train"] == list(TRAIN_COURSE_SEEDS) and loc["train"] == p["train"]
    quick = vp._trials("quick")
    assert len(quick) == 2 and not set(quick[0].params["test"]) & set(TEST_COURSE_SEEDS_V6)


def test_trial_on_synthetic_courses(synthetic, result_rows, tmp_path):
    pytest.importorskip("torch")
    m = {x.name: x for x in vp._run_trial(Trial(key="local/seed0", seed=0, params=PARAMS))}
    assert m["patches.train"].value == 400 and m["course4.patches"].value == 200
    assert 2 <= m["cnn.kept_epoch"].value <= 5  # min_epoch 2
    # flat sand (poor) vs textured gravel (good): everything but the majority separates them
    for name in ("cnn", "nearest_neighbour", "texture_logistic", "region_oracle"):
        assert m[f"{name}.test.balanced_accuracy"].value > 0.9, name
    assert m["majority.test.balanced_accuracy"].value == 0.5
    assert m["cnn.test.balanced_accuracy"].value == pytest.approx(
        np.mean([m["course4.cnn.balanced_accuracy"].value, m["course5.cnn.balanced_accuracy"].value]))
    assert set(vp.BASELINES) == {"majority", "nearest_neighbour", "texture_logistic"}  # never the oracle
    best = max(m[f"{b}.test.balanced_accuracy"].value for b in vp.BASELINES)
    assert m["cnn.margin_over_best_baseline"].value == pytest.approx(m["cnn.test.balanced_accuracy"].value - best)
    assert "ORACLE" in m["region_oracle.test.balanced_accuracy"].note
    assert m["split_warnings"].value == 0 and "place.cnn.balanced_accuracy" not in m
    # the paper's label (good on the first 50 m; 1 epoch: only the plumbing is checked here): the headline
    # metric carries the paper's 86 %, and the within-course place split scores every method
    p = {x.name: x for x in vp._run_trial(Trial(key="since-restart/seed0", seed=0,
                                                 params={**PARAMS, "label": "since-restart", "place_split": True,
                                                         "epochs": 1, "cnn_train": [1]}))}
    assert p["cnn.test.accuracy"].paper == 0.86 and m["cnn.test.accuracy"].paper is None
    # the CNN on its own training courses (v6's local label), the baselines on all of "train"
    assert p["cnn.train_courses"].value == 1 and p["cnn.train_courses"].note.startswith("the CNN's training courses: 1 ")
    assert m["cnn.train_courses"].value == 2 and p["patches.train"].value == m["patches.train"].value
    assert p["course4.good_fraction"].value == pytest.approx((fake_course(4).target_path_m < 50).mean(), abs=0.06)
    assert p["place.test.patches"].value > 0 and 0 < p["place.test.good_fraction"].value < 1
    for name in vp.METHODS:
        assert 0 <= p[f"place.{name}.balanced_accuracy"].value <= 1, name
    assert p["place.majority.balanced_accuracy"].value == 0.5
    # figures: the table and, per seed-0 trial, the training curve and a model file with its record
    rows = result_rows(vp.EXPERIMENT.id, "local/seed0", m.values(), seed=0, params=PARAMS)
    names = [f.name for f in vp._figures(rows, tmp_path)]
    assert names == ["vofail-prediction-v6-table.png", "vofail-prediction-v6-local-training.png"]
    from focalnav.learn.vofail_cnn import load_cnn

    model = load_cnn(tmp_path / "vofail-prediction-v6-local-model.npz")
    assert model.info.is_smoke and model.info.label == "local" and model.info.training_courses == (1, 2)
    assert model.info.image_hw == (240, 320) and model.info.camera["height_m"] == 1.4
    assert model.info.data_summary["n_patches"] == 400 and model.config.flip_average


def test_one_class_training_courses_are_refused(synthetic, monkeypatch):
    def all_good(c, d=80.0):
        fc = fake_course(c, d)
        return type(fc)(**{**fc.__dict__, "good_local": np.ones(len(fc), bool)})

    monkeypatch.setattr(vp, "course", all_good)
    with pytest.raises(InputError, match="one class only"):
        vp._run_trial(Trial(key="local/seed0", seed=0, params=PARAMS))


def test_without_pytorch_the_baselines_still_run(synthetic, monkeypatch, result_rows, tmp_path):
    monkeypatch.setattr(vp, "have_torch", lambda: False)
    with pytest.raises(TrialSkipped, match=r"focalnav\[torch\]") as skipped:
        vp._run_trial(Trial(key="local/seed0", seed=0, params={**PARAMS, "place_split": False}))
    m = {x.name: x for x in skipped.value.metrics}
    assert np.isnan(m["cnn.test.balanced_accuracy"].value) and "focalnav[torch]" in m["cnn.test.accuracy"].note
    assert m["nearest_neighbour.test.balanced_accuracy"].value > 0.9 and "cnn.final_train_loss" not in m
    rows = result_rows(vp.EXPERIMENT.id, "local/seed0", m.values(), seed=0, params=PARAMS)
    assert [f.name for f in vp._figures(rows, tmp_path)] == ["vofail-prediction-v6-table.png"]
