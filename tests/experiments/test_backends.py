"""Backends: in-process, a local process pool and Ray store the same tables; a trial that raises
is recorded and the run goes on; a worker killed mid-trial is retried, and recorded as failed
when its retries run out; bad backends and unreachable Ray addresses are clear errors."""

from __future__ import annotations

import os
import signal
import socket
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from focalnav.cli.main import main
from focalnav.core.errors import FocalnavError
from focalnav.experiments import registry
from focalnav.experiments.backends import LocalPoolBackend, make_backend
from focalnav.experiments.registry import Experiment, Metric, Trial
from focalnav.experiments.runner import reproduce, sort_rows, trial_order
from focalnav.experiments.store import ResultStore

REAL_ID = "ppa-kernels-v1"  # a real experiment: 24 quick trials of about 0.1 s


def _rows(out: Path) -> list[tuple]:
    """Stored rows in trial order, without times (what must not depend on the backend).

    Metrics that measure this machine's wall-clock time (note "host time ...") differ between
    any two runs, on any backend: their values are left out, their rows kept."""
    with ResultStore.open(out / "results.sqlite") as store:
        rows = []
        for exp in store.experiments():
            order = trial_order(store, exp.experiment_id)
            assert order, "the run records its trial order"
            rows += [(r.experiment_id, r.trial_key, r.metric,
                      None if r.note.startswith("host time") else r.value, r.unit, r.paper, r.note,
                      r.seed, tuple(sorted(r.params.items())))
                     for r in sort_rows(store.rows(exp.experiment_id), order)]
        return rows


def _trials(out: Path) -> list[tuple]:
    with ResultStore.open(out / "results.sqlite") as store:
        return sorted((t.experiment_id, t.trial_key, t.status, t.error, t.seed)
                      for t in store.iter_trials())


@pytest.fixture
def ray_local() -> Iterator[object]:
    ray = pytest.importorskip("ray", reason='Ray is not installed (pip install "focalnav[ray]")')
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    except Exception as exc:  # this machine cannot run Ray at all (not focalnav's fault)
        pytest.skip(f"cannot start a local Ray instance here: {type(exc).__name__}: {exc}")
    try:
        yield ray
    finally:
        ray.shutdown()


def test_local_pool_and_ray_store_the_same_tables_as_in_process(tmp_path: Path, ray_local) -> None:
    seq = reproduce(tmp_path / "seq", only=[REAL_ID])
    pool = reproduce(tmp_path / "pool", only=[REAL_ID], workers=2)
    on_ray = reproduce(tmp_path / "ray", only=[REAL_ID], backend="ray")
    assert seq.ok and pool.ok and on_ray.ok, (seq.failures, pool.failures, on_ray.failures)
    assert seq.n_trials == pool.n_trials == on_ray.n_trials == 24
    assert pool.backend == "local (2 workers)" and on_ray.backend.startswith("ray")
    whole = _rows(tmp_path / "seq")
    assert len(whole) > 24 and sum(r[3] is None for r in whole) <= len(whole) // 5
    assert _rows(tmp_path / "pool") == whole
    assert _rows(tmp_path / "ray") == whole
    assert _trials(tmp_path / "ray") == _trials(tmp_path / "seq")
    # on Ray too, a trial that raises comes back as failed with its error, the others as ok
    exp = registry.get(REAL_ID)
    good = exp.trials("quick")[0]
    bad = Trial("bad", {**good.params, "kernel": "no-such-kernel"}, seed=0)
    with make_backend("ray") as backend:
        got = sorted(backend.run(exp, [good, bad, good]), key=lambda r: r.index)
    assert [r.status for r in got] == ["ok", "failed", "ok"]
    assert got[1].error.startswith("InputError: unknown kernel 'no-such-kernel'")
    def untimed(r):
        return [m for m in r.metrics if not m.note.startswith("host time")]

    assert untimed(got[0]) == untimed(got[2]) and untimed(got[0])  # same trial, same metrics


def _fake(exp_id: str, run: Callable[[Trial], list[Metric]], n: int = 4) -> Experiment:
    return Experiment(id=exp_id, title="fake", summary="a fake experiment for backends",
                      paper=None, trials=lambda p: [Trial(f"t{i}", {"x": i}, seed=i) for i in range(n)],
                      run_trial=run)


@pytest.fixture
def registered() -> Iterator[Callable[[Experiment], Experiment]]:
    made: list[str] = []

    def _reg(exp: Experiment) -> Experiment:
        made.append(exp.id)
        return registry.register(exp)

    yield _reg
    for exp_id in made:
        registry.unregister(exp_id)


