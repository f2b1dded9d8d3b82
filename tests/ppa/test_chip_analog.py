"""Analog instructions at error level 0 vs numpy/scipy references, and fused macros vs the
micro-operation programs (exactly equal, same instruction counts)."""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
import pytest
from scipy import ndimage

from focalnav.ppa import DIGITAL_REGISTERS, PPA, ChipConfig
from focalnav.ppa.chip import ANALOG_REGISTERS

from .conftest import REAL_IMAGES, real_image

USER_ANALOG = ("A", "B", "C", "D", "E", "F")
SMALL = (23, 70)
DATA_KINDS = ("random", *REAL_IMAGES)
BATCHES = (None, 3)
ATOL = 1e-4  # LSB; float32 arithmetic on values of at most a few hundred LSB
BLUR_W = np.array([0.25, 0.5, 0.25])


@functools.cache
def _data(kind: str, batch: int | None) -> dict[str, np.ndarray]:
    """Initial contents: A-F (signed, LSB) and an irradiance for PIX, shape (H, W) or (B, H, W)."""
    n = 1 if batch is None else batch
    if kind == "random":
        rng = np.random.default_rng(7)
        shape = (n, *SMALL)
        regs = {r: rng.uniform(-100, 100, shape).astype(np.float32) for r in USER_ANALOG}
        irr = rng.uniform(0, 1.2, shape).astype(np.float32)
    else:
        img = real_image(kind)
        variants = [img, img[::-1], img[:, ::-1]][:n]
        base = np.stack([np.ascontiguousarray(v) for v in variants])
        scaled = base / np.float32(2)  # 0..127.5
        regs = {
            "A": scaled, "B": scaled - np.float32(64), "C": np.float32(127) - scaled,
            "D": (base - np.float32(128)) / np.float32(2),
            "E": np.rot90(scaled, 1, axes=(1, 2)).copy() - np.float32(30),
            "F": np.rot90(scaled, 2, axes=(1, 2)).copy(),
        }
        irr = base / np.float32(255)
    out = {k: np.ascontiguousarray(v, np.float32) for k, v in regs.items()}
    out["irradiance"] = irr
    if batch is None:
        out = {k: v[0] for k, v in out.items()}
    return out


def _chip(kind: str, batch: int | None, *, fused: bool = True, boundary: float = 0.0) -> PPA:
    data = _data(kind, batch)
    h, w = data["A"].shape[-2:]
    ppa = PPA(ChipConfig(h, w, analog_boundary=boundary), batch=batch, fused=fused)
    for r in USER_ANALOG:
        ppa.load_analog(r, data[r])
    ppa.capture(data["irradiance"])
    return ppa


def _shift(x: np.ndarray, direction: str, boundary: float) -> np.ndarray:
    """x at the neighbour in ``direction`` (north: row - 1, east: col + 1), boundary beyond."""
    pad = np.pad(x, [(0, 0)] * (x.ndim - 2) + [(1, 1), (1, 1)], constant_values=boundary)
    h, w = x.shape[-2:]
    dr, dc = {"north": (-1, 0), "south": (1, 0), "east": (0, 1), "west": (0, -1)}[direction]
    return pad[..., 1 + dr:1 + dr + h, 1 + dc:1 + dc + w]


def _blur_ref(x: np.ndarray, times: int) -> np.ndarray:
    y = np.asarray(x, np.float64)
    for _ in range(times):
        y = ndimage.correlate1d(y, BLUR_W, axis=-1, mode="nearest")
        y = ndimage.correlate1d(y, BLUR_W, axis=-2, mode="nearest")
    return y


def _wrap8(v: int) -> int:
    return ((v + 128) % 256) - 128


Regs = dict[str, np.ndarray]
Case = tuple[Callable[[PPA], None], Callable[[Regs], Regs]]


def _movx_case(d: str) -> Case:
    return (lambda p: p.movx("E", "A", d)), (lambda r: {"E": _shift(r["A"], d, 0.0)})


