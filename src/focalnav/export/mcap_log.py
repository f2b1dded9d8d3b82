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
``/camera/<name>`` : ``foxglove.RawImage``
    Each recorded frame: ``mono8``/``rgb8``/``rgba8`` for uint8, ``mono16`` for uint16,
    ``32FC1`` (little-endian float32) for float grey images (float64 is stored as float32; bool
    as ``mono8`` 0/255; float colour images are clipped to [0, 1] and stored as ``rgb8``; a
    channel whose frames were converted lossily has channel metadata ``lossy = "true"``).
``/sensors/<name>`` : ``focalnav.Imu``, ``focalnav.Range`` or ``focalnav.Readings``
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
from collections.abc import Iterable, Mapping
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


class _Log:
    """An MCAP writer with schemas and channels registered on first use."""

    def __init__(self, fh: Any, writer_cls: Any) -> None:
        self.w = writer_cls(fh)
        self.w.start(profile="", library=f"focalnav {__version__}")
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.seq: dict[int, int] = {}

    def channel(self, topic: str, schema: str, metadata: Mapping[str, str] | None = None) -> int:
        if topic not in self.channels:
            if schema not in self.schemas:
                self.schemas[schema] = self.w.register_schema(
                    name=schema, encoding="jsonschema",
                    data=json.dumps(SCHEMAS[schema], sort_keys=True).encode())
            self.channels[topic] = self.w.register_channel(
                topic=topic, message_encoding="json", schema_id=self.schemas[schema],
                metadata=dict(metadata or {}))
        return self.channels[topic]

    def add(self, channel: int, ns: int, message: Mapping[str, Any]) -> None:
        seq = self.seq.get(channel, 0)
        self.seq[channel] = seq + 1
        data = json.dumps(message, allow_nan=False, separators=(",", ":")).encode()
        self.w.add_message(channel_id=channel, log_time=ns, data=data, publish_time=ns,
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
                       t0_ns: int = 0, overwrite: bool = False) -> Path:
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

    Raises
    ------
    FocalnavError
        The ``mcap`` package is missing, or an image cannot be encoded.
    """
    writer_cls, _ = _mcap()
    if not isinstance(episode, Episode):
        raise InputError(f"need an Episode, got {type(episode).__name__}")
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
        groups = _sensor_groups(episode)
        sensor_meta = dict(episode.metadata.get("sensors", {}) or {})
        sensor_ch: dict[str, tuple[int, str]] = {}
        for name, fields in groups.items():
            kind = str(sensor_meta.get(name, {}).get("type", "")) if isinstance(
                sensor_meta.get(name), Mapping) else ""
            if kind == "IMU" or {"gyro_body", "accel_body"} <= set(fields):
                schema = "focalnav.Imu"
            elif kind in _RANGE_TYPES or any(f in fields for f in _RANGE_FIELDS):
                schema = "focalnav.Range"
            else:
                schema = "focalnav.Readings"
            sensor_ch[name] = (log.channel(f"/sensors/{name}", schema, {"sensor_type": kind}),
                               schema)
        truth_ch = log.channel("/truth", "focalnav.Truth") if episode.truth else None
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
                msgs = [image_message(img, ns=ns, frame_id=cam) for img, ns in zip(stack, fstamps, strict=True)]
                lossy = any(lossy for _, lossy in msgs)
                ch = log.channel(f"/camera/{cam}", "foxglove.RawImage",
                                 {"lossy": "true" if lossy else "false",
                                  "dtype": str(stack.dtype)})
                for (m, _), ns in zip(msgs, fstamps, strict=True):
                    log.add(ch, ns, m)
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

    writer_cls, _ = _mcap()
    run_dir, path = Path(run_dir), Path(path)
    check_targets([path], overwrite=overwrite)  # before reading the store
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


__all__ = ["LOG_LEVELS", "SCHEMAS", "TopicMessages", "decode_image", "image_message",
           "read_mcap", "write_episode_mcap", "write_run_mcap"]
