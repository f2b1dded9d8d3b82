"""stereo-mapping-v1: trial lists, the affine/homography and one net trial, the figure."""

from __future__ import annotations

import numpy as np

from focalnav.experiments import stereo_mapping as sm
from focalnav.experiments.registry import Trial
from focalnav.experiments.store import ResultRow


def test_trial_lists() -> None:
    quick, full = sm._trials("quick"), sm._trials("full")
    assert [t.key for t in quick][:2] == ["affine", "homography"] and len(quick) == 2 + 3
    assert len(full) == 2 + 3 * 5 and len({t.key for t in full}) == len(full)


def test_trials_and_figure(tmp_path) -> None:
    rows = []
    for trial in (Trial("affine", {"model": "affine"}), Trial("homography", {"model": "homography"}),
                  Trial("net-lm/seed0", {"model": "net", "method": "lm", "epochs": 60}, seed=0)):
        metrics = {m.name: m for m in sm._run_trial(trial)}
        rows += [ResultRow(experiment_id=sm.EXPERIMENT.id, trial_key=trial.key, metric=m.name, value=m.value,
                           unit=m.unit, paper=m.paper, note=m.note, seed=trial.seed, params=dict(trial.params),
                           elapsed_s=0.0, timestamp="") for m in metrics.values()]
        if trial.key == "affine":
            assert 3.0 < metrics["rms_px"].value < 4.0 and metrics["loo_px"].value > metrics["rms_px"].value
        if trial.key.startswith("net"):
            assert metrics["rms_px"].value < 1.5 and np.isfinite(metrics["goal_s"].value)
            assert metrics["goal_epochs"].value >= 1
    figs = sm._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["stereo-mapping-table1.png"] and figs[0].stat().st_size > 1000
