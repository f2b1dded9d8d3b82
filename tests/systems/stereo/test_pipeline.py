"""Stereo pipeline: NProd, remap and LUT, fits, SSD matching on Middlebury, decisions, errors."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

import focalnav.systems.stereo as st
from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.stereo.mapping import _rms


def _smooth_image(shape=(120, 160), seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur((rng.random(shape) * 255).astype(np.float32), (0, 0), 2) * 3


def _road_points(n=60, seed=0):
    """Matches of a synthetic flat-road mapping: u_r = u_l - (0.3 v - 20) + small u term."""
    rng = np.random.default_rng(seed)
    left = rng.uniform([10, 40], [150, 115], (n, 2))
    right = np.c_[left[:, 0] - (0.3 * left[:, 1] - 10) + 0.02 * left[:, 0], left[:, 1]]
    return left, right


# ----------------------------------------------------------------------------- NProd
def test_nprod_equals_the_formula_on_hand_made_cases() -> None:
    x = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert st.nprod(x, x) == pytest.approx(1.0)
    assert st.nprod(x, 3 * x) == pytest.approx(1.0)  # insensitive to a global gain
    assert st.nprod(np.array([[1.0, 0.0]]), np.array([[0.0, 5.0]])) == 0.0
    y = np.array([[4.0, 3.0], [2.0, 1.0]])
    assert st.nprod(x, y) == pytest.approx(20.0 / 30.0)  # (4 + 6 + 6 + 4) / sqrt(30 * 30)
    mask = np.array([[True, False], [False, True]])
    assert st.nprod(x, y, mask) == pytest.approx(8.0 / 17.0)  # (4 + 4) / sqrt(17 * 17)
    assert st.nprod(np.zeros((2, 2)), np.zeros((2, 2))) == 1.0
    assert np.isnan(st.nprod(x, y, np.zeros((2, 2), bool)))


def test_nprod_matches_opencv_tm_ccorr_normed() -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.uniform(0, 255, (37, 53)).astype(np.float32)
        y = (x * rng.uniform(0.5, 1.5) + rng.normal(0, 30, x.shape)).astype(np.float32)
        ref = float(cv2.matchTemplate(x, y, cv2.TM_CCORR_NORMED)[0, 0])
        assert st.nprod(x, y) == pytest.approx(ref, abs=2e-6)


# ----------------------------------------------------------------------------- remap + LUT
def test_remap_matches_scipy_and_opencv() -> None:
    img = _smooth_image()
    roi = (10, 20, 150, 100)
    vv, uu = np.mgrid[20:100, 10:150].astype(np.float64)
    src = np.stack([uu - 5.3 - 0.1 * (vv - 20) + 0.7 * np.sin(vv / 7), vv + 0.3 * np.cos(uu / 9)], -1)
    table = st.table_from_source(src, np.ones(src.shape[:2], bool), roi, img.shape)
    out = st.remap(img, table)
    ref = map_coordinates(img.astype(np.float64), [src[..., 1], src[..., 0]], order=1)
    inner = table.valid
    np.testing.assert_allclose(out[inner], ref[inner], atol=1e-3)
    cvr = cv2.remap(img, src[..., 0].astype(np.float32), src[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    # OpenCV quantises the bilinear weights to 1/32 px: allow that step times the steepest gradient
    gy, gx = np.gradient(img.astype(np.float64))
    tol = np.hypot(gx, gy).max() / 32 + 1e-3
    inside = (src[..., 0] > 1) & (src[..., 0] < img.shape[1] - 2) & (src[..., 1] > 1) & (src[..., 1] < img.shape[0] - 2)
    assert np.abs(out - cvr)[inside].max() <= tol
    assert (out[~table.valid] == 0).all()


def test_lut_remap_equals_per_pixel_network_evaluation() -> None:
    left, right = _road_points()
    config = st.StereoConfig(min_matches=8, epochs=100)
    mapping = st.fit_mapping(left, right, config, rng=0, cross_validation=False)
    assert mapping.rms_px < 0.5
    roi, shape = (20, 40, 140, 110), (120, 160)
    table = st.build_remap_table(mapping, roi, shape)
    # the table's source points map back onto the ROI grid through the network
    vv, uu = np.mgrid[40:110, 20:140]
    back = mapping(table.source.reshape(-1, 2).astype(np.float64)).reshape(table.source.shape)
    ok = table.valid
    assert ok.mean() > 0.8
    np.testing.assert_allclose(back[ok], np.stack([uu, vv], -1)[ok], atol=2e-3)
    # one pixel at a time: invert the net there, sample bilinearly, compare with the LUT remap
    img = _smooth_image(shape, seed=2)
    lut = st.remap(img, table)
    rng = np.random.default_rng(0)
    for r, c in zip(rng.integers(0, 70, 40), rng.integers(0, 120, 40), strict=True):
        if not ok[r, c]:
            continue
        p, conv = st.invert_mapping(mapping.net, np.array([[20 + c, 40 + r]], float))
        assert conv[0]
        ref = map_coordinates(img.astype(np.float64), [[p[0, 1]], [p[0, 0]]], order=1)[0]
        assert lut[r, c] == pytest.approx(ref, abs=0.05)


# ----------------------------------------------------------------------------- fits
def test_homography_dlt_matches_opencv_find_homography() -> None:
    rng = np.random.default_rng(3)
    H = np.array([[0.9, 0.05, -30.0], [0.01, 1.02, 3.0], [1e-5, 2e-4, 1.0]])
    left = rng.uniform([0, 200], [640, 480], (40, 2))
    right = st.apply_homography(H, left)
    ours = st.homography_dlt(left, right)
    np.testing.assert_allclose(ours, H, rtol=1e-6, atol=1e-9)
    noisy = right + rng.normal(0, 0.5, right.shape)
    ours = st.apply_homography(st.homography_dlt(left, noisy), left)
    Hcv, _ = cv2.findHomography(left, noisy, 0)
    ref = cv2.perspectiveTransform(left[None], Hcv)[0]
    assert np.abs(ours - ref).max() < 0.3  # DLT vs OpenCV's DLT + reprojection refinement


def test_table1_fit_and_baselines() -> None:
    left, right = st.paper_table1()
    assert left.shape == right.shape == (17, 2)
    assert tuple(left[0]) == (383, 388) and tuple(right[-1]) == (498, 319)
    mapping = st.fit_mapping(left, right, st.StereoConfig(min_matches=8), rng=0, cross_validation=False)
    affine = _rms(st.affine_fit(left, right)(left), right)
    assert mapping.rms_px < 1.5 < affine < 4.0  # the net fits the 17 points more closely


# ----------------------------------------------------------------------------- SSD matching
def test_ssd_matches_on_middlebury_agree_with_ground_truth_disparity() -> None:
    from skimage import data

    l_rgb, r_rgb, disp = data.stereo_motorcycle()
    grey = np.array([0.299, 0.587, 0.114])
    left, right = (im.astype(np.float64) @ grey for im in (l_rgb, r_rgb))
    config = st.StereoConfig(min_disparity=0, max_disparity=80, max_dy=2, uniqueness=0.6, max_corners=800)
    m = st.match_corners(left, right, (0, 0, left.shape[1], left.shape[0]), config)
    gt = disp[m.left[:, 1].astype(int), m.left[:, 0].astype(int)]
    known = np.isfinite(gt)  # missing disparity is inf in this data set
    assert known.sum() >= 300
    err = np.abs(m.left[:, 0] - m.right[:, 0] - gt)[known]
    assert np.mean(err <= 1.0) >= 0.85  # stated fraction: 85 % within 1 px
    assert np.median(err) < 0.3


def test_fit_from_pairs_rejects_a_textureless_road() -> None:
    flat = np.full((60, 80), 100.0)
    with pytest.raises(InputError, match="too few SSD matches"):
        st.fit_from_pairs([(flat, flat)], (5, 20, 75, 55))


# ----------------------------------------------------------------------------- decisions, detection
def test_decisions() -> None:
    assert st.decide([False, False, False]) == "go"
    assert st.decide([True, False, False]) == "turn-right"
    assert st.decide([False, False, True]) == "turn-left"
    assert st.decide([False, True, False]) == "stop"
    assert st.decide([True, False, True]) == "go"
    assert st.decide([True, True, False], front_action="turn") == "turn-left"
    assert st.decide([False, True, False], [0.99, 0.5, 0.97], front_action="turn") == "turn-left"
    assert st.decide([True, True, True], front_action="turn") == "stop"


def test_detect_flags_a_sub_region_that_does_not_follow_the_mapping() -> None:
    left, right = _road_points(80)
    mapping = st.fit_mapping(left, right, st.StereoConfig(min_matches=8), rng=0, cross_validation=False)
    shape, roi = (120, 160), (10, 40, 150, 110)
    table = st.build_remap_table(mapping, roi, shape)
    limg = _smooth_image(shape, seed=4) + 60
    vv, uu = np.mgrid[0:120, 0:160].astype(np.float64)
    # the right image that the mapping predicts (a flat road) ...
    src = np.zeros((120, 160, 2))
    src[..., 0], src[..., 1] = uu, vv
    flat_src, _ = st.invert_mapping(mapping.net, src.reshape(-1, 2))
    rimg = map_coordinates(limg.astype(np.float64), [flat_src[:, 1], flat_src[:, 0]], order=1,
                           mode="nearest").reshape(shape)
    clear = st.detect(limg, rimg, table)
    assert (clear.r > 0.99).all() and clear.decision == "go"
    # ... with a dark "obstacle" painted into the right-front third only
    rimg2 = rimg.copy()
    rimg2[40:110, 110:150] = 5.0
    hit = st.detect(limg, rimg2, table, images=True)
    assert hit.obstacle.tolist() == [False, False, True] and hit.decision == "turn-left"
    assert hit.remapped.shape == hit.difference.shape == (70, 140)


def _match_reference(x, y, valid, roi, grey):
    """Independent reference of st.match_scores without smoothing: scipy.ndimage min/max filters
    and explicit loops over the sub-regions' pixels."""
    from scipy.ndimage import binary_erosion, maximum_filter, minimum_filter

    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    def dist(a, b):
        hi, lo = maximum_filter(b, 3, mode="nearest"), minimum_filter(b, 3, mode="nearest")
        return np.clip(a - hi, 0, None) + np.clip(lo - a, 0, None)
    bad = np.minimum(dist(x, y), dist(y, x)) > grey
    ok = binary_erosion(valid, np.ones((3, 3), bool), border_value=1)
    out = []
    for a, _, b, _ in st.subregions(roi):
        cols = slice(a - roi[0], b - roi[0])
        n = ok[:, cols].sum()
        out.append(1.0 - bad[:, cols][ok[:, cols]].sum() / n)
    return np.array(out)


