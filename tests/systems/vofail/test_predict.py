"""VO-failure predictions on a user's image: the patch grid, grey conversion, p(good) per patch,
the overlay drawing and model loading (focalnav.systems.vofail.predict)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.core.errors import ConfigError, FocalnavError, InputError
from focalnav.systems.vofail.predict import (
    GOOD_RGB,
    POOR_RGB,
    PatchGrid,
    PatchPredictions,
    as_grey,
    cut_grid,
    draw_overlay,
    grid_boxes,
    load_model,
    predict_patches,
    write_overlay,
)

PATCH_HW = (8, 24)


def _half_image(h: int = 48, w: int = 108, split: int = 48, seed: int = 7) -> np.ndarray:
    """(h, w) uint8: columns < split textured, the rest flat."""
    img = np.full((h, w), 200.0)
    img[:, :split] = 128 + np.random.default_rng(seed).normal(0, 40, (h, split))
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def model(tiny_vofail_cnn):
    return tiny_vofail_cnn


def _coverage(boxes: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    count = np.zeros(hw, int)
    for r0, c0, r1, c1 in boxes:
        count[r0:r1, c0:c1] += 1
    return count


@pytest.mark.parametrize("hw, stride, scale", [
    ((48, 100), (0, 0), 1.0), ((48, 96), (0, 0), 1.0), ((50, 101), (3, 10), 1.0), ((8, 24), (0, 0), 1.0),
    ((240, 320), (0, 0), 0.5), ((61, 77), (5, 0), 2.0)])
def test_grid_tiles_and_covers_the_image(hw, stride, scale) -> None:
    g = PatchGrid(*stride, scale=scale)
    boxes, (nr, nc) = grid_boxes(hw, PATCH_HW, g)
    fh, fw = round(PATCH_HW[0] / scale), round(PATCH_HW[1] / scale)
    sh, sw = stride[0] or fh, stride[1] or fw
    assert g.footprint(PATCH_HW) == (fh, fw) and g.stride(PATCH_HW) == (sh, sw)
    assert boxes.shape == (nr * nc, 4) and boxes.dtype == np.int64
    assert (boxes[:, 2] - boxes[:, 0] == fh).all() and (boxes[:, 3] - boxes[:, 1] == fw).all()
    assert boxes[:, :2].min() == 0 and boxes[:, 2].max() == hw[0] and boxes[:, 3].max() == hw[1]
    covered = _coverage(boxes, hw) >= 1
    assert covered.all() == (sh <= fh and sw <= fw)  # every pixel in some patch unless the stride skips
    grid = boxes.reshape(nr, nc, 4)
    # row-major; tops at multiples of the stride, except a last row flush with the bottom edge
    rows, cols = grid[:, 0, 0], grid[0, :, 1]
    assert (grid[:, :, 0] == rows[:, None]).all() and (grid[:, :, 1] == cols[None, :]).all()
    expect_rows = list(range(0, hw[0] - fh + 1, sh))
    if expect_rows[-1] + fh < hw[0]:
        expect_rows.append(hw[0] - fh)
    expect_cols = list(range(0, hw[1] - fw + 1, sw))
    if expect_cols[-1] + fw < hw[1]:
        expect_cols.append(hw[1] - fw)
    assert rows.tolist() == expect_rows and cols.tolist() == expect_cols


def test_grid_refuses_small_images_and_bad_settings() -> None:
    with pytest.raises(InputError, match="7 x 100 px is smaller than one patch of 8 x 24"):
        grid_boxes((7, 100), PATCH_HW)
    with pytest.raises(InputError, match="16 x 48 px"):
        grid_boxes((12, 100), PATCH_HW, PatchGrid(scale=0.5))
    with pytest.raises(ConfigError, match="stride_h"):
        PatchGrid(stride_h=-1)
    with pytest.raises(ConfigError, match="scale"):
        PatchGrid(scale=0.0)


def test_as_grey_matches_bt601_and_refuses_bad_images() -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (5, 6, 3)).astype(np.uint8)
    ref = 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]
    np.testing.assert_allclose(as_grey(rgb), ref, atol=1e-4)
    np.testing.assert_allclose(as_grey(np.dstack([rgb, np.zeros((5, 6), np.uint8)])), ref, atol=1e-4)
    np.testing.assert_allclose(as_grey(rgb.astype(np.uint16) * 257), ref, atol=1e-3)
    np.testing.assert_array_equal(as_grey(rgb[..., 0]), rgb[..., 0].astype(np.float32))
    for bad, match in ((np.zeros((4, 4, 2)), "shape"), (np.full((4, 4), np.nan), "NaN"),
                       (np.full((4, 4), 300.0), "0..255"), (np.zeros((4, 4), bool), "dtype"),
                       (np.zeros((0, 4)), "empty"), (np.array([["a"]]), "dtype")):
        with pytest.raises(InputError, match=match):
            as_grey(bad)


def test_predictions_follow_texture_and_equal_direct_cuts(model) -> None:
    img = _half_image()
    pred = predict_patches(img, model)
    assert isinstance(pred, PatchPredictions) and pred.grid_hw == (6, 5) and len(pred) == 30
    assert pred.image_hw == (48, 108) and pred.patch_hw == PATCH_HW == pred.footprint_hw == pred.stride_hw
    # independent cut: plain slices of the image through the model
    direct = model.predict_proba(np.stack([img[r0:r1, c0:c1] for r0, c0, r1, c1 in pred.boxes]))
    np.testing.assert_allclose(pred.p_good, direct, rtol=0, atol=1e-6)
    left = pred.boxes[:, 3] <= 48  # in the textured part (cols 0-23, 24-47)
    right = pred.boxes[:, 1] >= 48  # in the flat part (48-71, 72-95, 84-107 flush with the edge)
    assert left.sum() == 12 and right.sum() == 18
    assert pred.p_good[left].min() > 0.8 and pred.p_good[right].max() < 0.2
    assert pred.labels == tuple("good" if g else "poor" for g in left)
    np.testing.assert_array_equal(pred.p_grid()[:, :2] > 0.5, True)
    # a threshold above every p marks all poor; an RGB copy gives the same predictions
    assert not predict_patches(img, model, threshold=0.999).good.any()
    np.testing.assert_allclose(predict_patches(np.dstack([img] * 3), model).p_good, pred.p_good, atol=1e-5)
    with pytest.raises(InputError, match=r"left\.png: image of 4 x 108 px is smaller"):
        predict_patches(img[:4], model, what="left.png")
    with pytest.raises(InputError, match="threshold"):
        predict_patches(img, model, threshold=1.0)


def test_scale_resizes_footprints_by_area(model) -> None:
    img = _half_image(96, 216, 96)
    g = PatchGrid(scale=0.5)
    boxes, grid_hw = grid_boxes(img.shape, PATCH_HW, g)
    assert grid_hw == (6, 5)
    patches = cut_grid(img, boxes, PATCH_HW)
    # independent: shrinking 2x by area is the mean of 2 x 2 blocks
    for (r0, c0, r1, c1), p in zip(boxes, patches, strict=True):
        ref = img[r0:r1, c0:c1].astype(float).reshape(8, 2, 24, 2).mean(axis=(1, 3))
        np.testing.assert_allclose(p, ref, atol=1e-3)
    pred = predict_patches(img, model, g)
    assert pred.footprint_hw == (16, 48) and pred.patch_hw == PATCH_HW
    left = pred.boxes[:, 3] <= 96
    assert pred.p_good[left].min() > 0.5 > pred.p_good[pred.boxes[:, 1] >= 96].max()


def test_overlay_colours_patches_and_writes_png(model, tmp_path: Path) -> None:
    img = _half_image()
    pred = predict_patches(img, model)
    over = draw_overlay(img, pred)
    assert over.shape == (48, 108, 3) and over.dtype == np.uint8
    # interior pixel of a patch: (1 - alpha) grey + alpha colour(p)
    r, c, i = 3, 5, 0
    p = pred.p_good[i]
    colour = (1 - p) * np.array(POOR_RGB) + p * np.array(GOOD_RGB)
    np.testing.assert_allclose(over[r, c], 0.55 * float(img[r, c]) + 0.45 * colour, atol=1)
    lg = over[:, :48].astype(int)
    rg = over[:, 52:].astype(int)
    assert (lg[..., 1] > lg[..., 0]).mean() > 0.9 and (rg[..., 0] > rg[..., 1]).mean() > 0.9
    path = write_overlay(tmp_path / "o.png", img, pred)
    with Image.open(path) as im:
        assert im.size == (108, 48) and im.mode == "RGB"
        np.testing.assert_array_equal(np.asarray(im), over)
    with pytest.raises(InputError, match="not the predicted one"):
        draw_overlay(img[:40], pred)
    # overlapping patches: colour is the mean p of the patches covering the pixel, no outlines
    dense = predict_patches(img, model, PatchGrid(4, 12))
    total = np.zeros(img.shape)
    count = np.zeros(img.shape)
    for (r0, c0, r1, c1), q in zip(dense.boxes, dense.p_good, strict=True):
        total[r0:r1, c0:c1] += q
        count[r0:r1, c0:c1] += 1
    q = total / count
    ref = 0.55 * img[..., None] + 0.45 * ((1 - q)[..., None] * np.array(POOR_RGB) + q[..., None] * np.array(GOOD_RGB))
    np.testing.assert_allclose(draw_overlay(img, dense), ref, atol=1)


def test_load_model_round_trip_and_clear_errors(model, tmp_path: Path, monkeypatch) -> None:
    path = model.save(tmp_path / "m.npz")
    again = load_model(path)
    assert again.patch_shape == PATCH_HW
    img = _half_image()
    np.testing.assert_array_equal(predict_patches(img, again).p_good, predict_patches(img, model).p_good)
    junk = tmp_path / "model.safetensors"
    junk.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    with pytest.raises(InputError, match=r"model\.safetensors is not an NPZ archive"):
        load_model(junk)
    with pytest.raises(InputError, match="is a folder"):
        load_model(tmp_path)
    with pytest.raises(InputError, match="does not exist"):
        load_model(tmp_path / "none.npz")
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(InputError, match="not a focalnav VO-failure CNN"):
        load_model(other)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(InputError, match=r"cut\.npz"):
        load_model(cut)
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ImportError
    with pytest.raises(FocalnavError, match=r"focalnav\[torch\]"):
        load_model(path)


def test_float_unit_range_refused_but_mask_and_rgb_accepted() -> None:
    rng = np.random.default_rng(1)
    unit = rng.random((20, 30))
    with pytest.raises(InputError, match=r"0\.\.1.*multiply by 255"):
        as_grey(unit)
    mask = (unit > 0.5).astype(np.float32)  # a 0/1 image decoded from a PNG is grey levels 0 and 1
    np.testing.assert_array_equal(as_grey(mask), mask)
    np.testing.assert_array_equal(as_grey(unit * 255), (unit * 255).astype(np.float32))
    rgb = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    # RGB -> BT.601 luma, against skimage's rgb2gray-free formula done independently in float64
    expect = (0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]).astype(np.float32)
    np.testing.assert_allclose(as_grey(rgb), expect, atol=1e-3)
    np.testing.assert_allclose(as_grey(np.dstack([rgb, np.full((20, 30), 255, np.uint8)])), expect, atol=1e-3)


def test_warnings_on_inputs_unlike_the_training_data(model, vofail_patches) -> None:
    from focalnav.learn.vofail_cnn import ModelInfo, summarise_patches
    from focalnav.systems.vofail.predict import input_warnings, model_warnings

    x, _ = vofail_patches(160, 0)
    full = model.with_info(ModelInfo(profile="full", data_summary=summarise_patches(x)))
    assert model_warnings(full) == ()
    assert "SMOKE MODEL" in model_warnings(model.with_info(ModelInfo(profile="quick",
                                                                     data_summary=summarise_patches(x))))[0]
    assert "does not record" in model_warnings(model)[0]
    assert input_warnings(x[:20], full) == ()  # training-like patches
    flat = np.full((48, 96), 128, np.uint8)
    w = predict_patches(flat, full, what="flat.png").warnings
    assert w and all(s.startswith("flat.png:") for s in w) and any("grad_rms outside" in s for s in w)
    bright = np.clip(flat.astype(float) + 120 + np.random.default_rng(0).normal(0, 30, flat.shape), 0, 255)
    assert any(" mean outside" in s for s in predict_patches(bright, full).warnings)
    assert predict_patches(flat, model).warnings == ()  # no summary: nothing to compare with
