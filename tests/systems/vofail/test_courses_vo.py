"""vofail v3 pieces: held-out course seeds, course drives, sub-pixel disparity, bounded calibration,
drift per region."""

import numpy as np
import pytest
from scipy import ndimage

from focalnav.core.errors import InputError
from focalnav.systems.vofail import (
    TEST_COURSE_SEEDS,
    TRAIN_COURSE_SEEDS,
    VAL_COURSE_SEEDS,
    DriveLog,
    RestartRun,
    VORun,
    course_split,
    drift_by_region,
    fit_similarity,
    record_course_drive,
    similarity_fit,
    subpixel_disparity,
)


def test_course_splits_are_disjoint_and_fixed():
    assert set(TRAIN_COURSE_SEEDS).isdisjoint(VAL_COURSE_SEEDS)
    assert set(TRAIN_COURSE_SEEDS + VAL_COURSE_SEEDS).isdisjoint(TEST_COURSE_SEEDS)
    assert TEST_COURSE_SEEDS == (101, 102, 103)  # the hold-out named in docs/vofail.md
    assert [course_split(s) for s in (1, 7, 101, 55)] == ["train", "val", "test", "unused"]
    from focalnav.systems.vofail.courses import TEST_COURSE_SEEDS_V4

    assert TEST_COURSE_SEEDS_V4 == (201, 202, 203)  # v4's hold-out, named in docs/vofail.md


def test_v6_held_out_draw_rule_needs_both_classes_of_both_labels():
    from focalnav.systems.vofail.courses import (
        TEST_CANDIDATES_V6,
        TEST_COURSE_SEEDS_V6,
        accepts_test_course_v6,
    )

    both = np.arange(100) < 50
    assert accepts_test_course_v6(both, np.arange(100) < 90)  # 10 % minority: accepted
    assert not accepts_test_course_v6(both, np.arange(100) < 91)  # 9 %: rejected (v5's course 303: 0 %)
    # the minority may be either class, on either label
    assert accepts_test_course_v6(np.arange(100) < 10, both) and not accepts_test_course_v6(np.arange(100) < 9, both)
    assert not accepts_test_course_v6(np.ones(100, bool), both) and not accepts_test_course_v6([], both)
    assert TEST_COURSE_SEEDS_V6 == TEST_CANDIDATES_V6[:4] == (401, 402, 403, 404)  # named in docs/vofail.md


def test_record_course_drive_is_seeded_and_checks_input():
    a = record_course_drive(2, 2.0, noise_seed=1)
    b = record_course_drive(2, 2.0, noise_seed=1)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert a.left.shape == (8, 240, 320) and a.left.dtype == np.uint8
    assert not np.array_equal(a.left, record_course_drive(2, 2.0, noise_seed=2).left)
    assert np.allclose(np.diff(a.path_m), 4.0 / 15.0, rtol=1e-3)
    assert a.regions[0] == "gravel"  # the lead-in
    with pytest.raises(InputError, match="distance_m"):
        record_course_drive(2, 0.5)
    with pytest.raises(InputError, match="camera_noise"):
        record_course_drive(2, 2.0, camera_noise=float("nan"))


def test_subpixel_disparity_recovers_a_known_fractional_shift():
    rng = np.random.default_rng(0)
    left = ndimage.gaussian_filter(rng.uniform(0, 255, (60, 120)), 1.2)
    rms_int, rms_sub = [], []
    for true_d in (4.25, 6.5, 9.8):
        right = ndimage.shift(left, (0, -true_d), order=3, mode="nearest")  # scipy as the oracle
        cols = np.arange(30, 100, 7)
        rows = np.full(len(cols), 30)
        rough = np.full(len(cols), np.round(true_d) + 1.0)  # one pixel off: the search corrects it
        d = subpixel_disparity(left, right, cols, rows, rough)
        rms_sub.append(np.sqrt(np.mean((d - true_d) ** 2)))
        rms_int.append(np.sqrt(np.mean((np.round(true_d) - true_d) ** 2)))
    assert max(rms_sub) < 0.1
    assert np.mean(rms_sub) < 0.4 * np.mean(rms_int)
    # a window that leaves the image keeps the input disparity
    assert subpixel_disparity(left, left, np.array([1]), np.array([30]), np.array([3.0]))[0] == 3.0