def test_match_score_equals_an_independent_implementation() -> None:
    rng = np.random.default_rng(5)
    roi = (3, 2, 63, 42)
    y = _smooth_image((40, 60), seed=7)
    x = y + rng.normal(0, 3, y.shape).astype(np.float32)
    x[5:20, 45:58] += 40.0  # a patch that disagrees, right-front third
    valid = np.ones(y.shape, bool)
    valid[:, :4] = False
    ref = _match_reference(x, y, valid, roi, 4.0)
    got = st.match_scores(x, y, valid, roi, sigma=0.0, grey=4.0)
    np.testing.assert_allclose(got, ref, atol=1e-12)
    assert got[2] < got[0] - 0.05 and got[2] < got[1] - 0.05
    # hand-made: identical views agree everywhere; flat views 10 grey levels apart nowhere,
    # 3 apart everywhere (grey = 4)
    assert st.match_scores(y, y, valid, roi).tolist() == [1.0, 1.0, 1.0]
    flat = np.full(y.shape, 100.0)
    np.testing.assert_array_equal(st.match_scores(flat + 10, flat, valid, roi, sigma=0.0, grey=4.0), 0.0)
    np.testing.assert_array_equal(st.match_scores(flat + 3, flat, valid, roi, sigma=0.0, grey=4.0), 1.0)
    assert np.isnan(st.match_scores(x, y, np.zeros_like(valid), roi)).all()


