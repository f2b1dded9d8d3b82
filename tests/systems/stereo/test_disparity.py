"""score="match-lr": the disparity check of flagged pixels on a hand-made rectified scene
(obstacle confirmed at its disparity, ghost dropped, the image-border rules), against a
brute-force reference, and mirrored (a rig whose road disparity is negative)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.ndimage import binary_erosion, uniform_filter

import focalnav.systems.stereo as st
from focalnav.core.errors import ConfigError, InputError

H, W = 60, 150
D0 = 6  # the road's disparity (u_left - u_right), the same everywhere
ROI = (2, 2, W - 2, H - 2)
BOX = (60, 82, 10, 50)  # right-view columns a..b, rows r0..r1 of the box in front
E = 8  # its disparity beyond the road's


def _texture(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Smooth random texture (grey levels ~20..230): a blob every few pixels, as real images
    have (the match score's 3 x 3 range test forgives pixel-scale noise)."""
    img = cv2.GaussianBlur((rng.random(shape) * 255).astype(np.float32), (0, 0), 2.5)
    return np.clip((img - 127.5) * 9 + 125, 20, 230).astype(np.float32)


def _scene(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free smooth random texture: a road at disparity D0, a box at D0 + E (seen by both), a box
    seen only by the left camera (at its left border) and one only by the right camera (at its
    right border)."""
    rng = np.random.default_rng(seed)
    road = _texture(rng, (H, W + 40))  # column u of the road: road[:, u + 20]
    u = np.arange(W)
    right = road[:, u + 20].copy()
    left = road[:, u - D0 + 20].copy()
    a, b, r0, r1 = BOX
    tex = _texture(rng, (H, b - a))
    right[r0:r1, a:b] = tex[r0:r1]
    left[r0:r1, a + D0 + E:b + D0 + E] = tex[r0:r1]
    # seen by the left camera only (its right-view position is left of the image)
    left[15:45, 0:12] = _texture(rng, (30, 12))
    # seen by the right camera only (its left-view position is right of the image)
    right[15:45, W - 14:W] = _texture(rng, (30, 14))
    # a second box at the top of the ROI (its SAD windows reach above the ROI's rows)
    tex = _texture(rng, (8, 14))
    right[0:8, 100:114] = tex
    left[0:8, 100 + D0 + E:114 + D0 + E] = tex
    return left, right


def _table(sign: int = 1) -> st.RemapTable:
    x0, y0, x1, y1 = ROI
    vv, uu = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    src = np.stack([uu + sign * D0, vv], axis=-1)
    valid = (src[..., 0] >= 0) & (src[..., 0] <= W - 1)
    return st.table_from_source(src, valid, ROI, (H, W))


KW = dict(sigma=0.0, grey=4.0, window=5, min_disparity=2, tolerance=1, max_disparity=20)


def _reference(left, right, disagree, *, grey, window, min_disparity, tolerance, max_disparity, **_):
    """Brute force over the whole image width (float64, scipy's box filter): dR, dL and the
    three rules of :func:`focalnav.systems.stereo.scores.disparity_check` for the rig of ``_table()``."""
    x0, y0, x1, y1 = ROI
    D, half = max_disparity, window // 2
    y = right[y0:y1].astype(np.float64)
    cols = np.arange(W)
    cost = np.full((D + 1, y1 - y0, W), np.inf)
    for d in range(D + 1):
        src = cols + D0 + d
        inside = (src >= 0) & (src <= W - 1)
        xd = np.zeros_like(y)
        xd[:, inside] = left[y0:y1, src[inside]]
        c = uniform_filter(np.abs(y - xd), window, mode="reflect")
        bad_col = uniform_filter((~inside).astype(float)[None].repeat(y1 - y0, 0), window, mode="reflect") > 1e-9
        cost[d] = np.where(bad_col, np.inf, c)
    d_r = cost.argmin(0)
    best_r = cost.min(0)
    cost_l = np.full_like(cost, np.inf)  # left pixel at column q against the right pixel at q - d
    for d in range(D + 1):
        cost_l[d, :, d:] = cost[d, :, :W - d]
    d_l = cost_l.argmin(0)
    best_l = cost_l.min(0)
    obstacle = np.zeros(disagree.shape, bool)
    occluded = np.zeros(disagree.shape, bool)
    beyond = np.zeros(disagree.shape, bool)
    for i, j in zip(*np.nonzero(disagree), strict=True):
        p = j + x0
        dr, dl = d_r[i, p], d_l[i, p]
        q = p + dr
        if best_r[i, p] <= grey and dr >= min_disparity and q < W and abs(d_l[i, q] - dr) <= tolerance:
            obstacle[i, j] = True
            continue
        p2 = p - dl
        if best_l[i, p] <= grey and dl >= min_disparity and p2 >= 0 and abs(d_r[i, p2] - dl) <= tolerance:
            occluded[i, j] = True
            continue
        # the right pixel's search is cut when the window at d = D leaves the left image
        cut_right = p + half + D0 + D > W - 1
        cut_left = p - half - D < 0
        beyond[i, j] = cut_right and not cut_left
    return obstacle, occluded, beyond, np.where(disagree & np.isfinite(best_r[:, x0:x1]), d_r[:, x0:x1], -1)


def test_disparity_check_on_a_hand_made_scene() -> None:
    left, right = _scene()
    check, r = st.disparity_check(left, right, _table(), **KW)
    x0, y0 = ROI[:2]
    a, b, r0, r1 = BOX
    rows = slice(r0 + 3 - y0, r1 - 3 - y0)
    flagged = check.disagree
    # the box: where flagged (the 3 x 3 range test lets some pixels agree), confirmed at its
    # disparity E beyond the road's
    box = (rows, slice(a + 3 - x0, b - 3 - x0))
    assert flagged[box].mean() > 0.3 and check.obstacle[box][flagged[box]].all()
    assert (np.abs(check.disparity[box][flagged[box]] - E) <= 1).all()  # ties in saturated patches
    # its ghost: road beside it that the left camera cannot see (the remap shows the box there);
    # the SAD window straddles the box's edge in the last two columns
    ghost = (rows, slice(b + 1 - x0, b + E - 3 - x0))
    assert flagged[ghost].mean() > 0.3 and check.occluded[ghost][flagged[ghost]].all()
    assert not check.counted[ghost].any()
    # seen by the left camera only, at the left border: flagged, not counted
    only_left = (slice(18 - y0, 42 - y0), slice(0, 12 - D0 - 1 - x0))
    assert flagged[only_left].mean() > 0.3 and not check.counted[only_left].any()
    # seen by the right camera only, at the right border: its match lies beyond the left image
    only_right = (slice(18 - y0, 42 - y0), slice(W - 12 - x0, W - 8 - x0))  # valid to u = W - 1 - D0
    assert flagged[only_right].mean() > 0.3 and check.beyond[only_right][flagged[only_right]].all()
    # the road elsewhere is neither flagged nor counted
    road = np.ones(flagged.shape, bool)
    road[:, a - 3 - x0:b + E + 3 - x0] = False
    road[:, :12 - x0] = road[:, W - 16 - x0:] = False
    road[:8, 97 - x0:114 + E + 3 - x0] = False
    assert not flagged[road].any()
    # the box at the ROI's top rows: confirmed there too
    top = (slice(0, 8 - 3 - y0), slice(103 - x0, 111 - x0))  # windows clear of its lower edge
    assert flagged[top].mean() > 0.3 and check.obstacle[top][flagged[top]].all()
    assert not (check.obstacle & check.occluded).any() and not (check.counted & ~flagged).any()
    # scores: 1 - the counted fraction per sub-region
    ok = binary_erosion(_table().valid, np.ones((3, 3), bool), border_value=1)  # the 3 x 3 test's support
    third = [(s[0] - x0, s[2] - x0) for s in st.subregions(ROI)]
    want = [1 - check.counted[:, i:j].sum() / ok[:, i:j].sum() for i, j in third]
    np.testing.assert_allclose(r, want)
    assert check.max_disparity == 20 and r[0] == 1.0 and r[1] < 0.95 and r[2] < 0.98
    # match-lr without the check (the match score) counts every flagged pixel, the left ghost too
    plain = st.match_scores(st.remap(left, _table()), right[y0:ROI[3], x0:ROI[2]], _table().valid, ROI, sigma=0.0)
    assert plain[0] < 0.995


def test_disparity_check_equals_a_brute_force_reference() -> None:
    left, right = _scene(seed=3)
    rng = np.random.default_rng(1)
    left = left + rng.normal(0, 2, left.shape).astype(np.float32)  # break the exact zero costs
    right = right + rng.normal(0, 2, right.shape).astype(np.float32)
    check, _ = st.disparity_check(left, right, _table(), **KW)
    obstacle, occluded, beyond, disparity = _reference(left, right, check.disagree, **KW)
    assert check.disagree.sum() > 300
    np.testing.assert_array_equal(check.obstacle, obstacle)
    np.testing.assert_array_equal(check.occluded, occluded)
    np.testing.assert_array_equal(check.beyond, beyond)
    np.testing.assert_array_equal(check.disparity, disparity)
    assert obstacle.sum() > 200 and occluded.sum() > 30 and beyond.sum() > 30


def test_disparity_check_on_a_mirrored_rig() -> None:
    """Both images mirrored: the road's disparity is negative, ghosts fall on the other side;
    every mask is the mirror image of the unmirrored one."""
    left, right = _scene(seed=2)
    check, r = st.disparity_check(left, right, _table(), **KW)
    x0, y0, x1, y1 = ROI
    mroi = (W - x1, y0, W - x0, y1)
    vv, uu = np.mgrid[y0:y1, mroi[0]:mroi[2]].astype(np.float64)
    src = np.stack([uu - D0, vv], axis=-1)
    valid = (src[..., 0] >= 0) & (src[..., 0] <= W - 1)
    mtable = st.table_from_source(src, valid, mroi, (H, W))
    mcheck, mr = st.disparity_check(left[:, ::-1], right[:, ::-1], mtable, **KW)
    for name in ("disagree", "obstacle", "occluded", "beyond", "disparity"):
        np.testing.assert_array_equal(getattr(mcheck, name), getattr(check, name)[:, ::-1], err_msg=name)
    np.testing.assert_allclose(mr, r[::-1])


def test_detect_with_match_lr_and_bad_input() -> None:
    left, right = _scene()
    table = _table()
    cfg = st.StereoConfig(score="match-lr", match_sigma=0.0, lr_window=5, lr_range=20, region_thresholds=(0.985,) * 3)
    det = st.detect(left, right, table, cfg, images=True)
    assert det.check is not None and det.check.obstacle.any()
    # the left border's ghost does not count; the box in front and the right border's box do
    assert det.obstacle.tolist() == [False, True, True] and det.decision == "stop"
    assert st.detect(left, right, table, cfg).check is None
    np.testing.assert_allclose(det.r, st.disparity_check(left, right, table, **KW)[1])
    # the range by default: twice the road's disparity (99th percentile of the table)
    assert st.search_band(table).max_disparity == 2 * D0
    assert st.search_band(table) is st.search_band(table)  # cached per table
    clear = st.detect(right, right, st.table_from_source(
        np.stack(np.mgrid[2:H - 2, 2:W - 2][::-1], -1).astype(np.float64), np.ones((H - 4, W - 4), bool), ROI, (H, W)),
        cfg)
    assert clear.r.tolist() == [1.0, 1.0, 1.0] and clear.decision == "go"
    with pytest.raises(ConfigError, match="odd"):
        st.StereoConfig(lr_window=6)
    with pytest.raises(InputError, match="odd"):
        st.disparity_check(left, right, table, window=4)
    with pytest.raises(InputError, match="built for"):
        st.disparity_check(left[:, :-1], right[:, :-1], table)
