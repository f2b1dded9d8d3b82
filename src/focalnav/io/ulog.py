"""PX4 flight logs (ULog, ``.ulg``) through ``pyulog`` (``pip install "focalnav[io]"``).

Topics read (PX4 message definitions; the names of both older and newer firmware are tried):

- attitude: ``vehicle_attitude`` ``q[0..3]`` (w, x, y, z; body FRD -> world NED) and, on older
  firmware, ``rollspeed``/``pitchspeed``/``yawspeed`` (rad/s; NaN where absent);
- IMU: ``sensor_combined`` ``gyro_rad[0..2]`` (rad/s), ``accelerometer_m_s2[0..2]`` (m/s^2),
  body FRD;
- distance sensor: ``distance_sensor`` ``current_distance``/``min_distance``/``max_distance``
  (m), valid when inside the limits and ``signal_quality`` is not 0; without one, the
  estimator's ``vehicle_local_position`` ``dist_bottom`` with ``dist_bottom_valid``;
- GPS: ``vehicle_gps_position`` or ``sensor_gps``: ``lat``/``lon`` (1e-7 deg), ``alt`` (mm, MSL)
  or ``latitude_deg``/``longitude_deg``/``altitude_msl_m``; ``fix_type``;
- local position: ``vehicle_local_position`` ``x, y, z`` (m, NED from the estimator's origin)
  and ``yaw`` (rad) as a pose (rotation about z only);
- optical flow: ``optical_flow`` (``pixel_flow_x_integral``, ``gyro_x_rate_integral``, ...,
  ``integration_timespan`` us, ``ground_distance_m``) or ``sensor_optical_flow``
  (``pixel_flow[0..1]``, ``delta_angle[0..2]``, ``integration_timespan_us``, ``distance_m``).

Timestamps are the log's ``timestamp`` field, microseconds since boot, returned in seconds.
Every function takes a path or a :class:`UlogFile` (parse once, read many topics).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import quat_wxyz_from_matrix, rot_z
from focalnav.core.trajectory import Trajectory
from focalnav.io._deps import require
from focalnav.io.base import Source
from focalnav.io.records import (
    AttitudeSeries,
    GpsSeries,
    ImuSeries,
    OpticalFlowSeries,
    RangeSeries,
    StreamInfo,
    TimeWindow,
    trajectory_records,
)

__all__ = [
    "STREAM_TOPICS",
    "UlogFile",
    "UlogSource",
    "open_ulog",
    "read_attitude",
    "read_distance",
    "read_gps",
    "read_imu",
    "read_local_position",
    "read_optical_flow",
    "read_stream",
    "ulog_streams",
]

#: Stream kind -> the topics that can provide it, in the order tried.
STREAM_TOPICS: dict[str, tuple[str, ...]] = {
    "attitude": ("vehicle_attitude",),
    "imu": ("sensor_combined",),
    "range": ("distance_sensor", "vehicle_local_position"),
    "gps": ("vehicle_gps_position", "sensor_gps"),
    "pose": ("vehicle_local_position",),
    "flow": ("optical_flow", "sensor_optical_flow"),
}


class UlogFile:
    """A parsed ULog: ``topics`` maps ``name`` (``name.N`` for instance N > 0) to its columns."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        pyulog = require("pyulog", f"{self.path}: reading a PX4 log")
        if not self.path.is_file():
            raise InputError(f"{self.path}: no such file" if not self.path.exists()
                             else f"{self.path}: not a regular file")
        try:
            # our own handle: pyulog leaves its own open when it fails
            with open(self.path, "rb") as fh:
                log = pyulog.ULog(fh)
        except Exception as exc:  # pyulog raises ULogException, struct.error, IndexError, ...
            raise InputError(f"{self.path}: not a readable ULog file ({exc})") from None
        self.topics: dict[str, dict[str, np.ndarray]] = {}
        for d in log.data_list:
            key = d.name if d.multi_id == 0 else f"{d.name}.{d.multi_id}"
            self.topics[key] = d.data
        if not self.topics:
            raise InputError(f"{self.path}: ULog file holds no logged data (truncated?)")

    def columns(self, topic: str) -> dict[str, np.ndarray]:
        try:
            return self.topics[topic]
        except KeyError:
            raise InputError(f"{self.path}: no topic {topic!r} in the log"
                             f" (has: {', '.join(sorted(self.topics))})") from None

    def first_topic(self, kind: str) -> str:
        """The first topic in the log that provides stream ``kind`` (see :data:`STREAM_TOPICS`)."""
        for topic in STREAM_TOPICS[kind]:
            if topic in self.topics and (kind != "range" or topic != "vehicle_local_position"
                                         or "dist_bottom" in self.topics[topic]):
                return topic
        raise InputError(f"{self.path}: no {kind} topic in the log (looked for"
                         f" {', '.join(STREAM_TOPICS[kind])}; has: {', '.join(sorted(self.topics))})")


