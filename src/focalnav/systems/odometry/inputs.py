"""Odometry system, real flight-log inputs: frame times, attitude (Euler in stated units or
quaternions), a rangefinder with validity and tilt compensation, PX4 ULog logs, and a readings
file of a real chip's per-frame pixel shifts -- each resampled at the frame times.

Clocks: every sensor time ``t`` is put on the frames' clock as ``t + time_offset`` (s).
Frames: focalnav's ENU world and FLU body (roll positive right side down, pitch positive nose
down, yaw anticlockwise from east); a PX4 log's FRD/NED attitude is converted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError
from focalnav.core.geometry import ENU_TO_NED, matrix_from_quat_wxyz, matrix_to_euler

ATTITUDE_UNITS = ("rad", "deg")
_FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])


def _csv(path, what: str, time_col: str = "t") -> tuple[list[str], np.ndarray, list[int]]:
    """Header (lower case) and numeric rows of a CSV file with a header row, its ``time_col``
    finite and strictly increasing; errors name the file and line. The one CSV reader of the
    odometry inputs (:func:`read_csv_columns` is its public form)."""
    from focalnav.core.textio import read_text

    p = Path(path)
    text = read_text(p, what=f"{what} file")
    body = [(i, ln.strip()) for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if len(body) < 2:
        raise InputError(f"{p}: the {what} file needs a header row and at least one data row")
    header = [h.strip().lower() for h in body[0][1].split(",")]
    rows, lines = [], []
    for lineno, ln in body[1:]:
        parts = ln.split(",")
        if len(parts) != len(header):
            raise InputError(f"{p}:{lineno}: {len(parts)} fields, the header has {len(header)}")
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            raise InputError(f"{p}:{lineno}: not a number in {ln[:60]!r}") from None
        lines.append(lineno)
    a = np.array(rows, float)
    if time_col not in header:
        raise InputError(f"{p}: the {what} file lacks column(s) {time_col}, the time (header: {', '.join(header)})")
    t = a[:, header.index(time_col)]
    if not np.isfinite(t).all():
        raise InputError(f"{p}:{lines[int(np.flatnonzero(~np.isfinite(t))[0])]}: time is NaN or infinite")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        raise InputError(f"{p}:{lines[bad[0] + 1]}: times (column {time_col}) must be strictly increasing")
    return header, a, lines


def read_csv_columns(path, columns: tuple[str, ...], what: str) -> dict[str, np.ndarray]:
    """``columns`` of a CSV file with a header row (comma separated, ``#`` comments), each (N,);
    the first is the time, finite and strictly increasing; the others finite. Errors name the
    file and line."""
    header, a, lines = _csv(path, what, time_col=columns[0])
    idx = _need(path, header, tuple(columns), what)
    bad = np.flatnonzero(~np.isfinite(a[:, idx]).all(axis=1))
    if len(bad):
        raise InputError(f"{path}:{lines[bad[0]]}: NaN or infinite value in the {what} file")
    return {c: a[:, i] for c, i in zip(columns, idx, strict=True)}


def _need(path, header: list[str], names: tuple[str, ...], what: str) -> list[int]:
    missing = [c for c in names if c not in header]
    if missing:
        raise InputError(f"{path}: the {what} file lacks column(s) {', '.join(missing)} "
                         f"(header: {', '.join(header)})")
    return [header.index(c) for c in names]


def read_frame_times(path, n_frames: int) -> np.ndarray:
    """Frame times (s): one number per line (``#`` comments), or a CSV with a ``t`` column
    (KITTI's ``times.txt`` and PX4 camera-trigger exports both fit). One per frame, increasing."""
    from focalnav.core.textio import read_text

    p = Path(path)
    text = read_text(p, what="frame-times file")
    rows = [(i, ln.strip()) for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if rows and not rows[0][1].replace(".", "", 1).lstrip("+-").replace("e", "", 1).replace("-", "").isdigit():
        header, a, _ = _csv(p, "frame-times")
        t = a[:, header.index("t")]
    else:
        vals = []
        for i, ln in rows:
            try:
                vals.append(float(ln.split(",")[0].split()[0]))
            except ValueError:
                raise InputError(f"{p}:{i}: not a time in {ln[:60]!r}") from None
        t = np.array(vals)
        if not np.isfinite(t).all() or (len(t) > 1 and not (np.diff(t) > 0).all()):
            raise InputError(f"{p}: frame times must be finite and strictly increasing")
    if len(t) != n_frames:
        raise InputError(f"{p}: {len(t)} frame times for {n_frames} frames")
    return t


def _at(times: np.ndarray, t: np.ndarray, v: np.ndarray, what: str, path) -> np.ndarray:
    """``v`` at ``times`` (linear); refuses frames outside the sensor's time span."""
    tol = 0.5 * (float(np.median(np.diff(times))) if len(times) > 1 else 0.0) + 1e-9
    if times[0] < t[0] - tol or times[-1] > t[-1] + tol:
        raise InputError(f"{path}: the {what} covers {t[0]:.3f}..{t[-1]:.3f} s (after the time offset) but the "
                         f"frames span {times[0]:.3f}..{times[-1]:.3f} s: timestamps do not match "
                         f"(set --time-offset or --frame-times)")
    return np.interp(times, t, v)


def rpy_from_quat_enu(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 3) roll, pitch, yaw (rad) of body FLU -> world ENU quaternions (N, 4) (w, x, y, z)."""
    return np.array([matrix_to_euler(matrix_from_quat_wxyz(q)) for q in np.asarray(quat_wxyz, float)]).reshape(-1, 3)


def rpy_from_quat_ned(quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 3) focalnav roll, pitch, yaw (FLU/ENU) of body FRD -> world NED quaternions (PX4)."""
    out = []
    for q in np.asarray(quat_wxyz, float):
        r = ENU_TO_NED.T @ matrix_from_quat_wxyz(q) @ _FRD_TO_FLU
        out.append(matrix_to_euler(r))
    return np.array(out).reshape(-1, 3)


def read_attitude_csv(path, *, units: str = "rad") -> tuple[np.ndarray, np.ndarray]:
    """Attitude from a CSV: columns ``t,roll,pitch,yaw`` in ``units`` (``rad`` | ``deg``) or
    ``t,qw,qx,qy,qz`` (body FLU -> world ENU). Returns times (N,) and rpy (N, 3) rad (yaw
    unwrapped). A file in radians whose values exceed 2 pi is refused (degrees given as rad)."""
    if units not in ATTITUDE_UNITS:
        raise InputError(f"--attitude-units must be rad or deg, got {units!r}")
    header, a, _ = _csv(path, "attitude")
    t = a[:, header.index("t")]
    if all(c in header for c in ("qw", "qx", "qy", "qz")):
        q = a[:, _need(path, header, ("qw", "qx", "qy", "qz"), "attitude")]
        if not np.isfinite(q).all() or (np.linalg.norm(q, axis=1) < 1e-9).any():
            raise InputError(f"{path}: NaN or zero-length quaternion in the attitude file")
        rpy = rpy_from_quat_enu(q / np.linalg.norm(q, axis=1, keepdims=True))
    else:
        rpy = a[:, _need(path, header, ("roll", "pitch", "yaw"), "attitude")]
        if not np.isfinite(rpy).all():
            raise InputError(f"{path}: NaN or infinite angle in the attitude file")
        if units == "deg":
            rpy = np.radians(rpy)
        elif np.abs(rpy).max() > 2 * math.pi + 1e-6:
            raise InputError(f"{path}: angles up to {np.abs(rpy).max():.1f} in a file read as radians: "
                             f"pass --attitude-units deg")
    rpy = rpy.copy()
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    return t, rpy


@dataclass(frozen=True)
class RangeReadings:
    """Rangefinder readings: times (N,) s, range (N,) m along the sensor's axis, valid (N,) bool."""

    times: np.ndarray
    range_m: np.ndarray
    valid: np.ndarray


def read_height_csv(path, *, min_m: float = 0.0, max_m: float = math.inf) -> RangeReadings:
    """Rangefinder CSV: columns ``t,height_m`` and optionally ``valid`` (0/1); readings outside
    ``[min_m, max_m]``, NaN or flagged 0 are invalid."""
    header, a, _ = _csv(path, "height")
    t = a[:, header.index("t")]
    r = a[:, _need(path, header, ("height_m",), "height")[0]]
    valid = np.isfinite(r) & (r > min_m) & (r <= max_m)
    if "valid" in header:
        valid &= a[:, header.index("valid")] != 0
    return RangeReadings(t, r, valid)


def heights_at(times: np.ndarray, rng: RangeReadings, rpy: np.ndarray | None, *, path="rangefinder",
               tilt_compensation: bool = True) -> np.ndarray:
    """Heights (F,) m at the frame times: valid readings only (interpolated across invalid
    ones), times the tilt ``cos(roll) cos(pitch)`` of the body-fixed, downward rangefinder
    when the attitude is known (the beam is slanted by the tilt)."""
    if not rng.valid.any():
        raise InputError(f"{path}: no valid rangefinder reading")
    h = _at(times, rng.times[rng.valid], rng.range_m[rng.valid], "valid rangefinder readings", path)
    if tilt_compensation and rpy is not None:
        h = h * np.cos(rpy[:, 0]) * np.cos(rpy[:, 1])
    if (h <= 0).any():
        raise InputError(f"{path}: heights must be > 0 m")
    return h


def attitude_at(times: np.ndarray, t: np.ndarray, rpy: np.ndarray, path) -> np.ndarray:
    """rpy (F, 3) at the frame times (yaw unwrapped before interpolating)."""
    yaw = np.unwrap(rpy[:, 2])
    return np.column_stack([_at(times, t, rpy[:, 0], "attitude", path), _at(times, t, rpy[:, 1], "attitude", path),
                            _at(times, t, yaw, "attitude", path)])


def read_ulog_inputs(path) -> tuple[tuple[np.ndarray, np.ndarray], RangeReadings]:
    """Attitude ((N,) s, (N, 3) rad focalnav rpy) and distance to the ground of a PX4 log, by
    :mod:`focalnav.io.ulog` (pyulog; ``pip install "focalnav[io]"``)."""
    from focalnav.io import ulog

    log = ulog.open_ulog(path)
    att = ulog.read_attitude(log)
    rpy = rpy_from_quat_ned(att.quat_wxyz)
    rpy[:, 2] = np.unwrap(rpy[:, 2])
    dist = ulog.read_distance(log)
    return (np.asarray(att.timestamps_s, float), rpy), RangeReadings(np.asarray(dist.timestamps_s, float),
                                                             np.asarray(dist.range_m, float),
                                                             np.asarray(dist.valid, bool))


@dataclass(frozen=True)
class ChipReadings:
    """A real chip's per-frame output: times (F,) s, motion_px (F, 2) content motion since the
    previous frame (col, row), rotation_rad (F,) against the key-frame, new_key (F,) bool."""

    times: np.ndarray
    motion_px: np.ndarray
    rotation_rad: np.ndarray
    new_key: np.ndarray


def read_chip_readings(path) -> ChipReadings:
    """A readings CSV of a real SCAMP-5's per-frame pixel shifts: columns ``t,dx,dy`` (content
    motion since the previous frame, px; dx along the columns, dy down the rows) and optionally
    ``rotation_rad`` (against the key-frame, clockwise on the image) and ``new_key`` (0/1)."""
    header, a, _ = _csv(path, "readings")
    t = a[:, header.index("t")]
    dx, dy = (a[:, i] for i in _need(path, header, ("dx", "dy"), "readings"))
    if not (np.isfinite(dx).all() and np.isfinite(dy).all()):
        raise InputError(f"{path}: NaN or infinite shift in the readings file")
    rot = a[:, header.index("rotation_rad")] if "rotation_rad" in header else np.zeros(len(t))
    nk = a[:, header.index("new_key")] != 0 if "new_key" in header else np.zeros(len(t), bool)
    nk = nk.copy()
    nk[0] = True
    if len(t) < 2:
        raise InputError(f"{path}: need at least 2 readings")
    return ChipReadings(t, np.column_stack([dx, dy]), rot, nk)


# ---------------------------------------------------------------------------- ULog references, flow
#: WGS84 (for the GPS fixes' local tangent plane).
_WGS84_A, _WGS84_E2 = 6378137.0, 6.69437999014e-3
REFERENCES = ("gps", "local-position")


def geodetic_to_enu(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray,
                    datum: tuple[float, float, float]) -> np.ndarray:
    """(N, 3) ENU metres of geodetic points about ``datum`` (lat deg, lon deg, alt m): the local
    tangent plane scaled by the WGS84 meridian and prime-vertical radii at the datum (well under
    a millimetre off within 1 km; the inverse of ``focalnav.export.mcap_log.enu_to_geodetic``)."""
    lat0, lon0, alt0 = (float(v) for v in datum)
    s2 = math.sin(math.radians(lat0)) ** 2
    r_meridian = _WGS84_A * (1 - _WGS84_E2) / (1 - _WGS84_E2 * s2) ** 1.5
    r_prime = _WGS84_A / math.sqrt(1 - _WGS84_E2 * s2)
    east = np.radians(np.asarray(lon_deg, float) - lon0) * r_prime * math.cos(math.radians(lat0))
    north = np.radians(np.asarray(lat_deg, float) - lat0) * r_meridian
    return np.column_stack([east, north, np.asarray(alt_m, float) - alt0])


def read_ulog_reference(path, kind: str = "gps") -> tuple[np.ndarray, np.ndarray]:
    """A PX4 log's own position as a reference: times (N,) s and ENU positions (N, 3) m --
    ``gps``: the fixes with ``fix_type`` >= 3 (3-D) on the tangent plane about the first of them;
    ``local-position``: the estimator's ``vehicle_local_position`` (NED -> ENU)."""
    from focalnav.io import ulog

    if kind not in REFERENCES:
        raise InputError(f"--reference must be one of {', '.join(REFERENCES)}, got {kind!r}")
    log = ulog.open_ulog(path)
    if kind == "local-position":
        lp = ulog.read_local_position(log)
        ned = lp.positions_xyz
        return np.asarray(lp.timestamps, float), np.column_stack([ned[:, 1], ned[:, 0], -ned[:, 2]])
    gps = ulog.read_gps(log)
    good = gps.fix >= 3
    if good.sum() < 2:
        raise InputError(f"{path}: fewer than 2 GPS fixes with a 3-D fix (fix_type >= 3)")
    i0 = int(np.flatnonzero(good)[0])
    enu = geodetic_to_enu(gps.latitude_deg[good], gps.longitude_deg[good], gps.altitude_m[good],
                          (gps.latitude_deg[i0], gps.longitude_deg[i0], gps.altitude_m[i0]))
    return np.asarray(gps.timestamps_s, float)[good], enu


@dataclass(frozen=True)
class FlowReadings:
    """An optical-flow sensor's readings (PX4 ``optical_flow`` / ``sensor_optical_flow``): times
    (N,) s at the end of each integration; flow_rad (N, 2) and gyro_rad (N, 2) integrated about
    body x, y (FRD, right-handed; gyro NaN where the sensor has none); distance_m (N,) (NaN where
    unknown); quality (N,) 0..255."""

    times: np.ndarray
    flow_rad: np.ndarray
    gyro_rad: np.ndarray
    distance_m: np.ndarray
    quality: np.ndarray

    def shifted(self, dt: float) -> FlowReadings:
        """The same readings with ``dt`` s added to the times (onto the frames' clock)."""
        return FlowReadings(self.times + float(dt), self.flow_rad, self.gyro_rad, self.distance_m, self.quality)


def read_ulog_flow(path) -> FlowReadings:
    """The optical-flow topic of a PX4 log (:func:`focalnav.io.ulog.read_optical_flow`)."""
    from focalnav.io import ulog

    f = ulog.read_optical_flow(path)
    return FlowReadings(np.asarray(f.timestamps_s, float), np.asarray(f.flow_xy_rad, float).reshape(-1, 2),
                        np.asarray(f.gyro_xyz_rad, float).reshape(-1, 3)[:, :2], np.asarray(f.distance_m, float),
                        np.asarray(f.quality, int))


def flow_sensor_track(fl: FlowReadings, yaw_at, height_at, t_start: float, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """The PX4FLOW-style track of a real flow sensor's readings: per reading the gyro-compensated
    angular flow times the distance (the sensor's own, else ``height_at(t)``), MAVLink's
    convention (motion along +x body gives positive flow about y, along +y negative flow about
    x), rotated by ``yaw_at(t)`` (rad, world), summed from (0, 0) at ``t_start``. Readings of
    quality 0 are skipped. Returns times (M,) s and positions (M, 2) m for the readings inside
    (t_start, t_end], with (t_start, (0, 0)) first."""
    keep = (fl.times > t_start) & (fl.times <= t_end)
    t = fl.times[keep]
    if len(t) == 0:
        raise InputError(f"no optical-flow reading between {t_start:.3f} and {t_end:.3f} s (after the time "
                         f"offset): the log's flow does not overlap the frames")
    gyro = np.nan_to_num(fl.gyro_rad[keep])  # a sensor without gyro: uncompensated
    net = fl.flow_rad[keep] - gyro
    d = fl.distance_m[keep]
    d = np.where(np.isfinite(d) & (d > 0), d, height_at(t))
    fwd, left = net[:, 1] * d, net[:, 0] * d  # FRD right = -(flow_x) d, so FLU left = +flow_x d
    ok = (fl.quality[keep] > 0) & np.isfinite(fwd) & np.isfinite(left)
    yaw = yaw_at(t)
    c, s = np.cos(yaw), np.sin(yaw)
    step = np.column_stack([c * fwd - s * left, s * fwd + c * left]) * ok[:, None]
    return np.concatenate([[t_start], t]), np.vstack([np.zeros((1, 2)), np.cumsum(step, axis=0)])


__all__ = [
    "ATTITUDE_UNITS",
    "REFERENCES",
    "ChipReadings",
    "FlowReadings",
    "RangeReadings",
    "attitude_at",
    "flow_sensor_track",
    "geodetic_to_enu",
    "heights_at",
    "read_attitude_csv",
    "read_chip_readings",
    "read_csv_columns",
    "read_frame_times",
    "read_height_csv",
    "read_ulog_flow",
    "read_ulog_inputs",
    "read_ulog_reference",
    "rpy_from_quat_enu",
    "rpy_from_quat_ned",
]