def test_pool_records_a_trial_that_raises_and_goes_on(tmp_path: Path, registered) -> None:
    def run(trial: Trial) -> list[Metric]:
        if trial.key == "t1":
            raise ValueError("bad x")
        return [Metric("x", float(trial.params["x"]))]

    registered(_fake("raising-exp-v1", run))
    summary = reproduce(tmp_path / "r", only=["raising-exp-v1"], workers=2)
    assert summary.n_trials == 4 and summary.n_failed == 1
    assert summary.failures == ("raising-exp-v1/t1: ValueError: bad x",)
    assert summary.worker_deaths == ()  # a trial that raises is not a dead worker, no retry
    with ResultStore.open(tmp_path / "r" / "results.sqlite") as store:
        assert store.finished_trial_keys("raising-exp-v1") == {"t0", "t2", "t3"}
        assert [(t.trial_key, t.error) for t in store.failed_trials()] == [("t1", "ValueError: bad x")]
    assert "bad x" in (tmp_path / "r" / "log.txt").read_text()
    # resumed on the pool once the bug is fixed, it ends like an uninterrupted run
    registry.unregister("raising-exp-v1")
    registry.register(_fake("raising-exp-v1", lambda t: [Metric("x", float(t.params["x"]))]))
    again = reproduce(tmp_path / "r", resume=True, workers=2)
    assert again.n_trials == 1 and again.n_skipped == 3 and again.ok
    assert _rows(tmp_path / "r") == [("raising-exp-v1", f"t{i}", "x", float(i), "", None, "", i,
                                      (("x", i),)) for i in range(4)]


def test_a_worker_killed_mid_trial_is_retried_and_then_recorded(tmp_path: Path, registered) -> None:
    marker = tmp_path / "t1-was-killed-once"

    def run(trial: Trial) -> list[Metric]:
        if trial.key == "t1" and not marker.exists():
            marker.touch()
            os.kill(os.getpid(), signal.SIGKILL)  # dies once, mid-trial
        if trial.key == "t2":
            os.kill(os.getpid(), signal.SIGKILL)  # dies every time
        return [Metric("x", float(trial.params["x"]))]

    registered(_fake("dying-exp-v1", run))
    summary = reproduce(tmp_path / "r", only=["dying-exp-v1"], workers=2, max_retries=1)
    assert summary.n_trials == 4 and summary.n_failed == 1
    assert len(summary.worker_deaths) == 3  # t1 once, t2 on both of its attempts
    assert sum(d.startswith("dying-exp-v1/t1:") for d in summary.worker_deaths) == 1
    assert all("exit code -9" in d for d in summary.worker_deaths)
    with ResultStore.open(tmp_path / "r" / "results.sqlite") as store:
        assert store.finished_trial_keys("dying-exp-v1") == {"t0", "t1", "t3"}
        (failed,) = store.failed_trials()
        assert failed.trial_key == "t2" and failed.error.startswith(
            "WorkerDied: the worker died on each of 2 attempts")
        assert [r.value for r in store.rows()] and len(store.rows()) == 3  # no partial rows
    log = (tmp_path / "r" / "log.txt").read_text()
    assert "dying-exp-v1/t1: 2 attempts" in log


