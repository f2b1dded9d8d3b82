"""Shared fixtures: a small fake experiment registered for one test and removed after it;
synthetic VO-failure patches and a tiny CNN trained on them."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from focalnav.experiments import registry
from focalnav.experiments.registry import Experiment, Metric, Trial

FAKE_ID = "fake-exp-v1"
VOFAIL_PATCH_HW = (8, 24)


def _fake_figures(rows: Sequence[object], out_dir: Path) -> list[Path]:
    from focalnav.experiments.figures import new_figure, save_png

    fig = new_figure(2.0, 1.5)
    ax = fig.add_subplot()
    values = [r.value for r in rows if r.metric == "double"]  # type: ignore[attr-defined]
    ax.plot(range(len(values)), values, "o-")
    return [save_png(fig, out_dir / "double.png", dpi=40)]


def make_fake(exp_id: str = FAKE_ID, *, n: int = 3, fail: Sequence[str] = (),
              interrupt: str | None = None, figures: Callable | None = _fake_figures,
              trials_error: bool = False) -> Experiment:
    """A fake experiment: trial ``t<i>`` has x = i and reports ``double`` = 2x (paper 2.0)."""
    def trials(profile: str) -> list[Trial]:
        if trials_error:
            raise RuntimeError("cannot make trials")
        count = n if profile == "quick" else 2 * n
        return [Trial(f"t{i}", {"x": i, "profile": profile}, seed=i) for i in range(count)]

    def run_trial(trial: Trial) -> list[Metric]:
        if trial.key in fail:
            raise ValueError(f"boom in {trial.key}")
        if trial.key == interrupt:
            raise KeyboardInterrupt
        x = float(trial.params["x"])
        return [Metric("double", 2 * x, "m", paper=2.0, note="Table 1"),
                Metric("count", x + 1)]

    return Experiment(id=exp_id, title=f"Fake experiment {exp_id}",
                      summary="Doubles numbers <for tests> & checks escaping.",
                      paper="fake-paper", trials=trials, run_trial=run_trial, figures=figures,
                      departures=("Not a real experiment.", "Paper value is invented."))


@pytest.fixture
def register_fake() -> Iterator[Callable[..., Experiment]]:
    """``register_fake(**kw)`` registers :func:`make_fake` (kw) for the test; removed after."""
    made: list[str] = []

    def _register(exp_id: str = FAKE_ID, **kwargs: object) -> Experiment:
        exp = registry.register(make_fake(exp_id, **kwargs))  # type: ignore[arg-type]
        made.append(exp.id)
        return exp

    yield _register
    for exp_id in made:
        registry.unregister(exp_id)


@pytest.fixture
def fake_factory() -> Callable[..., Experiment]:
    """:func:`make_fake` itself, for tests that build (but do not register) fake experiments."""
    return make_fake


@pytest.fixture
def result_rows() -> Callable[..., list]:
    """``result_rows(exp_id, trial_key, metrics, seed=0, params={})``: the
    :class:`~focalnav.experiments.store.ResultRow` s the store would hold for a trial's metrics,
    for calling figure functions without a run."""
    from focalnav.experiments.store import ResultRow

    def _rows(exp_id: str, trial_key: str, metrics: object, *, seed: int = 0,
              params: object = None) -> list[ResultRow]:
        return [ResultRow(experiment_id=exp_id, trial_key=trial_key, metric=m.name, value=m.value,
                          unit=m.unit, paper=m.paper, note=m.note, seed=seed, params=dict(params or {}),
                          elapsed_s=0.0, timestamp="") for m in metrics]  # type: ignore[attr-defined]

    return _rows


def _vofail_patches(n: int, seed: int, good_fraction: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = rng.random(n) < good_fraction
    flat = rng.choice([40.0, 200.0], n)[:, None, None] + rng.normal(0, 1.5, (n, *VOFAIL_PATCH_HW))
    textured = 128 + rng.normal(0, 40, (n, *VOFAIL_PATCH_HW))
    return np.clip(np.where(y[:, None, None], textured, flat), 0, 255).astype(np.uint8), y


@pytest.fixture(scope="session")
def vofail_patches() -> Callable[..., tuple[np.ndarray, np.ndarray]]:
    """``vofail_patches(n, seed, good_fraction=0.5)``: synthetic VO-failure patches (n, 8, 24)
    uint8 and labels (n,) bool -- good = textured (noise around 128), poor = flat (dark or
    bright, tiny noise)."""
    return _vofail_patches


@pytest.fixture(scope="session")
def tiny_vofail_cnn(vofail_patches):
    """A tiny CNN trained (seeded, ~2 s) on ``vofail_patches(160, 0)``; skips without PyTorch."""
    pytest.importorskip("torch")
    from focalnav.learn.vofail_cnn import CNNConfig, train_cnn

    x, y = vofail_patches(160, 0)
    return train_cnn(x, y, config=CNNConfig(width=8, cardinality=2, blocks=1, epochs=12, lr=3e-3,
                                            batch_size=32, seed=0))
