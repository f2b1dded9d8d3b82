"""The experiment registry: versioned experiment ids -> :class:`Experiment` definitions.

An experiment is a list of seeded trials (``trials(profile)``) and a pure function that turns
one trial into metrics (``run_trial(trial)``); the runner stores every metric and the report
puts each next to the paper's figure where the paper gives one::

    register(Experiment(
        id="ppa-kernels-v1", title="...", summary="...", paper="ppa-visual-odometry-uas",
        trials=make_trials, run_trial=run_one, figures=plot, departures=("...",)))

Ids are versioned (``name-v1``): a change of behaviour gets a new id, so stored results never
change meaning silently.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from focalnav.core.errors import FocalnavError

#: Pattern every experiment id must match: lower-case words joined by '-', then ``-v<N>``.
ID_PATTERN = re.compile(r"^[a-z0-9]+(-[a-z0-9]+)*-v\d+$")

#: Profiles an experiment's ``trials`` function is called with.
PROFILES = ("quick", "full")
#: What a paper value can be (:attr:`Metric.paper_kind`), which way is better
#: (:attr:`Metric.better`) and what it counts over (:attr:`Metric.scale`).
PAPER_KINDS = ("point", "upper_bound", "lower_bound", "range")
BETTER = ("", "lower", "higher")
SCALES = ("run", "total")


@dataclass(frozen=True)
class Metric:
    """One number a trial produced.

    Attributes
    ----------
    name : str
        Metric name, unique within the trial (e.g. ``"agreement"``, ``"chip_time"``).
    value : float
        Our value, in ``unit``. NaN is allowed ("not available") and is shown as such.
    unit : str
        Unit of ``value`` and ``paper`` (``"s"``, ``"%"``, ``"instructions"``, ``""``).
    paper : float or None
        The paper's figure for this metric, in the same unit, if the paper gives one; the
        report shows it next to ``value`` with the gap ``value - paper``.
    note : str
        Short free text shown next to the metric in the report (e.g. where the paper's figure
        comes from: ``"Table 2"``).
    paper_kind : {"point", "upper_bound", "lower_bound", "range"}
        What ``paper`` is: a value to match (``"point"``, default), a bound ours should stay
        under (``"upper_bound"``: the paper says "under 4 ms", "fewer than 700") or over
        (``"lower_bound"``), or the low end of a range ``[paper, paper_high]`` (``"range"``).
    paper_high : float or None
        Upper end of a ``"range"`` (None otherwise).
    better : {"", "lower", "higher"}
        Which direction is an improvement over the paper (an error: ``"lower"``; an accuracy:
        ``"higher"``); ``""`` when only closeness to the paper's value counts (a track length).
    scale : {"run", "total"}
        ``"run"``: the paper's value is per run (a mean, a rate), comparable at any profile;
        ``"total"``: it sums over the paper's whole study (950 waypoints over 25 runs), so
        only a full-profile run is comparable.
    headline : str
        Non-empty on the one metric that carries a system's headline claim (e.g. ``"control
        latency under 4 ms"``); the report's summary table shows it.
    """

    name: str
    value: float
    unit: str = ""
    paper: float | None = None
    note: str = ""
    paper_kind: str = "point"
    paper_high: float | None = None
    better: str = ""
    scale: str = "run"
    headline: str = ""


def install_hint(extra: str) -> str:
    """How to get an optional extra of focalnav, which is installed from a clone (it is not on
    a package index): ``"install focalnav[torch] (pip install torch==2.13.0 && pip install -e
    '.[torch]' from a clone)"``. PyTorch's CPU build is installed first so pip does not fetch
    the CUDA one."""
    first = "pip install torch==2.13.0 && " if extra == "torch" else ""
    return f"install focalnav[{extra}] ({first}pip install -e '.[{extra}]' from a clone)"


class TrialSkipped(Exception):
    """Raised by ``run_trial`` when the trial cannot run on this machine: an optional extra
    (PyTorch) or a data folder is missing. The runner stores the trial as *skipped* with
    ``reason`` (shown as ``skipped: <reason>`` in the console, ``log.txt`` and the report),
    keeps ``metrics`` (the parts that did run, e.g. the baselines) and exits 0 unless
    ``--strict``; a resumed run runs skipped trials again.

    Parameters
    ----------
    reason : str
        What is missing and how to get it, e.g. ``install_hint("torch")``.
    metrics : sequence of Metric
        Metrics the trial did compute before it had to stop (may be empty).
    """

    def __init__(self, reason: str, metrics: Sequence[Metric] = ()) -> None:
        super().__init__(reason)
        self.reason = str(reason)
        self.metrics = tuple(metrics)

    def __reduce__(self):  # picklable with its metrics (Ray, process pools)
        return (type(self), (self.reason, self.metrics))


@dataclass(frozen=True)
class Trial:
    """One seeded unit of work of an experiment.

    Attributes
    ----------
    key : str
        Unique within the experiment, e.g. ``"edges/camera/noise0"``.
    params : Mapping[str, Any]
        JSON-serialisable parameters of the trial (stored with every result row).
    seed : int
        Seed of all randomness in the trial (non-negative).
    """

    key: str
    params: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0


@dataclass(frozen=True)
class ResultRow:
    """One stored metric of one trial.

    Attributes
    ----------
    experiment_id, trial_key, metric : str
        What the row is.
    value : float
        Our value in ``unit`` (NaN where the trial reported NaN).
    unit : str
        Unit of ``value`` and ``paper``.
    paper : float or None
        The paper's value, if it gives one.
    note : str
        Free text from the metric.
    seed : int
        The trial's seed.
    params : Mapping[str, Any]
        The trial's parameters (decoded from JSON).
    elapsed_s : float
        Wall time of the whole trial, s.
    timestamp : str
        When the trial finished (UTC, ISO 8601).
    paper_kind, paper_high, better, scale, headline
        How ``paper`` is compared, as in :class:`Metric` (stores of schema version 1 hold
        none of them: the defaults, a point value with no direction, per run).
    """

    experiment_id: str
    trial_key: str
    metric: str
    value: float
    unit: str
    paper: float | None
    note: str
    seed: int
    params: Mapping[str, Any]
    elapsed_s: float
    timestamp: str
    paper_kind: str = "point"
    paper_high: float | None = None
    better: str = ""
    scale: str = "run"
    headline: str = ""

    @property
    def gap(self) -> float | None:
        """``value - paper`` where the paper gives a value, else None."""
        return None if self.paper is None else self.value - self.paper


@dataclass(frozen=True)
class Experiment:
    """A registered experiment.

    Attributes
    ----------
    id : str
        Versioned id matching :data:`ID_PATTERN`, e.g. ``"ppa-kernels-v1"``.
    title : str
        One-line title for listings and the report.
    summary : str
        A paragraph saying what the experiment does and what the paper reports.
    paper : str or None
        Stem of the paper file in ``shared/papers`` (e.g. ``"ppa-visual-odometry-uas"``).
    trials : callable
        ``trials(profile) -> Sequence[Trial]`` for profile ``"quick"`` or ``"full"``.
    run_trial : callable
        ``run_trial(trial) -> Sequence[Metric]``; pure given the trial (all randomness from
        ``trial.seed``).
    figures : callable or None
        ``figures(rows, out_dir) -> Sequence[Path]``: given the experiment's stored
        :class:`ResultRow` s, write PNG files into ``out_dir``
        (which exists) and return their paths, in display order.
    departures : tuple of str
        Where and why the experiment departs from its paper (substitutions, assumed
        parameters, simulated stand-ins for hardware); listed in the report.
    """

    id: str
    title: str
    summary: str
    paper: str | None
    trials: Callable[[str], Sequence[Trial]]
    run_trial: Callable[[Trial], Sequence[Metric]]
    figures: Callable[[Sequence[ResultRow], Path], Sequence[Path]] | None = None
    departures: tuple[str, ...] = ()


_REGISTRY: dict[str, Experiment] = {}
_LOADED_MODULES: set[str] = set()


def _load_modules() -> None:
    """Import every module in ``focalnav.experiments.EXPERIMENT_MODULES`` not yet imported."""
    from focalnav import experiments

    for name in experiments.EXPERIMENT_MODULES:
        if name in _LOADED_MODULES:
            continue
        if name not in sys.modules:
            importlib.import_module(name)
        _LOADED_MODULES.add(name)


def _check(exp: Experiment) -> None:
    if not isinstance(exp, Experiment):
        raise TypeError(f"register() needs an Experiment, got {type(exp).__name__}")
    if not isinstance(exp.id, str) or not ID_PATTERN.match(exp.id):
        raise FocalnavError(
            f"experiment id {exp.id!r} is not versioned like 'name-v1'"
            f" (must match {ID_PATTERN.pattern})")
    for name in ("title", "summary"):
        if not isinstance(getattr(exp, name), str) or not getattr(exp, name).strip():
            raise FocalnavError(f"experiment {exp.id}: {name} must be a non-empty string")
    if exp.paper is not None and not isinstance(exp.paper, str):
        raise FocalnavError(f"experiment {exp.id}: paper must be a file stem or None")
    if not callable(exp.trials) or not callable(exp.run_trial):
        raise FocalnavError(f"experiment {exp.id}: trials and run_trial must be callables")
    if exp.figures is not None and not callable(exp.figures):
        raise FocalnavError(f"experiment {exp.id}: figures must be a callable or None")
    if not isinstance(exp.departures, tuple) or not all(
            isinstance(d, str) for d in exp.departures):
        raise FocalnavError(f"experiment {exp.id}: departures must be a tuple of strings")


def register(exp: Experiment) -> Experiment:
    """Add ``exp`` to the registry and return it.

    Raises
    ------
    FocalnavError
        The id is not versioned (see :data:`ID_PATTERN`), a field is invalid, or an
        experiment with the same id is already registered.
    """
    _check(exp)
    if exp.id in _REGISTRY:
        raise FocalnavError(f"experiment {exp.id} is already registered")
    _REGISTRY[exp.id] = exp
    return exp


def unregister(exp_id: str) -> None:
    """Remove an experiment (for tests that register a temporary one); unknown ids are ignored."""
    _REGISTRY.pop(exp_id, None)


def get(exp_id: str) -> Experiment:
    """The registered experiment ``exp_id``.

    Raises
    ------
    FocalnavError
        No such experiment; the message names it and lists the known ids.
    """
    _load_modules()
    try:
        return _REGISTRY[exp_id]
    except KeyError:
        known = ", ".join(sorted(_REGISTRY)) or "(none)"
        raise FocalnavError(f"unknown experiment {exp_id!r} (known: {known})") from None


def all_experiments() -> tuple[Experiment, ...]:
    """Every registered experiment, sorted by id."""
    _load_modules()
    return tuple(_REGISTRY[k] for k in sorted(_REGISTRY))


def check_trials(exp: Experiment, trials: Sequence[Trial]) -> tuple[Trial, ...]:
    """Validate the trials an experiment produced: types, unique keys, JSON params, seeds.

    Raises
    ------
    FocalnavError
        Naming the experiment and the offending trial.
    """
    import json

    out: list[Trial] = []
    seen: set[str] = set()
    for trial in trials:
        if not isinstance(trial, Trial):
            raise FocalnavError(
                f"experiment {exp.id}: trials() must return Trial objects, got"
                f" {type(trial).__name__}")
        if not isinstance(trial.key, str) or not trial.key:
            raise FocalnavError(f"experiment {exp.id}: trial key must be a non-empty string")
        if trial.key in seen:
            raise FocalnavError(f"experiment {exp.id}: duplicate trial key {trial.key!r}")
        seen.add(trial.key)
        if isinstance(trial.seed, bool) or not isinstance(trial.seed, int) or trial.seed < 0:
            raise FocalnavError(
                f"experiment {exp.id}, trial {trial.key}: seed must be a non-negative int,"
                f" got {trial.seed!r}")
        try:
            json.dumps(dict(trial.params), allow_nan=False, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise FocalnavError(
                f"experiment {exp.id}, trial {trial.key}: params are not JSON-serialisable"
                f" ({exc})") from None
        out.append(trial)
    return tuple(out)


def check_metrics(exp: Experiment, trial: Trial, metrics: Sequence[Metric]) -> tuple[Metric, ...]:
    """Validate what ``run_trial`` returned: Metric objects, unique names, numeric values.

    Returns the metrics with ``value`` and ``paper`` converted to ``float``.
    """
    out: list[Metric] = []
    seen: set[str] = set()
    where = f"experiment {exp.id}, trial {trial.key}"
    for m in metrics:
        if not isinstance(m, Metric):
            raise FocalnavError(f"{where}: run_trial must return Metric objects, got"
                                f" {type(m).__name__}")
        if not isinstance(m.name, str) or not m.name:
            raise FocalnavError(f"{where}: metric name must be a non-empty string")
        if m.name in seen:
            raise FocalnavError(f"{where}: duplicate metric {m.name!r}")
        seen.add(m.name)
        try:
            value = float(m.value)
            paper = None if m.paper is None else float(m.paper)
        except (TypeError, ValueError):
            raise FocalnavError(f"{where}: metric {m.name!r} is not a number") from None
        if math.isinf(value) or (paper is not None and not math.isfinite(paper)):
            raise FocalnavError(f"{where}: metric {m.name!r} is infinite")
        high = _check_comparison(m, paper, where)
        out.append(dataclasses.replace(m, value=value, unit=str(m.unit), paper=paper,
                                       note=str(m.note), paper_high=high,
                                       headline=str(m.headline)))
    return tuple(out)


def _check_comparison(m: Metric, paper: float | None, where: str) -> float | None:
    """Validate how ``m`` compares with the paper; returns ``paper_high`` as a float."""
    what = f"{where}: metric {m.name!r}"
    for field_name, allowed in (("paper_kind", PAPER_KINDS), ("better", BETTER),
                                ("scale", SCALES)):
        if getattr(m, field_name) not in allowed:
            raise FocalnavError(f"{what}: {field_name} must be one of {allowed},"
                                f" got {getattr(m, field_name)!r}")
    if m.paper_kind != "range":
        if m.paper_high is not None:
            raise FocalnavError(f"{what}: paper_high is only for paper_kind 'range'")
        return None
    if paper is None or m.paper_high is None:
        raise FocalnavError(f"{what}: a 'range' needs paper (low end) and paper_high")
    try:
        high = float(m.paper_high)
    except (TypeError, ValueError):
        raise FocalnavError(f"{what}: paper_high is not a number") from None
    if not math.isfinite(high) or high < paper:
        raise FocalnavError(f"{what}: paper_high {high} must be finite and >= paper {paper}")
    return high