def test_fit_similarity_names_the_fallback_and_bounds_the_scale():
    line = np.column_stack([np.linspace(0, 3, 20), np.zeros(20), np.zeros(20)])
    f = fit_similarity(line, 1.43 * line + [1.0, 2.0, 0.0], scale_bound=0.1)
    assert f.method == "collinear-fallback"
    assert f.raw_scale == pytest.approx(1.43)
    assert f.scale == pytest.approx(1.1) and f.scale_clipped
    assert np.allclose(f.rotation, np.eye(3))
    # translation refitted for the clipped scale: the centroids still coincide
    assert np.allclose(f.scale * line.mean(axis=0) + f.translation, (1.43 * line + [1.0, 2.0, 0.0]).mean(axis=0))
    # unbounded, the v2 fit is unchanged
    _rot, _t, c = similarity_fit(line, 1.43 * line + 1.0)
    assert c == pytest.approx(1.43)
    # a nearly straight (2 cm wiggle over 3 m) set is collinear by the ratio, Umeyama without it
    wiggle = line + np.column_stack([np.zeros(20), 0.01 * np.sin(np.arange(20)), np.zeros(20)])
    assert fit_similarity(wiggle, wiggle, collinear_ratio=0.05).method == "collinear-fallback"
    assert fit_similarity(wiggle, wiggle).method == "umeyama"
    with pytest.raises(InputError, match="scale_bound"):
        fit_similarity(line, line, scale_bound=-1)


def test_drift_by_region_uses_whole_windows_inside_a_region():
    n = 81
    x = np.arange(n) * 0.5  # 40 m
    true = np.tile(np.eye(4), (n, 1, 1))
    true[:, 0, 3] = x
    est = true.copy()
    est[:, 0, 3] = np.where(x < 20, x, 20 + 1.1 * (x - 20))  # exact on a, 10 % too long on b
    regions = tuple("a" if xi < 20 else "b" for xi in x)
    img = np.zeros((n, 16, 16), np.uint8)
    log = DriveLog(np.arange(n) / 15.0, true[:, :3, 3], true, img, img, regions, 100.0, (8.0, 8.0), 0.2)
    restarts = RestartRun(est[:, :3, 3], np.zeros(n), np.zeros(n, int), np.array([0]), np.array([n - 1]),
                          np.array([40.0]), np.array([False]))
    run = VORun(restarts, np.ones(n, bool), np.zeros(n, int), 0.0, est, np.eye(1, n, 0, bool)[0])
    d = drift_by_region(log, run, window_m=5.0)
    assert d["a"][0] == pytest.approx(0.0, abs=1e-9)
    assert d["b"][0] == pytest.approx(10.0, rel=1e-6)
    assert d["a"][1] > 0 and d["b"][1] > 0
    assert np.isnan(drift_by_region(log, run, window_m=30.0)["a"][0])


def test_region_window_drift_matches_a_brute_force_scan():
    from focalnav.systems.vofail.courses import region_window_drift

    rng = np.random.default_rng(3)
    s = np.cumsum(rng.uniform(0.2, 0.3, 200))
    reg = np.where(s < 12.0, "gravel", np.where(s < 30.0, "sand", "grass"))
    w = rng.uniform(0, 1, 200)
    w[:5] = np.nan
    got = region_window_drift(s, reg, w, 10.0)
    for k in range(200):
        back = [j for j in range(k + 1) if s[j] <= s[k] - 10.0]
        ok = back and np.isfinite(w[k]) and all(reg[i] == reg[k] for i in range(back[-1], k + 1))
        if ok:
            assert got[k] == pytest.approx(10.0 * w[k]), k
        else:
            assert np.isnan(got[k]), k
    assert np.isfinite(got[reg == "sand"]).sum() > 0 and np.isnan(got[s < 10.0]).all()


def test_course_data_v4_labels_both_ways_and_round_trips_the_disk_cache(tmp_path, monkeypatch):
    """v4, the experiments' path (v3's ``course_data`` is removed)."""
    from focalnav.systems.vofail import courses_v4 as v4

    monkeypatch.setenv("FOCALNAV_CACHE_DIR", str(tmp_path))
    d = v4.course_data_v4(2, 12.0)
    assert d.split == "train" and len(d) > 0 and d.patches.shape[1:] == (16, 96)
    # the local label needs 7.5 m of driving behind the place; the paper's label is the error
    # since restart < 1 m on a frame where the VO is not lost
    assert d.target_path_m.min() >= 7.5 - 1e-9
    frame = np.clip(np.searchsorted(d.frame_path_m, d.target_path_m - 1e-9), 0, len(d.frame_path_m) - 1)
    np.testing.assert_array_equal(d.good_since_restart, (d.errors_m[frame] < 1.0) & d.tracked[frame])
    assert (d.errors_m <= v4.RESTART_M + 0.5).all()  # restarted once past 1 m (one frame's step beyond)
    np.testing.assert_array_equal(d.labels("local"), d.good_local)
    with pytest.raises(InputError, match="label must be"):
        d.labels("paper")
    assert set(d.region) <= {"gravel", "rock", "dirt", "sand", "grass", "mud"}
    assert set(d.calib_methods) <= {"umeyama", "collinear-fallback"} and d.calib_clipped == 0
    files = list(tmp_path.glob("vofail-course-vo/*/vo.npz"))
    assert len(files) == 1
    again = v4.course_data_v4(2, 12.0)  # from the cache file
    for k in ("patches", "good_local", "good_since_restart", "region", "drift_pct", "errors_m", "tracked"):
        np.testing.assert_array_equal(getattr(again, k), getattr(d, k), err_msg=k)
    assert again.vo_seconds == pytest.approx(d.vo_seconds)
    # a stricter lost rule only adds poor frames
    strict = v4.course_data_v4(2, 12.0, lost_min_inliers=10_000)
    assert not strict.tracked.any() and not strict.good_since_restart.any()


