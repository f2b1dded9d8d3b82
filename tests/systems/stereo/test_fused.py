"""FusedDetector: match-norm OR v-disparity, equal to the two detectors run separately."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.systems.stereo import StereoDetector, fit_mapping
from focalnav.systems.stereo.baselines import VDisparityDetector, road_homography
from focalnav.systems.stereo.files import DEFAULT_CONFIG
from focalnav.systems.stereo.fused import FusedDetector
from focalnav.systems.stereo.sim import road_sequence


@pytest.fixture(scope="module")
def case():
    pytest.importorskip("cv2")
    # t = 17.4: no obstacle in the ROI; t = 13.4: a box close in front, right of centre
    seq = road_sequence(np.array([17.4, 13.4]), seed=0)
    cal = seq.calibration
    # the road mapping from the true calibration (left -> right road-plane homography): a cheap fit
    h = road_homography(cal.K, cal.right2road) @ np.linalg.inv(road_homography(cal.K, cal.left2road))
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = seq.roi
    pl = np.c_[rng.uniform(x0, x1, 300), rng.uniform(y0, y1, 300)]
    q = np.c_[pl, np.ones(len(pl))] @ h.T
    mapping = fit_mapping(pl, q[:, :2] / q[:, 2:], DEFAULT_CONFIG, rng=0, cross_validation=False)
    return seq, mapping


def test_fused_is_the_or_of_the_two_detectors(case) -> None:
    seq, mapping = case
    shape = seq.left.shape[1:]
    fused = FusedDetector(mapping, seq.roi, shape)
    norm = StereoDetector(mapping, seq.roi, shape, DEFAULT_CONFIG)
    vdisp = VDisparityDetector(seq.roi, shape)
    for k in range(len(seq)):
        got = fused.step_both(seq.left[k], seq.right[k])
        a, b = norm.step(seq.left[k], seq.right[k]), vdisp.step(seq.left[k], seq.right[k])
        np.testing.assert_array_equal(got.norm.r, a.r)
        np.testing.assert_array_equal(got.vdisp.r, b.r)
        np.testing.assert_array_equal(got.detection.obstacle, a.obstacle | b.obstacle)
        np.testing.assert_array_equal(got.detection.r, a.r)
        np.testing.assert_allclose(got.vdisp_fraction, 1.0 - b.r)
    fused.reset()
    clear, hit = (fused.step(seq.left[k], seq.right[k]) for k in range(2))
    assert not clear.obstacle.any() and clear.decision == "go"
    box = int(np.argmax(seq.obstacle_fraction[1]))
    assert hit.obstacle[box] and hit.decision != "go"


def test_half_size_vdisparity_sees_the_box_and_halves_the_disparity(case) -> None:
    from focalnav.systems.stereo.fused import HALF_VDISP

    seq, _ = case
    shape = seq.left.shape[1:]
    full = VDisparityDetector(seq.roi, shape)
    half = VDisparityDetector(seq.roi, shape, HALF_VDISP)
    clear_f = full.step(seq.left[0], seq.right[0], images=True)
    clear_h = half.step(seq.left[0], seq.right[0], images=True)
    # the ROI's disparity at half size: half the full-size one, on a grid half the size
    assert clear_h.remapped.shape == ((clear_f.remapped.shape[0] + 1) // 2, (clear_f.remapped.shape[1] + 1) // 2)
    rows_f = np.nanmedian(clear_f.remapped, axis=1)[::2][:len(clear_h.remapped)]
    rows_h = np.nanmedian(clear_h.remapped, axis=1)
    ok = np.isfinite(rows_f) & np.isfinite(rows_h)
    assert ok.sum() > 20 and np.median(np.abs(2 * rows_h[ok] - rows_f[ok])) < 1.0
    assert not clear_h.obstacle.any()
    box = int(np.argmax(seq.obstacle_fraction[1]))
    assert half.step(seq.left[1], seq.right[1]).obstacle[box]


def test_bad_downsample_is_refused() -> None:
    from focalnav.core.errors import ConfigError
    from focalnav.systems.stereo.baselines import VDisparityConfig

    with pytest.raises(ConfigError, match="downsample"):
        VDisparityConfig(downsample=3)


def test_a_pair_of_another_size_is_refused(case) -> None:
    from focalnav.core.errors import InputError

    seq, mapping = case
    fused = FusedDetector(mapping, seq.roi, seq.left.shape[1:])
    small = seq.left[0][::2, ::2]
    with pytest.raises(InputError, match=r"images are 160 x 120, the remap table was built for 320 x 240"):
        fused.step(small, small)


def test_around_an_existing_detector_is_the_same_detector(case) -> None:
    from focalnav.systems.stereo.fused import HALF_VDISP

    seq, mapping = case
    shape = seq.left.shape[1:]
    built = FusedDetector(mapping, seq.roi, shape, DEFAULT_CONFIG, vdisp=HALF_VDISP)
    around = FusedDetector.around(StereoDetector(mapping, seq.roi, shape, DEFAULT_CONFIG), HALF_VDISP)
    assert around.roi == built.roi and around.vdisp == HALF_VDISP and around.image_shape == shape
    for k in range(len(seq)):
        a, b = built.step_both(seq.left[k], seq.right[k]), around.step_both(seq.left[k], seq.right[k])
        for x, y in ((a.norm, b.norm), (a.vdisp, b.vdisp), (a.detection, b.detection)):
            np.testing.assert_array_equal(x.r, y.r)
            np.testing.assert_array_equal(x.obstacle, y.obstacle)
            assert x.decision == y.decision


def test_flagged_by_names_the_detector() -> None:
    from focalnav.systems.stereo.detector import StereoDetection
    from focalnav.systems.stereo.fused import FusedDetection, flagged_by

    def det(flags):
        return StereoDetection(np.ones(3), np.array(flags), "go", 0.0)

    norm, vdisp = det([True, False, True]), det([False, True, True])
    both = FusedDetection(det([True, True, True]), norm, vdisp)
    assert flagged_by(both) == ("match-norm", "v-disparity", "both")
    # the road-plane cue's fusion (--fuse plane) names its own second detector
    assert flagged_by(FusedDetection(both.detection, norm, vdisp, "road-plane")) == ("match-norm", "road-plane", "both")
    assert flagged_by(FusedDetection(det([False] * 3), det([False] * 3), det([False] * 3))) == (None, None, None)
