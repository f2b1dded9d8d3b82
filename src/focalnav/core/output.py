"""The output policy every command follows: never overwrite, never half-write.

Rules (README "Results are never overwritten"):

- A target file that exists (a symbolic link included) or a target folder that holds anything
  is refused with :class:`OutputExistsError` unless ``overwrite=True`` (the CLI's
  ``--overwrite``). A target that is a folder where a file is expected (or a file where a
  folder is expected) is always refused.
- A command with several outputs checks *all* its targets before it writes any, and the same
  target named twice (``--tum x.txt --kitti x.txt``) is refused.
- Every file is written atomically: a uniquely named temporary sibling, opened exclusively
  (``O_EXCL | O_NOFOLLOW``, so it never clobbers a user's ``name.tmp`` nor writes through a
  link), filled, fsync'ed, then renamed over the target. The rename replaces a symbolic link at
  the target itself, never the file it points to. On any failure (disk full, Ctrl-C, an error
  in the code producing the data) the temporary file is removed.
- :class:`Outputs` is the transaction for commands with several outputs: each write is staged
  in a temporary sibling and nothing appears under its final name until the ``with`` block
  ends without an exception; then all are renamed into place. On an exception every staged file
  is removed, as are folders the transaction created (if empty), so a failure leaves no new file
  behind and no existing file changed.

Typical use::

    with Outputs(files=[tum_path, kitti_path], overwrite=args.overwrite) as out:
        out.write_text(tum_path, tum_text)
        out.write_text(kitti_path, kitti_text)

    with Outputs(folders=[out_dir], overwrite=overwrite) as out:
        for i, frame in enumerate(frames):
            out.write_png(out_dir / f"frame-{i:04d}.png", frame)

Single files: :func:`write_atomic` / :func:`write_text_atomic` / :func:`write_json_atomic`
(after :func:`check_targets`). Only the standard library and numpy are imported (Pillow lazily,
for :meth:`Outputs.write_png`).
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from focalnav.core.errors import FocalnavError, InputError

__all__ = [
    "OutputExistsError",
    "Outputs",
    "check_targets",
    "temp_sibling",
    "write_atomic",
    "write_json_atomic",
    "write_text_atomic",
]

_OVERWRITE_HINT = "give --overwrite to replace it"


class OutputExistsError(InputError):
    """An output target exists (or is the wrong kind, or is named twice); nothing was written.

    An :class:`~focalnav.core.errors.InputError` (the user named the target), so callers that
    catch those keep working."""


def _key(path: Path) -> str:
    """A comparable identity for ``path``: the real parent folder plus the final name (the final
    component is not resolved, so a link at the target is the target itself)."""
    path = Path(os.path.abspath(path))
    return os.path.normcase(os.path.join(os.path.realpath(path.parent), path.name))


def _check_file(path: Path, overwrite: bool) -> None:
    if path.is_symlink():
        if not overwrite:
            raise OutputExistsError(
                f"{path}: already exists (a symbolic link); refusing to overwrite it"
                f" ({_OVERWRITE_HINT}: the link is replaced, its target is not written)")
        return
    if path.is_dir():
        raise OutputExistsError(f"{path}: is a folder, expected a file path")
    if path.exists():
        if not overwrite:
            raise OutputExistsError(f"{path}: already exists; refusing to overwrite it"
                                    f" ({_OVERWRITE_HINT})")
        if not path.is_file():
            raise OutputExistsError(f"{path}: exists and is not a regular file")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise OutputExistsError(f"{path}: its parent {parent} is a file, not a folder")


def _check_folder(path: Path, overwrite: bool) -> None:
    if path.is_symlink():
        raise OutputExistsError(f"{path}: is a symbolic link; refusing to write through it"
                                " (give the real folder)")
    if path.exists():
        if not path.is_dir():
            raise OutputExistsError(f"{path}: exists and is not a folder")
        if not overwrite and any(path.iterdir()):
            raise OutputExistsError(f"{path}: folder is not empty; refusing to overwrite its"
                                    f" files ({_OVERWRITE_HINT})")


def check_targets(files: Iterable[str | os.PathLike[str]] = (),
                  folders: Iterable[str | os.PathLike[str]] = (), *,
                  overwrite: bool = False) -> None:
    """Check every output target of a command before anything is written.

    Parameters
    ----------
    files : iterable of path-like
        Files the command will write. Each must not exist (nor be a link) unless
        ``overwrite``; a folder at a file target is always refused.
    folders : iterable of path-like
        Folders the command will fill. Each must be absent or empty unless ``overwrite``; a
        file or a symbolic link at a folder target is always refused.
    overwrite : bool
        Allow replacing existing files and writing into non-empty folders.

    Raises
    ------
    OutputExistsError
        A target exists, is the wrong kind, or the same target is named twice. The message
        names it.
    """
    seen: dict[str, Path] = {}
    for paths, check in ((files, _check_file), (folders, _check_folder)):
        for raw in paths:
            path = Path(raw)
            key = _key(path)
            if key in seen:
                raise OutputExistsError(f"{path}: the same output is named twice"
                                        f" ({seen[key]} and {path})")
            seen[key] = path
            check(path, overwrite)


def temp_sibling(path: str | os.PathLike[str]) -> Path:
    """A fresh, unused temporary name next to ``path`` (hidden, pid and random token, ``.tmp``).

    Nothing is created; callers open it exclusively (:func:`write_atomic` does)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(6)}.tmp")