def test_pool_backend_is_reusable_across_experiments_and_closes(registered) -> None:
    exp = registered(_fake("square-exp-v1", lambda t: [Metric("sq", float(t.params["x"]) ** 2)], n=6))
    trials = list(exp.trials("quick"))
    with LocalPoolBackend(2) as pool:
        first = sorted((r.index, r.metrics[0].value) for r in pool.run(exp, trials))
        second = sorted((r.index, r.metrics[0].value) for r in pool.run(exp, trials[:2]))
        stopped = pool.run(exp, trials)
        next(stopped)
        stopped.close()  # the caller stops early: the worker still busy is stopped
        assert len(pool._busy) == 0 and len(pool._idle) >= 1
        third = sorted((r.index, r.metrics[0].value) for r in pool.run(exp, trials[3:]))
        workers = [w.proc for w in pool._idle]
    assert first == [(i, float(i * i)) for i in range(6)] and second == first[:2]
    assert third == [(i, float((i + 3) ** 2)) for i in range(3)]
    assert len(workers) == 2 and not any(p.is_alive() for p in workers)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_backends_are_clear_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       register_fake, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(FocalnavError, match="unknown backend 'dask'"):
        make_backend("dask")
    with pytest.raises(FocalnavError, match="workers must be a positive integer"):
        make_backend("local", workers=0)
    with pytest.raises(FocalnavError, match="ray backend only"):
        make_backend("local", address="127.0.0.1:6379")
    register_fake(n=2)
    with pytest.raises(FocalnavError, match="unknown backend"):
        reproduce(tmp_path / "x", only=["fake-exp-v1"], backend="dask")
    assert not (tmp_path / "x").exists()  # refused before the run folder was made
    port = _closed_port()
    if "ray" in sys.modules or _has_ray():
        with pytest.raises(FocalnavError, match=f"cannot reach a Ray cluster at 127.0.0.1:{port}"):
            make_backend("ray", address=f"127.0.0.1:{port}")
        code = main(["reproduce", "--only", "fake-exp-v1", "--out", str(tmp_path / "y"),
                     "--backend", "ray", "--address", f"127.0.0.1:{port}"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and err[0].startswith("focalnav: error: cannot reach")
    code = main(["reproduce", "--only", "fake-exp-v1", "--out", str(tmp_path / "z"),
                 "--workers", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == ["focalnav: error: workers must be a positive integer, got 0"]
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    with pytest.raises(FocalnavError, match=r'needs Ray: pip install "focalnav\[ray\]"'):
        make_backend("ray")


def _has_ray() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def test_interrupted_pool_run_resumes_to_the_same_tables(tmp_path: Path, registered) -> None:
    import multiprocessing

    registered(_fake("square-exp-v1", lambda t: [Metric("sq", float(t.params["x"]) ** 2)], n=8))
    reproduce(tmp_path / "whole", only=["square-exp-v1"])

    stored: list[str] = []

    def stop_after_three(event) -> None:  # Ctrl-C in the parent once 3 trials are stored
        if event.status == "ok":
            stored.append(event.trial_key)
            if len(stored) == 3:
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        reproduce(tmp_path / "cut", only=["square-exp-v1"], workers=2, progress=stop_after_three)
    assert multiprocessing.active_children() == []  # the pool's workers were stopped
    with ResultStore.open(tmp_path / "cut" / "results.sqlite") as store:
        assert len(store.finished_trial_keys("square-exp-v1")) == 3
        assert store.runs()[-1].status == "interrupted"
    again = reproduce(tmp_path / "cut", resume=True, workers=2)
    assert again.n_trials == 5 and again.n_skipped == 3 and again.ok
    assert _rows(tmp_path / "cut") == _rows(tmp_path / "whole")


_KILL_SCRIPT = """
import os, sys, time
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.experiments.runner import reproduce

def trials(profile):
    return [Trial(f"t{i}", {"x": i}, seed=i) for i in range(8)]

def run_trial(trial):
    if trial.key == "t2" and sys.argv[2] == "hang":
        with open(sys.argv[3] + ".tmp", "w") as fh:
            fh.write(str(os.getpid()))
        os.replace(sys.argv[3] + ".tmp", sys.argv[3])  # tell the test which worker hangs
        time.sleep(60)
    return [Metric("cube", float(trial.params["x"]) ** 3, "m^3")]

register(Experiment(id="cube-exp-v1", title="cube", summary="cubes on a pool", paper=None,
                    trials=trials, run_trial=run_trial))
reproduce(sys.argv[1], only=["cube-exp-v1"], resume=sys.argv[2] == "resume", workers=2)
"""


def test_killed_pool_run_resumes_to_the_same_tables(tmp_path: Path) -> None:
    import subprocess
    import textwrap
    import time

    script = tmp_path / "cube.py"
    script.write_text(textwrap.dedent(_KILL_SCRIPT))
    flag = tmp_path / "hanging-worker-pid"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "run"), "hang", str(flag)], env=env)
    worker_pid = None
    try:
        deadline = time.monotonic() + 60
        while not flag.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "the run did not get to t2"
            time.sleep(0.05)
        worker_pid = int(flag.read_text())
        # let the other worker finish the rest (every trial but t2), then kill the parent
        while time.monotonic() < deadline:
            with ResultStore.open(tmp_path / "run" / "results.sqlite") as store:
                if len(store.finished_trial_keys("cube-exp-v1")) == 7:
                    break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        if worker_pid is not None:
            try:
                os.kill(worker_pid, signal.SIGKILL)  # the orphaned worker of this test
            except ProcessLookupError:
                pass
    with ResultStore.open(tmp_path / "run" / "results.sqlite") as store:
        assert store.finished_trial_keys("cube-exp-v1", include_failed=True) == {
            f"t{i}" for i in range(8) if i != 2}
        assert len(store.rows()) == 7  # one row per finished trial, none of t2
        assert store.runs()[0].status == "running"  # killed: it never recorded its end
    subprocess.run([sys.executable, str(script), str(tmp_path / "run"), "resume", ""], env=env, check=True,
                   timeout=120)
    subprocess.run([sys.executable, str(script), str(tmp_path / "whole"), "plain", ""], env=env, check=True,
                   timeout=120)
    assert _rows(tmp_path / "run") == _rows(tmp_path / "whole")


_ORPHAN_SCRIPT = """
import os, sys, time
from focalnav.experiments import registry
from focalnav.experiments.backends import LocalPoolBackend
from focalnav.experiments.registry import Experiment, Metric, Trial

def run_trial(trial):
    with open(sys.argv[1], "w") as fh:
        fh.write(str(os.getpid()))
    time.sleep(120)  # a long trial: the worker must not finish it once the parent is gone
    return [Metric("x", 1.0)]

exp = registry.register(Experiment(id="orphan-test-v1", title="t", summary="s", paper=None,
                                   trials=lambda profile: [Trial("t0")], run_trial=run_trial))
with LocalPoolBackend(1) as backend:
    list(backend.run(exp, [Trial("t0")]))
"""


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL and getppid re-parenting are POSIX")
def test_pool_worker_stops_within_1s_when_the_parent_is_killed(tmp_path: Path) -> None:
    import subprocess
    import time

    pid_file = tmp_path / "worker.pid"
    with subprocess.Popen([sys.executable, "-c", _ORPHAN_SCRIPT, str(pid_file)]) as parent:
        deadline = time.monotonic() + 60
        while not (pid_file.exists() and pid_file.read_text()):
            assert time.monotonic() < deadline, "the worker never started its trial"
            assert parent.poll() is None, "the parent exited early"
            time.sleep(0.05)
        worker = int(pid_file.read_text())
        parent.kill()
        parent.wait()
        t_kill = time.monotonic()

    def alive(pid: int) -> bool:
        try:
            with open(f"/proc/{pid}/stat") as fh:  # a zombie (exited, not yet reaped) is not running
                return fh.read().split(")")[-1].split()[0] != "Z"
        except FileNotFoundError:
            return False

    if not Path("/proc").is_dir():
        pytest.skip("needs /proc to watch the worker")
    while alive(worker) and time.monotonic() - t_kill < 5:
        time.sleep(0.02)
    stopped_after = time.monotonic() - t_kill
    assert not alive(worker)
    assert stopped_after < 1.0, f"worker outlived its parent by {stopped_after:.2f} s"


def test_progress_inside_pool_workers_reaches_the_events_with_its_trial(tmp_path: Path,
                                                                         registered) -> None:
    """Trials in worker processes report their loops' progress like in-process trials: each
    record comes back over the worker's pipe, attributed to the trial that logged it."""
    import logging

    from focalnav.core.progress import ProgressLog

    def run(trial: Trial) -> list[Metric]:
        p = ProgressLog(logging.getLogger("focalnav.test.pool"), f"loop {trial.key}", 3,
                        unit="epochs", every_s=0.0)
        for k in range(1, 4):
            p.update(k)
        p.finish()
        return [Metric("x", float(trial.params["x"]))]

    registered(_fake("pool-progress-exp-v1", run, n=3))
    events = []
    summary = reproduce(tmp_path / "r", only=["pool-progress-exp-v1"], workers=2,
                        progress=events.append)
    assert summary.ok and summary.n_trials == 3
    working = [e for e in events if e.status == "working"]
    # 3 updates + the finish line per trial, each with the key of the trial that logged it
    assert sorted((e.trial_key, e.trial_index) for e in working) == sorted(
        [(f"t{i}", i + 1) for i in range(3)] * 4)
    for e in working:
        assert e.detail.startswith(f"loop {e.trial_key}: "), e.detail
    # every trial's lines come before its result
    for key in ("t0", "t1", "t2"):
        done = next(k for k, e in enumerate(events) if e.trial_key == key and e.status == "ok")
        assert all(k < done for k, e in enumerate(events) if e.trial_key == key and e.status == "working")
    # nothing of it changes the stored results
    assert _rows(tmp_path / "r") == [("pool-progress-exp-v1", f"t{i}", "x", float(i), "", None, "",
                                      i, (("x", i),)) for i in range(3)]


def test_pool_workers_do_not_call_the_parents_progress_callback(tmp_path: Path, registered) -> None:
    """The progress callback runs in the parent only: a forked worker's copy of the runner's
    handler must not call it (it would print on the shared terminal with a stale trial key)."""
    import logging

    from focalnav.core.progress import ProgressLog

    def run(trial: Trial) -> list[Metric]:
        ProgressLog(logging.getLogger("focalnav.test.pool"), f"loop {trial.key}", 1, every_s=0.0).update(1)
        return [Metric("x", float(trial.params["x"]))]

    parent, strays = os.getpid(), tmp_path / "strays.txt"

    def progress(event) -> None:
        if os.getpid() != parent:  # a worker process: record it where the parent can read it
            with open(strays, "a") as f:
                f.write(f"{os.getpid()} {event.trial_key} {event.detail}\n")

    registered(_fake("pool-stray-progress-exp-v1", run, n=2))
    assert reproduce(tmp_path / "r", only=["pool-stray-progress-exp-v1"], workers=2, progress=progress).ok
    assert not strays.exists(), strays.read_text()
