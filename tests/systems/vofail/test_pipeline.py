"""Stereo VO, restarts, back-projection, patches and place splits of the VO-failure pipeline."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.core.geometry import euler_to_matrix
from focalnav.systems.vofail.drive import VOFailConfig, ground_regions, record_drive
from focalnav.systems.vofail.patches import (
    cut_patch,
    cut_patches,
    label_errors,
    lead_errors,
    project_points,
    split_by_place,
)
from focalnav.systems.vofail.restarts import (
    run_vo,
    run_with_restarts,
    similarity_fit,
    windowed_errors,
)
from focalnav.systems.vofail.stereo_vo import StereoVO
from focalnav.world.scenarios import offroad_v2_layout


@pytest.fixture(scope="module")
def short_log():
    # the first 5 m of the route: well-textured gravel, 19 frames
    return record_drive(VOFailConfig(distance_m=5.0, seed=0))


def test_vo_tracks_textured_straight_segment(short_log):
    run = run_vo(short_log, VOFailConfig(distance_m=5.0, calib_m=100.0))  # no calibration: raw VO
    assert run.tracked[1:].all()
    assert run.restarts.n_sub == 1
    # 5 m of gravel: raw stereo VO within 0.2 m of the truth (measured 0.08 m)
    assert run.restarts.errors_m.max() < 0.2
    assert run.inliers[1:].min() >= 15


def test_vo_is_deterministic(short_log):
    a = run_vo(short_log).restarts.errors_m
    b = run_vo(short_log).restarts.errors_m
    np.testing.assert_array_equal(a, b)


def test_vo_loses_tracking_on_blank_images():
    vo = StereoVO(160.0, (159.5, 119.5), 0.24)
    blank = np.full((240, 320), 128, np.uint8)
    vo.step(blank, blank)
    step = vo.step(blank, blank)
    assert not step.tracked and step.n_stereo == 0
    np.testing.assert_array_equal(step.cam2world.translation, np.zeros(3))


def test_vo_bad_input():
    vo = StereoVO(160.0, (159.5, 119.5), 0.24)
    with pytest.raises(InputError, match="left image"):
        vo.step(np.zeros((240, 320, 3)), np.zeros((240, 320)))
    with pytest.raises(InputError, match="NaN"):
        vo.step(np.full((240, 320), np.nan), np.zeros((240, 320)))
    with pytest.raises(InputError, match="differ"):
        vo.step(np.zeros((240, 320)), np.zeros((200, 320)))
    with pytest.raises(InputError, match="focal_px"):
        StereoVO(float("nan"), (0, 0), 0.24)
    with pytest.raises(ConfigError, match="threshold_m"):
        VOFailConfig(threshold_m=-1.0)


def test_restart_when_error_exceeds_threshold():
    n = 100
    truth = np.column_stack([np.arange(n) * 0.25, np.zeros(n), np.zeros(n)])  # 0.25 m per frame
    state = {"k0": 0}

    def estimate(k, restart):
        if restart:
            state["k0"] = k
        # synthetic drift: 0.4 m of lateral error per frame since the (re)start
        return truth[k] + np.array([0.0, 0.4 * (k - state["k0"]), 0.0])

    run = run_with_restarts(estimate, truth, threshold_m=5.0, calib_m=1e9)
    # error 0.4 * j exceeds 5 m first at j = 13 -> sub-trajectories of 14 frames
    np.testing.assert_array_equal(run.sub_start[:3], [0, 14, 28])
    np.testing.assert_array_equal(run.sub_end[:3], [13, 27, 41])
    assert run.failed[:-1].all() and not run.failed[-1]
    assert run.n_sub == 8
    np.testing.assert_allclose(run.distance_m[:-1], 13 * 0.25)
    assert (run.errors_m[run.sub_start] == 0).all()
    d, frac = run.distance_before_error()
    assert len(d) == 7 and frac[0] == 1.0


def test_no_restart_below_threshold_and_calibration_removes_scale():
    n = 60
    truth = np.column_stack([np.arange(n) * 0.25, np.zeros(n), np.zeros(n)])
    # VO with a 20% scale error: grows to 3 m raw error but calibration after 2 m removes it
    run = run_with_restarts(lambda k, r: 1.2 * truth[k], truth, threshold_m=2.0, calib_m=2.0)
    assert run.n_sub == 1 and not run.failed.any()
    assert run.errors_m[10:].max() < 1e-9


def test_similarity_fit_recovers_sim3_and_handles_collinear():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(30, 3)) * 5
    r = euler_to_matrix(0.1, -0.2, 0.7)
    dst = 1.7 * src @ r.T + np.array([1.0, -2.0, 3.0])
    rot, t, c = similarity_fit(src, dst)
    np.testing.assert_allclose(rot, r, atol=1e-10)
    np.testing.assert_allclose(t, [1.0, -2.0, 3.0], atol=1e-9)
    assert c == pytest.approx(1.7, rel=1e-12)
    line = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    rot, t, c = similarity_fit(line, 2.0 * line + 1.0)
    np.testing.assert_array_equal(rot, np.eye(3))
    assert c == pytest.approx(2.0)
    np.testing.assert_allclose(t, [1.0, 1.0, 1.0], atol=1e-12)
    with pytest.raises(InputError, match="NaN"):
        similarity_fit(np.full((3, 3), np.nan), line[:3])


def test_projection_matches_opencv():
    k = np.array([[160.0, 0, 159.5], [0, 160.0, 119.5], [0, 0, 1]])
    c2w = np.eye(4)
    c2w[:3, :3] = euler_to_matrix(0.2, -0.1, 0.3)
    c2w[:3, 3] = [1.0, 2.0, 0.5]
    pts_cam = np.array([[0.5, 0.2, 4.0], [-1.0, 0.3, 10.0], [0.0, 0.0, 2.0]])
    pts_world = pts_cam @ c2w[:3, :3].T + c2w[:3, 3]
    uv, z = project_points(pts_world, c2w, k)
    w2c = np.linalg.inv(c2w)
    ref, _ = cv2.projectPoints(pts_world, cv2.Rodrigues(w2c[:3, :3])[0], w2c[:3, 3], k, None)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(z, pts_cam[:, 2], atol=1e-12)
    np.testing.assert_allclose(uv[2], [159.5, 119.5], atol=1e-9)
    behind, _ = project_points(np.array([c2w[:3, 3] - 1.0 * c2w[:3, 2]]), c2w, k)
    assert np.isnan(behind).all()
    with pytest.raises(InputError, match="points_world"):
        project_points(np.zeros((3, 2)), c2w, k)


def test_patches_sit_on_back_projected_future_position(short_log):
    cfg = VOFailConfig(distance_m=5.0, label="since-restart")
    n = len(short_log.times_s)
    errors = np.linspace(0.0, 2.0, n)
    ps = cut_patches(short_log, errors, np.zeros(n, int), cfg)
    assert len(ps) > 50 and ps.patches.shape[1:] == (16, 96)
    # a known future point: the vehicle position at the target frame, projected into the source image
    for i in range(0, len(ps), 37):
        target = np.interp(ps.target_path_m[i], short_log.path_m, short_log.body_xyz[:, 0])
        uv, _ = project_points(np.array([[target, 0.0, 0.0]]), short_log.cam2world[ps.source_frame[i]], short_log.K)
        np.testing.assert_allclose(ps.uv[i], uv[0], atol=1e-9)
        assert ps.source_frame[i] <= ps.target_frame[i]
    # the left camera sits 0.24 m left of the centreline: the path is right of centre, below the horizon
    assert (ps.uv[:, 0] > short_log.principal_point[0]).all()
    assert (ps.uv[:, 1] > short_log.principal_point[1]).all()
    # the 1 m rule
    np.testing.assert_array_equal(ps.good, ps.error_m < 1.0)
    np.testing.assert_array_equal(ps.error_m, errors[ps.target_frame])
    assert ps.good.any() and not ps.good.all()
    with pytest.raises(InputError, match="errors_m"):
        cut_patches(short_log, errors[:-1], np.zeros(n, int), cfg)
    # the local label's threshold, and no patch for a target whose error is undefined (NaN)
    local = VOFailConfig(distance_m=5.0)
    assert local.label_good_m == 0.5
    errors[short_log.path_m < 3.5] = np.nan
    pl = cut_patches(short_log, errors, np.zeros(n, int), local)
    assert 0 < len(pl) < len(ps) and np.isfinite(pl.error_m).all()
    np.testing.assert_array_equal(pl.good, pl.error_m < 0.5)
    assert (short_log.path_m[pl.target_frame] >= 3.5).all()


def test_cut_patch_centre_and_padding():
    img = np.arange(20 * 30, dtype=np.uint8).reshape(20, 30)
    p = cut_patch(img, np.array([10.0, 5.0]), 3, 5)
    np.testing.assert_array_equal(p, img[4:7, 8:13])
    edge = cut_patch(img, np.array([0.0, 0.0]), 3, 3)
    np.testing.assert_array_equal(edge[0], edge[1])


def test_split_by_place_is_disjoint_and_complete():
    s = np.random.default_rng(1).uniform(0, 195, 5000)
    tr, va, te = split_by_place(s, block_m=20.0, rng=0)
    assert len(tr) + len(va) + len(te) == len(s)
    assert len(np.intersect1d(tr, te)) == len(np.intersect1d(tr, va)) == len(np.intersect1d(va, te)) == 0
    blocks = [set(np.floor(s[i] / 20.0).astype(int)) for i in (tr, va, te)]
    assert not (blocks[0] & blocks[1]) and not (blocks[0] & blocks[2]) and not (blocks[1] & blocks[2])
    assert all(len(b) > 0 for b in blocks)
    again = split_by_place(s, block_m=20.0, rng=0)
    for a, b in zip((tr, va, te), again, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match="fractions"):
        split_by_place(s, fractions=(0.5, 0.5, 0.5))


def _straight(n, step=0.25):
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 2, 3] = np.arange(n) * step  # camera z forward
    return poses


def test_windowed_errors_against_direct_composition():
    n = 41
    truth = _straight(n)
    path = np.arange(n) * 0.25
    # a VO that over-estimates each forward step by 10 % and yaws 0.01 rad per step
    rng = np.random.default_rng(0)
    est = np.empty_like(truth)
    est[0] = truth[0]
    incs = []
    for k in range(1, n):
        inc = np.eye(4)
        inc[:3, :3] = euler_to_matrix(0.0, 0.01 * rng.standard_normal(), 0.0)
        inc[2, 3] = 0.25 * 1.1
        incs.append(inc)
        est[k] = est[k - 1] @ inc
    err = windowed_errors(est, truth, path, 2.0)
    assert np.isnan(err[:8]).all() and np.isfinite(err[8:]).all()
    # independent: compose the 8 increments of a 2 m window directly, compare with the 2 m truth
    for k in (8, 20, 40):
        rel = np.linalg.multi_dot(incs[k - 8:k])
        assert err[k] == pytest.approx(np.linalg.norm(rel[:3, 3] - [0.0, 0.0, 2.0]), rel=1e-9)
    # pure scale error on a straight line: 10 % of the window
    scaled = truth.copy()
    scaled[:, 2, 3] *= 1.1
    np.testing.assert_allclose(windowed_errors(scaled, truth, path, 2.0)[8:], 0.2, rtol=1e-9)
    np.testing.assert_allclose(windowed_errors(truth, truth, path, 2.0)[8:], 0.0, atol=1e-12)
    # a restart at frame 20 (VO reset to the truth there): the jump into it is not VO motion
    reset = scaled.copy()
    reset[20:, 2, 3] = truth[20, 2, 3] + 1.1 * (truth[20:, 2, 3] - truth[20, 2, 3])
    restarted = np.zeros(n, bool)
    restarted[[0, 20]] = True
    e = windowed_errors(reset, truth, path, 2.0, restarted)
    assert e[21] == pytest.approx(0.1 * 7 * 0.25, rel=1e-9)  # 7 VO steps and one true step in the window
    with pytest.raises(InputError, match="window_m"):
        windowed_errors(truth, truth, path, 0.0)
    with pytest.raises(InputError, match="non-decreasing"):
        windowed_errors(truth, truth, path[::-1], 1.0)


def test_v2_regions_follow_the_layout_and_config_checks_route():
    layout = offroad_v2_layout()
    assert {name for name, _a, _b in layout} == {"gravel", "low texture", "repetitive", "grass", "dark", "buildings"}
    assert all(a[2] == b[1] for a, b in itertools.pairwise(layout))  # contiguous
    assert all(a[0] != b[0] for a, b in itertools.pairwise(layout))  # never twice in a row
    # buildings are flanked by plain gravel (a buffer), so no other region is tracked on facades
    for (p, _a, _b), (n, _c, _d) in itertools.pairwise(layout):
        if "buildings" in (p, n):
            assert "gravel" in (p, n), (p, n)
    assert sum(n == "buildings" for n, _a, _b in layout) >= 2
    mid = np.array([(a + b) / 2 for _n, a, b in layout])
    assert ground_regions(0, mid, "vofail-offroad-v2") == tuple(n for n, _a, _b in layout)
    assert ground_regions(0, np.array([5.0]), "vofail-offroad-v1") == ("gravel",)
    with pytest.raises(InputError, match="longer than"):
        VOFailConfig(scenario="vofail-offroad-v1", distance_m=300.0)
    with pytest.raises(ConfigError, match="label"):
        VOFailConfig(label="paper")


def test_vo_relocalises_after_a_wrong_motion_model(short_log):
    from focalnav.core.geometry import Pose
    from focalnav.systems.vofail.stereo_vo import StereoVOConfig

    for relocalise in (True, False):
        vo = StereoVO(short_log.focal_px, short_log.principal_point, short_log.baseline_m,
                      StereoVOConfig(relocalise=relocalise))
        vo.step(short_log.left[0], short_log.right[0])
        vo._motion = Pose(cv2.Rodrigues(np.array([0.0, 1.0, 0.0]))[0], [0.0, 0.0, 0.27])  # wrong: 1 rad
        step = vo.step(short_log.left[1], short_log.right[1])
        assert step.tracked == relocalise


def test_stratified_split_puts_every_region_in_test_and_guards_borders():
    s = np.arange(0.0, 200.0, 0.1)
    region = np.array(["a", "b", "c", "d"])[(s // 10).astype(int) % 4]  # 10 m stretches, 5 blocks each
    tr, va, te = split_by_place(s, block_m=10.0, rng=3, strata=region)
    assert len(tr) + len(va) + len(te) == len(s)
    for idx in (tr, va, te):
        assert set(region[idx]) == {"a", "b", "c", "d"}
    assert {round(len(i) / len(s), 2) for i in (va, te)} == {0.2}
    g_tr, g_va, g_te = split_by_place(s, block_m=10.0, rng=3, strata=region, guard_m=2.0)
    np.testing.assert_array_equal(g_te, te)  # test keeps everything
    assert set(g_tr) <= set(tr) and set(g_va) <= set(va)
    # no training target within 2 m of a validation or test place, and none lost elsewhere
    held = s[np.concatenate([va, te])]
    near = np.abs(s[g_tr][:, None] - held[None, :]).min(axis=1)
    assert near.min() >= 2.0 - 0.1 - 1e-9
    lost = np.setdiff1d(tr, g_tr)
    assert (np.abs(s[lost][:, None] - held[None, :]).min(axis=1) <= 2.0).all()
    with pytest.raises(InputError, match="strata"):
        split_by_place(s, strata=region[:-1])
    # a trailing stub block (the route's last sample at 200 m) joins the block before it
    # (alone, as its own stratum, it would be forced into test)
    s2 = np.append(s, 200.0)
    parts = split_by_place(s2, block_m=10.0, rng=0, strata=np.append(region, "z"))
    where = [i for i, idx in enumerate(parts) if len(s2) - 1 in idx]
    assert where == [i for i, idx in enumerate(parts) if len(s2) - 2 in idx] == [0]


def test_lead_errors_take_the_value_lead_metres_back():
    path = np.array([0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.5, 1.8, 2.1])
    err = np.array([np.nan, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0])
    out = lead_errors(err, path, 0.6)
    # independent: for each frame, the last frame at most 0.6 m behind it
    expect = []
    for s in path:
        j = [i for i in range(len(path)) if path[i] <= s - 0.6 + 1e-9]
        expect.append(err[j[-1]] if j else np.nan)
    np.testing.assert_array_equal(out, expect)
    assert np.isnan(out[:2]).all() and out[2] != out[2]  # frame 2 takes frame 0's NaN
    np.testing.assert_array_equal(lead_errors(err, path, 0.0), [np.nan, 1, 2, 3, 4, 6, 6, 7, 8])
    with pytest.raises(InputError, match="lead_m"):
        lead_errors(err, path, -1.0)
    with pytest.raises(InputError, match="non-decreasing"):
        lead_errors(err, path[::-1], 0.5)
    with pytest.raises(InputError, match="errors_m"):
        lead_errors(np.full(9, np.inf), path, 0.5)


def test_local_label_is_the_window_ending_lead_before_the_place():
    from types import SimpleNamespace

    n = 41
    truth = _straight(n)
    path = np.arange(n) * 0.25
    scaled = truth.copy()
    scaled[:, 2, 3] *= 1.0 + 0.01 * path  # scale error growing along the route
    log = SimpleNamespace(cam2world=truth, path_m=path)
    restarted = np.zeros(n, bool)
    restarted[0] = True
    run = SimpleNamespace(raw_cam2world=scaled, restarted=restarted,
                          restarts=SimpleNamespace(errors_m=np.arange(n) * 0.1))
    cfg = VOFailConfig(local_window_m=2.0, local_lead_m=1.0)
    w = windowed_errors(scaled, truth, path, 2.0, restarted)
    lab = label_errors(log, run, cfg)
    assert np.isnan(lab[:12]).all()  # needs 2 m of window and 1 m of lead
    np.testing.assert_array_equal(lab[12:], w[8:-4])
    np.testing.assert_array_equal(label_errors(log, run, VOFailConfig(label="since-restart")), np.arange(n) * 0.1)
