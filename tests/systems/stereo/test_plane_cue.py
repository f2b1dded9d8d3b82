"""RoadPlaneCue: pixels whose disparity exceeds the remap table's road disparity, on synthetic
rectified pairs built from a known disparity field (the truth), and the band-first reduction
of VDisparityDetector (equal to reducing the whole frame)."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.stereo.config import subregions
from focalnav.systems.stereo.plane_cue import (
    PLANE_CUE,
    PLANE_FILL,
    PlaneCueConfig,
    RoadPlaneCue,
    fill_row_gaps,
)
from focalnav.systems.stereo.remap_table import table_from_source

H, W = 240, 320
ROI = (16, 100, 304, 200)


def _texture(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    t = cv2.GaussianBlur(rng.uniform(0, 255, shape).astype(np.float32), (0, 0), 1.2)
    return (t - t.mean()) * (60.0 / t.std()) + 128.0


def _road_disparity(v: np.ndarray) -> np.ndarray:
    """A rectified road's disparity (px) grows linearly with the row below the horizon (row 40)."""
    return 0.1 * (v - 40.0)


def _pair(shift: float = 0.0, box: tuple[int, int, int, int] | None = None, box_disp: float = 0.0):
    """(left, right, box coverage per sub-region (3,)): the right image a texture, the left the
    same road seen with disparity ``_road_disparity + shift``; ``box`` (x0, y0, x1, y1; right
    image) a fronto-parallel face of its own texture at disparity ``box_disp``."""
    import cv2

    rng = np.random.default_rng(7)
    right = _texture(rng, (H, W))
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    # left(x) = right(x - d): where the right pixel x shows up in the left image
    d = (_road_disparity(vv) + shift).astype(np.float32)
    left = cv2.remap(right, uu - d, vv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    cover = np.zeros(3)
    if box is not None:
        bx0, by0, bx1, by1 = box
        face = _texture(np.random.default_rng(8), (by1 - by0, bx1 - bx0 + 40))
        right[by0:by1, bx0:bx1] = face[:, :bx1 - bx0]
        s = round(box_disp)
        left[by0:by1, bx0 + s:bx1 + s] = face[:, :bx1 - bx0]
        mask = np.zeros((H, W), bool)
        mask[by0:by1, bx0:bx1] = True
        cover = np.array([mask[b0:b1, a:b].mean() for a, b0, b, b1 in subregions(ROI)])
    return left, right, cover


def _table():
    x0, y0, x1, y1 = ROI
    vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    source = np.stack([uu + _road_disparity(vv), vv], axis=-1)  # the road's left column
    return table_from_source(source, np.ones(vv.shape, bool), ROI, (H, W))


@pytest.fixture(scope="module")
def cue():
    pytest.importorskip("cv2")
    return RoadPlaneCue(_table(), PLANE_CUE)


def test_clear_road_is_clear_and_a_raised_face_is_seen_where_it_is(cue) -> None:
    left, right, _ = _pair()
    clear = cue.step(left, right, images=True)
    assert not clear.obstacle.any() and clear.decision == "go"
    assert (1.0 - clear.r).max() < 0.02
    # the matcher's disparity on the reduced grid and the table's road plane there both against
    # the truth (reduced pixel (i, j) on full-size pixel (f i, f j); reduced px)
    x0, y0, x1, y1 = cue.reduced_roi
    truth = np.broadcast_to((_road_disparity(cue.factor * np.arange(y0, y1, dtype=float)) / cue.factor)[:, None],
                            (y1 - y0, x1 - x0))
    np.testing.assert_allclose(cue._road, truth, atol=1e-4)
    ok = np.isfinite(clear.remapped)
    assert ok.mean() > 0.6 and np.median(np.abs(clear.remapped[ok] - truth[ok])) < 0.15
    # a face at 24 px disparity (the road's there: 8-16 px) over part of the right sub-region
    left, right, cover = _pair(box=(230, 120, 290, 190), box_disp=24)
    hit = cue.step(left, right)
    frac = 1.0 - hit.r
    assert hit.obstacle[2] and not hit.obstacle[0] and hit.decision == "turn-left"
    # the flagged share follows the face's coverage (the truth); block matching blurs its edges
    assert frac[2] == pytest.approx(cover[2], abs=0.15) and frac[0] < 0.02


def test_the_road_correction_moves_the_plane(cue) -> None:
    # the whole road 1.5 px further in disparity (a pitch): uncorrected, every sub-region lies
    # "above" the plane; with the correction match-norm would apply (coef = shift), none does
    left, right, _ = _pair(shift=1.5)
    raw = cue.step(left, right)
    assert raw.obstacle.all()
    fixed = cue.step(left, right, np.array([1.5, 0.0]))
    assert not fixed.obstacle.any()
    checked = cue.step(left, right, np.array([1.5, 0.0]), checked=True)
    np.testing.assert_array_equal(checked.r, fixed.r)


def test_reduction_factor_and_bad_input(cue) -> None:
    cfg = PlaneCueConfig()
    assert (cfg.factor(320), cfg.factor(640), cfg.factor(1242), cfg.factor(200)) == (2, 4, 4, 1)
    assert cue.factor == 2 and cue.reduced_roi == (8, 50, 152, 100)
    with pytest.raises(ConfigError, match="multiple of 16"):
        PlaneCueConfig(num_disparities=40)
    with pytest.raises(ConfigError, match="odd"):
        PlaneCueConfig(block_size=8)
    with pytest.raises(ConfigError, match="at least 5 with matcher bm"):
        PlaneCueConfig(block_size=3)
    assert PlaneCueConfig(matcher="sgbm", block_size=3).block_size == 3
    for field, bad in (("reduced_width", "160"), ("texture", 1.5), ("block_size", True)):
        with pytest.raises(ConfigError, match=f"{field} must be an integer"):
            PlaneCueConfig(**{field: bad})
    with pytest.raises(InputError, match="set up for"):
        cue.step(np.zeros((120, 160), np.float32), np.zeros((120, 160), np.float32))


def test_band_first_reduction_equals_reducing_the_whole_frame() -> None:
    cv2 = pytest.importorskip("cv2")
    from focalnav.systems.stereo.baselines import VDisparityConfig, VDisparityDetector

    left, right, _ = _pair(box=(230, 120, 290, 190), box_disp=24)
    for f in (2, 4):
        for roi in (ROI, (5, 3, 300, 237), (10, 180, 310, 240), (0, 0, 320, 60)):
            vd = VDisparityDetector(roi, (H, W), VDisparityConfig(downsample=f, roi_rows=True, num_disparities=16))
            got, red, r0 = vd.reduced_disparity(left, right)
            a, b = left, right
            for _ in range(f // 2):
                a, b = cv2.pyrDown(a), cv2.pyrDown(b)
            r1 = min(a.shape[0], red[3] + vd.config.block_size)
            assert r0 == max(0, red[1] - vd.config.block_size)
            np.testing.assert_array_equal(got, vd.disparity(a[r0:r1], b[r0:r1]))


def _fill_reference(d: np.ndarray, max_gap: int, tol: float) -> np.ndarray:
    """fill_row_gaps written as a plain loop over the runs of NaN in each row."""
    out = d.copy()
    for i, row in enumerate(d):
        j = 0
        while j < len(row):
            if np.isfinite(row[j]):
                j += 1
                continue
            k = j
            while k < len(row) and not np.isfinite(row[k]):
                k += 1
            if j > 0 and k < len(row) and k - j <= max_gap and abs(row[j - 1] - row[k]) <= tol:
                out[i, j:k] = 0.5 * (row[j - 1] + row[k])
            j = k
    return out


def test_fill_row_gaps_against_a_loop() -> None:
    rng = np.random.default_rng(3)
    d = rng.uniform(0, 4, (30, 50)).astype(np.float32)
    d[rng.uniform(size=d.shape) < 0.5] = np.nan
    d[5, 10:40] = np.nan  # a long gap between two close disparities
    d[5, 9], d[5, 40] = 1.0, 2.0
    d[6, :] = np.nan  # an empty row
    for gap, tol in ((0, 1.0), (3, 0.5), (8, 1.0), (40, 4.0)):
        got, want = fill_row_gaps(d, gap, tol), _fill_reference(d, gap, tol)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
        assert np.array_equal(np.isnan(got), np.isnan(want))
    assert fill_row_gaps(d, 0, 1.0) is d and np.isnan(fill_row_gaps(d, 40, 4.0)[6]).all()
    assert np.all(fill_row_gaps(d, 40, 4.0)[5, 10:40] == 1.5) and np.isnan(fill_row_gaps(d, 29, 4.0)[5, 10:40]).all()
    with pytest.raises(ConfigError, match="fill_gap must be an integer"):
        PlaneCueConfig(fill_gap=2.5)


def test_a_flat_face_is_filled_between_its_edges() -> None:
    """A face 60 px wide (30 reduced px) standing at 24 px disparity in the front sub-region,
    textured along its two sides only (a flat car's back: block matching finds its edges): the
    filled cue marks its inside too."""
    pytest.importorskip("cv2")
    left, right, cover = _pair(box=(130, 105, 190, 160), box_disp=24)
    right[105:160, 142:178] = 200.0
    left[105:160, 166:202] = 200.0
    table = _table()
    plain = RoadPlaneCue(table, PLANE_CUE).step(left, right, images=True)
    filled = RoadPlaneCue(table, PLANE_FILL).step(left, right, images=True)
    assert cover[1] > 0.3
    # the uniform inside (right image columns ~156-166, rows ~112-152; reduced by 2, less the
    # reduced ROI's corner (8, 50)): no disparity from the matcher, marked once filled
    inside = (slice(6, 26), slice(70, 75))
    assert np.isnan(plain.remapped[inside]).mean() > 0.9 and plain.difference[inside].mean() < 0.1
    assert filled.difference[inside].mean() > 0.9
    assert (1.0 - filled.r)[1] > (1.0 - plain.r)[1] > PLANE_FILL.min_fraction
    assert (1.0 - filled.r)[0] < 0.05  # the road beside it stays clear


def test_a_search_range_wider_than_the_reduced_pair_is_refused() -> None:
    """256 disparities on the ~160 px wide reduced pair: OpenCV would leave every pixel without
    a disparity and the cue would say clear (score 1.0) on every frame."""
    pytest.importorskip("cv2")
    with pytest.raises(InputError, match="num_disparities 256 plus block_size 9 exceed the 160 px wide pair"):
        RoadPlaneCue(_table(), PlaneCueConfig(num_disparities=256))
    assert RoadPlaneCue(_table(), PlaneCueConfig(num_disparities=144)).factor == 2


def test_fill_row_gaps_refuses_what_is_not_a_float_image() -> None:
    """A 1-D row gave an IndexError, integers (no NaN to fill) were silently passed through."""
    for bad in (np.ones(5), np.ones((2, 3), np.int32), [[1.0, np.nan, 1.0]]):
        with pytest.raises(InputError, match=r"fill_row_gaps needs an \(h, w\) float array"):
            fill_row_gaps(bad, 3, 1.0)
    ok = np.array([[1.0, np.nan, 1.5], [2.0, 2.0, 2.0]], np.float32)
    assert fill_row_gaps(ok[1:], 3, 1.0) is not None and fill_row_gaps(ok, 3, 1.0)[0, 1] == 1.25
    full = np.ones((2, 3), np.float32)
    assert fill_row_gaps(full, 3, 1.0) is full  # nothing to fill: the input itself, as documented
