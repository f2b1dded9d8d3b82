"""Readers on recordings written here (EuRoC and TUM RGB-D folders, ROS 1 and ROS 2 bags with
every decoded message type, a video), source specs, windows, and the errors bad input gets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.io import (
    TimeWindow,
    iter_images,
    iter_stereo,
    open_source,
    parse_source,
    resolve_trajectory,
    windowed,
)
from focalnav.io.records import Pose

cv2 = pytest.importorskip("cv2")
pytest.importorskip("rosbags")

RNG_SEED = 7


def _png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)


# ---------------------------------------------------------------------------- EuRoC / TUM
@pytest.fixture
def euroc(tmp_path: Path) -> Path:
    rng = np.random.default_rng(RNG_SEED)
    mav = tmp_path / "MH_01" / "mav0"
    stamps = [1403636579763555584 + k * 50_000_000 for k in range(4)]
    for cam in ("cam0", "cam1"):
        lines = ["#timestamp [ns],filename"]
        for ns in stamps:
            _png(mav / cam / "data" / f"{ns}.png", rng.integers(0, 256, (12, 16), dtype=np.uint8))
            lines.append(f"{ns},{ns}.png")
        (mav / cam / "data.csv").parent.mkdir(parents=True, exist_ok=True)
        (mav / cam / "data.csv").write_text("\n".join(lines) + "\n")
    imu = ["#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
           "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"]
    imu += [f"{stamps[0] + k * 5_000_000},0.1,0.2,{0.01 * k},9.8,0.0,-0.1" for k in range(40)]
    (mav / "imu0").mkdir()
    (mav / "imu0" / "data.csv").write_text("\n".join(imu) + "\n")
    gt = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [],"
          " v_x, v_y, v_z, bw_x, bw_y, bw_z, ba_x, ba_y, ba_z"]
    gt += [f"{stamps[0] + k * 10_000_000},{0.1 * k},2.0,3.0,1.0,0.0,0.0,0.0" + ",0" * 9 for k in range(15)]
    (mav / "state_groundtruth_estimate0").mkdir()
    (mav / "state_groundtruth_estimate0" / "data.csv").write_text("\n".join(gt) + "\n")
    return tmp_path / "MH_01"


def test_euroc_folder(euroc: Path) -> None:
    src = open_source(f"euroc:{euroc}")
    assert parse_source(euroc).kind == "euroc"  # guessed from mav0/
    streams = {s.name: (s.kind, s.count) for s in src.streams()}
    assert streams == {"cam0": ("image", 4), "cam1": ("image", 4), "stereo": ("stereo", 4),
                       "imu0": ("imu", 40), "groundtruth": ("pose", 15)}
    frames = list(iter_images(f"euroc:{euroc}", window=TimeWindow(0.05, 0.15)))
    assert [f.index for f in frames] == [1, 2, 3]
    assert frames[0].t_s == pytest.approx(1403636579.813555584)
    np.testing.assert_array_equal(frames[0].image, cv2.imread(frames[0].name, cv2.IMREAD_GRAYSCALE))
    pair = next(iter_stereo(f"euroc:{euroc}"))
    assert pair.right.shape == (12, 16)
    imu = list(src.read("imu0", TimeWindow(stride=10)))
    assert len(imu) == 4
    np.testing.assert_allclose(imu[1].angular_velocity_rad_s, [0.1, 0.2, 0.1])
    np.testing.assert_allclose(imu[1].linear_acceleration_m_s2, [9.8, 0.0, -0.1])
    gt = resolve_trajectory(f"euroc:{euroc}")
    np.testing.assert_allclose(gt.positions_xyz[:, 0], 0.1 * np.arange(15))
    with pytest.raises(InputError, match=r"no stream 'cam9' .*has: cam0, cam1, stereo, imu0, groundtruth"):
        src.read("cam9")


def test_tum_rgbd_folder(tmp_path: Path) -> None:
    rng = np.random.default_rng(RNG_SEED)
    root = tmp_path / "rgbd_dataset_freiburg1_xyz"
    lines = ["# color images", "# file: 'rgbd_dataset_freiburg1_xyz.bag'", "# timestamp filename"]
    for k in range(3):
        t = 1305031102.175304 + k / 30
        _png(root / "rgb" / f"{t:.6f}.png", rng.integers(0, 256, (6, 8, 3), dtype=np.uint8))
        lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    (root / "groundtruth.txt").write_text("# timestamp tx ty tz qx qy qz qw\n"
                                          "1305031098.6659 1.3563 0.6305 1.6380 0.6132 0.5962 -0.3311 -0.3986\n"
                                          "1305031098.6758 1.3543 0.6306 1.6360 0.6129 0.5966 -0.3316 -0.3980\n")
    (root / "accelerometer.txt").write_text("# accelerometer data\n1305031102.1 -0.0 -9.8 0.3\n")
    src = open_source(root)
    assert {s.name: s.count for s in src.streams()} == {"rgb": 3, "groundtruth": 2, "accelerometer": 1}
    frame = next(iter_images(f"tum:{root}"))
    bgr = cv2.imread(frame.name).astype(np.float64)
    np.testing.assert_allclose(frame.image, bgr[..., ::-1] @ [0.299, 0.587, 0.114], atol=1e-3)
    acc = next(iter(src.read("accelerometer")))
    assert np.isnan(acc.angular_velocity_rad_s).all()
    np.testing.assert_allclose(acc.linear_acceleration_m_s2, [0.0, -9.8, 0.3])
    assert len(resolve_trajectory(f"tum:{root}")) == 2
    (root / "rgb.txt").write_text("1305031102.175304\n")
    with pytest.raises(InputError, match=r"rgb\.txt:1: .*needs a timestamp and a file name"):
        list(iter_images(f"tum:{root}"))


# ---------------------------------------------------------------------------- bags
def _bag_messages(types, k: int) -> dict[str, object]:
    ns = 1_000_000_000 + k * 100_000_000
    stamp = types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    header = types["std_msgs/msg/Header"](seq=k, stamp=stamp, frame_id="f") if "seq" in \
        types["std_msgs/msg/Header"].__dataclass_fields__ else types["std_msgs/msg/Header"](stamp=stamp, frame_id="f")
    v3 = types["geometry_msgs/msg/Vector3"]
    q = types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    grey = (np.arange(12, dtype=np.uint8).reshape(3, 4) * 10 + k).astype(np.uint8)
    _, jpg = cv2.imencode(".png", grey)
    cov = np.zeros(9)
    pose = types["geometry_msgs/msg/Pose"](position=types["geometry_msgs/msg/Point"](x=float(k), y=0.0, z=1.0),
                                           orientation=q)
    twist = types["geometry_msgs/msg/Twist"](linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0))
    return {
        "/cam/image": types["sensor_msgs/msg/Image"](header=header, height=3, width=4, encoding="bgr8",
                                                     is_bigendian=0, step=12,
                                                     data=np.repeat(grey.ravel(), 3).astype(np.uint8)),
        "/cam/compressed": types["sensor_msgs/msg/CompressedImage"](header=header, format="png",
                                                                    data=np.asarray(jpg, np.uint8).ravel()),
        "/imu": types["sensor_msgs/msg/Imu"](header=header, orientation=q, orientation_covariance=cov,
                                             angular_velocity=v3(x=0.1 * k, y=0.0, z=0.0), angular_velocity_covariance=cov,
                                             linear_acceleration=v3(x=0.0, y=0.0, z=9.81), linear_acceleration_covariance=cov),
        "/fix": types["sensor_msgs/msg/NavSatFix"](header=header, status=types["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
                                                   latitude=48.0 + k * 1e-5, longitude=11.0, altitude=500.0,
                                                   position_covariance=cov, position_covariance_type=0),
        "/range": types["sensor_msgs/msg/Range"](header=header, radiation_type=0, field_of_view=0.3,
                                                 min_range=0.2, max_range=4.0, range=0.5 + k),
        "/odom": types["nav_msgs/msg/Odometry"](header=header, child_frame_id="base",
                                                pose=types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                                                twist=types["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36))),
        "/pose_plain": pose,
    }, ns


def _write_bag(path: Path, ros1: bool, n: int = 5) -> Path:
    from rosbags.typesys import Stores, get_typestore

    if ros1:
        from rosbags.rosbag1 import Writer

        store = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer

        store = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(path, version=9)
    types = store.types
    with writer:
        conns = {}
        for k in range(n):
            msgs, ns = _bag_messages(types, k)
            for topic, msg in msgs.items():
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
                data = store.serialize_ros1(msg, msg.__msgtype__) if ros1 else store.serialize_cdr(msg, msg.__msgtype__)
                writer.write(conns[topic], ns + 7, data)  # the bag time differs from the stamps
    return path


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_bag_message_types(tmp_path: Path, ros1: bool) -> None:
    bag = _write_bag(tmp_path / ("b.bag" if ros1 else "b2"), ros1)
    src = open_source(bag)
    kinds = {s.name: (s.kind, s.count) for s in src.streams()}
    assert kinds == {"/cam/image": ("image", 5), "/cam/compressed": ("image", 5), "/imu": ("imu", 5),
                     "/fix": ("gps", 5), "/range": ("range", 5), "/odom": ("pose", 5),
                     "/pose_plain": ("pose", 5)}
    want = np.arange(12, dtype=np.float32).reshape(3, 4) * 10 + 2
    for topic in ("/cam/image", "/cam/compressed"):
        frames = list(iter_images(f"bag:{bag}:{topic}", window=TimeWindow(0.15, None, stride=2)))
        assert [f.index for f in frames] == [2, 4]
        np.testing.assert_allclose(frames[0].image, want, atol=1e-4)
        assert frames[0].t_s == pytest.approx(1.2)  # header stamp, not the bag time
    imu = list(src.read("/imu"))
    assert imu[3].angular_velocity_rad_s[0] == pytest.approx(0.3)
    fix = list(src.read("fix"))  # leading slash optional
    assert fix[1].latitude_deg == pytest.approx(48.00001)
    ranges = list(src.read("/range"))
    assert [r.valid for r in ranges] == [True, True, True, True, False]  # 4.5 m > max_range
    odom = resolve_trajectory(f"bag:{bag}:/odom")
    np.testing.assert_allclose(odom.positions_xyz[:, 0], np.arange(5))
    plain = resolve_trajectory(f"bag:{bag}:/pose_plain")  # no header: the bag's time
    assert plain.timestamps[0] == pytest.approx(1.000000007, abs=1e-9)
    with pytest.raises(InputError, match="holds imu records"):
        resolve_trajectory(f"bag:{bag}:/imu")
    with pytest.raises(InputError, match="no topic '/nope'"):
        resolve_trajectory(f"bag:{bag}:/nope")


def test_bad_bags(tmp_path: Path) -> None:
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\0" * 20)
    with pytest.raises(InputError, match=r"bad\.bag: not a readable ROS bag"):
        open_source(bad).streams()
    (tmp_path / "folder").mkdir()
    with pytest.raises(InputError, match="not a ROS 2 bag"):
        open_source(f"bag:{tmp_path / 'folder'}")


# ---------------------------------------------------------------------------- video
def test_video_frames_times_and_window(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (32, 24), isColor=True)
    for k in range(30):
        writer.write(np.full((24, 32, 3), 8 * k, np.uint8))
    writer.release()
    src = open_source(path)
    (info,) = src.streams()
    assert (info.count, info.rate_hz) == (30, pytest.approx(20.0))
    frames = list(iter_images(f"video:{path}", window=TimeWindow(0.5, 1.0, stride=3)))
    assert [f.index for f in frames] == [10, 13, 16, 19]
    np.testing.assert_allclose([f.t_s for f in frames], [0.5, 0.65, 0.8, 0.95])
    assert abs(float(frames[0].image.mean()) - 80.0) < 3.0  # MJPG is lossy
    assert len(list(iter_images(path, window=TimeWindow(max_count=4)))) == 4
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"xx")
    with pytest.raises(InputError, match=r"bad\.mp4: OpenCV cannot open"):
        list(iter_images(bad))


# ---------------------------------------------------------------------------- specs, windows
def test_spec_parsing(tmp_path: Path) -> None:
    assert parse_source("kitti:/data/kitti:05").selector == "05"
    assert parse_source("bag:/x/run.bag:/camera/image_raw") == parse_source("bag:/x/run.bag:/camera/image_raw")
    spec = parse_source("bag:/x/run.bag:/camera/image_raw")
    assert (spec.kind, str(spec.path), spec.selector) == ("bag", "/x/run.bag", "/camera/image_raw")
    assert parse_source("ulog:/x/log.ulg:vehicle_attitude").selector == "vehicle_attitude"
    assert parse_source("video:/x/a:b.mp4").path == Path("/x/a:b.mp4")  # video takes no selector
    odd = tmp_path / "a:b.bag"
    odd.write_bytes(b"")
    assert parse_source(f"bag:{odd}").path == odd  # an existing path is never split
    with pytest.raises(InputError, match="unknown trajectory format 'xyz'"):
        parse_source("traj:/x/t.txt:xyz")
    with pytest.raises(InputError, match="no such file or folder"):
        parse_source(tmp_path / "missing.bag")
    with pytest.raises(InputError, match="has no path"):
        parse_source("bag:")
    (tmp_path / "thing.xyz").write_text("")
    with pytest.raises(InputError, match="cannot tell what kind"):
        parse_source(tmp_path / "thing.xyz")
    with pytest.raises(InputError, match="must be the only input"):
        list(iter_images([tmp_path / "a.png", "video:x.mp4"]))


def test_time_window_checks_and_laziness() -> None:
    for bad in ({"stride": 0}, {"stride": 1.5}, {"start_s": 2.0, "end_s": 1.0},
                {"start_s": float("nan")}, {"max_count": -1}):
        with pytest.raises(InputError, match="TimeWindow"):
            TimeWindow(**bad)

    read = []

    def poses():
        for k in range(10**6):
            read.append(k)
            yield Pose(100.0 + 0.1 * k, np.zeros(3), np.array([1.0, 0, 0, 0]))

    kept = list(windowed(poses(), TimeWindow(1.0, 2.0, stride=4)))
    assert [round(p.t_s - 100.0, 6) for p in kept] == [1.0, 1.4, 1.8]
    assert len(read) < 30  # stopped at the first pose past the window
    absolute = list(windowed(poses(), TimeWindow(100.5, 100.7, relative=False)))
    assert len(absolute) == 3


def test_kitti_errors(tmp_path: Path) -> None:
    seq = tmp_path / "sequences" / "00"
    _png(seq / "image_0" / "000000.png", np.zeros((4, 4), np.uint8))
    _png(seq / "image_0" / "000001.png", np.zeros((4, 4), np.uint8))
    (seq / "times.txt").write_text("0.0\n")
    with pytest.raises(InputError, match=r"000001\.png: frame 1 but .*times\.txt has 1 times"):
        open_source(f"kitti:{tmp_path}").streams()
    (seq / "times.txt").write_text("0.0\nzero\n")
    with pytest.raises(InputError, match=r"times\.txt:2: not a number"):
        open_source(f"kitti:{tmp_path}:0").streams()
    (seq / "calib.txt").write_text("P0: 1 2 3 4 5 6 7 8 9 10 11 12\nP0: 1 2 3 4 5 6 7 8 9 10 11 12\n")
    with pytest.raises(InputError, match=r"calib\.txt:2: calibration entry 'P0' given twice"):
        open_source(f"kitti:{tmp_path}").calib()  # type: ignore[attr-defined]
    with pytest.raises(InputError, match="no sequence '07'"):
        open_source(f"kitti:{tmp_path}:07")


def test_inspect_command(tmp_path: Path, capsys) -> None:
    from focalnav.cli.main import main

    bag = _write_bag(tmp_path / "b2", ros1=False, n=3)
    assert main(["inspect", f"bag:{bag}"]) == 0
    out = capsys.readouterr().out
    assert "/cam/image" in out and "sensor_msgs/msg/Image" in out
    assert main(["inspect", str(bag), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    imu = next(s for s in got["streams"] if s["name"] == "/imu")
    assert (imu["kind"], imu["count"]) == ("imu", 3)
    assert imu["rate_hz"] == pytest.approx(10.0)
    assert main(["inspect", f"kitti:{tmp_path / 'nothing'}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("focalnav: error: ") and "nothing" in err and err.count("\n") == 1


def test_ppa_run_and_proximity_features_read_a_video(tmp_path: Path, capsys) -> None:
    from focalnav.cli.main import main

    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 24), isColor=False)
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(3):
        writer.write(rng.integers(0, 256, (24, 32), dtype=np.uint8))
    writer.release()
    assert main(["ppa", "run", "edges", f"video:{path}", "--out", str(tmp_path / "ppa")]) == 0
    assert sorted(p.name for p in (tmp_path / "ppa").iterdir()) == [
        "clip-000000.npz", "clip-000001.npz", "clip-000002.npz", "summary.json"]
    summary = json.loads((tmp_path / "ppa" / "summary.json").read_text())
    assert summary["inputs"][1]["inputs"] == [f"{path}#1"]
    capsys.readouterr()
    out = tmp_path / "f.npy"
    assert main(["proximity", "features", str(path), "--out", str(out), "--baseline"]) == 0
    assert np.load(out).shape == (3, 40)


def test_missing_rosbags_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    bag = _write_bag(tmp_path / "b.bag", ros1=True, n=1)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(InputError, match=r"needs the optional package 'rosbags' \(pip install \"focalnav\[io\]\"\)"):
        open_source(bag).streams()


def test_laser_range_on_a_bag_equals_the_png_route(tmp_path: Path, capsys) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    from focalnav.cli.main import main

    table = tmp_path / "table.csv"
    table.write_text("position_px,distance_m\n0,0.06\n10,0.07\n50,0.08\n96,0.28\n128,0.56\n150,1.4\n")
    cal = tmp_path / "cal.json"
    assert main(["laser", "calibrate", str(table), "--out", str(cal), "--method", "pchip"]) == 0
    frames = []
    for k, cols in enumerate(((60, 259), (140, 179), (100, 219))):
        rgb = np.full((120, 320, 3), 90, np.uint8)
        for c in cols:  # a red halo around a white core, as a laser dot photographs
            cv2.circle(rgb, (c, 80), 7, (255, 170, 170), -1)
            cv2.circle(rgb, (c, 80), 4, (255, 255, 255), -1)
        assert cv2.imwrite(str(tmp_path / f"f{k}.png"), rgb[..., ::-1])
        frames.append(rgb)
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    with Writer(tmp_path / "bag", version=9) as writer:
        conn = writer.add_connection("/webcam", "sensor_msgs/msg/Image", typestore=store)
        for k, rgb in enumerate(frames):
            header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=k + 1, nanosec=0),
                                                  frame_id="cam")
            msg = types["sensor_msgs/msg/Image"](header=header, height=120, width=320, encoding="rgb8",
                                                 is_bigendian=0, step=960, data=rgb.ravel())
            writer.write(conn, (k + 1) * 10**9, store.serialize_cdr(msg, msg.__msgtype__))
    capsys.readouterr()
    outs = []
    for inputs in ([str(tmp_path / f"f{k}.png") for k in range(3)], [f"bag:{tmp_path / 'bag'}:/webcam"]):
        assert main(["laser", "range", *inputs, "--calibration", str(cal), "--json"]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    assert [r.pop("image") for r in outs[1]] == [f"{tmp_path / 'bag'}:/webcam#{k}" for k in range(3)]
    for r in outs[0]:
        r.pop("image")
    assert outs[0] == outs[1]
    assert outs[0][0]["left"]["position_px"] == pytest.approx(60, abs=0.5)
    grey = next(iter_images(f"bag:{tmp_path / 'bag'}:/webcam"))
    colour = next(iter_images(f"bag:{tmp_path / 'bag'}:/webcam", colour=True))
    np.testing.assert_array_equal(colour.image, frames[0])
    np.testing.assert_allclose(grey.image, frames[0].astype(np.float64) @ [0.299, 0.587, 0.114], atol=1e-3)
