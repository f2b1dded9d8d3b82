"""What every reader is: a :class:`Source` with named streams, each read lazily in a window."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar

from focalnav.core.errors import InputError
from focalnav.io.records import StreamInfo, TimeWindow

__all__ = ["Source", "check_dir", "check_file"]


def check_file(path: Path, what: str) -> Path:
    """``path`` if it is a regular file, else InputError naming it and ``what`` it should be."""
    if not path.exists():
        raise InputError(f"{path}: no such file ({what})")
    if not path.is_file():
        raise InputError(f"{path}: not a regular file ({what})")
    return path


def check_dir(path: Path, what: str) -> Path:
    if not path.exists():
        raise InputError(f"{path}: no such folder ({what})")
    if not path.is_dir():
        raise InputError(f"{path}: not a folder ({what})")
    return path


class Source:
    """A recording: ``streams()`` says what is inside, ``read(name, window)`` yields records.

    Subclasses set ``spec_kind`` (the prefix of the source spec, ``kitti``, ``bag``, ...) and
    implement :meth:`streams` and :meth:`read`. Reading never holds more than one image frame
    (or one bag message) in memory at a time; ``streams()`` may read whole index files.
    """

    spec_kind: ClassVar[str] = ""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r})"

    def streams(self) -> tuple[StreamInfo, ...]:  # pragma: no cover - abstract
        raise NotImplementedError

    def read(self, stream: str, window: TimeWindow | None = None) -> Iterator:  # pragma: no cover
        raise NotImplementedError

    def stream(self, name: str) -> StreamInfo:
        """The stream called ``name`` (a leading ``/`` is optional for topics)."""
        found = {s.name: s for s in self.streams()}
        for candidate in (name, name.lstrip("/"), "/" + name.lstrip("/")):
            if candidate in found:
                return found[candidate]
        raise InputError(f"{self.path}: no stream {name!r} (has: {', '.join(found) or 'none'})")

    def default_stream(self, kind: str) -> str:
        """The first stream of ``kind`` (``image``, ``pose``, ...), else InputError."""
        streams = self.streams()
        for s in streams:
            if s.kind == kind:
                return s.name
        have = ", ".join(f"{s.name} ({s.kind})" for s in streams) or "none"
        raise InputError(f"{self.path}: no {kind} stream (has: {have})")