def _load_case(v: int) -> Case:
    return (lambda p: p.load("E", v)), (lambda r: {"E": np.full_like(r["A"], _wrap8(v))})


def _blur_case(t: int) -> Case:
    return (lambda p: p.blur("E", "A", t)), (lambda r: {"E": _blur_ref(r["A"], t)})


# (program on the chip, reference: initial registers (+ PIX) -> expected new register values)
CASES: dict[str, Case] = {
    "bus1": (lambda p: p.bus("E", "A"), lambda r: {"E": -r["A"]}),
    "bus2src": (lambda p: p.bus("E", "A", "B"), lambda r: {"E": -(r["A"] + r["B"])}),
    "bus3src": (lambda p: p.bus("E", "A", "B", "PIX"),
                lambda r: {"E": -(r["A"] + r["B"] + r["PIX"])}),
    "bus4src_in": (lambda p: (p.set_in(-17), p.bus("E", "A", "B", "C", "IN")),
                   lambda r: {"E": -(r["A"] + r["B"] + r["C"] - 17)}),
    "bus_dst_in_srcs": (lambda p: p.bus("A", "A", "B", "A"),
                        lambda r: {"A": -(2 * r["A"] + r["B"])}),
    "bus2": (lambda p: p.bus2("E", "F", "A", "B"),
             lambda r: {"E": -(r["A"] + r["B"]) / 2, "F": -(r["A"] + r["B"]) / 2}),
    "bus2_4src": (lambda p: p.bus2("A", "F", "A", "B", "C", "D"),
                  lambda r: {k: -(r["A"] + r["B"] + r["C"] + r["D"]) / 2 for k in "AF"}),
    "neg": (lambda p: p.neg("E", "A"), lambda r: {"E": -r["A"]}),
    "neg_self": (lambda p: p.neg("A", "A"), lambda r: {"A": -r["A"]}),
    "mov": (lambda p: p.mov("E", "A"), lambda r: {"E": r["A"]}),
    "mov_pix": (lambda p: p.mov("E", "PIX"), lambda r: {"E": r["PIX"]}),
    "mov_self": (lambda p: p.mov("A", "A"), lambda r: {}),
    "add": (lambda p: p.add("E", "A", "B"), lambda r: {"E": r["A"] + r["B"]}),
    "add_self": (lambda p: p.add("A", "A", "A"), lambda r: {"A": 2 * r["A"]}),
    "add_pix": (lambda p: p.add("B", "PIX", "B"), lambda r: {"B": r["PIX"] + r["B"]}),
    "sub": (lambda p: p.sub("E", "A", "B"), lambda r: {"E": r["A"] - r["B"]}),
    "sub_dst_b": (lambda p: p.sub("B", "A", "B"), lambda r: {"B": r["A"] - r["B"]}),
    "sub_in": (lambda p: (p.set_in(40), p.sub("E", "A", "IN")), lambda r: {"E": r["A"] - 40}),
    "abs": (lambda p: p.abs("E", "B"), lambda r: {"E": np.abs(r["B"])}),
    "abs_self": (lambda p: p.abs("D", "D"), lambda r: {"D": np.abs(r["D"])}),
    "div2": (lambda p: p.div2("E", "B"), lambda r: {"E": r["B"] / 2}),
    "div2_self": (lambda p: p.div2("B", "B"), lambda r: {"B": r["B"] / 2}),
    **{f"movx_{d}": _movx_case(d) for d in ("north", "east", "south", "west")},
    "movx_self": (lambda p: p.movx("B", "B", "south"), lambda r: {"B": _shift(r["B"], "south", 0.0)}),
    **{f"load_{v}": _load_case(v) for v in (-300, -129, -128, -5, 0, 77, 127, 128, 200, 255, 256, 383)},
    **{f"blur{t}": _blur_case(t) for t in (0, 1, 2, 3)},
    "blur2_self": (lambda p: p.blur("B", "B", 2), lambda r: {"B": _blur_ref(r["B"], 2)}),
}
# cases whose masked semantics are not "dst = where(FLAG, value, old)" (abs sets FLAG itself,
# movx reads unflagged neighbours' old NEWS) are left out of the masked reference test
MASK_SIMPLE = [k for k in CASES if not k.startswith(("abs", "movx"))]


