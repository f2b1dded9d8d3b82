"""proximity-approach-v1: trial list, and every predictor's metrics on short approaches."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.proximity import approach as pa
from focalnav.experiments.registry import Trial
from focalnav.systems.proximity.approach import ApproachCourse, approach_courses, drive_approach
from focalnav.systems.proximity.data import DatasetSpec
from focalnav.systems.proximity.train import constant_predictor


def test_trials() -> None:
    quick = pa._trials("quick")
    assert [t.key for t in quick] == ["networks", "constant", "nearest-neighbour"]
    assert all(t.params["quick_courses"] for t in quick)
    assert not any(t.params["quick_courses"] for t in pa._trials("full"))
    assert len(approach_courses()) == 10 and len(approach_courses(quick=True)) == 3


def test_predictors_on_short_approaches(monkeypatch) -> None:
    courses = approach_courses(quick=True)
    runs = tuple(drive_approach(ApproachCourse(c.name, c.target, c.start, c.speed, 0.3)) for c in courses[:2])
    monkeypatch.setattr(pa, "approaches", lambda scenario, quick: runs)
    spec = DatasetSpec(n_trials=1, n_train=1, min_duration_s=1.0, max_duration_s=1.0)
    base = {"n_hidden": 2, "epochs": 2, "scenario": pa.SCENARIO, "quick_courses": True, **pa._spec_params(spec)}
    out = {}
    for p in pa.PREDICTORS:
        out[p] = {m.name: m.value for m in pa._run(Trial(p, {"predictor": p, **base}))}
        assert {f"{s}_{k}" for s in ("left", "centre", "right")
                for k in ("spearman", "false_alarm_rate", "mean_output_in_range", "mean_output_far")} == set(out[p])
    # all steps of these short runs are > 1 m from anything ahead: no in-range steps at all
    assert all(np.isnan(v["centre_spearman"]) for v in out.values())
    const = constant_predictor(pa.dataset(spec).augmented().train, side="centre")
    assert out["constant"]["centre_mean_output_far"] == pytest.approx(const)
    assert out["constant"]["centre_false_alarm_rate"] == float(const < 0.7)
    nn = out["nearest-neighbour"]["centre_mean_output_far"]
    assert 0.1 <= nn <= 0.8  # an average of IR readings