def open_ulog(source: str | os.PathLike[str] | UlogFile) -> UlogFile:
    """``source`` parsed (a :class:`UlogFile` is returned as is). The last few files parsed are
    kept, keyed by path, size and modification time, so the readers called in turn on one log
    (attitude, distance, GPS, flow) parse it once; treat the result as read-only."""
    if isinstance(source, UlogFile):
        return source
    path = Path(source)
    try:
        st = path.resolve().stat()
    except OSError:
        return UlogFile(path)  # its own message for a missing or unreadable file
    return _parsed(str(path.resolve()), st.st_size, st.st_mtime_ns, str(path))


@functools.lru_cache(maxsize=2)
def _parsed(resolved: str, size: int, mtime_ns: int, given: str) -> UlogFile:
    del resolved, size, mtime_ns  # the cache key: the same file, unchanged
    return UlogFile(given)


def _col(log: UlogFile, topic: str, cols: dict[str, np.ndarray], *names: str) -> np.ndarray | None:
    """The first of ``names`` that is a column (float64), or None."""
    for name in names:
        if name in cols:
            return np.asarray(cols[name], np.float64)
    return None


def _need(log: UlogFile, topic: str, cols: dict[str, np.ndarray], *names: str) -> np.ndarray:
    out = _col(log, topic, cols, *names)
    if out is None:
        raise InputError(f"{log.path}: topic {topic!r} has none of the fields {', '.join(names)}")
    return out


def _times(cols: dict[str, np.ndarray]) -> np.ndarray:
    return np.asarray(cols["timestamp"], np.float64) * 1e-6


def read_attitude(source: str | os.PathLike[str] | UlogFile, *, topic: str = "vehicle_attitude",
                  window: TimeWindow | None = None) -> AttitudeSeries:
    """``vehicle_attitude`` as an :class:`AttitudeSeries` (quat_wxyz body FRD -> NED)."""
    log = open_ulog(source)
    cols = log.columns(topic)
    q = np.stack([_need(log, topic, cols, f"q[{i}]") for i in range(4)], axis=1)
    n = len(q)
    nan = np.full(n, np.nan)
    rates = np.stack([_col(log, topic, cols, name) if name in cols else nan
                      for name in ("rollspeed", "pitchspeed", "yawspeed")], axis=1)
    return AttitudeSeries(_times(cols), q, rates).window(window)


def read_imu(source: str | os.PathLike[str] | UlogFile, *, topic: str = "sensor_combined",
             window: TimeWindow | None = None) -> ImuSeries:
    """``sensor_combined`` gyro (rad/s) and accelerometer (m/s^2) as an :class:`ImuSeries`."""
    log = open_ulog(source)
    cols = log.columns(topic)
    gyro = np.stack([_need(log, topic, cols, f"gyro_rad[{i}]") for i in range(3)], axis=1)
    acc = np.stack([_need(log, topic, cols, f"accelerometer_m_s2[{i}]") for i in range(3)], axis=1)
    return ImuSeries(_times(cols), gyro, acc).window(window)


def read_distance(source: str | os.PathLike[str] | UlogFile, *, topic: str | None = None,
                  window: TimeWindow | None = None) -> RangeSeries:
    """Distance to the ground: ``distance_sensor``, else ``vehicle_local_position.dist_bottom``."""
    log = open_ulog(source)
    topic = topic or log.first_topic("range")
    cols = log.columns(topic)
    t = _times(cols)
    if "current_distance" in cols:
        r = _need(log, topic, cols, "current_distance")
        lo = _col(log, topic, cols, "min_distance")
        hi = _col(log, topic, cols, "max_distance")
        lo = np.full(len(r), np.nan) if lo is None else lo
        hi = np.full(len(r), np.nan) if hi is None else hi
        quality = _col(log, topic, cols, "signal_quality")
        valid = np.isfinite(r) & ~(r < lo) & ~(r > hi)
        if quality is not None:  # -1 unknown, 0 invalid, 1..100 quality
            valid &= quality != 0
    else:
        r = _need(log, topic, cols, "dist_bottom")
        flag = _col(log, topic, cols, "dist_bottom_valid")
        valid = np.isfinite(r) & (np.ones(len(r), bool) if flag is None else flag.astype(bool))
        lo = np.full(len(r), np.nan)
        hi = np.full(len(r), np.nan)
    return RangeSeries(t, r, lo, hi, valid).window(window)


def read_gps(source: str | os.PathLike[str] | UlogFile, *, topic: str | None = None,
             window: TimeWindow | None = None) -> GpsSeries:
    """GPS fixes (``vehicle_gps_position`` or ``sensor_gps``) as a :class:`GpsSeries`."""
    log = open_ulog(source)
    topic = topic or log.first_topic("gps")
    cols = log.columns(topic)
    if "latitude_deg" in cols:
        lat = _need(log, topic, cols, "latitude_deg")
        lon = _need(log, topic, cols, "longitude_deg")
        alt = _need(log, topic, cols, "altitude_msl_m")
    else:
        lat = _need(log, topic, cols, "lat") * 1e-7
        lon = _need(log, topic, cols, "lon") * 1e-7
        alt = _need(log, topic, cols, "alt") * 1e-3
    fix = _col(log, topic, cols, "fix_type")
    fix = np.zeros(len(lat), np.int64) if fix is None else fix.astype(np.int64)
    return GpsSeries(_times(cols), lat, lon, alt, fix).window(window)


