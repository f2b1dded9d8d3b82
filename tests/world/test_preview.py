from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from focalnav.cli.main import main
from focalnav.core.errors import ConfigError, InputError
from focalnav.world.preview import render_preview


@pytest.mark.parametrize(("scenario_id", "views"), [
    ("laser-course-v1", ["webcam"]),
    ("stereo-road-v1", ["stereo-left", "stereo-right"]),
    ("odometry-rectangle-v1", ["ppa-down"]),
])
def test_preview_writes_frames_and_a_contact_sheet(tmp_path: Path, scenario_id: str, views: list[str]) -> None:
    result = render_preview(scenario_id, tmp_path / "p", frames=2)
    names = sorted(p.relative_to(tmp_path / "p").as_posix() for p in result.frame_paths)
    assert names == sorted(f"frames/{v}/{v}-{k:03d}.png" for v in views for k in range(2))
    assert [d.name for d in result.frame_dirs] == views
    assert result.contact_sheet == tmp_path / "p" / "contact-sheet.png"  # beside frames/, not in it
    sheet = cv2.imread(str(result.contact_sheet))
    assert sheet is not None and sheet.shape[0] > 50 * len(views) and sheet.shape[1] > 300
    first = cv2.imread(str(result.frame_paths[0]))
    assert first is not None and first.std() > 5  # a picture, not a blank
    assert result.times_s[0] == 0.0 and result.times_s[1] > 0


def test_preview_is_deterministic_and_never_overwrites(tmp_path: Path) -> None:
    a = render_preview("proximity-test-room-v1", tmp_path / "a", frames=1, seed=3)
    b = render_preview("proximity-test-room-v1", tmp_path / "b", frames=1, seed=3)
    assert np.array_equal(cv2.imread(str(a.frame_paths[0])), cv2.imread(str(b.frame_paths[0])))
    with pytest.raises(InputError, match="folder is not empty"):
        render_preview("proximity-test-room-v1", tmp_path / "a", frames=1)
    with pytest.raises(InputError, match="frames must be an integer"):
        render_preview("proximity-test-room-v1", tmp_path / "c", frames=0)
    with pytest.raises(ConfigError, match="unknown scenario"):
        render_preview("nope-v1", tmp_path / "d")


def test_world_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["world", "scenarios"]) == 0
    listing = capsys.readouterr().out
    assert "odometry-rectangle-v1" in listing and "stereo-road-v1" in listing
    assert main(["world", "render", "proximity-train-room-a-v1", "--frames", "2", "--out", str(tmp_path / "w")]) == 0
    out = capsys.readouterr().out
    assert "2 frames in" in out and (tmp_path / "w" / "contact-sheet.png").exists()
    assert f"frame folders (one per view): {tmp_path / 'w' / 'frames' / 'ppa'}" in out
    assert main(["world", "render", "no-such-v1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("focalnav: error: unknown scenario 'no-such-v1'")
    assert main(["world", "render", "proximity-train-room-a-v1", "--frames", "0", "--out", str(tmp_path / "y")]) == 2
    assert "frames must be an integer" in capsys.readouterr().err


def test_a_rendered_frame_folder_feeds_proximity_features(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    """The frame folder holds only same-size frames (the contact sheet sits outside it), so a
    frame reader takes it whole: 3 frames in, (3, 40) features out."""
    result = render_preview("proximity-train-room-a-v1", tmp_path / "w", frames=3)
    (frame_dir,) = result.frame_dirs
    assert sorted(p.name for p in frame_dir.iterdir()) == [f"ppa-{k:03d}.png" for k in range(3)]
    out = tmp_path / "f.npy"
    assert main(["proximity", "features", str(frame_dir), "--out", str(out)]) == 0, capsys.readouterr().err
    features = np.load(out)
    assert features.shape == (3, 40) and np.isfinite(features).all()
