"""Calibration flights for f(h) and the baselines' scale factors, and the tracks of every system
on one flight -- what the odometry experiments and the CLI share.

Calibration (the paper 3.1): separate flights, never the evaluated ones -- straight legs of
``leg_m`` at each calibration height over the same kind of field -- are processed with f = 1;
the scale factor matching each track to GPS (least squares about the centroids) is one point of
f(h), a polynomial of degree <= 2 in h. The PX4FLOW-style sensor and the OpenCV VO get one
constant factor each, from the flight nearest 5 m (the paper's PX4FLOW had no f(h)).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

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
              baselines: bool = True, opencv_every: int = 4, imu: dict | None = None, lens=None,
              field=None, clock_offsets: dict | None = None) -> Calibration:
    """Fly the calibration legs and fit f(h) (and the baselines' factors at the height nearest
    5 m). Seeds ``seed + k`` (disjoint from the evaluated flights' seeds); ``imu`` and ``lens``
    as :func:`~focalnav.systems.odometry.mission.fly` (the same hardware as the evaluated flights), and
    so are ``field`` and ``clock_offsets``."""
    scales = []
    base_k = int(np.argmin(np.abs(np.asarray(heights) - 5.0)))
    flow_scale = cv_scale = 1.0
    for k, h in enumerate(heights):
        fl = mission.fly(waypoints=np.array([[leg_m, 12.5, h]]), start=(0.0, 12.5, h, 0.0),
                         frame_rate_hz=frame_rate_hz, seed=seed + k, imu=imu, lens=lens, field=field,
                         clock_offsets=clock_offsets)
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
    mean estimated chip time per frame (s; NaN when no chip ran); notes (e.g. no IMU); frames
    flagged as saturated (the search may have under-read them)."""

    trajectory: Trajectory
    out: object
    n_frames: int
    key_frames: int
    chip_time_s: float
    notes: tuple[str, ...]
    saturated_frames: int = 0
    #: with a ``reference`` from the log: the track's errors against it (x, y; the reference's
    #: own error is not known), and the log's flow sensor track's (``flow_out``) against it
    reference_errors: object = None
    flow_errors: object = None
    target_resets: int = 0


def _post_process(times, motion, new_key, rotation, rpy, heights, *, fov_deg, width_px, f_of_h, mount_yaw_rad,
                  imu_yaw_std_rad, boxes=None, target_xy=None) -> tuple[Trajectory, tuple[str, ...], int]:
    """Eqs. (1)-(5) on per-frame chip output: the key-frame headings from the chip's rotation
    (fused with the IMU yaw when ``rpy`` is given), the world-frame attitude correction with an
    IMU, none without."""
    notes = []
    if rpy is not None:
        axes, frame_yaw = geo.key_headings(new_key, rotation, imu_yaw=rpy[:, 2] + mount_yaw_rad,
                                           imu_yaw_std_rad=imu_yaw_std_rad)
        body_yaw = rpy[:, 2]
        att = rpy
    else:
        axes, frame_yaw = geo.key_headings(new_key, rotation, start_yaw=mount_yaw_rad)
        body_yaw = frame_yaw - mount_yaw_rad
        att = np.zeros((len(times), 3))
        notes.append("no IMU: headings from the chip's own rotation, no tilt correction; x is the first frame's "
                     "forward axis")
    att = np.column_stack([att[:, :2], body_yaw])
    resets = None
    if target_xy is not None and boxes is not None:
        # the box offset is seen in the camera's axes: the camera heading (the IMU's body yaw +
        # the mount, as the experiments' target_resets; without an IMU the chip's own heading)
        resets = od.resets_from_boxes(boxes, np.column_stack([att[:, :2], body_yaw + mount_yaw_rad]), heights,
                                      target_xy,
                                      f_of_h=f_of_h, fov_deg=fov_deg, width_px=width_px)
        notes.append(f"target correction: {len(resets)} frame(s) with the target detected, position reset there")
    xy = geo.integrate_track(motion, att, heights, (0.0, 0.0), f_of_h=f_of_h,
                             imu_correction="world" if rpy is not None else "none", fov_deg=fov_deg,
                             width_px=width_px, axes_yaw=axes, resets=resets or None)
    quats = np.array([quat_wxyz_from_matrix(rot_z(a)) for a in body_yaw])
    return Trajectory(times, np.column_stack([xy, heights]), quats), tuple(notes), len(resets or {})


def _sensors(times, *, imu_csv, attitude_units, height_csv, height_m, ulog, time_offset, range_min_m,
             range_max_m, range_offset_m, tilt_compensation):
    """Attitude (F, 3) or None and heights (F,) at the frame times from the files given;
    ``times`` None: only check the options and read the files (before a recording is run)."""
    from focalnav.core.errors import InputError
    from focalnav.systems.odometry import inputs

    n_height = sum(x is not None for x in (height_csv, height_m)) + (ulog is not None and height_m is None
                                                                     and height_csv is None)
    if n_height == 0:
        raise InputError("the height above ground is needed to scale the VO: give --height H.csv, --height-m "
                         "or --ulog")
    if height_csv is not None and height_m is not None:
        raise InputError("give either --height or --height-m, not both")
    if imu_csv is not None and ulog is not None:
        raise InputError("give either --imu or --ulog for the attitude, not both")
    rpy = rng = None
    src = imu_csv or ulog
    if ulog is not None:
        (ta, ra), rng = inputs.read_ulog_inputs(ulog)
        rpy = None if times is None else inputs.attitude_at(times, ta + time_offset, ra, ulog)
    elif imu_csv is not None:
        ta, ra = inputs.read_attitude_csv(imu_csv, units=attitude_units)
        rpy = None if times is None else inputs.attitude_at(times, ta + time_offset, ra, imu_csv)
    if times is None:
        if height_csv is not None:
            inputs.read_height_csv(height_csv, min_m=range_min_m, max_m=range_max_m)
        return None, None
    if height_m is not None:
        if not (np.isfinite(height_m) and height_m > 0):
            raise InputError(f"--height-m must be > 0, got {height_m}")
        return rpy, np.full(len(times), float(height_m))
    if height_csv is not None:
        rng, src = inputs.read_height_csv(height_csv, min_m=range_min_m, max_m=range_max_m), height_csv
    else:
        rng = inputs.RangeReadings(rng.times, rng.range_m,
                                   rng.valid & (rng.range_m + range_offset_m > range_min_m)
                                   & (rng.range_m + range_offset_m <= range_max_m))
    rng = inputs.RangeReadings(rng.times + time_offset, rng.range_m + range_offset_m, rng.valid)
    return rpy, inputs.heights_at(times, rng, rpy, path=src, tilt_compensation=tilt_compensation)


def _target_xy(target_xy, sensor: str):
    """(2,) float or None; refuses a malformed position and the flow sensor (no chip to extract on)."""
    from focalnav.core.errors import InputError

    if target_xy is None:
        return None
    xy = np.asarray(target_xy, float).ravel()
    if xy.shape != (2,) or not np.isfinite(xy).all():
        raise InputError(f"--target-xy must be two finite numbers x,y (m), got {target_xy!r}")
    if sensor != "chip":
        raise InputError("--target-xy needs the chip (target extraction runs on it): not with --sensor px4flow")
    return xy


def _check_log_outputs(ulog, reference, reference_out, flow_out) -> None:
    from focalnav.core.errors import InputError
    from focalnav.systems.odometry.inputs import REFERENCES

    if reference is not None and reference not in REFERENCES:
        raise InputError(f"--reference must be one of {', '.join(REFERENCES)}, got {reference!r}")
    if (reference_out is not None or flow_out is not None or reference is not None) and ulog is None:
        raise InputError("--reference, --reference-out and --flow-out read the PX4 log: give --ulog")


def _log_outputs(traj: Trajectory, rpy, *, ulog, time_offset: float, reference: str | None, reference_out,
                 flow_out):
    """The log's own position (``reference``: gps | local-position) written as TUM on the frames'
    clock, re-origined at the first frame, and the track's errors against it; the log's
    optical-flow sensor integrated as the PX4FLOW-style baseline (``flow_out``) and its errors
    against the reference. Returns (reference errors, flow errors, notes)."""
    from focalnav.core.errors import InputError
    from focalnav.core.trajectory import (
        interpolate_positions,
        path_length,
        track_errors,
        write_trajectory,
    )
    from focalnav.systems.odometry import inputs

    if reference is None and reference_out is None and flow_out is None:
        return None, None, ()
    if ulog is None:
        raise InputError("--reference-out and --flow-out read the PX4 log: give --ulog")
    times, notes = traj.timestamps, []
    t0, t1 = float(times[0]), float(times[-1])
    ref = None
    if reference_out is not None or reference is not None:
        tr, pr = inputs.read_ulog_reference(ulog, reference or "gps")
        tr = tr + time_offset
        inside = (tr >= t0) & (tr <= t1)
        if inside.sum() < 2:
            raise InputError(f"{ulog}: fewer than 2 {reference or 'gps'} positions between {t0:.3f} and {t1:.3f} s "
                             f"(after the time offset): the reference does not overlap the frames")
        origin = np.array([np.interp(t0, tr, pr[:, i]) for i in range(3)])
        pos = pr[inside] - origin
        pos[:, 2] += traj.positions_xyz[0, 2]
        ref = Trajectory(tr[inside], pos)
        if reference_out is not None:
            write_trajectory(reference_out, ref)
    ref_err = flow_err = None
    if ref is not None:
        est = interpolate_positions(traj, ref.timestamps)
        ref_err = track_errors(ref.positions_xyz[:, :2], est[:, :2], est_length_m=path_length(traj.positions_xyz[:, :2]),
                               ref_length_m=path_length(ref.positions_xyz[:, :2]))
    if flow_out is not None:
        if rpy is None:
            raise InputError("--flow-out needs the attitude (the flow is in the body frame): give --ulog")
        yaw = rpy[:, 2]
        tf, pf = inputs.flow_sensor_track(inputs.read_ulog_flow(ulog).shifted(time_offset),
                                          lambda t: np.interp(t, times, yaw),
                                          lambda t: np.interp(t, times, traj.positions_xyz[:, 2]), t0, t1)
        flow = Trajectory(tf, np.column_stack([pf, np.interp(tf, times, traj.positions_xyz[:, 2])]))
        write_trajectory(flow_out, flow)
        notes.append(f"flow sensor track ({len(tf) - 1} readings) written to {flow_out}")
        if ref is not None:
            fe = interpolate_positions(flow, ref.timestamps)
            flow_err = track_errors(ref.positions_xyz[:, :2], fe[:, :2], est_length_m=path_length(pf),
                                     ref_length_m=path_length(ref.positions_xyz[:, :2]))
    return ref_err, flow_err, tuple(notes)


#: Physical ranges of run_frames' numbers (documented in ``focalnav odometry run --help``): a
#: frame rate a camera can have, a height a UAS flies at (the paper's flights: 0.5-30 m).
MIN_FPS, MAX_FPS = 1e-3, 1e5
MAX_HEIGHT_M = 1000.0
#: The frame rate of image files when neither --fps nor --frame-times is given.
DEFAULT_FPS = 200.0


def run_frames(frames, out, *, imu_csv=None, height_csv=None, height_m: float | None = None, ulog=None,
               fps: float | None = None, t0: float = 0.0, frame_times=None, time_offset: float = 0.0,
               attitude_units: str = "rad", mount_yaw_deg: float = 0.0, range_min_m: float = 0.0,
               range_max_m: float = float("inf"), range_offset_m: float = 0.0, tilt_compensation: bool = True,
               fov_deg: float = geo.FOV_DEG, noise_level: int = 0, f_of_h: geo.ScaleFunction | None = None,
               sensor: str = "chip", predict: bool = True, imu_yaw_std_deg: float = 0.5, quality_csv=None,
               overwrite: bool = False, seed: int = 0, target_xy=None, reference: str | None = None,
               reference_out=None, flow_out=None) -> FramesRun:
    """Run the simulated on-sensor VO (or the PX4FLOW-style baseline) on a user's downward image
    sequence, post-process it by eqs. (1)-(5) and write the track (TUM).

    Parameters
    ----------
    frames : image paths (png/jpg/npy grey or colour, 0..255) or folders of them, in time order;
        or one recording, a source spec (``video:run.mp4``, ``bag:run.bag:/camera``,
        ``euroc:DIR``, ``tum:DIR``, ``kitti:DIR:00``; :mod:`focalnav.io`), read frame by frame
    out : path of the TUM file to write (refused if it exists, unless ``overwrite``)
    imu_csv : attitude CSV (:func:`~focalnav.systems.odometry.inputs.read_attitude_csv`:
        ``t,roll,pitch,yaw`` in ``attitude_units`` or ``t,qw,qx,qy,qz``); or ``ulog``, a PX4 log
        (attitude and distance to the ground); neither: the chip's own rotation gives the headings
    height_csv : rangefinder CSV ``t,height_m[,valid]``, or ``height_m`` constant; readings
        outside (``range_min_m``, ``range_max_m``] are invalid; ``range_offset_m`` is added;
        tilt-compensated by ``cos(roll) cos(pitch)`` when the attitude is known
    frame_times : a file of frame times (one per frame); else, with ``fps`` given, frame k is at
        ``t0 + k / fps`` s; else a recording's own frame times (video container, bag stamps,
        ``times.txt``, EuRoC/TUM stamps); else (image files) ``t0 + k / 200`` s
    time_offset : s added to every sensor time to put it on the frames' clock
    mount_yaw_deg : the camera's rotation about the body z from the nominal downward mount
        (image columns to the body's right), anticlockwise seen from above
    sensor : ``chip`` (the on-sensor alignment VO) or ``px4flow`` (the PX4FLOW-style baseline)
    f_of_h : the scaling f(h) (default 1); quality_csv : per-frame strength / key-frame /
        saturation flags written here when given
    target_xy : (x, y) m of a known ground target in the output frame (ENU about the start with
        an attitude, else x along the first frame's forward axis): target extraction
        (flood-and-invert) runs on the chip after the VO each frame and resets the position where
        the target is detected (the paper's target correction; chip only)
    reference, reference_out : the PX4 log's (``ulog``) own position, ``gps`` (fixes with a 3-D
        fix, ENU about the first) or ``local-position`` (the estimator's), re-origined at the
        first frame and written as TUM to ``reference_out``; the errors against it are returned
    flow_out : the log's optical-flow sensor (``optical_flow`` / ``sensor_optical_flow``)
        integrated as the PX4FLOW-style baseline on the same flight, written as TUM
    """
    from focalnav.core.errors import InputError
    from focalnav.core.output import check_targets, write_text_atomic
    from focalnav.core.trajectory import write_trajectory
    from focalnav.io import has_frame_times, is_recording, iter_image_inputs
    from focalnav.io.folders import ImageFiles
    from focalnav.systems.odometry import inputs

    if sensor not in ("chip", "px4flow"):
        raise InputError(f"sensor must be chip or px4flow, got {sensor!r}")
    target_xy = _target_xy(target_xy, sensor)
    if fps is not None and not (np.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise InputError(f"--fps must be > 0 ({MIN_FPS:g} to {MAX_FPS:g} frames per second), got {fps}")
    if not (np.isfinite(fov_deg) and 0 < fov_deg < 180):
        raise InputError(f"--fov-deg must be between 0 and 180 degrees (exclusive), got {fov_deg}")
    if height_m is not None and not (np.isfinite(height_m) and 0 < height_m <= MAX_HEIGHT_M):
        raise InputError(f"--height-m must be > 0 and at most {MAX_HEIGHT_M:g} m, got {height_m}")
    if not np.isfinite(time_offset):
        raise InputError(f"--time-offset must be a number, got {time_offset}")
    check_targets([p for p in (out, quality_csv, reference_out, flow_out) if p is not None], overwrite=overwrite)
    _check_log_outputs(ulog, reference, reference_out, flow_out)
    items = [frames] if isinstance(frames, (str, os.PathLike)) else list(frames)
    # image files and folders: the count is known, so the times and the sensors are checked before
    # any frame is run; a recording (video:, bag:, kitti:, euroc:, tum:, ...) is read frame by frame
    # and its times are known only at its end
    recording = any(is_recording(i) for i in items)
    timed = has_frame_times(items)  # one recording with its own clock
    files = None if recording else ImageFiles([Path(i) for i in items]).files
    if files is not None and len(files) < 2:
        raise InputError("need at least 2 frames")
    sensor_kw = dict(imu_csv=imu_csv, attitude_units=attitude_units, height_csv=height_csv, height_m=height_m,
                     ulog=ulog, time_offset=time_offset, range_min_m=range_min_m, range_max_m=range_max_m,
                     range_offset_m=range_offset_m, tilt_compensation=tilt_compensation)
    if recording:  # the argument checks of _sensors, before the whole recording is run
        _sensors(None, **sensor_kw)

    def frame_times_of(n: int, own: np.ndarray | None) -> np.ndarray:
        if frame_times is not None:
            return inputs.read_frame_times(frame_times, n)
        if fps is None and own is not None:
            if not (np.isfinite(own).all() and (np.diff(own) > 0).all()):
                raise InputError(f"{items[0]}: the recording's frame times are not strictly increasing;"
                                 " give --fps or --frame-times")
            return own
        return t0 + np.arange(n) / (DEFAULT_FPS if fps is None else fps)

    if files is not None:
        times = frame_times_of(len(files), None)
        rpy, heights = _sensors(times, **sensor_kw)
        stream = ImageFiles(files).read("frames")
    else:
        stream = iter_image_inputs(items)
    motion, rotation, new_key, strength, saturated, chip, own_t, boxes = [], [], [], [], [], [], [], []
    h = w = None
    cfg = od.OdometryConfig()
    for frame in stream:
        img = frame.image
        if h is None:
            h, w = img.shape
            if sensor == "chip":
                vo = od.TrackingVO(height=h, width=w, noise_level=noise_level, seed=seed, predict=predict)
            else:
                from focalnav.systems.odometry.px4flow import PX4Flow

                flow = PX4Flow(focal_px=w / 2 / np.tan(np.radians(fov_deg) / 2))
        if img.shape != (h, w):
            raise InputError(f"{frame.name}: frame of {img.shape[0]} x {img.shape[1]} px, the first is {h} x {w}")
        own_t.append(frame.t_s)
        if sensor == "chip":
            st = vo.step(np.clip(img, 0, None) / 255.0)
            motion.append(st.motion_px)
            rotation.append(st.rotation_rad)
            new_key.append(st.new_key)
            strength.append(st.strength)
            saturated.append(st.saturated)
            if target_xy is not None:
                boxes.append(od.detect_target(vo, cfg))
            chip.append(st.chip_time_s)
        else:
            grey = np.clip(np.round(img), 0, 255).astype(np.uint8)
            motion.append(flow.step(grey).flow_px)
            rotation.append(0.0)
            new_key.append(True)  # frame to frame: each frame is its own reference
            strength.append(1.0)
            saturated.append(False)
    n = len(own_t)
    if n < 2:
        raise InputError(f"need at least 2 frames, got {n}")
    motion, rotation = np.array(motion, float).reshape(n, 2), np.array(rotation, float)
    new_key, strength, saturated = np.array(new_key, bool), np.array(strength, float), np.array(saturated, bool)
    if files is None:
        times = frame_times_of(n, np.array(own_t) if timed else None)
        rpy, heights = _sensors(times, **sensor_kw)
    if sensor == "px4flow":
        motion = np.nan_to_num(motion)
    traj, notes, n_resets = _post_process(times, motion, new_key, rotation, rpy, heights, fov_deg=fov_deg,
                                          width_px=w, f_of_h=f_of_h, mount_yaw_rad=np.radians(mount_yaw_deg),
                                          imu_yaw_std_rad=np.radians(imu_yaw_std_deg),
                                          boxes=np.array(boxes).reshape(-1, 4) if boxes else None,
                                          target_xy=target_xy)
    if files is None and timed and frame_times is None and fps is None:
        notes += (f"frame times from the recording's own clock ({times[0]:.6f} to {times[-1]:.6f} s)",)
    if saturated.any():
        notes += (f"{int(saturated.sum())} frame(s) with the search still moving in its last iteration: the "
                  f"motion there may be under-read (too fast)",)
    ref_err, flow_err, log_notes = _log_outputs(traj, rpy, ulog=ulog, time_offset=time_offset, reference=reference,
                                                reference_out=reference_out, flow_out=flow_out)
    notes += log_notes
    write_trajectory(out, traj)
    if quality_csv is not None:
        rows = ["t,strength,new_key,saturated,dx,dy,rotation_rad"]
        rows += [f"{t!r},{s:.6f},{int(nk)},{int(sa)},{m[0]:g},{m[1]:g},{r!r}"
                 for t, s, nk, sa, m, r in zip(times, strength, new_key, saturated, motion, rotation, strict=True)]
        write_text_atomic(quality_csv, "\n".join(rows) + "\n")
    return FramesRun(traj, out, n, int(new_key.sum()), float(np.mean(chip[1:])) if len(chip) > 1 else float("nan"),
                     notes, int(saturated.sum()), ref_err, flow_err, n_resets)


def run_readings(readings_csv, out, *, imu_csv=None, height_csv=None, height_m: float | None = None, ulog=None,
                 time_offset: float = 0.0, attitude_units: str = "rad", mount_yaw_deg: float = 0.0,
                 range_min_m: float = 0.0, range_max_m: float = float("inf"), range_offset_m: float = 0.0,
                 tilt_compensation: bool = True, fov_deg: float = geo.FOV_DEG, width_px: int = geo.WIDTH_PX,
                 f_of_h: geo.ScaleFunction | None = None, imu_yaw_std_deg: float = 0.5,
                 overwrite: bool = False, reference: str | None = None, reference_out=None,
                 flow_out=None) -> FramesRun:
    """The paper's eqs. (1)-(5) applied offline to a real chip's per-frame pixel shifts
    (:func:`~focalnav.systems.odometry.inputs.read_chip_readings`), with the same sensor inputs
    as :func:`run_frames`; writes the track (TUM)."""
    from focalnav.core.output import check_targets
    from focalnav.core.trajectory import write_trajectory
    from focalnav.systems.odometry import inputs

    check_targets([p for p in (out, reference_out, flow_out) if p is not None], overwrite=overwrite)
    _check_log_outputs(ulog, reference, reference_out, flow_out)
    rd = inputs.read_chip_readings(readings_csv)
    rpy, heights = _sensors(rd.times, imu_csv=imu_csv, attitude_units=attitude_units, height_csv=height_csv,
                            height_m=height_m, ulog=ulog, time_offset=time_offset, range_min_m=range_min_m,
                            range_max_m=range_max_m, range_offset_m=range_offset_m,
                            tilt_compensation=tilt_compensation)
    traj, notes, _ = _post_process(rd.times, rd.motion_px, rd.new_key, rd.rotation_rad, rpy, heights,
                                   fov_deg=fov_deg, width_px=width_px, f_of_h=f_of_h,
                                   mount_yaw_rad=np.radians(mount_yaw_deg), imu_yaw_std_rad=np.radians(imu_yaw_std_deg))
    ref_err, flow_err, log_notes = _log_outputs(traj, rpy, ulog=ulog, time_offset=time_offset, reference=reference,
                                                reference_out=reference_out, flow_out=flow_out)
    write_trajectory(out, traj)
    return FramesRun(traj, out, len(rd.times), int(rd.new_key.sum()), float("nan"), notes + log_notes, 0, ref_err,
                     flow_err)


__all__ = ["Calibration", "FramesRun", "as_trajectory", "calibrate", "gps_trajectory", "run_frames",
           "run_readings", "tracks"]
