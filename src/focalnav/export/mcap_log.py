"""MCAP logs of episodes and run folders, readable by Foxglove (``pip install "focalnav[mcap]"``).

Messages are JSON (``message_encoding="json"``) with JSON schemas (``encoding="jsonschema"``).
Where Foxglove has a standard schema it is used, so its 3D, image, plot and log panels show them
without configuration; other readings use small ``focalnav.*`` schemas shaped like ROS
``sensor_msgs`` (Foxglove plots any of their fields).

Episode topics (:func:`write_episode_mcap`)
-------------------------------------------
``/pose`` : ``foxglove.PoseInFrame``
    True body2world pose per step, ``frame_id = "world"``; positions m, quaternion (x, y, z, w).
``/tf`` : ``foxglove.FrameTransform``
    The same pose as the transform ``world -> base_link`` (so the 3D panel follows the vehicle).
``/tf_static`` : ``foxglove.FrameTransform``
    The mounts, once at the first time stamp: ``base_link -> <camera view>`` (the camera's
    optical frame: x right, y down, z forward) for every camera of the episode's scenario, and
    ``base_link -> <sensor>`` for every sensor whose configuration gives its mount.
``/camera/<name>`` : ``foxglove.CompressedImage`` (default) or ``foxglove.RawImage``
    Each recorded frame. Compressed (``images="png"``): lossless PNG of uint8 (grey, RGB, RGBA)
    and uint16 frames; bool frames as 0/255; float frames (linear irradiance) scaled by one
    factor per channel so the stack's brightest finite value is 255, rounded to 8 bits (channel
    metadata ``png_scale``: pixel = round(value * png_scale); ``lossy = "true"``). Raw
    (``images="raw"``): ``mono8``/``rgb8``/``rgba8``, ``mono16``, ``32FC1`` (little-endian
    float32; float64 stored as float32; float colour clipped to [0, 1] as ``rgb8``), bit exact
    for float32 and integer frames but about 7 times larger.
``/camera/<name>/calibration`` : ``foxglove.CameraCalibration``
    The pinhole intrinsics of the scenario's camera (``K``, ``P``, no distortion), one per
    frame, ``frame_id`` the camera view; absent when the episode's scenario is unknown.
``/sensors/gps`` : ``foxglove.LocationFix``
    Each new GPS fix (``fresh``) as latitude/longitude/altitude about ``datum`` (the world
    origin; ENU metres converted on the WGS84 ellipsoid's local radii of curvature, mm-exact
    over the scenarios' few hundred metres), with the receiver's diagonal covariance; the raw
    readings (ENU ``position_xyz`` per step) stay on ``/sensors/gps/readings``.
``/sensors/mocap`` : ``foxglove.PoseInFrame``
    Motion-capture poses (``position_xyz``, ``quat_wxyz``), ``frame_id = "world"``.
``/sensors/<name>`` : ``focalnav.Imu``, ``focalnav.Range`` or ``focalnav.Readings`` (others)
    IMU: ``angular_velocity`` (rad/s) and ``linear_acceleration`` (m/s^2, specific force) as
    ``{x, y, z}`` in the body frame plus ``rpy`` (rad). Rangefinders, sonar and IR sensors:
    ``range`` (m) and ``valid``. Every other field of the reading is under ``fields``.
``/truth`` : ``focalnav.Truth``
    Per-step ground truth and commands (``fields``: name -> number or list).

Run-folder topics (:func:`write_run_mcap`)
------------------------------------------
``/log`` : ``foxglove.Log``
    Each entry of ``log.txt`` (tracebacks joined to their entry); level ERROR for failures,
    WARNING for dead workers, INFO otherwise.
``/results`` : ``focalnav.TrialResult``
    One message per stored trial (at its finish time): status, error, seed, params, elapsed
    time and its metrics with the paper's values and gaps.

Time stamps: an episode's time ``t`` (s) becomes ``t0_ns + round(t * 1e9)`` ns (MCAP log and
publish time, and the message's ``timestamp`` ``{sec, nsec}``). JSON has no NaN or infinity:
non-finite numbers are written as ``null``. The episode's metadata, and a run's meta table and
runs, are MCAP metadata records (``focalnav.episode``; ``focalnav.run``), values as JSON text.
"""

from __future__ import annotations

import base64
import json
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from focalnav import __version__
from focalnav.core.errors import FocalnavError, InputError
from focalnav.experiments.store import STORE_NAME, ResultStore
from focalnav.world.episode import Episode

