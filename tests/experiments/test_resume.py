"""Resuming a run: interrupted (in process, and a killed process) runs resumed end with the
same tables as uninterrupted ones; failed trials are retried; mismatches are refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from focalnav.core.errors import FocalnavError
from focalnav.experiments import registry
from focalnav.experiments.registry import Experiment
from focalnav.experiments.runner import reproduce
from focalnav.experiments.store import ResultStore


def _table(out: Path) -> list[tuple]:
    """The stored results without times: what must not depend on interruptions."""
    with ResultStore.open(out / "results.sqlite") as store:
        return sorted((r.experiment_id, r.trial_key, r.metric, r.value, r.unit, r.paper, r.note, r.seed,
                       tuple(sorted(r.params.items()))) for r in store.rows())


def test_interrupted_then_resumed_equals_uninterrupted(
        tmp_path: Path, register_fake: Callable[..., Experiment], fake_factory: Callable[..., Experiment]) -> None:
    register_fake(n=5)
    reproduce(tmp_path / "whole", only=["fake-exp-v1"])
    registry.unregister("fake-exp-v1")
    registry.register(fake_factory(n=5, interrupt="t3"))
    with pytest.raises(KeyboardInterrupt):
        reproduce(tmp_path / "cut", only=["fake-exp-v1"])
    registry.unregister("fake-exp-v1")
    registry.register(fake_factory(n=5))
    events = []
    summary = reproduce(tmp_path / "cut", resume=True, progress=events.append)
    assert summary.n_trials == 2 and summary.n_skipped == 3 and summary.ok
    assert [e.trial_key for e in events if e.status == "stored"] == ["t0", "t1", "t2"]
    assert _table(tmp_path / "cut") == _table(tmp_path / "whole")
    with ResultStore.open(tmp_path / "cut" / "results.sqlite") as store:
        assert [r.status for r in store.runs()] == ["interrupted", "finished"]
        assert [f.path for f in store.figures("fake-exp-v1")] == ["figures/fake-exp-v1/double.png"]
    # resuming a finished run runs nothing and changes no result
    again = reproduce(tmp_path / "cut", resume=True)
    assert again.n_trials == 0 and again.n_skipped == 5
    assert _table(tmp_path / "cut") == _table(tmp_path / "whole")


def test_resume_retries_failed_trials(tmp_path: Path, register_fake: Callable[..., Experiment],
                                      fake_factory: Callable[..., Experiment]) -> None:
    register_fake(n=3, fail=("t1",))
    first = reproduce(tmp_path / "r", only=["fake-exp-v1"])
    assert first.n_failed == 1
    registry.unregister("fake-exp-v1")
    registry.register(fake_factory(n=3))
    second = reproduce(tmp_path / "r", resume=True)
    assert second.n_trials == 1 and second.n_failed == 0
    with ResultStore.open(tmp_path / "r" / "results.sqlite") as store:
        assert store.finished_trial_keys("fake-exp-v1") == {"t0", "t1", "t2"}
        assert store.failed_trials() == ()
    assert "boom in t1" in (tmp_path / "r" / "log.txt").read_text()  # the earlier error is logged


def test_resume_refusals(tmp_path: Path, register_fake: Callable[..., Experiment],
                         fake_factory: Callable[..., Experiment]) -> None:
    with pytest.raises(FocalnavError, match="nothing to resume"):
        reproduce(tmp_path / "none", resume=True)
    register_fake(n=2)
    reproduce(tmp_path / "r", only=["fake-exp-v1"])
    before = (tmp_path / "r" / "results.sqlite").read_bytes()
    with pytest.raises(FocalnavError, match="cannot resume it as 'full'"):
        reproduce(tmp_path / "r", resume=True, profile="full")
    assert (tmp_path / "r" / "results.sqlite").read_bytes() == before  # refused before writing
    # an experiment whose trials changed meaning under the same key is refused
    registry.unregister("fake-exp-v1")
    changed = fake_factory(n=2)
    registry.register(Experiment(**{**changed.__dict__, "trials": lambda p: [
        type(t)(t.key, {**t.params, "x": 10 + i}, t.seed) for i, t in enumerate(changed.trials(p))]}))
    with pytest.raises(FocalnavError, match="other parameters"):
        reproduce(tmp_path / "r", resume=True)
    with ResultStore.open(tmp_path / "r" / "results.sqlite") as store:
        assert len(store.rows()) == 4


_SCRIPT = """
import sys, time
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.experiments.runner import reproduce

def trials(profile):
    return [Trial(f"t{i}", {"x": i}, seed=i) for i in range(6)]

def run_trial(trial):
    if trial.key == "t3" and sys.argv[2] == "hang":
        open(sys.argv[3], "w").close()  # tell the test we are half-way
        time.sleep(60)
    return [Metric("square", float(trial.params["x"]) ** 2, "m^2")]

register(Experiment(id="slow-exp-v1", title="slow", summary="squares slowly", paper=None,
                    trials=trials, run_trial=run_trial))
reproduce(sys.argv[1], only=["slow-exp-v1"], resume=sys.argv[2] == "resume")
"""


def test_killed_process_resumes_to_the_same_tables(tmp_path: Path) -> None:
    script = tmp_path / "slow.py"
    script.write_text(textwrap.dedent(_SCRIPT))
    flag = tmp_path / "half-way"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "run"), "hang", str(flag)], env=env)
    try:
        deadline = time.monotonic() + 60
        while not flag.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "the run did not get half-way"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    with ResultStore.open(tmp_path / "run" / "results.sqlite") as store:
        assert store.finished_trial_keys("slow-exp-v1", include_failed=True) == {"t0", "t1", "t2"}
        assert store.runs()[0].status == "running"  # killed: it never recorded its end
    subprocess.run([sys.executable, str(script), str(tmp_path / "run"), "resume", ""], env=env, check=True,
                   timeout=120)
    subprocess.run([sys.executable, str(script), str(tmp_path / "whole"), "plain", ""], env=env, check=True,
                   timeout=120)
    assert _table(tmp_path / "run") == _table(tmp_path / "whole")


@pytest.mark.parametrize("resume", [False, True])
def test_a_zero_byte_store_blocks_neither_out_nor_resume(tmp_path: Path, register_fake, resume: bool) -> None:
    """An older focalnav that failed before its first write left an empty results.sqlite."""
    register_fake()
    out = tmp_path / "run"
    out.mkdir()
    (out / "results.sqlite").write_bytes(b"")
    summary = reproduce(out, only=["fake-exp-v1"], resume=resume)
    assert summary.ok and summary.n_trials > 0
    assert (out / "results.sqlite").stat().st_size > 0


def test_a_run_folder_holding_user_files_is_refused(tmp_path: Path, register_fake) -> None:
    from focalnav.core.output import OutputExistsError

    register_fake()
    out = tmp_path / "r"
    out.mkdir()
    (out / "report.html").write_text("mine")
    with pytest.raises(OutputExistsError, match="not empty"):
        reproduce(out, only=["fake-exp-v1"])
    assert sorted(p.name for p in out.iterdir()) == ["report.html"]
    assert reproduce(out, only=["fake-exp-v1"], overwrite=True).ok
