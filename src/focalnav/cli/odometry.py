"""``focalnav odometry`` and ``focalnav eval``: the odometry system on a user's own data.

- ``focalnav odometry run FRAMES...|SOURCE --out track.tum [--imu IMU.csv | --ulog LOG.ulg] (--height H.csv |
  --height-m H) [--fps 200 | --frame-times T.txt] [--time-offset S] [--sensor chip|px4flow]
  [--target-xy X,Y] [--reference gps|local-position --reference-out REF.tum] [--flow-out F.tum] ...``:
  the simulated on-sensor alignment VO on a downward image sequence, post-processed by the
  paper's equations (1)-(5), written as TUM; with a PX4 log, its GPS/local position as a
  reference and its optical-flow sensor as the PX4FLOW-style baseline beside it.
- ``focalnav odometry readings SHIFTS.csv --out track.tum ...``: the same post-processing of a
  real chip's per-frame pixel shifts.
- ``focalnav eval traj --ref REF --est EST [--format | --ref-format | --est-format tum|kitti|euroc]
  [--align none|se3|sim3] [--max-dt S] [--planar] [--kitti-segments] [--json]``: as evo_ape
  (nearest-stamp association, 3-D alignment then projection for ``--planar``): track length
  difference, mean/RMSE absolute error, end-point distance (m and %), position-only segment
  drift, and with ``--kitti-segments`` the KITTI devkit's segment errors.

Each command calls one library function and prints.
"""

from __future__ import annotations

import argparse
import json
import math


def _f_of_h(text):
    """``--f-h 3:1.02,5:1.0,7:0.97`` -> a fitted ScaleFunction (None when not given)."""
    if text is None:
        return None
    from focalnav.core.errors import InputError
    from focalnav.systems.odometry.geometry import ScaleFunction

    try:
        pairs = [tuple(float(v) for v in item.split(":")) for item in text.split(",") if item.strip()]
    except ValueError:
        raise InputError(f"--f-h: expected height:scale pairs like 3:1.02,5:1.0, got {text!r}") from None
    if not pairs or any(len(pr) != 2 for pr in pairs):
        raise InputError(f"--f-h: expected height:scale pairs like 3:1.02,5:1.0, got {text!r}")
    hs = [pr[0] for pr in pairs]
    if len(set(hs)) != len(hs):
        raise InputError(f"--f-h: duplicate calibration height in {text!r}")
    return ScaleFunction.fit(hs, [pr[1] for pr in pairs])


def _sensor_kwargs(args: argparse.Namespace) -> dict:
    return dict(imu_csv=args.imu, height_csv=args.height, height_m=args.height_m, ulog=args.ulog,
                time_offset=args.time_offset, attitude_units=args.attitude_units, mount_yaw_deg=args.mount_yaw_deg,
                range_min_m=args.range_min_m, range_max_m=args.range_max_m, range_offset_m=args.range_offset_m,
                tilt_compensation=not args.no_tilt_compensation, fov_deg=args.fov_deg, f_of_h=_f_of_h(args.f_h),
                imu_yaw_std_deg=args.imu_yaw_std_deg, overwrite=args.overwrite, reference=args.reference,
                reference_out=args.reference_out, flow_out=args.flow_out)


def _target_xy(text):
    """``--target-xy 48,2`` -> (48.0, 2.0) (None when not given)."""
    if text is None:
        return None
    from focalnav.core.errors import InputError

    try:
        xy = tuple(float(v) for v in text.split(","))
    except ValueError:
        xy = ()
    if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
        raise InputError(f"--target-xy: expected two numbers x,y in metres like 48,2, got {text!r}")
    return xy


def _print_run(args, res) -> None:
    end = res.trajectory.positions_xyz[-1]
    chip = ("" if math.isnan(res.chip_time_s) else
            f", chip {1e6 * res.chip_time_s:.0f} us/frame ({1 / res.chip_time_s:.0f} Hz possible)")
    print(f"{args.out}: {res.n_frames} frames, {res.key_frames} key-frames, end ({end[0]:.3f}, {end[1]:.3f}) m, "
          f"track {res.trajectory.length_m:.2f} m{chip}")
    for note in res.notes:
        print(f"note: {note}")
    for what, e in (("track", res.reference_errors), ("flow sensor track", res.flow_errors)):
        if e is not None:
            print(f"{what} vs the log's {args.reference or 'gps'} ({e.n} positions, x-y): mean abs error "
                  f"{e.mean_abs_error_m:.3f} m, end point {e.end_point_m:.3f} m, length {e.length_diff_pct:+.2f} % "
                  f"(the reference's own error is not known)")


