"""Bit-packed binary planes.

A binary plane of shape (B, H, W) is stored as ``uint64`` words of shape (B, H, ceil(W / 64)):
column ``c`` is bit ``c % 64`` of word ``c // 64`` (least significant bit first). Bits past
``W`` in the last word are always 0. One word operation then updates 64 PEs, which makes
digital instructions cost well under a microsecond at 256 x 256.
"""

from __future__ import annotations

import functools

import numpy as np

WORD = 64
_ONE = np.uint64(1)
_SHIFT_TOP = np.uint64(WORD - 1)


def n_words(width: int) -> int:
    """Number of 64-bit words that hold one row of ``width`` bits."""
    return (width + WORD - 1) // WORD


def tail_mask(width: int) -> np.uint64:
    """Mask of the valid bits of the last word of a row."""
    rest = width % WORD
    return np.uint64(0xFFFFFFFFFFFFFFFF) if rest == 0 else np.uint64((1 << rest) - 1)


def pack(plane: np.ndarray) -> np.ndarray:
    """Pack a boolean plane (..., H, W) into uint64 words (..., H, ceil(W / 64))."""
    plane = np.asarray(plane, dtype=bool)
    width = plane.shape[-1]
    padded_width = n_words(width) * WORD
    if padded_width != width:
        pad = [(0, 0)] * (plane.ndim - 1) + [(0, padded_width - width)]
        plane = np.pad(plane, pad)
    packed = np.packbits(plane, axis=-1, bitorder="little")
    return np.ascontiguousarray(packed).view("<u8").astype(np.uint64, copy=False)


def unpack(words: np.ndarray, width: int) -> np.ndarray:
    """Unpack uint64 words (..., H, nw) into a boolean plane (..., H, width)."""
    as_bytes = np.ascontiguousarray(words).astype("<u8", copy=False).view(np.uint8)
    bits = np.unpackbits(as_bytes, axis=-1, bitorder="little", count=width)
    return bits.view(bool)


@functools.lru_cache(maxsize=32)
def _row_masks(n_rows: int, nw: int, width: int) -> dict[str, np.ndarray]:
    """Flat per-word masks for horizontal shifts of ``n_rows`` rows of ``nw`` words."""
    all_ones = np.uint64(0xFFFFFFFFFFFFFFFF)
    not_first = np.full((n_rows, nw), all_ones)
    not_first[:, 0] = 0
    not_last = np.full((n_rows, nw), all_ones)
    not_last[:, -1] = 0
    valid = np.full((n_rows, nw), all_ones)
    valid[:, -1] = tail_mask(width)
    first_bit = np.zeros((n_rows, nw), np.uint64)
    first_bit[:, 0] = 1
    last_bit = np.zeros((n_rows, nw), np.uint64)
    last_bit[:, -1] = np.uint64(1 << ((width - 1) % WORD))
    out = {"not_first": not_first, "not_last": not_last, "valid": valid,
           "first_bit": first_bit, "last_bit": last_bit}
    for arr in out.values():
        arr.shape = (-1,)
        arr.flags.writeable = False
    return out


def read_west(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its west neighbour (column c - 1); column 0 gets ``boundary``."""
    nw = x.shape[-1]
    masks = _row_masks(x.size // nw, nw, width)
    flat = np.ascontiguousarray(x).reshape(-1)
    res = np.left_shift(flat, _ONE, out=None if out is None else out.reshape(-1))
    carry = np.empty_like(flat)
    np.right_shift(flat[:-1], _SHIFT_TOP, out=carry[1:])
    carry[0] = 0
    carry &= masks["not_first"]
    res |= carry
    if boundary:
        res |= masks["first_bit"]
    if width % WORD:
        res &= masks["valid"]
    return res.reshape(x.shape)


def read_east(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its east neighbour (column c + 1); column W - 1 gets ``boundary``."""
    nw = x.shape[-1]
    masks = _row_masks(x.size // nw, nw, width)
    flat = np.ascontiguousarray(x).reshape(-1)
    res = np.right_shift(flat, _ONE, out=None if out is None else out.reshape(-1))
    carry = np.empty_like(flat)
    np.left_shift(flat[1:], _SHIFT_TOP, out=carry[:-1])
    carry[-1] = 0
    carry &= masks["not_last"]
    res |= carry
    if boundary:
        res |= masks["last_bit"]
    return res.reshape(x.shape)


def read_north(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its north neighbour (row r - 1); row 0 gets ``boundary``."""
    if out is None:
        out = np.empty_like(x)
    out[..., 1:, :] = x[..., :-1, :]
    out[..., 0, :] = 0
    if boundary:
        out[..., 0, :] = np.uint64(0xFFFFFFFFFFFFFFFF)
        out[..., 0, -1] = tail_mask(width)
    return out


def read_south(x: np.ndarray, width: int, boundary: bool, out: np.ndarray | None = None) -> np.ndarray:
    """Each PE gets the bit of its south neighbour (row r + 1); row H - 1 gets ``boundary``."""
    if out is None:
        out = np.empty_like(x)
    out[..., :-1, :] = x[..., 1:, :]
    out[..., -1, :] = 0
    if boundary:
        out[..., -1, :] = np.uint64(0xFFFFFFFFFFFFFFFF)
        out[..., -1, -1] = tail_mask(width)
    return out


READERS = {"north": read_north, "east": read_east, "south": read_south, "west": read_west}


def popcount(words: np.ndarray, axes: tuple[int, ...] = (-2, -1)) -> np.ndarray:
    """Number of set bits over ``axes`` (int64)."""
    return np.bitwise_count(words).sum(axis=axes, dtype=np.int64)