def _fsync_folder(folder: Path) -> None:
    # Makes the rename durable; not every platform/filesystem lets a folder be opened.
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _stage(path: Path, write: Callable[[BinaryIO], object]) -> Path:
    """Write ``write(fh)`` into a new exclusive temporary sibling of ``path``, fsync it and
    return its name; on any failure the temporary file is removed and the error re-raised."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    for _ in range(8):
        tmp = temp_sibling(path)
        try:
            fd = os.open(tmp, flags, 0o666)  # the umask applies, unlike mkstemp's 0o600
        except FileExistsError:
            continue
        break
    else:  # pragma: no cover - 48 random bits collided eight times
        raise OutputExistsError(f"{path}: cannot find a free temporary name")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def write_atomic(path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> Path:
    """Write one file atomically: ``write(fh)`` fills an exclusive temporary sibling, which is
    fsync'ed and renamed over ``path``.

    A reader never sees a half-written file; an interrupted or failed write leaves the old file
    (if any) intact and no temporary file behind; a symbolic link at ``path`` is replaced, not
    followed. This does **not** refuse an existing file: call :func:`check_targets` first (or
    use :class:`Outputs`) where the user names the target.

    Returns
    -------
    path : Path
        The path written.
    """
    path = Path(path)
    tmp = _stage(path, write)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)
    return path


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` as UTF-8 to ``path`` atomically (see :func:`write_atomic`)."""
    data = text.encode("utf-8")
    return write_atomic(path, lambda fh: fh.write(data))


def _json_bytes(path: Path, obj: Any, indent: int | None) -> bytes:
    try:
        text = json.dumps(obj, indent=indent, allow_nan=False)
    except ValueError as exc:  # NaN / inf would be written as non-JSON tokens
        raise FocalnavError(f"{path}: cannot write a non-finite number as JSON ({exc})") from None
    return (text + "\n").encode("utf-8")


def write_json_atomic(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2) -> Path:
    """Write ``obj`` as strict JSON (NaN and infinities refused) to ``path`` atomically."""
    data = _json_bytes(Path(path), obj, indent)
    return write_atomic(path, lambda fh: fh.write(data))