def _cmd_run(args: argparse.Namespace) -> int:
    from focalnav.systems.odometry.evaluate import run_frames

    if args.noise not in (0, 1, 2, 3):
        from focalnav.core.errors import InputError

        raise InputError(f"--noise must be 0, 1, 2 or 3, got {args.noise}")
    res = run_frames(args.frames, args.out, fps=args.fps, frame_times=args.frame_times, noise_level=args.noise,
                     sensor=args.sensor, predict=not args.no_predict, quality_csv=args.quality,
                     target_xy=_target_xy(args.target_xy), **_sensor_kwargs(args))
    _print_run(args, res)
    return 0


def _cmd_readings(args: argparse.Namespace) -> int:
    from focalnav.systems.odometry.evaluate import run_readings

    res = run_readings(args.readings, args.out, width_px=args.width_px, **_sensor_kwargs(args))
    _print_run(args, res)
    return 0


def _sensor_args(p) -> None:
    p.add_argument("--out", required=True, help="TUM file to write")
    p.add_argument("--overwrite", action="store_true", help="replace --out (and --quality) if they exist")
    p.add_argument("--imu", help="attitude CSV: t,roll,pitch,yaw (see --attitude-units) or t,qw,qx,qy,qz (FLU->ENU)")
    p.add_argument("--attitude-units", choices=("rad", "deg"), default="rad", help="units of roll/pitch/yaw in --imu")
    p.add_argument("--ulog", help="PX4 ULog (.ulg): attitude and distance to the ground from the log")
    p.add_argument("--height", help="rangefinder CSV: t,height_m[,valid]")
    p.add_argument("--height-m", type=float, help="constant height above ground, m (0, 1000]")
    p.add_argument("--range-min-m", type=float, default=0.0, help="rangefinder readings at or below this are invalid")
    p.add_argument("--range-max-m", type=float, default=float("inf"), help="readings above this are invalid")
    p.add_argument("--range-offset-m", type=float, default=0.0, help="added to every rangefinder reading (m)")
    p.add_argument("--no-tilt-compensation", action="store_true",
                   help="do not multiply the range by cos(roll) cos(pitch)")
    p.add_argument("--time-offset", type=float, default=0.0, help="s added to the IMU/rangefinder/log times")
    p.add_argument("--mount-yaw-deg", type=float, default=0.0,
                   help="camera rotation about the body z from the nominal mount (columns to the right)")
    p.add_argument("--imu-yaw-std-deg", type=float, default=0.5, help="IMU yaw noise for the heading fusion")
    p.add_argument("--fov-deg", type=float, default=50.0, help="horizontal field of view, degrees in (0, 180) (default 50)")
    p.add_argument("--f-h", help="the scaling f(h) as height:scale pairs, e.g. 3:1.02,5:1.0,7:0.97 (default 1)")
    p.add_argument("--reference", choices=("gps", "local-position"),
                   help="with --ulog: compare the track with the log's own position (default gps when --reference-out"
                        " is given): GPS fixes with a 3-D fix, or the estimator's vehicle_local_position")
    p.add_argument("--reference-out", help="with --ulog: write that reference (TUM, ENU, re-origined at the first frame)")
    p.add_argument("--flow-out",
                   help="with --ulog: write the log's optical-flow sensor track (PX4FLOW-style baseline; TUM)")