def _initial(ppa: PPA) -> Regs:
    return {r: ppa.peek(r).astype(np.float64) for r in (*USER_ANALOG, "PIX")}


def _assert_registers(ppa: PPA, expected: Regs) -> None:
    for name, value in expected.items():
        got = ppa.peek(name)
        assert got.dtype == np.float32 and got.shape == ppa.shape
        np.testing.assert_allclose(got, value, rtol=0, atol=ATOL, err_msg=name)


# every real image for one chip; a batch of 3 on random data and one real image
KIND_BATCH = [*((k, None) for k in DATA_KINDS), ("random", 3), ("camera", 3)]


@pytest.mark.parametrize(("kind", "batch"), KIND_BATCH)
@pytest.mark.parametrize("case", list(CASES))
def test_instruction_matches_reference(case: str, kind: str, batch: int | None) -> None:
    program, reference = CASES[case]
    ppa = _chip(kind, batch)
    before = _initial(ppa)
    program(ppa)
    changed = reference(before)
    untouched = {k: v for k, v in before.items() if k not in changed}
    _assert_registers(ppa, {**untouched, **changed})
    assert ppa.flag_all and ppa.peek("FLAG").all()


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("kind", ("random", "camera"))
@pytest.mark.parametrize("case", MASK_SIMPLE)
def test_masked_write_matches_reference(case: str, kind: str, batch: int | None) -> None:
    program, reference = CASES[case]
    ppa = _chip(kind, batch)
    before = _initial(ppa)
    ppa.where("D")
    flag = before["D"] > 0
    assert 0 < flag.mean() < 1
    np.testing.assert_array_equal(ppa.peek("FLAG"), flag)
    if case.startswith("blur") and case != "blur0":
        # each repetition is one masked write; later ones blur the partly written dst
        src, dst, times = ("B", "B", 2) if case == "blur2_self" else ("A", "E", int(case[4:]))
        cur, d = before[src], before[dst]
        for _ in range(times):
            d = np.where(flag, _blur_ref(cur, 1), d)
            cur = d
        changed = {dst: d}
    else:
        changed = {k: np.where(flag, v, before[k]) for k, v in reference(before).items()}
    program(ppa)
    untouched = {k: v for k, v in before.items() if k not in changed}
    _assert_registers(ppa, {**untouched, **changed})
    ppa.all()
    assert ppa.peek("FLAG").all()
    ppa.mov("F", "A")  # unmasked again
    np.testing.assert_array_equal(ppa.peek("F"), ppa.peek("A"))


def _snapshot(ppa: PPA) -> dict[str, np.ndarray]:
    regs = [r for r in ANALOG_REGISTERS if r != "NEWS"]
    return {r: ppa.peek(r) for r in (*regs, "PIX", *DIGITAL_REGISTERS)}


def _assert_same_state(fast: PPA, slow: PPA) -> None:
    a, b = _snapshot(fast), _snapshot(slow)
    for name in a:
        assert np.array_equal(a[name], b[name]), f"register {name} differs between fused and micro-ops"
    assert fast.counts() == slow.counts()
    assert fast.counts().total > 0


@pytest.mark.parametrize(("kind", "batch", "masked"), [
    ("random", None, False), ("random", 3, False), ("camera", None, False), ("grass", 3, False),
    ("random", None, True), ("random", 3, True), ("gravel", None, True)])
@pytest.mark.parametrize("case", list(CASES))
def test_fused_equals_micro_ops(case: str, kind: str, batch: int | None, masked: bool) -> None:
    program, _ = CASES[case]
    chips = [_chip(kind, batch, fused=f) for f in (True, False)]
    assert chips[0].fused_exact and not chips[1].fused_exact
    for ppa in chips:
        if masked:
            ppa.where("D")
        program(ppa)
    _assert_same_state(*chips)


