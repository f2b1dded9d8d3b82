"""Per-window event counts and fill rates: fused vs program (results, registers, counts), vs a
numpy reference, event caps and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.ppa import PPA, ChipConfig
from focalnav.ppa.kernels.erosion import grid_windows
from focalnav.ppa.kernels.windows import window_counts, window_counts_reference, window_fill_rates

SHAPE = (40, 100)  # 100 columns: two words per row, the second one partial


def _masks(kind: str, batch: int | None, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shape = SHAPE if batch is None else (batch, *SHAPE)
    if kind == "sparse":
        return rng.random(shape) < 0.02
    if kind == "dense":
        return rng.random(shape) < 0.6
    if kind == "empty":
        return np.zeros(shape, bool)
    if kind == "full":
        return np.ones(shape, bool)
    raise AssertionError(kind)


WINDOWS = [*grid_windows(*SHAPE, 2, 5), (0, 0, 39, 99), (5, 60, 5, 99), (3, 63, 20, 64), (39, 99, 39, 99)]


def _run(fused: bool, masks: np.ndarray, batch, **kw):
    ppa = PPA(ChipConfig(*SHAPE), batch=batch, fused=fused)
    ppa.load_digital("R3", masks)
    ppa.load_digital("R11", ~masks)
    out = window_counts(ppa, "R3", WINDOWS, **kw)
    return out, ppa


@pytest.mark.parametrize("batch", [None, 2])
@pytest.mark.parametrize("kind", ["sparse", "dense", "empty", "full"])
@pytest.mark.parametrize("kw", [{}, {"use_events": False}, {"event_limit": 7}, {"tmp": "R0"}],
                         ids=["events", "count", "capped", "tmp-R0"])
def test_window_counts_fused_equals_program(kind: str, batch, kw) -> None:
    masks = _masks(kind, batch)
    (fast, pf), (slow, ps) = (_run(f, masks, batch, **kw) for f in (True, False))
    assert fast.dtype == np.int64
    assert fast.shape == ((len(WINDOWS),) if batch is None else (batch, len(WINDOWS)))
    np.testing.assert_array_equal(fast, slow)
    for reg in ("R3", kw.get("tmp", "R11"), "FLAG"):
        np.testing.assert_array_equal(pf.peek(reg), ps.peek(reg), err_msg=reg)
    assert pf.counts() == ps.counts()
    np.testing.assert_array_equal(pf.peek("R3"), masks)  # src untouched
    limit = kw.get("event_limit", 4000) if kw.get("use_events", True) else None
    for b, m in enumerate(masks if batch is not None else [masks]):
        got = fast if batch is None else fast[b]
        np.testing.assert_array_equal(got, window_counts_reference(m, WINDOWS, limit=limit))
    counts = pf.counts().by_name
    n = len(WINDOWS)
    assert counts["set"] == n and counts["digital"] == n
    if kw.get("use_events", True):
        # read-out cost per event; chips of a batch read out in parallel (the longest counts)
        longest = fast if batch is None else np.asarray(fast).max(axis=0)
        assert counts.get("event", 0) == longest.sum()
        assert counts["global_or"] == n
    else:
        assert counts["global_count"] == n


def test_event_cost_scales_with_events() -> None:
    for fused in (True, False):
        ppa = PPA(ChipConfig(*SHAPE), fused=fused)
        ppa.load_digital("R3", _masks("dense", None))
        before = ppa.counts()
        window_counts(ppa, "R3", WINDOWS[:1], use_events=True)
        t_events = ppa.counter.since(before).chip_time_s
        assert t_events == pytest.approx(ppa.counter.model.event_s * ppa.counts().by_name["event"]
                                         + ppa.counter.model.global_or_s + 3 / ppa.counter.model.clock_hz)  # set, AND, OR


@pytest.mark.parametrize("fused", [True, False])
def test_fill_rates(fused: bool) -> None:
    masks = _masks("dense", 2, seed=3)
    ppa = PPA(ChipConfig(*SHAPE), batch=2, fused=fused)
    ppa.load_digital("R4", masks)
    rates = window_fill_rates(ppa, "R4", WINDOWS, tmp="R5")
    assert rates.dtype == np.float64 and rates.shape == (2, len(WINDOWS))
    area = np.array([(r1 - r0 + 1) * (c1 - c0 + 1) for r0, c0, r1, c1 in WINDOWS])
    for b in range(2):
        np.testing.assert_allclose(rates[b], window_counts_reference(masks[b], WINDOWS) / area)
    ppa.load_digital("R4", np.ones((2, *SHAPE), bool))
    np.testing.assert_array_equal(window_fill_rates(ppa, "R4", WINDOWS, tmp="R5"), 1.0)
    assert "event" not in ppa.counts().by_name


def test_no_windows() -> None:
    ppa = PPA(ChipConfig(*SHAPE), batch=2)
    assert window_counts(ppa, "R1", []).shape == (2, 0)
    assert window_fill_rates(ppa, "R1", []).shape == (2, 0)
    assert ppa.counts().total == 0


@pytest.mark.parametrize("fused", [True, False])
def test_bad_input(fused: bool) -> None:
    ppa = PPA(ChipConfig(*SHAPE), fused=fused)
    with pytest.raises(InputError, match="not inside"):
        window_counts(ppa, "R1", [(0, 0, 40, 10)])
    with pytest.raises(InputError, match="not inside"):
        window_counts(ppa, "R1", [(5, 5, 4, 10)])
    with pytest.raises(InputError, match="window 0"):
        window_counts(ppa, "R1", [(0, 0, 1)])
    with pytest.raises(InputError, match="distinct"):
        window_counts(ppa, "R1", WINDOWS, tmp="R1")
    with pytest.raises(InputError, match="unknown"):
        window_counts(ppa, "R13", WINDOWS)
    with pytest.raises(InputError, match="FLAG"):
        window_counts(ppa, "R1", WINDOWS, tmp="FLAG")
    with pytest.raises(InputError, match="event_limit"):
        window_counts(ppa, "R1", WINDOWS, event_limit=-1)
    assert ppa.counts().total == 0


@pytest.mark.parametrize("level", [1, 3])
@pytest.mark.parametrize("batch", [None, 3])
def test_digital_kernels_fused_at_every_error_level(level: int, batch) -> None:
    """The digital-only kernels (window counts, window erosion steps, corner motion) run fused
    at error levels 1-3 too (issue 20): results, every register and the instruction counts
    equal the program's on a chip of the same level and seed, analog registers untouched."""
    from focalnav.ppa.kernels.corner_motion import corner_motion
    from focalnav.ppa.kernels.erosion import window_erosion_steps

    rng = np.random.default_rng(level)
    shape = SHAPE if batch is None else (batch, *SHAPE)
    blobs = rng.random(shape) < 0.15
    corners = rng.random(shape) < 0.05
    prev = rng.random(shape) < 0.05
    analog = rng.uniform(-50, 50, shape).astype(np.float32)
    shift = [2, -1] if batch is None else rng.integers(-3, 4, (batch, 2))
    out = []
    for fused in (True, False):
        ppa = PPA(ChipConfig(*SHAPE), batch=batch, error=level, rng=4, fused=fused)
        for name, plane in (("R5", blobs), ("R12", corners), ("R0", prev)):
            ppa.load_digital(name, plane)
        ppa.load_analog("A", analog)
        steps = window_erosion_steps(ppa, WINDOWS[:10], dregs=("R5", "R6", "R7", "R8"))
        corner_motion(ppa, shift, corners="R12", previous="R0", static_dst="R9",
                      dynamic_dst="R4", dilate_steps=1, tmp=("R3", "R2"))
        counts = window_counts(ppa, "R9", WINDOWS, tmp="R11")
        rates = window_fill_rates(ppa, "R4", WINDOWS, tmp="R10")
        out.append((steps, counts, rates, {r: ppa.peek(r) for r in ppa.words}, ppa.counts(),
                    ppa.peek("A")))
    (s1, c1, f1, regs1, n1, a1), (s0, c0, f0, regs0, n0, a0) = out
    np.testing.assert_array_equal(s1, s0)
    np.testing.assert_array_equal(c1, c0)
    np.testing.assert_array_equal(f1, f0)
    for r in regs0:
        np.testing.assert_array_equal(regs1[r], regs0[r], err_msg=r)
    assert n1 == n0 and n0.total > 0
    np.testing.assert_array_equal(a1, a0)
    np.testing.assert_array_equal(a1, analog.reshape(a1.shape))
    assert np.any(s0 > 0) and np.any(c0 > 0)
