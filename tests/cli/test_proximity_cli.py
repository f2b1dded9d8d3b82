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


def _network_set(tmp_path: Path) -> Path:
    from focalnav.learn import LayerRecurrentNet
    from focalnav.systems.proximity.networks import save_network_set
    from focalnav.systems.proximity.train import TrainedProximityNet

    nets = [TrainedProximityNet(net=LayerRecurrentNet.create(40, 3, 1, rng=k), side=side, mask="1111", n_hidden=3,
                                sample=k, lead=3, trainer="trainbr", train_mse=0.0, test_mse=(), mean_test_mse=0.0,
                                epochs=0, train_s=0.0, n_train_sequences=0)
            for k, side in enumerate(("left", "centre", "right"))]
    return save_network_set(nets, tmp_path / "nets.json", produced_by="test")


def test_estimate_prints_the_networks_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from focalnav.systems.proximity.features import extract_features, mask_features
    from focalnav.systems.proximity.networks import load_network_set

    frames = _frames(tmp_path, 4)
    model = _network_set(tmp_path)
    assert main(["proximity", "estimate", *map(str, frames), "--model", str(model), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["frame"] for r in rows] == list(map(str, frames))
    # the same numbers, recomputed by stepping each network over the features frame by frame
    seq = extract_features([np.asarray(Image.open(f), np.float32) / 255 for f in frames])
    for col, m in enumerate(load_network_set(model).networks):
        m.net.reset()
        expect = [float(np.ravel(m.net.step(mask_features(v[None].astype(np.float64), m.mask)[0]))[0])
                  for v in seq.vectors]
        np.testing.assert_allclose([r[("left_m", "centre_m", "right_m")[col]] for r in rows], expect, rtol=1e-9)
    assert main(["proximity", "estimate", str(tmp_path), "--model", str(model)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 1 + 4  # header + one line per frame (the folder's PNGs)


def test_estimate_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    from focalnav.systems.proximity import networks as pn

    frames = _frames(tmp_path, 2)
    # without --model the shipped set is used; where it is missing the command says so
    monkeypatch.setattr(pn, "default_network_set_path", lambda: tmp_path / "no-such-networks.json")
    assert main(["proximity", "estimate", *map(str, frames)]) == 2
    assert "shipped proximity networks are missing" in capsys.readouterr().err
    monkeypatch.undo()
    model = _network_set(tmp_path)
    text = model.read_text()
    bad = tmp_path / "altered.json"
    bad.write_text(text.replace('"produced_by": "test"', '"produced_by": "someone else"'))
    assert main(["proximity", "estimate", *map(str, frames), "--model", str(bad)]) == 2
    assert "checksum" in capsys.readouterr().err
    (tmp_path / "junk.json").write_text("{not json")
    assert main(["proximity", "estimate", *map(str, frames), "--model", str(tmp_path / "junk.json")]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert main(["proximity", "estimate", *map(str, frames), "--model", str(tmp_path / "missing.json")]) == 2
    assert "not found" in capsys.readouterr().err
    from focalnav.core.errors import FocalnavError

    with pytest.raises(FocalnavError, match="exists"):
        _network_set(tmp_path)  # never overwrites


def test_estimate_uses_the_shipped_networks_by_default(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from focalnav.systems.proximity.networks import default_network_set_path

    frames = _frames(tmp_path, 3)
    assert main(["proximity", "estimate", *map(str, frames), "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    assert main(["proximity", "estimate", *map(str, frames), "--json", "--model", str(default_network_set_path())]) == 0
    assert json.loads(capsys.readouterr().out) == default and len(default) == 3
