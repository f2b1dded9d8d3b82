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
    decode_image,
    image_message,
    read_mcap,
    write_episode_mcap,
    write_run_mcap,
)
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
    path = write_episode_mcap(episode, tmp_path / "ep.mcap")
    topics, meta = read_mcap(path)
    assert set(topics) == {"/pose", "/tf", "/truth", "/sensors/imu", "/sensors/sonar", "/sensors/ir",
                           "/camera/ppa", "/camera/rgb"}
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
