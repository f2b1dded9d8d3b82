"""Episodes as ROS 2 bags (``rosbags``' writer; ``pip install "focalnav[io]"``; no ROS needed).

A ROS 2 bag is a folder (``metadata.yaml`` and one ``.db3`` or ``.mcap`` file). Topics, all
CDR-encoded standard messages so ``ros2 bag play`` / rviz / Foxglove read them as they are:

``/pose`` : ``geometry_msgs/msg/PoseStamped``
    True body2world pose per step, ``header.frame_id = "world"``.
``/tf`` : ``tf2_msgs/msg/TFMessage``
    The same pose as the transform ``world -> base_link``.
``/camera/<name>`` : ``sensor_msgs/msg/Image``
    Each frame, encoded as in the MCAP export (:func:`focalnav.export.mcap_log.image_message`:
    ``mono8``, ``mono16``, ``32FC1``, ``rgb8``, ``rgba8``).
``/sensors/<name>`` : ``sensor_msgs/msg/Imu`` or ``sensor_msgs/msg/Range``
    IMU readings (``gyro_body`` rad/s, ``accel_body`` m/s^2, body frame) and range sensors
    (``range_m``/``distance_m``; an invalid reading is written as NaN, as REP 117 suggests for
    "no return"). Other readings and the ground-truth extras are in the MCAP export only.

Time stamps: the episode's time ``t`` (s) becomes ``t0_ns + round(t * 1e9)`` ns, both the
bag's record time and ``header.stamp``. :mod:`focalnav.io.bag` reads the bag back.
"""

from __future__ import annotations

import base64
import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.export.mcap_log import _RANGE_FIELDS, _ns, _sensor_groups, image_message
from focalnav.world.episode import Episode

__all__ = ["STORAGES", "write_episode_rosbag"]

#: Storage plugins of the bag file inside the folder.
STORAGES = ("sqlite3", "mcap")
_EXTRA = 'pip install "focalnav[io]"'


def _rosbags() -> tuple[Any, Any, Any]:
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InputError(f"writing a ROS 2 bag needs the optional package 'rosbags' ({_EXTRA})") from None
    return Writer, StoragePlugin, get_typestore(Stores.ROS2_HUMBLE)


def write_episode_rosbag(episode: Episode, path: str | os.PathLike[str], *, frames: bool = True,
                         t0_ns: int = 0, storage: str = "sqlite3", overwrite: bool = False) -> Path:
    """Write ``episode`` as a ROS 2 bag folder at ``path`` (topics in the module doc).

    The bag is written under its own name inside a temporary sibling folder and renamed into
    place when complete (its storage file and metadata.yaml name the final folder),
    so ``path`` never holds half a bag; an existing ``path`` is refused unless ``overwrite``
    (then the old bag is removed only after the new one is in place).

    Raises
    ------
    FocalnavError
        ``rosbags`` is missing, ``storage`` is unknown, an image cannot be encoded, or the
        target exists.
    """
    if not isinstance(episode, Episode):
        raise InputError(f"need an Episode, got {type(episode).__name__}")
    if storage not in STORAGES:
        raise InputError(f"unknown bag storage {storage!r} (known: {', '.join(STORAGES)})")
    writer_cls, plugins, store = _rosbags()
    from focalnav.core.output import check_targets, temp_sibling

    path = Path(path)
    if path.is_file() or path.is_symlink():
        raise InputError(f"{path}: exists and is not a folder (a ROS 2 bag is a folder)")
    check_targets(folders=[path], overwrite=overwrite)
    if not path.parent.is_dir():
        raise InputError(f"cannot write {path}: folder {path.parent} does not exist")
    # rosbags names the storage file and metadata after the bag folder, so the bag is built
    # under its final name inside a temporary sibling folder, then moved into place.
    staging = temp_sibling(path)
    staging.mkdir()
    tmp = staging / path.name
    types = store.types
    plugin = plugins.SQLITE3 if storage == "sqlite3" else plugins.MCAP
    try:
        writer = writer_cls(tmp, version=9, storage_plugin=plugin)
        writer.open()
        try:
            _write(writer, types, store, episode, frames=frames, t0_ns=t0_ns)
        finally:
            writer.close()
        if path.exists():  # overwrite: move the old bag aside, put the new one in, drop the old
            old = temp_sibling(path)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return path


