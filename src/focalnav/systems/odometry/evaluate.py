"""Calibration flights for f(h) and the baselines' scale factors, and the tracks of every system
on one flight -- what the odometry experiments and the CLI share.

Calibration (the paper 3.1): separate flights, never the evaluated ones -- straight legs of
``leg_m`` at each calibration height over the same kind of field -- are processed with f = 1;
the scale factor matching each track to GPS (least squares about the centroids) is one point of
f(h), a polynomial of degree <= 2 in h. The PX4FLOW-style sensor and the OpenCV VO get one
constant factor each, from the flight nearest 5 m (the paper's PX4FLOW had no f(h)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from focalnav.core.geometry import quat_wxyz_from_matrix, rot_z
from focalnav.core.trajectory import Trajectory
from focalnav.systems.odometry import geometry as geo
from focalnav.systems.odometry import mission
from focalnav.systems.odometry import vo as od


@dataclass(frozen=True)
class Calibration:
    """f(h) for the on-sensor VO, constant factors for the baselines (1.0 when not fitted)."""

    f_of_h: geo.ScaleFunction
    flow_scale: float
    cv_scale: float
    frame_rate_hz: float


def _gps_fit(flight: mission.Flight, track: np.ndarray) -> float:
    ft = flight.frame_times
    est = np.stack([np.interp(flight.gps_times, ft, track[:, i]) for i in range(2)], axis=1)
    return geo.fit_scale(est, flight.gps_xyz[:, :2])


def calibrate(heights: tuple[float, ...] = (3.0, 4.0, 5.0, 6.0, 7.0), *, frame_rate_hz: float = 200.0,
              leg_m: float = 40.0, seed: int = 1000, config: od.OdometryConfig | None = None,
              baselines: bool = True, opencv_every: int = 4) -> Calibration:
    """Fly the calibration legs and fit f(h) (and the baselines' factors at the height nearest
    5 m). Seeds ``seed + k`` (disjoint from the evaluated flights' seeds)."""
    scales = []
    base_k = int(np.argmin(np.abs(np.asarray(heights) - 5.0)))
    flow_scale = cv_scale = 1.0
    for k, h in enumerate(heights):
        fl = mission.fly(waypoints=np.array([[leg_m, 12.5, h]]), start=(0.0, 12.5, h, 0.0),
                         frame_rate_hz=frame_rate_hz, seed=seed + k)
        with_base = baselines and k == base_k
        meas = od.measure(fl, config, px4flow=with_base, opencv_every=opencv_every if with_base else 0)
        scales.append(_gps_fit(fl, od.vo_track(fl, meas)))
        if with_base:
            flow_scale = _gps_fit(fl, od.flow_track(fl, meas))
            cv_scale = _gps_fit(fl, od.opencv_track(fl, meas))
    return Calibration(geo.ScaleFunction.fit(heights, scales), float(flow_scale), float(cv_scale),
                       float(frame_rate_hz))


def tracks(flight: mission.Flight, meas: od.Measurements, cal: Calibration, *,
           target_xy: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """Every system's track (F, 2) on one flight: ``vo`` (on-sensor, eqs. 1-5 with f(h), the
    attitude correction in the world frame), ``vo-eq1`` (eqs. 1 and 3 literally),
    ``vo-target`` (with target resets, when ``target_xy`` and detections), ``px4flow`` and
    ``opencv`` (when measured), ``truth``."""
    out = {"vo": od.vo_track(flight, meas, f_of_h=cal.f_of_h),
           "vo-eq1": od.vo_track(flight, meas, f_of_h=cal.f_of_h, imu_correction="paper")}
    if target_xy is not None and (meas.target_bbox[:, 0] >= 0).any():
        resets = od.target_resets(flight, meas, target_xy, f_of_h=cal.f_of_h)
        out["vo-target"] = od.vo_track(flight, meas, f_of_h=cal.f_of_h, resets=resets)
    if not np.isnan(meas.flow_px).all():
        out["px4flow"] = od.flow_track(flight, meas, scale=cal.flow_scale)
    if not np.isnan(meas.cv_motion_px).all():
        out["opencv"] = od.opencv_track(flight, meas, scale=cal.cv_scale)
    out["truth"] = flight.positions_xyz[flight.frame_steps, :2].copy()
    return out


def as_trajectory(flight: mission.Flight, track_xy: np.ndarray) -> Trajectory:
    """A planar track as a Trajectory (z = the true height, orientation = the IMU yaw) for TUM."""
    s = flight.frame_steps
    z = flight.positions_xyz[s, 2]
    yaw = flight.imu_rpy[s, 2]
    quats = np.array([quat_wxyz_from_matrix(rot_z(a)) for a in yaw])
    return Trajectory(flight.frame_times, np.column_stack([track_xy, z]), quats)


def gps_trajectory(flight: mission.Flight) -> Trajectory:
    """The GPS fixes as a Trajectory (identity orientation), the comparison reference."""
    return Trajectory(flight.gps_times, flight.gps_xyz)





# ---------------------------------------------------------------------------- a user's frames
@dataclass(frozen=True)
class FramesRun:
    """What :func:`run_frames` did: the track, written to ``out``; frames and key-frames; the
    mean estimated chip time per frame (s); notes (e.g. no IMU)."""

    trajectory: Trajectory
    out: object
    n_frames: int
    key_frames: int
    chip_time_s: float
    notes: tuple[str, ...]


def read_csv_columns(path, columns: tuple[str, ...], what: str) -> dict[str, np.ndarray]:
    """Columns of a CSV file with a header row (comma separated); errors name the file."""
    from pathlib import Path

    from focalnav.core.errors import InputError

    p = Path(path)
    try:
        lines = [ln.strip() for ln in p.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    except OSError as exc:
        raise InputError(f"cannot read {what} file {p}: {exc.strerror or exc}") from None
    if len(lines) < 2:
        raise InputError(f"{p}: the {what} file needs a header row and at least one data row")
    header = [h.strip().lower() for h in lines[0].split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        raise InputError(f"{p}: the {what} file lacks column(s) {', '.join(missing)} "
                         f"(header: {', '.join(header)}; expected {', '.join(columns)})")
    rows = []
    for i, ln in enumerate(lines[1:], start=2):
        parts = ln.split(",")
        if len(parts) != len(header):
            raise InputError(f"{p}: row {i} has {len(parts)} fields, the header {len(header)}")
        try:
            rows.append([float(parts[header.index(c)]) for c in columns])
        except ValueError:
            raise InputError(f"{p}: row {i}: not a number in {ln[:60]!r}") from None
    a = np.array(rows)
    if not np.isfinite(a).all():
        raise InputError(f"{p}: NaN or infinite values in the {what} file")
    t = a[:, 0]
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise InputError(f"{p}: timestamps (column {columns[0]}) must be strictly increasing")
    return {c: a[:, k] for k, c in enumerate(columns)}


def _at(times: np.ndarray, t: np.ndarray, v: np.ndarray, what: str, path) -> np.ndarray:
    from focalnav.core.errors import InputError

    tol = 0.5 * (np.median(np.diff(times)) if len(times) > 1 else 0.0) + 1e-9
    if times[0] < t[0] - tol or times[-1] > t[-1] + tol:
        raise InputError(f"{path}: the {what} covers {t[0]:.3f}..{t[-1]:.3f} s but the frames span "
                         f"{times[0]:.3f}..{times[-1]:.3f} s: timestamps do not match")
    return np.interp(times, t, v)


def run_frames(frames, out, *, imu_csv=None, height_csv=None, height_m: float | None = None,
               fps: float = 200.0, t0: float = 0.0, fov_deg: float = geo.FOV_DEG, noise_level: int = 0,
               f_of_h: geo.ScaleFunction | None = None, seed: int = 0) -> FramesRun:
    """Run the simulated on-sensor VO on a user's downward image sequence and write the track.

    Parameters
    ----------
    frames : sequence of image paths (png/jpg/npy grey or colour, 0..255), in time order
    out : path of the TUM file to write
    imu_csv : CSV with columns ``t,roll,pitch,yaw`` (s, rad; ENU/FLU as in focalnav), optional:
        without it there is no attitude correction and the track stays in the first frame's axes
    height_csv : CSV with columns ``t,height_m`` (rangefinder); or ``height_m`` constant
    fps, t0 : frame k is at ``t0 + k / fps`` s
    """
    from focalnav.core.errors import InputError
    from focalnav.core.imageio import load_image
    from focalnav.core.trajectory import write_trajectory
    from focalnav.ppa.kernels.alignment import AlignmentVO

    paths = list(frames)
    if len(paths) < 2:
        raise InputError("need at least 2 frames")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(f"--fps must be > 0, got {fps}")
    if height_csv is None and height_m is None:
        raise InputError("the height above ground is needed to scale the VO: give --height H.csv or --height-m")
    if height_csv is not None and height_m is not None:
        raise InputError("give either --height or --height-m, not both")
    times = t0 + np.arange(len(paths)) / fps
    notes = []
    if height_csv is not None:
        hc = read_csv_columns(height_csv, ("t", "height_m"), "height")
        heights = _at(times, hc["t"], hc["height_m"], "height", height_csv)
    else:
        heights = np.full(len(paths), float(height_m))
    if (heights <= 0).any():
        raise InputError("heights must be > 0 m")
    if imu_csv is not None:
        ic = read_csv_columns(imu_csv, ("t", "roll", "pitch", "yaw"), "IMU")
        yaw_u = np.unwrap(ic["yaw"])
        rpy = np.column_stack([_at(times, ic["t"], ic["roll"], "IMU", imu_csv),
                               _at(times, ic["t"], ic["pitch"], "IMU", imu_csv),
                               _at(times, ic["t"], yaw_u, "IMU", imu_csv)])
    else:
        rpy = np.zeros((len(paths), 3))
        notes.append("no IMU: no attitude correction, track in the first frame's axes (x forward, y left)")
    first = load_image(paths[0])
    h, w = first.shape
    vo = AlignmentVO(height=h, width=w, noise_level=noise_level, seed=seed)
    motion = np.zeros((len(paths), 2))
    keys = 0
    chip = []
    for k, p in enumerate(paths):
        img = first if k == 0 else load_image(p)
        if img.shape != (h, w):
            raise InputError(f"{p}: frame of {img.shape[0]} x {img.shape[1]} px, the first is {h} x {w}")
        st = vo.step(np.clip(img, 0, None) / 255.0)
        motion[k] = st.motion_px
        keys += st.new_key
        chip.append(st.counts.chip_time_s)
    xy = geo.integrate_track(motion, rpy, heights, (0.0, 0.0), f_of_h=f_of_h, imu_correction="world" if imu_csv is not None else "none",
                             fov_deg=fov_deg, width_px=w)
    quats = np.array([quat_wxyz_from_matrix(rot_z(a)) for a in rpy[:, 2]])
    traj = Trajectory(times, np.column_stack([xy, heights]), quats)
    write_trajectory(out, traj)
    return FramesRun(traj, out, len(paths), int(keys), float(np.mean(chip[1:])), tuple(notes))

__all__ = ["Calibration", "FramesRun", "as_trajectory", "calibrate", "gps_trajectory", "read_csv_columns", "run_frames",
           "tracks"]