_TIME = {"type": "object", "title": "time", "properties": {
    "sec": {"type": "integer", "minimum": 0},
    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = {"type": "object", "title": "foxglove.Vector3", "properties": {
    k: {"type": "number"} for k in ("x", "y", "z")}}
_QUAT = {"type": "object", "title": "foxglove.Quaternion", "properties": {
    k: {"type": "number"} for k in ("x", "y", "z", "w")}}
_POSE = {"type": "object", "title": "foxglove.Pose",
         "properties": {"position": _VEC3, "orientation": _QUAT}}
_FIELDS = {"type": "object", "description": "field name -> number, bool, null or list",
           "additionalProperties": True}

#: JSON schemas by name (Foxglove's own for ``foxglove.*``, trimmed to what is written).
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame", "type": "object",
        "description": "A timestamped pose for an object or reference frame in 3D space",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}},
    "foxglove.FrameTransform": {
        "title": "foxglove.FrameTransform", "type": "object",
        "description": "A transform between two reference frames in 3D space",
        "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                       "child_frame_id": {"type": "string"}, "translation": _VEC3,
                       "rotation": _QUAT}},
    "foxglove.RawImage": {
        "title": "foxglove.RawImage", "type": "object", "description": "A raw image",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "width": {"type": "integer", "minimum": 0},
                       "height": {"type": "integer", "minimum": 0},
                       "encoding": {"type": "string"}, "step": {"type": "integer", "minimum": 0},
                       "data": {"type": "string", "contentEncoding": "base64"}}},
    "foxglove.CompressedImage": {
        "title": "foxglove.CompressedImage", "type": "object",
        "description": "A compressed image",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "data": {"type": "string", "contentEncoding": "base64"},
                       "format": {"type": "string", "description": "Image format: webp, jpeg or png"}}},
    "foxglove.CameraCalibration": {
        "title": "foxglove.CameraCalibration", "type": "object",
        "description": "Camera calibration parameters",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "width": {"type": "integer", "minimum": 0},
                       "height": {"type": "integer", "minimum": 0},
                       "distortion_model": {"type": "string"},
                       "D": {"type": "array", "items": {"type": "number"}},
                       "K": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
                       "R": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
                       "P": {"type": "array", "items": {"type": "number"}, "minItems": 12, "maxItems": 12}}},
    "foxglove.LocationFix": {
        "title": "foxglove.LocationFix", "type": "object",
        "description": "A navigation satellite fix for any Global Navigation Satellite System",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "latitude": {"type": "number"}, "longitude": {"type": "number"},
                       "altitude": {"type": "number"},
                       "position_covariance": {"type": "array", "items": {"type": "number"},
                                               "minItems": 9, "maxItems": 9},
                       "position_covariance_type": {
                           "type": "integer", "enum": [0, 1, 2, 3],
                           "description": "0 unknown, 1 approximated, 2 diagonal known, 3 known"}}},
    "foxglove.Log": {
        "title": "foxglove.Log", "type": "object", "description": "A log message",
        "properties": {"timestamp": _TIME,
                       "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5],
                                 "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
                       "message": {"type": "string"}, "name": {"type": "string"},
                       "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}}},
    "focalnav.Imu": {
        "title": "focalnav.Imu", "type": "object",
        "description": "IMU reading in the body frame (like sensor_msgs/Imu)",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "angular_velocity": _VEC3, "linear_acceleration": _VEC3, "rpy": _VEC3,
                       "fields": _FIELDS}},
    "focalnav.Range": {
        "title": "focalnav.Range", "type": "object",
        "description": "One range reading, m (like sensor_msgs/Range)",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "range": {"type": ["number", "null"]}, "valid": {"type": "boolean"},
                       "fields": _FIELDS}},
    "focalnav.Readings": {
        "title": "focalnav.Readings", "type": "object",
        "description": "A sensor's reading fields",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "fields": _FIELDS}},
    "focalnav.Truth": {
        "title": "focalnav.Truth", "type": "object",
        "description": "Ground truth and commands of one simulation step",
        "properties": {"timestamp": _TIME, "fields": _FIELDS}},
    "focalnav.TrialResult": {
        "title": "focalnav.TrialResult", "type": "object",
        "description": "One stored trial of an experiment run",
        "properties": {"timestamp": _TIME, "experiment_id": {"type": "string"},
                       "trial_key": {"type": "string"}, "status": {"type": "string"},
                       "error": {"type": ["string", "null"]}, "seed": {"type": "integer"},
                       "params": {"type": "object"}, "elapsed_s": {"type": "number"},
                       "metrics": {"type": "array", "items": {"type": "object", "properties": {
                           "name": {"type": "string"}, "value": {"type": ["number", "null"]},
                           "unit": {"type": "string"}, "paper": {"type": ["number", "null"]},
                           "gap": {"type": ["number", "null"]}, "note": {"type": "string"}}}}}},
}

LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
#: Geodetic position (latitude deg, longitude deg, altitude m) given to the world origin when
#: GPS fixes become LocationFix messages: an arbitrary open field (the simulation has none).
DEFAULT_DATUM = (51.4779, -0.0015, 45.0)
_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3
_IMU_FIELDS = ("gyro_body", "accel_body", "rpy")
_RANGE_FIELDS = ("range_m", "distance_m")
_RANGE_TYPES = {"IRProximity", "Sonar", "LaserRangefinder"}


