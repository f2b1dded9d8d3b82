"""A recorded simulation episode and its NPZ file format (no pickle).

File layout (``numpy.savez``, loaded with ``allow_pickle=False``): ``timestamps``,
``positions_xyz``, ``quat_wxyz``, ``frame_timestamps``, one array per entry of the dicts as
``readings/<key>``, ``truth/<key>``, ``frames/<camera>``, and ``metadata_json`` (a 0-d unicode
array holding the metadata as JSON, with ``format`` and ``format_version``). Writes are
atomic: a temporary file in the same folder, then :func:`os.replace`.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.imageio import check_npz_headers, write_npz

FORMAT = "focalnav-episode"
FORMAT_VERSION = 1
_GROUPS = ("readings", "truth", "frames")


def _frozen_array(name: str, value: Any, dtype: Any = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InputError(f"Episode.{name}: cannot make an array ({exc})") from None
    if arr.dtype == object:
        raise InputError(f"Episode.{name}: object arrays are not allowed")
    arr.flags.writeable = False
    return arr


def _frozen_dict(name: str, value: Mapping[str, Any] | None) -> Mapping[str, np.ndarray]:
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise InputError(f"Episode.{name} must be a mapping of name -> array, got {type(value).__name__}")
    out = {}
    for key, arr in value.items():
        if not isinstance(key, str) or not key or "/" in key:
            raise InputError(f"Episode.{name}: keys must be non-empty strings without '/', got {key!r}")
        out[key] = _frozen_array(f"{name}[{key!r}]", arr)
    return MappingProxyType(out)


@dataclass(frozen=True, eq=False)
class Episode:
    """One recorded run.

    Attributes
    ----------
    timestamps : ndarray of shape (N,), float64, s
    positions_xyz : ndarray of shape (N, 3), float64, m, world frame (true vehicle positions)
    quat_wxyz : ndarray of shape (N, 4), float64, true body2world rotations (w, x, y, z)
    readings : mapping str -> ndarray with leading axis N
        Sensor readings: ``"<sensor>.<field>"`` for typed readings (``"imu.gyro_body"`` (N, 3)),
        ``"<sensor>"`` for plain numbers.
    truth : mapping str -> ndarray with leading axis N
        Further ground truth per step: vehicle state fields (``"rpy"``, ``"velocity_body"``,
        ...), collision results (``"collision.collided"``, ...) and the commands applied after
        each step (``"command.<field>"``; NaN after the last step).
    frames : mapping camera name -> ndarray of shape (F, H, W) or (F, H, W, C)
    frame_timestamps : ndarray of shape (F,), float64, s
    metadata : mapping, JSON-compatible (scenario id, seed, rate_hz, ...)
    """

    timestamps: np.ndarray
    positions_xyz: np.ndarray
    quat_wxyz: np.ndarray
    readings: Mapping[str, np.ndarray] = field(default_factory=dict)
    truth: Mapping[str, np.ndarray] = field(default_factory=dict)
    frames: Mapping[str, np.ndarray] = field(default_factory=dict)
    frame_timestamps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = _frozen_array("timestamps", self.timestamps, float)
        n = len(t) if t.ndim == 1 else -1
        if t.ndim != 1:
            raise InputError(f"Episode.timestamps must have shape (N,), got {t.shape}")
        pos = _frozen_array("positions_xyz", self.positions_xyz, float)
        quat = _frozen_array("quat_wxyz", self.quat_wxyz, float)
        if pos.shape != (n, 3):
            raise InputError(f"Episode.positions_xyz must have shape ({n}, 3), got {pos.shape}")
        if quat.shape != (n, 4):
            raise InputError(f"Episode.quat_wxyz must have shape ({n}, 4), got {quat.shape}")
        object.__setattr__(self, "timestamps", t)
        object.__setattr__(self, "positions_xyz", pos)
        object.__setattr__(self, "quat_wxyz", quat)
        for name in ("readings", "truth"):
            d = _frozen_dict(name, getattr(self, name))
            for key, arr in d.items():
                if arr.ndim == 0 or arr.shape[0] != n:
                    raise InputError(f"Episode.{name}[{key!r}] must have leading axis {n}, got shape {arr.shape}")
            object.__setattr__(self, name, d)
        ft = _frozen_array("frame_timestamps", self.frame_timestamps, float)
        if ft.ndim != 1:
            raise InputError(f"Episode.frame_timestamps must have shape (F,), got {ft.shape}")
        frames = _frozen_dict("frames", self.frames)
        for key, arr in frames.items():
            if arr.ndim not in (3, 4) or arr.shape[0] != len(ft):
                raise InputError(f"Episode.frames[{key!r}] must have shape ({len(ft)}, H, W[, C]), got {arr.shape}")
        object.__setattr__(self, "frame_timestamps", ft)
        object.__setattr__(self, "frames", frames)
        try:
            meta = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise InputError(f"Episode.metadata must be JSON-compatible: {exc}") from None
        object.__setattr__(self, "metadata", MappingProxyType(meta))

    def __len__(self) -> int:
        return len(self.timestamps)

    def sensor(self, name: str) -> dict[str, np.ndarray]:
        """The readings of sensor ``name`` as {field: array} ({"": array} for plain numbers)."""
        out = {k[len(name) + 1:]: v for k, v in self.readings.items() if k.startswith(name + ".")}
        if name in self.readings:
            out[""] = self.readings[name]
        if not out:
            raise InputError(f"no readings of sensor {name!r} (have: {', '.join(sorted(self.readings))})")
        return out

    def equals(self, other: Episode) -> bool:
        """Bit-for-bit equality of every array (dtype, shape, bytes) and of the metadata."""
        if not isinstance(other, Episode):
            return False

        def same(a: np.ndarray, b: np.ndarray) -> bool:
            return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()

        for name in ("timestamps", "positions_xyz", "quat_wxyz", "frame_timestamps"):
            if not same(getattr(self, name), getattr(other, name)):
                return False
        for group in _GROUPS:
            mine, theirs = getattr(self, group), getattr(other, group)
            if set(mine) != set(theirs) or not all(same(mine[k], theirs[k]) for k in mine):
                return False
        return json.dumps(dict(self.metadata), sort_keys=True) == json.dumps(dict(other.metadata), sort_keys=True)


def save_episode(path: str | Path, episode: Episode, *, compress: bool = False) -> Path:
    """Write ``episode`` to ``path`` (NPZ; ``compress`` uses zip deflate). Returns the path."""
    if not isinstance(episode, Episode):
        raise InputError(f"save_episode needs an Episode, got {type(episode).__name__}")
    path = Path(path)
    arrays: dict[str, np.ndarray] = {
        "timestamps": episode.timestamps, "positions_xyz": episode.positions_xyz,
        "quat_wxyz": episode.quat_wxyz, "frame_timestamps": episode.frame_timestamps}
    for group in _GROUPS:
        for key, arr in getattr(episode, group).items():
            arrays[f"{group}/{key}"] = arr
    meta = {**episode.metadata, "format": FORMAT, "format_version": FORMAT_VERSION}
    arrays["metadata_json"] = np.array(json.dumps(meta, sort_keys=True))
    if not path.parent.exists():
        raise InputError(f"cannot write episode {path}: folder {path.parent} does not exist")
    return write_npz(path, arrays, compress=compress)


def load_episode(path: str | Path) -> Episode:
    """Read an episode written by :func:`save_episode`; a missing, corrupt or foreign file
    raises :class:`~focalnav.core.errors.InputError` naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"episode file not found: {path}")
    try:
        check_npz_headers(path)  # a crafted member header must not allocate terabytes
    except InputError as exc:
        raise InputError(f"cannot read episode {exc}") from None
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise InputError(f"cannot read episode {path}: {exc}") from None
    try:
        meta = json.loads(str(data.pop("metadata_json")[()]))
        if not isinstance(meta, dict) or meta.pop("format", None) != FORMAT:
            raise ValueError("not a focalnav episode")
        version = meta.pop("format_version", None)
        if version != FORMAT_VERSION:
            raise ValueError(f"unsupported format version {version!r}")
        groups: dict[str, dict[str, np.ndarray]] = {g: {} for g in _GROUPS}
        for key in list(data):
            group, sep, name = key.partition("/")
            if sep and group in groups:
                groups[group][name] = data.pop(key)
        return Episode(timestamps=data["timestamps"], positions_xyz=data["positions_xyz"],
                       quat_wxyz=data["quat_wxyz"], frame_timestamps=data["frame_timestamps"],
                       metadata=meta, **groups)
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise InputError(f"invalid episode file {path}: {exc}") from None


__all__ = ["FORMAT", "FORMAT_VERSION", "Episode", "load_episode", "save_episode"]
