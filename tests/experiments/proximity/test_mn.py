"""proximity-mn-study-v1: trials list and one tiny trial end to end (with figures)."""

from __future__ import annotations

import numpy as np

from focalnav.experiments.proximity import mn as pm
from focalnav.experiments.registry import Trial
from focalnav.systems.proximity.data import DatasetSpec


def test_quick_and_full_trials() -> None:
    quick = pm._trials("quick")
    assert len(quick) == 10 and len({t.key for t in quick}) == 10
    assert {t.params["mask"] for t in quick} == {"1000", "0100", "0010", "0001", "1111"}
    assert {t.params["n_hidden"] for t in quick} == {4, 12}
    assert pm._spec_from(quick[0].params) == pm.QUICK_SPEC
    full = pm._trials("full")
    assert len(full) == 15 * 7 * 3 * 2
    assert {t.params["n_hidden"] for t in full} == set(range(4, 17, 2))


def test_one_tiny_trial_end_to_end(result_rows, tmp_path) -> None:
    spec = DatasetSpec(n_trials=2, n_train=1, min_duration_s=1.5, max_duration_s=2.0)
    rows = []
    for mask in ("1000", "1111"):
        trial = Trial(key=f"left-M{mask}", seed=0, params={"mask": mask, "n_hidden": 3, "sample": 0, "side": "left",
                                                          "epochs": 3, "trainer": "trainbr", **pm._spec_params(spec)})
        metrics = {m.name: m for m in pm._run_trial(trial)}
        assert set(metrics) == {"test_mse", "test_mse_std", "train_mse", "epochs", "train_time"}
        assert np.isfinite(metrics["test_mse"].value) and metrics["test_mse"].unit == "m^2"
        assert metrics["epochs"].value <= 3
        rows += result_rows(pm.EXPERIMENT.id, trial.key, metrics.values(), seed=0, params=trial.params)
    figs = pm._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["proximity-mn-fig7.png", "proximity-mn-fig8.png"]
    assert all(p.stat().st_size > 1000 for p in figs)
