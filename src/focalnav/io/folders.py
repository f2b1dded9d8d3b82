"""Data-set folders: KITTI odometry, KITTI raw, EuRoC (ASL), TUM RGB-D; plain image files and
trajectory files.

Layouts (as each data set's own documentation describes them):

- KITTI odometry: ``sequences/NN/image_0..3/NNNNNN.png``, ``sequences/NN/times.txt`` (s, one per
  frame), ``sequences/NN/calib.txt`` (``P0: ...`` 3 x 4 projections), ``poses/NN.txt`` (12
  numbers a line, camera 0 to world). Streams ``image_0..3``, ``stereo`` (0+1, grey),
  ``stereo_color`` (2+3), ``poses``.
- KITTI raw: ``<date>_drive_NNNN_sync/image_00..03/data/NNNNNNNNNN.png`` with
  ``image_0X/timestamps.txt`` (``YYYY-MM-DD HH:MM:SS.fffffffff``, UTC), ``oxts/data/*.txt`` (30
  numbers, the order of the devkit's ``dataformat.txt``) and ``oxts/timestamps.txt``; the
  ``calib_*.txt`` files one folder up. Streams ``image_00..03``, ``stereo`` (00+01), ``stereo_color``
  (02+03), ``oxts/gps``, ``oxts/imu`` (wx, wy, wz; ax, ay, az in the IMU frame), ``oxts/attitude``
  (roll, pitch, yaw), ``oxts/pose`` (the devkit's Mercator poses, relative to the first).
- EuRoC: ``mav0/cam0|cam1/data.csv`` (``#timestamp [ns],filename``) with ``data/<name>``,
  ``mav0/imu0/data.csv`` (ns, w xyz rad/s, a xyz m/s^2), ``mav0/state_groundtruth_estimate0/data.csv``
  (ns, p xyz, q wxyz, ...). Streams ``cam0``, ``cam1``, ``stereo``, ``imu0``, ``groundtruth``.
- TUM RGB-D: ``rgb.txt`` (``timestamp filename``), ``groundtruth.txt`` (TUM poses),
  ``accelerometer.txt`` (``timestamp ax ay az``, m/s^2). Streams ``rgb``, ``groundtruth``,
  ``accelerometer`` (no gyro: NaN). ``depth.txt`` is listed but not decoded.
"""

from __future__ import annotations

import calendar
import math
import re
from collections.abc import Callable, Iterator, Sequence
from datetime import datetime
from pathlib import Path
from typing import ClassVar

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import euler_to_matrix, quat_wxyz_from_matrix
from focalnav.core.imageio import IMAGE_SUFFIXES, load_image
from focalnav.core.trajectory import FORMATS, Trajectory, read_trajectory
from focalnav.io.base import Source, check_dir, check_file
from focalnav.io.records import (
    AttitudeSeries,
    GpsSeries,
    ImageFrame,
    ImuSeries,
    StereoFrame,
    StreamInfo,
    TimeWindow,
    to_rgb8,
    trajectory_records,
)

__all__ = [
    "OXTS_FIELDS",
    "EurocFolder",
    "ImageFiles",
    "KittiOdometry",
    "KittiRaw",
    "TrajectoryFile",
    "TumRgbd",
    "load_rgb",
    "read_kitti_calib",
    "read_kitti_timestamps",
]


# ---------------------------------------------------------------------------- shared pieces
def _numbers(path: Path, what: str, *, width: int | None = None, sep: str | None = None,
             comments: str = "#") -> list[tuple[int, list[float]]]:
    """(line number, numbers) of each non-empty, non-comment line of ``path``."""
    check_file(path, what)
    out = []
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read {what} ({exc})") from None
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith(comments):
            continue
        try:
            row = [float(x) for x in (s.split(sep) if sep else s.split()) if x.strip()]
        except ValueError:
            raise InputError(f"{path}:{lineno}: not a number in {what} line {s[:60]!r}") from None
        if width is not None and len(row) != width:
            raise InputError(f"{path}:{lineno}: {what} line needs {width} numbers, has {len(row)}")
        out.append((lineno, row))
    return out


