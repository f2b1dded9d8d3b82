"""``focalnav odometry`` and ``focalnav eval``: the odometry system on a user's own data.

- ``focalnav odometry run FRAMES... --out track.tum [--imu IMU.csv] (--height H.csv | --height-m H)
  [--fps 200] [--fov-deg 50] [--noise 0..3]``: the simulated on-sensor alignment VO on a downward
  image sequence, post-processed by the paper's equations (1)-(5), written as TUM.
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


def _cmd_run(args: argparse.Namespace) -> int:
    from focalnav.systems.odometry.evaluate import run_frames

    if args.noise not in (0, 1, 2, 3):
        from focalnav.core.errors import InputError

        raise InputError(f"--noise must be 0, 1, 2 or 3, got {args.noise}")
    res = run_frames(args.frames, args.out, imu_csv=args.imu, height_csv=args.height, height_m=args.height_m,
                     fps=args.fps, fov_deg=args.fov_deg, noise_level=args.noise)
    end = res.trajectory.positions_xyz[-1]
    print(f"{args.out}: {res.n_frames} frames, {res.key_frames} key-frames, end ({end[0]:.3f}, {end[1]:.3f}) m, "
          f"track {res.trajectory.length_m:.2f} m, chip {1e6 * res.chip_time_s:.0f} us/frame "
          f"({1 / res.chip_time_s:.0f} Hz possible)")
    for note in res.notes:
        print(f"note: {note}")
    return 0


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
    run.add_argument("frames", nargs="+", help="downward grey or colour images (png, jpg, npy), in time order")
    run.add_argument("--out", required=True, help="TUM file to write")
    run.add_argument("--imu", help="CSV with columns t,roll,pitch,yaw (s, rad)")
    run.add_argument("--height", help="CSV with columns t,height_m (rangefinder)")
    run.add_argument("--height-m", type=float, help="constant height above ground, m (0, 1000]")
    run.add_argument("--fps", type=float, default=200.0, help="frame rate, 0.001 to 100000 Hz (frame k at k / fps s; default 200)")
    run.add_argument("--fov-deg", type=float, default=50.0, help="horizontal field of view, degrees in (0, 180) (default 50)")
    run.add_argument("--noise", type=int, default=0, help="chip error-model level 0-3 (default 0)")
    run.set_defaults(handler=_cmd_run)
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
