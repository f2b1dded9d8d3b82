"""The stereo system on real camera pairs: the plane check of the fit, the normalised score
(match-norm) under camera gain/offset and rig pitch, and the real KITTI road pair.

Held-out seeds: the match-norm threshold (0.97) and constants were set on seed 11 of the
simulated road; the perturbation test runs on seed 21, fixed here before it was run.
"""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.experiments.stereo.real_pair import DEFAULT_FOLDER, road_plane_pixels
from focalnav.experiments.stereo.real_pair import LANE_ROI as KITTI_LANE
from focalnav.experiments.stereo.real_pair import ROAD_ROI as KITTI_ROAD
from focalnav.systems.stereo import (
    StereoConfig,
    StereoDetector,
    apply_homography,
    build_remap_table,
    detect,
    fit_from_pairs,
)
from focalnav.systems.stereo.files import DEFAULT_CONFIG
from focalnav.systems.stereo.mapping import homography_ransac
from focalnav.systems.stereo.scores import (
    apply_tone_curve,
    normalised_match_scores,
    road_shift,
    tone_curve,
)
from focalnav.systems.stereo.sim import road_sequence

HELD_OUT_SEED = 21
TRAIN_TIMES = (16.1, 16.7, 17.3, 17.9, 18.5, 19.1)
CLEAR_TIMES = (16.0, 16.8, 17.6, 18.4, 19.2)
KITTI = DEFAULT_FOLDER


def test_homography_ransac_matches_opencv_and_rejects_a_second_plane() -> None:
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(3)
    H = np.array([[1.02, 0.01, -30.0], [0.0, 1.01, 0.5], [0.0, 3e-5, 1.0]])
    road = np.c_[rng.uniform(0, 600, 150), rng.uniform(250, 470, 150)]
    van = np.c_[rng.uniform(250, 350, 60), rng.uniform(200, 260, 60)]
    left = np.r_[road, van]
    right = np.r_[apply_homography(H, road) + rng.normal(0, 0.2, road.shape), van - [18.0, 0.0]]
    Hr, inl = homography_ransac(left, right, 1.0, rng=0)
    assert inl[:150].mean() > 0.97 and not inl[150:].any()
    Hc, _ = cv2.findHomography(left[inl], right[inl], 0)
    grid = np.c_[np.linspace(0, 600, 7), np.linspace(250, 470, 7)]
    assert np.abs(apply_homography(Hr, grid) - apply_homography(Hc, grid)).max() < 0.05
    assert np.abs(apply_homography(Hr, grid) - apply_homography(H, grid)).max() < 0.3


def test_tone_curve_undoes_gain_and_offset() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(40, 200, (60, 90)).astype(np.float32)
    y = 1.1 * x - 10.0
    qx, qy = tone_curve(x.ravel(), y.ravel())
    assert np.abs(apply_tone_curve(x, qx, qy) - y).max() < 1.0
    r = normalised_match_scores(x, y, np.ones_like(x, bool), (0, 0, 90, 60), sigma=0.0)
    assert np.all(r > 0.99)


def test_road_shift_finds_a_known_shift() -> None:
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(1)
    y = cv2.GaussianBlur(rng.uniform(0, 255, (90, 200)).astype(np.float32), (0, 0), 1.5)
    x = np.roll(y, -2, axis=1)  # x(u - 2) = y(u): x must move by -2 columns
    sh = road_shift(x, y, np.ones_like(y, bool), max_shift=4, bands=3, sigma=0.0)
    assert np.allclose(sh.shift_px, -2.0, atol=0.15) and abs(sh.coef[1]) < 0.01


