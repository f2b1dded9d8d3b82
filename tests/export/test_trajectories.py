"""Trajectory files of episodes: TUM and EuRoC round trips are exact (positions, times and unit
quaternions bit for bit), KITTI positions exact and rotations to 1e-12 (the file holds matrices,
focalnav quaternions); the export CLI writes them (and MCAP) and fails clearly on bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from focalnav.cli.main import main
from focalnav.core.errors import FocalnavError
from focalnav.core.geometry import matrix_from_quat_wxyz
from focalnav.core.trajectory import read_trajectory
from focalnav.export.trajectories import episode_trajectory, write_episode_trajectory
from focalnav.world.episode import Episode, save_episode


def random_episode(n: int = 40) -> Episode:
    rng = np.random.default_rng(11)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Episode(timestamps=np.arange(n) * 0.02 + 0.123456789, positions_xyz=rng.normal(size=(n, 3)) * 10,
                   quat_wxyz=q, frames={"cam": rng.random((2, 4, 5)).astype(np.float32)},
                   frame_timestamps=np.array([0.2, 0.4]), metadata={"scenario": "random"})


def test_tum_and_euroc_round_trips_are_exact(tmp_path: Path) -> None:
    ep = random_episode()
    traj = episode_trajectory(ep)
    for fmt, name in (("tum", "ep.txt"), ("euroc", "ep.csv")):
        back = read_trajectory(write_episode_trajectory(ep, tmp_path / name, fmt), fmt)
        assert np.array_equal(back.positions_xyz, ep.positions_xyz)
        assert np.array_equal(back.quat_wxyz, traj.quat_wxyz)
        if fmt == "tum":
            assert np.array_equal(back.timestamps, ep.timestamps)
        else:  # EuRoC stores integer nanoseconds
            assert np.array_equal(np.round(back.timestamps * 1e9), np.round(ep.timestamps * 1e9))


def test_kitti_round_trip(tmp_path: Path) -> None:
    ep = random_episode()
    back = read_trajectory(write_episode_trajectory(ep, tmp_path / "ep.kitti", "kitti"), "kitti")
    assert np.array_equal(back.positions_xyz, ep.positions_xyz)
    assert np.array_equal(back.timestamps, np.arange(len(ep), dtype=float))  # KITTI: frame index
    for qa, qb in zip(back.quat_wxyz, ep.quat_wxyz, strict=True):
        np.testing.assert_allclose(matrix_from_quat_wxyz(qa), matrix_from_quat_wxyz(qb), atol=1e-12)


def test_bad_input(tmp_path: Path) -> None:
    ep = random_episode()
    with pytest.raises(FocalnavError, match="unknown trajectory format 'bag'"):
        write_episode_trajectory(ep, tmp_path / "x", "bag")
    empty = Episode(timestamps=np.zeros(0), positions_xyz=np.zeros((0, 3)), quat_wxyz=np.zeros((0, 4)))
    with pytest.raises(FocalnavError, match="no steps"):
        episode_trajectory(empty)


def test_export_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mcap", reason='the mcap package is not installed (pip install "focalnav[mcap]")')
    from focalnav.export.mcap_log import read_mcap

    ep = random_episode()
    src = save_episode(tmp_path / "ep.npz", ep)
    code = main(["export", str(src), "--mcap", str(tmp_path / "ep.mcap"), "--tum", str(tmp_path / "ep.tum"),
                 "--kitti", str(tmp_path / "ep.kitti"), "--euroc", str(tmp_path / "ep.csv")])
    assert code == 0
    assert capsys.readouterr().out.split() == [str(tmp_path / f) for f in ("ep.mcap", "ep.tum", "ep.kitti", "ep.csv")]
    topics, _ = read_mcap(tmp_path / "ep.mcap")
    assert set(topics) == {"/pose", "/tf", "/camera/cam"}
    assert np.array_equal(read_trajectory(tmp_path / "ep.tum").positions_xyz, ep.positions_xyz)
    # bad input: one line on stderr, exit status 2
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(src.read_bytes()[:200])
    for argv, message in [
            ([str(corrupt), "--tum", str(tmp_path / "c.tum")], "cannot read episode"),
            ([str(tmp_path / "missing.npz"), "--tum", str(tmp_path / "m.tum")], "episode file not found"),
            ([str(src)], "nothing to export"),
            ([str(tmp_path), "--tum", str(tmp_path / "r.tum")], "only --mcap applies"),
            ([str(tmp_path), "--mcap", str(tmp_path / "r.mcap")], "not a run folder")]:
        assert main(["export", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("focalnav: error: ") and message in err[0], err
    assert not (tmp_path / "c.tum").exists() and not (tmp_path / "r.mcap").exists()
