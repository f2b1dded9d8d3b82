from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from focalnav.core.errors import FocalnavError
from focalnav.experiments.registry import Experiment
from focalnav.experiments.runner import TRIALS_FAILED_KEY, Progress, RunSummary, reproduce
from focalnav.experiments.store import ResultStore


def _store(out: Path) -> ResultStore:
    return ResultStore.open(out / "results.sqlite")


def test_run_writes_store_figures_and_log(tmp_path: Path,
                                          register_fake: Callable[..., Experiment]) -> None:
    register_fake()
    events: list[Progress] = []
    out = tmp_path / "run"
    summary = reproduce(out, only=["fake-exp-v1"], progress=events.append)
    assert isinstance(summary, RunSummary) and summary.ok
    assert (summary.n_trials, summary.n_failed, summary.experiment_ids) == (3, 0, ("fake-exp-v1",))
    assert summary.report_path is None
    with _store(out) as store:
        rows = store.rows("fake-exp-v1")
        assert len(rows) == 6
        assert [r.value for r in rows if r.metric == "double"] == [0.0, 2.0, 4.0]
        assert {r.paper for r in rows if r.metric == "double"} == {2.0}
        assert store.finished_trial_keys("fake-exp-v1") == {"t0", "t1", "t2"}
        [fig] = store.figures("fake-exp-v1")
        assert fig.path == "figures/fake-exp-v1/double.png"
        [run] = store.runs()
        assert (run.status, run.profile) == ("finished", "quick")
    assert (out / fig.path).read_bytes().startswith(b"\x89PNG")
    log = (out / "log.txt").read_text()
    assert "fake-exp-v1/t2: ok" in log
    statuses = [e.status for e in events]
    assert statuses == ["start", "ok", "ok", "ok", "figures"]
    assert "[1/1 fake-exp-v1] trial 2/3 ok t1" in events[2].format()


def test_full_profile_and_report_writer(tmp_path: Path,
                                        register_fake: Callable[..., Experiment]) -> None:
    register_fake()
    seen: list[Path] = []

    def writer(run_dir: Path) -> Path:
        seen.append(run_dir)
        return run_dir / "report.html"

    summary = reproduce(tmp_path / "r", profile="full", only=["fake-exp-v1"],
                        report_writer=writer, command="focalnav reproduce --full")
    assert summary.n_trials == 6 and seen == [tmp_path / "r"]
    assert summary.report_path == tmp_path / "r" / "report.html"
    with _store(tmp_path / "r") as store:
        assert store.runs()[0].command == "focalnav reproduce --full"
        assert store.rows()[0].params["profile"] == "full"


def test_failing_trial_is_recorded_and_run_goes_on(
        tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    register_fake(fail=("t1",))
    register_fake("fake-second-v1")
    summary = reproduce(tmp_path / "r", only=["fake-exp-v1", "fake-second-v1"])
    assert not summary.ok and summary.n_failed == 1 and summary.n_trials == 6
    assert summary.failures == ("fake-exp-v1/t1: ValueError: boom in t1",)
    with _store(tmp_path / "r") as store:
        assert store.finished_trial_keys("fake-exp-v1") == {"t0", "t2"}
        assert store.finished_trial_keys("fake-second-v1") == {"t0", "t1", "t2"}
        [failed] = store.failed_trials()
        assert failed.error == "ValueError: boom in t1"
    assert "Traceback" in (tmp_path / "r" / "log.txt").read_text()


def test_keyboard_interrupt_keeps_finished_trials(
        tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    register_fake(interrupt="t2")
    with pytest.raises(KeyboardInterrupt):
        reproduce(tmp_path / "r", only=["fake-exp-v1"])
    with _store(tmp_path / "r") as store:
        assert store.finished_trial_keys("fake-exp-v1", include_failed=True) == {"t0", "t1"}
        assert len(store.rows()) == 4
        assert store.runs()[0].status == "interrupted"
    assert "interrupted" in (tmp_path / "r" / "log.txt").read_text()


def test_refuses_to_overwrite_results(tmp_path: Path,
                                      register_fake: Callable[..., Experiment]) -> None:
    register_fake()
    reproduce(tmp_path / "r", only=["fake-exp-v1"])
    before = (tmp_path / "r" / "results.sqlite").read_bytes()
    with pytest.raises(FocalnavError, match="already holds results"):
        reproduce(tmp_path / "r", only=["fake-exp-v1"])
    assert (tmp_path / "r" / "results.sqlite").read_bytes() == before


def test_bad_selection(tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    register_fake()
    with pytest.raises(FocalnavError, match="unknown experiment 'nope-v1'"):
        reproduce(tmp_path / "a", only=["nope-v1"])
    with pytest.raises(FocalnavError, match="unknown profile"):
        reproduce(tmp_path / "b", profile="medium", only=["fake-exp-v1"])
    with pytest.raises(FocalnavError, match="no experiments selected"):
        reproduce(tmp_path / "c", only=[])
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_duplicates_in_only_run_once(tmp_path: Path,
                                     register_fake: Callable[..., Experiment]) -> None:
    register_fake()
    summary = reproduce(tmp_path / "r", only=["fake-exp-v1", "fake-exp-v1"])
    assert summary.experiment_ids == ("fake-exp-v1",)


def test_figure_and_trials_errors_are_recorded(
        tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    def bad_figures(rows: object, out_dir: Path) -> list[Path]:
        raise RuntimeError("no plot today")

    register_fake(figures=bad_figures)
    register_fake("fake-notrials-v1", trials_error=True)
    summary = reproduce(tmp_path / "r", only=["fake-exp-v1", "fake-notrials-v1"])
    assert summary.figure_errors == ("fake-exp-v1: RuntimeError: no plot today",)
    assert summary.failures == (
        f"fake-notrials-v1/{TRIALS_FAILED_KEY}: RuntimeError: cannot make trials",)
    assert not summary.ok
    with _store(tmp_path / "r") as store:
        [fig] = store.figures("fake-exp-v1")
        assert fig.path is None and "no plot today" in (fig.error or "")
        assert len(store.rows("fake-exp-v1")) == 6


def test_figure_outside_run_dir_is_an_error(
        tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    stray = tmp_path / "stray.png"
    stray.write_bytes(b"\x89PNG")
    register_fake(figures=lambda rows, out_dir: [stray])
    summary = reproduce(tmp_path / "r", only=["fake-exp-v1"])
    assert "outside the run folder" in summary.figure_errors[0]


def test_bad_metrics_fail_the_trial(tmp_path: Path, register_fake: Callable[..., Experiment],
                                    fake_factory: Callable[..., Experiment]) -> None:
    import dataclasses

    from focalnav.experiments import registry

    exp = dataclasses.replace(fake_factory("fake-badmetric-v1"),
                              run_trial=lambda t: [1.0], figures=None)
    registry.register(exp)
    try:
        summary = reproduce(tmp_path / "r", only=["fake-badmetric-v1"])
    finally:
        registry.unregister("fake-badmetric-v1")
    assert summary.n_failed == 3 and "Metric objects" in summary.failures[0]
