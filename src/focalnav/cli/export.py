"""``focalnav export``: episodes and run folders to the formats robotics tools read.

- ``focalnav export EPISODE.npz --mcap out.mcap [--no-frames]``: poses, camera frames, sensor
  readings and ground truth as MCAP (open it in Foxglove); ``--mcap-profile ros2`` writes ROS 2
  messages (CDR, ``ros2msg`` schemas) instead, for ROS 2 tools;
- ``focalnav export EPISODE.npz --tum out.txt | --kitti out.txt | --euroc out.csv``: the true
  trajectory (several outputs may be given at once);
- ``focalnav export RUN_DIR --mcap out.mcap``: a run folder's log and stored trials as MCAP.

Each output calls one library function of :mod:`focalnav.export`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from focalnav.core.errors import InputError

_TRAJ = ("tum", "kitti", "euroc")
MCAP_PROFILES = ("foxglove", "ros2")  # focalnav.export.trajectories.MCAP_PROFILES (not imported: --help stays cheap)


def _cmd_export(args: argparse.Namespace) -> int:
    src: Path = args.source
    outputs = {fmt: getattr(args, fmt) for fmt in ("mcap", *_TRAJ) if getattr(args, fmt)}
    rosbag = getattr(args, "rosbag", None)
    if not outputs and rosbag is None:
        raise InputError("nothing to export: give --mcap, --rosbag, --tum, --kitti and/or --euroc")
    if src.is_dir():
        if set(outputs) != {"mcap"} or rosbag is not None:
            raise InputError(f"{src} is a run folder: only --mcap applies to it")
        if args.mcap_profile != "foxglove":
            raise InputError(f"{src} is a run folder: --mcap-profile {args.mcap_profile} applies to episodes only"
                             " (a run folder's log is written with Foxglove's schemas)")
        from focalnav.export.mcap_log import write_run_mcap

        print(write_run_mcap(src, outputs["mcap"], overwrite=args.overwrite))
        return 0
    from focalnav.core.output import check_targets
    from focalnav.export.trajectories import write_episode_trajectories
    from focalnav.world.episode import load_episode

    check_targets(outputs.values(), overwrite=args.overwrite)  # all targets before reading
    if rosbag is not None:  # a ROS 2 bag is a folder
        check_targets(folders=[rosbag], overwrite=args.overwrite)
    episode = load_episode(src)
    written = write_episode_trajectories(
        episode, {fmt: outputs[fmt] for fmt in _TRAJ if fmt in outputs},
        mcap=outputs.get("mcap"), frames=not args.no_frames, overwrite=args.overwrite,
        mcap_profile=args.mcap_profile) if outputs else []
    if rosbag is not None:
        from focalnav.export.rosbag import write_episode_rosbag

        written = [*written, write_episode_rosbag(episode, rosbag, frames=not args.no_frames,
                                                  storage=args.rosbag_storage, overwrite=args.overwrite)]
    for path in written:
        print(path)
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``export`` to the top-level subparsers."""
    ex = sub.add_parser(
        "export", help="export an episode (.npz) or a run folder to MCAP / TUM / KITTI / EuRoC",
        description="Export an episode file written by focalnav (NPZ) to MCAP (Foxglove) and"
                    " trajectory files, or a run folder's log and results to MCAP.")
    ex.add_argument("source", type=Path, metavar="EPISODE.npz|RUN_DIR")
    ex.add_argument("--mcap", type=Path, metavar="OUT.mcap",
                    help='MCAP file (needs pip install "focalnav[mcap]")')
    ex.add_argument("--mcap-profile", choices=MCAP_PROFILES, default="foxglove",
                    help="foxglove: Foxglove's JSON schemas, PNG frames (default); ros2: ROS 2 messages"
                         ' in CDR with ros2msg schemas (sensor_msgs, tf2_msgs, geometry_msgs; needs'
                         ' pip install "focalnav[mcap,io]"; docs/ecosystem.md)')
    ex.add_argument("--rosbag", type=Path, metavar="OUT_DIR",
                    help='ROS 2 bag folder (needs pip install "focalnav[io]"; docs/data.md)')
    ex.add_argument("--rosbag-storage", choices=("sqlite3", "mcap"), default="sqlite3",
                    help="file format inside the ROS 2 bag (default sqlite3)")
    ex.add_argument("--tum", type=Path, metavar="OUT.txt", help="TUM trajectory (t x y z qx qy qz qw)")
    ex.add_argument("--kitti", type=Path, metavar="OUT.txt", help="KITTI poses (3x4 per line)")
    ex.add_argument("--euroc", type=Path, metavar="OUT.csv", help="EuRoC CSV (t[ns], p, q_wxyz)")
    ex.add_argument("--no-frames", action="store_true", help="MCAP / ROS 2 bag without the camera frames")
    ex.set_defaults(handler=_cmd_export)
