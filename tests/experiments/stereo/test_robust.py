"""stereo-robust-v1: held-out seeds fixed and disjoint from the tuning ones, every condition
and baseline present; the quick profile's smoke run (slow)."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.registry import get as get_experiment
from focalnav.experiments.stereo import robust


def test_held_out_seeds_are_fixed_and_disjoint() -> None:
    assert robust.HELD_OUT_SEEDS == (200, 201, 202, 203, 204)  # fixed before any was run: do not change
    assert not set(robust.HELD_OUT_SEEDS) & set(robust.TUNING_SEEDS)
    exp = get_experiment("stereo-robust-v1")
    full = exp.trials("full")
    assert len(full) == len(robust.HELD_OUT_SEEDS) * len(robust.CONDITIONS) * len(robust.METHODS)
    assert {t.seed for t in full} == set(robust.HELD_OUT_SEEDS)
    assert {t.params["method"] for t in full} >= {"match-norm", "nprod", "always-go"}
    quick = exp.trials("quick")
    assert {t.seed for t in quick} <= set(robust.HELD_OUT_SEEDS) and len(quick) == len(robust.METHODS)
    both = robust.CONDITIONS["both"]
    assert both["roll_deg"] and both["pitch_deg"] and both["right_gain"] != 1 and both["right_offset"]
    assert robust.frame_times(0.2)[-1] < 15.5 and len(robust.frame_times(0.2)) == 78


@pytest.mark.slow
def test_quick_trials_run_and_the_do_nothing_baseline_scores_as_it_must() -> None:
    exp = get_experiment("stereo-robust-v1")
    metrics = {t.params["method"]: {m.name: m.value for m in exp.run_trial(t)} for t in exp.trials("quick")}
    go = metrics["always-go"]
    for name in ("left-front", "front", "right-front"):
        assert go[f"{name}/false_alarm"] == 0
        if go[f"{name}/tp"] + go[f"{name}/fn"] > 0:
            assert go[f"{name}/miss"] == 1.0
        # every method is scored on the same frames
        n = {m: d[f"{name}/tp"] + d[f"{name}/fn"] + d[f"{name}/fp"] + d[f"{name}/tn"] for m, d in metrics.items()}
        assert len(set(n.values())) == 1
    assert np.isfinite(metrics["match"]["front/threshold"])
    assert metrics["match-norm"]["fit_matches"] > 100
