"""proximity-dataset-v1: trials, one short run, registration."""

from __future__ import annotations

import math

from focalnav.experiments.proximity import dataset as exp_mod
from focalnav.experiments.registry import Trial, check_metrics, check_trials


def test_trials_quick_and_full() -> None:
    exp = exp_mod.EXPERIMENT
    quick = check_trials(exp, exp.trials("quick"))
    full = check_trials(exp, exp.trials("full"))
    assert len(quick) == 4 and len(full) == 50
    assert all(3.0 <= t.params["duration_s"] <= 5.0 for t in quick)
    assert all(10.0 <= t.params["duration_s"] <= 50.0 for t in full)
    assert sum(t.params["split"] == "train" for t in full) == 25
    assert exp.id == "proximity-dataset-v1" and exp.departures


def test_run_short_trial() -> None:
    exp = exp_mod.EXPERIMENT
    base = exp.trials("quick")[0]
    trial = Trial(key=base.key, params={**base.params, "duration_s": 1.0}, seed=base.seed)
    metrics = {m.name: m for m in check_metrics(exp, trial, exp.run_trial(trial))}
    assert metrics["steps"].value == 51
    assert math.isclose(metrics["duration"].value, 1.0)
    assert metrics["roundtrip"].value == 1.0 and metrics["mirror_involution"].value == 1.0
    for name in ("ir-left", "ir-centre", "ir-right"):
        lo, mean = metrics[f"{name}/min"].value, metrics[f"{name}/mean"].value
        assert 0.1 <= lo <= mean + 1e-9 and mean <= 0.8 + 1e-9
        assert 0.0 <= metrics[f"{name}/in_range"].value <= 1.0
    for kind in ("parallax", "bandpass", "static_corners", "dynamic_corners"):
        assert math.isfinite(metrics[f"feature_mean/{kind}"].value)
    assert 0.0 < metrics["mean_speed"].value < 2.0
    assert metrics["sim_time_per_s"].value > 0