@pytest.fixture(scope="module")
def held_out():
    """Mapping fitted on the clear held-out road; clear pairs and obstacle pairs (a box on >= 15 %
    of a sub-region), rendered level and with the rig pitched by +-1 deg."""
    train = road_sequence(np.array(TRAIN_TIMES), seed=HELD_OUT_SEED, truth=False)
    mapping, _ = fit_from_pairs(list(zip(train.left, train.right, strict=True)), train.roi,
                                StereoConfig(homography_px=1.0), rng=HELD_OUT_SEED, cross_validation=False)
    # the probe only picks candidate times: a quarter of the pixels and a lower cut (a superset
    # of the >= 15 % frames; each test then asserts on the full-size frames' own truth)
    probe = road_sequence(np.round(np.arange(6.0, 15.0, 0.4), 3), seed=HELD_OUT_SEED, noise_sigma=0.0,
                          width=160, height=120)
    obstacle_times = probe.times_s[(probe.obstacle_fraction >= 0.12).any(1)]
    out = {}
    for pitch in (0.0, 1.0, -1.0):
        clear = road_sequence(np.array(CLEAR_TIMES), seed=HELD_OUT_SEED, truth=False, pitch_deg=pitch)
        obst = road_sequence(obstacle_times, seed=HELD_OUT_SEED, pitch_deg=pitch)
        out[pitch] = (clear, obst)
    # one remap table for every test (all pairs share the size and ROI): building it is most of
    # a test's time, and StereoDetector(table=...) / detect use it as they would their own
    table = build_remap_table(mapping, train.roi, train.left.shape[1:])
    return mapping, out, table


@pytest.mark.slow
@pytest.mark.parametrize("gain,offset", [(1.0, 0.0), (1.1, 10.0), (0.9, -10.0), (1.1, -10.0), (0.9, 10.0)])
@pytest.mark.parametrize("pitch", [0.0, 1.0, -1.0])
def test_default_score_is_robust_to_gain_offset_and_pitch(held_out, gain: float, offset: float,
                                                          pitch: float) -> None:
    mapping, seqs, table = held_out
    clear, obst = seqs[pitch]
    config = DEFAULT_CONFIG
    assert config.score == "match-norm"
    assert len(obst) >= 3, "the held-out sequence must have obstacle frames"

    def perturb(img):
        return np.clip(gain * img + offset, 0, 255).astype(np.float32)

    det = StereoDetector(mapping, clear.roi, clear.left.shape[1:], config, table=table)
    for a, b in zip(clear.left, clear.right, strict=True):
        res = det.step(a, perturb(b))
        assert not res.obstacle.any(), (res.r, gain, offset, pitch)
    for k in range(len(obst)):
        res = detect(obst.left[k], perturb(obst.right[k]), table, config)
        big = obst.obstacle_fraction[k] >= 0.15
        assert res.obstacle[big].all(), (obst.times_s[k], res.r, obst.obstacle_fraction[k])


def test_paper_score_misses_what_the_default_flags(held_out) -> None:
    """The baseline beside the headline: NProd at the paper's T = 0.95 on the same pairs."""
    _, seqs, table = held_out
    _, obst = seqs[0.0]
    paper = np.array([detect(a, b, table, StereoConfig()).obstacle for a, b in zip(obst.left, obst.right,
                                                                                   strict=True)])
    ours = np.array([detect(a, b, table, DEFAULT_CONFIG).obstacle for a, b in zip(obst.left, obst.right,
                                                                                  strict=True)])
    big = obst.obstacle_fraction >= 0.15
    assert ours[big].all() and paper[big].mean() < ours[big].mean()


@pytest.fixture(scope="module")
def kitti():
    if not KITTI.is_dir():
        pytest.skip(f"real KITTI pair not found at {KITTI}")
    cv2 = pytest.importorskip("cv2")
    from focalnav.core.imageio import load_image

    left, right = load_image(KITTI / "stereo_left.png"), load_image(KITTI / "stereo_right.png")
    gt = cv2.imread(str(KITTI / "gt_disparity.png"), cv2.IMREAD_UNCHANGED).astype(np.float64) / 256.0
    mapping, matches = fit_from_pairs([(left, right)], KITTI_LANE, DEFAULT_CONFIG, rng=0, cross_validation=False)
    return left, right, gt, mapping, matches


def test_kitti_fit_rejects_the_van_and_matches_ground_truth(kitti) -> None:
    left, right, gt, mapping, matches = kitti
    pts, d = road_plane_pixels(gt, KITTI_LANE)
    assert len(pts) > 5000
    err = np.abs(mapping(pts)[:, 0] - (pts[:, 0] - d))
    assert np.median(err) <= 1.0, np.median(err)
    # the plane check rejected matches, none of those kept lies on the van's back above its bumper
    assert mapping.n_rejected > 10
    on_van = (matches.left[:, 0] > 572) & (matches.left[:, 0] < 646) & (matches.left[:, 1] < 230)
    assert not on_van.any()
    # the baseline beside it: the same fit without the plane check
    plain, _ = fit_from_pairs([(left, right)], KITTI_LANE, StereoConfig(), rng=0, cross_validation=False)
    plain_err = np.median(np.abs(plain(pts)[:, 0] - (pts[:, 0] - d)))
    assert plain_err > np.median(err)