@pytest.mark.parametrize("boundary", [0.0, 7.5, -100.0])
@pytest.mark.parametrize("direction", ["north", "east", "south", "west"])
@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("batch", BATCHES)
def test_movx_boundary(boundary: float, direction: str, fused: bool, batch: int | None) -> None:
    ppa = _chip("random", batch, fused=fused, boundary=boundary)
    a = ppa.peek("A")
    ppa.movx("C", "A", direction)
    expected = _shift(a, direction, boundary)
    np.testing.assert_array_equal(ppa.peek("C"), expected)
    edge = {"north": (0, slice(None)), "south": (-1, slice(None)),
            "east": (slice(None), -1), "west": (slice(None), 0)}[direction]
    assert np.all(ppa.peek("C")[(..., *edge)] == np.float32(boundary))


@pytest.mark.parametrize("boundary", [0.0, 3.0])
@pytest.mark.parametrize("name", ["XN", "XE", "XS", "XW"])
def test_raw_neighbour_sources_read_news(name: str, boundary: float, rng) -> None:
    ppa = PPA(ChipConfig(9, 13, analog_boundary=boundary))
    news = rng.uniform(-50, 50, (9, 13)).astype(np.float32)
    ppa.load_analog("NEWS", news)
    ppa.bus("E", name)
    direction = {"XN": "north", "XE": "east", "XS": "south", "XW": "west"}[name]
    # documented: beyond the edge X* read -analog_boundary, so one more negation gives +boundary
    np.testing.assert_array_equal(ppa.peek("E"), -_shift(news, direction, -boundary))


@pytest.mark.parametrize("value", [-1000, -129, -128, -1, 0, 1, 127, 128, 129, 255, 256, 1000])
def test_set_in_wraps_to_signed_8_bit(value: int) -> None:
    ppa = PPA(ChipConfig(4, 5))
    ppa.set_in(value)
    ppa.bus("A", "IN")
    expected = np.int8(np.array(value).astype(np.int64).astype(np.uint8).view(np.int8))
    assert -128 <= _wrap8(value) <= 127
    np.testing.assert_array_equal(ppa.peek("A"), np.full((4, 5), -float(expected), np.float32))
    ppa.set_in(np.int64(value))
    ppa.mov("B", "IN")
    assert np.all(ppa.peek("B") == expected)


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("kind", ("random", "camera"))
def test_where_and_all_set_flag(kind: str, batch: int | None) -> None:
    ppa = _chip(kind, batch)
    for src in ("A", "B", "D", "PIX"):
        ppa.where(src)
        np.testing.assert_array_equal(ppa.peek("FLAG"), ppa.peek(src) > 0)
        assert not ppa.flag_all
    ppa.set_in(0)
    ppa.where("IN")  # 0 > 0 is false: nothing flagged, so nothing is written
    old = ppa.peek("E")
    ppa.load("E", 99)
    np.testing.assert_array_equal(ppa.peek("E"), old)
    ppa.all()
    assert ppa.flag_all and ppa.peek("FLAG").all()
    ppa.load("E", 99)
    assert np.all(ppa.peek("E") == 99)


def _capture_ref(irr: np.ndarray, exposure: float, full_range: bool) -> np.ndarray:
    scale = 255.0 if full_range else 127.0
    pix = np.clip(np.asarray(irr, np.float64) * scale * exposure, 0, scale)
    return pix - 128 if full_range else pix


