"""Where trials run: in this process, in a local pool of worker processes, or on a Ray cluster.

A backend takes one experiment's pending trials and yields one :class:`TaskResult` per trial as
each finishes (in completion order, which may differ from trial order). Workers only *compute*:
they return the trial's metrics or its error message; the parent process (the runner) validates
the metrics and writes every result to the store, one transaction per trial. Because a trial is
a pure function of its :class:`~focalnav.experiments.registry.Trial` (all randomness from its
seed), the stored tables do not depend on the backend, the number of workers or the order in
which trials finish.

Backends
--------
``local`` with ``workers=1`` (the default)
    Trials run one after another in this process, exactly as before backends existed
    (experiments registered at run time, e.g. by tests, work; ``KeyboardInterrupt`` in a trial
    propagates).
``local`` with ``workers=N > 1``
    A pool of N worker processes (started with ``fork`` where the platform has it, so
    experiments registered in this process exist in the workers too; ``spawn`` elsewhere, where
    only experiments of :data:`focalnav.experiments.EXPERIMENT_MODULES` exist). A worker that
    dies while running a trial (killed, out of memory, a segfault) is replaced and the trial is
    run again, at most ``max_retries`` more times; after that the trial is stored as failed with
    the workers' exit codes. A trial that *raises* is not retried: it is stored as failed.
    Progress records of long loops inside a worker's trial
    (:class:`~focalnav.core.progress.ProgressLog`) come back to the parent over the worker's
    pipe and reach ``run``'s ``working`` callback with the trial's index.
``ray``
    Each trial is a Ray task (``pip install "focalnav[ray]"``). Without ``address`` a local Ray
    instance is started (or the one this process already started with ``ray.init`` is used);
    with ``address`` the run joins that cluster. Ray retries a task whose worker died
    ``max_retries`` times; progress records inside a Ray task stay in the worker's log (no
    ``working`` callback). Workers import the experiments of
    :data:`~focalnav.experiments.EXPERIMENT_MODULES` themselves, so only registered experiment
    modules can run on Ray.

Shared intermediate products
----------------------------
Experiments keep some expensive products (collected data sets, trained networks) in
module-level ``functools.lru_cache`` s. Those live in one process: each worker recomputes them.
To share them between workers (and between runs), give the run an on-disk cache
(``focalnav reproduce --cache DIR``, :mod:`focalnav.core.cache`); the cache folder is passed to
every worker (local or Ray; on a multi-machine Ray cluster it must be a path every node can
reach, e.g. a shared file system).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

from focalnav.core.cache import CACHE_ENV
from focalnav.core.errors import FocalnavError
from focalnav.core.progress import PROGRESS_ATTR
from focalnav.experiments import registry
from focalnav.experiments.registry import Experiment, Metric, Trial

#: Backend names :func:`make_backend` accepts.
BACKENDS = ("local", "ray")
#: Default number of extra attempts of a trial whose worker died.
DEFAULT_MAX_RETRIES = 2
#: The library's loggers are children of this one; during a run their INFO records (trial
#: outcomes, data collection, trainings) also go to the run folder's ``log.txt``.
LIBRARY_LOGGER = "focalnav"


def max_workers() -> int:
    """The most worker processes / Ray CPUs a run may ask for: 4 x this machine's CPU count
    (more only thrashes memory: each worker holds its own copy of the data it simulates)."""
    return 4 * (os.cpu_count() or 1)


@dataclass(frozen=True)
class TaskResult:
    """The outcome of one trial, as a worker computed it.

    Attributes
    ----------
    index : int
        Position of the trial in the sequence given to :meth:`Backend.run` (0-based).
    trial : Trial
    status : str
        ``"ok"`` (``metrics`` holds what ``run_trial`` returned), ``"failed"``, or
        ``"skipped"`` (it raised :class:`~focalnav.experiments.registry.TrialSkipped`:
        ``error`` holds the reason, ``metrics`` what it computed before it stopped).
    metrics : tuple of Metric
        Empty when failed.
    error : str or None
        One-line error (``"ValueError: ..."``) of a failed trial.
    traceback : str
        The worker's traceback text of a failed trial ("" otherwise).
    elapsed_s : float
        Wall time of the (last) attempt, s.
    attempts : int
        How many times the trial was started (1 unless a worker died running it).
    worker_deaths : tuple of str
        One description (e.g. ``"worker pid 123 died (exit code -9)"``) per worker that died
        running this trial.
    """

    index: int
    trial: Trial
    status: str
    metrics: tuple[Metric, ...]
    error: str | None
    traceback: str
    elapsed_s: float
    attempts: int = 1
    worker_deaths: tuple[str, ...] = ()


def error_line(exc: BaseException) -> str:
    """``"TypeName: message"`` on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _compute(run_trial: Any, trial: Trial) -> tuple[str, tuple[Metric, ...], str | None, str, float]:
    # One BLAS/OpenMP thread per trial on every backend: a matrix product's summation order
    # depends on the thread count, and Ray workers run single-threaded, so without this the
    # same seed gave results that differed in the last bits (then more, through training).
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    try:
        with threadpool_limits(limits=1):
            metrics = tuple(run_trial(trial))
    except registry.TrialSkipped as skip:  # a missing extra or data: not a failure
        return "skipped", skip.metrics, skip.reason, "", time.perf_counter() - t0
    except Exception as exc:
        return "failed", (), error_line(exc), traceback.format_exc(), time.perf_counter() - t0
    return "ok", metrics, None, "", time.perf_counter() - t0


