"""The odometry experiments: registration, trials, and metrics of a tiny flight (a 6 x 3 m
rectangle at 50 Hz instead of the paper's 50 x 25 m)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.experiments import registry
from focalnav.experiments.registry import Trial, check_metrics, check_trials


@pytest.mark.parametrize("exp_id", ["odometry-circuits-v2", "odometry-comparison-v3"])
def test_registered_with_valid_trials(exp_id):
    exp = registry.get(exp_id)
    assert exp.paper == "ppa-visual-odometry-uas" and exp.departures
    for profile in ("quick", "full"):
        trials = check_trials(exp, exp.trials(profile))
        assert trials
    full = exp.trials("full")
    assert all(t.params["frame_rate_hz"] == 200.0 for t in full)


def test_v1_replaced():
    ids = {e.id for e in registry.all_experiments()}
    assert {"odometry-circuits-v2", "odometry-comparison-v3"} <= ids
    assert not ids & {"odometry-circuits-v1", "odometry-comparison-v1", "odometry-comparison-v2"}


@pytest.fixture
def tiny(monkeypatch):
    """A 4 x 2 m rectangle from (46, 0) past the ring target at (48, 2)."""
    import focalnav.systems.odometry.mission as mission
    from focalnav.world import vehicles

    real = vehicles.rectangle_waypoints
    monkeypatch.setattr(vehicles, "rectangle_waypoints",
                        lambda laps=1, **kw: real(4.0, 2.0, origin_xy=(46.0, 0.0), laps=laps))
    real_fly = mission.fly

    def fly(*a, **kw):
        if kw.get("start") == (0.0, 0.0, 5.0, 0.0):
            kw["start"] = (46.0, 0.0, 5.0, 0.0)
        return real_fly(*a, **kw)

    monkeypatch.setattr(mission, "fly", fly)
    yield {"frame_rate_hz": 50.0, "calibration_heights_m": [5.0], "calibration_leg_m": 20.0}
    from focalnav.experiments.odometry import circuits as odometry_circuits
    from focalnav.experiments.odometry import comparison as odometry_comparison

    odometry_circuits._run.cache_clear()
    odometry_comparison._run.cache_clear()


def _row(trial, metric):
    return type("Row", (), {"trial_key": trial.key, "seed": trial.seed, "params": trial.params, "metric": metric})()


def test_circuits_metrics_on_a_tiny_flight(tiny, tmp_path):
    from focalnav.core.trajectory import read_trajectory
    from focalnav.experiments.odometry import circuits as oc

    trial = Trial("circuits/level1", {**tiny, "frame_rate_hz": 100.0, "laps": 1, "noise_level": 1}, 0)
    exp = registry.get("odometry-circuits-v2")
    metrics = {m.name: m for m in check_metrics(exp, trial, oc._run_trial(trial))}
    paths = oc._figures([_row(trial, "combined.mean_abs_error_m")], tmp_path)
    assert metrics["circuit1.mean_abs_error_m"].paper == 1.63
    assert metrics["combined.end_point_pct"].paper == 0.57
    assert metrics["combined.vs_gps.end_point_pct"].paper == 0.57
    vo = metrics["combined.mean_abs_error_m"].value  # against the truth
    # a smoke test of a 12 m flight with four 90 deg turns through the distorting lens (v2): ~1.6 m
    assert 0 < vo < 2.0
    # the headline beats the baselines that do nothing useful, and GPS's own error stands beside it
    assert vo < 0.7 * metrics["combined.no_motion.mean_abs_error_m"].value
    assert vo < metrics["combined.plan.mean_abs_error_m"].value
    assert metrics["combined.gps.mean_abs_error_m"].value > 0
    assert "circuit1.plan.end_point_pct" in metrics and "circuit1.vs_gps.mean_abs_error_m" in metrics
    assert metrics["vo_chip_rate_hz"].value > 1000  # the paper: > 1000 Hz possible
    assert not math.isnan(metrics["combined.eq1_literal.mean_abs_error_m"].value)
    assert paths and paths[0].exists()
    tums = sorted(p.name for p in (tmp_path / "tracks").iterdir())
    assert {"circuits-level1-vo.tum", "circuits-level1-gps.tum", "circuits-level1-truth.tum",
            "circuits-level1-plan.tum"} <= set(tums)
    tr = read_trajectory(tmp_path / "tracks" / "circuits-level1-vo.tum")
    assert len(tr) == metrics["frames"].value and np.isfinite(tr.positions_xyz).all()


def test_comparison_metrics_and_target_correction(tiny, tmp_path):
    from focalnav.experiments.odometry import comparison as ocmp

    trial = Trial("rectangle-target", {**tiny, "laps": 1}, 10)
    exp = registry.get("odometry-comparison-v3")
    metrics = {m.name: m for m in check_metrics(exp, trial, ocmp._run_trial(trial))}
    assert metrics["vo.mean_abs_error_m"].paper == 1.27 and metrics["px4flow.vs_gps.mean_abs_error_m"].paper == 1.54
    assert metrics["target_detections"].value > 0  # the tiny circuit passes over the target
    for name in ("vo", "px4flow", "vo-target", "opencv"):
        assert 0 <= metrics[f"{name}.mean_abs_error_m"].value < 5.0, name
    assert metrics["vo.mean_abs_error_m"].value < metrics["vo.no_motion.mean_abs_error_m"].value
    assert "px4flow.no_motion.mean_abs_error_m" not in metrics  # the baselines once, not per system
    # target correction visibly resets the error
    assert metrics["vo-target.mean_abs_error_m"].value < 0.7 * metrics["vo.mean_abs_error_m"].value
    assert metrics["vo_plus_target_chip_rate_hz"].value > 400  # the paper: ~400 Hz combined
    paths = ocmp._figures([_row(trial, "vo.mean_error_m")], tmp_path)
    assert paths[0].exists() and (tmp_path / "tracks" / "rectangle-target-vo-target.tum").exists()
