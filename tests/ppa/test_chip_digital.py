"""Digital instructions vs numpy / scipy.ndimage, exactly, including widths that are not
multiples of 64 and the empty, full and one-pixel planes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import ndimage

from focalnav.ppa import PPA, ChipConfig, bits

from .conftest import real_image

CROSS = ndimage.generate_binary_structure(2, 1)
SHAPES = [(9, 100), (1, 1), (5, 130), (16, 64), (3, 1), (1, 65)]
PLANE_KINDS = ("random", "sparse", "empty", "full", "one", "real")
DIRS = ("north", "east", "south", "west")


def _plane(kind: str, shape: tuple[int, int], seed: int) -> np.ndarray:
    h, w = shape
    rng = np.random.default_rng(seed)
    if kind == "random":
        return rng.random(shape) < 0.5
    if kind == "sparse":
        return rng.random(shape) < 0.05
    if kind == "empty":
        return np.zeros(shape, bool)
    if kind == "full":
        return np.ones(shape, bool)
    if kind == "one":
        p = np.zeros(shape, bool)
        p[rng.integers(h), rng.integers(w)] = True
        return p
    img = real_image(("camera", "brick", "grass", "gravel")[seed % 4], (max(h, 8), max(w, 8)))
    return img[:h, :w] > np.median(img)


def _chip(shape, planes: dict[str, np.ndarray], batch: int | None = None) -> PPA:
    ppa = PPA(ChipConfig(*shape), batch=batch)
    for name, p in planes.items():
        ppa.load_digital(name, p)
    return ppa


def _assert_padding_clean(ppa: PPA) -> None:
    tail = bits.tail_mask(ppa.config.width)
    for name, words in ppa.words.items():
        assert not np.any(words[..., -1, :] & ~tail), f"padding bits of {name} are set"


def _shift(x: np.ndarray, direction: str, boundary: bool) -> np.ndarray:
    pad = np.pad(x, [(0, 0)] * (x.ndim - 2) + [(1, 1), (1, 1)], constant_values=boundary)
    h, w = x.shape[-2:]
    dr, dc = {"north": (-1, 0), "south": (1, 0), "east": (0, 1), "west": (0, -1)}[direction]
    return pad[..., 1 + dr:1 + dr + h, 1 + dc:1 + dc + w]


def _inputs(kinds: tuple[str, ...], shape, seed: int = 0) -> dict[str, np.ndarray]:
    return {f"R{i + 1}": _plane(k, shape, seed + i) for i, k in enumerate(kinds)}


LOGIC = {
    "OR1": (lambda p: p.OR("R0", "R1"), lambda r: r["R1"]),
    "OR2": (lambda p: p.OR("R0", "R1", "R2"), lambda r: r["R1"] | r["R2"]),
    "OR3": (lambda p: p.OR("R0", "R1", "R2", "R3"), lambda r: r["R1"] | r["R2"] | r["R3"]),
    "OR4": (lambda p: p.OR("R0", "R1", "R2", "R3", "R4"),
            lambda r: r["R1"] | r["R2"] | r["R3"] | r["R4"]),
    "OR_dst_first": (lambda p: p.OR("R1", "R1", "R2", "R3"), lambda r: r["R1"] | r["R2"] | r["R3"]),
    "OR_dst_last": (lambda p: p.OR("R3", "R1", "R2", "R3"), lambda r: r["R1"] | r["R2"] | r["R3"]),
    "AND1": (lambda p: p.AND("R0", "R1"), lambda r: r["R1"]),
    "AND2": (lambda p: p.AND("R0", "R1", "R2"), lambda r: r["R1"] & r["R2"]),
    "AND3_dst_mid": (lambda p: p.AND("R2", "R1", "R2", "R3"), lambda r: r["R1"] & r["R2"] & r["R3"]),
    "AND4_dst_last": (lambda p: p.AND("R4", "R1", "R2", "R3", "R4"),
                      lambda r: r["R1"] & r["R2"] & r["R3"] & r["R4"]),
    "XOR": (lambda p: p.XOR("R0", "R1", "R2"), lambda r: r["R1"] ^ r["R2"]),
    "XOR_self": (lambda p: p.XOR("R1", "R1", "R1"), lambda r: np.zeros_like(r["R1"])),
    "NOR1": (lambda p: p.NOR("R0", "R1"), lambda r: ~r["R1"]),
    "NOR3": (lambda p: p.NOR("R2", "R1", "R2", "R3"), lambda r: ~(r["R1"] | r["R2"] | r["R3"])),
    "NAND2": (lambda p: p.NAND("R0", "R1", "R2"), lambda r: ~(r["R1"] & r["R2"])),
    "NAND4_dst": (lambda p: p.NAND("R4", "R4", "R1", "R2", "R3"),
                  lambda r: ~(r["R1"] & r["R2"] & r["R3"] & r["R4"])),
    "NOT": (lambda p: p.NOT("R0", "R1"), lambda r: ~r["R1"]),
    "NOT_self": (lambda p: p.NOT("R1", "R1"), lambda r: ~r["R1"]),
    "AND_NOT": (lambda p: p.AND_NOT("R0", "R1", "R2"), lambda r: r["R1"] & ~r["R2"]),
    "AND_NOT_dst_b": (lambda p: p.AND_NOT("R2", "R1", "R2"), lambda r: r["R1"] & ~r["R2"]),
    "MUX": (lambda p: p.MUX("R0", "R1", "R2", "R3"), lambda r: np.where(r["R1"], r["R2"], r["R3"])),
    "MUX_dst_sel": (lambda p: p.MUX("R1", "R1", "R2", "R3"),
                    lambda r: np.where(r["R1"], r["R2"], r["R3"])),
    "copy": (lambda p: p.copy("R0", "R3"), lambda r: r["R3"]),
    "set0": (lambda p: p.set("R1", False), lambda r: np.zeros_like(r["R1"])),
    "set1": (lambda p: p.set("R1", True), lambda r: np.ones_like(r["R1"])),
}
INPUT_KINDS = [("random", "random", "sparse", "random"), ("real", "one", "full", "empty"),
               ("empty", "full", "random", "one"), ("full", "full", "full", "full")]


@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize("kinds", INPUT_KINDS, ids=lambda k: "-".join(k))
@pytest.mark.parametrize("shape", SHAPES, ids=str)
@pytest.mark.parametrize("op", list(LOGIC))
def test_logic_matches_numpy(op: str, shape, kinds, batch) -> None:
    program, reference = LOGIC[op]
    if batch is None:
        planes = _inputs(kinds, shape)
    else:
        per = [_inputs(kinds, shape, seed=10 * b) for b in range(batch)]
        planes = {k: np.stack([p[k] for p in per]) for k in per[0]}
    ppa = _chip(shape, planes, batch)
    program(ppa)
    expected = reference(planes)
    dst_name = _dst_of(op)
    np.testing.assert_array_equal(ppa.peek(dst_name), expected)
    for name, p in planes.items():  # sources other than dst are untouched
        if name != dst_name:
            np.testing.assert_array_equal(ppa.peek(name), p)
    _assert_padding_clean(ppa)
    h, w = shape
    count = ppa.global_count(dst_name)
    np.testing.assert_array_equal(count, expected.sum(axis=(-2, -1)))
    ppa.NOT("R12", dst_name)
    np.testing.assert_array_equal(ppa.global_count("R12"), h * w - expected.sum(axis=(-2, -1)))


def _dst_of(op: str) -> str:
    return {"OR_dst_first": "R1", "OR_dst_last": "R3", "AND3_dst_mid": "R2", "AND4_dst_last": "R4",
            "XOR_self": "R1", "NOR3": "R2", "NAND4_dst": "R4", "NOT_self": "R1",
            "AND_NOT_dst_b": "R2", "MUX_dst_sel": "R1", "set0": "R1", "set1": "R1"}.get(op, "R0")


SUBSETS = [s for n in range(1, 5) for s in itertools.combinations(DIRS, n)]


@pytest.mark.parametrize("boundary", [False, True])
@pytest.mark.parametrize("dirs", SUBSETS, ids="+".join)
@pytest.mark.parametrize("shape", [(9, 100), (1, 1), (5, 130), (4, 64)], ids=str)
@pytest.mark.parametrize("kind", ["random", "one", "empty", "full", "real"])
def test_dnews_matches_shifted_or(kind: str, shape, dirs, boundary: bool) -> None:
    src = np.stack([_plane(kind, shape, s) for s in range(2)])
    ppa = _chip(shape, {"R1": src}, batch=2)
    ppa.dnews("R0", "R1", dirs, boundary=boundary)
    expected = np.zeros_like(src)
    for d in dirs:
        expected |= _shift(src, d, boundary)
    np.testing.assert_array_equal(ppa.peek("R0"), expected)
    np.testing.assert_array_equal(ppa.peek("R1"), src)
    _assert_padding_clean(ppa)
    ppa.dnews("R1", "R1", dirs, boundary=boundary)  # in place
    np.testing.assert_array_equal(ppa.peek("R1"), expected)


def test_dnews_single_direction_string_and_default_all() -> None:
    src = _plane("random", (6, 70), 3)
    ppa = _chip((6, 70), {"R1": src})
    ppa.dnews("R0", "R1", "east")
    np.testing.assert_array_equal(ppa.peek("R0"), _shift(src, "east", False))
    ppa.dnews("R0", "R1")
    expected = ndimage.binary_dilation(src, np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], bool))
    np.testing.assert_array_equal(ppa.peek("R0"), expected)


@pytest.mark.parametrize("rect", [(0, 0, 0, 0), (2, 3, 5, 99), (0, 0, 8, 99), (8, 99, 8, 99),
                                  (1, 60, 7, 70)])
def test_load_rect(rect) -> None:
    ppa = PPA(ChipConfig(9, 100), batch=2)
    ppa.load_rect("R4", *rect)
    r0, c0, r1, c1 = rect
    expected = np.zeros((2, 9, 100), bool)
    expected[:, r0:r1 + 1, c0:c1 + 1] = True
    np.testing.assert_array_equal(ppa.peek("R4"), expected)
    assert ppa.bounding_box("R4") == [rect, rect]
    _assert_padding_clean(ppa)


def _flood_ref(seeds, mask, boundary_as_source, max_steps):
    s = seeds & mask
    if boundary_as_source:
        border = np.zeros_like(mask)
        border[[0, -1], :] = True
        border[:, [0, -1]] = True
        s = s | (border & mask)
    if max_steps is None:
        return ndimage.binary_propagation(s, structure=CROSS, mask=mask)
    out = s
    for _ in range(max_steps):  # grow one 4-neighbour step inside the mask
        out = ndimage.binary_dilation(out, CROSS, border_value=0) & mask
    return out


@pytest.mark.parametrize("max_steps", [None, 0, 1, 3, 40])
@pytest.mark.parametrize("boundary_as_source", [False, True])
@pytest.mark.parametrize(("seed_kind", "mask_kind"),
                         [("sparse", "random"), ("one", "random"), ("empty", "random"),
                          ("sparse", "real"), ("one", "full"), ("full", "full"), ("sparse", "empty"),
                          ("empty", "full")])
@pytest.mark.parametrize("shape", [(20, 100), (1, 1), (7, 130), (32, 64)], ids=str)
def test_flood_matches_binary_propagation(shape, seed_kind, mask_kind, boundary_as_source, max_steps):
    seeds = np.stack([_plane(seed_kind, shape, s) for s in (1, 2)])
    mask = np.stack([_plane(mask_kind, shape, s) for s in (5, 6)])
    if mask_kind == "random":
        mask = np.stack([_plane("random", shape, s) | (_plane("random", shape, s + 9)) for s in (5, 6)])
    ppa = _chip(shape, {"R1": seeds, "R2": mask}, batch=2)
    ppa.flood("R3", "R1", "R2", boundary_as_source=boundary_as_source, max_steps=max_steps)
    expected = np.stack([_flood_ref(seeds[b], mask[b], boundary_as_source, max_steps) for b in range(2)])
    np.testing.assert_array_equal(ppa.peek("R3"), expected)
    assert ppa.counts().by_name["flood"] == 1
    _assert_padding_clean(ppa)


def test_flood_travels_far_and_stops_at_walls() -> None:
    mask = np.ones((16, 100), bool)
    mask[:, 50] = False  # a wall
    seeds = np.zeros_like(mask)
    seeds[0, 0] = True
    ppa = _chip((16, 100), {"R1": seeds, "R2": mask})
    ppa.flood("R3", "R1", "R2")
    out = ppa.peek("R3")
    assert out[:, :50].all() and not out[:, 50:].any()
    ppa.flood("R3", "R1", "R2", max_steps=10)
    rr, cc = np.nonzero(ppa.peek("R3"))
    assert (rr + cc).max() == 10  # Manhattan distance travelled
    ppa.flood("R4", "R1", "R2", boundary_as_source=True)
    np.testing.assert_array_equal(ppa.peek("R4"), mask)


def _erode(ppa: PPA, dst: str, src: str, border_value: bool) -> None:
    """Cross erosion: keep PEs whose 4 neighbours are all set (outside = border_value)."""
    ppa.NOT("R10", src)
    ppa.dnews("R11", "R10", boundary=not border_value)
    ppa.AND_NOT(dst, src, "R11")


def _dilate(ppa: PPA, dst: str, src: str, border_value: bool, *, square: bool = False) -> None:
    if square:  # separable 3 x 3: rows then columns
        ppa.dnews("R11", src, ("east", "west"), boundary=border_value)
        ppa.OR("R10", src, "R11")
        ppa.dnews("R11", "R10", ("north", "south"), boundary=border_value)
        ppa.OR(dst, "R10", "R11")
    else:
        ppa.dnews("R11", src, boundary=border_value)
        ppa.OR(dst, src, "R11")


@pytest.mark.parametrize("border_value", [False, True])
@pytest.mark.parametrize("kind", ["random", "sparse", "real", "one", "empty", "full"])
@pytest.mark.parametrize("shape", [(24, 100), (1, 1), (6, 130), (2, 3)], ids=str)
def test_erosion_and_dilation_from_dnews(shape, kind: str, border_value: bool) -> None:
    src = _plane(kind, shape, 4)
    ppa = _chip(shape, {"R1": src})
    bv = int(border_value)
    _erode(ppa, "R2", "R1", border_value)
    np.testing.assert_array_equal(
        ppa.peek("R2"), ndimage.binary_erosion(src, CROSS, border_value=bv))
    _dilate(ppa, "R3", "R1", border_value)
    # dilation's border_value: the value of the pixels beyond the edge that can spread in
    pad = np.pad(src, 1, constant_values=border_value)
    np.testing.assert_array_equal(ppa.peek("R3"), ndimage.binary_dilation(pad, CROSS)[1:-1, 1:-1])
    if not border_value:
        np.testing.assert_array_equal(ppa.peek("R3"), ndimage.binary_dilation(src, CROSS, border_value=0))
    _dilate(ppa, "R4", "R1", border_value, square=True)
    np.testing.assert_array_equal(
        ppa.peek("R4"), ndimage.binary_dilation(pad, np.ones((3, 3), bool))[1:-1, 1:-1])
    # opening and repeated erosion
    for _ in range(3):
        _erode(ppa, "R1", "R1", border_value)
    np.testing.assert_array_equal(
        ppa.peek("R1"), ndimage.binary_erosion(src, CROSS, iterations=3, border_value=bv))
    _assert_padding_clean(ppa)


@pytest.mark.parametrize("width", [1, 63, 64, 65, 100, 130])
def test_padding_never_leaks(width: int) -> None:
    h = 5
    src = _plane("random", (h, width), 8)
    ppa = _chip((h, width), {"R1": src})
    n = int(src.sum())
    for op in (lambda: ppa.NOT("R2", "R1"), lambda: ppa.NOR("R2", "R1", "R1"),
               lambda: ppa.NAND("R2", "R1"), lambda: ppa.MUX("R2", "R1", "R0", "R5"),
               lambda: ppa.AND_NOT("R2", "R5", "R1")):
        ppa.set("R5", True)
        op()
        assert ppa.global_count("R2") == h * width - n
        assert not ppa.global_or("R0")
        _assert_padding_clean(ppa)
    ppa.set("R6", True)
    ppa.dnews("R7", "R6", ("east", "west", "north", "south"), boundary=True)
    assert ppa.global_count("R7") == h * width
    ppa.flood("R8", "R0", "R6", boundary_as_source=True)
    assert ppa.global_count("R8") == h * width
    _assert_padding_clean(ppa)


@pytest.mark.parametrize("batch", [None, 2])
def test_binarise_is_one_bit_adc(batch) -> None:
    rng = np.random.default_rng(3)
    shape = (7, 70) if batch is None else (batch, 7, 70)
    a = rng.normal(0, 10, shape).astype(np.float32)
    a.flat[:5] = 0.0  # 0 is not > 0
    ppa = PPA(ChipConfig(7, 70), batch=batch)
    ppa.load_analog("A", a)
    ppa.binarise("R3", "A")
    np.testing.assert_array_equal(ppa.peek("R3"), a > 0)
    assert ppa.flag_all and ppa.peek("FLAG").all()


def test_digital_ops_write_flag_masks_analog_writes() -> None:
    rng = np.random.default_rng(4)
    m = rng.random((6, 70)) < 0.5
    ppa = _chip((6, 70), {"R1": m})
    ppa.copy("FLAG", "R1")
    np.testing.assert_array_equal(ppa.peek("FLAG"), m)
    ppa.load("A", 42)
    np.testing.assert_array_equal(ppa.peek("A"), np.where(m, 42, 0).astype(np.float32))
    ppa.NOT("FLAG", "R1")
    ppa.load("A", -7)
    np.testing.assert_array_equal(ppa.peek("A"), np.where(m, 42, -7).astype(np.float32))


@pytest.mark.parametrize("steps", [0, 1, 3])
@pytest.mark.parametrize("boundary", [False, True])
@pytest.mark.parametrize("kind", ["random", "real", "one", "full", "empty"])
@pytest.mark.parametrize("shape", [(20, 100), (1, 1), (5, 130)], ids=str)
def test_erode_dilate_methods(shape, kind: str, boundary: bool, steps: int) -> None:
    src = _plane(kind, shape, 2)
    ppa = _chip(shape, {"R1": src})
    ppa.erode("R2", "R1", steps=steps, boundary=boundary)
    ppa.dilate("R3", "R1", steps=steps, boundary=boundary)
    pad = steps + 1
    big = np.pad(src, pad, constant_values=boundary)
    if steps:
        eroded = ndimage.binary_erosion(src, CROSS, iterations=steps, border_value=int(boundary))
        dilated = ndimage.binary_dilation(big, CROSS, iterations=steps)[pad:-pad, pad:-pad]
    else:
        eroded = dilated = src
    np.testing.assert_array_equal(ppa.peek("R2"), eroded)
    np.testing.assert_array_equal(ppa.peek("R3"), dilated)
    np.testing.assert_array_equal(ppa.peek("R1"), src)
    _assert_padding_clean(ppa)
