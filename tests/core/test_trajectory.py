"""Trajectory I/O, Umeyama alignment and track metrics, against independent computations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import orthogonal_procrustes
from scipy.spatial.transform import Rotation

from focalnav.core.errors import InputError
from focalnav.core.trajectory import (
    Trajectory,
    align,
    associate,
    evaluate_files,
    kitti_segment_errors,
    read_trajectory,
    segment_drift,
    track_errors,
    umeyama,
    write_trajectory,
)


def _random_traj(n=50, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.05, 0.15, n))
    p = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    q = Rotation.random(n, random_state=seed).as_quat()  # x y z w
    return Trajectory(t, p, q[:, [3, 0, 1, 2]])


@pytest.mark.parametrize("fmt", ["tum", "kitti", "euroc"])
def test_roundtrip(tmp_path, fmt):
    tr = _random_traj()
    path = write_trajectory(tmp_path / f"a.{fmt}", tr, fmt)
    back = read_trajectory(path, fmt)
    np.testing.assert_allclose(back.positions_xyz, tr.positions_xyz, atol=1e-12)
    # quaternions are defined up to sign
    dots = np.abs(np.sum(back.quat_wxyz * tr.quat_wxyz, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    if fmt == "tum":
        np.testing.assert_array_equal(back.timestamps, tr.timestamps)
    if fmt == "euroc":
        np.testing.assert_allclose(back.timestamps, tr.timestamps, atol=1e-9)


def test_tum_column_order(tmp_path):
    p = tmp_path / "x.tum"
    p.write_text("# c\n1.0 1 2 3 0 0 0.7071067811865476 0.7071067811865476\n2.0 4 5 6 0 0 0 1\n")
    tr = read_trajectory(p)
    np.testing.assert_allclose(tr.quat_wxyz[0], [2 ** -0.5, 0, 0, 2 ** -0.5])
    np.testing.assert_allclose(tr.positions_xyz[1], [4, 5, 6])


@pytest.mark.parametrize(("text", "needle"), [
    ("1 2 3\n", "8 numbers"), ("1 2 3 4 5 6 7 x\n", "not a number"), ("", "no poses"),
    ("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "strictly increasing")])
def test_bad_tum(tmp_path, text, needle):
    p = tmp_path / "bad.tum"
    p.write_text(text)
    with pytest.raises(InputError, match=needle):
        read_trajectory(p)


def test_missing_file_and_format(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_trajectory(tmp_path / "nope.tum")
    with pytest.raises(InputError, match="unknown trajectory format"):
        read_trajectory(tmp_path / "nope.tum", "csv")


@pytest.mark.parametrize("with_scale", [False, True])
def test_umeyama_matches_procrustes(with_scale):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(40, 3)) * [5, 3, 1]
    r_true = Rotation.random(random_state=4).as_matrix()
    c_true = 1.7 if with_scale else 1.0
    y = c_true * x @ r_true.T + [1.0, -2.0, 0.5] + rng.normal(scale=0.05, size=x.shape)
    r, t, c = umeyama(x, y, with_scale=with_scale)
    # independent: scipy's orthogonal Procrustes on centred points, scale from the residual fit
    xc, yc = x - x.mean(0), y - y.mean(0)
    r_sp, _ = orthogonal_procrustes(xc, yc)  # xc @ r_sp ~ yc
    np.testing.assert_allclose(r, r_sp.T, atol=1e-8)
    if with_scale:
        c_ref = np.sum(yc * (xc @ r_sp)) / np.sum(xc ** 2)
        assert c == pytest.approx(c_ref, rel=1e-9)
        assert c == pytest.approx(1.7, rel=0.01)
    assert np.allclose(r, r_true, atol=0.01)
    np.testing.assert_allclose(c * x @ r.T + t, y, atol=0.3)


def test_umeyama_collinear_raises_and_align_falls_back():
    x = np.column_stack([np.linspace(0, 10, 20), np.zeros(20), np.zeros(20)])
    y = x + np.array([1.0, 2.0, 0.0])
    with pytest.raises(InputError, match="degenerate"):
        umeyama(x, y)
    al = align(y, x, "se3")
    assert al.method == "origin" and "degenerate" in al.note
    np.testing.assert_allclose(al.apply(x), y)
    with pytest.raises(InputError, match="degenerate"):
        align(y, x, "sim3", fallback=False)


def test_track_errors_against_hand_computation():
    rng = np.random.default_rng(1)
    ref = np.cumsum(rng.normal(size=(200, 2)), axis=0)
    est = ref * 0.95 + rng.normal(scale=0.3, size=ref.shape)
    e = track_errors(ref, est)
    err = np.hypot(*(est - ref).T)
    assert e.mean_abs_error_m == pytest.approx(err.mean())
    assert e.rmse_m == pytest.approx(np.sqrt(np.mean(err ** 2)))
    lr = np.sum(np.hypot(*np.diff(ref, axis=0).T))
    le = np.sum(np.hypot(*np.diff(est, axis=0).T))
    assert e.length_diff_pct == pytest.approx(100 * (le - lr) / lr)
    assert e.end_point_m == pytest.approx(err[-1])
    assert e.end_point_pct == pytest.approx(100 * err[-1] / lr)
    # sim3 alignment recovers the 0.95 scale and lowers the error
    s = track_errors(ref, est, align_method="sim3")
    assert s.alignment.scale == pytest.approx(1 / 0.95, rel=0.01)
    assert s.rmse_m < e.rmse_m


def test_segment_drift_of_scaled_track_is_the_scale_error():
    ref = np.column_stack([np.linspace(0, 1000, 1001), np.zeros(1001)])
    assert segment_drift(ref, ref * 1.02) == pytest.approx(2.0, rel=1e-6)  # straight: exact
    ref[:, 1] = 20 * np.sin(ref[:, 0] / 50)  # curved: displacement < path length
    assert 1.8 < segment_drift(ref, ref * 1.02) < 2.0
    assert np.isnan(segment_drift(ref[:50], ref[:50]))


def test_associate_and_evaluate_files(tmp_path):
    ref = _random_traj(100, 5)
    est = Trajectory(ref.timestamps[::2] + 0.001, ref.positions_xyz[::2] + 0.1, ref.quat_wxyz[::2])
    ri, ei = associate(ref, est)
    np.testing.assert_array_equal(ei, np.arange(50))
    np.testing.assert_array_equal(ri, np.arange(0, 100, 2))
    write_trajectory(tmp_path / "r.tum", ref)
    write_trajectory(tmp_path / "e.tum", est)
    e = evaluate_files(tmp_path / "r.tum", tmp_path / "e.tum")
    assert e.rmse_m == pytest.approx(np.sqrt(3 * 0.01))
    e3 = evaluate_files(tmp_path / "r.tum", tmp_path / "e.tum", align_method="se3")
    assert e3.rmse_m < 1e-9
    far = Trajectory(ref.timestamps + 1000, ref.positions_xyz)
    with pytest.raises(InputError, match="no timestamps"):
        associate(ref, far)


def test_agrees_with_evo_when_installed():
    """evo (GPL, test-only oracle; skipped when not installed): Umeyama and APE RMSE."""
    evo_geometry = pytest.importorskip("evo.core.geometry")
    evo_metrics = pytest.importorskip("evo.core.metrics")
    evo_trajectory = pytest.importorskip("evo.core.trajectory")
    ref = _random_traj(80, 8)
    rng = np.random.default_rng(9)
    est_p = 1.3 * ref.positions_xyz @ Rotation.random(random_state=2).as_matrix().T + rng.normal(scale=0.1, size=(80, 3))
    r, t, c = evo_geometry.umeyama_alignment(est_p.T, ref.positions_xyz.T, True)
    r2, t2, c2 = umeyama(est_p, ref.positions_xyz)
    np.testing.assert_allclose(r2, r, atol=1e-9)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    assert c2 == pytest.approx(c, rel=1e-9)
    traj_ref = evo_trajectory.PoseTrajectory3D(positions_xyz=ref.positions_xyz, orientations_quat_wxyz=ref.quat_wxyz,
                                               timestamps=ref.timestamps)
    traj_est = evo_trajectory.PoseTrajectory3D(positions_xyz=est_p, orientations_quat_wxyz=ref.quat_wxyz,
                                               timestamps=ref.timestamps)
    traj_est.align(traj_ref, correct_scale=True)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    ours = track_errors(ref.positions_xyz, est_p, align_method="sim3")
    assert ours.rmse_m == pytest.approx(ape.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-9)


def test_agrees_with_evo_on_the_same_files(tmp_path):
    """Our TUM file read by evo's reader, and SE(3)-aligned APE RMSE, against evo (test-only)."""
    evo_interface = pytest.importorskip("evo.tools.file_interface")
    evo_metrics = pytest.importorskip("evo.core.metrics")
    ref = _random_traj(60, 3)
    rng = np.random.default_rng(4)
    moved = ref.positions_xyz @ Rotation.random(random_state=5).as_matrix().T + [2.0, -1.0, 0.5]
    est = Trajectory(ref.timestamps, moved + rng.normal(scale=0.05, size=moved.shape), ref.quat_wxyz)
    write_trajectory(tmp_path / "ref.tum", ref)
    write_trajectory(tmp_path / "est.tum", est)
    evo_ref = evo_interface.read_tum_trajectory_file(str(tmp_path / "ref.tum"))
    evo_est = evo_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    np.testing.assert_array_equal(evo_ref.positions_xyz, ref.positions_xyz)
    np.testing.assert_array_equal(evo_ref.timestamps, ref.timestamps)
    np.testing.assert_allclose(evo_ref.orientations_quat_wxyz, ref.quat_wxyz, rtol=0, atol=1e-15)
    evo_est.align(evo_ref, correct_scale=False)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((evo_ref, evo_est))
    ours = track_errors(read_trajectory(tmp_path / "ref.tum").positions_xyz,
                        read_trajectory(tmp_path / "est.tum").positions_xyz, align_method="se3")
    assert ours.rmse_m == pytest.approx(ape.get_statistic(evo_metrics.StatisticsType.rmse), rel=1e-9)


