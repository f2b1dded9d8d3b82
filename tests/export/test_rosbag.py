"""ROS 2 bag export: a simulated episode (IMU, sonar, IR, grey float and RGB frames) is written,
read back through focalnav.io's bag reader and rosbags' own reader, and compared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from focalnav.core.errors import FocalnavError
from focalnav.export.rosbag import write_episode_rosbag
from focalnav.io import open_source, resolve_trajectory
from focalnav.world.episode import Episode
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import ConstantController, simulate
from focalnav.world.vehicles import CarCommand, VehicleState, make_vehicle


@pytest.fixture(scope="module")
def episode() -> Episode:
    sc = get_scenario("proximity-test-room-v1")
    sensors = {"imu": make_sensor("imu"), "sonar": make_sensor("sonar")}
    rng = np.random.default_rng(5)
    frame_fn = lambda t, st: {"ppa": rng.random((6, 8)).astype(np.float32) * 255,  # noqa: E731
                              "rgb": rng.integers(0, 256, (4, 5, 3), dtype=np.uint8)}
    return simulate(sc.scene(0), make_vehicle("ackermann-car"), VehicleState(position=(-2.5, 0.0, 0.0)),
                    ConstantController(CarCommand(steer=0.1, speed=0.5)), rate_hz=20.0, duration_s=1.0,
                    sensors=sensors, seed=3, frame_fn=frame_fn, frame_every=5)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_round_trip_through_the_reader(tmp_path: Path, episode: Episode, storage: str) -> None:
    t0 = 1_700_000_000_000_000_000
    out = write_episode_rosbag(episode, tmp_path / "ep", t0_ns=t0, storage=storage)
    assert (out / "metadata.yaml").is_file()
    # The storage file and the metadata name the final folder, never the temporary one.
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["metadata.yaml", f"ep.{'db3' if storage == 'sqlite3' else 'mcap'}"])
    assert ".tmp" not in (out / "metadata.yaml").read_text(encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep"]
    src = open_source(f"bag:{out}")
    streams = {s.name: s for s in src.streams()}
    n, f = len(episode), len(episode.frame_timestamps)
    assert {k: (s.kind, s.count) for k, s in streams.items()} == {
        "/pose": ("pose", n), "/tf": ("other", n), "/sensors/imu": ("imu", n),
        "/sensors/sonar": ("range", n), "/camera/ppa": ("image", f), "/camera/rgb": ("image", f)}
    traj = resolve_trajectory(f"bag:{out}:/pose")
    np.testing.assert_allclose(traj.timestamps, t0 * 1e-9 + episode.timestamps, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(traj.positions_xyz, episode.positions_xyz)
    np.testing.assert_allclose(traj.quat_wxyz, episode.quat_wxyz, rtol=0, atol=1e-12)
    imu = list(src.read("/sensors/imu"))
    np.testing.assert_array_equal([s.angular_velocity_rad_s for s in imu], episode.readings["imu.gyro_body"])
    np.testing.assert_array_equal([s.linear_acceleration_m_s2 for s in imu], episode.readings["imu.accel_body"])
    sonar = episode.sensor("sonar")
    rf = "range_m" if "range_m" in sonar else "distance_m"
    got = np.array([r.range_m for r in src.read("/sensors/sonar")])
    want = np.asarray(sonar[rf], float)
    ok = np.isfinite(got)
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-6)  # float32 on the wire
    ppa = list(src.read("/camera/ppa"))
    np.testing.assert_array_equal(ppa[1].image, episode.frames["ppa"][1])  # 32FC1: exact
    rgb = next(iter(src.read("/camera/rgb")))
    luma = episode.frames["rgb"][0].astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    np.testing.assert_allclose(rgb.image, luma, atol=1e-3)


def test_rosbags_reads_standard_messages(tmp_path: Path, episode: Episode) -> None:
    from rosbags.highlevel import AnyReader

    out = write_episode_rosbag(episode, tmp_path / "ep", frames=False)
    with AnyReader([out]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        conn = next(c for c in reader.connections if c.topic == "/tf")
        _, _, raw = next(iter(reader.messages(connections=[conn])))
        tf = reader.deserialize(raw, conn.msgtype)
    assert types == {"/pose": "geometry_msgs/msg/PoseStamped", "/tf": "tf2_msgs/msg/TFMessage",
                     "/sensors/imu": "sensor_msgs/msg/Imu", "/sensors/sonar": "sensor_msgs/msg/Range"}
    assert tf.transforms[0].child_frame_id == "base_link"
    assert tf.transforms[0].transform.translation.x == episode.positions_xyz[0, 0]


def test_refuses_existing_and_overwrites_atomically(tmp_path: Path, episode: Episode) -> None:
    out = write_episode_rosbag(episode, tmp_path / "ep", frames=False)
    with pytest.raises(FocalnavError, match="overwrite"):
        write_episode_rosbag(episode, out, frames=False)
    write_episode_rosbag(episode, out, frames=True, overwrite=True)
    assert "/camera/ppa" in {s.name for s in open_source(f"bag:{out}").streams()}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep"]  # no temporary left behind
    with pytest.raises(FocalnavError, match="unknown bag storage"):
        write_episode_rosbag(episode, tmp_path / "x", storage="zip")
    (tmp_path / "file").write_text("")
    with pytest.raises(FocalnavError, match="not a folder"):
        write_episode_rosbag(episode, tmp_path / "file", overwrite=True)


def test_export_command_writes_a_rosbag(tmp_path: Path, episode: Episode, capsys) -> None:
    from focalnav.cli.main import main
    from focalnav.world.episode import save_episode

    npz = save_episode(tmp_path / "ep.npz", episode)
    bag = tmp_path / "ep_bag"
    assert main(["export", str(npz), "--rosbag", str(bag), "--tum", str(tmp_path / "ep.tum"),
                 "--rosbag-storage", "mcap"]) == 0
    assert str(bag) in capsys.readouterr().out
    assert any(p.suffix == ".mcap" for p in bag.iterdir())
    np.testing.assert_array_equal(resolve_trajectory(f"bag:{bag}:/pose").positions_xyz,
                                  resolve_trajectory(tmp_path / "ep.tum").positions_xyz)
    assert main(["export", str(npz), "--rosbag", str(bag)]) == 2  # exists: refused
    assert "overwrite" in capsys.readouterr().err
    assert main(["export", str(npz), "--rosbag", str(bag), "--overwrite"]) == 0