def _mcap() -> tuple[Any, Any]:
    try:
        from mcap.reader import make_reader
        from mcap.writer import Writer
    except ImportError:
        raise FocalnavError('MCAP export needs the mcap package: pip install "focalnav[mcap]"') \
            from None
    return Writer, make_reader


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _plain(value: Any) -> Any:
    """JSON-ready: numpy scalars/arrays to Python, non-finite floats to None."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()] if value.ndim else _plain(value.item())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def _vec3(v: Any) -> dict[str, Any]:
    x, y, z = (_plain(c) for c in np.asarray(v, dtype=np.float64).reshape(3))
    return {"x": x, "y": y, "z": z}


def image_message(image: np.ndarray, *, ns: int, frame_id: str) -> tuple[dict[str, Any], bool]:
    """A ``foxglove.RawImage`` message of ``image`` and whether the conversion lost anything.

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, C) with C in (1, 3, 4)
        uint8, uint16, bool or float (see the module docstring for the encodings).
    ns : int
        Time stamp, ns.
    frame_id : str

    Raises
    ------
    InputError
        Another shape or dtype.
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise InputError(f"cannot export an image of shape {a.shape} (need (H, W) or (H, W, 3|4))")
    lossy = False
    if a.dtype == np.bool_:
        a = a.astype(np.uint8) * 255
    if a.ndim == 2:
        if a.dtype == np.uint8:
            enc = "mono8"
        elif a.dtype == np.uint16:
            a, enc = a.astype("<u2"), "mono16"
        elif np.issubdtype(a.dtype, np.floating):
            lossy = a.dtype.itemsize > 4
            a, enc = a.astype("<f4"), "32FC1"
        else:
            raise InputError(f"cannot export a grey image of dtype {a.dtype}")
    else:
        if np.issubdtype(a.dtype, np.floating):
            a, lossy = np.round(np.clip(np.nan_to_num(a), 0.0, 1.0) * 255).astype(np.uint8), True
        if a.dtype != np.uint8:
            raise InputError(f"cannot export a colour image of dtype {a.dtype}")
        enc = "rgb8" if a.shape[2] == 3 else "rgba8"
    a = np.ascontiguousarray(a)
    h, w = a.shape[:2]
    return ({"timestamp": _stamp(ns), "frame_id": frame_id, "width": int(w), "height": int(h),
             "encoding": enc, "step": int(a.strides[0]),
             "data": base64.b64encode(a.tobytes()).decode("ascii")}, lossy)


def decode_image(message: Mapping[str, Any]) -> np.ndarray:
    """The array of a ``foxglove.RawImage`` JSON message (the encodings this module writes).

    Returns
    -------
    ndarray of shape (height, width) or (height, width, 3|4)
    """
    dtypes = {"mono8": ("u1", 1), "mono16": ("<u2", 1), "32FC1": ("<f4", 1), "rgb8": ("u1", 3),
              "rgba8": ("u1", 4)}
    enc = message["encoding"]
    if enc not in dtypes:
        raise InputError(f"unsupported image encoding {enc!r}")
    dtype, c = dtypes[enc]
    h, w = int(message["height"]), int(message["width"])
    a = np.frombuffer(base64.b64decode(message["data"]), dtype=dtype)
    a = a.reshape((h, w) if c == 1 else (h, w, c))
    return a.astype(a.dtype.newbyteorder("="))


def enu_to_geodetic(xyz: np.ndarray, datum: tuple[float, float, float] = DEFAULT_DATUM) -> np.ndarray:
    """Latitude (deg), longitude (deg), altitude (m) of ENU positions about ``datum``.

    Parameters
    ----------
    xyz : ndarray of shape (N, 3), m, world frame (x east, y north, z up), origin at ``datum``
    datum : (latitude deg, longitude deg, altitude m) of the world origin

    Returns
    -------
    ndarray of shape (N, 3): latitude, longitude, altitude

    The local tangent plane about the datum, scaled by the WGS84 meridian and prime-vertical
    radii of curvature there: off by well under a millimetre within 1 km.
    """
    p = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    lat0, lon0, alt0 = (float(v) for v in datum)
    if not (-89.0 <= lat0 <= 89.0 and -180.0 <= lon0 <= 180.0 and math.isfinite(alt0)):
        raise InputError(f"datum must be (latitude in [-89, 89], longitude in [-180, 180], altitude), got {datum}")
    s2 = math.sin(math.radians(lat0)) ** 2
    r_meridian = _WGS84_A * (1 - _WGS84_E2) / (1 - _WGS84_E2 * s2) ** 1.5
    r_prime = _WGS84_A / math.sqrt(1 - _WGS84_E2 * s2)
    lat = lat0 + np.degrees(p[:, 1] / r_meridian)
    lon = lon0 + np.degrees(p[:, 0] / (r_prime * math.cos(math.radians(lat0))))
    return np.stack([lat, lon, alt0 + p[:, 2]], axis=1)


def png_message(image: np.ndarray, *, ns: int, frame_id: str, scale: float | None = None) -> dict[str, Any]:
    """A ``foxglove.CompressedImage`` PNG message of ``image`` (:func:`encode_png`)."""
    return {"timestamp": _stamp(ns), "frame_id": frame_id, "format": "png",
            "data": base64.b64encode(encode_png(image, scale=scale)).decode("ascii")}