def execute_trial(experiment_id: str, trial: Trial, env: Mapping[str, str] | None = None
                  ) -> tuple[str, tuple[Metric, ...], str | None, str, float]:
    """Run one trial of a registered experiment in a worker.

    Parameters
    ----------
    experiment_id : str
        Looked up in this process's registry.
    trial : Trial
    env : mapping, optional
        Environment variables to set first (the on-disk cache folder).

    Returns
    -------
    status, metrics, error, traceback, elapsed_s
        As the fields of :class:`TaskResult`. Exceptions of ``run_trial`` are caught and
        returned as ``"failed"``; an unknown experiment id is a failure too.
    """
    for key, value in (env or {}).items():
        os.environ[key] = value
    t0 = time.perf_counter()
    try:
        exp = registry.get(experiment_id)
    except Exception as exc:
        return "failed", (), error_line(exc), traceback.format_exc(), time.perf_counter() - t0
    return _compute(exp.run_trial, trial)


def _worker_env() -> dict[str, str]:
    value = os.environ.get(CACHE_ENV, "")
    return {CACHE_ENV: value} if value else {}


class Backend:
    """Runs trials; use as a context manager (or call :meth:`close`)."""

    name = "backend"
    workers = 1

    def run(self, exp: Experiment, trials: Sequence[Trial], *,
            working: Callable[[int, str], None] | None = None) -> Iterator[TaskResult]:
        """Yield one :class:`TaskResult` per trial of ``exp``, as each finishes.

        ``working(index, line)``, where the backend supports it, receives the progress lines
        that trial ``trials[index]`` logs in a worker process (trials run in this process log
        them here, where the caller's logging handlers see them directly).
        """
        raise NotImplementedError

    def close(self) -> None:
        """Stop the workers (idempotent)."""

    def describe(self) -> str:
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcessBackend(Backend):
    """Trials one after another in this process (``local`` backend, one worker)."""

    name = "local"

    def run(self, exp: Experiment, trials: Sequence[Trial], *,
            working: Callable[[int, str], None] | None = None) -> Iterator[TaskResult]:
        # progress records of in-process trials reach the caller's logging handlers directly
        for i, trial in enumerate(trials):
            status, metrics, error, tb, dt = _compute(exp.run_trial, trial)
            yield TaskResult(i, trial, status, metrics, error, tb, dt)


