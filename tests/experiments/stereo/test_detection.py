"""stereo-detection-v2: trial lists, the NN and v-disparity trials on the quick sequence, the figure."""

from __future__ import annotations

import numpy as np

from focalnav.experiments.stereo import detection as sd


def test_trial_lists() -> None:
    quick, full = sd._trials("quick"), sd._trials("full")
    assert len(quick) == len(sd.METHODS) + 1 and quick[-1].params["method"] == "timing"
    assert len(full) == 5 * len(sd.METHODS) + 1 and len({t.key for t in full}) == len(full)
    assert len(sd.FRAME_TIMES) == 80 and sd.frame_times(0.2) == sd.FRAME_TIMES
    assert len(sd.frame_times(0.1)) == 160 and {t.params.get("step") for t in full[:-1]} == {0.1}
    assert {t.params["step"] for t in quick if t.params["method"] != "timing"} == {0.2}


#: the test's frame step: every other quick-profile frame (40 of 80; the same trial code, half
#: the renders and detections)
TEST_STEP = 0.4


def test_nn_and_vdisparity_trials_and_figure(result_rows, tmp_path) -> None:
    import dataclasses

    rows = []
    for key in ("nn/seed0", "nn-match/seed0", "nn-lr/seed0", "vdisp-sgbm/seed0", "ipm/seed0"):
        trial = next(t for t in sd._trials("quick") if t.key == key)
        trial = dataclasses.replace(trial, params={**trial.params, "step": TEST_STEP})
        metrics = {m.name: m for m in sd._run_trial(trial)}
        rows += result_rows(sd.EXPERIMENT.id, trial.key, metrics.values(), seed=0, params=trial.params)
        for region in sd.SUBREGIONS:
            assert f"{region}/f1" in metrics
            assert metrics[f"{region}/shadow_fp"].value == 0  # shadows are not obstacles
        assert 0.5 < metrics["decision_agreement"].value <= 1.0
        if key in ("nn-match/seed0", "nn-lr/seed0"):
            # focalnav's variants: T per sub-region from held-out obstacle-free pairs, below 1
            ts = [metrics[f"{r}/threshold"].value for r in sd.SUBREGIONS]
            assert all(0.9 < t < 1.0 for t in ts) and "threshold" not in metrics
            # the target: F1 >= 0.9 in every sub-region (shadow-only frames checked above)
            assert all(metrics[f"{r}/f1"].value >= 0.9 for r in sd.SUBREGIONS)
            assert all(metrics[f"{r}/recall"].value == 1.0 for r in sd.SUBREGIONS)
        elif key.startswith("nn"):
            assert metrics["threshold"].value == 0.95 and metrics["threshold"].paper == 0.95
            assert metrics["fit_rms"].value < 1.0 and metrics["fit_loo"].value < 1.0
            # precise at the paper's T: nothing flagged on clear road (precision 1, or undefined
            # where a sub-region has no flag on these 40 frames), and something flagged
            prec = np.array([metrics[f"{r}/precision"].value for r in sd.SUBREGIONS])
            assert np.all((prec == 1.0) | np.isnan(prec)) and (prec == 1.0).any()
        if key.startswith("vdisp"):
            assert metrics["front/f1"].value >= 0.9
    figs = sd._figures(rows, tmp_path)
    assert [p.name for p in figs] == ["stereo-detection-fig10.png"] and figs[0].stat().st_size > 5000
