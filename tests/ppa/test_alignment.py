"""On-sensor key-frame alignment VO: fused == program, recovery of known transforms of real
textures (scikit-image grass, gravel, brick) against OpenCV, instruction counts, bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage import data

from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa.kernels.alignment import (
    AlignmentConfig,
    AlignmentVO,
    align_pair,
    peak_offset,
    warp_plan,
)


def _texture(name: str) -> np.ndarray:
    return getattr(data, name)().astype(np.float32)


def _view(img: np.ndarray, tx=0.0, ty=0.0, angle=0.0, scale=1.0, size=256) -> np.ndarray:
    """Centre crop of ``img`` after moving its content by (tx, ty) px, rotating it clockwise on
    the image by ``angle`` rad and scaling it by ``scale`` about the centre (grey 0..255)."""
    m = cv2.getRotationMatrix2D((img.shape[1] / 2, img.shape[0] / 2), -np.rad2deg(angle), scale)
    m[0, 2] += tx
    m[1, 2] += ty
    out = cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR)
    r0 = (img.shape[0] - size) // 2
    return out[r0:r0 + size, r0:r0 + size]


def _frames(seed=0, n=12, size=64):
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.uniform(0, 1, (size * 2, size * 2)).astype(np.float32), (0, 0), 1.5)
    base = (base - base.min()) / np.ptp(base)
    out = []
    for k in range(n):
        dx, dy = round(0.9 * k), round(0.4 * k)
        out.append(base[20 + dy:20 + dy + size, 20 + dx:20 + dx + size])
    return out


def test_warp_plan_matches_transform_definition():
    """Scale and rotation plans move PEs by the documented rounded amounts."""
    from focalnav.ppa.kernels.alignment import _index_map

    cfg = AlignmentConfig(rotation_step=1 / 64, scale_step=1 / 64)
    assert warp_plan(32, 32, 0, 0, cfg) == ()
    x = np.arange(32) + 0.5 - 16
    for s in (4, -4):  # amount 1/16: PEs with |x| >= 8 move by round(|x| / 16) = 1
        imap = _index_map(32, 32, warp_plan(32, 32, 0, s, cfg)).reshape(32, 32)
        d = np.floor(np.abs(x) / 16 + 0.5).astype(int) * np.sign(x).astype(int)
        expect = np.arange(32) - d if s > 0 else np.arange(32) + d  # stretch: gather inwards
        expect = np.where((expect >= 0) & (expect < 32), expect, 32 * 32 - 16 * 32)  # outside: zeros
        row = imap[16] - 16 * 32  # row 16 (y = 0.5) only moves along x
        np.testing.assert_array_equal(row, expect)
    # rotation by 2 steps (a = 1/32): row y moves along x by -round(a y), column x along y by round(a x)
    imap = _index_map(64, 64, warp_plan(64, 64, 2, 0, cfg)).reshape(64, 64)
    r, c = np.divmod(imap[0, 32], 64)  # top row (y = -31.5), centre column (x = 0.5)
    assert c == 32 - 1 and r == 0  # content moves east by round(31.5 / 32) = 1: read from the west


@pytest.mark.parametrize("level", [0, 3])
def test_fused_equals_program(level):
    """The fused array code gives the program's transforms, strengths, registers and counts
    (frame by frame, through key-frame changes), at levels 0 and 3 (alignment is digital)."""
    cfg = AlignmentConfig(edge_threshold=6, max_shift=5, iterations=3)
    a = AlignmentVO(cfg, height=64, width=64, noise_level=level, seed=7, fused=True)
    b = AlignmentVO(cfg, height=64, width=64, noise_level=level, seed=7, fused=False)
    keys = 0
    for f in _frames():
        sa, sb = a.step(f), b.step(f)
        assert (sa.tx, sa.ty, sa.rotation_steps, sa.scale_steps, sa.new_key) == \
               (sb.tx, sb.ty, sb.rotation_steps, sb.scale_steps, sb.new_key)
        assert sa.strength == sb.strength
        np.testing.assert_array_equal(sa.motion_px, sb.motion_px)
        np.testing.assert_array_equal(sa.refine, sb.refine)
        assert sa.rotation_rad == sb.rotation_rad
        assert sa.counts == sb.counts
        for reg in ("R1", "R5", "R6", "R7"):
            np.testing.assert_array_equal(a.ppa.peek(reg), b.ppa.peek(reg))
        keys += sa.new_key
    assert keys >= 2  # the first frame and at least one change (max_shift 5)


@pytest.mark.parametrize("texture", ["grass", "gravel", "brick"])
@pytest.mark.parametrize("level", [0, 3])
def test_recovers_shift_like_opencv(texture, level):
    """Integer shifts: our translation equals -round(phaseCorrelate's) within 1 PE."""
    img = _texture(texture)
    key = _view(img)
    shift = (2.0, -1.0) if texture == "brick" else (5.0, -3.0)
    cur = _view(img, *shift)
    cfg = AlignmentConfig(edge_threshold=6 if texture == "brick" else 12)
    st = align_pair(key, cur, config=cfg, noise_level=level, seed=1)
    (px, py), _ = cv2.phaseCorrelate(key.astype(np.float64), cur.astype(np.float64))
    assert abs(-st.tx - px) <= 1.0 and abs(-st.ty - py) <= 1.0
    assert abs(-st.tx - shift[0]) <= 1 and abs(-st.ty - shift[1]) <= 1
    assert st.strength > 0.4


@pytest.mark.parametrize("texture", ["grass", "gravel"])
@pytest.mark.parametrize("level", [0, 3])
def test_recovers_rotation_and_scale(texture, level):
    """Rotation within 1.5 steps (~0.012 rad) and scale within 1.5 steps of the applied
    transform; cross-checked by OpenCV's 4-DOF fit of ORB matches."""
    img = _texture(texture)
    key = _view(img)
    for angle, scale in ((0.04, 1.0), (0.0, 1.04), (-0.025, 0.97)):
        cur = _view(img, 0.0, 0.0, angle, scale)
        st = align_pair(key, cur, noise_level=level, seed=2)
        # our transform undoes the motion: rotation -angle, scale 1 / scale
        assert abs(st.rotation_rad + angle) <= 1.5 / 128
        assert abs(st.scale - 1 / scale) <= 1.5 / 128
        orb = cv2.ORB_create(500)
        k1, d1 = orb.detectAndCompute(key.astype(np.uint8), None)
        k2, d2 = orb.detectAndCompute(cur.astype(np.uint8), None)
        matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
        src = np.float32([k2[m.trainIdx].pt for m in matches])
        dst = np.float32([k1[m.queryIdx].pt for m in matches])
        m, _ = cv2.estimateAffinePartial2D(src, dst, method=cv2.RANSAC)
        cv_angle = np.arctan2(m[1, 0], m[0, 0])
        cv_scale = np.hypot(m[0, 0], m[1, 0])
        assert abs(st.rotation_rad - cv_angle) <= 2 / 128
        assert abs(st.scale - cv_scale) <= 2 / 128


def test_sequence_tracks_translation_and_reports_chip_time():
    img = cv2.resize(_texture("grass"), (1024, 1024)) / 255.0
    vo = AlignmentVO()
    total = np.zeros(2)
    for k in range(40):
        off = round(0.8 * k)
        st = vo.step(img[300:556, 300 + off:556 + off])
        total += st.motion_px
    # integer shifts: the sub-step refinement moves the sum by a small fraction of a PE
    assert total[0] == pytest.approx(-round(0.8 * 39), abs=0.15) and total[1] == pytest.approx(0, abs=0.15)
    # one frame: HDR capture, edges and <= 2 iterations well under 1 ms of chip time (> 1000 Hz)
    assert 0 < st.counts.chip_time_s < 1e-3
    assert st.counts.by_name["global_count"] >= 9


def test_new_key_frame_on_limits():
    img = cv2.resize(_texture("grass"), (1024, 1024)) / 255.0
    vo = AlignmentVO(AlignmentConfig(max_shift=3))
    news = [vo.step(img[300:556, 300 + k:556 + k]).new_key for k in range(8)]
    assert news[0] and any(news[1:])


def test_bad_input():
    vo = AlignmentVO(height=32, width=32)
    with pytest.raises(InputError, match="shape"):
        vo.step(np.zeros((16, 16)))
    with pytest.raises(InputError, match=">= 0"):
        vo.step(-np.ones((32, 32)))
    with pytest.raises(InputError, match="NaN"):
        vo.step(np.full((32, 32), np.nan))
    with pytest.raises(ConfigError, match="min_strength"):
        AlignmentConfig(min_strength=2.0)
    with pytest.raises(InputError, match="noise level"):
        AlignmentVO(noise_level=5)
    with pytest.raises(InputError, match="differ in shape"):
        align_pair(np.zeros((8, 8)), np.zeros((9, 9)))


@pytest.mark.parametrize(("r", "s"), [(7, 0), (-4, 3), (0, -5), (12, -9)])
def test_fused_warp_equals_program_warp(r, s):
    """Large rotations and scales: the cached remap table equals the masked-shift program."""
    from focalnav.ppa.kernels.alignment import _MAP_CACHE, _Fused, _Program

    rng = np.random.default_rng(abs(r * 100 + s))
    edges_img = rng.uniform(size=(48, 40)) < 0.3
    results = []
    for cls in (_Program, _Fused):
        vo = AlignmentVO(AlignmentConfig(rotation_step=1 / 40, scale_step=1 / 40), height=48, width=40)
        vo.ppa.load_digital("R1", edges_img)
        ex = cls(vo.ppa, vo.config) if cls is _Program else cls(vo.ppa, vo.config, _MAP_CACHE)
        ex.begin()
        ex.make_key()
        ex.warp(r, s)
        n = ex.score(2, -1)
        ex.end()
        results.append((n, vo.ppa.peek("R6").copy(), vo.ppa.counts()))
    assert results[0][0] == results[1][0]
    np.testing.assert_array_equal(results[0][1], results[1][1])
    assert results[0][2] == results[1][2]


def test_peak_offset_against_numpy_fits():
    """The parabola's vertex equals numpy's quadratic fit through the 3 samples; the V's apex
    equals the intersection of the two lines of equal and opposite slope (closed form)."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        true = rng.uniform(-0.5, 0.5)
        xs = np.array([-1.0, 0.0, 1.0])
        par = 100 - 7 * (xs - true) ** 2
        a, b, _c = np.polyfit(xs, par, 2)
        assert peak_offset(*par, "parabola") == pytest.approx(-b / (2 * a), abs=1e-9)
        vee = 100 - 9 * np.abs(xs - true)
        assert peak_offset(*vee, "triangle") == pytest.approx(true, abs=1e-9)
    assert peak_offset(3, 2, 1) == 0.0  # the centre is no maximum: no refinement
    assert peak_offset(5, 5, 5) == 0.0
    assert peak_offset(0, 10, 10) == 0.5


@pytest.mark.parametrize("texture", ["grass", "gravel"])
def test_subpixel_refinement_recovers_fractional_shifts(texture):
    """Sub-pixel shifts (bilinear warps): the refined translation is within 0.3 PE of the
    applied one, the integer one only within 0.5 (on the raw 512 px textures); cross-checked by OpenCV's phase correlation."""
    img = _texture(texture)
    key = _view(img)
    errs = {"triangle": [], "none": []}
    for dx, dy in ((0.3, -0.2), (-0.4, 0.1), (2.35, 1.7)):
        cur = _view(img, dx, dy)
        (px, py), _ = cv2.phaseCorrelate(key.astype(np.float64), cur.astype(np.float64))
        assert abs(px - dx) < 0.15 and abs(py - dy) < 0.15
        for method in errs:
            st = align_pair(key, cur, config=AlignmentConfig(subpixel=method))
            # content motion u = -(t + refine)
            u = -(np.array([st.tx, st.ty]) + st.refine[:2])
            errs[method].append(np.abs(u - [dx, dy]).max())
    assert max(errs["triangle"]) < 0.3
    assert np.mean(errs["triangle"]) < 0.6 * np.mean(errs["none"])


def test_shift_search_start_hook():
    """The public hook moves the next search's start; before the first key-frame it does nothing."""
    img = _texture("grass")
    vo = AlignmentVO()
    vo.shift_search_start(5, 5)
    assert not vo.has_key
    vo.step(_view(img) / 255.0)
    assert vo.has_key
    vo.shift_search_start(-3, 0)  # content moving +3 px east
    st = vo.step(_view(img, 3.0, 0.0) / 255.0)
    # measured from the shifted start: the search did not need to move, the prediction was right
    assert st.tx == -3 and abs(st.motion_px[0]) < 0.5
