"""vofail-prediction-v1 on a synthetic patch set (the real one is vofail-dataset-v1's)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.experiments.registry import Trial, TrialSkipped
from focalnav.experiments.vofail import dataset as vd
from focalnav.experiments.vofail import prediction as vp


def _fake_dataset(distance_m: float, seed: int):
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, distance_m, 0.25)
    good = (s // 10) % 2 == 0  # alternating 10 m stretches of good and poor places
    x = np.where(good[:, None, None], 128 + rng.normal(0, 40, (len(s), 8, 24)), 60 + rng.normal(0, 1, (len(s), 8, 24)))
    region = np.where(good, "gravel", "grass")
    ps = SimpleNamespace(patches=np.clip(x, 0, 255).astype(np.uint8), good=good, target_path_m=s, region=tuple(region),
                         target_frame=np.arange(len(s)))
    run = SimpleNamespace(restarts=SimpleNamespace(errors_m=np.where(good, 2.0, 0.5)))  # since-restart: inverted
    cam = np.eye(4)
    cam[2, 3] = 1.4
    log = SimpleNamespace(left=np.zeros((1, 240, 320), np.uint8), cam2world=cam[None], body_xyz=np.zeros((1, 3)),
                          focal_px=160.0, principal_point=(159.5, 119.5), baseline_m=0.24)
    cfg = SimpleNamespace(block_m=20.0, guard_m=0.0, good_m=1.0, threshold_m=5.0, local_window_m=5.0,
                          local_lead_m=2.5, local_good_m=0.5)
    return cfg, log, run, None, ps, None


def test_prediction_trial_on_synthetic_patches(monkeypatch, result_rows, tmp_path):
    pytest.importorskip("torch")
    monkeypatch.setattr(vd, "run_dataset", _fake_dataset)
    vp.run_prediction.cache_clear()
    params = {"distance_m": 200.0, "seeds": [0], "n_train": 300, "n_eval": 200, "epochs": 3, "lr": 3e-3,
              "block_m": 20.0, "guard_m": 0.0, "profile": "quick"}
    try:
        m = {x.name: x for x in vp._run_trial(Trial(key="cnn", seed=0, params=params))}
        assert m["cnn.test.accuracy"].paper == 0.86
        assert m["cnn.test.accuracy"].value > 0.8  # 3 short epochs; measured 0.87
        assert m["logistic.test.balanced_accuracy"].value > 0.9
        assert m["majority.test.balanced_accuracy"].value == 0.5
        assert sum(m[f"cnn.test.{k}"].value for k in ("tp", "fn", "fp", "tn")) == m["patches.test"].value
        assert m["patches.train"].value == 300
        assert m["region.grass.cnn.accuracy"].value > 0.8 and m["region.gravel.test_good_fraction"].value == 1.0
        paper = {x.name: x for x in vp._run_trial(Trial(key="cnn-paper-label", seed=0,
                                                        params={**params, "label": "since-restart"}))}
        assert paper["test.good_fraction"].value == pytest.approx(1 - m["test.good_fraction"].value)
        # the figures step writes the trained model as an NPZ file that loads back identically
        rows = result_rows(vp.EXPERIMENT.id, "cnn", m.values(), seed=0, params=params)
        assert len(vp._figures(rows, tmp_path)) == 2
        from focalnav.learn.vofail_cnn import load_cnn

        x, _y, (_tr, _va, te), model, _p, _e = vp.run_prediction(*vp._key(Trial(key="cnn", seed=0, params=params)))
        loaded = load_cnn(tmp_path / "vofail-prediction-cnn-model.npz")
        np.testing.assert_array_equal(loaded.predict_proba(x[te[:20]]), model.predict_proba(x[te[:20]]))
        # and records what it was trained on: a quick-profile (smoke) model of the local label
        assert loaded.info.is_smoke and loaded.info.label == "local" and loaded.info.image_hw == (240, 320)
        assert loaded.info.camera["height_m"] == 1.4 and "0.5 m" in loaded.info.label_definition
        assert loaded.info.data_summary["n_patches"] == len(_tr)
        with pytest.raises(InputError, match="too few places"):
            vp._run_trial(Trial(key="cnn", seed=0, params={**params, "distance_m": 30.0}))
    finally:
        vp.run_prediction.cache_clear()


def test_profiles():
    q, f = vp._trials("quick")[0].params, vp._trials("full")[0].params
    assert q["lr"] == 1e-3 and f["lr"] == 1e-4 and f["seeds"] == [0, 1, 2]
    assert [t.key for t in vp._trials("quick")] == ["cnn"]
    assert [t.params["label"] for t in vp._trials("full")] == ["local", "since-restart"]


def test_without_pytorch_the_baselines_still_run(result_rows, monkeypatch, tmp_path):
    monkeypatch.setattr(vd, "run_dataset", _fake_dataset)
    monkeypatch.setattr(vp, "have_torch", lambda: False)
    vp.run_prediction.cache_clear()
    params = {"distance_m": 200.0, "seeds": [0], "n_train": 300, "n_eval": 200, "epochs": 3, "lr": 3e-3,
              "block_m": 20.0, "guard_m": 0.0, "profile": "quick"}
    try:
        with pytest.raises(TrialSkipped, match=r"focalnav\[torch\]") as skipped:
            vp._run_trial(Trial(key="cnn", seed=0, params=params))
        m = {x.name: x for x in skipped.value.metrics}
        assert np.isnan(m["cnn.test.accuracy"].value) and "focalnav[torch]" in m["cnn.test.accuracy"].note
        assert m["cnn.test.accuracy"].paper == 0.86
        assert m["logistic.test.balanced_accuracy"].value > 0.9 and "cnn.final_train_loss" not in m

        rows = result_rows(vp.EXPERIMENT.id, "cnn", m.values(), seed=0, params=params)
        assert vp._figures(rows, tmp_path) == []  # no CNN, no CNN figures; nothing raises
    finally:
        vp.run_prediction.cache_clear()
