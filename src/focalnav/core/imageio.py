"""Reading grey images from user files and writing NPZ archives safely.

Only numpy is imported at module level; Pillow (a dependency of the package, but not of the
numpy/scipy core) is imported when a PNG or JPEG is actually read.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import BinaryIO

import numpy as np

from focalnav.core import output as _output
from focalnav.core.errors import InputError

#: File suffixes :func:`load_image` reads (lower case).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".npy")

# ITU-R BT.601 luma weights for (R, G, B).
_LUMA_601 = np.array([0.299, 0.587, 0.114], dtype=np.float64)


def _to_grey(array: np.ndarray, path: Path) -> np.ndarray:
    """Convert a decoded array to (H, W) float32 grey levels 0..255 (see :func:`load_image`)."""
    if array.dtype == np.bool_:
        array = array.astype(np.uint8) * 255
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise InputError(f"{path}: unsupported image dtype {array.dtype} (need integer or float)")
    if array.ndim == 3 and array.shape[2] in (3, 4):
        rgb = array[..., :3]
        if array.dtype == np.uint16:
            rgb = rgb.astype(np.float64) / 257.0
        grey = rgb.astype(np.float64) @ _LUMA_601
    elif array.ndim == 3 and array.shape[2] == 1:
        grey = array[..., 0]
    elif array.ndim == 2:
        grey = array
    else:
        raise InputError(
            f"{path}: expected a 2-D grey or 3-D RGB(A) image, got shape {tuple(array.shape)}")
    if grey.size == 0:
        raise InputError(f"{path}: image is empty (shape {tuple(grey.shape)})")
    if grey.dtype == np.uint16:
        grey = grey.astype(np.float64) / 257.0
    out = np.asarray(grey, dtype=np.float32)
    if not np.all(np.isfinite(out)):
        raise InputError(f"{path}: image contains NaN or infinite values")
    return out


def _load_npy(path: Path) -> np.ndarray:
    try:
        array = np.load(path, allow_pickle=False)
    except ValueError as exc:  # object arrays need pickle, bad header
        raise InputError(f"{path}: cannot read .npy file ({exc})") from None
    except (OSError, EOFError) as exc:
        raise InputError(f"{path}: corrupt or unreadable .npy file ({exc})") from None
    if not isinstance(array, np.ndarray):
        raise InputError(f"{path}: not a single numpy array")
    return array


def _load_pillow(path: Path) -> np.ndarray:
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:  # pragma: no cover - pillow is a dependency
        raise InputError(f"{path}: reading PNG/JPEG needs Pillow (pip install pillow)") from None
    try:
        with Image.open(path) as img:
            img.load()
            mode = img.mode
            if mode in ("P", "PA", "CMYK", "YCbCr", "LAB", "HSV", "LA"):
                img = img.convert("RGB")
            elif mode == "1":
                img = img.convert("L")
            elif mode in ("I;16", "I;16B", "I;16L", "I;16N"):
                return np.asarray(img, dtype=np.uint16)
            elif mode == "I":
                # 32-bit integer PNGs hold 16-bit data in practice
                return np.asarray(img).astype(np.uint16)
            return np.asarray(img)
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise InputError(f"{path}: corrupt or undecodable image ({exc})") from None


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an image file as grey levels.

    Parameters
    ----------
    path : str or path-like
        A ``.png``, ``.jpg``/``.jpeg`` (decoded with Pillow) or ``.npy`` file (read with
        ``allow_pickle=False``). RGB(A) images are converted to grey with ITU-R BT.601 luma
        (0.299 R + 0.587 G + 0.114 B, alpha ignored); 16-bit data is scaled by 255/65535;
        8-bit data is taken as is; float ``.npy`` data is taken as is (not clipped or scaled).

    Returns
    -------
    image : ndarray of shape (H, W), float32
        Grey levels, nominally 0..255, indexed (row, col) from the top-left.

    Raises
    ------
    InputError
        The file is missing, unreadable, corrupt, of an unsupported suffix or dtype, not
        2-D/3-D, empty, or holds NaN or infinite values. The message names the file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise InputError(
            f"{path}: unsupported image type {path.suffix or '(no suffix)'!r}"
            f" (supported: {', '.join(IMAGE_SUFFIXES)})")
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: not a regular file")
    array = _load_npy(path) if suffix == ".npy" else _load_pillow(path)
    return _to_grey(array, path)


def save_npz(path: str | os.PathLike[str], /, **arrays: np.ndarray) -> Path:
    """Write ``arrays`` to an uncompressed ``.npz`` file atomically.

    The archive is written to a temporary file in the same folder and moved into place with
    :func:`os.replace`, so a reader never sees a half-written file. Object arrays are refused
    (the file must load with ``allow_pickle=False``).

    Parameters
    ----------
    path : str or path-like
        Destination; ``.npz`` is *not* appended if missing.
    **arrays : ndarray
        Named arrays; names must be valid archive member names.

    Returns
    -------
    path : Path
        The path written.
    """
    path = Path(path)
    plain = {}
    for name, value in arrays.items():
        arr = np.asarray(value)
        if arr.dtype == object:
            raise InputError(f"{path}: array {name!r} has dtype object, which needs pickle")
        if name in ("file", "allow_pickle"):
            raise InputError(f"{path}: {name!r} cannot be used as an array name")
        plain[name] = arr
    return write_npz(path, plain)


def write_atomic(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> Path:
    """Write ``path`` atomically (exclusive temporary sibling, fsync, rename; removed on any
    failure). Kept here for existing callers; the policy lives in :mod:`focalnav.core.output`."""
    return _output.write_atomic(path, write)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`focalnav.core.output.write_atomic`)."""
    return _output.write_text_atomic(path, text)


def write_npz(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], *,
              compress: bool = False) -> Path:
    """Write ``arrays`` to ``path`` as NPZ atomically (see :func:`write_atomic`)."""
    return write_atomic(path, lambda fh: (np.savez_compressed if compress else np.savez)(fh, **arrays))