def _named_files(path: Path, what: str, *, sep: str | None) -> list[tuple[float, str]]:
    """(timestamp, file name) per line of a ``timestamp name`` list (TUM rgb.txt, EuRoC data.csv)."""
    check_file(path, what)
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = [p.strip() for p in (s.split(sep) if sep else s.split())]
        if len(parts) < 2:
            raise InputError(f"{path}:{lineno}: {what} line needs a timestamp and a file name")
        try:
            t = float(parts[0])
        except ValueError:
            raise InputError(f"{path}:{lineno}: bad timestamp {parts[0]!r} in {what}") from None
        out.append((t, parts[1]))
    return out


def _info(name: str, kind: str, times: Sequence[float] | np.ndarray, detail: str = "") -> StreamInfo:
    t = np.asarray(times, float)
    return StreamInfo(name, kind, len(t), float(t[0]) if len(t) else math.nan,
                      float(t[-1]) if len(t) else math.nan, detail)


def _windowed_items(items: Sequence, times: Sequence[float], window: TimeWindow | None) -> list[int]:
    """Indices of ``items`` inside ``window`` (decided from their times, before any decoding)."""
    if window is None or window.is_all:
        return list(range(len(items)))
    return [int(i) for i in np.flatnonzero(window.mask(np.asarray(times, float)))]


def load_rgb(path: Path) -> np.ndarray:
    """An 8-bit image file as (H, W, 3) uint8 RGB (grey repeated; InputError naming the file)."""
    from focalnav.core.imageio import decode_image_file, to_grey

    array = decode_image_file(path)
    to_grey(array, path)  # the same checks (dtype, shape, finite values) and messages as grey
    return to_rgb8(array, str(path))


def _frames(items: Sequence[tuple[float, Path]], window: TimeWindow | None,
            colour: bool = False) -> Iterator[ImageFrame]:
    for i in _windowed_items(items, [t for t, _ in items], window):
        t, path = items[i]
        yield ImageFrame(float(t), load_rgb(path) if colour else load_image(path), i, str(path))


def _pairs(items: Sequence[tuple[float, Path, Path]], window: TimeWindow | None) -> Iterator[StereoFrame]:
    for i in _windowed_items(items, [t for t, _, _ in items], window):
        t, left, right = items[i]
        yield StereoFrame(float(t), load_image(left), load_image(right), i, str(left))


def _image_size(path: Path) -> str:
    try:
        from PIL import Image

        with Image.open(path) as img:
            return f"{img.width} x {img.height} {img.mode}"
    except Exception:  # an unreadable first frame is reported when it is read
        return "?"


def _pair_up(left: list[tuple[float, Path]], right: list[tuple[float, Path]]) -> list[tuple[float, Path, Path]]:
    """Left/right frames with the same timestamp (EuRoC, KITTI: the cameras are triggered together)."""
    by_t = {t: p for t, p in right}
    return [(t, p, by_t[t]) for t, p in left if t in by_t]


def _camera_streams(cams: dict[str, list[tuple[float, Path]]], stereo: dict[str, tuple[str, str]],
                    pair: Callable) -> list[StreamInfo]:
    """Stream infos of a data set's cameras and of the stereo pairs among them."""
    out = [_info(c, "image", [t for t, _ in items], _image_size(items[0][1]) if items else "")
           for c, items in cams.items()]
    for name, (a, b) in stereo.items():
        if a in cams and b in cams:
            out.append(_info(name, "stereo", [t for t, _, _ in pair(cams[a], cams[b])], f"{a} + {b}"))
    return out


def _read_cameras(source: Source, stream: str, window: TimeWindow | None,
                  stereo: dict[str, tuple[str, str]], pair: Callable, colour: bool = False) -> Iterator | None:
    """Frames of camera ``stream`` or pairs of stereo ``stream`` of ``source``; None for others."""
    if stream in source._cameras():  # type: ignore[attr-defined]
        return _frames(source._camera(stream), window, colour)  # type: ignore[attr-defined]
    if stream in stereo:
        a, b = stereo[stream]
        return _pairs(pair(source._camera(a), source._camera(b)), window)  # type: ignore[attr-defined]
    return None


def _no_stream(source: Source, stream: str) -> Iterator:
    source.stream(stream)  # raises, naming the streams there are
    raise InputError(f"{source.path}: stream {stream!r} cannot be read")  # pragma: no cover


