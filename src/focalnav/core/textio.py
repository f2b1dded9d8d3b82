"""Reading a user's text files (CSV, JSON, TOML, trajectories) with one clear error.

:func:`read_text` refuses a missing path, a folder, a file larger than a limit (checked before
reading) and bytes that are not UTF-8 — naming the file and the line of the first bad byte,
never with a traceback.
"""

from __future__ import annotations

import os
from pathlib import Path

from focalnav.core.errors import InputError

__all__ = ["MAX_TEXT_BYTES", "read_text"]

#: Largest text file :func:`read_text` reads (a long trajectory or IMU log is a few MB).
MAX_TEXT_BYTES = 256 * 2**20


def read_text(path: str | os.PathLike[str], *, what: str = "file",
              max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The contents of a UTF-8 text file (a BOM is dropped; newlines kept as written).

    Parameters
    ----------
    path : path-like
        The file.
    what : str
        What the file is, for messages (``"IMU CSV"``, ``"config"``).
    max_bytes : int
        Larger files are refused before they are read.

    Returns
    -------
    str

    Raises
    ------
    InputError
        Missing, a folder, unreadable, larger than ``max_bytes``, or not UTF-8; the message
        names the file (and, for bad encoding, the line and byte offset).
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: cannot read {what}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: cannot read {what}: is a folder")
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise InputError(f"{path}: {what} is {size} bytes, more than the {max_bytes} read")
        data = path.read_bytes()
    except InputError:
        raise
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{path}: {what} is not UTF-8 text (line {line}, byte {exc.start}:"
                         f" {data[exc.start:exc.start + 1]!r})") from None
    return text.removeprefix("\ufeff")
