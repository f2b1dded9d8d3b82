"""Source specs: one string that names a recording and, optionally, what inside it to read.

=====================  ====================================================================
spec                   what it opens
=====================  ====================================================================
``kitti:PATH[:NN]``     KITTI odometry (root with ``sequences/NN`` or the sequence folder)
``kitti-raw:PATH``      KITTI raw drive (``..._sync`` folder or the date folder above it)
``euroc:PATH``          EuRoC (the folder holding ``mav0/``)
``tum:PATH``            TUM RGB-D sequence folder
``bag:PATH[:TOPIC]``    ROS 1 ``.bag`` or ROS 2 bag folder; TOPIC with or without the ``/``
``ulog:PATH[:TOPIC]``   PX4 ``.ulg`` log; TOPIC e.g. ``vehicle_attitude``
``video:PATH``          a video file (OpenCV)
``images:PATH``         an image file or a folder of PNG/JPEG/NPY images (name order)
``traj:PATH[:FMT]``     a trajectory file, FMT ``tum`` (default), ``kitti`` or ``euroc``
PATH                    a plain path: the kind is guessed from the suffix or folder layout
=====================  ====================================================================

A PATH that exists as given is never split at a ``:``. The helpers :func:`resolve_trajectory`,
:func:`iter_images` and :func:`iter_stereo` are what the commands call.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from focalnav.core.errors import InputError
from focalnav.core.imageio import IMAGE_SUFFIXES
from focalnav.core.trajectory import FORMATS, Trajectory, read_trajectory
from focalnav.io.base import Source
from focalnav.io.records import (
    ImageFrame,
    StereoFrame,
    TimeWindow,
    poses_to_trajectory,
    trajectory_records,
)

__all__ = [
    "SPEC_KINDS",
    "SourceContents",
    "SourceSpec",
    "evaluate_sources",
    "guess_kind",
    "has_frame_times",
    "inspect_source",
    "is_recording",
    "is_source_spec",
    "iter_image_inputs",
    "iter_images",
    "iter_stereo",
    "load_image_inputs",
    "open_source",
    "parse_source",
    "resolve_trajectory",
]

#: Spec prefixes, and whether the part after the path is a stream selector.
SPEC_KINDS = ("kitti", "kitti-raw", "euroc", "tum", "bag", "ulog", "video", "images", "traj")
_BAG_SUFFIXES = (".bag", ".db3", ".mcap")


@dataclass(frozen=True)
class SourceSpec:
    """A parsed spec: ``kind`` (one of :data:`SPEC_KINDS`), ``path``, ``selector`` (the
    sequence for ``kitti``, the topic for ``bag``/``ulog``, the format for ``traj``; or None)."""

    kind: str
    path: Path
    selector: str | None = None

    def __str__(self) -> str:
        return f"{self.kind}:{self.path}" + (f":{self.selector}" if self.selector else "")


def guess_kind(path: Path) -> str:
    """The spec kind of a plain path, from its suffix or folder layout."""
    suffix = path.suffix.lower()
    from focalnav.io.video import VIDEO_SUFFIXES

    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return "bag"
        if (path / "sequences").is_dir() or ((path / "times.txt").is_file() and (path / "image_0").is_dir()):
            return "kitti"
        if (path / "oxts").is_dir() or (path / "image_00").is_dir() or any(path.glob("*_drive_*_sync")):
            return "kitti-raw"
        if (path / "mav0").is_dir() or (path / "cam0" / "data.csv").is_file():
            return "euroc"
        if (path / "rgb.txt").is_file() or (path / "groundtruth.txt").is_file():
            return "tum"
        return "images"
    if suffix in _BAG_SUFFIXES:
        return "bag"
    if suffix == ".ulg":
        return "ulog"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    if suffix in IMAGE_SUFFIXES:
        return "images"
    if suffix in (".txt", ".csv", ".tum"):
        return "traj"
    raise InputError(f"{path}: cannot tell what kind of recording this is from its name;"
                     f" prefix it with one of {', '.join(k + ':' for k in SPEC_KINDS)}")


def is_source_spec(text: str | os.PathLike[str]) -> bool:
    """Whether ``text`` starts with a spec prefix (``bag:``, ``kitti:``, ...) and is not an
    existing path."""
    s = os.fspath(text)
    head, sep, _ = s.partition(":")
    return bool(sep) and head in SPEC_KINDS and not Path(s).exists()


def parse_source(spec: str | os.PathLike[str]) -> SourceSpec:
    """Parse a spec (see the module doc); the path is not opened (it may not exist yet)."""
    s = os.fspath(spec)
    if not s:
        raise InputError("empty source spec")
    if not is_source_spec(s):
        path = Path(s)
        if not path.exists():
            raise InputError(f"{s}: no such file or folder (a source spec starts with one of"
                             f" {', '.join(k + ':' for k in SPEC_KINDS)})")
        return SourceSpec(guess_kind(path), path)
    kind, _, rest = s.partition(":")
    if not rest:
        raise InputError(f"source spec {s!r} has no path after {kind}:")
    if kind in ("kitti", "bag", "ulog", "traj") and not Path(rest).exists():
        path, sep, selector = rest.rpartition(":")
        if sep and path:
            if kind == "traj" and selector not in FORMATS:
                raise InputError(f"source spec {s!r}: unknown trajectory format {selector!r}"
                                 f" (known: {', '.join(FORMATS)})")
            return SourceSpec(kind, Path(path), selector)
    return SourceSpec(kind, Path(rest))


def open_source(spec: str | os.PathLike[str] | SourceSpec) -> Source:
    """Open the recording a spec names (InputError naming the path when it is not one)."""
    parsed = spec if isinstance(spec, SourceSpec) else parse_source(spec)
    path, sel = parsed.path, parsed.selector
    if not path.exists():
        raise InputError(f"{path}: no such file or folder ({parsed.kind} source)")
    from focalnav.io import folders

    if parsed.kind == "kitti":
        return folders.KittiOdometry(path, sel)
    if parsed.kind == "kitti-raw":
        return folders.KittiRaw(path)
    if parsed.kind == "euroc":
        return folders.EurocFolder(path)
    if parsed.kind == "tum":
        return folders.TumRgbd(path)
    if parsed.kind == "images":
        return folders.ImageFiles(path)
    if parsed.kind == "traj":
        return folders.TrajectoryFile(path, sel or "tum")
    if parsed.kind == "bag":
        from focalnav.io.bag import RosBag

        return RosBag(path)
    if parsed.kind == "ulog":
        from focalnav.io.ulog import UlogSource

        return UlogSource(path)
    if parsed.kind == "video":
        from focalnav.io.video import VideoFile

        return VideoFile(path)
    raise InputError(f"unknown source kind {parsed.kind!r} (known: {', '.join(SPEC_KINDS)})")


def _stream_of(source: Source, parsed: SourceSpec, kind: str) -> str:
    if parsed.selector and parsed.kind in ("bag", "ulog"):
        info = source.stream(parsed.selector)
        if info.kind != kind:
            raise InputError(f"{parsed.path}: stream {info.name!r} holds {info.kind} records"
                             f" ({info.detail}), not {kind}")
        return info.name
    return source.default_stream(kind)


def resolve_trajectory(spec: str | os.PathLike[str], *, fmt: str = "tum",
                       window: TimeWindow | None = None) -> Trajectory:
    """The trajectory ``spec`` names: a plain trajectory file read in ``fmt`` (as
    :func:`~focalnav.core.trajectory.read_trajectory`), or the pose stream of any source
    (``bag:run.bag:/groundtruth``, ``kitti:PATH:00``, ``euroc:PATH``, ``ulog:log.ulg``)."""
    s = os.fspath(spec)
    if not is_source_spec(s) and Path(s).is_file() and guess_kind(Path(s)) == "traj":
        traj = read_trajectory(s, fmt)
        return traj if window is None else poses_to_trajectory(trajectory_records(traj, window), what=s)
    parsed = parse_source(s)
    if parsed.kind == "traj" and parsed.selector is None:
        parsed = SourceSpec("traj", parsed.path, fmt)
    source = open_source(parsed)
    stream = _stream_of(source, parsed, "pose")
    return poses_to_trajectory(source.read(stream, window), what=f"{parsed.path}:{stream}")


def _image_source(items: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> tuple[Source, SourceSpec]:
    if isinstance(items, (str, os.PathLike)):
        items = [items]
    items = list(items)
    if not items:
        raise InputError("no images given")
    if len(items) == 1:
        parsed = parse_source(items[0])
        return open_source(parsed), parsed
    from focalnav.io.folders import ImageFiles

    specs = [os.fspath(i) for i in items]
    for s in specs:
        if is_source_spec(s):
            raise InputError(f"{s}: a source spec must be the only input (got {len(specs)} inputs)")
    return ImageFiles([Path(s) for s in specs]), SourceSpec("images", Path(specs[0]))


def iter_images(items: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], *,
                window: TimeWindow | None = None, stream: str | None = None,
                colour: bool = False) -> Iterator[ImageFrame]:
    """Frames of image files (several paths), a folder, or one source spec (``video:run.mp4``,
    ``kitti:PATH:00``, ``bag:run.bag:/camera/image_raw``, ...), lazily, one at a time.
    ``stream`` picks a stream by name (default: the spec's topic, else the first image stream);
    ``colour`` gives (H, W, 3) uint8 RGB frames instead of grey (8-bit sources only)."""
    source, parsed = _image_source(items)
    name = stream or _stream_of(source, parsed, "image")
    if colour:
        return source.read(name, window, colour=True)  # type: ignore[call-arg]
    return source.read(name, window)


def is_recording(item: str | os.PathLike[str]) -> bool:
    """Whether a command input is a recording to expand into frames (a source spec, or a
    plain video / bag / data-set path) rather than one image file or a folder of images."""
    s = os.fspath(item)
    path = Path(s)
    return is_source_spec(s) or (path.exists() and _guess_or_none(path) in _RECORDING_KINDS)


def iter_stereo(spec: str | os.PathLike[str], *, window: TimeWindow | None = None,
                stream: str | None = None) -> Iterator[StereoFrame]:
    """Left/right pairs of a stereo source (``kitti:PATH``, ``kitti-raw:PATH``, ``euroc:PATH``)."""
    source, _ = _image_source(spec)
    return source.read(stream or source.default_stream("stereo"), window)


def evaluate_sources(ref: str | os.PathLike[str], est: str | os.PathLike[str], *,
                     fmt: str | None = None, ref_format: str = "tum", est_format: str | None = None,
                     **options):
    """:func:`focalnav.core.trajectory.evaluate_files` where ``ref`` / ``est`` may be source
    specs as well as trajectory files (what ``focalnav eval traj`` calls).

    A plain file is passed through untouched (read in its ``--format``). A spec's poses are
    resolved (:func:`resolve_trajectory`) and written to a temporary TUM file at full float
    precision, so both routes run the very same evaluation: a bag topic gives exactly the
    numbers of the same poses exported to TUM. Notes that name the temporary file name the
    spec instead.
    """
    import tempfile
    from dataclasses import fields, replace

    from focalnav.core.trajectory import evaluate_files, write_trajectory

    if fmt is not None:
        ref_format = est_format = fmt
    est_format = est_format or ref_format
    with tempfile.TemporaryDirectory(prefix="focalnav-eval-") as tmp:
        paths, formats, renames = [], [], {}
        for role, spec, f in (("ref", ref, ref_format), ("est", est, est_format)):
            s = os.fspath(spec)
            if not is_source_spec(s) and Path(s).is_file() and guess_kind(Path(s)) == "traj":
                paths.append(s)
                formats.append(f)
                continue
            path = Path(tmp) / f"{role}.tum"
            write_trajectory(path, resolve_trajectory(s))
            renames[str(path)] = s
            paths.append(str(path))
            formats.append("tum")
        result = evaluate_files(paths[0], paths[1], ref_format=formats[0], est_format=formats[1], **options)
    if renames and "notes" in {f.name for f in fields(result)}:
        notes = []
        for note in result.notes:
            for tmp_path, s in renames.items():
                note = note.replace(tmp_path, s)
            notes.append(note)
        result = replace(result, notes=tuple(notes))
    return result


@dataclass(frozen=True)
class SourceContents:
    """What ``focalnav inspect`` shows: the source's ``kind``, ``path`` and ``streams``."""

    kind: str
    path: Path
    streams: tuple


def inspect_source(spec: str | os.PathLike[str]) -> SourceContents:
    """Open ``spec`` and list its streams (:class:`~focalnav.io.records.StreamInfo`: name,
    kind, count, time span, rate)."""
    parsed = parse_source(spec)
    source = open_source(parsed)
    return SourceContents(parsed.kind, source.path, source.streams())


#: Spec kinds that hold a sequence of frames (expanded by :func:`load_image_inputs`).
_RECORDING_KINDS = ("video", "bag", "kitti", "kitti-raw", "euroc", "tum")


def iter_image_inputs(items: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], *,
                      window: TimeWindow | None = None) -> Iterator[ImageFrame]:
    """What :func:`load_image_inputs` returns, lazily, one decoded frame at a time (for
    ``odometry run``, ``vofail predict``). Every input is opened (specs parsed, folders listed)
    before this returns, so a bad spec or an empty folder is named at once; frames are decoded
    as they are asked for."""
    from itertools import chain

    from focalnav.io.folders import ImageFiles

    if isinstance(items, (str, os.PathLike)):
        items = [items]
    streams = [iter_images(item, window=window) if is_recording(item) else ImageFiles(Path(item)).read("frames")
               for item in items]
    if not streams:
        raise InputError("no images given")
    return chain.from_iterable(streams)


