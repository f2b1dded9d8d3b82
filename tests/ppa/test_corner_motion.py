"""Static vs dynamic corners: fused vs program (registers, counts), vs the numpy/scipy
reference, a static scene under a pure image shift, a moving blob, dilation semantics,
per-chip shifts in a batch, kept registers and bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.ppa import PPA, ChipConfig
from focalnav.ppa.kernels.corner_motion import corner_motion, corner_motion_reference, shift_plan
from focalnav.ppa.kernels.egomotion import EgomotionConfig, egomotion
from focalnav.ppa.kernels.erosion import grid_windows
from focalnav.ppa.kernels.windows import window_counts

from .conftest import real_image

SHAPE = (48, 100)


def _masks(seed: int, batch=None, density=0.03):
    rng = np.random.default_rng(seed)
    shape = SHAPE if batch is None else (batch, *SHAPE)
    return rng.random(shape) < density, rng.random(shape) < density


def _run(fused, cur, prev, shift, batch=None, **kw):
    ppa = PPA(ChipConfig(*SHAPE), batch=batch, fused=fused)
    ppa.load_digital("R12", cur)
    ppa.load_digital("R0", prev)
    ppa.load_digital("R7", cur ^ prev)  # the temporaries hold junk before
    ppa.load_digital("R6", ~cur)
    ppa.load_analog("A", np.ones(ppa.shape))
    corner_motion(ppa, shift, **kw)
    np.testing.assert_array_equal(ppa.peek("R12"), cur)  # read only
    np.testing.assert_array_equal(ppa.peek("R0"), prev)
    return ppa


SHIFTS = [(0, 0), (3, 0), (-2, 0), (0, 4), (0, -1), (2, -3), (-4, 2), (99, 0), (0, -47)]


@pytest.mark.parametrize("steps", [0, 1, 2])
@pytest.mark.parametrize("shift", SHIFTS)
def test_fused_equals_program_and_reference(shift, steps: int) -> None:
    cur, prev = _masks(hash((shift, steps)) % 1000)
    fast, slow = (_run(f, cur, prev, shift, dilate_steps=steps) for f in (True, False))
    for reg in ("R6", "R7", "R8", "R9", "A", "FLAG"):
        np.testing.assert_array_equal(fast.peek(reg), slow.peek(reg), err_msg=reg)
    assert fast.counts() == slow.counts()
    static, dynamic = corner_motion_reference(cur, prev, shift, dilate_steps=steps)
    np.testing.assert_array_equal(fast.peek("R9"), static)
    np.testing.assert_array_equal(fast.peek("R8"), dynamic)
    assert not (static & dynamic).any() and ((static | dynamic) == cur).all()
    n_steps = abs(shift[0]) + abs(shift[1])
    want = {"dnews": n_steps + steps, "digital": steps + 2}
    assert fast.counts().by_name == {k: v for k, v in want.items() if v}
    if n_steps == 0 and steps == 0:  # nothing to shift: the temporaries are not written
        np.testing.assert_array_equal(fast.peek("R7"), cur ^ prev)


def test_batch_with_per_chip_shifts() -> None:
    cur, prev = _masks(7, batch=3)
    shifts = np.array([[2, -1], [-3, 0], [0, 0]])
    fast, slow = (_run(f, cur, prev, shifts, batch=3) for f in (True, False))
    for reg in ("R6", "R7", "R8", "R9"):
        np.testing.assert_array_equal(fast.peek(reg), slow.peek(reg), err_msg=reg)
    assert fast.counts() == slow.counts()
    # the union stream: 2 west, 3 east, 1 south steps, then one dilation step
    assert fast.counts().by_name["dnews"] == 2 + 3 + 1 + 1
    for b in range(3):
        static, dynamic = corner_motion_reference(cur[b], prev[b], shifts[b])
        np.testing.assert_array_equal(fast.peek("R9")[b], static)
        np.testing.assert_array_equal(fast.peek("R8")[b], dynamic)
    # one shift for all chips broadcasts
    one = _run(True, cur, prev, (1, 1), batch=3)
    for b in range(3):
        np.testing.assert_array_equal(one.peek("R9")[b], corner_motion_reference(cur[b], prev[b], (1, 1))[0])


def test_shift_plan() -> None:
    plan = shift_plan(np.array([[2, -1], [-1, 0]]))
    assert [d for d, _ in plan] == ["west", "west", "east", "south"]
    assert [t.tolist() for _, t in plan] == [[True, False], [True, False], [False, True], [True, False]]


@pytest.mark.parametrize("steps", [0, 1, 2])
@pytest.mark.parametrize("fused", [True, False])
def test_dilation_semantics(fused: bool, steps: int) -> None:
    """A previous corner at p, shifted by (dx, dy), masks exactly the current corners within
    L1 distance dilate_steps of p + (dy, dx)."""
    prev = np.zeros(SHAPE, bool)
    prev[20, 40] = True
    r, c = np.mgrid[:SHAPE[0], :SHAPE[1]]
    cur = np.ones(SHAPE, bool)
    ppa = _run(fused, cur, prev, (3, -2), dilate_steps=steps)
    want = np.abs(r - 18) + np.abs(c - 43) <= steps
    np.testing.assert_array_equal(ppa.peek("R9"), want)
    np.testing.assert_array_equal(ppa.peek("R8"), ~want)


@pytest.mark.parametrize("fused", [True, False])
def test_shift_boundary_is_zero(fused: bool) -> None:
    prev = np.zeros(SHAPE, bool)
    prev[:, -1] = True  # the last column moves out of the array
    prev[0, :] = True  # the first row too
    cur = np.ones(SHAPE, bool)
    ppa = _run(fused, cur, prev, (1, -1), dilate_steps=0)
    assert not ppa.peek("R9").any()


def _fast_corners(img: np.ndarray, threshold: int = 20) -> np.ndarray:
    det = cv2.FastFeatureDetector_create(threshold, True, cv2.FAST_FEATURE_DETECTOR_TYPE_9_16)
    out = np.zeros(img.shape, bool)
    for kp in det.detect(img.astype(np.uint8)):
        out[round(kp.pt[1]), round(kp.pt[0])] = True
    return out


def _scene_chip(prev_img, cur_img, shape, fused=True):
    ppa = PPA(ChipConfig(*shape), fused=fused)
    ppa.capture(prev_img / np.float32(255))
    ppa.mov("D", "PIX")
    ppa.capture(cur_img / np.float32(255))
    ppa.mov("A", "PIX")
    ppa.load_digital("R0", _fast_corners(prev_img))
    ppa.load_digital("R12", _fast_corners(cur_img))
    return ppa


@pytest.mark.parametrize("name", ["camera", "brick", "gravel"])
@pytest.mark.parametrize("fused", [True, False])
def test_static_scene_under_pure_shift(name: str, fused: bool) -> None:
    """Ego-rotation alone (a pure image shift, compensated by the egomotion): almost all
    corners are static."""
    h, w = 96, 128
    big = real_image(name, (h + 8, w + 8))
    prev_img = big[4:4 + h, 4:4 + w]
    cur_img = big[3:3 + h, 7:7 + w]  # content moved 1 row down and 3 columns left
    ppa = _scene_chip(prev_img, cur_img, (h, w), fused)
    shift = egomotion(ppa, EgomotionConfig())
    assert shift.tolist() == [-3, 1]
    corner_motion(ppa, shift)
    wins = grid_windows(h, w, 2, 5)
    static = window_counts(ppa, "R9", wins)
    dynamic = window_counts(ppa, "R8", wins)
    total = ppa.peek("R12").sum()
    assert total > 50
    assert static.sum() + dynamic.sum() == total
    assert dynamic.sum() <= 0.05 * total  # only corners near the edges (new content)
    # without compensation the same scene gives mostly dynamic corners
    corner_motion(ppa, (0, 0))
    assert ppa.peek("R8").sum() > 0.5 * total


def test_moving_blob_gives_dynamic_corners() -> None:
    """A textured blob moving over a static textured background: its corners are dynamic, the
    background's static."""
    h, w = 96, 128
    background = real_image("camera", (h, w))
    rr, cc = np.indices((40, 30))
    blob = np.where((rr // 6 + cc // 6) % 2 == 0, 255.0, 0.0).astype(np.float32)  # a checkerboard
    prev_img = background.copy()
    cur_img = background.copy()
    prev_img[30:70, 20:50] = blob
    cur_img[30:70, 28:58] = blob  # the blob moved 8 columns east; the camera did not move
    ppa = _scene_chip(prev_img, cur_img, (h, w))
    shift = egomotion(ppa)
    assert shift.tolist() == [0, 0]
    corner_motion(ppa, shift)
    dynamic = ppa.peek("R8")
    static = ppa.peek("R9")
    in_blob = np.zeros((h, w), bool)
    in_blob[28:72, 26:60] = True
    assert dynamic[in_blob].sum() > 10
    assert dynamic[in_blob].sum() >= 0.8 * (dynamic.sum())
    assert static[~in_blob].sum() >= 0.9 * ppa.peek("R12")[~in_blob].sum()


@pytest.mark.parametrize("fused", [True, False])
def test_bad_input(fused: bool) -> None:
    ppa = PPA(ChipConfig(*SHAPE), fused=fused)
    with pytest.raises(InputError, match="shape"):
        corner_motion(ppa, (1, 2, 3))
    with pytest.raises(InputError, match="integers"):
        corner_motion(ppa, (0.5, 1))
    with pytest.raises(InputError, match="out of"):
        corner_motion(ppa, (100, 0))
    with pytest.raises(InputError, match="distinct"):
        corner_motion(ppa, (1, 0), static_dst="R12")
    with pytest.raises(InputError, match="distinct"):
        corner_motion(ppa, (1, 0), tmp=("R8", "R6"))
    with pytest.raises(InputError, match="R0-R12"):
        corner_motion(ppa, (1, 0), tmp=("FLAG", "R6"))
    with pytest.raises(InputError, match="dilate_steps"):
        corner_motion(ppa, (1, 0), dilate_steps=-1)
    assert ppa.counts().total == 0
    batch = PPA(ChipConfig(*SHAPE), batch=2, fused=fused)
    with pytest.raises(InputError, match=r"\(2, 2\)"):
        corner_motion(batch, np.zeros((3, 2), int))
    corner_motion(batch, np.array([[1.0, 0.0], [0.0, -2.0]]))  # integral floats are fine