def test_kitti_detect_flags_the_van_not_the_road(kitti) -> None:
    left, right, _, mapping, _ = kitti
    lane = detect(left, right, build_remap_table(mapping, KITTI_LANE, left.shape), DEFAULT_CONFIG)
    assert lane.obstacle[1], lane.r  # the van, in front
    road = detect(left, right, build_remap_table(mapping, KITTI_ROAD, left.shape), DEFAULT_CONFIG)
    assert not road.obstacle.any() and road.decision == "go", road.r
    # the paper's score at its T on the same lane: the van is not flagged
    paper = detect(left, right, build_remap_table(mapping, KITTI_LANE, left.shape), StereoConfig())
    assert not paper.obstacle[1], paper.r


def test_shifted_remap_matches_a_float_remap() -> None:
    """The fixed-point shift of the table's maps against cv2.remap of the shifted float source."""
    cv2 = pytest.importorskip("cv2")
    from focalnav.systems.stereo import StereoMapping, remap
    from focalnav.systems.stereo.scores import shifted_remap

    rng = np.random.default_rng(5)
    left = cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)).astype(np.float32), (0, 0), 2.0)
    H = np.array([[1.0, 0.0, -12.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    pl = np.c_[rng.uniform(20, 140, 60), rng.uniform(40, 110, 60)]
    from focalnav.systems.stereo import fit_mapping

    net = fit_mapping(pl, apply_homography(H, pl), StereoConfig(), rng=0, cross_validation=False)
    assert isinstance(net, StereoMapping)
    table = build_remap_table(net, (30, 40, 130, 110), left.shape)
    coef = np.array([1.3, -0.01])
    got, valid = shifted_remap(left, table, coef)
    su = table.source[..., 0] + (coef[0] + coef[1] * np.arange(table.source.shape[0]))[:, None].astype(np.float32)
    want = cv2.remap(left, su.astype(np.float32), np.ascontiguousarray(table.source[..., 1]), cv2.INTER_LINEAR)
    assert valid.mean() > 0.9
    assert np.abs(got - want)[valid].mean() < 0.1 and np.abs(got - want)[valid].max() < 1.0
    same, _ = shifted_remap(left, table, np.zeros(2))
    assert np.array_equal(same, remap(left, table, backend="opencv"))


@pytest.mark.slow
@pytest.mark.parametrize("roll", [1.0, -1.0])
def test_default_score_is_robust_to_rig_roll(held_out, roll: float) -> None:
    """The whole rig rolled by +-1 deg (road camber, suspension) with a 10 % gain / 10 grey-level
    difference of the right camera, on held-out seed 21: the pair stays rectified, the road's
    disparity tilts across the columns (about +-0.6 px at the ROI's sides here), which the
    3 x 3 range test absorbs; no false alarm on the clear pairs, every box on >= 15 % flagged.
    The baseline beside it: the plain match score flags the clear pairs."""
    mapping, seqs, table = held_out
    _, obst0 = seqs[0.0]
    clear = road_sequence(np.array(CLEAR_TIMES), seed=HELD_OUT_SEED, truth=False, roll_deg=roll,
                          right_gain=1.1, right_offset=-10.0)
    obst = road_sequence(obst0.times_s, seed=HELD_OUT_SEED, roll_deg=roll, right_gain=1.1, right_offset=-10.0)
    det = StereoDetector(mapping, clear.roi, clear.left.shape[1:], DEFAULT_CONFIG, table=table)
    plain = StereoDetector(mapping, clear.roi, clear.left.shape[1:], StereoConfig(score="match", threshold=0.97),
                           table=table)
    plain_alarms = 0
    for a, b in zip(clear.left, clear.right, strict=True):
        res = det.step(a, b)
        assert not res.obstacle.any(), (res.r, roll)
        plain_alarms += bool(plain.step(a, b).obstacle.any())
    assert plain_alarms == len(clear)
    big = obst.obstacle_fraction >= 0.15
    assert big.any(axis=1).sum() >= 3
    for k in range(len(obst)):
        res = detect(obst.left[k], obst.right[k], table, DEFAULT_CONFIG)
        assert res.obstacle[big[k]].all(), (obst.times_s[k], res.r, obst.obstacle_fraction[k])
