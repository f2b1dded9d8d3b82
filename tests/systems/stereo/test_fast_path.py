"""The per-frame match-norm path (reused buffers, the full remap's rows as the partial remap,
cached masks) gives the same scores and corrections as the plain composition of the public
functions, with and without the road correction; the histogram quantiles and tone tables
against NumPy."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.systems.stereo import (
    StereoConfig,
    StereoDetector,
    apply_homography,
    build_remap_table,
    detect,
)
from focalnav.systems.stereo.files import DEFAULT_CONFIG
from focalnav.systems.stereo.mapping import fit_mapping
from focalnav.systems.stereo.remap_table import remap
from focalnav.systems.stereo.scores import (
    apply_luts,
    apply_tone_curve,
    grey_quantiles,
    grouped_grey_quantiles,
    match_scores,
    normalised_match_scores,
    road_shift,
    shifted_remap,
    tone_curve,
    tone_luts,
)

cv2 = pytest.importorskip("cv2")
ROI = (20, 60, 220, 150)


@pytest.fixture(scope="module")
def rig():
    """A road-like pair generator: the right image is the left one moved by a known homography
    (disparity growing downwards), a box pasted into the right image only; a mapping fitted
    to exact homography points."""
    rng = np.random.default_rng(7)
    H = np.array([[1.0, 0.02, -14.0], [0.0, 1.0, 0.0], [0.0, 4e-5, 1.0]])
    pl = np.c_[rng.uniform(10, 230, 120), rng.uniform(50, 160, 120)]
    net = fit_mapping(pl, apply_homography(H, pl), StereoConfig(), rng=0, cross_validation=False)
    table = build_remap_table(net, ROI, (180, 240))

    def pair(k: int, shift_px: float = 0.0, gain: float = 1.0):
        g = np.random.default_rng(100 + k)
        left = cv2.GaussianBlur(g.uniform(0, 255, (180, 240)).astype(np.float32), (0, 0), 1.5)
        src = table.source
        vv, uu = np.mgrid[0:180, 0:240].astype(np.float32)
        # right(p) = left(f^-1(p)) on the ROI (the table's own source), plus a pitch-like shift
        right = cv2.remap(left, uu, vv, cv2.INTER_LINEAR)
        su = src[..., 0] + np.float32(shift_px) * (1 + np.arange(src.shape[0], dtype=np.float32) / src.shape[0])[:, None]
        right[ROI[1]:ROI[3], ROI[0]:ROI[2]] = cv2.remap(left, su, np.ascontiguousarray(src[..., 1]), cv2.INTER_LINEAR)
        right = gain * right + g.normal(0, 1.0, right.shape).astype(np.float32)
        if k % 2:
            right[90:120, 40 + 20 * k:70 + 20 * k] = g.uniform(0, 255)  # an obstacle in the right view only
        return left, np.clip(right, 0, 255).astype(np.float32)

    return net, table, pair


def reference(left, right, table, config, coef=None):
    """The match-norm score composed of the public functions, each allocating its own arrays."""
    x0, y0, x1, y1 = table.roi
    h = y1 - y0
    y = right[y0:y1, x0:x1]
    rows = np.arange(0, h, 3)
    part = remap(left, table, backend="opencv")[rows]
    pv = table.valid[rows]
    luts = tone_luts(part, y[rows], pv, table.roi)
    sh = road_shift(apply_luts(part, luts, table.roi, pv), y[rows], pv, max_shift=config.norm_shift_px,
                    bands=config.norm_bands, sigma=0.0, normalise=False, row_step=2, rows=rows, height=h)
    coef = sh.coef if coef is None else coef
    if abs(coef[0]) >= 0.25 or abs(coef[0] + coef[1] * (h - 1)) >= 0.25:
        x, valid = shifted_remap(left, table, coef)
    else:
        x, valid = remap(left, table, backend="opencv"), table.valid
    return normalised_match_scores(x, y, valid, table.roi, sigma=config.match_sigma, grey=config.match_grey,
                                   luts=luts), sh.coef, x, valid


@pytest.mark.parametrize("shift_px", [0.0, 2.0])
def test_detector_step_equals_the_plain_composition(rig, shift_px: float) -> None:
    net, table, pair = rig
    det = StereoDetector(net, ROI, (180, 240), DEFAULT_CONFIG)  # sequence mode: the median of recent corrections
    table = det.table
    shifted = 0
    for k in range(8):
        left, right = pair(k, shift_px, gain=1.0 + 0.02 * k)
        got = det.step(left, right, images=k == 5)
        want_r, want_coef, want_x, want_valid = reference(left, right, table, DEFAULT_CONFIG, coef=got.road_coef)
        h = table.roi[3] - table.roi[1]
        shifted += abs(got.road_coef[0]) >= 0.25 or abs(got.road_coef[0] + got.road_coef[1] * (h - 1)) >= 0.25
        assert np.allclose(got.shift.coef, want_coef, rtol=0, atol=1e-9)
        assert np.array_equal(got.r, want_r), (k, got.r, want_r)
        if k == 5:  # the debug images: the remapped left (0 where not valid) and its mask
            assert np.array_equal(got.remapped, np.where(want_valid, want_x, 0))
            assert np.array_equal(got.difference, np.where(want_valid, np.abs(want_x - right[60:150, 20:220]), 0))
    assert shifted == (8 if shift_px else 0)  # both paths exercised
    # and the obstacle frames are flagged, the clear ones not, on either path
    flags = [detect(*pair(k, shift_px), table, DEFAULT_CONFIG).obstacle.any() for k in range(4)]
    assert flags == [False, True, False, True]


def test_the_opencv_remap_zeroes_invalid_pixels_itself(rig) -> None:
    """The per-frame path drops remap()'s np.where: the table's maps already point invalid
    pixels outside the image."""
    net, _, pair = rig
    left, _ = pair(0)
    table = build_remap_table(net, (100, 60, 240, 150), left.shape)  # its right columns map beyond the left image
    raw = cv2.remap(left, table.cv_maps[0], table.cv_maps[1], cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    assert 0.02 < (~table.valid).mean() < 0.5
    assert np.array_equal(raw, remap(left, table, backend="opencv"))


def test_grouped_quantiles_against_numpy_percentile() -> None:
    rng = np.random.default_rng(2)
    groups = [rng.normal(120, 30, 5000).clip(0, 255), rng.uniform(0, 255, 4000), rng.gamma(2.0, 20.0, 2000)]
    pct = (2, 10, 25, 50, 75, 90, 98)
    got = grouped_grey_quantiles(groups, pct)
    for g, row in zip(groups, got, strict=True):
        assert np.abs(row - np.percentile(g, pct)).max() <= 0.3
        assert np.array_equal(grey_quantiles(g, pct), row)


def test_tone_tables_match_the_tone_curve() -> None:
    rng = np.random.default_rng(4)
    x = rng.uniform(30, 220, (40, 90)).astype(np.float32)
    y = (0.9 * x + 12.0).astype(np.float32)
    valid = np.ones_like(x, bool)
    valid[:, :4] = False
    roi = (0, 0, 90, 40)
    luts = tone_luts(x, y, valid, roi)
    mapped = apply_luts(x, luts, roi, valid)
    assert np.all(mapped[~valid] == 0)
    for k, (a, b) in enumerate(((4, 30), (30, 60), (60, 90))):
        qx, qy = tone_curve(x[:, a:b][valid[:, a:b]][::5], y[:, a:b][valid[:, a:b]][::5])
        want = apply_tone_curve(np.round(x[:, a:b] * 4) / 4, qx, qy)
        assert np.abs(mapped[:, a:b] - want).max() < 1e-3, k
        assert np.abs(mapped[:, a:b] - y[:, a:b]).max() < 1.0  # the curve undoes gain and offset


def test_match_score_fractions_against_a_direct_count() -> None:
    rng = np.random.default_rng(6)
    x = cv2.GaussianBlur(rng.uniform(0, 255, (50, 96)).astype(np.float32), (0, 0), 1.0)
    y = x.copy()
    y[10:30, 40:60] += 40.0
    valid = np.ones_like(x, bool)
    valid[:, 90:] = False
    r = match_scores(x, y, valid, (0, 0, 96, 50), sigma=0.0)
    # direct: the 3 x 3 range test by explicit loops over the neighbourhood
    pad_x, pad_y = np.pad(x, 1, mode="edge"), np.pad(y, 1, mode="edge")
    nx = np.stack([pad_x[i:i + 50, j:j + 96] for i in range(3) for j in range(3)])
    ny = np.stack([pad_y[i:i + 50, j:j + 96] for i in range(3) for j in range(3)])
    d = np.minimum(np.maximum(x - ny.max(0), ny.min(0) - x), np.maximum(y - nx.max(0), nx.min(0) - y))
    ok = np.zeros_like(valid)
    ok[:, :89] = True  # valid on the whole 3 x 3 support
    want = [1 - ((d > 4.0) & ok)[:, a:b].sum() / ok[:, a:b].sum() for a, b in ((0, 32), (32, 64), (64, 96))]
    assert np.allclose(r, want, rtol=0, atol=1e-12)


def test_a_detector_given_the_mappings_table_steps_like_one_that_builds_it(rig) -> None:
    """``StereoDetector(..., table=T)`` (stereo-robust-v3 shares one table among its detectors)
    gives the same detections as a detector that builds its own, before and after ``reset``; a
    table of another ROI or image size is refused."""
    from focalnav.core.errors import InputError

    net, table, pair = rig
    own = StereoDetector(net, ROI, (180, 240), DEFAULT_CONFIG)
    shared = StereoDetector(net, ROI, (180, 240), DEFAULT_CONFIG, table=table)
    assert shared.table is table
    for det in (own, shared):
        det.reset()
    for k in range(4):
        left, right = pair(k, 2.0)
        a, b = own.step(left, right), shared.step(left, right)
        assert np.array_equal(a.r, b.r) and np.array_equal(a.obstacle, b.obstacle) and a.decision == b.decision
    assert shared.table is table  # reset restores the given table
    with pytest.raises(InputError, match="remap table is for ROI"):
        StereoDetector(net, (20, 60, 200, 150), (180, 240), DEFAULT_CONFIG, table=table)
    with pytest.raises(InputError, match="remap table is for ROI"):
        StereoDetector(net, ROI, (200, 240), DEFAULT_CONFIG, table=table)


def test_road_shift_with_its_mask_cache_equals_without(rig) -> None:
    """The cached per-shift masks (a detector's fixed valid mask) give the same shift, on the
    first call (filling the cache) and after."""
    _, table, pair = rig
    x0, y0, x1, y1 = table.roi
    rows = np.arange(0, y1 - y0, 3)
    cache: dict = {}
    valid = table.valid[rows]  # one fixed mask object, as a detector's plan passes it
    kw = dict(max_shift=4, bands=6, sigma=0.0, normalise=False, row_step=2, rows=rows, height=y1 - y0)
    for k in range(3):
        left, right = pair(k, shift_px=1.5)
        x = remap(left, table, backend="opencv")[rows]
        want = road_shift(x, right[y0:y1, x0:x1][rows], valid, **kw)
        got = road_shift(x, right[y0:y1, x0:x1][rows], valid, cache=cache, **kw)
        assert np.array_equal(got.shift_px, want.shift_px, equal_nan=True) and np.array_equal(got.coef, want.coef)
        assert abs(want.coef[0]) > 0.5  # the shift was found, not a trivial zero
    assert len(cache) == 1 and next(iter(cache.values()))[0] is valid
    # another mask of the same shape with the same cache: its own masks, not the stale ones
    other = valid.copy()
    other[:, : other.shape[1] // 2] = False
    want = road_shift(x, right[y0:y1, x0:x1][rows], other, **kw)
    got = road_shift(x, right[y0:y1, x0:x1][rows], other, cache=cache, **kw)
    assert np.array_equal(got.shift_px, want.shift_px, equal_nan=True) and np.array_equal(got.coef, want.coef)
