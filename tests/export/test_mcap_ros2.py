"""The ROS 2 MCAP profile: episodes written with ros2msg schemas and CDR messages are read back
with mcap-ros2-support's decoder (its own .msg parser and CDR reader, independent of the
``rosbags`` serialiser that wrote them) and compared field by field with the episode."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("mcap", reason='the mcap package is not installed (pip install "focalnav[mcap]")')
pytest.importorskip("rosbags", reason='rosbags is not installed (pip install "focalnav[io]")')
mcap_ros2_decoder = pytest.importorskip(
    "mcap_ros2.decoder", reason="mcap-ros2-support is not installed (the test extra has it)")

import cv2  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

from focalnav.core.errors import FocalnavError  # noqa: E402
from focalnav.export.mcap_log import enu_to_geodetic, float_png_scale  # noqa: E402
from focalnav.export.mcap_ros2 import png_format, write_episode_mcap_ros2  # noqa: E402
from focalnav.world.drive import drive_scenario  # noqa: E402
from focalnav.world.episode import Episode, save_episode  # noqa: E402
from focalnav.world.scenarios import get_scenario  # noqa: E402


def _read(path: Path) -> tuple[str, dict[str, tuple[str, list[int], list[SimpleNamespace]]]]:
    """(profile, {topic: (schema name, log times ns, decoded messages)}), checking every
    channel is CDR with a ros2msg schema."""
    out: dict[str, tuple[str, list[int], list[SimpleNamespace]]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[mcap_ros2_decoder.DecoderFactory()])
        profile = reader.get_header().profile
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg", channel.topic
            entry = out.setdefault(channel.topic, (schema.name, [], []))
            entry[1].append(message.log_time)
            entry[2].append(decoded)
    return profile, out


def _ns(stamp: SimpleNamespace) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _xyz(v: SimpleNamespace) -> list[float]:
    return [v.x, v.y, v.z]


def _wxyz(q: SimpleNamespace) -> list[float]:
    return [q.w, q.x, q.y, q.z]


@pytest.fixture(scope="module")
def laser_episode() -> Episode:
    return drive_scenario("laser-course-v1", seed=2, duration_s=0.4, frames=True)


def test_laser_episode_poses_tf_ranges_frames_and_calibration(tmp_path: Path, laser_episode: Episode) -> None:
    ep = laser_episode
    t0 = 1_700_000_000_123_456_789
    profile, topics = _read(write_episode_mcap_ros2(ep, tmp_path / "ep.mcap", t0_ns=t0))
    assert profile == "ros2"
    stamps = [t0 + round(float(t) * 1e9) for t in ep.timestamps]
    # poses and the moving transform: float64 in CDR, so exact
    schema, times, msgs = topics["/pose"]
    assert schema == "geometry_msgs/msg/PoseStamped" and times == stamps
    assert [_ns(m.header.stamp) for m in msgs] == stamps and {m.header.frame_id for m in msgs} == {"world"}
    assert np.array_equal([_xyz(m.pose.position) for m in msgs], ep.positions_xyz)
    assert np.array_equal([_wxyz(m.pose.orientation) for m in msgs], ep.quat_wxyz)
    schema, _, msgs = topics["/tf"]
    assert schema == "tf2_msgs/msg/TFMessage" and all(len(m.transforms) == 1 for m in msgs)
    tfs = [m.transforms[0] for m in msgs]
    assert {(t.header.frame_id, t.child_frame_id) for t in tfs} == {("world", "base_link")}
    assert np.array_equal([_xyz(t.transform.translation) for t in tfs], ep.positions_xyz)
    assert np.array_equal([_wxyz(t.transform.rotation) for t in tfs], ep.quat_wxyz)
    mocap = topics["/sensors/mocap"]
    assert mocap[0] == "geometry_msgs/msg/PoseStamped"
    assert np.array_equal([_xyz(m.pose.position) for m in mocap[2]], ep.readings["mocap.position_xyz"])
    assert np.array_equal([_wxyz(m.pose.orientation) for m in mocap[2]], ep.readings["mocap.quat_wxyz"])
    # sonars: sensor_msgs/Range is float32; an invalid reading is NaN
    for name in ("sonar-left", "sonar-right", "sonar-rear"):
        schema, _, msgs = topics[f"/sensors/{name}"]
        assert schema == "sensor_msgs/msg/Range"
        assert {(m.radiation_type, m.header.frame_id) for m in msgs} == {(0, name)}  # ULTRASOUND
        want = np.where(ep.readings[f"{name}.valid"], ep.readings[f"{name}.range_m"], np.nan).astype(np.float32)
        np.testing.assert_array_equal(np.array([m.range for m in msgs], np.float32), want)
        assert all(m.max_range == math.inf for m in msgs)
    # static transforms: one message, the camera and sonar mounts against scipy's rotation
    schema, times, msgs = topics["/tf_static"]
    assert schema == "tf2_msgs/msg/TFMessage" and times == stamps[:1] and len(msgs) == 1
    static = {t.child_frame_id: t for t in msgs[0].transforms}
    assert set(static) == {"webcam", "sonar-left", "sonar-right", "sonar-rear"}
    assert {t.header.frame_id for t in static.values()} == {"base_link"}
    from scipy.spatial.transform import Rotation

    mount = get_scenario("laser-course-v1").cameras[0].cam2body
    q = static["webcam"].transform.rotation
    np.testing.assert_allclose(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix(), mount.rotation, atol=1e-12)
    assert _xyz(static["webcam"].transform.translation) == list(mount.translation)
    # frames: PNG, decoded by OpenCV, equal to the stack scaled once and rounded (numpy reference)
    schema, times, msgs = topics["/camera/webcam/image/compressed"]
    stack = ep.frames["webcam"]
    assert schema == "sensor_msgs/msg/CompressedImage" and len(msgs) == len(stack) == 7
    assert times == [t0 + round(float(t) * 1e9) for t in ep.frame_timestamps]
    scale = float_png_scale(stack)
    for m, img in zip(msgs, stack, strict=True):
        assert m.format == "mono8; png compressed" and m.header.frame_id == "webcam"
        back = cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(back, np.clip(np.round(img.astype(np.float64) * scale), 0, 255).astype(np.uint8))
    # calibration: 320 x 240, 60 deg horizontal field of view, pixel centres at (W-1)/2, (H-1)/2
    schema, info_times, infos = topics["/camera/webcam/camera_info"]
    assert schema == "sensor_msgs/msg/CameraInfo" and info_times == times
    f = 160.0 / np.tan(np.radians(30.0))
    c = infos[0]
    assert (c.width, c.height, c.header.frame_id, c.distortion_model) == (320, 240, "webcam", "plumb_bob")
    np.testing.assert_allclose(c.k, [f, 0, 159.5, 0, f, 119.5, 0, 0, 1], rtol=1e-12)
    np.testing.assert_allclose(np.reshape(c.p, (3, 4)), np.hstack([np.reshape(c.k, (3, 3)), np.zeros((3, 1))]))
    assert list(c.d) == [0.0] * 5 and list(c.r) == np.eye(3).ravel().tolist()
    # what the Foxglove profile has and ROS 2 has no message for is left out, not mislabelled
    assert not any(t.startswith("/truth") for t in topics)
    # a second reader: rosbags' AnyReader (through focalnav's bag source) opens the bare file
    from focalnav.io import open_source, resolve_trajectory

    path = tmp_path / "ep.mcap"
    assert {s.name for s in open_source(f"bag:{path}").streams()} == set(topics)
    assert np.array_equal(resolve_trajectory(f"bag:{path}:/pose").positions_xyz, ep.positions_xyz)


def test_gps_imu_and_rangefinder(tmp_path: Path) -> None:
    ep = drive_scenario("odometry-rectangle-v1", seed=1, duration_s=1.0)  # GPS at 5 Hz
    datum = (47.0, 8.0, 400.0)
    _, topics = _read(write_episode_mcap_ros2(ep, tmp_path / "gps.mcap", datum=datum))
    schema, _, fixes = topics["/sensors/gps"]
    assert schema == "sensor_msgs/msg/NavSatFix"
    fresh = ep.readings["gps.fresh"].astype(bool)
    assert len(fixes) == fresh.sum() >= 5
    xyz = ep.readings["gps.position_xyz"][fresh]
    geo = np.array([[m.latitude, m.longitude, m.altitude] for m in fixes])
    np.testing.assert_array_equal(geo, enu_to_geodetic(xyz, datum))  # the Foxglove profile's numbers
    # independent: the haversine distance from the datum is the ENU horizontal distance
    phi0, phi = np.radians(datum[0]), np.radians(geo[:, 0])
    a = (np.sin((phi - phi0) / 2) ** 2
         + np.cos(phi0) * np.cos(phi) * np.sin(np.radians(geo[:, 1] - datum[1]) / 2) ** 2)
    np.testing.assert_allclose(2 * 6371008.8 * np.arcsin(np.sqrt(a)), np.hypot(xyz[:, 0], xyz[:, 1]), rtol=5e-3)
    np.testing.assert_allclose(geo[:, 2], 400.0 + xyz[:, 2], atol=1e-9)
    h2 = ep.metadata["sensors"]["gps"]["config"]["horizontal_std_m"] ** 2
    assert fixes[0].position_covariance_type == 2 and fixes[0].position_covariance[0] == pytest.approx(h2)
    assert (fixes[0].status.status, fixes[0].status.service) == (0, 1)  # STATUS_FIX, SERVICE_GPS
    schema, _, imu = topics["/sensors/imu"]
    assert schema == "sensor_msgs/msg/Imu" and len(imu) == len(ep)
    assert np.array_equal([_xyz(m.angular_velocity) for m in imu], ep.readings["imu.gyro_body"])
    assert np.array_equal([_xyz(m.linear_acceleration) for m in imu], ep.readings["imu.accel_body"])
    assert {m.orientation_covariance[0] for m in imu} == {-1.0}  # orientation not given
    schema, _, rng = topics["/sensors/rangefinder"]
    assert schema == "sensor_msgs/msg/Range" and {m.radiation_type for m in rng} == {1}
    want = np.where(ep.readings["rangefinder.valid"], ep.readings["rangefinder.range_m"], np.nan)
    np.testing.assert_array_equal(np.array([m.range for m in rng], np.float32), want.astype(np.float32))


def test_colour_and_16_bit_frames_and_the_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from focalnav.cli.main import main

    rng = np.random.default_rng(4)
    n = 5
    ep = Episode(timestamps=np.arange(n) * 0.1, positions_xyz=rng.normal(size=(n, 3)),
                 quat_wxyz=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                 frames={"rgb": rng.integers(0, 256, (2, 4, 5, 3), dtype=np.uint8),
                         "depth": rng.integers(0, 65536, (2, 4, 5), dtype=np.uint16)},
                 frame_timestamps=np.array([0.1, 0.3]), metadata={"scenario": "none"})
    npz = save_episode(tmp_path / "ep.npz", ep)
    out = tmp_path / "ep.mcap"
    assert main(["export", str(npz), "--mcap", str(out), "--mcap-profile", "ros2", "--tum", str(tmp_path / "ep.tum")]) == 0
    assert capsys.readouterr().out.split() == [str(out), str(tmp_path / "ep.tum")]
    _, topics = _read(out)
    assert set(topics) == {"/pose", "/tf", "/camera/rgb/image/compressed", "/camera/depth/image/compressed"}
    for m, img in zip(topics["/camera/rgb/image/compressed"][2], ep.frames["rgb"], strict=True):
        assert m.format == "bgr8; png compressed" == png_format(ep.frames["rgb"])
        back = cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(back[:, :, ::-1], img)  # OpenCV decodes to BGR, as the format says
    for m, img in zip(topics["/camera/depth/image/compressed"][2], ep.frames["depth"], strict=True):
        assert m.format == "mono16; png compressed"
        assert np.array_equal(cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_UNCHANGED), img)
    # --no-frames; an existing file is refused; a run folder has no ros2 profile
    assert main(["export", str(npz), "--mcap", str(out), "--mcap-profile", "ros2", "--no-frames", "--overwrite"]) == 0
    capsys.readouterr()
    assert set(_read(out)[1]) == {"/pose", "/tf"}
    for argv, message in [([str(npz), "--mcap", str(out), "--mcap-profile", "ros2"], "already exists"),
                          ([str(tmp_path), "--mcap", str(tmp_path / "r.mcap"), "--mcap-profile", "ros2"],
                           "applies to episodes only")]:
        assert main(["export", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("focalnav: error: ") and message in err[0], err
    assert not (tmp_path / "r.mcap").exists()


def test_bad_input(tmp_path: Path, laser_episode: Episode, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(FocalnavError, match="need an Episode"):
        write_episode_mcap_ros2("ep.npz", tmp_path / "x.mcap")  # type: ignore[arg-type]
    with pytest.raises(FocalnavError, match="datum must be"):
        write_episode_mcap_ros2(laser_episode, tmp_path / "x.mcap", datum=(95.0, 0.0, 0.0))
    with pytest.raises(FocalnavError, match="int32 seconds"):
        write_episode_mcap_ros2(laser_episode, tmp_path / "x.mcap", t0_ns=2**31 * 10**9)
    with pytest.raises(FocalnavError, match="does not exist"):
        write_episode_mcap_ros2(laser_episode, tmp_path / "no" / "x.mcap")
    monkeypatch.setitem(sys.modules, "rosbags.typesys", None)
    with pytest.raises(FocalnavError, match=r"needs the optional package 'rosbags' \(pip install \"focalnav\[io\]\"\)"):
        write_episode_mcap_ros2(laser_episode, tmp_path / "x.mcap")
    assert list(tmp_path.iterdir()) == []  # nothing half-written
