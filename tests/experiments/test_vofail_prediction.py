"""vofail-prediction-v1 on a synthetic patch set (the real one is vofail-dataset-v1's)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.experiments import vofail_dataset as vd
from focalnav.experiments import vofail_prediction as vp
from focalnav.experiments.registry import Trial


def _fake_dataset(distance_m: float, seed: int):
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, distance_m, 0.25)
    good = (s // 10) % 2 == 0  # alternating 10 m stretches of good and poor places
    x = np.where(good[:, None, None], 128 + rng.normal(0, 40, (len(s), 8, 24)), 60 + rng.normal(0, 1, (len(s), 8, 24)))
    ps = SimpleNamespace(patches=np.clip(x, 0, 255).astype(np.uint8), good=good, target_path_m=s)
    return SimpleNamespace(block_m=20.0), None, None, ps, None


def test_prediction_trial_on_synthetic_patches(monkeypatch):
    pytest.importorskip("torch")
    monkeypatch.setattr(vd, "run_dataset", _fake_dataset)
    vp.run_prediction.cache_clear()
    params = {"distance_m": 200.0, "seeds": [0], "n_train": 300, "n_eval": 200, "epochs": 3, "lr": 3e-3}
    try:
        m = {x.name: x for x in vp._run_trial(Trial(key="cnn", seed=0, params=params))}
        assert m["cnn.test.accuracy"].paper == 0.86
        assert m["cnn.test.accuracy"].value > 0.8  # 3 short epochs; measured 0.87
        assert m["logistic.test.balanced_accuracy"].value > 0.9
        assert m["majority.test.balanced_accuracy"].value == 0.5
        assert sum(m[f"cnn.test.{k}"].value for k in ("tp", "fn", "fp", "tn")) == m["patches.test"].value
        assert m["patches.train"].value == 300
        with pytest.raises(InputError, match="too few places"):
            vp._run_trial(Trial(key="cnn", seed=0, params={**params, "distance_m": 30.0}))
    finally:
        vp.run_prediction.cache_clear()


def test_profiles():
    q, f = vp._trials("quick")[0].params, vp._trials("full")[0].params
    assert q["lr"] == 1e-3 and f["lr"] == 1e-4 and f["seeds"] == [0, 1, 2]


def test_without_pytorch_the_baselines_still_run(result_rows, monkeypatch, tmp_path):
    monkeypatch.setattr(vd, "run_dataset", _fake_dataset)
    monkeypatch.setattr(vp, "have_torch", lambda: False)
    vp.run_prediction.cache_clear()
    params = {"distance_m": 200.0, "seeds": [0], "n_train": 300, "n_eval": 200, "epochs": 3, "lr": 3e-3}
    try:
        m = {x.name: x for x in vp._run_trial(Trial(key="cnn", seed=0, params=params))}
        assert np.isnan(m["cnn.test.accuracy"].value) and "focalnav[torch]" in m["cnn.test.accuracy"].note
        assert m["cnn.test.accuracy"].paper == 0.86
        assert m["logistic.test.balanced_accuracy"].value > 0.9 and "cnn.final_train_loss" not in m

        rows = result_rows(vp.EXPERIMENT.id, "cnn", m.values(), seed=0, params=params)
        assert vp._figures(rows, tmp_path) == []  # no CNN, no CNN figures; nothing raises
    finally:
        vp.run_prediction.cache_clear()