class Outputs:
    """A transaction over the outputs of one command (see the module docstring).

    Parameters
    ----------
    files, folders : iterable of path-like
        The targets, checked at once by :func:`check_targets` when the object is created. Files
        written later must be one of ``files`` or lie inside one of ``folders`` (else they are
        checked when written, still before anything is committed).
    overwrite : bool
        Allow replacing existing files / writing into non-empty folders.

    Use as a context manager. Inside, ``write*`` methods stage files; on a clean exit they are
    renamed into place (``committed`` lists them in order); on an exception nothing is
    renamed, staged files and the folders this transaction created are removed.
    """

    def __init__(self, *, files: Iterable[str | os.PathLike[str]] = (),
                 folders: Iterable[str | os.PathLike[str]] = (), overwrite: bool = False) -> None:
        self.overwrite = bool(overwrite)
        self._files = [Path(p) for p in files]
        self._folders = [Path(p) for p in folders]
        check_targets(self._files, self._folders, overwrite=self.overwrite)
        self._file_keys = {_key(p) for p in self._files}
        self._folder_keys = [_key(p) for p in self._folders]
        self._staged: list[tuple[Path, Path]] = []  # (temporary, final)
        self._staged_keys: set[str] = set()
        self._created_dirs: list[Path] = []
        self._new_files: set[str] = set()
        self.committed: list[Path] = []
        self._open = False

    # -- context ---------------------------------------------------------------------------
    def __enter__(self) -> Outputs:
        self._open = True
        for folder in self._folders:
            self._make_dirs(folder)
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        self._open = False
        if exc_type is None:
            try:
                self._commit()
            except BaseException:
                self._rollback()
                raise
        else:
            self._rollback()

    # -- staging ---------------------------------------------------------------------------
    def _make_dirs(self, folder: Path) -> None:
        missing = []
        cur = Path(os.path.abspath(folder))
        while not cur.exists() and not cur.is_symlink():
            missing.append(cur)
            cur = cur.parent
        for d in reversed(missing):
            d.mkdir()
            self._created_dirs.append(d)

    def _admit(self, path: Path) -> None:
        if not self._open:
            raise RuntimeError("Outputs.write* must be called inside its 'with' block")
        key = _key(path)
        if key in self._staged_keys:
            raise OutputExistsError(f"{path}: written twice by the same command")
        inside = key in self._file_keys or any(
            key.startswith(folder_key + os.sep) for folder_key in self._folder_keys)
        if not inside:
            _check_file(path, self.overwrite)
        elif path.is_symlink() or path.is_dir():  # appeared inside a declared folder meanwhile
            _check_file(path, self.overwrite)
        elif path.exists() and not self.overwrite:
            _check_file(path, self.overwrite)
        self._make_dirs(path.parent)
        self._staged_keys.add(key)
        if not (path.exists() or path.is_symlink()):
            self._new_files.add(key)

    def write(self, path: str | os.PathLike[str], write: Callable[[BinaryIO], object]) -> Path:
        """Stage ``path``: ``write(fh)`` fills its temporary file now; it is renamed into place
        when the transaction commits. Returns the final path."""
        path = Path(path)
        self._admit(path)
        try:
            tmp = _stage(path, write)
        except BaseException:
            self._staged_keys.discard(_key(path))
            raise
        self._staged.append((tmp, path))
        return path

    def write_bytes(self, path: str | os.PathLike[str], data: bytes) -> Path:
        """Stage ``data`` as the contents of ``path``."""
        return self.write(path, lambda fh: fh.write(data))

    def write_text(self, path: str | os.PathLike[str], text: str) -> Path:
        """Stage ``text`` (UTF-8) as the contents of ``path``."""
        return self.write_bytes(path, text.encode("utf-8"))

    def write_json(self, path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2) -> Path:
        """Stage ``obj`` as strict JSON (NaN and infinities refused: :class:`FocalnavError`)."""
        return self.write_bytes(path, _json_bytes(Path(path), obj, indent))

    def write_npy(self, path: str | os.PathLike[str], array: np.ndarray) -> Path:
        """Stage ``array`` as a ``.npy`` file (object arrays refused; loads with
        ``allow_pickle=False``)."""
        array = np.asarray(array)
        if array.dtype.hasobject:
            raise FocalnavError(f"{path}: cannot write an object array")
        return self.write(path, lambda fh: np.save(fh, array, allow_pickle=False))

    def write_npz(self, path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], *,
                  compress: bool = False) -> Path:
        """Stage ``arrays`` as an NPZ archive (object arrays refused)."""
        plain = {}
        for name, value in arrays.items():
            arr = np.asarray(value)
            if arr.dtype.hasobject:
                raise FocalnavError(f"{path}: array {name!r} is an object array")
            plain[name] = arr
        saver = np.savez_compressed if compress else np.savez
        return self.write(path, lambda fh: saver(fh, **plain))

    def write_png(self, path: str | os.PathLike[str], image: np.ndarray) -> Path:
        """Stage an (H, W) or (H, W, 3|4) uint8 image as PNG (Pillow)."""
        from PIL import Image

        image = np.asarray(image)
        if image.dtype != np.uint8:
            raise FocalnavError(f"{path}: PNG output needs uint8 data, got {image.dtype}")
        pil = Image.fromarray(image)
        return self.write(path, lambda fh: pil.save(fh, format="PNG"))

    # -- end -------------------------------------------------------------------------------
    def _commit(self) -> None:
        for tmp, final in self._staged:
            os.replace(tmp, final)
            self.committed.append(final)
        for folder in {final.parent for _, final in self._staged}:
            _fsync_folder(folder)
        self._staged = []

    def _rollback(self) -> None:
        # Files already renamed by a commit that failed half-way: only new ones can be undone.
        for final in self.committed:
            if _key(final) in self._new_files:
                with contextlib.suppress(OSError):
                    final.unlink()
        self.committed = []
        for tmp, _final in self._staged:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
        self._staged = []
        for d in reversed(self._created_dirs):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty
        self._created_dirs = []
