"""vofail-dataset-v2 on a short drive: metrics present, consistent and deterministic."""

from __future__ import annotations

import math

from focalnav.experiments import vofail_dataset as vd
from focalnav.experiments.registry import Trial


def test_trials_and_short_run():
    assert [t.key for t in vd._trials("quick")] == ["drive/seed0"]
    assert vd.EXPERIMENT.id == "vofail-dataset-v2"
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
    # 6 m: no frame has a whole 5 m window behind and 8 m ahead in one region, so no interior growth
    assert math.isnan(metrics["region.gravel.local_error_growth"].value)
    assert metrics["region.gravel.interior_frames"].value == 0
    assert 0 <= metrics["local_error.median_m"].value < 0.5  # gravel: well tracked
    assert all(math.isfinite(m.value) or m.name.startswith(("distance_before_error.median", "split."))
               or m.name.endswith("local_error_growth") for m in metrics.values())
    vd.run_dataset.cache_clear()
    again = {m.name: m.value for m in vd._run_trial(Trial(key="drive/seed0", seed=0, params={"distance_m": 6.0}))}
    assert again.keys() == metrics.keys()
    for k, v in again.items():
        if k != "vo_rate_fps":
            assert v == metrics[k].value or (math.isnan(v) and math.isnan(metrics[k].value)), k