def read_local_position(source: str | os.PathLike[str] | UlogFile, *,
                        topic: str = "vehicle_local_position",
                        window: TimeWindow | None = None) -> Trajectory:
    """``vehicle_local_position`` x, y, z (m, NED) with the rotation of ``yaw`` about z."""
    log = open_ulog(source)
    cols = log.columns(topic)
    t = _times(cols)
    p = np.stack([_need(log, topic, cols, k) for k in ("x", "y", "z")], axis=1)
    yaw = _col(log, topic, cols, "yaw")
    yaw = np.zeros(len(t)) if yaw is None else np.where(np.isfinite(yaw), yaw, 0.0)
    q = np.array([quat_wxyz_from_matrix(rot_z(float(a))) for a in yaw]).reshape(-1, 4)
    keep = np.ones(len(t), bool) if window is None else window.mask(t)
    try:
        return Trajectory(t[keep], p[keep], q[keep])
    except InputError as exc:
        raise InputError(f"{log.path}: topic {topic!r}: {exc}") from None


def read_optical_flow(source: str | os.PathLike[str] | UlogFile, *, topic: str | None = None,
                      window: TimeWindow | None = None) -> OpticalFlowSeries:
    """Optical-flow sensor readings (``optical_flow`` or ``sensor_optical_flow``)."""
    log = open_ulog(source)
    topic = topic or log.first_topic("flow")
    cols = log.columns(topic)
    t = _times(cols)
    n = len(t)
    if "pixel_flow_x_integral" in cols:
        flow = np.stack([_need(log, topic, cols, f"pixel_flow_{a}_integral") for a in "xy"], axis=1)
        gyro = np.stack([_need(log, topic, cols, f"gyro_{a}_rate_integral") for a in "xyz"], axis=1)
        span = _need(log, topic, cols, "integration_timespan") * 1e-6
        dist = _col(log, topic, cols, "ground_distance_m")
    else:
        flow = np.stack([_need(log, topic, cols, f"pixel_flow[{i}]") for i in range(2)], axis=1)
        gyro = np.stack([_need(log, topic, cols, f"delta_angle[{i}]") for i in range(3)], axis=1)
        span = _need(log, topic, cols, "integration_timespan_us") * 1e-6
        dist = _col(log, topic, cols, "distance_m")
    dist = np.full(n, np.nan) if dist is None else dist
    quality = _col(log, topic, cols, "quality")
    quality = np.zeros(n, np.int64) if quality is None else quality.astype(np.int64)
    return OpticalFlowSeries(t, flow, gyro, span, dist, quality).window(window)


_READERS: dict[str, Any] = {
    "attitude": read_attitude, "imu": read_imu, "range": read_distance, "gps": read_gps,
    "pose": read_local_position, "flow": read_optical_flow,
}


def _kind_of(topic: str) -> str:
    base = topic.split(".")[0]
    for kind, topics in STREAM_TOPICS.items():
        if base in topics and kind != "range":
            return kind
    return "range" if base == "distance_sensor" else "other"


def ulog_streams(source: str | os.PathLike[str] | UlogFile) -> tuple[StreamInfo, ...]:
    """Every topic of the log with its count and time span; ``kind`` is the stream a reader of
    this module makes of it (``vehicle_local_position`` is a pose; its ``dist_bottom`` is also
    read as a range when the log has no ``distance_sensor``)."""
    log = open_ulog(source)
    out = []
    for name in sorted(log.topics):
        t = _times(log.topics[name])
        out.append(StreamInfo(name, _kind_of(name), len(t),
                              float(t[0]) if len(t) else math.nan,
                              float(t[-1]) if len(t) else math.nan,
                              f"{len(log.topics[name]) - 1} fields"))
    return tuple(out)


def read_stream(source: str | os.PathLike[str] | UlogFile, topic: str,
                window: TimeWindow | None = None, *, kind: str | None = None) -> Iterator:
    """The records of ``topic`` (a stream of :func:`ulog_streams`) inside ``window``."""
    log = open_ulog(source)
    log.columns(topic)
    kind = kind or _kind_of(topic)
    if kind not in _READERS:
        raise InputError(f"{log.path}: topic {topic!r} is not a stream focalnav reads"
                         f" (readable: {', '.join(sorted({t for ts in STREAM_TOPICS.values() for t in ts}))})")
    base = topic.split(".")[0]
    if kind == "range" and base == "vehicle_local_position":
        return read_distance(log, topic=topic, window=window).records()
    series = _READERS[kind](log, topic=topic, window=window)
    if isinstance(series, Trajectory):
        return trajectory_records(series)
    return series.records()


class UlogSource(Source):
    """A PX4 log as a :class:`~focalnav.io.base.Source`: its topics are the streams."""

    spec_kind = "ulog"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.log = UlogFile(path)

    def streams(self) -> tuple[StreamInfo, ...]:
        return ulog_streams(self.log)

    def read(self, stream: str, window: TimeWindow | None = None) -> Iterator:
        return read_stream(self.log, self.stream(stream).name, window)
