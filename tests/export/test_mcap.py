"""MCAP export: an episode (simulated, with IMU, sonar, IR and camera frames) and a run folder
are written, read back with the mcap reader, and compared with what was written."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap", reason='the mcap package is not installed (pip install "focalnav[mcap]")')

from focalnav.core.errors import FocalnavError
from focalnav.experiments.registry import Experiment
from focalnav.experiments.runner import reproduce
from focalnav.export.mcap_log import (
    SCHEMAS,
    decode_image,
    decode_png_message,
    enu_to_geodetic,
    float_png_scale,
    image_message,
    png_message,
    read_mcap,
    write_episode_mcap,
    write_run_mcap,
)
from focalnav.world.drive import drive_scenario
from focalnav.world.episode import Episode
from focalnav.world.scenarios import get_scenario
from focalnav.world.sensors import make_sensor
from focalnav.world.sim import ConstantController, simulate
from focalnav.world.vehicles import CarCommand, VehicleState, make_vehicle


def simulated_episode() -> Episode:
    """2 s of the RC car in the proximity test room, IMU + sonar + IR, a small frame each 10 steps."""
    sc = get_scenario("proximity-test-room-v1")
    sensors = {"imu": make_sensor("imu"), "sonar": make_sensor("sonar"), "ir": make_sensor("ir")}
    rng = np.random.default_rng(5)
    frame_fn = lambda t, st: {"ppa": rng.random((6, 8)).astype(np.float32),  # noqa: E731
                              "rgb": rng.integers(0, 256, (4, 5, 3), dtype=np.uint8)}
    return simulate(sc.scene(0), make_vehicle("ackermann-car"), VehicleState(position=(-2.5, 0.0, 0.0)),
                    ConstantController(CarCommand(steer=0.1, speed=0.5)), rate_hz=20.0, duration_s=2.0,
                    sensors=sensors, seed=3, frame_fn=frame_fn, frame_every=10)


@pytest.fixture(scope="module")
def episode() -> Episode:
    return simulated_episode()


def _ns(t: float) -> int:
    return round(t * 1e9)


def test_episode_round_trip(tmp_path: Path, episode: Episode) -> None:
    path = write_episode_mcap(episode, tmp_path / "ep.mcap", images="raw")
    topics, meta = read_mcap(path)
    assert set(topics) == {"/pose", "/tf", "/tf_static", "/truth", "/sensors/imu", "/sensors/sonar",
                           "/sensors/ir", "/camera/ppa", "/camera/rgb"}  # no calibration: not the scenario's frames
    assert {m["child_frame_id"] for m in topics["/tf_static"].messages} == {"sonar", "ir"}  # mounts configured
    _validate_all(topics)
    assert topics["/pose"].schema == "foxglove.PoseInFrame"
    assert topics["/tf"].schema == "foxglove.FrameTransform"
    assert topics["/camera/ppa"].schema == "foxglove.RawImage"
    assert topics["/sensors/imu"].schema == "focalnav.Imu"
    assert topics["/sensors/sonar"].schema == topics["/sensors/ir"].schema == "focalnav.Range"
    n = len(episode)
    # poses: exact (JSON floats round-trip exactly), times in ns
    pose = topics["/pose"]
    assert len(pose.messages) == n
    assert pose.log_time_ns.tolist() == [_ns(t) for t in episode.timestamps]
    got_xyz = np.array([[m["pose"]["position"][k] for k in "xyz"] for m in pose.messages])
    got_q = np.array([[m["pose"]["orientation"][k] for k in "wxyz"] for m in pose.messages])
    assert np.array_equal(got_xyz, episode.positions_xyz) and np.array_equal(got_q, episode.quat_wxyz)
    assert all(m["frame_id"] == "world" for m in pose.messages)
    stamp = pose.messages[-1]["timestamp"]
    assert stamp["sec"] * 10**9 + stamp["nsec"] == pose.log_time_ns[-1]
    # IMU and ranges
    imu = topics["/sensors/imu"].messages
    gyro = np.array([[m["angular_velocity"][k] for k in "xyz"] for m in imu])
    accel = np.array([[m["linear_acceleration"][k] for k in "xyz"] for m in imu])
    assert np.array_equal(gyro, episode.readings["imu.gyro_body"])
    assert np.array_equal(accel, episode.readings["imu.accel_body"])
    sonar = topics["/sensors/sonar"].messages
    assert [m["range"] for m in sonar] == episode.readings["sonar.range_m"].tolist()
    assert [m["valid"] for m in sonar] == episode.readings["sonar.valid"].tolist()
    ir = topics["/sensors/ir"].messages
    assert [m["range"] for m in ir] == episode.readings["ir.distance_m"].tolist()
    true_d = episode.readings["ir.true_distance_m"]
    assert [m["fields"]["true_distance_m"] for m in ir] == [
        float(d) if math.isfinite(d) else None for d in true_d]  # inf -> null
    # truth: commands end with NaN -> null
    truth = topics["/truth"].messages
    assert truth[-1]["fields"]["command.steer"] is None and truth[0]["fields"]["command.steer"] == 0.1
    # frames: bit-exact
    for cam in ("ppa", "rgb"):
        msgs = topics[f"/camera/{cam}"].messages
        assert len(msgs) == len(episode.frame_timestamps) == 5
        for m, img in zip(msgs, episode.frames[cam], strict=True):
            back = decode_image(m)
            assert back.dtype == img.dtype and np.array_equal(back, img)
        assert topics[f"/camera/{cam}"].metadata["lossy"] == "false"
    assert topics["/camera/ppa"].messages[0]["encoding"] == "32FC1"
    assert topics["/camera/rgb"].messages[0]["encoding"] == "rgb8"
    # metadata
    assert json.loads(meta["focalnav.episode"]["seed"]) == 3
    assert json.loads(meta["focalnav.episode"]["scenario"]) == episode.metadata["scenario"]
    # without frames
    topics2, _ = read_mcap(write_episode_mcap(episode, tmp_path / "nf.mcap", frames=False))
    assert not any(t.startswith("/camera") for t in topics2)


def test_image_encodings_and_bad_images() -> None:
    for img, enc, lossy in [(np.arange(12, dtype=np.uint16).reshape(3, 4), "mono16", False),
                            (np.eye(3, dtype=bool), "mono8", False),
                            (np.linspace(0, 1, 12).reshape(3, 4), "32FC1", True),
                            (np.zeros((2, 3, 4), np.uint8), "rgba8", False),
                            (np.full((2, 2, 3), 0.5), "rgb8", True)]:
        msg, was_lossy = image_message(img, ns=5, frame_id="c")
        assert msg["encoding"] == enc and was_lossy == lossy
        back = decode_image(msg)
        assert back.shape == img.shape
        if not lossy and img.dtype != bool:
            assert np.array_equal(back, img)
    with pytest.raises(FocalnavError, match="cannot export an image of shape"):
        image_message(np.zeros((2, 2, 2)), ns=0, frame_id="c")
    with pytest.raises(FocalnavError, match="dtype int64"):
        image_message(np.zeros((2, 2), np.int64), ns=0, frame_id="c")


def test_run_folder_to_mcap(tmp_path: Path, register_fake: Callable[..., Experiment]) -> None:
    register_fake(n=3, fail=("t1",))
    out = tmp_path / "run"
    reproduce(out, only=["fake-exp-v1"])
    topics, meta = read_mcap(write_run_mcap(out, tmp_path / "run.mcap"))
    assert set(topics) == {"/log", "/results"}
    assert topics["/log"].schema == "foxglove.Log"
    res = topics["/results"].messages
    assert sorted((m["trial_key"], m["status"]) for m in res) == [("t0", "ok"), ("t1", "failed"), ("t2", "ok")]
    t2 = next(m for m in res if m["trial_key"] == "t2")
    assert [(x["name"], x["value"], x["paper"], x["gap"]) for x in t2["metrics"]] == [
        ("double", 4.0, 2.0, 2.0), ("count", 3.0, None, None)]
    assert next(m for m in res if m["trial_key"] == "t1")["error"] == "ValueError: boom in t1"
    logs = topics["/log"].messages
    errors = [m for m in logs if m["level"] == 4]
    assert len(errors) == 1 and "boom in t1" in errors[0]["message"] and "Traceback" in errors[0]["message"]
    assert all(m["level"] in (2, 3, 4) for m in logs)
    assert json.loads(meta["focalnav.run"]["meta"])["profile"] == "quick"
    assert (topics["/log"].log_time_ns > 1_700_000_000 * 10**9).all()  # real UTC times


def test_missing_mcap_and_bad_files(tmp_path: Path, episode: Episode, monkeypatch: pytest.MonkeyPatch) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(FocalnavError, match="cannot read MCAP file"):
        read_mcap(bad)
    with pytest.raises(FocalnavError, match="does not exist"):
        write_episode_mcap(episode, tmp_path / "no" / "such" / "dir.mcap")
    with pytest.raises(FocalnavError, match="not a run folder"):
        write_run_mcap(tmp_path, tmp_path / "x.mcap")
    monkeypatch.setitem(sys.modules, "mcap.writer", None)
    with pytest.raises(FocalnavError, match=r'pip install "focalnav\[mcap\]"'):
        write_episode_mcap(episode, tmp_path / "ep.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap"]  # nothing half-written


def _strict(schema: dict) -> dict:
    """The schema with every object closed (no field the schema does not name)."""
    out = dict(schema)
    if "properties" in out:
        out["properties"] = {k: _strict(v) for k, v in out["properties"].items()}
        if not out.get("additionalProperties"):
            out["additionalProperties"] = False
    if isinstance(out.get("items"), dict):
        out["items"] = _strict(out["items"])
    return out


def _validate_all(topics: dict) -> None:
    """Every message of every topic against its channel's schema (closed objects), with
    jsonschema as the independent validator."""
    jsonschema = pytest.importorskip("jsonschema")
    for topic, t in topics.items():
        validator = jsonschema.Draft202012Validator(_strict(SCHEMAS[t.schema]))
        for m in t.messages:
            errors = sorted(validator.iter_errors(m), key=str)
            assert not errors, f"{topic}: {errors[0].message}"


@pytest.fixture(scope="module")
def laser_episode() -> Episode:
    return drive_scenario("laser-course-v1", seed=2, duration_s=0.4, frames=True)


def test_png_frames_calibration_and_mounts(tmp_path: Path, laser_episode: Episode) -> None:
    """Default export: 8-bit PNG frames (the float stack scaled once), a calibration per frame,
    static transforms of the camera and sensor mounts, motion capture as PoseInFrame; every
    message valid against its schema; smaller than the raw float32 export."""
    ep = laser_episode
    png_path = write_episode_mcap(ep, tmp_path / "ep.mcap")
    raw_path = write_episode_mcap(ep, tmp_path / "raw.mcap", images="raw")
    topics, _ = read_mcap(png_path)
    _validate_all(topics)
    _validate_all(read_mcap(raw_path)[0])
    cam = topics["/camera/webcam"]
    assert cam.schema == "foxglove.CompressedImage" and cam.metadata["lossy"] == "true"
    scale = float(cam.metadata["png_scale"])
    stack = ep.frames["webcam"]
    assert scale == float_png_scale(stack) and np.isclose(stack.max() * scale, 255.0)
    assert len(cam.messages) == len(stack) == 7
    for m, img in zip(cam.messages, stack, strict=True):
        back = decode_png_message(m)
        assert m["format"] == "png" and back.dtype == np.uint8 and back.shape == img.shape
        # 8 bits of the scaled irradiance: within half a level, reference rounding by numpy
        assert np.array_equal(back, np.clip(np.round(img.astype(np.float64) * scale), 0, 255).astype(np.uint8))
    assert png_path.stat().st_size < raw_path.stat().st_size / 3
    # calibration: the scenario's pinhole camera (320 x 240, 60 deg)
    cal = topics["/camera/webcam/calibration"]
    assert cal.schema == "foxglove.CameraCalibration" and len(cal.messages) == 7
    assert cal.log_time_ns.tolist() == cam.log_time_ns.tolist()
    c = cal.messages[0]
    f = 160.0 / np.tan(np.radians(30.0))
    assert (c["width"], c["height"], c["frame_id"]) == (320, 240, "webcam")
    np.testing.assert_allclose(c["K"], [f, 0, 159.5, 0, f, 119.5, 0, 0, 1], rtol=1e-12)
    np.testing.assert_allclose(np.reshape(c["P"], (3, 4))[:, :3], np.reshape(c["K"], (3, 3)))
    # static transforms: the webcam mount and the sensors with a configured mount
    static = {m["child_frame_id"]: m for m in topics["/tf_static"].messages}
    assert {"webcam", "sonar-left", "sonar-right", "sonar-rear"} <= set(static)
    assert all(m["parent_frame_id"] == "base_link" for m in static.values())
    from scipy.spatial.transform import Rotation

    from focalnav.world.scenarios import get_scenario

    mount = get_scenario("laser-course-v1").cameras[0].cam2body
    q = static["webcam"]["rotation"]
    np.testing.assert_allclose(Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix(),
                               mount.rotation, atol=1e-12)
    assert [static["webcam"]["translation"][k] for k in "xyz"] == list(mount.translation)
    # motion capture: a pose per step in the world frame
    mocap = topics["/sensors/mocap"]
    assert mocap.schema == "foxglove.PoseInFrame"
    got = np.array([[m["pose"]["position"][k] for k in "xyz"] for m in mocap.messages])
    assert np.array_equal(got, ep.readings["mocap.position_xyz"])
    got_q = np.array([[m["pose"]["orientation"][k] for k in "wxyz"] for m in mocap.messages])
    assert np.array_equal(got_q, ep.readings["mocap.quat_wxyz"])


def test_gps_fixes_are_location_fixes(tmp_path: Path) -> None:
    ep = drive_scenario("odometry-rectangle-v1", seed=1, duration_s=1.0)  # GPS at 5 Hz
    datum = (47.0, 8.0, 400.0)
    topics, _ = read_mcap(write_episode_mcap(ep, tmp_path / "gps.mcap", datum=datum))
    _validate_all(topics)
    fix = topics["/sensors/gps"]
    assert fix.schema == "foxglove.LocationFix"
    fresh = ep.readings["gps.fresh"].astype(bool)
    assert len(fix.messages) == fresh.sum() >= 5
    xyz = ep.readings["gps.position_xyz"][fresh]
    lat = np.array([m["latitude"] for m in fix.messages])
    lon = np.array([m["longitude"] for m in fix.messages])
    alt = np.array([m["altitude"] for m in fix.messages])
    np.testing.assert_allclose(alt, 400.0 + xyz[:, 2], atol=1e-9)
    # independent check: the haversine distance from the datum equals the ENU horizontal distance
    r = 6371008.8
    phi0, phi = np.radians(datum[0]), np.radians(lat)
    a = np.sin((phi - phi0) / 2) ** 2 + np.cos(phi0) * np.cos(phi) * np.sin(np.radians(lon - datum[1]) / 2) ** 2
    haversine = 2 * r * np.arcsin(np.sqrt(a))
    np.testing.assert_allclose(haversine, np.hypot(xyz[:, 0], xyz[:, 1]), rtol=5e-3)  # sphere vs ellipsoid
    assert fix.messages[0]["position_covariance_type"] == 2
    assert fix.messages[0]["position_covariance"][0] == pytest.approx(
        ep.metadata["sensors"]["gps"]["config"]["horizontal_std_m"] ** 2)
    assert topics["/sensors/gps/readings"].schema == "focalnav.Readings"  # the raw ENU readings stay
    # 1 km north is 1/111.2 of a degree at 47 deg (WGS84 meridian arc: 111 200 m per degree)
    assert enu_to_geodetic(np.array([[0.0, 1000.0, 0.0]]), datum)[0, 0] - 47.0 == pytest.approx(
        1000.0 / 111_198.0, rel=1e-3)
    with pytest.raises(FocalnavError, match="datum must be"):
        write_episode_mcap(ep, tmp_path / "x.mcap", datum=(95.0, 0.0, 0.0))
    with pytest.raises(FocalnavError, match="images must be"):
        write_episode_mcap(ep, tmp_path / "x.mcap", images="jpeg")
    assert not (tmp_path / "x.mcap").exists()


def test_png_messages_of_every_dtype() -> None:
    rng = np.random.default_rng(0)
    for img in (rng.integers(0, 256, (5, 7), dtype=np.uint8), rng.integers(0, 65536, (5, 7), dtype=np.uint16),
                rng.integers(0, 256, (5, 7, 3), dtype=np.uint8), rng.integers(0, 256, (5, 7, 4), dtype=np.uint8)):
        back = decode_png_message(png_message(img, ns=1, frame_id="c"))
        assert back.dtype == img.dtype and np.array_equal(back, img)  # lossless, RGB order kept
    assert np.array_equal(decode_png_message(png_message(np.eye(3, dtype=bool), ns=1, frame_id="c")),
                          np.eye(3, dtype=np.uint8) * 255)
    with pytest.raises(FocalnavError, match="needs a finite scale"):
        png_message(np.zeros((2, 2), np.float32), ns=0, frame_id="c")
    with pytest.raises(FocalnavError, match="dtype int64"):
        png_message(np.zeros((2, 2), np.int64), ns=0, frame_id="c")
    with pytest.raises(FocalnavError, match="corrupt PNG"):
        decode_png_message({"format": "png", "data": "AAAA"})