#: Seconds between a pool worker's checks that its parent is alive.
PARENT_POLL_S = 0.2


def _die_with_parent(parent: int) -> None:  # pragma: no cover - runs in the child
    """Make this worker exit within about :data:`PARENT_POLL_S` of its parent's death, even in
    the middle of a trial (a killed parent must not leave workers running for minutes): the
    kernel's parent-death signal where Linux has it, and a watchdog thread everywhere."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="focalnav-parent-watchdog", daemon=True).start()


class _SendProgress(logging.Handler):
    """In a pool worker: sends each progress record of the running trial to the parent as
    ``(WORKING, index, line)`` (other records are left to the inherited handlers)."""

    def __init__(self, conn: Connection) -> None:
        super().__init__(logging.INFO)
        self.conn = conn
        self.index = -1

    def emit(self, record: logging.LogRecord) -> None:
        if self.index >= 0 and getattr(record, PROGRESS_ATTR, False):
            try:
                self.conn.send((WORKING, self.index, record.getMessage()))
            except Exception:  # pragma: no cover - a lost progress line must not fail the trial
                self.handleError(record)


#: A handler on the library logger with this attribute true runs in the parent only: a forked
#: pool worker removes it (it calls the parent's callbacks).
PARENT_ONLY_ATTR = "focalnav_parent_only"

#: First item of a pool worker's progress message (a result's first item is the trial index).
WORKING = "working"


def _pool_worker(conn: Connection, parent: int) -> None:  # pragma: no cover - runs in the child
    """A pool worker: receive ``(index, experiment_id, trial, env)``, send back the outcome;
    while the trial runs, its progress records go back as ``(WORKING, index, line)``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's; it stops us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent's SIGTERM handler is not ours
    _die_with_parent(parent)
    sender = _SendProgress(conn)
    library = logging.getLogger(LIBRARY_LOGGER)
    # a forked worker inherits the parent's handlers: those that call the parent's progress
    # callbacks must not run here (they would report this trial under another, from this process)
    for handler in list(library.handlers):
        if getattr(handler, PARENT_ONLY_ATTR, False):
            library.removeHandler(handler)
    library.addHandler(sender)  # the level is the parent's (a run sets INFO before forking us)
    while True:
        try:
            # A killed parent does not always give EOF here (forked siblings hold copies of its
            # pipe ends), so also stop when we have been re-parented.
            while not conn.poll(1.0):
                if os.getppid() != parent:
                    return
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, experiment_id, trial, env = msg
        sender.index = index
        try:
            outcome = execute_trial(experiment_id, trial, env)
        finally:
            sender.index = -1
        try:
            conn.send((index, outcome))
        except Exception as exc:  # e.g. metrics that do not pickle
            conn.send((index, ("failed", (), f"result cannot be sent back: {error_line(exc)}",
                               traceback.format_exc(), outcome[4])))


class _Worker:
    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_pool_worker, args=(child, os.getpid()), daemon=True,
                                name="focalnav-worker")
        self.proc.start()
        child.close()

    def stop(self, *, timeout: float = 5.0) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout)
        if self.proc.is_alive():  # pragma: no cover
            self.proc.kill()
            self.proc.join()
        self.conn.close()

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join()
        self.conn.close()