def test_v4_restarts_on_lost_frames_at_1_m_with_a_metric_calibration():
    from focalnav.systems.vofail.courses import (
        TEST_COURSE_SEEDS_V4,
        TRAIN_COURSE_SEEDS,
        VAL_COURSE_SEEDS_V4,
    )
    from focalnav.systems.vofail.courses_v4 import (
        RESTART_M,
        course_split_v4,
        label_definition_v4,
        restarts_from_motion,
    )
    from focalnav.systems.vofail.restarts import fit_similarity

    assert not set(TEST_COURSE_SEEDS_V4) & (set(TRAIN_COURSE_SEEDS) | set(VAL_COURSE_SEEDS_V4))
    assert [course_split_v4(s) for s in (1, 7, 101, 201, 999)] == ["train", "val", "val", "test", "unused"]
    assert "past 1 m" in label_definition_v4("since-restart") and "below 30 PnP" in label_definition_v4("since-restart")
    assert "local" in label_definition_v4("local")
    # a straight 40 m drive at 0.25 m per frame; the VO is exact but 5 % long from frame 40 on
    n = 161
    true = np.tile(np.eye(4), (n, 1, 1))
    true[:, 0, 3] = 0.25 * np.arange(n)
    step = np.where(np.arange(1, n) >= 40, 0.2625, 0.25)
    raw = np.tile(np.eye(4), (n, 1, 1))
    raw[1:, 0, 3] = np.cumsum(step)
    lost = np.zeros(n, bool)
    lost[100] = True
    rr, started = restarts_from_motion(true, raw, lost, 40.0)
    # the error grows 0.0125 m per frame from frame 40: past 1 m at frame 40 + 81 = 121 -- but the
    # lost frame 100 restarts first, so no sub-trajectory reaches 1 m: restarts at 0 and 101 only
    assert list(np.flatnonzero(started)) == [0, 101] and rr.failed.tolist() == [True, False]
    assert rr.errors_m.max() < RESTART_M
    lost[:] = False
    rr, started = restarts_from_motion(true, raw, lost, 40.0)
    first = int(np.flatnonzero(rr.errors_m > RESTART_M)[0])
    assert started[first + 1] and rr.errors_m[first + 1] == pytest.approx(0.0, abs=1e-9)
    assert all(f.scale == 1.0 and not f.scale_clipped for f in rr.calibrations)
    with pytest.raises(InputError, match=r"\(N, 4, 4\).*\(161, 4, 4\) and \(160, 4, 4\)"):
        restarts_from_motion(true, raw[:-1], lost, 40.0)
    with pytest.raises(InputError, match="N, 4, 4"):
        restarts_from_motion(true[:, :3], raw[:, :3], lost, 40.0)
    from focalnav.systems.vofail.courses_v4 import course_data_v4

    for bad in ({"lost_min_inliers": -1}, {"lost_min_inliers": 2.5}, {"lead_m": -1.0}, {"lead_m": float("nan")}):
        with pytest.raises(InputError, match=next(iter(bad))):
            course_data_v4(2, 12.0, **bad)  # refused before any driving
    # the metric fit: scale 1 and a translation by the mean offset, where the Sim(3) fit takes 1.05
    est = np.column_stack([1.05 * np.arange(10.0), np.zeros(10), np.zeros(10)])
    ref = np.column_stack([np.arange(10.0) + 0.3, np.zeros(10), np.zeros(10)])
    f = fit_similarity(est, ref, collinear_ratio=0.05, metric=True)
    assert f.scale == 1.0 and f.raw_scale == pytest.approx(1 / 1.05)
    np.testing.assert_allclose(f.translation, ref.mean(0) - est.mean(0))
