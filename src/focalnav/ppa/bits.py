"""Bit-packed binary planes.

A binary plane of shape (B, H, W) is stored as ``uint64`` words of shape
(B, ceil(W / 64), H): word ``[b, k, r]`` holds columns ``64 k .. 64 k + 63`` of row ``r``,
column ``c`` in bit ``c % 64`` (least significant bit first). Bits past ``W`` in the last
word column are always 0.

The word-column layout keeps every neighbour shift on contiguous runs of H words: a north or
south read is a copy of each word column moved by one row, an east or west read a shift by one
bit with the carry taken from the whole next (or previous) word column. One word operation
updates 64 PEs, so a digital instruction costs about a microsecond at 256 x 256.
"""

from __future__ import annotations

import numba
import numpy as np

WORD = 64
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)
_ONE = np.uint64(1)
_SHIFT_TOP = np.uint64(WORD - 1)


def n_words(width: int) -> int:
    """Number of 64-bit words that hold one row of ``width`` bits."""
    return (width + WORD - 1) // WORD


def tail_mask(width: int) -> np.uint64:
    """Mask of the valid bits of the last word column."""
    rest = width % WORD
    return _ALL if rest == 0 else np.uint64((1 << rest) - 1)


def words_shape(shape: tuple[int, ...]) -> tuple[int, ...]:
    """Shape of the words that hold a plane of ``shape`` (..., H, W)."""
    *lead, h, w = shape
    return (*lead, n_words(w), h)


def pack(plane: np.ndarray) -> np.ndarray:
    """Pack a boolean plane (..., H, W) into uint64 words (..., ceil(W / 64), H)."""
    plane = np.asarray(plane, dtype=bool)
    width = plane.shape[-1]
    padded_width = n_words(width) * WORD
    if padded_width != width:  # zero columns up to whole words (np.pad is ~10x slower)
        wide = np.zeros((*plane.shape[:-1], padded_width), bool)
        wide[..., :width] = plane
        plane = wide
    packed = np.ascontiguousarray(np.packbits(plane, axis=-1, bitorder="little"))
    rows = packed.view("<u8").astype(np.uint64, copy=False)  # (..., H, nw)
    return np.ascontiguousarray(np.swapaxes(rows, -1, -2))


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _pack_positive(values, out):  # pragma: no cover - compiled
    b_n, h, w = values.shape
    for b in range(b_n):
        for r in range(h):
            for k in range(out.shape[1]):
                word = np.uint64(0)
                c0 = k * WORD
                for c in range(c0, min(c0 + WORD, w)):
                    word |= np.uint64(values[b, r, c] > 0) << np.uint64(c - c0)
                out[b, k, r] = word


def pack_positive(values: np.ndarray) -> np.ndarray:
    """``pack(values > 0)`` of a (B, H, W) float32 plane in one compiled pass (no boolean plane);
    returns (B, ceil(W / 64), H) uint64 words."""
    out = np.empty(words_shape(values.shape), np.uint64)
    _pack_positive(values, out)
    return out


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _clip_times_bits(values, words, lo, hi, out):  # pragma: no cover - compiled
    b_n, h, w = values.shape
    for b in range(b_n):
        for r in range(h):
            for k in range(words.shape[1]):
                word = words[b, k, r]
                c0 = k * WORD
                for i in range(min(WORD, w - c0)):  # bit i of the word: column c0 + i
                    v = values[b, r, c0 + i]
                    v = lo if v < lo else (hi if v > hi else v)  # numpy's clip (NaN stays NaN)
                    out[b, r, c0 + i] = v * np.float32((word >> np.uint64(i)) & np.uint64(1))


def clip_times_bits(values: np.ndarray, words: np.ndarray, lo: float, hi: float,
                    out: np.ndarray) -> np.ndarray:
    """``out = np.clip(values, lo, hi) * unpack(words)`` for (B, H, W) float32 ``values`` and
    their (B, nw, H) words, in one compiled pass, bit for bit numpy's two (a negative value
    outside the mask gives -0.0 as numpy's product does); returns ``out``."""
    _clip_times_bits(values, words, np.float32(lo), np.float32(hi), out)
    return out


