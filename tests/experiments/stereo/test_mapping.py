"""stereo-mapping-v1: trial lists, the affine/homography and one net trial, the figure."""

from __future__ import annotations

import numpy as np

from focalnav.experiments.registry import Trial
from focalnav.experiments.stereo import mapping as sm


def test_trial_lists() -> None:
    quick, full = sm._trials("quick"), sm._trials("full")
    assert [t.key for t in quick][:2] == ["affine", "homography"] and len(quick) == 2 + 3
    assert len(full) == 2 + 3 * 5 and len({t.key for t in full}) == len(full)


def test_trials_and_figure(result_rows, tmp_path) -> None:
    rows = []
    for trial in (Trial("affine", {"model": "affine"}), Trial("homography", {"model": "homography"}),
                  Trial("net-lm/seed0", {"model": "net", "method": "lm", "epochs": 60}, seed=0)):
        metrics = {m.name: m for m in sm._run_trial(trial)}
        rows += result_rows(sm.EXPERIMENT.id, trial.key, metrics.values(), seed=trial.seed, params=trial.params)
        if trial.key == "affine":
            assert 3.0 < metrics["rms_px"].value < 4.0 and metrics["loo_px"].value > metrics["rms_px"].value
        if trial.key.startswith("net"):
            assert metrics["rms_px"].value < 1.5 and np.isfinite(metrics["goal_s"].value)
            assert metrics["goal_epochs"].value >= 1
    figs = sm._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["stereo-mapping-table1.png"] and figs[0].stat().st_size > 1000