def test_match_score_tolerates_a_one_pixel_misplacement_nprod_less_so() -> None:
    """Shadow-like sharp edges shifted by 1 px (a mapping error) still agree under the match
    score; the same edges displaced by 6 px (what an obstacle does) do not."""
    roi = (0, 0, 90, 30)
    base = np.full((30, 90), 120.0, np.float32)
    edges = base.copy()
    edges[:, 10:25] = edges[:, 40:55] = edges[:, 70:85] = 40.0  # dark bands, one per third
    valid = np.ones(base.shape, bool)
    one = np.roll(edges, 1, axis=1)
    six = np.roll(edges, 6, axis=1)
    assert (st.match_scores(one, edges, valid, roi, sigma=0.0) == 1.0).all()
    assert (st.match_scores(six, edges, valid, roi, sigma=0.0) < 0.8).all()
    assert (st.match_scores(one, edges, valid, roi, sigma=1.0) == 1.0).all()


def test_detect_with_the_match_score_and_region_thresholds() -> None:
    left, right = _road_points(80)
    mapping = st.fit_mapping(left, right, st.StereoConfig(min_matches=8), rng=0, cross_validation=False)
    shape, roi = (120, 160), (10, 40, 150, 110)
    table = st.build_remap_table(mapping, roi, shape)
    limg = _smooth_image(shape, seed=4) + 60
    src = np.stack(np.mgrid[0:120, 0:160][::-1], -1).reshape(-1, 2).astype(np.float64)
    flat_src, _ = st.invert_mapping(mapping.net, src)
    rimg = map_coordinates(limg.astype(np.float64), [flat_src[:, 1], flat_src[:, 0]], order=1,
                           mode="nearest").reshape(shape)
    cfg = st.StereoConfig(score="match")
    assert (st.detect(limg, rimg, table, cfg).r > 0.99).all()
    rimg2 = rimg.copy()
    rimg2[60:90, 25:50] = 5.0  # left-front third
    hit = st.detect(limg, rimg2, table, cfg)
    assert hit.obstacle.tolist() == [True, False, False] and hit.decision == "turn-right"
    # a T per sub-region: a loose left-front T lets the same frame pass there
    loose = st.StereoConfig(score="match", region_thresholds=(float(hit.r[0]) - 0.01, 0.95, 0.95))
    assert st.detect(limg, rimg2, table, loose).obstacle.tolist() == [False, False, False]
    np.testing.assert_allclose(loose.thresholds, [hit.r[0] - 0.01, 0.95, 0.95])
    assert st.StereoConfig(threshold=0.9).thresholds.tolist() == [0.9, 0.9, 0.9]
    scores = np.array([[0.99, 0.98, 0.97], [0.985, 0.99, 0.995]])
    assert st.calibrate_region_thresholds(scores, margin=0.02) == pytest.approx((0.965, 0.96, 0.95))
    with pytest.raises(ConfigError, match="region_thresholds"):
        st.StereoConfig(region_thresholds=(0.9, 0.9))
    with pytest.raises(ConfigError, match="region_thresholds"):
        st.StereoConfig(region_thresholds=(0.9, 0.9, 1.5))
    with pytest.raises(ConfigError):
        st.StereoConfig(score="zncc")
    with pytest.raises(InputError, match="frames, 3"):
        st.calibrate_region_thresholds(np.ones(3))
    for bad in (float("nan"), float("inf")):  # NaN gave T = NaN (every frame an obstacle) silently
        with pytest.raises(InputError, match="margin must be a finite number"):
            st.calibrate_region_thresholds(scores, margin=bad)


