from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from focalnav.cli.main import main
from focalnav.core.errors import ConfigError, InputError
from focalnav.world.drive import drive_scenario
from focalnav.world.episode import load_episode
from focalnav.world.record import frame_payload_bytes, record_episode
from focalnav.world.scenarios import get_scenario


def test_recorded_file_is_the_driven_episode(tmp_path: Path) -> None:
    """The file holds exactly what drive_scenario returns for the same seed and duration."""
    path = tmp_path / "ep.npz"
    result = record_episode("laser-course-v1", path, seed=4, duration_s=0.5)
    expected = drive_scenario("laser-course-v1", seed=4, duration_s=0.5, frames=True)
    episode = load_episode(path)
    assert episode.equals(expected)
    assert result.steps == len(expected) == 9  # 15 Hz loop, t = 0 .. 0.5 s: round(7.5) + 1
    assert result.cameras == ("webcam",) and result.n_frames == len(expected.frame_timestamps) == 9
    assert result.sensors == ("mocap", "sonar-left", "sonar-rear", "sonar-right")
    assert episode.frames["webcam"].shape == (9, 240, 320) and episode.frames["webcam"].std() > 0
    assert episode.metadata["scenario"] == "laser-course-v1" and episode.metadata["seed"] == 4


def test_record_without_frames_and_its_refusals(tmp_path: Path) -> None:
    path = tmp_path / "ep.npz"
    result = record_episode("stereo-road-v1", path, duration_s=0.4, frames=False)
    assert result.n_frames == 0 and result.cameras == () and not load_episode(path).frames
    before = path.read_bytes()
    with pytest.raises(InputError, match="already exists"):
        record_episode("stereo-road-v1", path, duration_s=0.4, frames=False)
    assert path.read_bytes() == before
    with pytest.raises(InputError, match=r"must end in \.npz"):
        record_episode("stereo-road-v1", tmp_path / "ep.bin", duration_s=0.4)
    for bad in (0, -1.0, float("nan"), 601.0, "2"):
        with pytest.raises(InputError, match="duration must be"):
            record_episode("stereo-road-v1", tmp_path / "x.npz", duration_s=bad)
    with pytest.raises(ConfigError, match="unknown scenario"):
        record_episode("nope-v1", tmp_path / "x.npz")
    with pytest.raises(InputError, match="GiB"):  # 300 s of 200 Hz 256 x 256 float32 frames
        record_episode("odometry-complex-v1", tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


def test_frame_payload_counts_every_view() -> None:
    road = get_scenario("stereo-road-v1")  # 15 Hz loop and camera, two 320 x 240 views
    assert frame_payload_bytes(road, 1.0) == 16 * 2 * 320 * 240 * 4
    assert frame_payload_bytes(road, 1.0) == drive_scenario(road, duration_s=1.0, frames=True).frames[
        "stereo-left"].nbytes * 2


def test_world_record_cli_feeds_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ep = tmp_path / "ep.npz"
    assert main(["world", "record", "proximity-test-room-v1", "--out", str(ep), "--duration", "0.2",
                 "--seed", "2"]) == 0
    out = capsys.readouterr().out
    assert "11 steps over 0.20 s" in out and "frames 11 per view (ppa)" in out
    tum = tmp_path / "ep.tum"
    assert main(["export", str(ep), "--tum", str(tum)]) == 0
    capsys.readouterr()
    rows = np.loadtxt(tum)
    assert rows.shape == (11, 8)
    assert np.array_equal(rows[:, 1:4], load_episode(ep).positions_xyz)
    assert main(["world", "record", "proximity-test-room-v1", "--out", str(ep), "--duration", "0.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already exists" in err[0]
    assert main(["world", "record", "proximity-test-room-v1", "--out", str(ep), "--duration", "0.2",
                 "--overwrite", "--no-frames"]) == 0
    assert not load_episode(ep).frames
