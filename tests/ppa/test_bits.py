"""Bit-packed planes: layout, round trips, padding and neighbour readers vs numpy."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from focalnav.ppa import bits

WIDTHS = (1, 2, 63, 64, 65, 100, 128, 130)


@pytest.mark.parametrize("width", WIDTHS)
def test_n_words_and_tail_mask(width: int) -> None:
    assert bits.n_words(width) == -(-width // 64)
    rest = width % 64
    expected = (1 << 64) - 1 if rest == 0 else (1 << rest) - 1
    assert int(bits.tail_mask(width)) == expected


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("lead", [(), (3,), (2, 4)])
def test_pack_unpack_round_trip_and_layout(width: int, lead: tuple[int, ...], rng) -> None:
    plane = rng.random((*lead, 5, width)) < 0.4
    words = bits.pack(plane)
    assert words.dtype == np.uint64
    assert words.shape == (*lead, bits.n_words(width), 5) == bits.words_shape(plane.shape)
    np.testing.assert_array_equal(bits.unpack(words, width), plane)
    # layout: word [k, r] holds row r's columns 64k..64k+63, column c in bit c % 64
    for c in {0, width - 1, width // 2, min(63, width - 1)}:
        got = (words[..., c // 64, :] >> np.uint64(c % 64)) & np.uint64(1)
        np.testing.assert_array_equal(got.astype(bool), plane[..., :, c])
    # padding bits past W are 0
    tail = bits.tail_mask(width)
    assert not np.any(words[..., -1, :] & ~tail)


def test_pack_full_plane_has_zero_padding() -> None:
    words = bits.pack(np.ones((3, 100), bool))
    assert np.all(words[0, :] == np.uint64(0xFFFFFFFFFFFFFFFF))
    assert np.all(words[1, :] == np.uint64((1 << 36) - 1))


def _shift_reference(plane: np.ndarray, direction: str, boundary: bool) -> np.ndarray:
    padded = np.pad(plane, [(0, 0)] * (plane.ndim - 2) + [(1, 1), (1, 1)], constant_values=boundary)
    h, w = plane.shape[-2:]
    dr, dc = {"north": (-1, 0), "south": (1, 0), "east": (0, 1), "west": (0, -1)}[direction]
    return padded[..., 1 + dr:1 + dr + h, 1 + dc:1 + dc + w]


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize(("direction", "boundary"),
                         list(itertools.product(("north", "east", "south", "west"), (False, True))))
def test_readers_match_numpy_shift(width: int, direction: str, boundary: bool, rng) -> None:
    plane = rng.random((2, 6, width)) < 0.5
    words = bits.pack(plane)
    out = bits.READERS[direction](words, width, boundary)
    np.testing.assert_array_equal(bits.unpack(out, width), _shift_reference(plane, direction, boundary))
    assert not np.any(out[..., -1, :] & ~bits.tail_mask(width)), "padding bits leaked"
    # into a given output array, too
    buf = np.full_like(words, np.uint64(0xFFFFFFFFFFFFFFFF))
    out2 = bits.READERS[direction](words, width, boundary, out=buf)
    np.testing.assert_array_equal(out2, out)


@pytest.mark.parametrize("width", WIDTHS)
def test_popcount_matches_sum(width: int, rng) -> None:
    plane = rng.random((3, 7, width)) < 0.3
    np.testing.assert_array_equal(bits.popcount(bits.pack(plane)), plane.sum(axis=(1, 2)))
    assert bits.popcount(bits.pack(np.ones((4, width), bool))) == 4 * width


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("boundary", [False, True])
def test_neighbour_or_equals_or_of_readers(width: int, boundary: bool, rng) -> None:
    words = bits.pack(rng.random((2, 7, width)) < 0.3)
    names = ("north", "east", "south", "west")
    for r in range(1, 5):
        for dirs in itertools.combinations(names, r):
            expected = np.zeros_like(words)
            for d in dirs:
                expected |= bits.READERS[d](words, width, boundary)
            np.testing.assert_array_equal(bits.neighbour_or(words, width, dirs, boundary), expected)
    with pytest.raises(ValueError, match="no known direction"):
        bits.neighbour_or(words, width, (), boundary)


@pytest.mark.parametrize("shape", [(1, 256, 256), (3, 24, 70), (2, 5, 64), (1, 7, 129)])
def test_pack_positive_equals_pack_of_the_comparison(shape: tuple[int, int, int]) -> None:
    """binarise's one-pass packing: zeros, -0.0 and NaN are not positive, as in numpy."""
    v = np.random.default_rng(sum(shape)).standard_normal(shape).astype(np.float32)
    v[np.abs(v) < 0.3] = 0.0
    v.flat[::17] = np.nan
    v.flat[::23] = -0.0
    assert np.array_equal(bits.pack_positive(v), bits.pack(v > 0))


@pytest.mark.parametrize("shape", [(1, 256, 256), (3, 24, 70), (1, 7, 129)])
def test_clip_times_bits_equals_numpy(shape: tuple[int, int, int]) -> None:
    """A masked global sum's plane: numpy's clip then product with the unpacked mask, bit for
    bit (-0.0 outside the mask where the value is negative; NaN kept inside)."""
    rng = np.random.default_rng(sum(shape))
    v = rng.uniform(-300, 300, shape).astype(np.float32)
    v.flat[::29] = np.nan
    v.flat[::31] = -0.0
    mask = rng.random(shape) > 0.4
    words = bits.pack(mask)
    expected = np.clip(v, -128, 127) * bits.unpack(words, shape[-1])
    out = bits.clip_times_bits(v, words, -128, 127, np.empty_like(v))
    assert np.array_equal(out.view(np.uint32), expected.view(np.uint32))
