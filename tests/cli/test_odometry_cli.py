"""``focalnav odometry run`` and ``focalnav eval traj``: results, and one-line errors with exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from skimage import data

from focalnav.cli.main import main
from focalnav.core.geometry import matrix_from_quat_wxyz, matrix_to_euler
from focalnav.core.trajectory import Trajectory, read_trajectory, write_trajectory


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """12 downward frames of gravel moving 1 px a frame down the image (forward flight)."""
    d = tmp_path_factory.mktemp("frames")
    img = cv2.resize(data.gravel(), (512, 512))
    paths = []
    for k in range(12):
        p = d / f"f{k:02d}.npy"
        np.save(p, img[100 - k:228 - k, 100:228].astype(np.float32))
        paths.append(str(p))
    return paths


def test_odometry_run_writes_tum(frames, tmp_path, capsys):
    out = tmp_path / "track.tum"
    assert main(["odometry", "run", *frames, "--height-m", "5", "--fps", "100", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "12 frames" in text and "no IMU" in text
    tr = read_trajectory(out)
    m = 5.0 / 64 * np.tan(np.radians(25))  # 128 px wide frames
    # integer shifts: the sub-step refinement of the chip's transform moves it by < 0.02 px
    np.testing.assert_allclose(tr.positions_xyz[-1, :2], [11 * m, 0.0], atol=0.02 * m)
    np.testing.assert_allclose(tr.timestamps[1], 0.01)


def test_odometry_run_with_imu_and_height_files(frames, tmp_path, capsys):
    imu = tmp_path / "imu.csv"
    imu.write_text("t,roll,pitch,yaw\n0,0,0,1.5707963267948966\n0.2,0,0,1.5707963267948966\n")
    h = tmp_path / "h.csv"
    h.write_text("t,height_m\n0,5\n0.2,5\n")
    out = tmp_path / "t.tum"
    assert main(["odometry", "run", *frames, "--imu", str(imu), "--height", str(h), "--fps", "100",
                 "--out", str(out)]) == 0
    tr = read_trajectory(out)
    assert tr.positions_xyz[-1, 1] > 0.1 and abs(tr.positions_xyz[-1, 0]) < 1e-9  # yaw 90 deg: north


@pytest.mark.parametrize(("extra", "needle"), [
    ([], "height above ground is needed"),
    (["--height-m", "5", "--imu", "IMU_SHORT"], "timestamps do not match"),
    (["--height-m", "5", "--imu", "IMU_BADCOLS"], "lacks column"),
    (["--height-m", "5", "--fps", "-1"], "--fps must be"),
    (["--height-m", "5", "--noise", "7"], "--noise must be"),
])
def test_odometry_run_bad_input(frames, tmp_path, capsys, extra, needle):
    short = tmp_path / "short.csv"
    short.write_text("t,roll,pitch,yaw\n0,0,0,0\n0.05,0,0,0\n")
    bad = tmp_path / "bad.csv"
    bad.write_text("time,r,p,y\n0,0,0,0\n")
    extra = [str(short) if e == "IMU_SHORT" else str(bad) if e == "IMU_BADCOLS" else e for e in extra]
    assert main(["odometry", "run", *frames, "--fps", "100", "--out", str(tmp_path / "x.tum"), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_odometry_run_missing_frame(tmp_path, capsys):
    assert main(["odometry", "run", str(tmp_path / "a.png"), str(tmp_path / "b.png"), "--height-m", "5",
                 "--out", str(tmp_path / "x.tum")]) == 2
    assert "no such file" in capsys.readouterr().err


def _pair(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(200) * 0.1
    p = np.column_stack([np.cumsum(rng.normal(size=200)), np.cumsum(rng.normal(size=200)), np.zeros(200)])
    write_trajectory(tmp_path / "ref.tum", Trajectory(t, p))
    write_trajectory(tmp_path / "est.tum", Trajectory(t, p * 1.05 + 0.2))
    return tmp_path / "ref.tum", tmp_path / "est.tum"


def test_eval_traj_text_and_json(tmp_path, capsys):
    ref, est = _pair(tmp_path)
    assert main(["eval", "traj", "--ref", str(ref), "--est", str(est)]) == 0
    text = capsys.readouterr().out
    assert "RMSE (APE)" in text and "end-point distance" in text
    assert main(["eval", "traj", "--ref", str(ref), "--est", str(est), "--align", "sim3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["alignment"] == "sim3" and d["rmse_m"] < 1e-6 and d["n"] == 200


def test_eval_traj_errors(tmp_path, capsys):
    ref, _ = _pair(tmp_path)
    bad = tmp_path / "bad.tum"
    bad.write_text("0 1 2\n")
    assert main(["eval", "traj", "--ref", str(ref), "--est", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "8 numbers" in err and len(err.strip().splitlines()) == 1
    line = tmp_path / "line.tum"
    write_trajectory(line, Trajectory(np.arange(200) * 0.1, np.column_stack([np.arange(200.0), np.zeros(200), np.zeros(200)])))
    assert main(["eval", "traj", "--ref", str(line), "--est", str(line), "--align", "se3"]) == 0
    assert "degenerate" in capsys.readouterr().out


ULOG = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "flightlogs" / "px4-sample.ulg"


@pytest.mark.skipif(not ULOG.is_file(), reason=f"real PX4 log not found at {ULOG}")
def test_odometry_run_from_the_real_px4_log(frames, tmp_path, capsys):
    """The real PX4 log drives the run end to end: its attitude (FRD/NED quaternions, ~3 deg roll,
    ~7 deg nose up, NED heading ~-35 deg: the vehicle sits on a stand) and its distance to the
    ground (~0 m on the stand, so a 5 m range offset stands in for the flight height)."""
    pytest.importorskip("pyulog")
    from focalnav.systems.odometry.inputs import read_ulog_inputs

    times = tmp_path / "times.txt"
    times.write_text("".join(f"{120.0 + k / 100.0!r}\n" for k in range(len(frames))))
    out = tmp_path / "log.tum"
    args = ["odometry", "run", *frames, "--frame-times", str(times), "--ulog", str(ULOG), "--range-offset-m", "5",
            "--out", str(out)]
    assert main(args) == 0
    tr = read_trajectory(out)
    (ta, rpy), rng = read_ulog_inputs(ULOG)
    yaw = np.interp(tr.timestamps, ta, rpy[:, 2])
    # the heading written is the log's (ENU yaw = 90 deg - NED heading), the height the log's range + 5 m, tilted
    _, _, yaw_written = np.degrees(matrix_to_euler(matrix_from_quat_wxyz(tr.quat_wxyz[0])))
    assert yaw_written == pytest.approx(np.degrees(yaw[0]), abs=1e-6)
    assert 120 < np.degrees(yaw[0]) < 130  # NED heading ~-35 deg -> ENU yaw 90 + 35 deg
    assert np.degrees(np.interp(tr.timestamps[0], ta, rpy[:, 1])) == pytest.approx(-6.8, abs=0.3)  # nose up
    h = np.interp(tr.timestamps, rng.times, rng.range_m) + 5.0
    roll, pitch = np.interp(tr.timestamps, ta, rpy[:, 0]), np.interp(tr.timestamps, ta, rpy[:, 1])
    np.testing.assert_allclose(tr.positions_xyz[:, 2], h * np.cos(roll) * np.cos(pitch), rtol=1e-9)
    # 1 px/frame forward on the 128 px frames at 5 m is ~0.036 m/frame: 11 steps, along the heading
    step = tr.positions_xyz[-1, :2] - tr.positions_xyz[0, :2]
    assert np.hypot(*step) == pytest.approx(11 * 5.0 / 64 * np.tan(np.radians(25)), rel=0.05)
    assert abs(np.degrees(np.arctan2(step[1], step[0])) - np.degrees(yaw[0])) < 10
    # without the offset the log's ~0 m heights are refused, plainly; the run refuses to overwrite
    assert main([*args[:-4], "--out", str(tmp_path / "zero.tum")]) == 2
    assert "no valid rangefinder reading" in capsys.readouterr().err
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err


def _tum_folder(root: Path, frames: list[str], t0: float = 1305031102.0, dt: float = 0.01) -> Path:
    """The frames as a TUM RGB-D folder: rgb/<stamp>.png (lossless) listed in rgb.txt."""
    (root / "rgb").mkdir(parents=True)
    lines = ["# timestamp filename"]
    for k, f in enumerate(frames):
        t = t0 + k * dt
        cv2.imwrite(str(root / "rgb" / f"{t:.6f}.png"), np.load(f).astype(np.uint8))
        lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    return root


def test_odometry_run_on_a_source_uses_its_frame_times(frames, tmp_path, capsys):
    """A TUM folder given as ``tum:DIR``: the same track as the files, at the recording's stamps."""
    root = _tum_folder(tmp_path / "fr1", frames)
    ref, out = tmp_path / "files.tum", tmp_path / "src.tum"
    assert main(["odometry", "run", *frames, "--height-m", "5", "--fps", "100", "--out", str(ref)]) == 0
    assert main(["odometry", "run", f"tum:{root}", "--height-m", "5", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "12 frames" in text and "frame times from the recording's own clock" in text
    a, b = read_trajectory(ref), read_trajectory(out)
    np.testing.assert_allclose(b.timestamps, 1305031102.0 + 0.01 * np.arange(12), atol=1e-6)
    np.testing.assert_allclose(b.positions_xyz, a.positions_xyz, atol=1e-9)
    # --fps overrides the recording's clock; --frame-times too
    assert main(["odometry", "run", str(root), "--height-m", "5", "--fps", "100", "--out", str(tmp_path / "f.tum")]) == 0
    np.testing.assert_allclose(read_trajectory(tmp_path / "f.tum").timestamps, a.timestamps)
    times = tmp_path / "times.txt"
    times.write_text("".join(f"{2 + 0.5 * k}\n" for k in range(12)))
    assert main(["odometry", "run", f"tum:{root}", "--height-m", "5", "--frame-times", str(times),
                 "--out", str(tmp_path / "t.tum")]) == 0
    np.testing.assert_allclose(read_trajectory(tmp_path / "t.tum").timestamps, 2 + 0.5 * np.arange(12))


def test_odometry_run_on_a_video(frames, tmp_path, capsys):
    path = tmp_path / "down.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 50.0, (128, 128), isColor=False)
    for f in frames:
        writer.write(np.load(f).astype(np.uint8))
    writer.release()
    out = tmp_path / "v.tum"
    assert main(["odometry", "run", f"video:{path}", "--height-m", "5", "--out", str(out),
                 "--quality", str(tmp_path / "q.csv")]) == 0
    assert "12 frames" in capsys.readouterr().out
    tr = read_trajectory(out)
    np.testing.assert_allclose(tr.timestamps, np.arange(12) / 50.0, atol=1e-6)  # the container's times
    m = 5.0 / 64 * np.tan(np.radians(25))
    assert abs(tr.positions_xyz[-1, 0] - 11 * m) < 2 * m  # MJPG is lossy: roughly the same forward motion
    assert len((tmp_path / "q.csv").read_text().splitlines()) == 13


@pytest.mark.parametrize(("spec", "needle"), [
    ("euroc:{tmp}/nowhere", "no such file or folder"),
    ("video:", "has no path after video:"),
    ("video:{tmp}/junk.mp4", "junk.mp4"),
    ("bag:{tmp}/none.bag:/camera", "no such file or folder"),
])
def test_odometry_run_bad_source_is_one_line(tmp_path, capsys, spec, needle):
    out = tmp_path / "x.tum"
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    assert main(["odometry", "run", spec.format(tmp=tmp_path), "--height-m", "5", "--out", str(out)]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("focalnav: error: ") and needle in err[0], err
    assert cap.out == "" and not out.exists()


def test_odometry_run_help_names_sources_and_their_times(capsys):
    with pytest.raises(SystemExit):
        main(["odometry", "run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "video:clip.mp4" in text and "uses its own timestamps" in text


# ------------------------------------------------------------ the log's reference and flow sensor
def _ulog_writer():
    """tests/io/test_ulog.py's hand-made ULog writer (PX4's documented format), not a copy."""
    import importlib.util
    import sys

    path = Path(__file__).resolve().parents[1] / "io" / "test_ulog.py"
    spec = importlib.util.spec_from_file_location("_focalnav_test_ulog", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod._write_ulog


def test_real_px4_log_local_position_as_reference_and_missing_topics(frames, tmp_path, capsys):
    """px4-sample.ulg has vehicle_local_position but no GPS and no optical-flow topic (checked:
    `ulog_streams`): the local position is the reference, the other two are refused plainly."""
    pyulog = pytest.importorskip("pyulog")
    times = tmp_path / "times.txt"
    times.write_text("".join(f"{120.0 + k / 10.0!r}\n" for k in range(len(frames))))
    out, ref = tmp_path / "t.tum", tmp_path / "ref.tum"
    base = ["odometry", "run", *frames, "--frame-times", str(times), "--ulog", str(ULOG), "--range-offset-m", "5"]
    assert main([*base, "--reference", "local-position", "--reference-out", str(ref), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "track vs the log's local-position" in text
    got = read_trajectory(ref)
    # independently: pyulog's own parse of the topic, NED -> ENU, re-origined at the first frame
    d = pyulog.ULog(str(ULOG), ["vehicle_local_position"]).data_list[0].data
    t = d["timestamp"] * 1e-6
    enu = np.column_stack([d["y"], d["x"], -d["z"]]).astype(float)
    inside = (t >= 120.0) & (t <= 121.1)
    assert inside.sum() >= 5
    np.testing.assert_allclose(got.timestamps, t[inside], atol=1e-9)
    origin = np.array([np.interp(120.0, t, enu[:, i]) for i in range(3)])
    np.testing.assert_allclose(got.positions_xyz[:, :2], enu[inside, :2] - origin[:2], atol=1e-6)
    assert main([*base, "--reference-out", str(tmp_path / "gps.tum"), "--out", str(tmp_path / "b.tum")]) == 2
    assert "no gps topic in the log" in capsys.readouterr().err
    assert main([*base, "--flow-out", str(tmp_path / "f.tum"), "--out", str(tmp_path / "c.tum")]) == 2
    assert "no flow topic in the log" in capsys.readouterr().err
    assert main([*base[:-4], "--height-m", "5", "--flow-out", str(tmp_path / "f.tum"),
                 "--out", str(tmp_path / "d.tum")]) == 2
    assert "give --ulog" in capsys.readouterr().err


def test_written_log_gps_reference_and_flow_sensor_track(frames, tmp_path, capsys):
    """A log written by hand: heading north (identity FRD->NED attitude), 2 m above the ground,
    flying north at 1 m/s then east at 0.5 m/s, GPS fixes of that path (by the exporter's
    independent ENU -> geodetic), and flow readings by MAVLink's convention (motion along +x body
    gives positive flow about y; along +y body negative flow about x; a rotation shows in flow and
    gyro alike)."""
    pytest.importorskip("pyulog")
    from focalnav.export.mcap_log import enu_to_geodetic

    write = _ulog_writer()
    dt, h = 0.02, 2.0
    n = 60
    ts = [int(1e6 * (10.0 + k * dt)) for k in range(n + 1)]
    vel = np.array([[0.0, 1.0] if k < 30 else [0.5, 0.0] for k in range(n)])  # ENU (east, north)
    path = np.vstack([[0.0, 0.0], np.cumsum(vel * dt, axis=0)])
    lla = enu_to_geodetic(np.column_stack([path, np.full(n + 1, 30.0)]), (47.3977, 8.5456, 488.0))
    flow_rows = []
    for k in range(n):
        fwd, right = vel[k, 1] * dt, vel[k, 0] * dt  # heading north: body x = north, body y = east
        rot = 0.004 * (k % 3)  # a body rotation about x seen by flow and gyro alike
        flow_rows.append((ts[k + 1], -right / h + rot, fwd / h, rot, 0.0, 0.0, h, int(dt * 1e6), 200))
    log = tmp_path / "flight.ulg"
    write(log, {
        "vehicle_attitude": ([("uint64_t", "timestamp"), ("float", "q[0]"), ("float", "q[1]"), ("float", "q[2]"),
                              ("float", "q[3]")], [(t, 1.0, 0.0, 0.0, 0.0) for t in ts]),
        "distance_sensor": ([("uint64_t", "timestamp"), ("float", "min_distance"), ("float", "max_distance"),
                             ("float", "current_distance"), ("int8_t", "signal_quality")],
                            [(t, 0.1, 8.0, h, 100) for t in ts]),
        "vehicle_gps_position": ([("uint64_t", "timestamp"), ("int32_t", "lat"), ("int32_t", "lon"),
                                  ("int32_t", "alt"), ("uint8_t", "fix_type")],
                                 [(ts[k], round(lla[k, 0] * 1e7), round(lla[k, 1] * 1e7), round(lla[k, 2] * 1e3), 3)
                                  for k in range(0, n + 1, 5)]),
        "optical_flow": ([("uint64_t", "timestamp"), ("float", "pixel_flow_x_integral"),
                          ("float", "pixel_flow_y_integral"), ("float", "gyro_x_rate_integral"),
                          ("float", "gyro_y_rate_integral"), ("float", "gyro_z_rate_integral"),
                          ("float", "ground_distance_m"), ("uint32_t", "integration_timespan"),
                          ("uint8_t", "quality")], flow_rows),
    })
    times = tmp_path / "times.txt"  # the 12 frames spread over the log's 1.2 s
    times.write_text("".join(f"{10.0 + k * 0.1!r}\n" for k in range(len(frames))))
    out, ref, flow = tmp_path / "t.tum", tmp_path / "gps.tum", tmp_path / "flow.tum"
    assert main(["odometry", "run", *frames, "--frame-times", str(times), "--ulog", str(log), "--reference-out",
                 str(ref), "--flow-out", str(flow), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "flow sensor track vs the log's gps" in text
    g = read_trajectory(ref)
    truth_at = np.column_stack([np.interp(g.timestamps, np.array(ts) * 1e-6, path[:, i]) for i in range(2)])
    np.testing.assert_allclose(g.positions_xyz[:, :2], truth_at, atol=0.02)  # 1e-7 deg rounding: ~1 cm
    f = read_trajectory(flow)
    f_truth = np.column_stack([np.interp(f.timestamps, np.array(ts) * 1e-6, path[:, i]) for i in range(2)])
    np.testing.assert_allclose(f.positions_xyz[:, :2], f_truth, atol=1e-5)
    # the last frame at 11.1 s: 30 steps north at 1 m/s, then 25 east at 0.5 m/s
    np.testing.assert_allclose(f.positions_xyz[-1, :2], [25 * 0.5 * dt, 30 * dt], atol=1e-5)


def test_target_correction_from_the_cli_equals_the_experiments(tmp_path, capsys):
    """`--target-xy` runs target extraction on the chip after the VO and resets the position where
    the ring target is seen: on rendered frames of a flight over the target of
    ``odometry-rectangle-v1``, the CLI's track equals the experiments' own path (measure with
    target=True, target_resets, vo_track) and the detections are the same frames."""
    from focalnav.systems.odometry import mission
    from focalnav.systems.odometry import vo as od
    from focalnav.world.scenarios import get_scenario

    target = np.array(get_scenario("odometry-rectangle-v1").ground_field.target_xy, float)
    start = (target[0] - 3.0, target[1], 5.0, 0.0)
    fl = mission.fly(waypoints=np.array([[target[0] + 2.0, target[1], 5.0]]), start=start, frame_rate_hz=25, seed=4)
    meas = od.measure(fl, od.OdometryConfig(noise_level=0), target=True)
    assert (meas.target_bbox[:, 0] >= 0).sum() >= 3  # the flight passes over the target
    lib = od.vo_track(fl, meas, resets=od.target_resets(fl, meas, target))
    rpy, h = od.frame_inputs(fl)
    paths = []
    for k, step in enumerate(fl.frame_steps):
        p = tmp_path / f"f{k:03d}.npy"
        np.save(p, mission.render_frame(fl, int(step)).astype(np.float64) * 255.0)  # exact: /255 gives it back
        paths.append(str(p))
    t = fl.frame_times
    imu, hc = tmp_path / "imu.csv", tmp_path / "h.csv"
    imu.write_text("t,roll,pitch,yaw\n" + "".join(f"{float(a)!r},{float(r[0])!r},{float(r[1])!r},{float(r[2])!r}\n" for a, r in zip(t, rpy, strict=True)))
    hc.write_text("t,height_m\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, h, strict=True)))
    out, plain = tmp_path / "t.tum", tmp_path / "plain.tum"
    base = ["odometry", "run", *paths, "--frame-times", str(imu), "--imu", str(imu), "--height", str(hc),
            "--no-tilt-compensation"]
    rel = target - np.asarray(start[:2])  # the output frame: ENU about the first frame
    assert main([*base, "--target-xy", f"{float(rel[0])!r},{float(rel[1])!r}", "--out", str(out)]) == 0
    seen = np.flatnonzero(meas.target_bbox[:, 0] >= 0)
    assert f"target correction: {len(seen)} frame(s)" in capsys.readouterr().out
    assert main([*base, "--out", str(plain)]) == 0
    got = read_trajectory(out).positions_xyz[:, :2] + np.asarray(start[:2])
    np.testing.assert_allclose(got, lib, atol=1e-4)
    truth = fl.positions_xyz[fl.frame_steps, :2]
    without = read_trajectory(plain).positions_xyz[:, :2] + np.asarray(start[:2])
    # at the detections the position is the one the target implies (within a few cm of the truth),
    # not the integrated one
    assert np.abs(got[seen] - without[seen]).max() > 1e-3
    assert np.hypot(*(got[seen] - truth[seen]).T).max() < 0.1
    assert main([*base, "--target-xy", "1", "--out", str(tmp_path / "x.tum")]) == 2
    assert "--target-xy" in capsys.readouterr().err
