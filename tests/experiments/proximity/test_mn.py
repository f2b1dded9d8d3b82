"""proximity-mn-study-v3: trials list and one tiny trial end to end (with figures)."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.proximity import mn as pm
from focalnav.experiments.registry import Trial
from focalnav.systems.proximity.data import DatasetSpec


def test_quick_and_full_trials() -> None:
    quick = pm._trials("quick")
    assert len(quick) == 10 and len({t.key for t in quick}) == 10
    assert {t.params["mask"] for t in quick} == {"1000", "0100", "0010", "0001", "1111"}
    assert {t.params["n_hidden"] for t in quick} == {4, 12}
    assert pm._spec_from(quick[0].params) == pm.V2_QUICK_SPEC
    full = pm._trials("full")
    assert len(full) == 2 * 2 and {t.params["mask"] for t in full} == {"1111", "1000"}
    assert {t.params["n_hidden"] for t in full} == {12}
    # v3 runs on chip set-up v2 with the v2 driver; the spec survives the trial params
    assert pm._spec_from(full[0].params) == pm.V2_FULL_SPEC and pm.V2_FULL_SPEC.features == "v2"


def test_spec_params_round_trip() -> None:
    from focalnav.systems.proximity.driver import DriverConfig

    for spec in (pm.QUICK_SPEC, pm.FULL_SPEC, pm.V2_QUICK_SPEC, pm.V2_FULL_SPEC,
                 DatasetSpec(error=1, features="v2", driver=DriverConfig(near_goal_m=(0.2, 0.4)),
                             scenarios=("proximity-train-room-b-v1",))):
        assert pm._spec_from(pm._spec_params(spec)) == spec
    # the first data set's params are those of the earlier experiment versions (no new keys)
    assert set(pm._spec_params(pm.FULL_SPEC)) == {"n_trials", "n_train", "min_duration_s", "max_duration_s",
                                                  "data_seed"}


def test_one_tiny_trial_end_to_end(result_rows, tmp_path) -> None:
    spec = DatasetSpec(n_trials=2, n_train=1, min_duration_s=1.5, max_duration_s=2.0)
    rows = []
    for mask in ("1000", "1111"):
        trial = Trial(key=f"left-M{mask}", seed=0, params={"mask": mask, "n_hidden": 3, "sample": 0, "side": "left",
                                                          "epochs": 3, "trainer": "trainbr", **pm._spec_params(spec)})
        metrics = {m.name: m for m in pm._run_trial(trial)}
        assert set(metrics) == {"test_mse", "test_mse_std", "train_mse", "epochs", "train_time", "constant_test_mse",
                                "test_mse_vs_constant", "in_range_test_mse", "constant_in_range_mse",
                                "in_range_fraction"}
        assert np.isfinite(metrics["test_mse"].value) and metrics["test_mse"].unit == "m^2"
        # the constant baseline, recomputed here from the data: mean training target, led 3 steps
        data = pm.dataset(spec).augmented()
        const = np.concatenate([t.ir[3:, 0] for t in data.train]).mean()
        y = [t.ir[3:, 0] for t in data.test]
        assert metrics["constant_test_mse"].value == pytest.approx(np.mean([np.mean((v - const) ** 2) for v in y]))
        assert metrics["test_mse_vs_constant"].value == pytest.approx(
            metrics["test_mse"].value / metrics["constant_test_mse"].value)
        model = pm.trained_net(*pm._key(trial.params))
        assert pm.baseline_errors(model, pm.dataset(spec))["test_mse"] == pytest.approx(metrics["test_mse"].value)
        near = np.concatenate([t.ir_true[3:, 0] for t in data.test]) < 0.8
        assert metrics["in_range_fraction"].value == pytest.approx(near.mean())
        if near.any():
            err = np.concatenate(y)[near] - const
            assert metrics["constant_in_range_mse"].value == pytest.approx(np.mean(err ** 2))
        assert metrics["epochs"].value <= 3
        rows += result_rows(pm.EXPERIMENT.id, trial.key, metrics.values(), seed=0, params=trial.params)
    figs = pm._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-mn-fig7.png", "proximity-mn-fig8.png"]
    assert all(p.stat().st_size > 1000 for p in figs)
