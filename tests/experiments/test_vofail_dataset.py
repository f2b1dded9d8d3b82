"""vofail-dataset-v1 on a short drive: metrics present, consistent and deterministic."""

from __future__ import annotations

import math

from focalnav.experiments import vofail_dataset as vd
from focalnav.experiments.registry import Trial


def test_trials_and_short_run():
    assert [t.key for t in vd._trials("quick")] == ["drive/seed0"]
    assert len(vd._trials("full")) == 3
    metrics = {m.name: m for m in vd._run_trial(Trial(key="drive/seed0", seed=0, params={"distance_m": 6.0}))}
    assert metrics["frames"].value == 23
    assert metrics["sub_trajectories"].value >= 1
    n = metrics["patches"].value
    assert n > 0 and metrics["patches"].paper == 600000.0
    assert sum(metrics[f"split.{s}.patches"].value for s in ("train", "val", "test")) == n
    assert 0.0 <= metrics["patches.good_fraction"].value <= 1.0
    assert metrics["region.gravel.frames"].value == 23
    assert math.isfinite(metrics["region.gravel.error_growth"].value)
    assert all(math.isfinite(m.value) or m.name.startswith(("distance_before_error.median", "split."))
               for m in metrics.values())
    vd.run_dataset.cache_clear()
    again = {m.name: m.value for m in vd._run_trial(Trial(key="drive/seed0", seed=0, params={"distance_m": 6.0}))}
    assert again.keys() == metrics.keys()
    for k, v in again.items():
        if k != "vo_rate_fps":
            assert v == metrics[k].value or (math.isnan(v) and math.isnan(metrics[k].value)), k