class LocalPoolBackend(Backend):
    """A pool of ``workers`` local processes; a trial whose worker died is retried.

    Parameters
    ----------
    workers : int
        Number of worker processes (>= 1; started when the first trial is submitted).
    max_retries : int
        Extra attempts of a trial whose worker died (>= 0).
    start_method : str, optional
        ``multiprocessing`` start method; default ``"fork"`` where available, else ``"spawn"``.
    """

    name = "local"

    def __init__(self, workers: int, *, max_retries: int = DEFAULT_MAX_RETRIES,
                 start_method: str | None = None) -> None:
        if workers < 1:
            raise FocalnavError(f"workers must be at least 1, got {workers}")
        if max_retries < 0:
            raise FocalnavError(f"max_retries must be at least 0, got {max_retries}")
        if start_method is None:
            start_method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        self.workers = int(workers)
        self.max_retries = int(max_retries)
        self._ctx = multiprocessing.get_context(start_method)
        self._idle: list[_Worker] = []
        self._busy: dict[_Worker, int] = {}

    def _take_worker(self) -> _Worker:
        return self._idle.pop() if self._idle else _Worker(self._ctx)

    def run(self, exp: Experiment, trials: Sequence[Trial], *,
            working: Callable[[int, str], None] | None = None) -> Iterator[TaskResult]:
        env = _worker_env()
        queue: deque[int] = deque(range(len(trials)))
        attempts = [0] * len(trials)
        deaths: list[list[str]] = [[] for _ in trials]
        busy = self._busy
        try:
            while queue or busy:
                while queue and len(busy) < self.workers:
                    i = queue.popleft()
                    worker = self._take_worker()
                    attempts[i] += 1
                    try:
                        worker.conn.send((i, exp.id, trials[i], env))
                    except (OSError, ValueError):  # died while idle: replace it, keep the attempt
                        attempts[i] -= 1
                        queue.appendleft(i)
                        worker.kill()
                        continue
                    busy[worker] = i
                ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
                for worker, i in list(busy.items()):
                    if worker.conn not in ready and worker.proc.sentinel not in ready:
                        continue
                    got = None
                    if worker.conn in ready or worker.conn.poll():
                        try:
                            got = worker.conn.recv()
                        except (EOFError, OSError):
                            got = None
                    if got is not None and got[0] == WORKING:  # a progress line: still busy
                        if working is not None:
                            working(i, got[2])
                        continue
                    del busy[worker]
                    if got is not None:
                        self._idle.append(worker)
                        status, metrics, error, tb, dt = got[1]
                        yield TaskResult(i, trials[i], status, tuple(metrics), error, tb, dt,
                                         attempts[i], tuple(deaths[i]))
                        continue
                    pid = worker.proc.pid
                    worker.kill()
                    deaths[i].append(f"worker pid {pid} died (exit code {worker.proc.exitcode})")
                    if attempts[i] <= self.max_retries:
                        queue.appendleft(i)
                    else:
                        yield TaskResult(
                            i, trials[i], "failed", (),
                            f"WorkerDied: the worker died on each of {attempts[i]} attempts"
                            f" ({'; '.join(deaths[i])})", "", 0.0, attempts[i], tuple(deaths[i]))
        finally:
            # stopped early (the caller raised, or was interrupted): the busy workers run trials
            # nobody waits for any more, so stop them; the idle ones stay for the next run
            for worker in list(busy):
                worker.kill()
            busy.clear()

    def close(self) -> None:
        for worker in list(self._busy):
            worker.kill()
        self._busy.clear()
        for worker in self._idle:
            worker.stop()
        self._idle.clear()


def _ray_module() -> Any:
    try:
        import ray
    except ImportError:
        raise FocalnavError('the ray backend needs Ray: pip install "focalnav[ray]"') from None
    return ray


def check_reachable(address: str, *, timeout_s: float = 5.0) -> None:
    """Raise a clear error when a Ray address ``host:port`` (or ``ray://host:port``) does not
    accept a TCP connection within ``timeout_s`` (``ray.init`` itself retries for minutes).
    Other forms (``"auto"``, ``"local"``) are left to Ray."""
    import socket

    text = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit():
        if ":" in text or address.startswith("ray://"):
            raise FocalnavError(f"Ray address {address!r} is not host:port")
        return
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        raise FocalnavError(f"cannot reach a Ray cluster at {address}: {error_line(exc)}"
                            ) from None