def encode_png(image: np.ndarray, *, scale: float | None = None) -> bytes:
    """PNG bytes of ``image`` (RGB(A) order in the file, as PNG stores it).

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, C) with C in (1, 3, 4)
        uint8 or uint16 (lossless), bool (0/255), or float with ``scale`` (pixel =
        round(value * scale) clipped to 0..255; grey or RGB).
    scale : float, needed for float images

    Raises
    ------
    InputError
        Another shape or dtype, or a float image without a finite scale > 0.
    """
    import cv2

    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)) or 0 in a.shape:
        raise InputError(f"cannot export an image of shape {a.shape} (need (H, W) or (H, W, 3|4))")
    if a.dtype == np.bool_:
        a = a.astype(np.uint8) * 255
    elif np.issubdtype(a.dtype, np.floating):
        if scale is None or not (math.isfinite(scale) and scale > 0):
            raise InputError(f"a float image needs a finite scale > 0, got {scale!r}")
        a = np.clip(np.round(np.nan_to_num(a.astype(np.float64), nan=0.0) * scale), 0, 255).astype(np.uint8)
    elif a.dtype not in (np.uint8, np.uint16):
        raise InputError(f"cannot export an image of dtype {a.dtype}")
    if a.ndim == 3:  # OpenCV writes BGR(A)
        a = a[:, :, [2, 1, 0]] if a.shape[2] == 3 else a[:, :, [2, 1, 0, 3]]
    ok, data = cv2.imencode(".png", np.ascontiguousarray(a))
    if not ok:  # pragma: no cover - OpenCV failing on a uint8/uint16 image
        raise InputError(f"could not encode a {a.shape} {a.dtype} frame as PNG")
    return data.tobytes()


