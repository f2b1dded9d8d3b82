"""The main job: run registered experiments, store every trial as it finishes, draw figures.

:func:`reproduce` is the library function behind ``focalnav reproduce``. The runner sits below
the report layer, so it does not import it: the caller passes ``report_writer`` (the CLI passes
:func:`focalnav.report.html.write_report`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from focalnav import __version__
from focalnav.core.errors import FocalnavError
from focalnav.core.output import check_targets
from focalnav.core.progress import (
    PROGRESS_ATTR,
    format_duration,  # re-exported: runner.format_duration
)
from focalnav.experiments import registry
from focalnav.experiments.backends import (  # LIBRARY_LOGGER re-exported: runner.LIBRARY_LOGGER
    DEFAULT_MAX_RETRIES,
    LIBRARY_LOGGER,
    PARENT_ONLY_ATTR,
    Backend,
    make_backend,
)
from focalnav.experiments.registry import PROFILES, Experiment, Trial
from focalnav.experiments.store import STORE_NAME, ResultRow, ResultStore, params_json

#: Trial key under which a failure of an experiment's ``trials(profile)`` call is stored.
TRIALS_FAILED_KEY = "(trials)"
LOG_NAME = "log.txt"
FIGURES_DIR = "figures"
logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Progress:
    """A progress event: an experiment starts (``trial_index == 0``), a trial finished, or a
    long loop inside the running trial reported its progress (``"working"``).

    Attributes
    ----------
    experiment_index, n_experiments : int
        1-based position of the experiment in the run, and the number of experiments.
    experiment_id : str
    trial_index, n_trials : int
        1-based position of the finished trial (of the running one for ``"working"``; 0 when
        the experiment starts), and the experiment's number of trials.
    trial_key : str
        Key of the finished (or running) trial ("" when the experiment starts).
    status : str
        ``"start"``, ``"ok"``, ``"failed"``, ``"skipped"`` (it cannot run here: a missing
        extra or data; ``reason`` says which), ``"stored"`` (a resumed run found the trial
        already stored and did not run it again), ``"figures"``, or ``"working"``: a training or
        data collection inside the running trial logged a progress record
        (:class:`focalnav.core.progress.ProgressLog`; ``detail`` is its line). Trials in this
        process and in a local pool's workers (``workers > 1``: the records come back over the
        worker's pipe) report ``"working"``; Ray tasks do not.
    trial_s : float
        Wall time of the trial, s (0 for other events).
    elapsed_s : float
        Wall time since the run started, s.
    eta_s : float or None
        Estimated seconds until the experiment's last trial finishes: the mean time of its
        trials run so far times the trials left (None before the first one finished).
    reason : str
        Why a trial was skipped ("" otherwise).
    detail : str
        The progress line of a ``"working"`` event, e.g. ``"adam (649 parameters, 40
        sequences): 120/400 epochs (30 %), 12.0 s elapsed, ETA 28.0 s; loss 0.031"`` ("" otherwise).
    """

    experiment_index: int
    n_experiments: int
    experiment_id: str
    trial_index: int
    n_trials: int
    trial_key: str
    status: str
    trial_s: float
    elapsed_s: float
    eta_s: float | None = None
    reason: str = ""
    detail: str = ""

    def format(self) -> str:
        """One line for a terminal, e.g. ``[1/2 ppa-kernels-v1] trial 3/12 ok edges/camera``."""
        head = f"[{self.experiment_index}/{self.n_experiments} {self.experiment_id}]"
        if self.status == "start":
            body = f"starting, {self.n_trials} trials"
        elif self.status == "stored":
            body = f"trial {self.trial_index}/{self.n_trials} already stored {self.trial_key}"
        elif self.status == "figures":
            body = "figures"
        elif self.status == "working":
            body = f"trial {self.trial_index}/{self.n_trials} running {self.trial_key}: {self.detail}"
        elif self.status == "skipped":
            body = (f"trial {self.trial_index}/{self.n_trials} skipped: {self.reason}"
                    f" {self.trial_key}")
        else:
            body = (f"trial {self.trial_index}/{self.n_trials} {self.status}"
                    f" {self.trial_key} ({self.trial_s:.2f} s)")
        eta = "" if self.eta_s is None else f", ETA {format_duration(self.eta_s)}"
        return f"{head} {body}  elapsed {format_duration(self.elapsed_s)}{eta}"


@dataclass(frozen=True)
class RunSummary:
    """What :func:`reproduce` did.

    Attributes
    ----------
    out_dir, store_path, log_path : Path
        The run folder, its ``results.sqlite`` and ``log.txt``.
    report_path : Path or None
        ``report.html`` where a report writer was given.
    profile : str
        ``"quick"`` or ``"full"``.
    experiment_ids : tuple of str
        Experiments run, in order.
    n_trials, n_failed : int
        Trials run, and how many of them raised (stored as failed).
    n_skipped : int
        Trials a resumed run found already stored and did not run again.
    backend : str
        Where the trials ran, e.g. ``"local (2 workers)"``.
    worker_deaths : tuple of str
        ``"experiment/trial: description"`` for each worker that died running a trial (the
        trial was retried, or stored as failed when its retries ran out).
    failures : tuple of str
        ``"experiment/trial: message"`` for each failed trial.
    figure_errors : tuple of str
        ``"experiment: message"`` for each figure function that raised.
    elapsed_s : float
        Wall time of the run, s.
    skips : tuple of str
        ``"experiment/trial: reason"`` for each trial that could not run here (a missing extra
        or data); such a run still counts as :attr:`ok` (``focalnav reproduce --strict``
        makes them an error).
    """

    out_dir: Path
    store_path: Path
    log_path: Path
    report_path: Path | None
    profile: str
    experiment_ids: tuple[str, ...]
    n_trials: int
    n_failed: int
    failures: tuple[str, ...]
    figure_errors: tuple[str, ...]
    elapsed_s: float
    n_skipped: int = 0
    backend: str = "local (1 worker)"
    worker_deaths: tuple[str, ...] = ()
    skips: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """True when no trial and no figure failed."""
        return self.n_failed == 0 and not self.figure_errors


def _error_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def select_experiments(only: Sequence[str] | None) -> tuple[Experiment, ...]:
    """The experiments ``only`` names (in that order, duplicates dropped), or all of them.

    Raises
    ------
    FocalnavError
        An unknown id, an empty selection, or no experiments registered.
    """
    if only is None:
        exps = registry.all_experiments()
        if not exps:
            raise FocalnavError("no experiments are registered")
        return exps
    if isinstance(only, str):
        only = [only]
    ids = list(dict.fromkeys(only))
    if not ids:
        raise FocalnavError("no experiments selected")
    return tuple(registry.get(i) for i in ids)


class _Log:
    """The run's log: each message goes to :data:`logger` (INFO) and, through a handler on the
    :data:`LIBRARY_LOGGER` logger that lives as long as the run, to ``log.txt``, one
    ``<UTC time> <line>`` per line, together with what the library logs meanwhile."""

    def __init__(self, fh: TextIO) -> None:
        self.fh = fh
        self.handler = logging.StreamHandler(fh)
        self.handler.setLevel(logging.INFO)
        self.handler.setFormatter(_UTCLineFormatter())
        self.library = logging.getLogger(LIBRARY_LOGGER)
        self.library.addHandler(self.handler)
        self._level = self.library.level
        if self.library.getEffectiveLevel() > logging.INFO:
            self.library.setLevel(logging.INFO)

    def __call__(self, message: str) -> None:
        logger.info("%s", message.rstrip("\n"))

    def __enter__(self) -> _Log:
        return self

    def __exit__(self, *exc: object) -> None:
        self.library.removeHandler(self.handler)
        self.library.setLevel(self._level)
        self.handler.flush()


class _UTCLineFormatter(logging.Formatter):
    """``<UTC ISO time> <line>`` for every line of the message (tracebacks included)."""

    def format(self, record: logging.LogRecord) -> str:
        stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(record.created))
        text = record.getMessage()
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return "\n".join(f"{stamp} {line}" for line in text.splitlines() or [""])


#: Meta key under which a run folder records the experiment ids it was asked to run (JSON list).
META_EXPERIMENTS = "experiment_ids"
META_PROFILE = "profile"
#: Meta key prefix (``trial_order:<experiment id>``) of each experiment's trial keys in trial
#: order (JSON list): trials finish in any order on a pool, readers sort rows by this.
META_TRIAL_ORDER = "trial_order:"


def trial_order(store: ResultStore, experiment_id: str) -> dict[str, int]:
    """``trial_key -> position`` of ``experiment_id``'s trials as the run recorded them
    (empty for stores written before the order was recorded)."""
    text = store.meta().get(META_TRIAL_ORDER + experiment_id)
    return {} if text is None else {k: i for i, k in enumerate(json.loads(text))}


def sort_rows(rows: Sequence[ResultRow], order: dict[str, int]) -> list[ResultRow]:
    """``rows`` in trial order (stable: a trial's metrics keep their order; unknown keys last)."""
    return sorted(rows, key=lambda r: order.get(r.trial_key, len(order)))


def reproduce(out_dir: str | Path, *, profile: str | None = None, only: Sequence[str] | None = None,
              progress: Callable[[Progress], None] | None = None,
              report_writer: Callable[[Path], Path] | None = None,
              command: str | None = None, resume: bool = False, backend: str | Backend = "local",
              workers: int | None = None, address: str | None = None,
              max_retries: int = DEFAULT_MAX_RETRIES, overwrite: bool = False) -> RunSummary:
    """Run experiments and write a run folder.

    Trials run on ``backend`` (:mod:`focalnav.experiments.backends`): by default one after
    another in this process; with ``workers > 1`` in a local process pool; or on Ray. Only this
    process writes the store: each trial is stored in ``results.sqlite`` in one transaction as it
    finishes, so an interrupted run (including ``KeyboardInterrupt``, which is re-raised) keeps
    every finished trial. A trial that raises is stored as failed with its error message and the
    run goes on; a trial whose worker process died is run again (at most ``max_retries`` more
    times) and then stored as failed. The stored rows do not depend on the backend or on the
    order in which trials finish (trials are pure functions of their seeds); rows handed to
    figure functions and the report are in trial order. Then each experiment's figure function
    writes PNGs into ``out_dir/figures/<experiment id>/``.

    With ``resume=True`` the run folder must hold a store: the trials stored there as ``ok`` are
    skipped (their stored parameters must equal the ones the experiment asks for now, else the
    run refuses), failed and missing ones are run, figures are redrawn from all stored rows. So
    an interrupted run, resumed, ends with the same tables as an uninterrupted one.

    Parameters
    ----------
    out_dir : str or Path
        Run folder; created if missing. Must not hold a ``results.sqlite`` already (unless
        resuming).
    profile : {"quick", "full"}, optional
        Passed to each experiment's ``trials``. Default ``"quick"``; when resuming, the
        stored run's profile (another one is refused).
    only : sequence of str, optional
        Experiment ids to run (in that order); all registered experiments by default (when
        resuming: the ones the stored run was asked for).
    progress : callable, optional
        Called with a :class:`Progress` when an experiment starts and after each trial.
    report_writer : callable, optional
        ``report_writer(out_dir) -> Path``, called at the end to write ``report.html``.
    command : str, optional
        The command line to record in the store (default: a description of this call).
    resume : bool
        Continue the run stored in ``out_dir`` (see above).
    backend : {"local", "ray"} or Backend
        Where trials run (a :class:`~focalnav.experiments.backends.Backend` instance is used
        as given and not closed).
    workers : int, optional
        Local: worker processes (default 1, in this process). Ray: CPUs of a local Ray
        instance started for the run.
    address : str, optional
        Ray cluster to join (``ray`` only).
    max_retries : int
        Extra attempts of a trial whose worker died.
    overwrite : bool
        Allow a new run in a folder that holds other files (never over a ``results.sqlite``).

    Returns
    -------
    RunSummary

    Raises
    ------
    FocalnavError
        Unknown profile or experiment id, ``out_dir`` already holds results or other files
        (:class:`~focalnav.core.output.OutputExistsError`) (or, resuming,
        holds none, or holds another profile's or other parameters' trials); unknown backend,
        Ray not installed or unreachable.
    """

    if profile is not None and profile not in PROFILES:
        raise FocalnavError(f"unknown profile {profile!r} (known: {', '.join(PROFILES)})")
    out = Path(out_dir)
    store_path = out / STORE_NAME
    if isinstance(backend, Backend):
        executor, owns_executor = backend, False
    else:
        executor = make_backend(backend, workers=workers, address=address,
                                max_retries=max_retries)
        owns_executor = True
    try:
        store, profile, experiments = _open_store(out, store_path, profile, only, resume, overwrite)
    except BaseException:
        if owns_executor:
            executor.close()
        raise
    if command is None:
        command = f"reproduce(profile={profile!r}, only={only!r}, resume={resume!r})"
    t_run = time.perf_counter()
    failures: list[str] = []
    figure_errors: list[str] = []
    n_trials = 0
    skipped: list[int] = []
    deaths: list[str] = []
    skips: list[str] = []
    log_path = out / LOG_NAME
    with store, open(log_path, "a", encoding="utf-8") as log_fh, _Log(log_fh) as log:
        store.begin_run(focalnav_version=__version__, profile=profile, command=command)
        log(f"focalnav {__version__}: {command}")
        log(f"profile {profile}; experiments: {', '.join(e.id for e in experiments)}"
            + ("; resuming" if resume else "") + f"; backend {executor.describe()}")
        status = "aborted"
        try:
            for i, exp in enumerate(experiments, start=1):
                n_trials += _run_experiment(exp, i, len(experiments), profile, out, store, log,
                                            progress, t_run, failures, figure_errors, skipped,
                                            executor, deaths, skips)
            status = "finished"
        except KeyboardInterrupt:
            status = "interrupted"
            log("interrupted; every finished trial is kept in the store")
            raise
        except BaseException as exc:
            log(f"run aborted: {_error_line(exc)}")
            raise
        finally:
            if owns_executor:
                executor.close()
            try:
                store.end_run(status)
            except FocalnavError as exc:  # pragma: no cover - store unwritable at the end
                log(f"could not record the end of the run: {exc}")
        elapsed = time.perf_counter() - t_run
        log(f"done in {elapsed:.1f} s: {n_trials} trials, {len(failures)} failed,"
            f" {len(skips)} skipped, {len(figure_errors)} figure errors")
        for line in skips:
            log(f"skipped: {line}")
    report_path = report_writer(out) if report_writer is not None else None
    return RunSummary(out, store_path, log_path, report_path, profile,
                      tuple(e.id for e in experiments), n_trials, len(failures),
                      tuple(failures), tuple(figure_errors), elapsed, sum(skipped),
                      executor.describe(), tuple(deaths), tuple(skips))


def _open_store(out: Path, store_path: Path, profile: str | None, only: Sequence[str] | None,
                resume: bool, overwrite: bool = False) -> tuple[ResultStore, str, tuple[Experiment, ...]]:
    """Open (resume) or create the run's store; returns it, the profile and the experiments."""
    if _empty_store_file(store_path):
        # an older focalnav that failed before its first write left a 0-byte store: it holds
        # nothing, so it must block neither --out nor --resume
        store_path.unlink()
        if resume:
            profile = "quick" if profile is None else profile
            experiments = select_experiments(only)
            return _new_store(out, store_path, profile, experiments), profile, experiments
    if resume:
        if not store_path.is_file():
            raise FocalnavError(f"{out}: nothing to resume (no {STORE_NAME} there)")
        store = ResultStore.open(store_path, readonly=False)
        try:
            meta = store.meta()
            runs = store.runs()
            stored_profile = meta.get(META_PROFILE) or (runs[0].profile if runs else "quick")
            if profile is not None and profile != stored_profile:
                raise FocalnavError(f"{out} holds a {stored_profile!r} run; cannot resume it as {profile!r}")
            profile = stored_profile
            if only is None and META_EXPERIMENTS in meta:
                only = list(json.loads(meta[META_EXPERIMENTS]))
            experiments = select_experiments(only)
        except BaseException:
            store.close()
            raise
    else:
        profile = "quick" if profile is None else profile
        experiments = select_experiments(only)
        if store_path.exists():
            raise FocalnavError(f"{out} already holds results ({STORE_NAME}); refusing to overwrite"
                                " them — choose another --out folder, or --resume it")
        # a folder holding a user's files (report.html, log.txt, ...) is not a run folder
        check_targets(folders=[out], overwrite=overwrite)
        store = _new_store(out, store_path, profile, experiments)
    return store, profile, experiments


def _empty_store_file(store_path: Path) -> bool:
    return store_path.is_file() and not store_path.is_symlink() and store_path.stat().st_size == 0


def _new_store(out: Path, store_path: Path, profile: str,
               experiments: Sequence[Experiment]) -> ResultStore:
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        store = ResultStore.create(store_path)
    except BaseException:
        if created:  # a failed start (disk full) leaves no empty run folder behind
            with contextlib.suppress(OSError):
                out.rmdir()
        raise
    try:
        store.set_meta(META_PROFILE, profile)
        store.set_meta(META_EXPERIMENTS, json.dumps([e.id for e in experiments]))
    except BaseException:
        store.close()
        raise
    return store


def _run_experiment(exp: Experiment, index: int, n_exp: int, profile: str, out: Path,
                    store: ResultStore, log: _Log, progress: Callable[[Progress], None] | None,
                    t_run: float, failures: list[str], figure_errors: list[str],
                    skipped: list[int], executor: Backend, deaths: list[str],
                    skips: list[str] | None = None) -> int:
    """Run one experiment's trials (skipping those already stored ``ok``) and figures;
    returns the number of trials run."""
    skips = [] if skips is None else skips
    trial_times: list[float] = []
    n_todo = [0]

    def emit(j: int, n: int, key: str, status: str, trial_s: float = 0.0,
             reason: str = "", detail: str = "") -> None:
        if progress is None:
            return
        eta = None
        if trial_times:  # trials left x mean time of those run (a pool runs several at once)
            left = max(n_todo[0] - len(trial_times), 0)
            eta = left * sum(trial_times) / len(trial_times) / max(executor.workers, 1)
        progress(Progress(index, n_exp, exp.id, j, n, key, status, trial_s,
                          time.perf_counter() - t_run, eta, reason, detail))

    try:
        trials = registry.check_trials(exp, exp.trials(profile))
    except Exception as exc:
        store.add_experiment(exp, 0)
        msg = _error_line(exc)
        store.record_failure(exp.id, Trial(TRIALS_FAILED_KEY, {}, 0), msg, elapsed_s=0.0)
        failures.append(f"{exp.id}/{TRIALS_FAILED_KEY}: {msg}")
        log(f"{exp.id}: trials({profile!r}) failed: {msg}\n{traceback.format_exc()}")
        emit(1, 1, TRIALS_FAILED_KEY, "failed")
        return 1
    store.add_experiment(exp, len(trials))
    store.set_meta(META_TRIAL_ORDER + exp.id, json.dumps([t.key for t in trials]))
    done = store.finished_trial_keys(exp.id)
    if done:
        stored = store.trial_params(exp.id)
        for trial in trials:
            if trial.key in done and stored[trial.key] != (trial.seed, json.loads(params_json(trial.params))):
                raise FocalnavError(
                    f"{exp.id}/{trial.key}: the stored trial has other parameters or seed than this"
                    f" version of the experiment asks for; start a new run folder")
    log(f"{exp.id}: {exp.title} — {len(trials)} trials"
        + (f", {len(done & {t.key for t in trials})} already stored" if done else ""))
    emit(0, len(trials), "", "start")
    todo: list[tuple[int, Trial]] = []
    for j, trial in enumerate(trials, start=1):
        if trial.key in done:
            skipped.append(1)
            emit(j, len(trials), trial.key, "stored")
        else:
            todo.append((j, trial))
    n_todo[0] = len(todo)
    exp_failures: list[tuple[int, str]] = []
    exp_skips: list[tuple[int, str]] = []

    def working(text: str) -> None:  # in-process trials finish in order: the next one runs
        j, trial = todo[min(len(trial_times), len(todo) - 1)]
        emit(j, len(trials), trial.key, "working", detail=text)

    def worker_working(index: int, text: str) -> None:  # a pool worker's trial todo[index]
        j, trial = todo[index]
        emit(j, len(trials), trial.key, "working", detail=text)

    with _forward_progress(working if progress is not None and todo else None):
        _collect(exp, trials, todo, executor, store, log, emit, trial_times, deaths, exp_failures,
                 exp_skips, worker_working if progress is not None else None)
    failures.extend(m for _, m in sorted(exp_failures))
    skips.extend(m for _, m in sorted(exp_skips))
    n_run = len(todo)
    if exp.figures is not None:
        rows = sort_rows(store.rows(exp.id), {t.key: i for i, t in enumerate(trials)})
        if rows:
            _draw_figures(exp, rows, out, store, log, figure_errors)
            emit(len(trials), len(trials), "", "figures")
        else:
            log(f"{exp.id}: no results, no figures")
    return n_run


class _ProgressRecords(logging.Handler):
    """Hands the library's progress records (:data:`~focalnav.core.progress.PROGRESS_ATTR`)
    to ``callback(line)``; other records are left to the other handlers."""

    def __init__(self, callback: Callable[[str], None]) -> None:
        super().__init__(logging.INFO)
        self.callback = callback
        setattr(self, PARENT_ONLY_ATTR, True)  # a forked pool worker drops it (it reports back over its pipe)

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(record, PROGRESS_ATTR, False):
            try:
                self.callback(record.getMessage())
            except Exception:  # pragma: no cover - a broken printer must not fail the trial
                self.handleError(record)


@contextlib.contextmanager
def _forward_progress(callback: Callable[[str], None] | None) -> Iterator[None]:
    """While the block runs, progress records of the library's loggers go to ``callback``."""
    if callback is None:
        yield
        return
    handler = _ProgressRecords(callback)
    library = logging.getLogger(LIBRARY_LOGGER)
    library.addHandler(handler)
    try:
        yield
    finally:
        library.removeHandler(handler)


def _collect(exp: Experiment, trials: Sequence[Trial], todo: list[tuple[int, Trial]], executor: Backend,
             store: ResultStore, log: _Log, emit: Callable[..., None], trial_times: list[float],
             deaths: list[str], exp_failures: list[tuple[int, str]], exp_skips: list[tuple[int, str]],
             working: Callable[[int, str], None] | None = None) -> None:
    """Run ``todo`` on ``executor``, storing each result as it comes and emitting its event;
    ``working(index, line)`` gets the progress lines of trials running in worker processes."""
    for res in executor.run(exp, [t for _, t in todo], working=working):
        j, trial = todo[res.index]
        dt = res.elapsed_s
        for death in res.worker_deaths:
            deaths.append(f"{exp.id}/{trial.key}: {death}")
            log(f"{exp.id}/{trial.key}: {death}")
        if res.attempts > 1:
            log(f"{exp.id}/{trial.key}: {res.attempts} attempts")
        msg, tb = res.error, res.traceback
        trial_times.append(dt)
        reason = res.error if res.status == "skipped" else None
        if reason is not None:
            msg = None
        if res.status in ("ok", "skipped"):
            try:
                metrics = registry.check_metrics(exp, trial, res.metrics)
            except Exception as exc:
                msg, tb = _error_line(exc), traceback.format_exc()
        if msg is not None:
            store.record_failure(exp.id, trial, msg, elapsed_s=dt)
            exp_failures.append((j, f"{exp.id}/{trial.key}: {msg}"))
            log(f"{exp.id}/{trial.key}: FAILED after {dt:.3f} s: {msg}\n{tb}")
            emit(j, len(trials), trial.key, "failed", dt)
            continue
        store.record_trial(exp.id, trial, metrics, elapsed_s=dt, skipped=reason)
        if reason is not None:
            exp_skips.append((j, f"{exp.id}/{trial.key}: {reason}"))
            log(f"{exp.id}/{trial.key}: skipped: {reason} ({len(metrics)} metrics of the parts"
                " that ran)")
            emit(j, len(trials), trial.key, "skipped", dt, reason)
            continue
        log(f"{exp.id}/{trial.key}: ok in {dt:.3f} s, {len(metrics)} metrics")
        emit(j, len(trials), trial.key, "ok", dt)


def _draw_figures(exp: Experiment, rows: Sequence[ResultRow], out: Path, store: ResultStore,
                  log: _Log, figure_errors: list[str]) -> None:
    assert exp.figures is not None
    fig_dir = out / FIGURES_DIR / exp.id
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
        paths = list(exp.figures(rows, fig_dir))
        rel: list[str] = []
        root = out.resolve()
        for p in paths:
            p = Path(p).resolve()
            if not p.is_file():
                raise FocalnavError(f"figure function returned {p}, which is not a file")
            try:
                rel.append(p.relative_to(root).as_posix())
            except ValueError:
                raise FocalnavError(
                    f"figure {p} is outside the run folder {root}") from None
    except Exception as exc:
        msg = _error_line(exc)
        store.record_figures(exp.id, [], msg)
        figure_errors.append(f"{exp.id}: {msg}")
        log(f"{exp.id}: figures FAILED: {msg}\n{traceback.format_exc()}")
        return
    store.record_figures(exp.id, rel)
    log(f"{exp.id}: {len(rel)} figures: {', '.join(rel)}")
