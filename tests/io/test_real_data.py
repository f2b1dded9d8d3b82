"""Every recording in ../shared/data/real read through focalnav.io: counts, time spans and
values against the files' own documentation (its README) and independent readers (numpy text
parsing, evo's bag reader, datetime)."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.core.imageio import load_image
from focalnav.core.trajectory import write_trajectory
from focalnav.io import (
    TimeWindow,
    iter_images,
    iter_stereo,
    open_source,
    parse_source,
    resolve_trajectory,
)
from focalnav.io.folders import read_kitti_calib, read_kitti_timestamps

pytest.importorskip("rosbags")
pytest.importorskip("pyulog")

KITTI_RAW = "sequences/kitti-raw-2011_09_26_drive_0001"
DRIVE = f"{KITTI_RAW}/2011_09_26_drive_0001_sync"


def test_kitti_odometry_first_six(real: Path) -> None:
    root = real / "sequences" / "kitti00-first6"
    src = open_source(f"kitti:{root}:00")
    streams = {s.name: s for s in src.streams()}
    assert {n: s.count for n, s in streams.items()} == {"image_0": 6, "image_1": 6, "stereo": 6, "poses": 4541}
    times = np.loadtxt(root / "sequences/00/times.txt")
    assert streams["image_0"].end_s == times[5]
    # KITTI 00 poses equal the text file: positions are its 4th, 8th and 12th numbers
    poses = resolve_trajectory(f"kitti:{root}")
    text = np.loadtxt(root / "poses/00.txt")
    np.testing.assert_array_equal(poses.positions_xyz, text[:, [3, 7, 11]])
    np.testing.assert_array_equal(poses.timestamps, times)
    # ... and the shared KITTI_00_gt.txt is the same sequence's ground truth
    np.testing.assert_allclose(text, np.loadtxt(real / "trajectories/KITTI_00_gt.txt"), atol=1e-6)
    pairs = list(iter_stereo(f"kitti:{root}", window=TimeWindow(stride=2)))
    assert [p.index for p in pairs] == [0, 2, 4]
    np.testing.assert_array_equal(pairs[1].right, load_image(root / "sequences/00/image_1/000002.png"))
    assert pairs[0].left.shape == (150, 496)  # the README's downscaled size
    calib = src.calib()  # type: ignore[attr-defined]
    assert calib["P0"].shape == (3, 4)
    assert calib["P0"][0, 0] == pytest.approx(718.856)  # KITTI 00's fx at full resolution


def test_kitti_raw_drive_0001(real: Path) -> None:
    src = open_source(f"kitti-raw:{real / KITTI_RAW}")
    streams = {s.name: s for s in src.streams()}
    assert streams["oxts/gps"].count == 108  # the README: packets for all 108 frames
    assert streams["image_02"].count == 6
    assert streams["stereo"].count == 6
    first = datetime(2011, 9, 26, 13, 2, 25, tzinfo=UTC).timestamp() + 0.964389445
    assert streams["oxts/gps"].start_s == pytest.approx(first, abs=1e-6)
    assert 10.5 < streams["oxts/gps"].duration_s < 11.5  # 108 frames at 10 Hz
    assert streams["oxts/gps"].rate_hz == pytest.approx(9.7, abs=0.3)
    packet0 = np.loadtxt(real / DRIVE / "oxts/data/0000000000.txt")
    fix = next(iter(src.read("oxts/gps")))
    assert (fix.latitude_deg, fix.longitude_deg, fix.altitude_m) == tuple(packet0[:3])
    assert 49.0 < fix.latitude_deg < 49.1 and 8.4 < fix.longitude_deg < 8.5  # Karlsruhe
    imu = list(src.read("oxts/imu", TimeWindow(max_count=3)))
    np.testing.assert_array_equal(imu[0].angular_velocity_rad_s, packet0[17:20])
    np.testing.assert_array_equal(imu[0].linear_acceleration_m_s2, packet0[11:14])
    poses = resolve_trajectory(f"kitti-raw:{real / KITTI_RAW}")
    np.testing.assert_allclose(poses.positions_xyz[0], 0.0, atol=1e-9)
    # forward speed vf integrated over the drive ~ the path length of the Mercator poses
    gps_t = poses.timestamps
    vf = np.array([np.loadtxt(p)[8] for p in sorted((real / DRIVE / "oxts/data").glob("*.txt"))])
    travelled = float(np.sum(0.5 * (vf[1:] + vf[:-1]) * np.diff(gps_t)))
    assert poses.length_m == pytest.approx(travelled, rel=0.03)
    for name in ("timestamps.txt", "timestamps_start.txt", "timestamps_end.txt"):
        assert len(read_kitti_timestamps(real / DRIVE / "velodyne_points" / name)) == 108
    calib = src.calib()  # type: ignore[attr-defined]
    assert set(calib) == {"cam_to_cam", "imu_to_velo", "velo_to_cam"}
    assert calib["cam_to_cam"]["P_rect_00"].shape == (3, 4)
    assert read_kitti_calib(real / KITTI_RAW / "calib_velo_to_cam.txt")["R"].shape == (3, 3)
    frames = list(iter_images(f"kitti-raw:{real / KITTI_RAW}"))
    assert len(frames) == 6
    np.testing.assert_array_equal(frames[3].image, load_image(real / DRIVE / "image_00/data/0000000003.png"))


@pytest.fixture(scope="module")
def bag_poses() -> dict:
    """The bag's ground-truth and ORB-SLAM topics, read once for this module."""
    bag = Path(__file__).resolve().parents[3] / "shared/data/real/trajectories/ROS_example.bag"
    if not bag.is_file():
        pytest.skip(f"{bag} missing (shared real data)")
    return {t: resolve_trajectory(f"bag:{bag}:/{t}") for t in ("groundtruth", "ORB-SLAM")}