def _header(types: Any, ns: int, frame_id: str) -> Any:
    stamp = types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def _vector(types: Any, v: Any) -> Any:
    x, y, z = (float(c) for c in np.asarray(v, np.float64).reshape(3))
    return types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def _write(writer: Any, types: Any, store: Any, episode: Episode, *, frames: bool, t0_ns: int) -> None:
    def conn(topic: str, msgtype: str) -> Any:
        return writer.add_connection(topic, msgtype, typestore=store)

    def put(connection: Any, ns: int, msg: Any) -> None:
        writer.write(connection, ns, store.serialize_cdr(msg, msg.__msgtype__))

    pose_c = conn("/pose", "geometry_msgs/msg/PoseStamped")
    tf_c = conn("/tf", "tf2_msgs/msg/TFMessage")
    sensors: dict[str, tuple[Any, str, dict[str, np.ndarray]]] = {}
    for name, fields in _sensor_groups(episode).items():
        if {"gyro_body", "accel_body"} <= set(fields):
            sensors[name] = (conn(f"/sensors/{name}", "sensor_msgs/msg/Imu"), "imu", fields)
        elif any(f in fields for f in _RANGE_FIELDS):
            sensors[name] = (conn(f"/sensors/{name}", "sensor_msgs/msg/Range"), "range", fields)
    no_cov = np.zeros(9)
    for k, t in enumerate(episode.timestamps):
        ns = _ns(t, t0_ns)
        p = episode.positions_xyz[k]
        w, x, y, z = (float(v) for v in episode.quat_wxyz[k])
        quat = types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)
        point = types["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))
        put(pose_c, ns, types["geometry_msgs/msg/PoseStamped"](
            header=_header(types, ns, "world"), pose=types["geometry_msgs/msg/Pose"](position=point, orientation=quat)))
        tf = types["geometry_msgs/msg/TransformStamped"](
            header=_header(types, ns, "world"), child_frame_id="base_link",
            transform=types["geometry_msgs/msg/Transform"](translation=_vector(types, p), rotation=quat))
        put(tf_c, ns, types["tf2_msgs/msg/TFMessage"](transforms=[tf]))
        for name, (c, kind, fields) in sensors.items():
            if kind == "imu":
                put(c, ns, types["sensor_msgs/msg/Imu"](
                    header=_header(types, ns, name),
                    orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=np.array([-1.0, *[0.0] * 8]),  # orientation unknown
                    angular_velocity=_vector(types, fields["gyro_body"][k]), angular_velocity_covariance=no_cov,
                    linear_acceleration=_vector(types, fields["accel_body"][k]),
                    linear_acceleration_covariance=no_cov))
            else:
                rf = next(f for f in _RANGE_FIELDS if f in fields)
                r = float(fields[rf][k])
                valid = fields.get("valid", fields.get("in_range"))
                if valid is not None and not bool(valid[k]):
                    r = math.nan
                put(c, ns, types["sensor_msgs/msg/Range"](
                    header=_header(types, ns, name), radiation_type=1, field_of_view=0.0,
                    min_range=0.0, max_range=math.inf, range=r))
    if frames:
        for cam, stack in episode.frames.items():
            c = conn(f"/camera/{cam}", "sensor_msgs/msg/Image")
            for img, t in zip(stack, episode.frame_timestamps, strict=True):
                ns = _ns(t, t0_ns)
                m, _ = image_message(img, ns=ns, frame_id=cam)
                put(c, ns, types["sensor_msgs/msg/Image"](
                    header=_header(types, ns, cam), height=m["height"], width=m["width"],
                    encoding=m["encoding"], is_bigendian=0, step=m["step"],
                    data=np.frombuffer(base64.b64decode(m["data"]), np.uint8)))