@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("kind", ("random", "camera", "gravel"))
@pytest.mark.parametrize("exposure", [0.25, 1.0, 2.0])
@pytest.mark.parametrize("full_range", [False, True])
def test_capture(kind: str, batch: int | None, exposure: float, full_range: bool) -> None:
    irr = _data(kind, batch)["irradiance"]
    ppa = _chip(kind, batch)
    ppa.capture(irr, exposure=exposure, full_range=full_range)
    pix = ppa.peek("PIX")
    np.testing.assert_allclose(pix, _capture_ref(irr, exposure, full_range), rtol=1e-6, atol=ATOL)
    lo, hi = (-128, 127) if full_range else (0, 127)
    assert pix.min() >= lo and pix.max() <= hi
    if exposure == 2.0:
        assert np.any(pix == hi), "bright pixels saturate"


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("batch", BATCHES)
@pytest.mark.parametrize("kind", ("random", "camera", "brick"))
@pytest.mark.parametrize("exposures", [(1.0, 0.25, 1 / 16), (0.5,), (0.1, 4.0, 1.0)])
def test_capture_hdr(kind: str, batch: int | None, fused: bool, exposures: tuple[float, ...]) -> None:
    irr = _data(kind, batch)["irradiance"] * np.float32(3)
    ppa = _chip(kind, batch, fused=fused)
    ppa.capture_hdr("D", irr, exposures=exposures)
    ordered = sorted(exposures)  # shortest first: the longest weighs most
    expected = _capture_ref(irr, ordered[0], False)
    for e in ordered[1:]:
        expected = (expected + _capture_ref(irr, e, False)) / 2
    np.testing.assert_allclose(ppa.peek("D"), expected, rtol=1e-6, atol=ATOL)
    np.testing.assert_allclose(ppa.peek("PIX"), _capture_ref(irr, ordered[-1], False), atol=ATOL)
    n = len(exposures)
    assert ppa.counts().by_name["capture"] == n + 1  # the chip's set-up capture plus n
    assert ppa.counts().by_name["bus"] == 2 + 4 * (n - 1)


def test_capture_hdr_compresses_bright_regions() -> None:
    irr = np.linspace(0, 16, 64, dtype=np.float32).reshape(1, 64)
    ppa = PPA(ChipConfig(1, 64))
    ppa.capture_hdr("A", irr)
    out = ppa.peek("A")[0]
    assert np.all(np.diff(out) >= 0), "monotone response"
    assert out[-1] == pytest.approx(127, abs=1e-4) and out[0] == 0
    assert np.all(np.diff(out)[:5] > np.diff(out)[-5:] - 1e-6)  # steeper in the dark
    assert np.any(np.diff(out[32:]) > 0), "contrast kept beyond one-exposure saturation"


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("batch", BATCHES)
def test_random_programs_fused_equal_micro(seed: int, batch: int | None) -> None:
    """Random sequences of macros, some under a where() mask, give identical states.

    movx and abs are issued only while FLAG is set everywhere: under a mask they read the NEWS
    of unflagged PEs, whose content after earlier macros is unspecified (fused macros leave NEWS
    alone, micro-ops use it as their temporary), so there the two paths may differ by design.
    """
    rng = np.random.default_rng(seed)
    chips = [_chip("random", batch, fused=f) for f in (True, False)]
    regs = list(USER_ANALOG)
    for _ in range(40):
        op = rng.integers(0, 11)
        a, b, c = (str(x) for x in rng.choice(regs, 3))
        src = str(rng.choice([*regs, "PIX"]))
        d = str(rng.choice(["north", "east", "south", "west"]))
        v = int(rng.integers(-300, 300))
        t = int(rng.integers(0, 3))
        if op in (4, 6) and not chips[0].flag_all:
            op = 0
        for ppa in chips:
            _apply(ppa, int(op), a, b, c, src, d, v, t)
    _assert_same_state(*chips)


def _apply(ppa: PPA, op: int, a: str, b: str, c: str, src: str, d: str, v: int, t: int) -> None:
    calls = [lambda: ppa.mov(a, src), lambda: ppa.add(a, b, src), lambda: ppa.sub(a, src, c),
             lambda: ppa.neg(a, b), lambda: ppa.abs(a, b), lambda: ppa.div2(a, src),
             lambda: ppa.movx(a, src, d), lambda: ppa.load(a, v), lambda: ppa.blur(a, src, t),
             lambda: ppa.where(b), lambda: ppa.all()]
    calls[op]()
