"""Training the proximity networks (proximity_train) and the driver's obstacle exposure."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.proximity.data import Dataset, DatasetSpec
from focalnav.systems.proximity.features import mask_features
from focalnav.systems.proximity.train import evaluate, predict, sequences, train_proximity_nets
from focalnav.systems.proximity.trial import ProximityTrial


def _synthetic_trial(seed: int, n: int) -> ProximityTrial:
    """A trial whose left IR reading is a smooth function of the parallax block's past."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 50.0
    drive = np.cumsum(rng.standard_normal(n)) * 0.05
    drive = np.sin(0.7 * t * (1 + seed) + drive)
    feats = rng.normal(0, 0.05, (n, 40))
    feats[:, :10] += drive[:, None]  # parallax carries the signal
    ir = np.empty((n, 3))
    ir[:, 0] = 0.45 + 0.3 * np.tanh(np.concatenate([np.zeros(3), drive[:-3]]))  # lags features
    ir[:, 1] = 0.8
    ir[:, 2] = ir[:, 0]  # symmetric, so the mirrored copies agree (they swap left and right)
    z = np.zeros(n)
    return ProximityTrial(scenario_id="proximity-train-room-a-v1", seed=seed, rate_hz=50.0, duration_s=n / 50,
                          error=0, timestamps=t, features=feats.astype(np.float32), ir=ir, ir_true=ir.copy(),
                          pose=np.zeros((n, 3)), speed=z + 1.0, collisions=z.astype(bool))


@pytest.fixture(scope="module")
def data() -> Dataset:
    trials = [_synthetic_trial(s, 120 + 20 * s) for s in range(6)]
    return Dataset(DatasetSpec(n_trials=6, n_train=4), tuple(trials[:4]), tuple(trials[4:]))


def test_training_beats_predicting_the_mean(data: Dataset) -> None:
    model = train_proximity_nets(data, mask="1000", n_hidden=4, epochs=30, side="left")
    _, Y, lengths = sequences(data.augmented().test, mask="1000", side="left")
    _, Ytr, ltr = sequences(data.augmented().train, mask="1000", side="left")
    mean = np.concatenate([Ytr[i, :n, 0] for i, n in enumerate(ltr)]).mean()
    baseline = np.mean([np.mean((Y[i, :n, 0] - mean) ** 2) for i, n in enumerate(lengths)])
    assert model.mean_test_mse < 0.5 * baseline
    assert len(model.test_mse) == 4 and model.n_train_sequences == 8  # mirrored copies
    np.testing.assert_allclose(evaluate(model, data.augmented().test), model.test_mse)
    t, sensor, est = predict(model, data.test[0])
    assert t.shape == sensor.shape == est.shape == (len(data.test[0]) - 3,)
    assert t[0] == pytest.approx(3 / 50)


def test_adam_trainer_runs(data: Dataset) -> None:
    model = train_proximity_nets(data, mask="1111", n_hidden=3, epochs=20, trainer="adam", augmented=False)
    assert model.trainer == "adam" and model.epochs == 20 and np.isfinite(model.mean_test_mse)
    assert model.n_train_sequences == 4 and model.net.n_in == 40


def test_same_sample_same_net(data: Dataset) -> None:
    a = train_proximity_nets(data, mask="0100", n_hidden=3, epochs=5, sample=1)
    b = train_proximity_nets(data, mask="0100", n_hidden=3, epochs=5, sample=1)
    c = train_proximity_nets(data, mask="0100", n_hidden=3, epochs=5, sample=2)
    assert a.net.params.tobytes() == b.net.params.tobytes() and a.test_mse == b.test_mse
    assert a.net.params.tobytes() != c.net.params.tobytes()


def test_masks_select_columns_and_lead(data: Dataset) -> None:
    tr = data.train[0]
    for mask, cols in (("1000", range(0, 10)), ("0010", range(20, 30)), ("0101", [*range(10, 20), *range(30, 40)])):
        X, Y, lengths = sequences([tr], mask=mask, side="right", lead=3)
        assert X.shape == (1, len(tr) - 3, len(cols)) and lengths[0] == len(tr) - 3
        np.testing.assert_array_equal(X[0], np.asarray(tr.features, np.float64)[:-3][:, list(cols)])
        np.testing.assert_array_equal(X[0], mask_features(np.asarray(tr.features, np.float64), mask)[:-3])
        np.testing.assert_array_equal(Y[0, :, 0], tr.ir[3:, 2])
    X, Y, lengths = sequences(data.train, mask="1111", side="centre")
    assert list(lengths) == [len(t) - 3 for t in data.train] and X.shape[1] == max(lengths)
    with pytest.raises(InputError):
        sequences([tr], mask="0000", side="left")
    with pytest.raises(InputError):
        train_proximity_nets(data, side="up")


def test_trained_net_file_round_trip(data: Dataset, tmp_path) -> None:
    from focalnav.systems.proximity.train import load_trained_net, save_trained_net

    a = train_proximity_nets(data, mask="1100", n_hidden=3, epochs=4, sample=0, side="right")
    path = save_trained_net(a, tmp_path / "net.json")
    b = load_trained_net(path)
    assert b.net.params.tobytes() == a.net.params.tobytes()
    assert (b.side, b.mask, b.n_hidden, b.lead, b.trainer, b.epochs) == (a.side, a.mask, a.n_hidden, a.lead,
                                                                        a.trainer, a.epochs)
    assert b.test_mse == a.test_mse and b.train_mse == a.train_mse
    np.testing.assert_array_equal(evaluate(b, data.test), evaluate(a, data.test))
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    with pytest.raises(InputError, match="not found"):
        load_trained_net(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InputError, match=r"bad\.json"):
        load_trained_net(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text('{"format": "something-else", "version": 1}')
    with pytest.raises(InputError, match="not a focalnav-trained-proximity-net"):
        load_trained_net(tmp_path / "other.json")


def test_cached_training_is_loaded_not_redone(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    from focalnav.core.cache import CACHE_ENV
    from focalnav.experiments.proximity import mn as proximity_mn

    spec = DatasetSpec(n_trials=2, n_train=1, min_duration_s=0.6, max_duration_s=0.6)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    proximity_mn.dataset.cache_clear()
    proximity_mn.trained_net.cache_clear()
    first = proximity_mn.trained_net(spec, "1111", 2, 0, "left", 2, "trainbr")
    assert len(list((tmp_path / "proximity-net").glob("*/net.json"))) == 1
    assert len(list((tmp_path / "proximity-dataset").glob("*/data/trial-*.npz"))) == 2
    proximity_mn.trained_net.cache_clear()
    proximity_mn.dataset.cache_clear()
    calls = []
    monkeypatch.setattr(proximity_mn, "train_proximity_nets", lambda *a, **k: calls.append(1))
    again = proximity_mn.trained_net(spec, "1111", 2, 0, "left", 2, "trainbr")
    assert calls == [] and again.net.params.tobytes() == first.net.params.tobytes()
    proximity_mn.trained_net.cache_clear()
    proximity_mn.dataset.cache_clear()