class RayBackend(Backend):
    """Each trial a Ray task.

    Parameters
    ----------
    address : str, optional
        Address of a running Ray cluster (``ray.init(address=...)``, e.g. ``"auto"`` or
        ``"10.0.0.5:6379"``). Default: use the Ray instance this process already started, or
        start a local one with ``workers`` CPUs.
    workers : int
        CPUs of a local Ray instance started here (>= 1); each task asks for one CPU.
    max_retries : int
        Ray's ``max_retries``: extra attempts of a task whose worker died.
    """

    name = "ray"

    def __init__(self, address: str | None = None, *, workers: int | None = None,
                 max_retries: int = DEFAULT_MAX_RETRIES) -> None:
        ray = _ray_module()
        if workers is not None and workers < 1:
            raise FocalnavError(f"workers must be at least 1, got {workers}")
        if max_retries < 0:
            raise FocalnavError(f"max_retries must be at least 0, got {max_retries}")
        self._ray = ray
        self.max_retries = int(max_retries)
        self._owns = False
        if not ray.is_initialized():
            if address is not None:
                check_reachable(address)
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "configure_logging": False}
            if address is not None:
                kwargs["address"] = address
            elif workers is not None:
                kwargs["num_cpus"] = int(workers)
            try:
                ray.init(**kwargs)
            except Exception as exc:
                where = f" at {address}" if address else ""
                raise FocalnavError(f"cannot start or reach a Ray cluster{where}:"
                                    f" {error_line(exc)}") from None
            self._owns = True
        self.workers = int(ray.cluster_resources().get("CPU", 1))
        self._remote = ray.remote(num_cpus=1, max_retries=self.max_retries,
                                  retry_exceptions=False)(execute_trial)

    def run(self, exp: Experiment, trials: Sequence[Trial], *,
            working: Callable[[int, str], None] | None = None) -> Iterator[TaskResult]:
        ray = self._ray
        env = _worker_env()
        refs = {self._remote.remote(exp.id, t, env): i for i, t in enumerate(trials)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    i = refs[ref]
                    try:
                        status, metrics, error, tb, dt = ray.get(ref)
                    except ray.exceptions.RayError as exc:
                        yield TaskResult(
                            i, trials[i], "failed", (),
                            f"WorkerDied: the Ray task failed after up to {self.max_retries + 1}"
                            f" attempts ({error_line(exc)[:500]})", "", 0.0,
                            self.max_retries + 1, (error_line(exc)[:200],))
                        continue
                    yield TaskResult(i, trials[i], status, tuple(metrics), error, tb, dt)
        finally:
            for ref in pending:  # interrupted: do not leave tasks running on the cluster
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns = False


def make_backend(name: str = "local", *, workers: int | None = None, address: str | None = None,
                 max_retries: int = DEFAULT_MAX_RETRIES) -> Backend:
    """The backend ``name`` (see the module docstring).

    Parameters
    ----------
    name : {"local", "ray"}
    workers : int, optional
        Local: worker processes (default 1: in this process). Ray: CPUs of a local instance
        started here (default: all of this machine's).
    address : str, optional
        Ray cluster address (``ray`` only).
    max_retries : int
        Extra attempts of a trial whose worker died.

    Raises
    ------
    FocalnavError
        Unknown backend, ``workers < 1``, ``address`` with the local backend, Ray missing or
        unreachable.
    """
    if name not in BACKENDS:
        raise FocalnavError(f"unknown backend {name!r} (known: {', '.join(BACKENDS)})")
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise FocalnavError(f"workers must be a positive integer, got {workers!r}")
    if workers is not None and workers > max_workers():
        raise FocalnavError(f"--workers {workers} is too many: at most {max_workers()}"
                            f" (4 x the {os.cpu_count() or 1} CPUs of this machine)")
    if name == "local":
        if address is not None:
            raise FocalnavError("--address is for the ray backend only")
        if workers is None or workers == 1:
            return InProcessBackend()
        return LocalPoolBackend(workers, max_retries=max_retries)
    return RayBackend(address, workers=workers, max_retries=max_retries)


__all__ = ["BACKENDS", "Backend", "InProcessBackend", "LocalPoolBackend", "RayBackend",
           "TaskResult", "execute_trial", "make_backend"]
