"""Typed records a reader yields, arrays of many of them (series), and the time window.

One record is one timestamped measurement; every array field is read-only. Timestamps ``t_s``
are seconds in the source's own clock (Unix time for bags, KITTI raw and TUM; time since boot
for PX4 logs; the frame time for videos and KITTI odometry), never shifted by the reader.

Small streams (IMU, attitude, GPS, ranges read from text files or a PX4 log) are read as a
*series*, a frozen dataclass of arrays with a leading axis N; ``series.records()`` yields its
records one by one. Image streams are only ever iterated, one frame at a time.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import ClassVar, TypeVar

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import InputError
from focalnav.core.trajectory import Trajectory

__all__ = [
    "KINDS",
    "WINDOW_TOLERANCE_S",
    "Attitude",
    "AttitudeSeries",
    "GpsFix",
    "GpsSeries",
    "ImageFrame",
    "ImuSample",
    "ImuSeries",
    "OpticalFlow",
    "OpticalFlowSeries",
    "Pose",
    "RangeReading",
    "RangeSeries",
    "StereoFrame",
    "StreamInfo",
    "TimeWindow",
    "poses_to_trajectory",
    "to_rgb8",
    "trajectory_records",
    "windowed",
]

#: The kinds of stream a source may hold, one record type each.
KINDS = ("image", "stereo", "pose", "imu", "attitude", "range", "gps", "flow")


def _frozen(value: object, dtype: type = np.float64) -> np.ndarray:
    arr = np.array(value, dtype=dtype)
    arr.flags.writeable = False
    return arr


# ---------------------------------------------------------------------------- records
@dataclass(frozen=True, eq=False)
class ImageFrame:
    """One camera image.

    Attributes
    ----------
    t_s : float, s
    image : ndarray of shape (H, W), float32, grey levels 0..255 (row, col) from the top-left
        (colour sources are converted with ITU-R BT.601 luma, as :func:`focalnav.core.imageio.load_image`);
        read with ``colour=True``: (H, W, 3) uint8 RGB (grey sources repeated in the 3 channels)
    index : int, the frame's position in its stream (0-based, before any window or stride)
    name : str, where it came from (a file path, ``video.mp4#17``, ``bag:/topic#3``)
    """

    t_s: float
    image: np.ndarray
    index: int
    name: str = ""

    @property
    def stem(self) -> str:
        """A file-name stem for outputs made from this frame: the image file's stem, or
        ``<recording stem>-<index:06d>`` for a frame of a video or bag (``clip-000017``)."""
        base, sep, idx = self.name.rpartition("#")
        if not sep or not idx.isdigit():
            return Path(self.name).stem
        return f"{Path(base.split(':')[0]).stem}-{int(idx):06d}"


@dataclass(frozen=True, eq=False)
class StereoFrame:
    """A left/right pair taken at one time (``left``, ``right``: as :attr:`ImageFrame.image`)."""

    t_s: float
    left: np.ndarray
    right: np.ndarray
    index: int
    name: str = ""


@dataclass(frozen=True, eq=False)
class Pose:
    """A pose: ``position_xyz`` (3,) m and ``quat_wxyz`` (4,) unit quaternion, body2world
    (the frame the source names: camera2world for KITTI, body2world for ground truth)."""

    t_s: float
    position_xyz: np.ndarray
    quat_wxyz: np.ndarray


@dataclass(frozen=True, eq=False)
class ImuSample:
    """``angular_velocity_rad_s`` (3,) rad/s and ``linear_acceleration_m_s2`` (3,) m/s^2
    (specific force), both in the IMU frame; NaN where the source lacks one (TUM's
    accelerometer.txt has no gyro)."""

    t_s: float
    angular_velocity_rad_s: np.ndarray
    linear_acceleration_m_s2: np.ndarray


@dataclass(frozen=True, eq=False)
class Attitude:
    """``quat_wxyz`` (4,) body2world (w, x, y, z) and ``angular_velocity_rad_s`` (3,) body rates
    (NaN when the source has none)."""

    t_s: float
    quat_wxyz: np.ndarray
    angular_velocity_rad_s: np.ndarray


@dataclass(frozen=True, eq=False)
class RangeReading:
    """A distance sensor: ``range_m``; ``min_range_m``/``max_range_m`` the sensor's limits (NaN
    when unknown); ``valid`` False when the source marks the reading invalid or out of limits."""

    t_s: float
    range_m: float
    min_range_m: float
    max_range_m: float
    valid: bool


@dataclass(frozen=True, eq=False)
class GpsFix:
    """``latitude_deg``, ``longitude_deg`` (WGS-84), ``altitude_m`` (above the source's datum:
    mean sea level for PX4 and KITTI, the ellipsoid for NavSatFix), ``fix`` the source's status
    (PX4 ``fix_type``, NavSatFix ``status.status``, KITTI ``navstat``)."""

    t_s: float
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    fix: int


@dataclass(frozen=True, eq=False)
class OpticalFlow:
    """An optical-flow sensor (PX4FLOW-style): ``flow_xy_rad`` (2,) integrated flow over
    ``integration_s``, ``gyro_xyz_rad`` (3,) integrated gyro, ``distance_m`` ground distance
    (NaN when none), ``quality`` 0..255."""

    t_s: float
    flow_xy_rad: np.ndarray
    gyro_xyz_rad: np.ndarray
    integration_s: float
    distance_m: float
    quality: int


Record = ImageFrame | StereoFrame | Pose | ImuSample | Attitude | RangeReading | GpsFix | OpticalFlow


@dataclass(frozen=True)
class StreamInfo:
    """What :func:`focalnav.io.open_source` finds in a source (``focalnav inspect`` prints it).

    Attributes
    ----------
    name : str, the stream's name in its source (a topic, ``image_0``, ``vehicle_attitude``)
    kind : str, one of :data:`KINDS`, or ``"other"`` for a stream no reader decodes
    count : int, records in the stream
    start_s, end_s : float, s, first and last timestamp (NaN when unknown)
    detail : str, the message type, file or image size
    """

    name: str
    kind: str
    count: int
    start_s: float = math.nan
    end_s: float = math.nan
    detail: str = ""

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def rate_hz(self) -> float:
        """Mean rate, (count - 1) / duration (NaN for fewer than two records or no duration)."""
        d = self.duration_s
        return (self.count - 1) / d if self.count > 1 and d > 0 else math.nan


# ---------------------------------------------------------------------------- window
#: Window bounds are inclusive to 1 us: Unix times in float64 carry ~0.2 us of rounding, so a
#: frame exactly at ``start_s`` must not fall out.
WINDOW_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class TimeWindow:
    """Which records of a stream to read.

    ``start_s`` / ``end_s`` (s, inclusive to :data:`WINDOW_TOLERANCE_S`) are measured from the stream's first record when
    ``relative`` (the default: ``TimeWindow(10, 20)`` is the 10th to the 20th second), or in the
    source's own clock otherwise; None is open. Of the records inside, every ``stride``-th is
    kept (the first always). ``max_count`` stops after that many records.
    """

    start_s: float | None = None
    end_s: float | None = None
    stride: int = 1
    max_count: int | None = None
    relative: bool = True

    def __post_init__(self) -> None:
        for name in ("start_s", "end_s"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise InputError(f"TimeWindow.{name} must be finite, got {v}")
        if self.start_s is not None and self.end_s is not None and self.end_s < self.start_s:
            raise InputError(f"TimeWindow: end_s {self.end_s} is before start_s {self.start_s}")
        if isinstance(self.stride, bool) or not isinstance(self.stride, int) or self.stride < 1:
            raise InputError(f"TimeWindow.stride must be a positive integer, got {self.stride!r}")
        if self.max_count is not None and (not isinstance(self.max_count, int) or self.max_count < 0):
            raise InputError(f"TimeWindow.max_count must be a non-negative integer, got {self.max_count!r}")

    @property
    def is_all(self) -> bool:
        return (self.start_s is None and self.end_s is None and self.stride == 1
                and self.max_count is None)

    def mask(self, timestamps_s: np.ndarray) -> np.ndarray:
        """Boolean mask (N,) of the records of a whole series (timestamps in order) kept."""
        t = np.asarray(timestamps_s, float)
        keep = np.ones(len(t), bool)
        if len(t) == 0:
            return keep
        origin = t[0] if self.relative else 0.0
        if self.start_s is not None:
            keep &= t - origin >= self.start_s - WINDOW_TOLERANCE_S
        if self.end_s is not None:
            keep &= t - origin <= self.end_s + WINDOW_TOLERANCE_S
        idx = np.flatnonzero(keep)[::self.stride]
        if self.max_count is not None:
            idx = idx[:self.max_count]
        out = np.zeros(len(t), bool)
        out[idx] = True
        return out


T = TypeVar("T")


def windowed(records: Iterable[T], window: TimeWindow | None) -> Iterator[T]:
    """Lazily keep the records of ``records`` (in time order, each with ``t_s``) inside
    ``window``; stops reading as soon as a record is past ``end_s`` or ``max_count`` is reached,
    so a short window of a long recording reads only its start."""
    if window is None or window.is_all:
        yield from records
        return
    origin: float | None = None if window.relative else 0.0
    inside = 0
    kept = 0
    for rec in records:
        t = float(rec.t_s)  # type: ignore[attr-defined]
        if origin is None:
            origin = t
        if window.start_s is not None and t - origin < window.start_s - WINDOW_TOLERANCE_S:
            continue
        if window.end_s is not None and t - origin > window.end_s + WINDOW_TOLERANCE_S:
            return
        if window.max_count is not None and kept >= window.max_count:
            return
        if inside % window.stride == 0:
            kept += 1
            yield rec
        inside += 1


# ---------------------------------------------------------------------------- series
class _Series:
    """Shared behaviour of the series: a length, a window, records one by one."""

    record_type: ClassVar[type]
    timestamps_s: np.ndarray

    def _check(self, widths: dict[str, int | None]) -> None:
        t = check_real_array(self.timestamps_s, f"{type(self).__name__}.timestamps_s", ndim=1)
        n = len(t)
        object.__setattr__(self, "timestamps_s", _frozen(t))
        for name, width in widths.items():
            raw = np.asarray(getattr(self, name))
            dtype = bool if raw.dtype == np.bool_ else (np.int64 if np.issubdtype(raw.dtype, np.integer) else np.float64)
            arr = _frozen(raw, dtype)
            want = (n,) if width is None else (n, width)
            if arr.shape != want:
                raise InputError(f"{type(self).__name__}.{name} must have shape {want}, got {arr.shape}")
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.timestamps_s)

    def window(self, window: TimeWindow | None):
        """The records inside ``window`` as a series of the same type."""
        if window is None or window.is_all:
            return self
        keep = window.mask(self.timestamps_s)
        return type(self)(**{f.name: getattr(self, f.name)[keep] for f in fields(self)})  # type: ignore[arg-type]

    def records(self) -> Iterator:
        names = [f.name for f in fields(self)]  # type: ignore[arg-type]
        for i in range(len(self)):
            values = [getattr(self, n)[i] for n in names]
            out = [float(values[0])]
            for v in values[1:]:
                out.append(v if isinstance(v, np.ndarray) else v.item())
            yield self.record_type(*out)


@dataclass(frozen=True, eq=False)
class ImuSeries(_Series):
    """N IMU samples: ``timestamps_s`` (N,) s, ``angular_velocity_rad_s`` (N, 3),
    ``linear_acceleration_m_s2`` (N, 3) (see :class:`ImuSample`)."""

    record_type: ClassVar[type] = ImuSample
    timestamps_s: np.ndarray
    angular_velocity_rad_s: np.ndarray
    linear_acceleration_m_s2: np.ndarray

    def __post_init__(self) -> None:
        self._check({"angular_velocity_rad_s": 3, "linear_acceleration_m_s2": 3})


@dataclass(frozen=True, eq=False)
class AttitudeSeries(_Series):
    """N attitudes: ``timestamps_s`` (N,), ``quat_wxyz`` (N, 4), ``angular_velocity_rad_s`` (N, 3)."""

    record_type: ClassVar[type] = Attitude
    timestamps_s: np.ndarray
    quat_wxyz: np.ndarray
    angular_velocity_rad_s: np.ndarray

    def __post_init__(self) -> None:
        self._check({"quat_wxyz": 4, "angular_velocity_rad_s": 3})


@dataclass(frozen=True, eq=False)
class RangeSeries(_Series):
    """N distance readings (see :class:`RangeReading`), each field (N,)."""

    record_type: ClassVar[type] = RangeReading
    timestamps_s: np.ndarray
    range_m: np.ndarray
    min_range_m: np.ndarray
    max_range_m: np.ndarray
    valid: np.ndarray

    def __post_init__(self) -> None:
        self._check({"range_m": None, "min_range_m": None, "max_range_m": None, "valid": None})


@dataclass(frozen=True, eq=False)
class GpsSeries(_Series):
    """N GPS fixes (see :class:`GpsFix`), each field (N,)."""

    record_type: ClassVar[type] = GpsFix
    timestamps_s: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    altitude_m: np.ndarray
    fix: np.ndarray

    def __post_init__(self) -> None:
        self._check({"latitude_deg": None, "longitude_deg": None, "altitude_m": None, "fix": None})


@dataclass(frozen=True, eq=False)
class OpticalFlowSeries(_Series):
    """N optical-flow readings (see :class:`OpticalFlow`): ``flow_xy_rad`` (N, 2),
    ``gyro_xyz_rad`` (N, 3), the rest (N,)."""

    record_type: ClassVar[type] = OpticalFlow
    timestamps_s: np.ndarray
    flow_xy_rad: np.ndarray
    gyro_xyz_rad: np.ndarray
    integration_s: np.ndarray
    distance_m: np.ndarray
    quality: np.ndarray

    def __post_init__(self) -> None:
        self._check({"flow_xy_rad": 2, "gyro_xyz_rad": 3, "integration_s": None,
                     "distance_m": None, "quality": None})


# ---------------------------------------------------------------------------- poses
def trajectory_records(traj: Trajectory, window: TimeWindow | None = None) -> Iterator[Pose]:
    """The poses of ``traj`` inside ``window`` as :class:`Pose` records."""
    keep = np.ones(len(traj), bool) if window is None else window.mask(traj.timestamps)
    for i in np.flatnonzero(keep):
        yield Pose(float(traj.timestamps[i]), traj.positions_xyz[i], traj.quat_wxyz[i])


def poses_to_trajectory(poses: Iterable[Pose], *, what: str = "pose stream") -> Trajectory:
    """Stack :class:`Pose` records (in time order) into a :class:`~focalnav.core.trajectory.Trajectory`.

    Raises InputError naming ``what`` when there are none or two share a timestamp.
    """
    t, p, q = [], [], []
    for pose in poses:
        t.append(pose.t_s)
        p.append(pose.position_xyz)
        q.append(pose.quat_wxyz)
    if not t:
        raise InputError(f"{what}: no poses")
    try:
        return Trajectory(np.array(t), np.array(p).reshape(-1, 3), np.array(q).reshape(-1, 4))
    except InputError as exc:
        raise InputError(f"{what}: {exc}") from None


def to_rgb8(array: np.ndarray, name: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB of a decoded 8-bit image ((H, W) grey, (H, W, 3) RGB or (H, W, 4)
    RGBA); InputError naming ``name`` for anything else (16-bit, float: not colour frames)."""
    a = np.asarray(array)
    if a.dtype != np.uint8:
        raise InputError(f"{name}: expected an 8-bit image for colour frames, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"{name}: expected a grey or colour image, got shape {a.shape}")
    return np.ascontiguousarray(a[..., :3])
