"""Proximity system, part 2a: the training data set (``proximity-dataset-v1``).

The proximity paper logged the 40 on-sensor features and three IR proximity sensors while a
person drove the RC car around the training rooms. Here a scripted "human"
(:class:`~focalnav.systems.proximity.driver.HumanDriver`) drives the car, and
:func:`~focalnav.systems.proximity.trial.collect_trial` logs each trial
(:class:`~focalnav.systems.proximity.trial.ProximityTrial`).

On disk (:func:`collect_dataset`): one NPZ per trial (``trial-<index>.npz``, no pickle, atomic
temp file + :func:`os.replace`) and ``manifest.json`` with the spec and the trial plan.
Collection is resumable: valid trial files are loaded, missing ones collected. A file that
is corrupt, or whose contents do not match the plan, raises :class:`InputError` naming it
(delete it and rerun to recollect it): nothing the user may want is overwritten silently.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import write_text_atomic
from focalnav.core.progress import ProgressLog
from focalnav.systems.proximity.driver import DriverConfig
from focalnav.systems.proximity.features import FEATURE_TYPES, feature_setup
from focalnav.systems.proximity.trial import (
    IR_NAMES,
    ProximityTrial,
    collect_trial,
    load_trial,
    mirror_trial,
    save_trial,
)
from focalnav.world.scenarios import get_scenario

SCENARIOS = ("proximity-train-room-a-v1", "proximity-train-room-b-v1")
MANIFEST = "manifest.json"


@dataclass(frozen=True)
class DatasetSpec:
    """What to collect. Trial i drives ``scenarios[i % len(scenarios)]`` with seed
    ``SeedSequence(seed, spawn_key=(i,))`` for a duration drawn uniformly from
    [min_duration_s, max_duration_s] (rounded to 0.1 s); trials 0 .. n_train-1 are the
    training set, the rest the test set (both rooms in both sets). ``driver`` configures the
    scripted driver (default: :class:`DriverConfig`'s defaults); ``features`` names the chip
    set-up (:data:`~focalnav.systems.proximity.features.FEATURE_SETUPS`; ``error`` is its
    analog error level)."""

    scenarios: tuple[str, ...] = SCENARIOS
    n_trials: int = 50
    n_train: int = 25
    min_duration_s: float = 10.0
    max_duration_s: float = 50.0
    rate_hz: float = 50.0
    error: int = 0
    seed: int = 0
    driver: DriverConfig | None = None
    features: str = "v1"

    def __post_init__(self) -> None:
        feature_setup(self.features)
        object.__setattr__(self, "scenarios", tuple(self.scenarios))
        if self.driver is not None and not isinstance(self.driver, DriverConfig):
            raise InputError(f"DatasetSpec.driver must be a DriverConfig or None, got {type(self.driver).__name__}")
        if not self.scenarios:
            raise InputError("DatasetSpec.scenarios is empty")
        for s in self.scenarios:
            get_scenario(s)
        if not (self.n_trials >= 1 and 0 <= self.n_train <= self.n_trials):
            raise InputError(f"DatasetSpec: need n_trials >= 1 and 0 <= n_train <= n_trials, got {self.n_trials}, {self.n_train}")
        if not (0 < self.min_duration_s <= self.max_duration_s and self.rate_hz > 0 and self.seed >= 0):
            raise InputError(f"DatasetSpec: invalid durations, rate or seed: {self}")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["scenarios"] = list(self.scenarios)
        if self.driver is None:
            del d["driver"]  # the default driver: the same JSON as before the field existed
        else:
            d["driver"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["driver"].items()}
        if self.features == "v1":
            del d["features"]  # the first set-up: the same JSON (and cache keys) as before the field
        return d

    @classmethod
    def from_json(cls, d: Any, *, source: str = "data set spec") -> DatasetSpec:
        """Inverse of :meth:`to_json`; bad data raises InputError naming ``source``."""
        try:
            d = dict(d)
            driver = d.pop("driver", None)
            if driver is not None:
                driver = DriverConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in dict(driver).items()})
            return cls(**{**d, "scenarios": tuple(d["scenarios"]), "driver": driver})
        except (TypeError, ValueError, KeyError) as exc:
            raise InputError(f"invalid spec in {source}: {exc}") from None


@dataclass(frozen=True)
class TrialPlan:
    index: int
    scenario_id: str
    seed: int
    duration_s: float
    split: str  # "train" or "test"

    @property
    def file_name(self) -> str:
        return f"trial-{self.index:03d}.npz"


def trial_plan(spec: DatasetSpec) -> list[TrialPlan]:
    """The trials of ``spec`` (see :class:`DatasetSpec`)."""
    out = []
    for i in range(spec.n_trials):
        ss = np.random.SeedSequence(spec.seed, spawn_key=(i,))
        rng = np.random.default_rng(ss)
        duration = round(float(rng.uniform(spec.min_duration_s, spec.max_duration_s)), 1)
        duration = min(max(duration, spec.min_duration_s), spec.max_duration_s)
        seed = int(ss.generate_state(1)[0] & 0x7FFFFFFF)
        out.append(TrialPlan(i, spec.scenarios[i % len(spec.scenarios)], seed, duration,
                             "train" if i < spec.n_train else "test"))
    return out


@dataclass(frozen=True, eq=False)
class Dataset:
    """Train and test trials; :meth:`augmented` adds their mirror images."""

    spec: DatasetSpec
    train: tuple[ProximityTrial, ...]
    test: tuple[ProximityTrial, ...]

    @property
    def trials(self) -> tuple[ProximityTrial, ...]:
        return self.train + self.test

    def __len__(self) -> int:
        return len(self.train) + len(self.test)

    def augmented(self) -> Dataset:
        """Originals followed by their mirrored copies, in each set (2 x the sequences)."""
        return Dataset(self.spec, self.train + tuple(mirror_trial(t) for t in self.train if not t.mirrored),
                       self.test + tuple(mirror_trial(t) for t in self.test if not t.mirrored))


def _matches(trial: ProximityTrial, plan: TrialPlan, spec: DatasetSpec) -> bool:
    return (trial.scenario_id == plan.scenario_id and trial.seed == plan.seed
            and trial.duration_s == plan.duration_s and trial.rate_hz == spec.rate_hz
            and trial.error == spec.error and not trial.mirrored)


def _read_manifest(out_dir: Path) -> dict[str, Any]:
    path = out_dir / MANIFEST
    try:
        manifest = json.loads(path.read_text())
        if manifest.get("format") != "focalnav-proximity-dataset" or not isinstance(manifest.get("spec"), dict):
            raise ValueError("not a focalnav proximity data set manifest")
        return manifest
    except (OSError, ValueError, AttributeError) as exc:
        raise InputError(f"cannot read data set manifest {path}: {exc}") from None


def _write_manifest(out_dir: Path, spec: DatasetSpec, plans: Sequence[TrialPlan]) -> None:
    manifest = {"format": "focalnav-proximity-dataset", "format_version": 1, "spec": spec.to_json(),
                "ir_columns": list(IR_NAMES),
                "trials": [{**asdict(p), "file": p.file_name} for p in plans]}
    write_text_atomic(out_dir / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))


Progress = Callable[[int, int, TrialPlan, str], None]


def collect_dataset(spec: DatasetSpec, out_dir: str | Path, *, progress: Progress | None = None) -> Dataset:
    """Collect (or resume collecting) ``spec`` into ``out_dir``.

    Valid trial files already there are loaded, not recollected; missing ones are collected
    and written atomically one by one, so an interrupted run resumes where it stopped.
    ``progress(i, n, plan, status)`` is called per trial with status ``"loaded"`` or
    ``"collected"``. A manifest of another spec, or a corrupt or mismatching trial file,
    raises InputError naming it (delete the file to recollect it).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if (out / MANIFEST).exists():
        old = _read_manifest(out)
        if old["spec"] != spec.to_json():
            raise InputError(f"{out} holds a data set of another spec ({old['spec']}); use another folder")
    plans = trial_plan(spec)
    _write_manifest(out, spec, plans)
    train: list[ProximityTrial] = []
    test: list[ProximityTrial] = []
    # progress in simulated seconds still to collect: trials differ in length, loaded ones are free
    to_collect_s = [p.duration_s for p in plans if not (out / p.file_name).exists()]
    driven = ProgressLog(logging.getLogger(__name__), f"proximity data set ({len(to_collect_s)} of {len(plans)} "
                         "trials to collect)", max(1, round(sum(to_collect_s))), unit="s driven")
    driven_s = 0.0
    for plan in plans:
        path = out / plan.file_name
        if path.exists():
            trial = load_trial(path)
            if not _matches(trial, plan, spec):
                raise InputError(f"trial file {path} does not match the plan {plan} (delete it to recollect it)")
            status = "loaded"
        else:
            trial = collect_trial(plan.scenario_id, seed=plan.seed, duration_s=plan.duration_s,
                                  rate_hz=spec.rate_hz, error=spec.error, driver_config=spec.driver,
                                  feature_config=feature_setup(spec.features))
            save_trial(path, trial)
            status = "collected"
            driven_s += plan.duration_s
            driven.update(round(driven_s), f"trial {plan.index + 1}/{len(plans)}")
        (train if plan.split == "train" else test).append(trial)
        if progress is not None:
            progress(plan.index, len(plans), plan, status)
    driven.finish()
    return Dataset(spec, tuple(train), tuple(test))


def load_dataset(out_dir: str | Path) -> Dataset:
    """A complete data set written by :func:`collect_dataset`; missing or corrupt files raise
    InputError naming them (rerun collect_dataset to finish an interrupted one)."""
    out = Path(out_dir)
    manifest = _read_manifest(out)
    spec = DatasetSpec.from_json(manifest["spec"], source=str(out / MANIFEST))
    plans = trial_plan(spec)
    missing = [p.file_name for p in plans if not (out / p.file_name).exists()]
    if missing:
        raise InputError(f"data set {out} is incomplete: missing {', '.join(missing)} (rerun collect_dataset to resume)")
    train, test = [], []
    for plan in plans:
        trial = load_trial(out / plan.file_name)
        if not _matches(trial, plan, spec):
            raise InputError(f"trial file {out / plan.file_name} does not match the manifest's plan {plan}")
        (train if plan.split == "train" else test).append(trial)
    return Dataset(spec, tuple(train), tuple(test))


def feature_type_means(features: np.ndarray) -> dict[str, float]:
    """Mean of each feature type's block (over steps and receptive fields)."""
    n = features.shape[-1] // len(FEATURE_TYPES)
    return {k: float(features[..., i * n:(i + 1) * n].mean()) for i, k in enumerate(FEATURE_TYPES)}


__all__ = ["SCENARIOS", "Dataset", "DatasetSpec", "TrialPlan", "collect_dataset", "feature_type_means",
           "load_dataset", "trial_plan"]