def unpack(words: np.ndarray, width: int) -> np.ndarray:
    """Unpack uint64 words (..., nw, H) into a boolean plane (..., H, width)."""
    rows = np.ascontiguousarray(np.swapaxes(words, -1, -2)).astype("<u8", copy=False)
    bits = np.unpackbits(rows.view(np.uint8), axis=-1, bitorder="little", count=width)
    return bits.view(bool)


def _boundary_column(width: int, like: np.ndarray) -> np.ndarray:
    """Words of one row with every valid column set, shaped to broadcast over (..., nw)."""
    col = np.full(like.shape[-2], _ALL)
    col[-1] = tail_mask(width)
    return col


def read_west(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its west neighbour (column c - 1); column 0 gets ``boundary``."""
    out = np.left_shift(x, _ONE, out=out)
    if x.shape[-2] > 1:
        out[..., 1:, :] |= x[..., :-1, :] >> _SHIFT_TOP
    if boundary:
        out[..., 0, :] |= _ONE
    if width % WORD:
        out[..., -1, :] &= tail_mask(width)
    return out


def read_east(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its east neighbour (column c + 1); column W - 1 gets ``boundary``."""
    out = np.right_shift(x, _ONE, out=out)
    if x.shape[-2] > 1:
        out[..., :-1, :] |= x[..., 1:, :] << _SHIFT_TOP
    if boundary:
        out[..., -1, :] |= np.uint64(1 << ((width - 1) % WORD))
    return out


def read_north(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its north neighbour (row r - 1); row 0 gets ``boundary``."""
    if out is None:
        out = np.empty_like(x)
    out[..., 1:] = x[..., :-1]
    out[..., 0] = _boundary_column(width, x) if boundary else 0
    return out


def read_south(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its south neighbour (row r + 1); row H - 1 gets ``boundary``."""
    if out is None:
        out = np.empty_like(x)
    out[..., :-1] = x[..., 1:]
    out[..., -1] = _boundary_column(width, x) if boundary else 0
    return out


READERS = {"north": read_north, "east": read_east, "south": read_south, "west": read_west}


def neighbour_or(x: np.ndarray, width: int, directions, boundary: bool,
                 out: np.ndarray | None = None) -> np.ndarray:
    """OR of the bits of the neighbours in ``directions`` (any of north/east/south/west; each
    at most once), with ``boundary`` beyond the edge: what one DNEWS instruction computes.
    Same result as OR-ing the :data:`READERS`, in fewer array operations."""
    if out is None:
        out = np.empty_like(x)
    started = False
    if "north" in directions:
        out[..., 1:] = x[..., :-1]
        out[..., 0] = _boundary_column(width, x) if boundary else 0
        started = True
    if "south" in directions:
        if started:
            out[..., :-1] |= x[..., 1:]
            if boundary:
                out[..., -1] |= _boundary_column(width, x)
        else:
            out[..., :-1] = x[..., 1:]
            out[..., -1] = _boundary_column(width, x) if boundary else 0
        started = True
    multi_word = x.shape[-2] > 1
    if "east" in directions:
        if started:
            out |= x >> _ONE
        else:
            np.right_shift(x, _ONE, out=out)
        if multi_word:
            out[..., :-1, :] |= x[..., 1:, :] << _SHIFT_TOP
        if boundary:
            out[..., -1, :] |= np.uint64(1 << ((width - 1) % WORD))
        started = True
    if "west" in directions:
        if started:
            out |= x << _ONE
        else:
            np.left_shift(x, _ONE, out=out)
        if multi_word:
            out[..., 1:, :] |= x[..., :-1, :] >> _SHIFT_TOP
        if boundary:
            out[..., 0, :] |= _ONE
        if width % WORD:
            out[..., -1, :] &= tail_mask(width)
        started = True
    if not started:
        raise ValueError(f"no known direction in {directions!r}")
    return out


def popcount(words: np.ndarray, axes: tuple[int, ...] = (-2, -1)) -> np.ndarray:
    """Number of set bits over ``axes`` (int64)."""
    return np.bitwise_count(words).sum(axis=axes, dtype=np.int64)
