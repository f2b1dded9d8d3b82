"""ROS 1 bags (``.bag``) and ROS 2 bags (a folder with ``metadata.yaml`` and ``.db3``/``.mcap``
files) through ``rosbags`` (``pip install "focalnav[io]"``; no ROS install needed).

Topics decoded (by message type; ROS 1 names are the same without ``msg/``):

- ``sensor_msgs/msg/Image`` (``mono8``, ``mono16``, ``8UC1``, ``16UC1``, ``rgb8``, ``bgr8``,
  ``rgba8``, ``bgra8``, ``32FC1``) and ``sensor_msgs/msg/CompressedImage`` (JPEG/PNG, decoded
  with OpenCV) -> :class:`~focalnav.io.records.ImageFrame` (grey);
- ``sensor_msgs/msg/Imu`` -> ImuSample; ``sensor_msgs/msg/NavSatFix`` -> GpsFix;
  ``sensor_msgs/msg/Range`` -> RangeReading;
- ``geometry_msgs/msg/PoseStamped``, ``Pose``, ``PoseWithCovarianceStamped``,
  ``TransformStamped`` and ``nav_msgs/msg/Odometry`` -> Pose.

A record's time is its ``header.stamp`` when the message has a non-zero one, else the time the
bag recorded it. Messages are read and decoded one at a time.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import to_grey
from focalnav.io._deps import require
from focalnav.io.base import Source
from focalnav.io.records import (
    GpsFix,
    ImageFrame,
    ImuSample,
    Pose,
    RangeReading,
    StreamInfo,
    TimeWindow,
    to_rgb8,
    windowed,
)

__all__ = ["MSG_KINDS", "RosBag", "image_from_msg"]

#: Message type -> stream kind.
MSG_KINDS: dict[str, str] = {
    "sensor_msgs/msg/Image": "image",
    "sensor_msgs/msg/CompressedImage": "image",
    "sensor_msgs/msg/Imu": "imu",
    "sensor_msgs/msg/NavSatFix": "gps",
    "sensor_msgs/msg/Range": "range",
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/Pose": "pose",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose",
    "geometry_msgs/msg/TransformStamped": "pose",
    "nav_msgs/msg/Odometry": "pose",
}

_ENCODINGS: dict[str, tuple[Any, int]] = {
    "mono8": (np.uint8, 1), "8uc1": (np.uint8, 1), "mono16": (np.uint16, 1), "16uc1": (np.uint16, 1),
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
    "8uc3": (np.uint8, 3), "32fc1": (np.float32, 1),
}


def image_from_msg(msg: Any, name: str, *, colour: bool = False) -> np.ndarray:
    """(H, W) float32 grey levels of a ``sensor_msgs`` Image or CompressedImage message, or
    with ``colour`` (H, W, 3) uint8 RGB (8-bit encodings only)."""
    if hasattr(msg, "encoding"):
        enc = msg.encoding.lower()
        if enc not in _ENCODINGS:
            raise InputError(f"{name}: image encoding {msg.encoding!r} is not supported"
                             f" (supported: {', '.join(sorted(_ENCODINGS))})")
        dtype, channels = _ENCODINGS[enc]
        dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
        row_bytes = msg.width * channels * dt.itemsize
        data = np.asarray(msg.data, np.uint8)
        if msg.step < row_bytes or len(data) < msg.step * msg.height:
            raise InputError(f"{name}: image data is {len(data)} bytes, too short for"
                             f" {msg.height} rows of {msg.step} bytes ({msg.width} x {enc})")
        rows = data[:msg.step * msg.height].reshape(msg.height, msg.step)[:, :row_bytes]
        arr = np.ascontiguousarray(rows).view(dt).reshape(msg.height, msg.width, channels)
        arr = arr.astype(arr.dtype.newbyteorder("="))
        if enc.startswith("bgr"):
            arr = arr[..., [2, 1, 0, *([3] if channels == 4 else [])]]
        if colour:
            return to_rgb8(arr, name)
        return to_grey(arr if channels > 1 else arr[..., 0], name)
    cv2 = require("cv2", f"{name}: decoding a CompressedImage")
    buf = np.asarray(msg.data, np.uint8)
    arr = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if len(buf) else None
    if arr is None:
        raise InputError(f"{name}: compressed image ({msg.format!r}) could not be decoded")
    if arr.ndim == 3:
        arr = arr[..., [2, 1, 0, 3][:arr.shape[2]]]  # OpenCV's BGR(A) -> RGB(A)
    return to_rgb8(arr, name) if colour else to_grey(arr, name)


def _stamp(msg: Any, bag_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None:
        s = header.stamp
        if s.sec or s.nanosec:
            return s.sec + s.nanosec * 1e-9
    return bag_ns * 1e-9


def _vec(v: Any) -> np.ndarray:
    return np.array([v.x, v.y, v.z], np.float64)


def _pose_of(msg: Any, msgtype: str) -> tuple[Any, Any]:
    if msgtype == "geometry_msgs/msg/Pose":
        return msg.position, msg.orientation
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return msg.transform.translation, msg.transform.rotation
    pose = msg.pose.pose if msgtype in ("geometry_msgs/msg/PoseWithCovarianceStamped",
                                        "nav_msgs/msg/Odometry") else msg.pose
    return pose.position, pose.orientation


def _record(msg: Any, msgtype: str, bag_ns: int, index: int, name: str, colour: bool = False) -> Any:
    t = _stamp(msg, bag_ns)
    kind = MSG_KINDS[msgtype]
    if kind == "image":
        return ImageFrame(t, image_from_msg(msg, f"{name}#{index}", colour=colour), index, f"{name}#{index}")
    if kind == "pose":
        p, q = _pose_of(msg, msgtype)
        return Pose(t, _vec(p), np.array([q.w, q.x, q.y, q.z], np.float64))
    if kind == "imu":
        return ImuSample(t, _vec(msg.angular_velocity), _vec(msg.linear_acceleration))
    if kind == "gps":
        return GpsFix(t, float(msg.latitude), float(msg.longitude), float(msg.altitude), int(msg.status.status))
    r, lo, hi = float(msg.range), float(msg.min_range), float(msg.max_range)
    return RangeReading(t, r, lo, hi, bool(math.isfinite(r) and lo <= r <= hi))


class RosBag(Source):
    """A ROS 1 or ROS 2 bag; streams are its topics (names as in the bag)."""

    spec_kind = "bag"

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such bag")
        if self.path.is_file() and self.path.suffix in (".db3", ".mcap") \
                and (self.path.parent / "metadata.yaml").is_file():
            self.path = self.path.parent  # a ROS 2 bag is its folder
        if self.path.is_dir() and not (self.path / "metadata.yaml").is_file():
            raise InputError(f"{self.path}: a folder but not a ROS 2 bag (no metadata.yaml)")
        self._info: tuple[StreamInfo, ...] | None = None

    def _reader(self) -> Any:
        highlevel = require("rosbags.highlevel", f"{self.path}: reading a ROS bag")
        try:
            reader = highlevel.AnyReader([self.path])
            reader.open()
        except Exception as exc:  # rosbags raises its own ReaderError / AnyReaderError family
            raise InputError(f"{self.path}: not a readable ROS bag ({exc})") from None
        return reader

    def topics(self) -> dict[str, tuple[str, int]]:
        """{topic: (message type, count)} from the bag's index (no message is read)."""
        reader = self._reader()
        try:
            topics: dict[str, tuple[str, int]] = {}
            for conn in reader.connections:
                _, n = topics.get(conn.topic, (conn.msgtype, 0))
                topics[conn.topic] = (conn.msgtype, n + conn.msgcount)
        finally:
            reader.close()
        return topics

    def stream(self, name: str) -> StreamInfo:
        """The topic ``name`` (leading ``/`` optional); no time span (that needs a pass)."""
        topics = self.topics()
        for candidate in (name, name.lstrip("/"), "/" + name.lstrip("/")):
            if candidate in topics:
                msgtype, n = topics[candidate]
                return StreamInfo(candidate, MSG_KINDS.get(msgtype, "other"), n, detail=msgtype)
        raise InputError(f"{self.path}: no topic {name!r} (has: {', '.join(sorted(topics)) or 'none'})")

    def streams(self) -> tuple[StreamInfo, ...]:
        """Topics with counts, types and time spans (the times the bag recorded, not header
        stamps): from a ROS 1 bag's index, else from one pass over the messages (not decoded)."""
        if self._info is None:
            reader = self._reader()
            try:
                first: dict[str, int] = {}
                last: dict[str, int] = {}
                topics: dict[str, tuple[str, int]] = {}
                indexed = True
                for conn in reader.connections:
                    _, n = topics.get(conn.topic, (conn.msgtype, 0))
                    topics[conn.topic] = (conn.msgtype, n + conn.msgcount)
                    index = getattr(getattr(conn, "owner", None), "indexes", {}).get(conn.id)
                    if index is None:
                        indexed = False
                    elif index:
                        times = [e.time for e in index]
                        first[conn.topic] = min(first.get(conn.topic, times[0]), min(times))
                        last[conn.topic] = max(last.get(conn.topic, times[-1]), max(times))
                if not indexed:
                    first.clear()
                    last.clear()
                    for conn, t_ns, _ in reader.messages():
                        first.setdefault(conn.topic, t_ns)
                        last[conn.topic] = t_ns
            finally:
                reader.close()
            self._info = tuple(
                StreamInfo(topic, MSG_KINDS.get(msgtype, "other"), n,
                           first[topic] * 1e-9 if topic in first else math.nan,
                           last[topic] * 1e-9 if topic in last else math.nan, msgtype)
                for topic, (msgtype, n) in sorted(topics.items()))
        return self._info

    def read(self, stream: str, window: TimeWindow | None = None, *, colour: bool = False) -> Iterator:
        info = self.stream(stream)
        if info.kind == "other":
            raise InputError(f"{self.path}: topic {info.name!r} is {info.detail}, which focalnav does"
                             f" not decode (decoded: {', '.join(sorted(MSG_KINDS))})")
        return windowed(self._messages(info.name, colour), window)

    def _messages(self, topic: str, colour: bool = False) -> Iterator:
        reader = self._reader()
        try:
            conns = [c for c in reader.connections if c.topic == topic]
            for index, (conn, t_ns, raw) in enumerate(reader.messages(connections=conns)):
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as exc:
                    raise InputError(f"{self.path}: message {index} of {topic!r} does not decode"
                                     f" as {conn.msgtype} ({exc})") from None
                yield _record(msg, conn.msgtype, t_ns, index, f"{self.path}:{topic}", colour)
        finally:
            reader.close()
