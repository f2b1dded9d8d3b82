"""vofail-dataset-v2 on a short drive: metrics present, consistent and deterministic."""

from __future__ import annotations

import math

import pytest

from focalnav.experiments.registry import Trial
from focalnav.experiments.vofail import dataset as vd


def test_trials_and_short_run():
    assert [t.key for t in vd._trials("quick")] == ["drive/seed0"]
    assert vd.EXPERIMENT.id == "vofail-dataset-v2"
    assert len(vd._trials("full")) == 3
    metrics = {m.name: m for m in vd._run_trial(Trial(key="drive/seed0", seed=0, params={"distance_m": 9.0}))}
    assert metrics["frames"].value == 34
    assert metrics["sub_trajectories"].value >= 1
    n = metrics["patches"].value
    # labels need 5 m of window and 2.5 m of lead: targets from 7.5 m on
    assert n > 0 and metrics["patches"].paper == 600000.0
    assert sum(metrics[f"split.{s}.patches"].value for s in ("train", "val", "test")) == n
    assert 0.0 <= metrics["patches.good_fraction"].value <= 1.0
    assert metrics["region.gravel.frames"].value == 34
    assert math.isfinite(metrics["region.gravel.error_growth"].value)
    # 9 m (gravel to 10 m): no frame has a whole 5 m window behind and 8 m ahead in one region, so no interior growth
    assert math.isnan(metrics["region.gravel.local_error_growth"].value)
    assert metrics["region.gravel.interior_frames"].value == 0
    assert 0 <= metrics["local_error.median_m"].value < 0.5  # gravel: well tracked
    assert all(math.isfinite(m.value) or m.name.startswith(("distance_before_error.median", "split."))
               or m.name.endswith("local_error_growth") for m in metrics.values())
    vd.run_dataset.cache_clear()
    again = {m.name: m.value for m in vd._run_trial(Trial(key="drive/seed0", seed=0, params={"distance_m": 9.0}))}
    assert again.keys() == metrics.keys()
    for k, v in again.items():
        if k != "vo_rate_fps":
            assert v == metrics[k].value or (math.isnan(v) and math.isnan(metrics[k].value)), k


def test_region_growth_uses_interior_frames_of_each_region():
    from types import SimpleNamespace

    import numpy as np

    from focalnav.systems.vofail.drive import VOFailConfig
    from focalnav.world.scenarios import offroad_v2_layout

    cfg = VOFailConfig(distance_m=120.0)
    x = np.arange(0.0, 200.0, 0.25)
    layout = offroad_v2_layout()
    names = [next(n for n, a, b in layout if a <= v < b) for v in x]
    log = SimpleNamespace(body_xyz=np.column_stack([x, 0 * x, 0 * x]), regions=tuple(names),
                          path_m=x)
    rate = {"gravel": 0.01, "low texture": 0.3, "repetitive": 0.1, "grass": 0.4, "dark": 0.1, "buildings": 0.005}
    local = np.array([5.0 * rate[n] for n in names])
    local[x < 5.0] = np.nan  # no 5 m window behind yet
    local[39] = 99.0  # 9.75 m: gravel, but low texture 0.25 m ahead -- not an interior frame
    n = len(x)
    run = SimpleNamespace(restarts=SimpleNamespace(errors_m=0.02 * x, sub_id=np.zeros(n, int)),
                          tracked=np.ones(n, bool))
    g = vd.region_growth(cfg, log, run, local)
    for name, r in rate.items():
        assert g[name]["local_growth"] == pytest.approx(r), name
        assert g[name]["restart_growth"] == pytest.approx(0.02)
    # interior frames: [x - 5, x + 8] inside the frame's own segment (within the 0.5 m probe step)
    inner = vd.interior(cfg, log)
    for (name, a, b) in layout:
        m = (x >= a) & (x < b)
        if not m.any():
            continue
        expect = m & (x - 5.0 >= a) & (x + 8.0 < b)
        assert (inner[m] == expect[m]).mean() > 0.9, name
        assert not inner[m & ~((x - 5.5 >= a) & (x + 8.5 < b)) & ~expect].any()