def decode_png_message(message: Mapping[str, Any]) -> np.ndarray:
    """The array of a PNG ``foxglove.CompressedImage`` message: (H, W) or (H, W, 3|4), RGB
    order, uint8 or uint16."""
    import cv2

    if message.get("format") != "png":
        raise InputError(f"unsupported compressed image format {message.get('format')!r}")
    a = cv2.imdecode(np.frombuffer(base64.b64decode(message["data"]), np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise InputError("corrupt PNG image data")
    if a.ndim == 3:
        a = a[:, :, [2, 1, 0]] if a.shape[2] == 3 else a[:, :, [2, 1, 0, 3]]
    return a


def float_png_scale(stack: np.ndarray) -> float:
    """The factor that maps a float frame stack's brightest finite value to 255 (1 for an
    all-zero or all-non-finite stack)."""
    finite = np.asarray(stack, dtype=np.float64)[np.isfinite(stack)]
    top = float(finite.max()) if finite.size else 0.0
    return 255.0 / top if top > 0 else 1.0


def _transform(ns: int, parent: str, child: str, pose: Any) -> dict[str, Any]:
    from focalnav.core.geometry import quat_wxyz_from_matrix

    w, x, y, z = (float(v) for v in quat_wxyz_from_matrix(pose.rotation))
    t = np.asarray(pose.translation, dtype=float)
    return {"timestamp": _stamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": float(t[0]), "y": float(t[1]), "z": float(t[2])},
            "rotation": {"x": x, "y": y, "z": z, "w": w}}


def camera_mounts(scenario_id: Any) -> dict[str, tuple[Any, Any]]:
    """``{view name: (Camera, cam2body Pose)}`` of a scenario's cameras (stereo rigs as
    ``<name>-left``/``<name>-right``, half a baseline either side of the mount along camera
    x); empty for an unknown scenario id."""
    from focalnav.core.errors import ConfigError
    from focalnav.core.geometry import Pose
    from focalnav.world.camera import Camera
    from focalnav.world.scenarios import get_scenario

    try:
        scenario = get_scenario(str(scenario_id))
    except ConfigError:
        return {}
    out: dict[str, tuple[Any, Any]] = {}
    for m in scenario.cameras:
        camera = Camera(m.width, m.height, m.fov_deg)
        if m.baseline_m:
            for side, sign in (("left", -1.0), ("right", 1.0)):
                out[f"{m.name}-{side}"] = (camera, m.cam2body.compose(
                    Pose(np.eye(3), [sign * m.baseline_m / 2, 0.0, 0.0])))
        else:
            out[m.name] = (camera, m.cam2body)
    return out


def calibration_message(camera: Any, *, ns: int, frame_id: str) -> dict[str, Any]:
    """``foxglove.CameraCalibration`` of a pinhole :class:`~focalnav.world.camera.Camera`."""
    k = camera.K
    p = np.hstack([k, np.zeros((3, 1))])
    return {"timestamp": _stamp(ns), "frame_id": frame_id, "width": int(camera.width),
            "height": int(camera.height), "distortion_model": "plumb_bob", "D": [0.0] * 5,
            "K": [float(v) for v in k.ravel()], "R": [float(v) for v in np.eye(3).ravel()],
            "P": [float(v) for v in p.ravel()]}


def _sensor_mount(config: Any) -> Any:
    from focalnav.core.geometry import Pose

    if not isinstance(config, Mapping) or "mount_xyz" not in config:
        return None
    roll, pitch, yaw = np.radians(config.get("mount_rpy_deg", (0.0, 0.0, 0.0)))
    return Pose.from_xyz_rpy(*(float(v) for v in config["mount_xyz"]), roll=roll, pitch=pitch, yaw=yaw)


class _Log:
    """An MCAP writer with schemas and channels registered on first use.

    The defaults are the Foxglove JSON profile; the ROS 2 profile
    (:mod:`focalnav.export.mcap_ros2`) passes ``ros2msg`` schemas and a CDR encoder.
    ``schema_data(name) -> bytes`` gives a schema's text, ``encode(message) -> bytes`` a message's.
    """

    def __init__(self, fh: Any, writer_cls: Any, *, profile: str = "", schema_encoding: str = "jsonschema",
                 message_encoding: str = "json", schema_data: Callable[[str], bytes] | None = None,
                 encode: Callable[[Any], bytes] | None = None) -> None:
        self.w = writer_cls(fh)
        self.w.start(profile=profile, library=f"focalnav {__version__}")
        self.schema_encoding, self.message_encoding = schema_encoding, message_encoding
        self.schema_data = schema_data or (lambda name: json.dumps(SCHEMAS[name], sort_keys=True).encode())
        self.encode = encode or (
            lambda m: json.dumps(m, allow_nan=False, separators=(",", ":")).encode())
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.seq: dict[int, int] = {}

    def channel(self, topic: str, schema: str, metadata: Mapping[str, str] | None = None) -> int:
        if topic not in self.channels:
            if schema not in self.schemas:
                self.schemas[schema] = self.w.register_schema(
                    name=schema, encoding=self.schema_encoding, data=self.schema_data(schema))
            self.channels[topic] = self.w.register_channel(
                topic=topic, message_encoding=self.message_encoding, schema_id=self.schemas[schema],
                metadata=dict(metadata or {}))
        return self.channels[topic]

    def add(self, channel: int, ns: int, message: Any) -> None:
        seq = self.seq.get(channel, 0)
        self.seq[channel] = seq + 1
        self.w.add_message(channel_id=channel, log_time=ns, data=self.encode(message), publish_time=ns,
                           sequence=seq)

    def finish(self) -> None:
        self.w.finish()


def _ns(t: float, t0_ns: int) -> int:
    ns = int(t0_ns) + round(float(t) * 1e9)
    if ns < 0:
        raise InputError(f"time {t} s is before the MCAP epoch (give t0_ns)")
    return ns


def _sensor_groups(episode: Episode) -> dict[str, dict[str, np.ndarray]]:
    groups: dict[str, dict[str, np.ndarray]] = {}
    for key, arr in episode.readings.items():
        name, _, fld = key.partition(".")
        groups.setdefault(name, {})[fld] = arr
    return groups


def _episode_sensors(episode: Episode) -> list[tuple[str, dict[str, np.ndarray], str, dict[str, Any], Any]]:
    """(name, fields, type, config, sensor-to-body mount or None) of each sensor with readings,
    for both MCAP profiles."""
    meta = dict(episode.metadata.get("sensors", {}) or {})
    out = []
    for name, fields in _sensor_groups(episode).items():
        info = meta.get(name) if isinstance(meta.get(name), Mapping) else {}
        out.append((name, fields, str(info.get("type", "")), dict(info.get("config") or {}),
                    _sensor_mount(info.get("config"))))
    return out


def _episode_cameras(episode: Episode) -> dict[str, tuple[Any, Any]]:
    """The scenario's camera mounts (:func:`camera_mounts`) of the views whose frames are that
    camera's size (a view's calibration and mount only apply then)."""
    return {cam: mc for cam, mc in camera_mounts(episode.metadata.get("scenario")).items()
            if cam in episode.frames and episode.frames[cam].shape[1:3] == (mc[0].height, mc[0].width)}


def _atomic_open(path: Path, overwrite: bool) -> tuple[Path, Any]:
    import os

    from focalnav.core.output import check_targets, temp_sibling

    check_targets([path], overwrite=overwrite)
    if not path.parent.is_dir():
        raise InputError(f"cannot write {path}: folder {path.parent} does not exist")
    tmp = temp_sibling(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    return tmp, os.fdopen(os.open(tmp, flags, 0o666), "wb")


def _finish_atomic(tmp: Path, fh: Any, path: Path, ok: bool) -> None:
    import os

    try:
        if ok:
            fh.flush()
            os.fsync(fh.fileno())
        fh.close()
        if ok:
            os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_episode_mcap(episode: Episode, path: str | Path, *, frames: bool = True,
                       t0_ns: int = 0, overwrite: bool = False, images: str = "png",
                       datum: tuple[float, float, float] = DEFAULT_DATUM) -> Path:
    """Write ``episode`` as an MCAP file (topics in the module docstring); returns ``path``.

    Parameters
    ----------
    episode : Episode
    path : str or Path
        Written atomically (temporary file, fsync, rename); an existing file is refused
        unless ``overwrite`` (:mod:`focalnav.core.output`).
    frames : bool
        Include the camera frames (``/camera/<name>``).
    t0_ns : int
        Time (ns since the Unix epoch) of the episode's t = 0.
    images : "png" or "raw"
        ``foxglove.CompressedImage`` PNG frames (8-bit for float frames) or bit-exact
        ``foxglove.RawImage`` frames (module docstring).
    datum : (latitude deg, longitude deg, altitude m) of the world origin for GPS fixes

    Raises
    ------
    FocalnavError
        The ``mcap`` package is missing, or an image cannot be encoded.
    """
    writer_cls, _ = _mcap()
    if not isinstance(episode, Episode):
        raise InputError(f"need an Episode, got {type(episode).__name__}")
    if images not in ("png", "raw"):
        raise InputError(f"images must be 'png' or 'raw', got {images!r}")
    enu_to_geodetic(np.zeros((1, 3)), datum)  # checks the datum before anything is written
    path = Path(path)
    tmp, fh = _atomic_open(path, overwrite)
    ok = False
    try:
        log = _Log(fh, writer_cls)
        log.w.add_metadata("focalnav.episode", {
            k: json.dumps(v, sort_keys=True) for k, v in episode.metadata.items()})
        stamps = [_ns(t, t0_ns) for t in episode.timestamps]
        pose_ch = log.channel("/pose", "foxglove.PoseInFrame")
        tf_ch = log.channel("/tf", "foxglove.FrameTransform")
        sensors = _episode_sensors(episode)
        groups = {name: fields for name, fields, *_ in sensors}
        configs = {name: config for name, _, _, config, _ in sensors}
        sensor_ch: dict[str, tuple[int, str]] = {}
        mounts: dict[str, Any] = {}
        special: dict[str, tuple[int, str]] = {}  # GPS and motion capture: Foxglove's own schemas
        for name, fields, kind, _config, mount in sensors:
            if mount is not None:
                mounts[name] = mount
            if kind == "GPS" and "position_xyz" in fields:
                special[name] = (log.channel(f"/sensors/{name}", "foxglove.LocationFix",
                                             {"sensor_type": kind, "datum": json.dumps(list(datum))}),
                                 "foxglove.LocationFix")
            elif kind == "MotionCapture" and {"position_xyz", "quat_wxyz"} <= set(fields):
                special[name] = (log.channel(f"/sensors/{name}", "foxglove.PoseInFrame",
                                             {"sensor_type": kind}), "foxglove.PoseInFrame")
                continue  # the pose is the whole reading
            topic = f"/sensors/{name}/readings" if name in special else f"/sensors/{name}"
            if kind == "IMU" or {"gyro_body", "accel_body"} <= set(fields):
                schema = "focalnav.Imu"
            elif kind in _RANGE_TYPES or any(f in fields for f in _RANGE_FIELDS):
                schema = "focalnav.Range"
            else:
                schema = "focalnav.Readings"
            sensor_ch[name] = (log.channel(topic, schema, {"sensor_type": kind}), schema)
        truth_ch = log.channel("/truth", "focalnav.Truth") if episode.truth else None
        cameras = _episode_cameras(episode)
        if stamps and (cameras or mounts):
            static_ch = log.channel("/tf_static", "foxglove.FrameTransform")
            for child, (_camera, cam2body) in cameras.items():
                log.add(static_ch, stamps[0], _transform(stamps[0], "base_link", child, cam2body))
            for child, sensor2body in mounts.items():
                log.add(static_ch, stamps[0], _transform(stamps[0], "base_link", child, sensor2body))
        for name, (ch, schema) in special.items():
            fields = groups[name]
            if schema == "foxglove.LocationFix":
                cfg = configs[name]
                h2, v2 = float(cfg.get("horizontal_std_m", 0.0)) ** 2, float(cfg.get("vertical_std_m", 0.0)) ** 2
                fresh = np.asarray(fields.get("fresh", np.ones(len(stamps), bool)), bool)
                geo = enu_to_geodetic(fields["position_xyz"], datum)
                for k in np.flatnonzero(fresh):
                    lat, lon, alt = (float(v) for v in geo[k])
                    log.add(ch, stamps[k], {"timestamp": _stamp(stamps[k]), "frame_id": name,
                                            "latitude": lat, "longitude": lon, "altitude": alt,
                                            "position_covariance": [h2, 0.0, 0.0, 0.0, h2, 0.0, 0.0, 0.0, v2],
                                            "position_covariance_type": 2 if cfg else 0})
            else:
                for k, ns in enumerate(stamps):
                    p = fields["position_xyz"][k]
                    w, x, y, z = (float(v) for v in fields["quat_wxyz"][k])
                    log.add(ch, ns, {"timestamp": _stamp(ns), "frame_id": "world", "pose": {
                        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                        "orientation": {"x": x, "y": y, "z": z, "w": w}}})
        for k, ns in enumerate(stamps):
            p = episode.positions_xyz[k]
            w, x, y, z = (float(v) for v in episode.quat_wxyz[k])
            pos = {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}
            quat = {"x": x, "y": y, "z": z, "w": w}
            log.add(pose_ch, ns, {"timestamp": _stamp(ns), "frame_id": "world",
                                  "pose": {"position": pos, "orientation": quat}})
            log.add(tf_ch, ns, {"timestamp": _stamp(ns), "parent_frame_id": "world",
                                "child_frame_id": "base_link", "translation": pos,
                                "rotation": quat})
            for name, fields in groups.items():
                if name not in sensor_ch:
                    continue
                ch, schema = sensor_ch[name]
                values = {f: _plain(a[k]) for f, a in fields.items()}
                msg: dict[str, Any] = {"timestamp": _stamp(ns), "frame_id": name}
                if schema == "focalnav.Imu":
                    msg["angular_velocity"] = _vec3(fields["gyro_body"][k])
                    msg["linear_acceleration"] = _vec3(fields["accel_body"][k])
                    if "rpy" in fields:
                        msg["rpy"] = _vec3(fields["rpy"][k])
                    values = {f: v for f, v in values.items() if f not in _IMU_FIELDS}
                elif schema == "focalnav.Range":
                    rf = next((f for f in _RANGE_FIELDS if f in fields), "")
                    msg["range"] = values.pop(rf, None)
                    vf = "valid" if "valid" in values else "in_range" if "in_range" in values else ""
                    msg["valid"] = bool(values.pop(vf)) if vf else msg["range"] is not None
                msg["fields"] = values
                log.add(ch, ns, msg)
            if truth_ch is not None:
                log.add(truth_ch, ns, {"timestamp": _stamp(ns), "fields": {
                    f: _plain(a[k]) for f, a in episode.truth.items()}})
        if frames:
            fstamps = [_ns(t, t0_ns) for t in episode.frame_timestamps]
            for cam, stack in episode.frames.items():
                if images == "raw":
                    msgs = [image_message(img, ns=ns, frame_id=cam) for img, ns in zip(stack, fstamps, strict=True)]
                    lossy = any(lossy for _, lossy in msgs)
                    ch = log.channel(f"/camera/{cam}", "foxglove.RawImage",
                                     {"lossy": "true" if lossy else "false",
                                      "dtype": str(stack.dtype)})
                    for (m, _), ns in zip(msgs, fstamps, strict=True):
                        log.add(ch, ns, m)
                else:
                    is_float = np.issubdtype(stack.dtype, np.floating)
                    scale = float_png_scale(stack) if is_float else None
                    meta = {"lossy": "true" if is_float else "false", "dtype": str(stack.dtype)}
                    if scale is not None:
                        meta["png_scale"] = repr(scale)
                    ch = log.channel(f"/camera/{cam}", "foxglove.CompressedImage", meta)
                    for img, ns in zip(stack, fstamps, strict=True):
                        log.add(ch, ns, png_message(img, ns=ns, frame_id=cam, scale=scale))
                if cam in cameras:
                    cal_ch = log.channel(f"/camera/{cam}/calibration", "foxglove.CameraCalibration")
                    for ns in fstamps:
                        log.add(cal_ch, ns, calibration_message(cameras[cam][0], ns=ns, frame_id=cam))
        log.finish()
        ok = True
    finally:
        _finish_atomic(tmp, fh, path, ok)
    return path


_LOG_LINE = re.compile(r"^(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}Z) (.*)$")


def _iso_ns(text: str) -> int:
    dt = datetime.strptime(text, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC)
    return int(dt.timestamp()) * 1_000_000_000


def _log_entries(lines: Iterable[str]) -> list[tuple[int, str]]:
    """(time ns, text) per entry of log.txt; a traceback (which the runner writes one
    time-stamped line at a time) is joined to the entry before it."""
    entries: list[tuple[int, str]] = []
    in_tb = False
    for line in lines:
        m = _LOG_LINE.match(line.rstrip("\n"))
        if not m:
            if entries:  # a line without a time stamp continues the entry before it
                entries[-1] = (entries[-1][0], entries[-1][1] + "\n" + line.rstrip("\n"))
            continue
        ns, text = _iso_ns(m.group(1)), m.group(2)
        joins = entries and (text.startswith("Traceback (") or (in_tb and (
            text[:1].isspace() or text.startswith("During handling") or not text.strip())))
        if entries and (joins or in_tb):
            # inside a traceback: indented frames, then the final "Error: message" line ends it
            entries[-1] = (entries[-1][0], entries[-1][1] + "\n" + text)
            in_tb = bool(joins)
        else:
            entries.append((ns, text))
    return entries


def _level(message: str) -> int:
    first = message.split("\n", 1)[0]
    if "FAILED" in first or first.startswith("run aborted") or ") failed: " in first:
        return LOG_LEVELS["error"]
    if "died" in first or "interrupted" in first:
        return LOG_LEVELS["warning"]
    return LOG_LEVELS["info"]


def write_run_mcap(run_dir: str | Path, path: str | Path, *, overwrite: bool = False) -> Path:
    """Write a run folder's log and stored trials as an MCAP file (``/log``, ``/results``;
    see the module docstring); returns ``path``.

    Raises
    ------
    FocalnavError
        ``run_dir`` holds no results store (or a corrupt one), or ``mcap`` is missing.
    """
    from focalnav.core.output import check_targets
    from focalnav.core.textio import read_text

    run_dir, path = Path(run_dir), Path(path)
    check_targets([path], overwrite=overwrite)  # before reading the store
    writer_cls, _ = _mcap()
    store_path = run_dir / STORE_NAME
    if not store_path.is_file():
        raise InputError(f"{run_dir}: not a run folder (no {STORE_NAME})")
    with ResultStore.open(store_path, readonly=True) as store:
        meta = store.meta()
        runs = store.runs()
        trials = list(store.iter_trials())
        rows: dict[tuple[str, str], list[Any]] = {}
        for r in store.rows():
            rows.setdefault((r.experiment_id, r.trial_key), []).append(r)
    log_file = run_dir / "log.txt"
    entries = _log_entries(read_text(log_file, what="run log").splitlines()) \
        if log_file.is_file() else []
    tmp, fh = _atomic_open(path, overwrite)
    ok = False
    try:
        log = _Log(fh, writer_cls)
        log.w.add_metadata("focalnav.run", {
            "meta": json.dumps(meta, sort_keys=True),
            "runs": json.dumps([r.__dict__ for r in runs], sort_keys=True)})
        ch = log.channel("/log", "foxglove.Log")
        for ns, message in entries:
            log.add(ch, ns, {"timestamp": _stamp(ns), "level": _level(message),
                             "message": message, "name": "focalnav", "file": "log.txt",
                             "line": 0})
        ch = log.channel("/results", "focalnav.TrialResult")
        for t in sorted(trials, key=lambda t: (t.finished, t.experiment_id, t.trial_key)):
            ns = _iso_ns(t.finished)
            log.add(ch, ns, {
                "timestamp": _stamp(ns), "experiment_id": t.experiment_id,
                "trial_key": t.trial_key, "status": t.status, "error": t.error,
                "seed": t.seed, "params": _plain(dict(t.params)), "elapsed_s": t.elapsed_s,
                "metrics": [{"name": r.metric, "value": _plain(r.value), "unit": r.unit,
                             "paper": _plain(r.paper), "gap": _plain(r.gap), "note": r.note}
                            for r in rows.get((t.experiment_id, t.trial_key), [])]})
        log.finish()
        ok = True
    finally:
        _finish_atomic(tmp, fh, path, ok)
    return path


@dataclass(frozen=True)
class TopicMessages:
    """The messages of one topic of an MCAP file.

    Attributes
    ----------
    schema : str
        Schema name (e.g. ``"foxglove.PoseInFrame"``).
    log_time_ns : ndarray of shape (M,), int64, ns
    messages : tuple of dict
        Decoded JSON messages.
    metadata : dict
        The channel's metadata.
    """

    schema: str
    log_time_ns: np.ndarray
    messages: tuple[dict[str, Any], ...]
    metadata: Mapping[str, str]


def read_mcap(path: str | Path) -> tuple[dict[str, TopicMessages], dict[str, dict[str, str]]]:
    """Read a JSON-encoded MCAP file with the ``mcap`` reader.

    Returns
    -------
    topics : dict topic -> TopicMessages
    metadata : dict record name -> {key: value}

    Raises
    ------
    FocalnavError
        Missing, unreadable or not MCAP; a message that is not JSON.
    """
    _, make_reader = _mcap()
    path = Path(path)
    if not path.is_file():
        raise InputError(f"MCAP file not found: {path}")
    acc: dict[str, tuple[str, list[int], list[dict[str, Any]], dict[str, str]]] = {}
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            for schema, channel, message in reader.iter_messages(log_time_order=True):
                if channel.message_encoding != "json":
                    raise InputError(f"{path}: topic {channel.topic} is not JSON-encoded")
                entry = acc.setdefault(channel.topic, (schema.name if schema else "", [], [],
                                                       dict(channel.metadata)))
                entry[1].append(int(message.log_time))
                entry[2].append(json.loads(message.data))
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except FocalnavError:
        raise
    except Exception as exc:
        raise InputError(f"cannot read MCAP file {path}: {type(exc).__name__}: {exc}") from None
    topics = {t: TopicMessages(s, np.array(times, dtype=np.int64), tuple(msgs), md)
              for t, (s, times, msgs, md) in acc.items()}
    return topics, meta


__all__ = ["DEFAULT_DATUM", "LOG_LEVELS", "SCHEMAS", "TopicMessages", "calibration_message",
           "camera_mounts", "decode_image", "decode_png_message", "encode_png", "enu_to_geodetic", "float_png_scale",
           "image_message", "png_message", "read_mcap", "write_episode_mcap", "write_run_mcap"]