def test_ros_bag_topics_and_poses_equal_evo(real: Path, bag_poses: dict) -> None:
    bag = real / "trajectories" / "ROS_example.bag"
    src = open_source(f"bag:{bag}")
    streams = {s.name: s for s in src.streams()}
    assert {n: (s.kind, s.count) for n, s in streams.items()} == {
        "groundtruth": ("pose", 12765), "ORB-SLAM": ("pose", 8362), "S-PTAM": ("pose", 5439)}
    span = max(s.end_s for s in streams.values()) - min(s.start_s for s in streams.values())
    assert span == pytest.approx(889.0, abs=1.0)  # the README's "889 s"
    from evo.tools import file_interface  # evo: a test-time oracle only (GPL)
    from rosbags.rosbag1 import Reader

    ours = bag_poses["groundtruth"]
    with Reader(bag) as reader:
        theirs = file_interface.read_bag_trajectory(reader, "groundtruth")
    np.testing.assert_allclose(ours.timestamps, theirs.timestamps, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(ours.positions_xyz, theirs.positions_xyz)
    # ours are normalised (the file's are unit to ~1e-7 only)
    np.testing.assert_allclose(ours.quat_wxyz, theirs.orientations_quat_wxyz, rtol=0, atol=1e-6)
    assert len(bag_poses["ORB-SLAM"]) == 8362


@pytest.mark.slow
def test_eval_traj_bag_route_equals_tum_route(real: Path, bag_poses: dict, tmp_path: Path, capsys) -> None:
    from focalnav.cli.main import main

    bag = real / "trajectories" / "ROS_example.bag"
    ref_tum = write_trajectory(tmp_path / "gt.tum", bag_poses["groundtruth"])
    est_tum = write_trajectory(tmp_path / "orb.tum", bag_poses["ORB-SLAM"])
    outs = []
    for ref, est in ((f"bag:{bag}:/groundtruth", f"bag:{bag}:/ORB-SLAM"), (ref_tum, est_tum)):
        assert main(["eval", "traj", "--ref", str(ref), "--est", str(est), "--align", "se3", "--json"]) == 0
        outs.append(capsys.readouterr().out)
    import json

    a, b = (json.loads(o) for o in outs)
    assert a == b
    assert a["n"] > 5000  # ORB-SLAM poses matched to ground truth within 20 ms
    # and the APE is evo's on the same TUM files
    from evo.core import metrics, sync
    from evo.tools import file_interface

    traj_ref = file_interface.read_tum_trajectory_file(str(ref_tum))
    traj_est = file_interface.read_tum_trajectory_file(str(est_tum))
    traj_ref, traj_est = sync.associate_trajectories(traj_ref, traj_est, max_diff=0.02)
    traj_est.align(traj_ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    assert a["rmse_m"] == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-6)


def test_px4_log_through_the_source_layer(real: Path) -> None:
    src = open_source(real / "flightlogs" / "px4-sample.ulg")  # a plain .ulg path
    streams = {s.name: s for s in src.streams()}
    assert streams["vehicle_attitude"].count == 6461
    assert streams["sensor_combined"].count == 17070
    assert streams["vehicle_local_position"].count == 678
    assert streams["vehicle_attitude"].duration_s == pytest.approx(69.0, abs=1.0)
    att = list(src.read("vehicle_attitude", TimeWindow(0.0, 1.0)))
    t = np.array([a.t_s for a in src.read("vehicle_attitude")])
    assert len(att) == np.count_nonzero(t - t[0] <= 1.0) == 89
    traj = resolve_trajectory(f"ulog:{real / 'flightlogs' / 'px4-sample.ulg'}:vehicle_local_position")
    assert len(traj) == 678


def test_tum_and_kitti_trajectory_files(real: Path) -> None:
    traj_dir = real / "trajectories"
    gt = resolve_trajectory(traj_dir / "freiburg1_xyz-groundtruth.txt")
    text = np.loadtxt(traj_dir / "freiburg1_xyz-groundtruth.txt")
    np.testing.assert_array_equal(gt.positions_xyz, text[:, 1:4])
    q = text[:, [7, 4, 5, 6]]  # 4-digit quaternions in the file, normalised when read
    np.testing.assert_allclose(gt.quat_wxyz, q / np.linalg.norm(q, axis=1, keepdims=True), rtol=0, atol=1e-12)
    est = resolve_trajectory(f"traj:{traj_dir / 'freiburg1_xyz-rgbdslam.txt'}")
    assert len(est) == len(np.loadtxt(traj_dir / "freiburg1_xyz-rgbdslam.txt"))
    for name in ("KITTI_00_gt.txt", "KITTI_00_ORB.txt"):
        poses = resolve_trajectory(f"traj:{traj_dir / name}:kitti")
        assert len(poses) == 4541  # the README's count
        np.testing.assert_array_equal(poses.positions_xyz, np.loadtxt(traj_dir / name)[:, [3, 7, 11]])
    assert len(np.loadtxt(traj_dir / "KITTI_00_gt_times.txt")) == 4541
    window = resolve_trajectory(traj_dir / "freiburg1_xyz-groundtruth.txt", window=TimeWindow(0, 2.0))
    assert window.timestamps[-1] - window.timestamps[0] <= 2.0 < gt.timestamps[-1] - gt.timestamps[0]


def test_stereo_pairs_as_image_files(real: Path) -> None:
    kitti = real / "stereo" / "kitti2015-0005_10"
    frames = list(iter_images([kitti / "stereo_left.png", kitti / "stereo_right.png"]))
    assert [f.image.shape for f in frames] == [(375, 1242), (375, 1242)]  # README: 1242 x 375
    # the Middlebury "PNG" files are TIFF data under a .png name: refused, naming the file
    with pytest.raises(InputError, match=r"left\.png: .*not a PNG"):
        list(iter_images(f"images:{real / 'stereo' / 'middlebury2003-cones'}"))
    assert parse_source(kitti).kind == "images"


@pytest.mark.slow
def test_stereo_detect_source_equals_folder_route(real: Path, tmp_path: Path, capsys) -> None:
    from focalnav.cli.main import main

    root = real / "sequences" / "kitti00-first6"
    seq = root / "sequences" / "00"
    mapping = tmp_path / "map.json"
    roi = ["--roi", "100,90,400,150"]
    assert main(["stereo", "fit", str(seq / "image_0/000000.png"), str(seq / "image_1/000000.png"),
                 str(seq / "image_0/000003.png"), str(seq / "image_1/000003.png"), *roi,
                 "--out", str(mapping)]) == 0
    capsys.readouterr()
    runs = []
    for inputs in (["--source", f"kitti:{root}:00"],
                   ["--left-dir", str(seq / "image_0"), "--right-dir", str(seq / "image_1")]):
        assert main(["stereo", "detect", *inputs, "--mapping", str(mapping), *roi, "--json"]) == 0
        runs.append([json.loads(line) for line in capsys.readouterr().out.splitlines()])
    for rec in (*runs[0], *runs[1]):
        rec.pop("time_ms")
    assert len(runs[0]) == 6
    assert runs[0] == runs[1]
    assert main(["stereo", "detect", "--source", f"kitti:{root}", "--left-dir", str(seq),
                 "--mapping", str(mapping)]) == 2
    assert "not both" in capsys.readouterr().err
