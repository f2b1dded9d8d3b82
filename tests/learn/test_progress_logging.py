"""Long loops (trainings, data collection) log progress with an ETA through stdlib logging."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from focalnav.core import progress as progress_module
from focalnav.core.progress import PROGRESS_ATTR
from focalnav.learn.adam import train_adam
from focalnav.learn.recurrent import LayerRecurrentNet
from focalnav.learn.trainbr import trainbr


@pytest.fixture
def every_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """A record at every step (the default waits 10 s between records)."""
    monkeypatch.setattr(progress_module, "DEFAULT_EVERY_S", 0.0)


def _progress(caplog: pytest.LogCaptureFixture, logger: str) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == logger and getattr(r, PROGRESS_ATTR, False)]


def _data(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(3, 40, 1))
    y = np.zeros_like(u)
    for t in range(1, 40):
        y[:, t] = 0.8 * y[:, t - 1] + 0.2 * u[:, t]
    return u, y


def test_trainbr_logs_epochs_with_eta(every_step: None, caplog: pytest.LogCaptureFixture) -> None:
    u, y = _data()
    with caplog.at_level(logging.INFO, logger="focalnav"):
        result = trainbr(LayerRecurrentNet.create(1, 3, 1, rng=0), u, y, epochs=5)
    lines = _progress(caplog, "focalnav.learn.trainbr")
    n_params = len(result.params)
    assert lines[0].startswith(f"trainbr ({n_params} parameters, 3 sequences): 1/5 epochs (20 %)")
    assert "ETA" in lines[0] and "F " in lines[0]
    assert len(lines) == result.epochs + 1  # one per accepted epoch, and the last line
    assert lines[-1].startswith(f"trainbr ({n_params} parameters, 3 sequences): done, {result.epochs}/5 epochs")
    assert lines[-1].endswith(f"stopped by {result.stop_reason}")


def test_adam_logs_epochs(every_step: None, caplog: pytest.LogCaptureFixture) -> None:
    u, y = _data()
    with caplog.at_level(logging.INFO, logger="focalnav"):
        train_adam(LayerRecurrentNet.create(1, 3, 1, rng=0), u, y, epochs=4)
    lines = _progress(caplog, "focalnav.learn.adam")
    assert [line.split(": ")[1].split(" (")[0] for line in lines[:4]] == ["1/4 epochs", "2/4 epochs",
                                                                          "3/4 epochs", "4/4 epochs"]
    assert "ETA" in lines[0] and lines[-1].endswith("stopped by epochs")


def test_default_rate_keeps_short_trainings_silent(caplog: pytest.LogCaptureFixture) -> None:
    u, y = _data()
    with caplog.at_level(logging.INFO, logger="focalnav"):
        trainbr(LayerRecurrentNet.create(1, 3, 1, rng=0), u, y, epochs=3)
    assert _progress(caplog, "focalnav.learn.trainbr") == []


def test_cnn_training_logs_epochs(every_step: None, caplog: pytest.LogCaptureFixture) -> None:
    pytest.importorskip("torch")
    from focalnav.learn.vofail_cnn import CNNConfig, train_cnn

    rng = np.random.default_rng(0)
    x = rng.uniform(0, 255, (24, 16, 16)).astype(np.float32)
    y = np.arange(24) % 2 == 0
    cfg = CNNConfig(width=8, cardinality=2, blocks=1, epochs=2, batch_size=8, seed=0)
    with caplog.at_level(logging.INFO, logger="focalnav"):
        train_cnn(x, y, x[:8], y[:8], cfg)
    lines = _progress(caplog, "focalnav.learn.vofail_cnn")
    assert lines[0].startswith("CNN training (24 patches): 1/2 epochs (50 %)") and "validation accuracy" in lines[0]
    assert lines[-1].startswith("CNN training (24 patches): done, 2/2 epochs")


def test_data_collection_logs_seconds_driven(every_step: None, tmp_path, caplog: pytest.LogCaptureFixture) -> None:
    from focalnav.systems.proximity.data import DatasetSpec, collect_dataset

    spec = DatasetSpec(n_trials=2, n_train=1, min_duration_s=0.3, max_duration_s=0.4, seed=1)
    with caplog.at_level(logging.INFO, logger="focalnav"):
        collect_dataset(spec, tmp_path / "d")
    lines = _progress(caplog, "focalnav.systems.proximity.data")
    assert lines[0].startswith("proximity data set (2 of 2 trials to collect): ") and "s driven" in lines[0]
    assert "trial 1/2" in lines[0] and lines[-1].startswith("proximity data set (2 of 2 trials to collect): done")
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="focalnav"):
        collect_dataset(spec, tmp_path / "d")  # everything on disk: nothing to drive
    assert _progress(caplog, "focalnav.systems.proximity.data")[0].startswith(
        "proximity data set (0 of 2 trials to collect): done")
