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
