"""Crafted hostile input files, shared by the input-policy tests and the CLI bad-input matrix.

Each function writes one file and returns its path; nothing here decodes them.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_header_only(path: Path, width: int = 20000, height: int = 20000) -> Path:
    """A 45-byte PNG: signature, an IHDR claiming ``width x height`` 8-bit grey, an empty IEND."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IEND", b""))
    return path


def png_bomb(path: Path, side: int = 10000) -> Path:
    """A valid, ~100 KB PNG of ``side x side`` black grey pixels (decodes to side**2 bytes)."""
    ihdr = struct.pack(">IIBBBBB", side, side, 8, 0, 0, 0, 0)
    comp = zlib.compressobj(9)
    row = b"\x00" * (side + 1)  # filter byte + pixels
    body = b"".join(comp.compress(row) for _ in range(side)) + comp.flush()
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", body)
                     + _chunk(b"IEND", b""))
    return path


def npy_huge_header(path: Path, shape: tuple[int, ...] = (1_000_000, 1_000_000),
                    dtype: str = "<f8") -> Path:
    """A ~128-byte .npy whose header claims ``shape`` (default 7.3 TiB of float64), no data."""
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, header)
    return path


def npy_object(path: Path) -> Path:
    """A .npy holding a pickled object array (must never be unpickled)."""
    np.save(path, np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    return path


def gif_named(path: Path) -> Path:
    """A real GIF image saved under ``path`` (e.g. ``x.png``): a format the suffix does not name."""
    from PIL import Image

    Image.fromarray(np.full((8, 8), 100, np.uint8)).save(path, format="GIF")
    return path


def tiff_named(path: Path) -> Path:
    from PIL import Image

    Image.fromarray(np.full((8, 8), 100, np.uint8)).save(path, format="TIFF")
    return path


def not_utf8(path: Path, head: str = "t,roll,pitch,yaw\n0,0,0,0\n") -> Path:
    """A text file with valid first lines and then Latin-1 bytes on line 3."""
    path.write_bytes(head.encode() + b"1,0,0,\xe9\xff\n")
    return path


def tree_hashes(root: Path) -> dict[str, str]:
    """Every entry under ``root`` -> sha256 of a file's bytes, ``link:<target>`` for a symbolic
    link (not followed) or ``dir``: equal before and after means nothing was added or changed."""
    import hashlib
    import os

    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "link:" + os.readlink(p)
        elif p.is_file():
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
        else:
            out[rel] = "dir"
    return out