def test_unit_quaternions_survive_a_file_bit_for_bit(tmp_path):
    ref = _random_traj(50, 12)
    for fmt in ("tum", "euroc"):
        back = read_trajectory(write_trajectory(tmp_path / f"t.{fmt}", ref, fmt), fmt)
        assert np.array_equal(back.quat_wxyz, ref.quat_wxyz) and np.array_equal(back.positions_xyz, ref.positions_xyz)
    # a quaternion that is not unit is still normalised
    t = Trajectory(np.arange(2.0), np.zeros((2, 3)), np.array([[2.0, 0, 0, 0], [0, 0, 0, 0.5]]))
    np.testing.assert_allclose(t.quat_wxyz, [[1, 0, 0, 0], [0, 0, 0, 1]])


# ---------------------------------------------------------------------------- evo on real files
REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "trajectories"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason=f"real trajectories not found at {REAL}")


def _with_duplicates(src: Path, dst: Path, *, unsorted: bool = False) -> Path:
    """A copy of a TUM file with pose lines 100 and 500 written twice (and with ``unsorted`` two
    neighbouring poses swapped), as the TUM benchmark's own files have."""
    lines = src.read_text().splitlines()
    body = [i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    out = list(lines)
    for i in sorted((body[100], body[500]), reverse=True):
        out.insert(i + 1, lines[i])
    if unsorted:
        a, b = body[300] + 1, body[301] + 1  # shifted by the first insertion
        out[a], out[b] = out[b], out[a]
    dst.write_text("\n".join(out) + "\n")
    return dst


def _euroc_from_tum(src: Path, dst: Path) -> Path:
    """The TUM file as an EuRoC ground-truth CSV (ns stamps, q_w first, extra velocity columns)."""
    rows = [ln.split() for ln in src.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    text = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_x"]
    for r in rows:
        text.append(",".join([str(round(float(r[0]) * 1e9)), r[1], r[2], r[3], r[7], r[4], r[5], r[6], "0.0"]))
    dst.write_text("\n".join(text) + "\n")
    return dst


def _evo_ape_rmse(ref_path, est_path, ref_fmt, est_fmt, align_method, planar, max_dt):
    evo_interface = pytest.importorskip("evo.tools.file_interface")
    evo_sync = pytest.importorskip("evo.core.sync")
    evo_metrics = pytest.importorskip("evo.core.metrics")
    evo_ape = pytest.importorskip("evo.main_ape")
    from evo.core.trajectory import Plane

    read = {"tum": evo_interface.read_tum_trajectory_file, "euroc": evo_interface.read_euroc_csv_trajectory}
    ref = read[ref_fmt](str(ref_path))
    est = read[est_fmt](str(est_path))
    ref, est = evo_sync.associate_trajectories(ref, est, max_diff=max_dt)
    res = evo_ape.ape(ref, est, evo_metrics.PoseRelation.translation_part, align=align_method != "none",
                      correct_scale=align_method == "sim3", project_to_plane=Plane.XY if planar else None)
    return res.stats["rmse"], ref.num_poses


@needs_real
@pytest.mark.parametrize("case", ["tum", "duplicates", "unsorted", "euroc"])
@pytest.mark.parametrize("align_method", ["none", "se3", "sim3"])
@pytest.mark.parametrize("planar", [False, True])
def test_ape_equals_evo_on_real_tum_and_euroc_files(tmp_path, case, align_method, planar):
    """APE RMSE equal to evo_ape (rel 1e-6) on TUM fr1/xyz ground truth vs RGB-D SLAM, also with
    duplicate and unsorted stamps (evo keeps them) and with the reference in EuRoC format."""
    ref = REAL / "freiburg1_xyz-groundtruth.txt"
    est = REAL / "freiburg1_xyz-rgbdslam.txt"
    ref_fmt = "tum"
    if case in ("duplicates", "unsorted"):
        ref = _with_duplicates(ref, tmp_path / "gt.txt", unsorted=case == "unsorted")
        est = _with_duplicates(est, tmp_path / "est.txt")
    elif case == "euroc":
        ref, ref_fmt = _euroc_from_tum(ref, tmp_path / "data.csv"), "euroc"
    max_dt = 0.01
    want, n_evo = _evo_ape_rmse(ref, est, ref_fmt, "tum", align_method, planar, max_dt)
    got = evaluate_files(ref, est, ref_format=ref_fmt, est_format="tum", align_method=align_method,
                         max_dt=max_dt, planar=planar)
    assert got.n == n_evo
    assert got.rmse_m == pytest.approx(want, rel=1e-6)
    if case in ("duplicates", "unsorted"):
        assert any("duplicate timestamps: line" in w for w in got.notes)
    if case == "unsorted":
        assert any("back in time" in w for w in got.notes)


def test_associate_nearest_not_earliest():
    """A reference denser than the estimate: each estimate pose gets the nearest reference pose,
    not the first one inside the tolerance (the TUM pairs' 1.5-117 % error of the old rule)."""
    ref = Trajectory(np.arange(0, 1.0, 0.01), np.zeros((100, 3)))
    est = Trajectory(np.array([0.104, 0.5, 0.796]), np.zeros((3, 3)))
    ri, ei = associate(ref, est, max_dt=0.05)
    np.testing.assert_array_equal(ri, [10, 50, 80])
    np.testing.assert_array_equal(ei, [0, 1, 2])


def _devkit_segment_errors(gt, res):
    """The KITTI odometry devkit's calcSequenceErrors, line for line (evaluate_odometry.cpp)."""
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + float(np.linalg.norm(gt[i][:3, 3] - gt[i - 1][:3, 3])))
    errs = []
    for first in range(0, len(gt), 10):
        for length in (100, 200, 300, 400, 500, 600, 700, 800):
            last = -1
            for i in range(first, len(dist)):
                if dist[i] > dist[first] + length:
                    last = i
                    break
            if last == -1:
                continue
            d_gt = np.linalg.inv(gt[first]) @ gt[last]
            d_res = np.linalg.inv(res[first]) @ res[last]
            e = np.linalg.inv(d_res) @ d_gt
            d = 0.5 * (e[0, 0] + e[1, 1] + e[2, 2] - 1.0)
            errs.append((np.arccos(max(min(d, 1.0), -1.0)) / length, np.linalg.norm(e[:3, 3]) / length))
    r, t = np.mean(errs, axis=0)
    return 100 * t, np.degrees(r), len(errs)


@needs_real
def test_kitti_segments_equal_the_devkit_on_kitti_00(capsys):
    from focalnav.cli.main import main

    def load(name):
        m = np.loadtxt(REAL / name).reshape(-1, 3, 4)
        return np.concatenate([m, np.tile([0.0, 0, 0, 1], (len(m), 1, 1))], axis=1)

    gt, orb = load("KITTI_00_gt.txt"), load("KITTI_00_ORB.txt")
    t_want, r_want, n_want = _devkit_segment_errors(gt, orb)
    e = evaluate_files(REAL / "KITTI_00_gt.txt", REAL / "KITTI_00_ORB.txt", fmt="kitti", kitti_segments=True)
    assert e.kitti_segments == n_want
    assert e.kitti_t_err_pct == pytest.approx(t_want, rel=1e-3)
    assert e.kitti_r_err_deg_per_m == pytest.approx(r_want, rel=1e-3)
    assert 0.5 < e.kitti_t_err_pct < 1.0  # ORB-SLAM2 on 00: ~0.7 %
    # a track that does nothing (held at the start) is far worse: the metric can tell
    still = np.tile(gt[:1], (len(gt), 1, 1))
    assert kitti_segment_errors(gt, still)[0] > 50
    assert main(["eval", "traj", "--ref", str(REAL / "KITTI_00_gt.txt"), "--est", str(REAL / "KITTI_00_ORB.txt"),
                 "--format", "kitti", "--kitti-segments", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["kitti_t_err_pct"] == pytest.approx(t_want, rel=1e-3)
