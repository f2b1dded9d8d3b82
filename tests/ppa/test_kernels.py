"""Kernels vs their independent references, fused vs instruction-by-instruction (identical
outputs and counts), concentric-ring targets, run_kernel and noise levels."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from focalnav.ppa import PPA, ChipConfig
from focalnav.ppa.kernels import (
    EdgesConfig,
    ErosionConfig,
    FloodInvertConfig,
    edges,
    edges_reference,
    erosion_steps,
    erosion_steps_reference,
    flood_invert,
    flood_invert_reference,
    get_kernel,
    grid_windows,
    list_kernels,
    run_kernel,
    targets_by_ring_count,
)

from .conftest import synthetic_image

SHAPE = (48, 100)


def _image(kind: str, shape=SHAPE, seed: int = 0) -> np.ndarray:
    return synthetic_image(kind, shape, seed)


IMAGE_KINDS = ("random", "blocks", "empty", "full", "one", "camera", "brick", "grass", "gravel")


def _capture(ppa: PPA, img: np.ndarray, dst: str) -> np.ndarray:
    ppa.capture(img / np.float32(255))
    ppa.mov(dst, "PIX")
    return ppa.peek(dst)


def _both(fn):
    """Run ``fn(ppa)`` on a fused and a micro-op chip; return both results and chips."""
    out = []
    for fused in (True, False):
        ppa = PPA(ChipConfig(*SHAPE), fused=fused)
        out.append((fn(ppa), ppa))
    return out


# ---------------------------------------------------------------- edges
@pytest.mark.parametrize("config", [EdgesConfig(), EdgesConfig(threshold=5, remove_isolated=False),
                                    EdgesConfig(threshold=40, clear_border=False),
                                    EdgesConfig(threshold=-3, remove_isolated=False, clear_border=False)],
                         ids=["default", "t5-keep", "t40-border", "neg"])
@pytest.mark.parametrize("kind", IMAGE_KINDS)
def test_edges(kind: str, config: EdgesConfig) -> None:
    img = _image(kind)

    def run(ppa: PPA):
        a = _capture(ppa, img, "A")
        edges(ppa, config, src="A", dst="R1")
        return a, ppa.peek("R1")

    (a_f, e_f), fast = _both(run)[0]
    (_, e_s), slow = _both(run)[1]
    np.testing.assert_array_equal(e_f, edges_reference(a_f, config))
    np.testing.assert_array_equal(e_f, e_s)
    for r in ("A", "B", "C", "D", "R1", "R2", "R3", "FLAG"):
        np.testing.assert_array_equal(fast.peek(r), slow.peek(r), err_msg=r)
    assert fast.counts() == slow.counts()
    if kind in ("camera", "brick", "blocks") and config.threshold > 0:
        assert 0 < e_f.sum() < e_f.size
    if config.threshold < 0 and not config.clear_border:
        assert e_f.all()


@pytest.mark.parametrize("boundary", [0.0, 50.0])
def test_edges_with_analog_boundary(boundary: float) -> None:
    img = _image("camera")
    cfg = EdgesConfig(clear_border=False)
    res = []
    for fused in (True, False):
        ppa = PPA(ChipConfig(*SHAPE, analog_boundary=boundary), fused=fused)
        a = _capture(ppa, img, "A")
        edges(ppa, cfg)
        res.append(ppa.peek("R1"))
    np.testing.assert_array_equal(res[0], edges_reference(a, cfg, boundary=boundary))
    np.testing.assert_array_equal(res[0], res[1])


def test_edges_batch_matches_single() -> None:
    imgs = np.stack([_image(k) for k in ("camera", "grass", "one")])
    ppa = PPA(ChipConfig(*SHAPE), batch=3)
    ppa.capture(imgs / 255)
    ppa.mov("A", "PIX")
    edges(ppa)
    out = ppa.peek("R1")
    for b in range(3):
        np.testing.assert_array_equal(out[b], edges_reference(ppa.peek("A")[b]))


# ---------------------------------------------------------------- erosion steps
def _pair(kind: str, seed: int = 0):
    prev = _image("camera" if kind in ("real", "real-shift") else "random", SHAPE, seed)
    if kind == "real-shift":
        cur = np.roll(prev, 3, axis=1)
    elif kind == "real":
        cur = _image("gravel")
    elif kind == "random":
        cur = _image("random", SHAPE, seed + 1)
    elif kind == "empty":
        cur = prev.copy()
    elif kind == "full":
        prev, cur = np.zeros(SHAPE, np.float32), np.full(SHAPE, 255, np.float32)
    elif kind == "one":
        prev = np.zeros(SHAPE, np.float32)
        cur = prev.copy()
        cur[20, 70] = 255
    else:
        raise AssertionError(kind)
    return cur, prev


@pytest.mark.parametrize("grid", [(1, 1), (2, 5), (3, 4)])
@pytest.mark.parametrize("kind", ["random", "real", "real-shift", "empty", "full", "one"])
def test_erosion_steps(kind: str, grid) -> None:
    cur, prev = _pair(kind)
    cfg = ErosionConfig(threshold=10, grid_rows=grid[0], grid_cols=grid[1])

    def run(ppa: PPA):
        b = _capture(ppa, prev, "B")
        a = _capture(ppa, cur, "A")
        return erosion_steps(ppa, cfg, current="A", previous="B"), a, b

    (s_f, a, b), fast = _both(run)[0]
    (s_s, _, _), slow = _both(run)[1]
    assert s_f.shape == grid and s_f.dtype == np.int64
    np.testing.assert_array_equal(s_f, erosion_steps_reference(a, b, cfg))
    np.testing.assert_array_equal(s_f, s_s)
    for r in ("R5", "R6", "R7", "R8", "C", "FLAG"):
        np.testing.assert_array_equal(fast.peek(r), slow.peek(r), err_msg=r)
    assert fast.counts() == slow.counts()
    if kind == "empty":
        assert not s_f.any()
    if kind == "one":
        assert s_f.sum() == 1 and s_f.max() == 1


@pytest.mark.parametrize("k", [1, 2, 5, 9])
@pytest.mark.parametrize("fused", [True, False])
def test_erosion_full_window_takes_k_steps(k: int, fused: bool) -> None:
    prev = np.zeros(SHAPE, np.float32)
    cur = prev.copy()
    cur[10:10 + k, 30:30 + k] = 255
    cur[40, 80] = 255  # a single pixel in the other window: one step
    ppa = PPA(ChipConfig(*SHAPE), fused=fused)
    _capture(ppa, prev, "B")
    _capture(ppa, cur, "A")
    steps = erosion_steps(ppa, ErosionConfig(grid_rows=1, grid_cols=2))
    assert steps.tolist() == [[k, 1]]


def test_erosion_steps_batch() -> None:
    pairs = [_pair(k) for k in ("real-shift", "full", "one")]
    cfg = ErosionConfig(grid_rows=2, grid_cols=5)
    out = {}
    for fused in (True, False):
        ppa = PPA(ChipConfig(*SHAPE), batch=3, fused=fused)
        ppa.capture(np.stack([p for _, p in pairs]) / 255)
        ppa.mov("B", "PIX")
        ppa.capture(np.stack([c for c, _ in pairs]) / 255)
        ppa.mov("A", "PIX")
        out[fused] = (erosion_steps(ppa, cfg), ppa.counts(), ppa.peek("A"), ppa.peek("B"),
                      [ppa.peek(r) for r in ("R5", "R6", "R7", "R8")])
    steps, counts, a, b, regs = out[True]
    assert steps.shape == (3, 2, 5)
    # in the last window the chips' loops end at different steps (1, 20, 0): the fused path's
    # final R_c/R_d of a chip whose window emptied sooner must be the lock-step program's
    assert steps[:, -1, -1].tolist() == [1, 20, 0]
    for i in range(3):
        np.testing.assert_array_equal(steps[i], erosion_steps_reference(a[i], b[i], cfg))
    np.testing.assert_array_equal(steps, out[False][0])
    assert counts == out[False][1]
    for r, got, want in zip(("R5", "R6", "R7", "R8"), regs, out[False][4], strict=True):
        np.testing.assert_array_equal(got, want, err_msg=r)


def test_grid_windows_cover_the_array() -> None:
    cover = np.zeros((50, 101), int)
    for r0, c0, r1, c1 in grid_windows(50, 101, 2, 5):
        cover[r0:r1 + 1, c0:c1 + 1] += 1
    assert np.all(cover == 1)
    assert grid_windows(4, 4, 1, 1) == [(0, 0, 3, 3)]


# ---------------------------------------------------------------- flood invert
YY, XX = np.mgrid[:SHAPE[0], :SHAPE[1]]


def _target(cy: int, cx: int, radii) -> np.ndarray:
    """Concentric rings: white where an odd number of the radii exceed the distance."""
    d = np.hypot(YY - cy, XX - cx)
    return (sum((d < r).astype(int) for r in radii) % 2) == 1


def _flood_run(white: np.ndarray, cfg: FloodInvertConfig, fused: bool, batch=None):
    ppa = PPA(ChipConfig(*SHAPE), batch=batch, fused=fused)
    ppa.capture(white.astype(np.float32))
    ppa.mov("A", "PIX")
    return flood_invert(ppa, cfg), ppa


@pytest.mark.parametrize("ops", range(7))
@pytest.mark.parametrize("kind", ["rings", "random", "camera", "gravel", "empty", "full", "one"])
def test_flood_invert_matches_reference(kind: str, ops: int) -> None:
    if kind == "rings":
        white = _target(20, 30, [18, 14, 10, 6]) | _target(24, 78, [15, 11, 7, 3, 1.5])
    elif kind == "random":
        white = np.random.default_rng(ops).random(SHAPE) < 0.55
    elif kind in ("camera", "gravel"):
        white = _image(kind) > 128
    else:
        white = _image(kind) > 128
    cfg = FloodInvertConfig(threshold=64, operations=ops)
    (mask, bbox, vanish), fast = _flood_run(white, cfg, True)
    (mask2, bbox2, _), slow = _flood_run(white, cfg, False)
    expected = flood_invert_reference(white, ops)
    np.testing.assert_array_equal(mask, expected)
    np.testing.assert_array_equal(mask, mask2)
    assert bbox == bbox2
    rc = np.argwhere(expected)
    assert bbox == (None if rc.size == 0 else (*rc.min(0).tolist(), *rc.max(0).tolist()))
    assert not vanish.any()
    assert fast.counts() == slow.counts()
    assert fast.counts().by_name.get("flood", 0) == ops
    for r in ("R1", "R2", "R3", "A"):
        np.testing.assert_array_equal(fast.peek(r), slow.peek(r))
    if kind == "full" and ops % 2 == 1:
        assert not mask.any()
    if kind == "one" and ops >= 1:
        assert not mask.any()


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("ops", range(6))
def test_ring_target_survives_and_bbox(ops: int, fused: bool) -> None:
    radii = [20, 16, 12, 8, 4]  # 5 boundaries: survives 0..4 operations
    white = _target(24, 50, radii)
    (mask, bbox, _), _ = _flood_run(white, FloodInvertConfig(operations=ops), fused)
    np.testing.assert_array_equal(mask, flood_invert_reference(white, ops))
    if ops < len(radii):
        # what is left is the white part of the disk of radius radii[ops]
        disk = np.hypot(YY - 24, XX - 50) < radii[ops]
        np.testing.assert_array_equal(mask, white & disk if ops % 2 == 0 else ~white & disk)
        rc = np.argwhere(disk)
        assert bbox == (*rc.min(0).tolist(), *rc.max(0).tolist())
    else:
        assert not mask.any() and bbox is None


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("ops", [0, 1, 2])
def test_targets_by_ring_count(ops: int, fused: bool) -> None:
    small = _target(20, 22, [12, 8, 4])            # 3 boundaries
    big = _target(24, 72, [20, 16, 12, 8, 4])       # 5 boundaries
    white = small | big
    cfg = FloodInvertConfig(operations=ops, extra_operations=8)
    (mask, _, vanish), ppa = _flood_run(white, cfg, fused)
    (_, _, vanish2), ppa2 = _flood_run(white, cfg, not fused)
    np.testing.assert_array_equal(vanish, vanish2)
    assert ppa.counts() == ppa2.counts()
    np.testing.assert_array_equal(mask, flood_invert_reference(white, ops))
    targets = targets_by_ring_count(mask, vanish)
    box_small = (*np.argwhere(np.hypot(YY - 20, XX - 22) < [12, 8, 4][ops]).min(0).tolist(),
                 *np.argwhere(np.hypot(YY - 20, XX - 22) < [12, 8, 4][ops]).max(0).tolist())
    disk_big = np.hypot(YY - 24, XX - 72) < [20, 16, 12, 8, 4][ops]
    box_big = (*np.argwhere(disk_big).min(0).tolist(), *np.argwhere(disk_big).max(0).tolist())
    assert targets == [(box_small, 3), (box_big, 5)]
    assert vanish.dtype == np.int16
    # per PE: the operation after which it is no longer inside what is left
    assert set(np.unique(vanish[mask]).tolist()) <= set(range(ops + 1, 6))
    assert not vanish[~ndimage.binary_fill_holes(mask)].any()


def test_targets_survivor_reported_last() -> None:
    white = _target(20, 22, [12, 8, 4]) | _target(24, 72, [20, 16, 12, 8, 4])
    (mask, _, vanish), _ = _flood_run(white, FloodInvertConfig(operations=1, extra_operations=2), True)
    targets = targets_by_ring_count(mask, vanish)
    assert [op for _, op in targets] == [3, -1]  # the 5-ring target outlives the 3 operations


def test_flood_invert_batch() -> None:
    whites = np.stack([_target(20, 30, [18, 12, 6]), np.zeros(SHAPE, bool), _image("camera") > 100])
    (mask, bbox, _), _ = _flood_run(whites, FloodInvertConfig(operations=2), True, batch=3)
    for b in range(3):
        np.testing.assert_array_equal(mask[b], flood_invert_reference(whites[b], 2))
    assert isinstance(bbox, list) and bbox[1] is None


# ---------------------------------------------------------------- registry and run_kernel
def test_registry() -> None:
    names = [k.name for k in list_kernels()]
    assert names == sorted(names) == ["bandpass", "edges", "egomotion", "erosion-steps", "fast16",
                                      "flood-invert"]
    spec = get_kernel("erosion-steps")
    assert spec.n_frames == 2
    assert [p[0] for p in spec.parameters()] == ["threshold", "grid_rows", "grid_cols"]


@pytest.mark.parametrize("fused", [True, False])
def test_run_kernel_matches_references(fused: bool) -> None:
    img = _image("camera")
    res = run_kernel("edges", img, fused=fused)
    assert set(res.outputs) == {"edges", "image"}
    np.testing.assert_array_equal(res.outputs["edges"], edges_reference(res.outputs["image"]))
    assert res.chip_time_s == res.counts.chip_time_s > 0
    prev, cur = _pair("real-shift")
    res2 = run_kernel("erosion-steps", [prev, cur], params={"grid_rows": "2", "grid_cols": 5}, fused=fused)
    a = np.clip(cur / np.float32(255) * np.float32(127), 0, 127)
    b = np.clip(prev / np.float32(255) * np.float32(127), 0, 127)
    np.testing.assert_array_equal(res2.outputs["steps"], erosion_steps_reference(a, b, res2.config))
    assert res2.config == ErosionConfig(grid_rows=2, grid_cols=5)
    white = _target(24, 50, [20, 14, 8]) .astype(np.float32) * 255
    res3 = run_kernel("flood-invert", [white], params={"operations": 2}, fused=fused)
    np.testing.assert_array_equal(res3.outputs["mask"], flood_invert_reference(white > 128, 2))
    assert res3.outputs["bbox"].dtype == np.int32 and res3.outputs["bbox"].tolist()[0] >= 0
    empty = run_kernel("flood-invert", [np.zeros(SHAPE)], fused=fused)
    assert empty.outputs["bbox"].tolist() == [-1, -1, -1, -1]


def test_run_kernel_fused_and_micro_identical() -> None:
    img = _image("brick")
    for name, frames in (("edges", [img]), ("erosion-steps", [img, np.roll(img, 2, 0)]),
                         ("flood-invert", [img])):
        a = run_kernel(name, frames, fused=True)
        b = run_kernel(name, frames, fused=False)
        assert a.counts == b.counts
        for key in a.outputs:
            np.testing.assert_array_equal(a.outputs[key], b.outputs[key])


@pytest.mark.parametrize("name", ["edges", "erosion-steps", "flood-invert"])
def test_run_kernel_noise_levels_seeded(name: str) -> None:
    spec = get_kernel(name)
    img = _image("grass")
    frames = [img, np.roll(img, 1, 1)][:spec.n_frames]
    params = {"threshold": 2} if name == "erosion-steps" else {"threshold": 60, "operations": 0} if name == "flood-invert" else {}
    key = {"edges": "image", "erosion-steps": "motion", "flood-invert": "mask"}[name]
    base = run_kernel(name, frames, params=params, noise_level=0).outputs[key]
    outs = []
    for level in (1, 2, 3):
        a = run_kernel(name, frames, params=params, noise_level=level, seed=1).outputs
        b = run_kernel(name, frames, params=params, noise_level=level, seed=1).outputs
        c = run_kernel(name, frames, params=params, noise_level=level, seed=2).outputs
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
        assert not np.array_equal(a[key], c[key])
        assert not np.array_equal(a[key], base)
        outs.append(a[key])
    assert not np.array_equal(outs[0], outs[2])