# ----------------------------------------------------------------------------- I/O and bad input
def test_mapping_round_trip_and_corrupt_files(tmp_path: Path) -> None:
    left, right = _road_points()
    mapping = st.fit_mapping(left, right, st.StereoConfig(min_matches=8, epochs=50), rng=0)
    path = mapping.save(tmp_path / "m.json")
    back = st.StereoMapping.load(path)
    np.testing.assert_array_equal(back(left), mapping(left))
    assert back.loo_px == mapping.loo_px and back.n_points == 60
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InputError, match="corrupt"):
        st.StereoMapping.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(InputError, match=r"not a focalnav\.StereoMapping"):
        st.StereoMapping.load(tmp_path / "other.json")
    with pytest.raises(InputError, match="not found"):
        st.StereoMapping.load(tmp_path / "missing.json")


def test_bad_input_names_the_problem() -> None:
    img = _smooth_image()
    with pytest.raises(InputError, match="differ in size"):
        st.check_pair(img, img[:-1])
    with pytest.raises(InputError, match="outside"):
        st.check_roi((0, 0, 200, 50), img.shape)
    with pytest.raises(InputError, match="four integers"):
        st.parse_roi("1,2,3")
    with pytest.raises(InputError, match="NaN"):
        st.as_grey(np.where(img > 200, np.nan, img))
    # one bad value anywhere (SIMD blocks and their tails), float32 and float64, contiguous or a
    # strided view; and huge finite values whose squares overflow are still accepted
    for dtype in (np.float32, np.float64):
        base = np.random.default_rng(1).uniform(0, 255, (37, 53)).astype(dtype)
        for bad in (np.nan, np.inf, -np.inf):
            for pos in ((0, 0), (36, 52), (18, 3), (36, 50)):
                x = base.copy()
                x[pos] = bad
                for arr in (x, x[:, ::2] if pos[1] % 2 == 0 else x[:, 1::2]):
                    with pytest.raises(InputError, match="NaN or infinite"):
                        st.as_grey(arr)
        np.testing.assert_array_equal(st.as_grey(base), base.astype(np.float32))
    huge = np.full((4, 4), 3e38, np.float32)
    assert np.array_equal(st.as_grey(huge), huge)
    assert np.array_equal(st.as_grey(huge.astype(np.float64)), huge)  # float64 within float32's range
    beyond = np.full((4, 4), 100.0)
    beyond[2, 1] = 1e300  # finite in float64, inf once cast (it was returned as inf)
    with pytest.raises(InputError, match="beyond float32's range"):
        st.as_grey(beyond)
    with pytest.raises(InputError, match="dimensions"):
        st.as_grey(np.zeros((4, 4, 3)))
    with pytest.raises(InputError, match="too few matched points"):
        st.fit_mapping(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ConfigError, match="unknown config key"):
        st.StereoConfig.from_dict({"treshold": 0.9})
    with pytest.raises(ConfigError, match="threshold"):
        st.StereoConfig(threshold=1.5)
    with pytest.raises(InputError, match="missing column"):
        st.parse_points_csv("u_left,v_left,u_right\n1,2,3\n")
    with pytest.raises(InputError, match="non-number"):
        st.parse_points_csv("u_left,v_left,u_right,v_right\n1,2,x,4\n")


def test_detector_keeps_learning_on_clear_frames_only() -> None:
    from focalnav.systems.stereo.sim import road_sequence

    seq = road_sequence(np.array([16.4, 17.4, 18.4, 13.4]), seed=0, truth=False)
    mapping, _ = st.fit_from_pairs([(seq.left[k], seq.right[k]) for k in (0, 1)], seq.roi,
                                   cross_validation=False)
    config = st.StereoConfig(keep_learning=True, learn_every=1, learn_epochs=5)
    det = st.StereoDetector(mapping, seq.roi, seq.left.shape[1:], config)
    first = det.step(seq.left[2], seq.right[2])
    assert not first.obstacle.any() and det.updates == 1 and det.net is not mapping.net
    blocked = det.step(seq.left[3], seq.right[3])  # a box close in front: no learning from it
    assert blocked.obstacle.any() and det.updates == 1
    det.reset()
    assert det.updates == 0 and det.net is mapping.net
    with pytest.raises(InputError, match="remap table was built for"):
        st.remap(seq.left[0][:-1], det.table)
