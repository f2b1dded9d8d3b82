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


def _skipping_experiment(exp_id: str = "skip-exp-v1"):
    from focalnav.experiments.registry import Experiment, Metric, Trial, TrialSkipped, install_hint

    def run_trial(trial: Trial):
        base = [Metric("baseline", 1.0, paper=0.5, paper_kind="upper_bound")]
        if trial.key == "cnn":
            raise TrialSkipped(install_hint("torch"), base)
        return base

    return Experiment(id=exp_id, title="Skips", summary="One trial needs torch.", paper=None,
                      trials=lambda profile: [Trial("base"), Trial("cnn")], run_trial=run_trial)


def test_a_skipped_trial_is_listed_everywhere_and_the_run_is_ok(tmp_path, capsys) -> None:
    from focalnav.cli.main import main
    from focalnav.experiments import registry
    from focalnav.experiments.store import ResultStore
    from focalnav.report.html import write_report

    registry.register(_skipping_experiment())
    try:
        out = tmp_path / "run"
        summary = reproduce(out, only=["skip-exp-v1"], report_writer=write_report)
        assert summary.ok and summary.n_failed == 0
        assert summary.skips == ("skip-exp-v1/cnn: install focalnav[torch] (pip install "
                                 "torch==2.13.0 && pip install -e '.[torch]' from a clone)",)
        log = (out / "log.txt").read_text()
        assert "skip-exp-v1/cnn: skipped: install focalnav[torch]" in log
        with ResultStore.open(out / "results.sqlite") as store:
            assert [t.trial_key for t in store.skipped_trials()] == ["cnn"]
            # the parts that ran are kept, with their comparison kind
            rows = [r for r in store.rows() if r.trial_key == "cnn"]
            assert [(r.metric, r.paper_kind) for r in rows] == [("baseline", "upper_bound")]
        report = (out / "report.html").read_text()
        assert "skipped: install focalnav[torch]" in report
        # the console: exit 0 with the skip listed; --strict makes it an error
        assert main(["reproduce", "--only", "skip-exp-v1", "--out", str(tmp_path / "c"), "-q"]) == 0
        err = capsys.readouterr().err
        assert "skipped: skip-exp-v1/cnn: install focalnav[torch]" in err
        assert main(["reproduce", "--only", "skip-exp-v1", "--out", str(tmp_path / "s"), "-q",
                     "--strict"]) == 1
        assert "--strict" in capsys.readouterr().err
        # resuming runs the skipped trial again (it may run now) and replaces its rows
        again = reproduce(out, resume=True)
        assert again.n_trials == 1 and again.skips == summary.skips
    finally:
        registry.unregister("skip-exp-v1")


def test_a_version_1_store_is_read_and_migrated_on_resume(tmp_path, register_fake) -> None:
    import sqlite3

    from focalnav.experiments.store import ResultStore

    register_fake(n=2)
    out = tmp_path / "run"
    reproduce(out, only=["fake-exp-v1"])
    # make it a version-1 store: no comparison columns, the old trials CHECK
    with sqlite3.connect(out / "results.sqlite") as conn:
        for col in ("paper_kind", "paper_high", "better", "scale", "headline"):
            conn.execute(f"ALTER TABLE results DROP COLUMN {col}")
        conn.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
        conn.execute("DELETE FROM trials WHERE trial_key = 't1'")
        conn.execute("DELETE FROM results WHERE trial_key = 't1'")
    with ResultStore.open(out / "results.sqlite") as store:
        assert store.schema_version == 1
        assert {r.paper_kind for r in store.rows()} == {"point"}
    reproduce(out, resume=True)
    with ResultStore.open(out / "results.sqlite") as store:
        assert store.schema_version == 2
        assert sorted({r.trial_key for r in store.rows()}) == ["t0", "t1"]


def _looping_experiment(exp_id: str = "loop-exp-v1"):
    """Two trials, each a 4-epoch loop reporting through core.progress.ProgressLog every step
    (every_s = 0), as the trainings and data collection do every 10 s."""
    import logging

    from focalnav.core.progress import ProgressLog
    from focalnav.experiments.registry import Experiment, Metric, Trial

    def run_trial(trial: Trial):
        p = ProgressLog(logging.getLogger("focalnav.test.loop"), f"loop {trial.key}", 4, unit="epochs",
                        every_s=0.0)
        for k in range(1, 5):
            p.update(k, f"loss {1.0 / k:.2f}")
        p.finish("converged")
        return [Metric("epochs", 4.0)]

    return Experiment(id=exp_id, title="Loops", summary="Trainings with progress.", paper=None,
                      trials=lambda profile: [Trial("a"), Trial("b")], run_trial=run_trial)


def test_progress_inside_trials_reaches_the_events_the_log_and_the_live_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    import io
    import sys

    from focalnav.cli.main import main
    from focalnav.experiments import registry

    registry.register(_looping_experiment())
    try:
        events: list[Progress] = []
        out = tmp_path / "run"
        reproduce(out, only=["loop-exp-v1"], progress=events.append)
        kinds = [(e.status, e.trial_index, e.trial_key) for e in events]
        # start, 5 records of trial a (4 updates + finish), a ok, 5 of b, b ok: each record
        # attributed to the trial that was running
        assert kinds == [("start", 0, ""), *[("working", 1, "a")] * 5, ("ok", 1, "a"),
                         *[("working", 2, "b")] * 5, ("ok", 2, "b")]
        working = [e for e in events if e.status == "working"]
        assert working[1].detail.startswith("loop a: 2/4 epochs (50 %), ") and working[1].detail.endswith("; loss 0.50")
        assert working[4].detail.startswith("loop a: done, 4/4 epochs in ")
        assert working[1].format().startswith("[1/1 loop-exp-v1] trial 1/2 running a: loop a: 2/4 epochs (50 %)")
        log = (out / "log.txt").read_text()
        assert "loop b: 3/4 epochs (75 %)" in log and "loop a: done, 4/4 epochs" in log
        # the handler is gone after the run: a record now reaches nobody's callback
        import logging

        from focalnav.experiments.runner import _ProgressRecords

        assert not any(isinstance(h, _ProgressRecords) for h in logging.getLogger("focalnav").handlers)

        # the console: plain lines in a pipe, one live line on a terminal, none with -q
        assert main(["reproduce", "--only", "loop-exp-v1", "--out", str(tmp_path / "pipe")]) == 0
        err = capsys.readouterr().err.splitlines()
        assert next(line for line in err if "running" in line).startswith(
            "[1/1 loop-exp-v1] trial 1/2 running a: loop a: 1/4 epochs (25 %)")
        assert sum("running" in line for line in err) == 10

        class Terminal(io.StringIO):
            def isatty(self) -> bool:
                return True

        term = Terminal()
        monkeypatch.setattr(sys, "stderr", term)
        assert main(["reproduce", "--only", "loop-exp-v1", "--out", str(tmp_path / "tty")]) == 0
        screen = term.getvalue()
        first = screen.index("[1/1 loop-exp-v1] trial 1/2 running a: loop a: 1/4")
        last_a = screen.index("trial 1/2 ok a")
        assert "\n" not in screen[first:last_a]  # rewritten in place, not one line per record
        assert screen[first - 1] == "\r" and "running b: loop b: done" in screen
        monkeypatch.undo()
        assert main(["reproduce", "--only", "loop-exp-v1", "--out", str(tmp_path / "quiet"), "-q"]) == 0
        assert "running" not in capsys.readouterr().err
    finally:
        registry.unregister("loop-exp-v1")
