from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.cli.main import main


def _frames(tmp_path: Path, n: int, size: tuple[int, int] = (64, 80)) -> list[Path]:
    rng = np.random.default_rng(0)
    base = (rng.random((size[0] + 8, size[1] + 8)) * 255).astype(np.uint8)
    paths = []
    for k in range(n):
        p = tmp_path / f"f{k:02d}.png"
        Image.fromarray(base[k:k + size[0], k:k + size[1]]).save(p)
        paths.append(p)
    return paths


def test_features_of_an_image_sequence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "seq").mkdir()
    frames = _frames(tmp_path / "seq", 3)
    out = tmp_path / "feats.npy"
    assert main(["proximity", "features", *map(str, frames), "--out", str(out)]) == 0
    feats = np.load(out)
    ego = np.load(tmp_path / "feats.egomotion.npy")
    assert feats.shape == (3, 40) and feats.dtype == np.float32 and ego.shape == (3, 2)
    # a folder works the same, and the OpenCV baseline agrees at level 0
    base = tmp_path / "base.npy"
    assert main(["proximity", "features", str(tmp_path / "seq"), "--out", str(base), "--baseline"]) == 0
    np.testing.assert_array_equal(np.load(base), feats)
    # never overwrites
    assert main(["proximity", "features", *map(str, frames), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_features_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    one = _frames(tmp_path, 1)
    assert main(["proximity", "features", str(one[0]), "--out", str(tmp_path / "a.npy")]) == 2
    assert "at least 2 frames" in capsys.readouterr().err
    other = tmp_path / "big.png"
    Image.fromarray(np.zeros((30, 30), np.uint8)).save(other)
    assert main(["proximity", "features", str(one[0]), str(other), "--out", str(tmp_path / "b.npy")]) == 2
    assert "differ in size" in capsys.readouterr().err
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    assert main(["proximity", "features", str(one[0]), str(junk), "--out", str(tmp_path / "c.npy")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "junk.png" in err[0]


def test_latency_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["proximity", "latency", "--frames", "3"]) == 0
    out = capsys.readouterr().out
    for name in ("Image Global Motion Estimation", "FAST-16 Corner Detection", "Motion Parallax Erosion Step Count",
                 "2500-3500"):
        assert name in out
    assert main(["proximity", "latency", "--frames", "1"]) == 2
    assert "at least 2" in capsys.readouterr().err
