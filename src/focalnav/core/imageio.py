"""Reading grey images from user files and writing NPZ archives safely.

Only numpy is imported at module level; Pillow (a dependency of the package, but not of the
numpy/scipy core) is imported when a PNG or JPEG is actually read.
"""

from __future__ import annotations

import os
import warnings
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


def to_grey(array: np.ndarray, path: str | os.PathLike[str]) -> np.ndarray:
    """Convert a decoded array (from :func:`decode_image_file`, a bag or a video) to (H, W)
    float32 grey levels 0..255 by the rules of :func:`load_image`; ``path`` names the source in errors."""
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


#: Largest image :func:`load_image` decodes, in pixels (a 4096 x 4096 frame; a sensor frame is
#: far smaller). Checked on the header, before any pixel is allocated.
MAX_IMAGE_PIXELS = 4096 * 4096
#: Largest array a ``.npy`` / ``.npz`` member may declare in its header, in bytes.
MAX_ARRAY_BYTES = 256 * 2**20
#: Pillow decoders allowed per suffix: the format a file's name documents, nothing else (a TIFF,
#: GIF, ICO, BMP or EPS renamed ``.png`` is refused, not decoded).
PILLOW_FORMATS = {".png": ("PNG",), ".jpg": ("JPEG",), ".jpeg": ("JPEG",)}


def _human_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n} B"  # pragma: no cover


def read_npy_header(fh: BinaryIO, where: str, *, max_bytes: int = MAX_ARRAY_BYTES
                    ) -> tuple[tuple[int, ...], bool, np.dtype]:
    """Read and check the header of a ``.npy`` stream positioned at its start, without reading
    (or allocating) the data.

    Returns
    -------
    shape, fortran_order, dtype
        As the header states them.

    Raises
    ------
    InputError
        Not a ``.npy`` stream, a corrupt header, an object dtype (such files hold Python
        objects, which focalnav never loads), or an array larger than ``max_bytes``. The message
        starts with ``where``.
    """
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = fmt.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, OSError, EOFError, SyntaxError) as exc:
        raise InputError(f"{where}: not a valid .npy array ({' '.join(str(exc).split())})") from None
    if dtype.hasobject:
        raise InputError(f"{where}: holds Python objects (dtype {dtype}), not numbers;"
                         " focalnav reads only numeric arrays")
    n_items = 1
    for dim in shape:
        n_items *= int(dim)
    n_bytes = n_items * dtype.itemsize
    if n_bytes > max_bytes:
        raise InputError(f"{where}: its header declares a {'x'.join(map(str, shape))} {dtype}"
                         f" array ({_human_bytes(n_bytes)}), more than the"
                         f" {_human_bytes(max_bytes)} focalnav reads")
    return tuple(int(d) for d in shape), bool(fortran), dtype


def check_npz_headers(path: str | os.PathLike[str], *, max_bytes: int = MAX_ARRAY_BYTES) -> None:
    """Check every member header of an ``.npz`` archive (:func:`read_npy_header`; their sum
    too) before :func:`numpy.load` allocates anything.

    Raises
    ------
    InputError
        Not a zip archive, a member that is not a valid numeric ``.npy``, or arrays larger than
        ``max_bytes`` together. The message names the file (and member).
    """
    import zipfile

    path = Path(path)
    total = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with zf.open(info) as member:
                    shape, _, dtype = read_npy_header(member, f"{path} [{info.filename}]",
                                                      max_bytes=max_bytes)
                total += int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    except zipfile.BadZipFile as exc:
        raise InputError(f"{path}: not an .npz archive ({exc})") from None
    except (OSError, EOFError, RuntimeError) as exc:  # RuntimeError: encrypted member
        raise InputError(f"{path}: corrupt or unreadable .npz archive ({exc})") from None
    if total > max_bytes:
        raise InputError(f"{path}: its arrays hold {_human_bytes(total)} together, more than"
                         f" the {_human_bytes(max_bytes)} focalnav reads")


def _load_npy(path: Path) -> np.ndarray:
    try:
        with open(path, "rb") as fh:
            shape, _, dtype = read_npy_header(fh, str(path))
            header_end = fh.tell()
        expected = header_end + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if path.stat().st_size < expected:
            raise InputError(f"{path}: truncated .npy file ({path.stat().st_size} bytes, its"
                             f" header needs {expected})")
        array = np.load(path, allow_pickle=False)
    except ValueError as exc:  # a header np.load reads differently than read_npy_header did
        if isinstance(exc, InputError):
            raise
        raise InputError(f"{path}: corrupt .npy file") from None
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
    formats = PILLOW_FORMATS[path.suffix.lower()]
    try:
        with warnings.catch_warnings():
            # Pillow's warnings (a decompression bomb, a truncated chunk) become refusals
            warnings.simplefilter("error")
            with Image.open(path, formats=formats) as img:
                width, height = img.size  # from the header; nothing decoded yet
                if width * height > MAX_IMAGE_PIXELS:
                    raise InputError(
                        f"{path}: its header declares {width} x {height} pixels, more than the"
                        f" {MAX_IMAGE_PIXELS} focalnav decodes")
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
    except InputError:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        # Pillow's own bound (raised from the header, before decoding) is looser than ours
        raise InputError(f"{path}: its header declares an image larger than the"
                         f" {MAX_IMAGE_PIXELS} pixels focalnav decodes") from None
    except UnidentifiedImageError:
        raise InputError(f"{path}: corrupt or undecodable image: not a {'/'.join(formats)} image"
                         " (only the format its suffix names is decoded)") from None
    except (OSError, SyntaxError, ValueError, EOFError, Warning) as exc:
        raise InputError(f"{path}: corrupt or undecodable image ({' '.join(str(exc).split())})") from None


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read an image file as grey levels.

    Parameters
    ----------
    path : str or path-like
        A ``.png`` or ``.jpg``/``.jpeg`` (decoded with Pillow's PNG / JPEG decoder only, at
        most :data:`MAX_IMAGE_PIXELS` pixels, checked on the header) or a numeric ``.npy`` file
        (header checked first: at most :data:`MAX_ARRAY_BYTES`). RGB(A) images are converted to grey with ITU-R BT.601 luma
        (0.299 R + 0.587 G + 0.114 B, alpha ignored); 16-bit data is scaled by 255/65535;
        8-bit data is taken as is; float ``.npy`` data is taken as is (not clipped or scaled).

    Returns
    -------
    image : ndarray of shape (H, W), float32
        Grey levels, nominally 0..255, indexed (row, col) from the top-left.

    Raises
    ------
    InputError
        The file is missing, unreadable, corrupt, too large, of an unsupported suffix, format
        or dtype, not 2-D/3-D, empty, or holds NaN or infinite values. The message names the
        file.
    """
    path = Path(path)
    return to_grey(decode_image_file(path), path)


def decode_image_file(path: str | os.PathLike[str]) -> np.ndarray:
    """Decode an image file as stored, with the checks of :func:`load_image` (suffix,
    existence, size, corruption; InputError naming the file).

    Returns
    -------
    array : ndarray
        (H, W), (H, W, 1), (H, W, 3) or (H, W, 4); uint8/uint16 for PNG/JPEG (palette, CMYK
        and similar modes converted to RGB), any numeric dtype for ``.npy``.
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
    return _load_npy(path) if suffix == ".npy" else _load_pillow(path)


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
