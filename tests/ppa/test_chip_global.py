"""Global operations (OR, count, sum, events, bounding box, read-out) vs numpy, batched too."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.ppa import PPA, ChipConfig

from .conftest import real_image


def _planes(kind: str, shape, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    h, w = shape
    if kind == "random":
        return rng.random((n, h, w)) < 0.3
    if kind == "empty":
        return np.zeros((n, h, w), bool)
    if kind == "full":
        return np.ones((n, h, w), bool)
    if kind == "one":
        out = np.zeros((n, h, w), bool)
        for b in range(n):
            out[b, rng.integers(h), rng.integers(w)] = True
        return out
    if kind == "mixed":  # one empty chip among others
        out = rng.random((n, h, w)) < 0.01
        out[0] = False
        return out
    img = real_image("camera", (h, w))
    return np.stack([img > 100 + 20 * b for b in range(n)])


KINDS = ("random", "empty", "full", "one", "mixed", "real")
SHAPES = [(12, 100), (1, 1), (5, 130), (64, 64)]


def _bbox_ref(p: np.ndarray):
    rc = np.argwhere(p)
    if rc.size == 0:
        return None
    (r0, c0), (r1, c1) = rc.min(axis=0), rc.max(axis=0)
    return (int(r0), int(c0), int(r1), int(c1))


@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("kind", KINDS)
def test_or_count_bbox_events(kind: str, shape, batch) -> None:
    n = 1 if batch is None else batch
    planes = _planes(kind, shape, n)
    ppa = PPA(ChipConfig(*shape), batch=batch)
    ppa.load_digital("R1", planes[0] if batch is None else planes)
    got_or = ppa.global_or("R1")
    got_count = ppa.global_count("R1")
    got_box = ppa.bounding_box("R1")
    got_events = ppa.events("R1")
    if batch is None:
        assert isinstance(got_or, bool) and isinstance(got_count, int)
        got_or, got_count, got_box, got_events = [got_or], [got_count], [got_box], [got_events]
    else:
        assert isinstance(got_box, list) and isinstance(got_events, list)
    for b in range(n):
        p = planes[b]
        assert bool(got_or[b]) == bool(p.any())
        assert int(got_count[b]) == int(p.sum())
        assert got_box[b] == _bbox_ref(p)
        ev = got_events[b]
        assert ev.dtype == np.int32 and ev.shape == (min(p.sum(), 4000), 2)
        np.testing.assert_array_equal(ev, np.argwhere(p)[:4000])  # row-major scan order


@pytest.mark.parametrize("limit", [0, 1, 7, 10_000])
def test_events_limit_and_counts(limit: int) -> None:
    p = _planes("random", (20, 100), 1, seed=3)[0]
    ppa = PPA(ChipConfig(20, 100))
    ppa.load_digital("R2", p)
    ev = ppa.events("R2", limit=limit)
    expected = np.argwhere(p)[:limit]
    np.testing.assert_array_equal(ev, expected)
    assert ev.shape == (len(expected), 2)
    assert ppa.counts().by_name.get("event", 0) == len(expected)
    assert ppa.counts().by_name["global_or"] == 1
    if len(ev) > 1:  # scan order: row by row, then by column
        keys = ev[:, 0] * 100 + ev[:, 1]
        assert np.all(np.diff(keys) > 0)


def test_bounding_box_of_a_known_shape() -> None:
    ppa = PPA(ChipConfig(40, 70), batch=2)
    p = np.zeros((2, 40, 70), bool)
    p[0, 3:9, 10:65] = True
    p[0, 30, 2] = True
    ppa.load_digital("R1", p)
    assert ppa.bounding_box("R1") == [(3, 2, 30, 64), None]


@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize("use_mask", [False, True])
@pytest.mark.parametrize("source", ["A", "PIX", "F"])
def test_global_sum_level0_exact(source: str, use_mask: bool, batch) -> None:
    rng = np.random.default_rng(11)
    h, w = 31, 100
    n = 1 if batch is None else batch
    vals = rng.uniform(-300, 300, (n, h, w)).astype(np.float32)
    irr = rng.uniform(0, 1.5, (n, h, w)).astype(np.float32)
    mask = rng.random((n, h, w)) < 0.4
    ppa = PPA(ChipConfig(h, w), batch=batch)
    sq = (lambda x: x[0]) if batch is None else (lambda x: x)
    ppa.load_analog("A", sq(vals))
    ppa.capture(sq(irr))
    ppa.load_digital("R3", sq(mask))
    values = {"A": vals, "PIX": np.clip(irr * 127, 0, 127), "F": np.zeros_like(vals)}[source]
    clipped = np.clip(values.astype(np.float64), -128, 127)
    if use_mask:
        clipped = np.where(mask, clipped, 0)
    expected = clipped.sum(axis=(1, 2))
    got = ppa.global_sum(source, mask="R3" if use_mask else None)
    if batch is None:
        assert isinstance(got, float)
        got = [got]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-3)
    assert ppa.counts().by_name["global_sum"] == 1
    # a second call gives exactly the same (no noise at level 0)
    again = ppa.global_sum(source, mask="R3" if use_mask else None)
    np.testing.assert_array_equal(np.atleast_1d(again), np.atleast_1d(got))


@pytest.mark.parametrize("batch", [None, 2])
def test_read_rounds_and_clips(batch) -> None:
    rng = np.random.default_rng(5)
    n = 1 if batch is None else batch
    vals = rng.uniform(-400, 400, (n, 9, 70)).astype(np.float32)
    vals[0, 0, :6] = [0.5, 1.5, -0.5, 126.6, 127.5, -128.5]
    ppa = PPA(ChipConfig(9, 70), batch=batch)
    ppa.load_analog("C", vals[0] if batch is None else vals)
    out = ppa.read("C")
    assert out.dtype == np.int16 and out.shape == ppa.shape
    expected = np.clip(np.rint(vals), -128, 127).astype(np.int16)
    np.testing.assert_array_equal(out, expected[0] if batch is None else expected)
    assert list(expected[0, 0, :6]) == [0, 2, 0, 127, 127, -128]
    # the stored value is not clipped by a read
    np.testing.assert_array_equal(ppa.peek("C"), vals[0] if batch is None else vals)
    assert ppa.counts().by_name["readout_frame"] == 1


def test_read_pix_and_read_digital() -> None:
    img = real_image("brick", (64, 64))
    ppa = PPA(ChipConfig(64, 64))
    ppa.capture(img / 255, full_range=True)
    expected = np.clip(np.rint(np.clip(img / 255 * 255, 0, 255) - 128), -128, 127)
    np.testing.assert_array_equal(ppa.read("PIX"), expected.astype(np.int16))
    ppa.binarise("R4", "PIX")
    np.testing.assert_array_equal(ppa.read_digital("R4"), ppa.peek("PIX") > 0)
    assert ppa.counts().by_name["readout_frame"] == 2