def _clean(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def _cmd_eval(args: argparse.Namespace) -> int:
    import sys

    from focalnav.io import evaluate_sources as evaluate_files  # files or source specs

    e = evaluate_files(args.ref, args.est, ref_format=args.ref_format or args.format,
                       est_format=args.est_format or args.format, align_method=args.align, max_dt=args.max_dt,
                       planar=args.planar, kitti_segments=args.kitti_segments)
    for note in e.notes:
        print(f"focalnav: warning: {note}", file=sys.stderr)
    d = e.as_dict()
    if args.json:
        print(json.dumps({k: _clean(v) for k, v in d.items()}, sort_keys=True))
        return 0
    print(f"poses compared        {e.n}")
    print(f"alignment             {e.alignment.method}" + (f" ({e.alignment.note})" if e.alignment.note else "")
          + (f", scale {e.alignment.scale:.4f}" if e.alignment.method == "sim3" else "")
          + (" (3-D, then projected onto x-y)" if args.planar else ""))
    print(f"reference length      {e.ref_length_m:.3f} m")
    print(f"estimate length       {e.est_length_m:.3f} m ({e.length_diff_pct:+.2f} %)")
    print(f"mean abs error        {e.mean_abs_error_m:.3f} m")
    print(f"RMSE (APE)            {e.rmse_m:.6g} m")
    print(f"max error             {e.max_error_m:.3f} m")
    print(f"end-point distance    {e.end_point_m:.3f} m ({e.end_point_pct:.2f} % of the track)")
    drift = "n/a (track shorter than 100 m)" if math.isnan(e.segment_drift_pct) else f"{e.segment_drift_pct:.2f} %"
    print(f"segment drift (pos.)  {drift}")
    if args.kitti_segments:
        if e.kitti_segments:
            print(f"KITTI segments        {e.kitti_t_err_pct:.4f} % translation, {e.kitti_r_err_deg_per_m:.6f} deg/m "
                  f"rotation ({e.kitti_segments} segments of 100-800 m)")
        else:
            print("KITTI segments        n/a (track shorter than 100 m)")
    return 0


def add_commands(sub) -> None:
    """Add ``odometry run`` and ``eval traj`` to the top-level subparsers ``sub``."""
    odo = sub.add_parser("odometry", help="the odometry system: on-sensor VO on your own downward images")
    odo_sub = odo.add_subparsers(dest="odometry_command", required=True)
    run = odo_sub.add_parser("run", help="on-sensor image-alignment VO (simulated chip) on an image sequence")
    run.add_argument("frames", nargs="+", metavar="FRAMES",
                     help="downward grey or colour images (png, jpg, npy) or folders of them, in time order; or"
                          " one recording: video:clip.mp4, bag:run.bag:/camera, euroc:DIR, tum:DIR, kitti:DIR:00,"
                          " ... (docs/data.md), read frame by frame")
    _sensor_args(run)
    run.add_argument("--fps", type=float,
                     help="frame rate, 0.001 to 100000 Hz (frame k at k / fps s); default: a recording's own frame"
                          " times, else 200")
    run.add_argument("--frame-times",
                     help="file of frame times (one per line, or a CSV with a t column); without it (and without"
                          " --fps) a recording (video:, bag:, euroc:, tum:, kitti:) uses its own timestamps")
    run.add_argument("--noise", type=int, default=0, help="chip error-model level 0-3 (default 0)")
    run.add_argument("--sensor", choices=("chip", "px4flow"), default="chip",
                     help="the on-sensor VO or the PX4FLOW-style baseline on the same frames")
    run.add_argument("--no-predict", action="store_true", help="start the search at the last shift (no prediction)")
    run.add_argument("--quality", help="CSV to write: per-frame strength, key-frame and saturation flags")
    run.add_argument("--target-xy", metavar="X,Y",
                     help="a known ground target's position (m, in the output frame): target extraction on the chip"
                          " resets the position where it is detected (the paper's target correction)")
    run.set_defaults(handler=_cmd_run)
    rd = odo_sub.add_parser("readings", help="eqs. (1)-(5) on a real chip's per-frame pixel shifts (CSV)")
    rd.add_argument("readings", help="CSV with t,dx,dy[,rotation_rad,new_key]")
    _sensor_args(rd)
    rd.add_argument("--width-px", type=int, default=256, help="the chip's width in px (default 256)")
    rd.set_defaults(handler=_cmd_readings)
    ev = sub.add_parser("eval", help="evaluate trajectories")
    ev_sub = ev.add_subparsers(dest="eval_command", required=True)
    tr = ev_sub.add_parser("traj", help="compare an estimated trajectory with a reference")
    tr.add_argument("--ref", required=True,
                    help="reference: trajectory file or source spec (bag:run.bag:/groundtruth, kitti:DIR:00, ...; docs/data.md)")
    tr.add_argument("--est", required=True, help="estimate: trajectory file or source spec")
    tr.add_argument("--format", choices=("tum", "kitti", "euroc"), default="tum", help="format of both files")
    tr.add_argument("--ref-format", choices=("tum", "kitti", "euroc"), help="format of --ref (default --format)")
    tr.add_argument("--est-format", choices=("tum", "kitti", "euroc"), help="format of --est (default --format)")
    tr.add_argument("--align", choices=("none", "se3", "sim3"), default="none",
                    help="Umeyama alignment (a straight-line track falls back to aligning the start)")
    tr.add_argument("--max-dt", type=float, default=0.02,
                    help="pair each pose of the shorter trajectory with the nearest-in-time one within this (s)")
    tr.add_argument("--planar", action="store_true", help="align in 3-D, then compare x, y only (evo's --project_to_plane xy)")
    tr.add_argument("--kitti-segments", action="store_true",
                    help="the KITTI devkit's segment errors (100..800 m, every 10th pose)")
    tr.add_argument("--json", action="store_true", help="print one JSON object")
    tr.set_defaults(handler=_cmd_eval)