def has_frame_times(items: str | os.PathLike[str] | Sequence[str | os.PathLike[str]]) -> bool:
    """Whether the inputs are one recording that has its own frame clock (a video, bag, KITTI,
    EuRoC or TUM source), so its :attr:`ImageFrame.t_s` are real times; image files and
    ``images:`` folders are numbered frames (frame k at k s), not timed."""
    if isinstance(items, (str, os.PathLike)):
        items = [items]
    items = list(items)
    return len(items) == 1 and is_recording(items[0]) and parse_source(items[0]).kind in _RECORDING_KINDS


def load_image_inputs(items: Sequence[str | os.PathLike[str]], *,
                      window: TimeWindow | None = None) -> list[ImageFrame]:
    """Every frame a command was given, decoded, in order: image files as they are, folders of
    images in name order, and each recording (a source spec, or a plain video / bag / data-set
    path) expanded to its image frames inside ``window``. For commands that need all their
    frames at once (``ppa run``, ``proximity features``); :attr:`ImageFrame.stem` names
    outputs. Anything else streams with :func:`iter_images`."""
    from focalnav.io.folders import ImageFiles

    out: list[ImageFrame] = []
    for item in items:
        if is_recording(item):
            out.extend(iter_images(item, window=window))
        else:
            out.extend(ImageFiles(Path(item)).read("frames"))
    if not out:
        raise InputError("no image frames in the inputs")
    return out


def _guess_or_none(path: Path) -> str | None:
    try:
        return guess_kind(path)
    except InputError:  # an unknown suffix: load_image names the problem
        return None
