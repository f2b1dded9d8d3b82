"""vofail-dataset-v6: profiles use the fixed course seeds; trial metrics on synthetic course data."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.registry import Trial
from focalnav.experiments.vofail import dataset as vd
from focalnav.systems.vofail.courses import (
    TEST_COURSE_SEEDS_V5,
    TEST_COURSE_SEEDS_V6,
    TRAIN_COURSE_SEEDS,
    TRAIN_COURSE_SEEDS_V6,
    VAL_COURSE_SEEDS_V6,
    CourseData,
    course_split_v6,
)


def fake_course(course: int, distance_m: float = 80.0) -> CourseData:
    """80 m: gravel to 40 m (textured patches, good), sand beyond (flat, poor on the local label);
    the since-restart label is good on the first 50 m only (error growing with distance)."""
    rng = np.random.default_rng(course)
    s = np.repeat(np.arange(7.5, distance_m, 0.25), 3)
    sand = s >= 40.0
    x = np.where(sand[:, None, None], 150 + rng.normal(0, 1.5, (len(s), 16, 96)), 110 + rng.normal(0, 35, (len(s), 16, 96)))
    fs = np.arange(0.0, distance_m, 4 / 15)
    freg = np.where(fs >= 40.0, "sand", "gravel")
    drift = np.where(freg == "sand", 12.0, 1.0) + 0.1 * course
    drift[(fs < 10.0) | ((fs >= 40.0) & (fs < 50.0))] = np.nan  # no whole 10 m window in one region
    return CourseData(course=course, split="train", distance_m=distance_m,
                      patches=np.clip(x, 0, 255).astype(np.uint8), target_path_m=s, back_m=np.full(len(s), 3.0),
                      region=np.where(sand, "sand", "gravel"), good_since_restart=s < 50.0, good_local=~sand,
                      frame_path_m=fs, frame_region=freg, errors_m=0.03 * fs, tracked=np.ones(len(fs), bool),
                      drift_pct=drift, sub_distance_m=np.array([40.0, distance_m - 40.0]),
                      sub_failed=np.array([True, False]), calib_methods=("collinear-fallback", "umeyama"),
                      calib_clipped=1, vo_seconds=2.0)


def test_profiles_use_the_fixed_course_seeds_and_quick_never_the_held_out_ones():
    full = vd._trials("full")
    assert [t.params["course"] for t in full] == [*TRAIN_COURSE_SEEDS_V6, *VAL_COURSE_SEEDS_V6, *TEST_COURSE_SEEDS_V6]
    assert {t.params["role"] for t in full if t.params["course"] in TEST_COURSE_SEEDS_V6} == {"test"}
    quick = vd._trials("quick")
    assert all(t.params["course"] in TRAIN_COURSE_SEEDS for t in quick) and len(quick) == 3
    assert vd.EXPERIMENT.id == "vofail-dataset-v6"
    # v6's held-out courses are new (named in docs/vofail.md); v5's looked-at 301-303 train in v6
    assert TEST_COURSE_SEEDS_V6 == (401, 402, 403, 404) and set(TEST_COURSE_SEEDS_V5) <= set(TRAIN_COURSE_SEEDS_V6)
    assert not set(TEST_COURSE_SEEDS_V6) & {*TRAIN_COURSE_SEEDS_V6, *VAL_COURSE_SEEDS_V6}
    assert not set(TRAIN_COURSE_SEEDS_V6) & set(VAL_COURSE_SEEDS_V6)
    assert [course_split_v6(s) for s in (1, 301, 7, 103, 404, 999)] == ["train", "train", "val", "val", "test", "unused"]


def test_trial_metrics_on_synthetic_course(monkeypatch, result_rows, tmp_path):
    monkeypatch.setattr(vd, "course", fake_course)
    t = Trial(key="course1", params={"course": 1, "distance_m": 80.0, "role": "train"})
    m = {x.name: x.value for x in vd._run_trial(t)}
    d = fake_course(1)
    assert m["patches"] == len(d) and m["failures"] == 1 and m["distance_before_error.median_m"] == 40.0
    assert m["patches.good_fraction.local"] == pytest.approx(d.good_local.mean())
    assert m["patches.good_fraction.since_restart"] == pytest.approx((d.target_path_m < 50).mean())
    assert m["patches.label_agreement"] == pytest.approx((d.good_local == d.good_since_restart).mean())
    assert m["region.gravel.drift_pct"] == pytest.approx(1.1) and m["region.sand.drift_pct"] == pytest.approx(12.1)
    assert m["region.gravel.drift_frames"] == np.isfinite(d.drift_pct[d.frame_region == "gravel"]).sum()
    assert m["region.sand.good_fraction.local"] == 0.0 and "region.mud.drift_pct" not in m
    assert m["calibrations.collinear_fallback"] == 1 and m["calibrations.scale_clipped"] == 1
    # drift over several courses: the median over all their in-region frames
    both = vd.drift_by_terrain([fake_course(1), fake_course(2)])
    assert both["gravel"][0] == pytest.approx(np.median(np.r_[np.full(both["gravel"][1] // 2, 1.1),
                                                               np.full(both["gravel"][1] // 2, 1.2)]))
    assert np.isnan(both["mud"][0]) and both["mud"][1] == 0
    rows = result_rows(vd.EXPERIMENT.id, "course1", vd._run_trial(t), params=t.params)
    assert [p.name for p in vd._figures(rows, tmp_path)] == ["vofail-dataset-v6-drift.png"]
