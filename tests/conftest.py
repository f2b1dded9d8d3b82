"""Shared fixtures: a small fake experiment registered for one test and removed after it."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest

from focalnav.experiments import registry
from focalnav.experiments.registry import Experiment, Metric, Trial

FAKE_ID = "fake-exp-v1"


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