# ---------------------------------------------------------------------------- KITTI odometry
def read_kitti_calib(path: Path) -> dict[str, np.ndarray]:
    """``calib.txt`` / ``calib_cam_to_cam.txt`` style ``NAME: numbers`` lines -> {NAME: array}
    (3 x 4 for ``P*`` of 12 numbers, 3 x 3 for 9 numbers, flat otherwise; text values skipped)."""
    check_file(path, "KITTI calibration")
    out: dict[str, np.ndarray] = {}
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        name, sep, rest = line.partition(":")
        if not sep:
            raise InputError(f"{path}:{lineno}: calibration line has no 'NAME:' ({line[:40]!r})")
        try:
            values = np.array([float(x) for x in rest.split()])
        except ValueError:
            continue  # e.g. calib_time: 09-Jan-2012 13:57:47
        if name.strip() in out:
            raise InputError(f"{path}:{lineno}: calibration entry {name.strip()!r} given twice")
        shape = {12: (3, 4), 9: (3, 3)}.get(len(values), values.shape)
        out[name.strip()] = values.reshape(shape)
    return out


class KittiOdometry(Source):
    """A KITTI odometry sequence (see the module doc); ``sequence`` picks ``NN`` under ``sequences/``."""

    spec_kind = "kitti"
    STEREO: ClassVar[dict[str, tuple[str, str]]] = {"stereo": ("image_0", "image_1"),
                                                    "stereo_color": ("image_2", "image_3")}

    def __init__(self, path: Path, sequence: str | None = None) -> None:
        super().__init__(path)
        check_dir(self.path, "KITTI odometry folder")
        if (self.path / "times.txt").is_file() or any(self.path.glob("image_[0-3]")):
            seq_dir = self.path  # the sequence folder itself
            root = self.path.parent.parent
            sequence = sequence or self.path.name
        else:
            seqs = sorted(p.name for p in (self.path / "sequences").glob("*") if p.is_dir())
            if not seqs:
                raise InputError(f"{self.path}: not a KITTI odometry folder (no sequences/NN/ and no times.txt)")
            if sequence is None:
                if len(seqs) > 1:
                    raise InputError(f"{self.path}: {len(seqs)} sequences ({', '.join(seqs)}):"
                                     f" name one, e.g. kitti:{self.path}:{seqs[0]}")
                sequence = seqs[0]
            sequence = sequence.zfill(2) if sequence.isdigit() else sequence
            if sequence not in seqs:
                raise InputError(f"{self.path}: no sequence {sequence!r} (has: {', '.join(seqs)})")
            seq_dir = self.path / "sequences" / sequence
            root = self.path
        self.sequence = sequence
        self.sequence_dir = seq_dir
        self.poses_path = root / "poses" / f"{sequence}.txt"
        self._times: np.ndarray | None = None

    def times(self) -> np.ndarray:
        """``times.txt``: (N,) s, one per frame of the sequence."""
        if self._times is None:
            rows = _numbers(self.sequence_dir / "times.txt", "KITTI times", width=1)
            self._times = np.array([r[0] for _, r in rows])
        return self._times

    def calib(self) -> dict[str, np.ndarray]:
        """``calib.txt``: {``P0``..``P3``: (3, 4) projections, ``Tr``: (3, 4) velodyne to camera 0}."""
        return read_kitti_calib(self.sequence_dir / "calib.txt")

    def _camera(self, cam: str) -> list[tuple[float, Path]]:
        folder = self.sequence_dir / cam
        files = sorted(p for p in folder.glob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
        times = self.times()
        out = []
        for f in files:
            if not f.stem.isdigit():
                raise InputError(f"{f}: KITTI frame names are the frame number (000000.png)")
            k = int(f.stem)
            if k >= len(times):
                raise InputError(f"{f}: frame {k} but {self.sequence_dir / 'times.txt'} has {len(times)} times")
            out.append((float(times[k]), f))
        return out

    def _cameras(self) -> list[str]:
        return [c for c in ("image_0", "image_1", "image_2", "image_3") if (self.sequence_dir / c).is_dir()]

    def poses(self) -> Trajectory:
        """``poses/NN.txt`` with the frame times of ``times.txt`` (camera 0 to world)."""
        traj = read_trajectory(check_file(self.poses_path, "KITTI poses"), "kitti")
        times = self.times()
        if len(times) != len(traj):
            raise InputError(f"{self.poses_path}: {len(traj)} poses but"
                             f" {self.sequence_dir / 'times.txt'} has {len(times)} times")
        return Trajectory(times, traj.positions_xyz, traj.quat_wxyz)

    def streams(self) -> tuple[StreamInfo, ...]:
        out = _camera_streams({c: self._camera(c) for c in self._cameras()}, self.STEREO, _pair_up)
        if self.poses_path.is_file():
            out.append(_info("poses", "pose", self.poses().timestamps, str(self.poses_path.name)))
        return tuple(out)

    def read(self, stream: str, window: TimeWindow | None = None, *, colour: bool = False) -> Iterator:
        frames = _read_cameras(self, stream, window, self.STEREO, _pair_up, colour)
        if frames is not None:
            return frames
        if stream == "poses":
            return trajectory_records(self.poses(), window)
        return _no_stream(self, stream)


# ---------------------------------------------------------------------------- KITTI raw
_KITTI_TIME = re.compile(r"^(\d{4}-\d{2}-\d{2}) (\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,9}))?$")


def read_kitti_timestamps(path: Path) -> np.ndarray:
    """KITTI raw ``timestamps.txt`` -> (N,) float64 s since the Unix epoch (UTC).

    The fraction has nanosecond digits; float64 keeps about 0.2 us at 2011 epoch values.
    """
    check_file(path, "KITTI raw timestamps")
    out = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        m = _KITTI_TIME.match(s)
        if not m:
            raise InputError(f"{path}:{lineno}: not a KITTI time (YYYY-MM-DD HH:MM:SS.fffffffff): {s[:40]!r}")
        date, hh, mm, ss, frac = m.groups()
        try:
            day = datetime.strptime(date, "%Y-%m-%d")
        except ValueError:
            raise InputError(f"{path}:{lineno}: bad date {date!r}") from None
        whole = calendar.timegm(day.timetuple()) + 3600 * int(hh) + 60 * int(mm) + int(ss)
        out.append(whole + (int(frac.ljust(9, "0")) * 1e-9 if frac else 0.0))
    return np.array(out, dtype=np.float64)


#: Columns of an OXTS packet (KITTI raw devkit ``dataformat.txt``), in file order.
OXTS_FIELDS = ("lat", "lon", "alt", "roll", "pitch", "yaw", "vn", "ve", "vf", "vl", "vu",
               "ax", "ay", "az", "af", "al", "au", "wx", "wy", "wz", "wf", "wl", "wu",
               "pos_accuracy", "vel_accuracy", "navstat", "numsats", "posmode", "velmode", "orimode")
_EARTH_RADIUS_M = 6378137.0


class KittiRaw(Source):
    """A KITTI raw drive (``..._sync`` or ``..._extract`` folder, or the date folder above one)."""

    spec_kind = "kitti-raw"
    STEREO: ClassVar[dict[str, tuple[str, str]]] = {"stereo": ("image_00", "image_01"),
                                                    "stereo_color": ("image_02", "image_03")}

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        check_dir(self.path, "KITTI raw drive folder")
        if not (self.path / "oxts").is_dir() and not any(self.path.glob("image_0[0-3]")):
            drives = sorted(p for p in self.path.glob("*_drive_*") if p.is_dir())
            if len(drives) != 1:
                raise InputError(f"{self.path}: not a KITTI raw drive folder (no image_0X/ or oxts/;"
                                 f" {len(drives)} *_drive_* folders inside)")
            self.path = drives[0]
        self._oxts: tuple[np.ndarray, np.ndarray] | None = None

    def calib(self) -> dict[str, dict[str, np.ndarray]]:
        """The ``calib_*.txt`` files one folder up: {``cam_to_cam``: {...}, ``imu_to_velo``: ...}."""
        return {p.stem[len("calib_"):]: read_kitti_calib(p) for p in sorted(self.path.parent.glob("calib_*.txt"))}

    def _camera(self, cam: str) -> list[tuple[float, Path]]:
        times = read_kitti_timestamps(self.path / cam / "timestamps.txt")
        files = sorted(p for p in (self.path / cam / "data").glob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
        out = []
        for f in files:
            k = int(f.stem) if f.stem.isdigit() else -1
            if not 0 <= k < len(times):
                raise InputError(f"{f}: no line for frame {f.stem} in {self.path / cam / 'timestamps.txt'}")
            out.append((float(times[k]), f))
        return out

    def _cameras(self) -> list[str]:
        return [c for c in ("image_00", "image_01", "image_02", "image_03") if (self.path / c).is_dir()]

    def oxts(self) -> tuple[np.ndarray, np.ndarray]:
        """(timestamps (N,) s, packets (N, 30)) in :data:`OXTS_FIELDS` order, one per frame."""
        if self._oxts is None:
            folder = self.path / "oxts"
            times = read_kitti_timestamps(folder / "timestamps.txt")
            files = sorted((folder / "data").glob("*.txt"))
            if len(files) != len(times):
                raise InputError(f"{folder}: {len(files)} packets in data/ but {len(times)} lines in timestamps.txt")
            rows = [_numbers(f, "OXTS packet", width=len(OXTS_FIELDS))[0][1] if f.stat().st_size else None
                    for f in files]
            for f, r in zip(files, rows, strict=True):
                if r is None:
                    raise InputError(f"{f}: empty OXTS packet")
            self._oxts = (times, np.array(rows))
        return self._oxts

    def _col(self, name: str) -> np.ndarray:
        return self.oxts()[1][:, OXTS_FIELDS.index(name)]

    def gps(self) -> GpsSeries:
        t, _ = self.oxts()
        return GpsSeries(t, self._col("lat"), self._col("lon"), self._col("alt"),
                         self._col("navstat").astype(np.int64))

    def imu(self) -> ImuSeries:
        t, _ = self.oxts()
        return ImuSeries(t, np.stack([self._col(k) for k in ("wx", "wy", "wz")], axis=1),
                         np.stack([self._col(k) for k in ("ax", "ay", "az")], axis=1))

    def attitude(self) -> AttitudeSeries:
        t, _ = self.oxts()
        q = np.array([quat_wxyz_from_matrix(euler_to_matrix(r, p, y)) for r, p, y in
                      zip(self._col("roll"), self._col("pitch"), self._col("yaw"), strict=True)]).reshape(-1, 4)
        rates = np.stack([self._col(k) for k in ("wx", "wy", "wz")], axis=1)
        return AttitudeSeries(t, q, rates)

    def poses(self) -> Trajectory:
        """IMU poses as the devkit's ``convertOxtsToPose``: Mercator x, y (scale of the first
        latitude), altitude z, R = Rz(yaw) Ry(pitch) Rx(roll), all relative to the first pose."""
        t, _ = self.oxts()
        lat, lon, alt = self._col("lat"), self._col("lon"), self._col("alt")
        scale = math.cos(math.radians(lat[0]))
        x = scale * _EARTH_RADIUS_M * np.radians(lon)
        y = scale * _EARTH_RADIUS_M * np.log(np.tan(np.radians(90.0 + lat) / 2.0))
        p = np.stack([x, y, alt], axis=1)
        rots = [euler_to_matrix(r, pi, yw) for r, pi, yw in
                zip(self._col("roll"), self._col("pitch"), self._col("yaw"), strict=True)]
        r0_inv = rots[0].T
        pos = (p - p[0]) @ r0_inv.T
        quats = np.array([quat_wxyz_from_matrix(r0_inv @ r) for r in rots]).reshape(-1, 4)
        return Trajectory(t, pos, quats)

    def streams(self) -> tuple[StreamInfo, ...]:
        out = _camera_streams({c: self._camera(c) for c in self._cameras()}, self.STEREO, _pair_frames)
        if (self.path / "oxts").is_dir():
            t, _ = self.oxts()
            for name, kind in (("oxts/gps", "gps"), ("oxts/imu", "imu"), ("oxts/attitude", "attitude"),
                               ("oxts/pose", "pose")):
                out.append(_info(name, kind, t, "OXTS packets"))
        return tuple(out)

    def read(self, stream: str, window: TimeWindow | None = None, *, colour: bool = False) -> Iterator:
        frames = _read_cameras(self, stream, window, self.STEREO, _pair_frames, colour)
        if frames is not None:
            return frames
        readers: dict[str, Callable] = {"oxts/gps": self.gps, "oxts/imu": self.imu, "oxts/attitude": self.attitude}
        if stream in readers:
            return readers[stream]().window(window).records()
        if stream == "oxts/pose":
            return trajectory_records(self.poses(), window)
        return _no_stream(self, stream)


def _pair_frames(left: list[tuple[float, Path]], right: list[tuple[float, Path]]) -> list[tuple[float, Path, Path]]:
    """KITTI raw left/right frames by frame number (their clocks differ by microseconds)."""
    by_name = {p.name: p for _, p in right}
    return [(t, p, by_name[p.name]) for t, p in left if p.name in by_name]


# ---------------------------------------------------------------------------- EuRoC
class EurocFolder(Source):
    """An EuRoC MAV (ASL) folder: the one holding ``mav0/``, or ``mav0`` itself."""

    spec_kind = "euroc"
    STEREO: ClassVar[dict[str, tuple[str, str]]] = {"stereo": ("cam0", "cam1")}

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        check_dir(self.path, "EuRoC folder")
        self.mav = self.path / "mav0" if (self.path / "mav0").is_dir() else self.path
        if not any((self.mav / d).is_dir() for d in ("cam0", "imu0", "state_groundtruth_estimate0")):
            raise InputError(f"{self.path}: not a EuRoC folder (no mav0/ with cam0, imu0 or"
                             " state_groundtruth_estimate0)")

    def _camera(self, cam: str) -> list[tuple[float, Path]]:
        rows = _named_files(self.mav / cam / "data.csv", "EuRoC camera list", sep=",")
        return [(t * 1e-9, self.mav / cam / "data" / name) for t, name in rows]

    def _cameras(self) -> list[str]:
        return sorted(p.name for p in self.mav.glob("cam*") if (p / "data.csv").is_file())

    def imu(self) -> ImuSeries:
        rows = _numbers(self.mav / "imu0" / "data.csv", "EuRoC IMU", width=7, sep=",")
        a = np.array([r for _, r in rows]).reshape(-1, 7)
        return ImuSeries(a[:, 0] * 1e-9, a[:, 1:4], a[:, 4:7])

    def groundtruth(self) -> Trajectory:
        return read_trajectory(check_file(self.mav / "state_groundtruth_estimate0" / "data.csv",
                                          "EuRoC ground truth"), "euroc")

    def streams(self) -> tuple[StreamInfo, ...]:
        out = _camera_streams({c: self._camera(c) for c in self._cameras()}, self.STEREO, _pair_up)
        if (self.mav / "imu0" / "data.csv").is_file():
            out.append(_info("imu0", "imu", self.imu().timestamps_s, "imu0/data.csv"))
        if (self.mav / "state_groundtruth_estimate0" / "data.csv").is_file():
            out.append(_info("groundtruth", "pose", self.groundtruth().timestamps,
                             "state_groundtruth_estimate0/data.csv"))
        return tuple(out)

    def read(self, stream: str, window: TimeWindow | None = None, *, colour: bool = False) -> Iterator:
        frames = _read_cameras(self, stream, window, self.STEREO, _pair_up, colour)
        if frames is not None:
            return frames
        if stream == "imu0":
            return self.imu().window(window).records()
        if stream == "groundtruth":
            return trajectory_records(self.groundtruth(), window)
        return _no_stream(self, stream)


# ---------------------------------------------------------------------------- TUM RGB-D
class TumRgbd(Source):
    """A TUM RGB-D sequence folder (``rgb.txt``, ``groundtruth.txt``, ``accelerometer.txt``)."""

    spec_kind = "tum"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        check_dir(self.path, "TUM RGB-D folder")
        if not any((self.path / f).is_file() for f in ("rgb.txt", "groundtruth.txt")):
            raise InputError(f"{self.path}: not a TUM RGB-D folder (no rgb.txt or groundtruth.txt)")

    def _rgb(self) -> list[tuple[float, Path]]:
        return [(t, self.path / name) for t, name in _named_files(self.path / "rgb.txt", "TUM rgb list", sep=None)]

    def groundtruth(self) -> Trajectory:
        return read_trajectory(check_file(self.path / "groundtruth.txt", "TUM ground truth"), "tum")

    def accelerometer(self) -> ImuSeries:
        rows = _numbers(self.path / "accelerometer.txt", "TUM accelerometer", width=4)
        a = np.array([r for _, r in rows]).reshape(-1, 4)
        return ImuSeries(a[:, 0], np.full((len(a), 3), np.nan), a[:, 1:4])

    def streams(self) -> tuple[StreamInfo, ...]:
        out = []
        if (self.path / "rgb.txt").is_file():
            items = self._rgb()
            out.append(_info("rgb", "image", [t for t, _ in items], _image_size(items[0][1]) if items else ""))
        if (self.path / "depth.txt").is_file():
            depth = _named_files(self.path / "depth.txt", "TUM depth list", sep=None)
            out.append(_info("depth", "other", [t for t, _ in depth], "16-bit depth (not decoded)"))
        if (self.path / "groundtruth.txt").is_file():
            out.append(_info("groundtruth", "pose", self.groundtruth().timestamps, "groundtruth.txt"))
        if (self.path / "accelerometer.txt").is_file():
            out.append(_info("accelerometer", "imu", self.accelerometer().timestamps_s, "accelerometer.txt"))
        return tuple(out)

    def read(self, stream: str, window: TimeWindow | None = None, *, colour: bool = False) -> Iterator:
        if stream == "rgb":
            return _frames(self._rgb(), window, colour)
        if stream == "groundtruth":
            return trajectory_records(self.groundtruth(), window)
        if stream == "accelerometer":
            return self.accelerometer().window(window).records()
        return _no_stream(self, stream)


# ---------------------------------------------------------------------------- plain files
class ImageFiles(Source):
    """Image files in order (a list, or a folder's PNG/JPEG/NPY files sorted by name); frame k
    is at ``k / fps`` s (``fps`` default 1: the time is the frame number)."""

    spec_kind = "images"

    def __init__(self, paths: Path | Sequence[Path], *, fps: float = 1.0) -> None:
        paths = [Path(paths)] if isinstance(paths, (str, Path)) else [Path(p) for p in paths]
        super().__init__(paths[0] if paths else Path("."))
        if not (fps > 0 and math.isfinite(fps)):
            raise InputError(f"fps must be positive, got {fps}")
        files: list[Path] = []
        for p in paths:
            if p.is_dir():
                found = sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES and q.is_file())
                if not found:
                    raise InputError(f"{p}: folder holds no images ({', '.join(IMAGE_SUFFIXES)})")
                files.extend(found)
            else:
                files.append(p)
        if not files:
            raise InputError("no image files given")
        self.files = files
        self.fps = float(fps)

    def streams(self) -> tuple[StreamInfo, ...]:
        t = np.arange(len(self.files)) / self.fps
        return (_info("frames", "image", t, _image_size(self.files[0])),)

    def read(self, stream: str = "frames", window: TimeWindow | None = None, *,
             colour: bool = False) -> Iterator:
        self.stream(stream)
        return _frames([(k / self.fps, f) for k, f in enumerate(self.files)], window, colour)


class TrajectoryFile(Source):
    """A trajectory text file (TUM, KITTI or EuRoC format, :mod:`focalnav.core.trajectory`)."""

    spec_kind = "traj"

    def __init__(self, path: Path, fmt: str = "tum") -> None:
        super().__init__(path)
        if fmt not in FORMATS:
            raise InputError(f"unknown trajectory format {fmt!r} (known: {', '.join(FORMATS)})")
        self.fmt = fmt

    def trajectory(self) -> Trajectory:
        return read_trajectory(self.path, self.fmt)

    def streams(self) -> tuple[StreamInfo, ...]:
        return (_info("poses", "pose", self.trajectory().timestamps, f"{self.fmt} file"),)

    def read(self, stream: str = "poses", window: TimeWindow | None = None) -> Iterator:
        self.stream(stream)
        return trajectory_records(self.trajectory(), window)


