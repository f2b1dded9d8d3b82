"""MCAP logs of episodes in ROS 2's profile: ``ros2msg`` schemas, CDR-encoded standard messages.

``focalnav export EPISODE.npz --mcap OUT.mcap --mcap-profile ros2``. The file's profile is
``ros2``, each schema is the message's full ``.msg`` definition (dependencies after ``====``
lines, as rosbag2 writes them) and each message is CDR (little-endian), so ROS 2 tools
(``ros2 bag`` with the MCAP storage plugin, rviz through it, Foxglove, ``mcap-ros2-support``)
read it without focalnav. Messages are built and serialised with ``rosbags``' ROS 2 Humble type
store (``pip install "focalnav[io]"``), the container is written with ``mcap``
(``pip install "focalnav[mcap]"``).

Topics
------
``/pose`` : ``geometry_msgs/msg/PoseStamped``
    True body2world pose per step, ``header.frame_id = "world"``.
``/tf`` : ``tf2_msgs/msg/TFMessage``
    The same pose as the transform ``world -> base_link``.
``/tf_static`` : ``tf2_msgs/msg/TFMessage``
    One message at the first step holding every mount: ``base_link -> <camera view>`` (optical
    frame: x right, y down, z forward) and ``base_link -> <sensor>`` where the sensor's
    configuration gives its mount (as in the Foxglove profile,
    :func:`focalnav.export.mcap_log.camera_mounts`).
``/camera/<name>/image/compressed`` : ``sensor_msgs/msg/CompressedImage``
    Each frame as PNG (:func:`focalnav.export.mcap_log.encode_png`; float frames scaled once per
    stack so the brightest value is 255, the factor in the channel metadata ``png_scale``).
    ``format`` follows ``compressed_image_transport``: ``"<encoding>; png compressed"`` with
    the encoding OpenCV decodes it to (``mono8``, ``mono16``, ``bgr8``, ``bgra8``).
``/camera/<name>/camera_info`` : ``sensor_msgs/msg/CameraInfo``
    The scenario camera's pinhole intrinsics per frame (``plumb_bob``, no distortion); only
    where the episode's scenario is known and its frames have the camera's size.
``/sensors/<gps>`` : ``sensor_msgs/msg/NavSatFix``
    Each fresh GPS fix as latitude/longitude/altitude about ``datum``
    (:func:`focalnav.export.mcap_log.enu_to_geodetic`), diagonal covariance from the receiver.
``/sensors/<mocap>`` : ``geometry_msgs/msg/PoseStamped``
    Motion-capture poses in ``world``.
``/sensors/<imu>`` : ``sensor_msgs/msg/Imu``
    ``gyro_body`` rad/s, ``accel_body`` m/s^2 in the sensor's frame; orientation unknown
    (``orientation_covariance[0] = -1``, as the message's definition asks).
``/sensors/<range>`` : ``sensor_msgs/msg/Range``
    Sonar (``ULTRASOUND``), IR and laser rangefinders (``INFRARED``); an invalid reading is
    NaN (REP 117: "no return").

Other readings and the per-step ground truth have no standard ROS 2 message: they are in the
default (Foxglove JSON) profile only. The episode's metadata is the MCAP metadata record
``focalnav.episode`` (values as JSON text). Time stamps: ``t0_ns + round(t * 1e9)`` ns, both the
MCAP log time and ``header.stamp``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.export.mcap_log import (
    _RANGE_FIELDS,
    DEFAULT_DATUM,
    _atomic_open,
    _episode_cameras,
    _episode_sensors,
    _finish_atomic,
    _Log,
    _mcap,
    _ns,
    encode_png,
    enu_to_geodetic,
    float_png_scale,
)
from focalnav.world.episode import Episode

__all__ = ["ROS2_TOPIC_TYPES", "png_format", "write_episode_mcap_ros2"]

#: Message type of each kind of topic this module writes.
ROS2_TOPIC_TYPES = {
    "pose": "geometry_msgs/msg/PoseStamped", "tf": "tf2_msgs/msg/TFMessage",
    "image": "sensor_msgs/msg/CompressedImage", "camera_info": "sensor_msgs/msg/CameraInfo",
    "gps": "sensor_msgs/msg/NavSatFix", "imu": "sensor_msgs/msg/Imu", "range": "sensor_msgs/msg/Range",
}
_ULTRASOUND, _INFRARED = 0, 1  # sensor_msgs/msg/Range radiation types
_STATUS_FIX, _SERVICE_GPS = 0, 1  # sensor_msgs/msg/NavSatStatus
_COV_UNKNOWN, _COV_DIAGONAL_KNOWN = 0, 2  # sensor_msgs/msg/NavSatFix covariance types


def _typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError("the ros2 MCAP profile needs the optional package 'rosbags'"
                         ' (pip install "focalnav[io]")') from None
    return get_typestore(Stores.ROS2_HUMBLE)


def png_format(stack: np.ndarray) -> str:
    """``CompressedImage.format`` of a frame stack's PNGs (``compressed_image_transport``'s
    ``"<encoding>; png compressed"``, the encoding being what OpenCV decodes the PNG to).

    Parameters
    ----------
    stack : ndarray of shape (N, H, W) or (N, H, W, C), C in (1, 3, 4)
    """
    a = np.asarray(stack)
    channels = a.shape[3] if a.ndim == 4 else 1
    if channels == 1:
        enc = "mono16" if a.dtype == np.uint16 else "mono8"
    else:
        enc = "bgr8" if channels == 3 else "bgra8"
    return f"{enc}; png compressed"


def _ros2_log(fh: Any, writer_cls: Any, store: Any) -> _Log:
    """An MCAP writer in the ``ros2`` profile: each message type's ``.msg`` definition as its
    ``ros2msg`` schema, messages CDR-serialised by ``store``."""
    return _Log(fh, writer_cls, profile="ros2", schema_encoding="ros2msg", message_encoding="cdr",
                schema_data=lambda msgtype: store.generate_msgdef(msgtype, ros_version=2)[0].encode(),
                encode=lambda msg: bytes(store.serialize_cdr(msg, msg.__msgtype__)))


class _Msgs:
    """Builders of the ROS 2 messages (``rosbags`` dataclasses) this module writes."""

    def __init__(self, store: Any) -> None:
        self.t = store.types

    def header(self, ns: int, frame_id: str) -> Any:
        stamp = self.t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def vector(self, v: Any) -> Any:
        x, y, z = (float(c) for c in np.asarray(v, np.float64).reshape(3))
        return self.t["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def quat(self, q_wxyz: Any) -> Any:
        w, x, y, z = (float(c) for c in np.asarray(q_wxyz, np.float64).reshape(4))
        return self.t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)

    def pose(self, ns: int, frame_id: str, p: Any, q_wxyz: Any) -> Any:
        x, y, z = (float(c) for c in np.asarray(p, np.float64).reshape(3))
        return self.t["geometry_msgs/msg/PoseStamped"](
            header=self.header(ns, frame_id), pose=self.t["geometry_msgs/msg/Pose"](
                position=self.t["geometry_msgs/msg/Point"](x=x, y=y, z=z), orientation=self.quat(q_wxyz)))

    def transform(self, ns: int, parent: str, child: str, p: Any, q_wxyz: Any) -> Any:
        return self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child,
            transform=self.t["geometry_msgs/msg/Transform"](translation=self.vector(p), rotation=self.quat(q_wxyz)))

    def tf(self, transforms: list[Any]) -> Any:
        return self.t["tf2_msgs/msg/TFMessage"](transforms=transforms)


def write_episode_mcap_ros2(episode: Episode, path: str | Path, *, frames: bool = True, t0_ns: int = 0,
                            overwrite: bool = False,
                            datum: tuple[float, float, float] = DEFAULT_DATUM) -> Path:
    """Write ``episode`` as a ROS 2 profile MCAP file (topics in the module docstring).

    Parameters
    ----------
    episode : Episode
    path : str or Path
        Written atomically; an existing file is refused unless ``overwrite``.
    frames : bool
        Include the camera frames and their ``camera_info``.
    t0_ns : int
        Time (ns since the Unix epoch) of the episode's t = 0; ``header.stamp.sec`` is an
        int32, so times must fall before 2038.
    datum : (latitude deg, longitude deg, altitude m) of the world origin for GPS fixes

    Returns
    -------
    Path

    Raises
    ------
    FocalnavError
        ``mcap`` or ``rosbags`` is missing, the datum is invalid, an image cannot be encoded,
        a time does not fit ROS 2's int32 seconds, or the target exists.
    """
    from focalnav.core.geometry import quat_wxyz_from_matrix

    if not isinstance(episode, Episode):
        raise InputError(f"need an Episode, got {type(episode).__name__}")
    writer_cls, _ = _mcap()
    store = _typestore()
    enu_to_geodetic(np.zeros((1, 3)), datum)  # checks the datum before anything is written
    stamps = [_ns(t, t0_ns) for t in episode.timestamps]
    fstamps = [_ns(t, t0_ns) for t in episode.frame_timestamps] if frames else []
    late = max([*stamps, *fstamps], default=0)
    if late // 1_000_000_000 >= 2**31:
        raise InputError(f"time {late} ns does not fit ROS 2's int32 seconds (give a smaller t0_ns)")
    m = _Msgs(store)
    path = Path(path)
    tmp, fh = _atomic_open(path, overwrite)
    ok = False
    try:
        log = _ros2_log(fh, writer_cls, store)
        log.w.add_metadata("focalnav.episode", {
            k: json.dumps(v, sort_keys=True) for k, v in episode.metadata.items()})
        pose_ch = log.channel("/pose", ROS2_TOPIC_TYPES["pose"])
        tf_ch = log.channel("/tf", ROS2_TOPIC_TYPES["tf"])
        per_step: list[tuple[int, int | None, str, dict[str, np.ndarray]]] = []  # (channel, Range radiation type or None for an IMU, name, fields)
        mounts: dict[str, Any] = {}
        for name, fields, kind, config, mount in _episode_sensors(episode):
            if mount is not None:
                mounts[name] = mount
            topic = f"/sensors/{name}"
            if kind == "GPS" and "position_xyz" in fields:
                _write_gps(log, m, log.channel(topic, ROS2_TOPIC_TYPES["gps"], {"sensor_type": kind}),
                           name, fields, config, stamps, datum)
            elif kind == "MotionCapture" and {"position_xyz", "quat_wxyz"} <= set(fields):
                ch = log.channel(topic, ROS2_TOPIC_TYPES["pose"], {"sensor_type": kind})
                for k, ns in enumerate(stamps):
                    log.add(ch, ns, m.pose(ns, "world", fields["position_xyz"][k], fields["quat_wxyz"][k]))
            elif {"gyro_body", "accel_body"} <= set(fields):
                per_step.append((log.channel(topic, ROS2_TOPIC_TYPES["imu"], {"sensor_type": kind}),
                                 None, name, fields))
            elif any(f in fields for f in _RANGE_FIELDS):
                radiation = _ULTRASOUND if kind == "Sonar" else _INFRARED
                ch = log.channel(topic, ROS2_TOPIC_TYPES["range"], {"sensor_type": kind})
                per_step.append((ch, radiation, name, fields))
        cameras = _episode_cameras(episode)
        if stamps and (cameras or mounts):
            statics = [m.transform(stamps[0], "base_link", child, pose.translation,
                                   quat_wxyz_from_matrix(pose.rotation))
                       for child, pose in [*((c, mc[1]) for c, mc in cameras.items()), *mounts.items()]]
            log.add(log.channel("/tf_static", ROS2_TOPIC_TYPES["tf"]), stamps[0], m.tf(statics))
        no_cov = np.zeros(9)
        for k, ns in enumerate(stamps):
            p, q = episode.positions_xyz[k], episode.quat_wxyz[k]
            log.add(pose_ch, ns, m.pose(ns, "world", p, q))
            log.add(tf_ch, ns, m.tf([m.transform(ns, "world", "base_link", p, q)]))
            for ch, radiation, name, fields in per_step:
                if radiation is None:
                    log.add(ch, ns, m.t["sensor_msgs/msg/Imu"](
                        header=m.header(ns, name), orientation=m.quat((1.0, 0.0, 0.0, 0.0)),
                        orientation_covariance=np.array([-1.0, *[0.0] * 8]),  # orientation unknown
                        angular_velocity=m.vector(fields["gyro_body"][k]), angular_velocity_covariance=no_cov,
                        linear_acceleration=m.vector(fields["accel_body"][k]),
                        linear_acceleration_covariance=no_cov))
                else:
                    r = float(fields[next(f for f in _RANGE_FIELDS if f in fields)][k])
                    valid = fields.get("valid", fields.get("in_range"))
                    if valid is not None and not bool(valid[k]):
                        r = math.nan
                    log.add(ch, ns, m.t["sensor_msgs/msg/Range"](
                        header=m.header(ns, name), radiation_type=radiation, field_of_view=0.0,
                        min_range=0.0, max_range=math.inf, range=r))
        if frames:
            for cam, stack in episode.frames.items():
                _write_frames(log, m, cam, stack, fstamps, cameras.get(cam))
        log.finish()
        ok = True
    finally:
        _finish_atomic(tmp, fh, path, ok)
    return path


def _write_gps(log: _Log, m: _Msgs, ch: int, name: str, fields: Mapping[str, np.ndarray],
               cfg: Mapping[str, Any], stamps: list[int], datum: tuple[float, float, float]) -> None:
    h2 = float(cfg.get("horizontal_std_m", 0.0)) ** 2
    v2 = float(cfg.get("vertical_std_m", 0.0)) ** 2
    fresh = np.asarray(fields.get("fresh", np.ones(len(stamps), bool)), bool)
    geo = enu_to_geodetic(fields["position_xyz"], datum)
    status = m.t["sensor_msgs/msg/NavSatStatus"](status=_STATUS_FIX, service=_SERVICE_GPS)
    cov = np.array([h2, 0.0, 0.0, 0.0, h2, 0.0, 0.0, 0.0, v2])
    for k in np.flatnonzero(fresh):
        lat, lon, alt = (float(v) for v in geo[k])
        log.add(ch, stamps[k], m.t["sensor_msgs/msg/NavSatFix"](
            header=m.header(stamps[k], name), status=status, latitude=lat, longitude=lon, altitude=alt,
            position_covariance=cov, position_covariance_type=_COV_DIAGONAL_KNOWN if cfg else _COV_UNKNOWN))


def _write_frames(log: _Log, m: _Msgs, cam: str, stack: np.ndarray, fstamps: list[int],
                  mount: tuple[Any, Any] | None) -> None:
    is_float = np.issubdtype(stack.dtype, np.floating)
    scale = float_png_scale(stack) if is_float else None
    meta = {"lossy": "true" if is_float else "false", "dtype": str(stack.dtype)}
    if scale is not None:
        meta["png_scale"] = repr(scale)
    ch = log.channel(f"/camera/{cam}/image/compressed", ROS2_TOPIC_TYPES["image"], meta)
    fmt = png_format(stack)
    for img, ns in zip(stack, fstamps, strict=True):
        log.add(ch, ns, m.t["sensor_msgs/msg/CompressedImage"](
            header=m.header(ns, cam), format=fmt,
            data=np.frombuffer(encode_png(img, scale=scale), np.uint8)))
    if mount is None:
        return
    camera = mount[0]
    k = np.asarray(camera.K, np.float64)
    info_ch = log.channel(f"/camera/{cam}/camera_info", ROS2_TOPIC_TYPES["camera_info"])
    roi = m.t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    for ns in fstamps:
        log.add(info_ch, ns, m.t["sensor_msgs/msg/CameraInfo"](
            header=m.header(ns, cam), height=int(camera.height), width=int(camera.width),
            distortion_model="plumb_bob", d=np.zeros(5), k=k.ravel(), r=np.eye(3).ravel(),
            p=np.hstack([k, np.zeros((3, 1))]).ravel(), binning_x=0, binning_y=0, roi=roi))
