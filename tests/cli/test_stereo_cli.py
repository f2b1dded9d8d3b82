"""``focalnav stereo fit|detect`` on files: output, JSON, debug images and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.cli import main as cli_main
from focalnav.cli.stereo import run
from focalnav.systems.stereo.sim import road_sequence

ROI = "16,100,304,200"


@pytest.fixture(scope="module")
def pairs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two obstacle-free simulated pairs and one with an obstacle close in front, as PNG."""
    folder = tmp_path_factory.mktemp("pairs")
    seq = road_sequence(np.array([16.4, 17.4, 13.4]), seed=0, truth=False)
    paths = []
    for k in range(3):
        for side, img in (("l", seq.left[k]), ("r", seq.right[k])):
            p = folder / f"{side}{k}.png"
            Image.fromarray(np.clip(np.rint(img), 0, 255).astype(np.uint8)).save(p)
            paths.append(p)
    return paths


def _main_has_stereo() -> bool:
    try:
        cli_main._build_parser().parse_args(["stereo", "detect", "L", "R", "--mapping", "m.json"])
    except SystemExit:
        return False
    return True


#: ``focalnav.cli.main`` loads the stereo commands once it imports SYSTEM_COMMAND_MODULES.
VIA_MAIN = _main_has_stereo()


def _both(argv: list[str]) -> int:
    """Through ``focalnav`` when main has the stereo commands, else the module's own runner."""
    return cli_main.main(["stereo", *argv]) if VIA_MAIN else run(argv)


def test_fit_and_detect_on_images(pairs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "m.json"
    assert _both(["fit", *map(str, pairs[:4]), "--roi", ROI, "--out", str(out), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_points"] > 50 and rep["rms_px"] < 1.0 and rep["loo_px"] < 1.5 and rep["roi"] == [16, 100, 304, 200]
    assert _both(["detect", str(pairs[0]), str(pairs[1]), "--mapping", str(out), "--json"]) == 0
    clear = json.loads(capsys.readouterr().out)
    assert clear["decision"] == "go" and all(r > 0.95 for r in clear["r"].values())
    assert clear["score"] == "nprod" and clear["thresholds"] == {"left-front": 0.95, "front": 0.95, "right-front": 0.95}
    cfg = tmp_path / "match.toml"
    cfg.write_text('score = "match"\nregion_thresholds = [0.97, 0.96, 0.95]\n')
    assert _both(["detect", str(pairs[0]), str(pairs[1]), "--mapping", str(out), "--config", str(cfg)]) == 0
    assert "(match, T = 0.97/0.96/0.95); decision go" in capsys.readouterr().out
    # match-lr: the disparity check's pixel counts come along; the obstacle pair stops the car
    lr = ["--mapping", str(out), "--score", "match-lr", "--threshold", "0.985", "--json"]
    assert _both(["detect", str(pairs[0]), str(pairs[1]), *lr]) == 0
    clear = json.loads(capsys.readouterr().out)
    assert clear["score"] == "match-lr" and clear["decision"] == "go" and clear["pixels"]["obstacle"] == 0
    assert _both(["detect", str(pairs[4]), str(pairs[5]), *lr]) == 0
    hit = json.loads(capsys.readouterr().out)
    assert hit["decision"] == "stop" and hit["obstacle"]["front"] and hit["obstacle"]["right-front"]
    px = hit["pixels"]
    assert px["obstacle"] > 500 and px["flagged"] >= px["obstacle"] + px["occluded"] + px["beyond"]
    dbg_lr = tmp_path / "dbg-lr"
    assert _both(["detect", str(pairs[4]), str(pairs[5]), *lr[:-1], "--debug", str(dbg_lr)]) == 0
    assert "confirmed above the road" in capsys.readouterr().out
    assert (dbg_lr / "pixels.png").is_file()
    dbg = tmp_path / "dbg"
    assert _both(["detect", str(pairs[4]), str(pairs[5]), "--mapping", str(out), "--debug", str(dbg)]) == 0
    text = capsys.readouterr().out
    assert "front R=" in text and "decision" in text
    assert {p.name for p in dbg.iterdir()} == {"remapped.png", "right-roi.png", "difference.png", "debug.npz"}
    # never overwrites
    assert _both(["fit", *map(str, pairs[:2]), "--roi", ROI, "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_cli_offers_every_score() -> None:
    from focalnav.cli.stereo import SCORES
    from focalnav.systems.stereo import SCORES as LIBRARY_SCORES

    assert SCORES == LIBRARY_SCORES


def test_fit_from_points(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from importlib.resources import files

    pts = tmp_path / "p.csv"
    pts.write_text(files("focalnav").joinpath("data/stereo/table1.csv").read_text())
    assert _both(["fit", "--points", str(pts), "--out", str(tmp_path / "m.json")]) == 0
    line = capsys.readouterr().out
    assert "17 matched points" in line and "leave-one-out RMS" in line


def test_bad_input_gives_one_line_errors(pairs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def err(argv: list[str], needle: str) -> None:
        assert _both(argv) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], lines

    l0, r0 = map(str, pairs[:2])
    err(["fit", l0, r0, "--roi", "1,2,3", "--out", str(tmp_path / "a.json")], "four integers")
    err(["fit", l0, r0, "--roi", "0,0,400,100", "--out", str(tmp_path / "a.json")], "outside")
    err(["fit", l0, "--roi", ROI, "--out", str(tmp_path / "a.json")], "pairs")
    err(["fit", l0, r0, "--out", str(tmp_path / "a.json")], "--roi")
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((50, 60), np.uint8)).save(small)
    err(["fit", l0, str(small), "--roi", ROI, "--out", str(tmp_path / "a.json")], "same size")
    flat = tmp_path / "flat.png"
    Image.fromarray(np.full((240, 320), 90, np.uint8)).save(flat)
    err(["fit", str(flat), str(flat), "--roi", ROI, "--out", str(tmp_path / "a.json")], "too few SSD matches")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    err(["fit", l0, str(junk), "--roi", ROI, "--out", str(tmp_path / "a.json")], "junk.png")
    nan = tmp_path / "nan.npy"
    np.save(nan, np.full((240, 320), np.nan, np.float32))
    err(["fit", l0, str(nan), "--roi", ROI, "--out", str(tmp_path / "a.json")], "NaN")
    cfg = tmp_path / "c.toml"
    cfg.write_text("treshold = 0.9\n")
    err(["fit", l0, r0, "--roi", ROI, "--out", str(tmp_path / "a.json"), "--config", str(cfg)], "unknown config key")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    err(["detect", l0, r0, "--mapping", str(bad)], "corrupt")
    err(["detect", l0, r0, "--mapping", str(tmp_path / "none.json")], "not found")
    csv = tmp_path / "few.csv"
    csv.write_text("u_left,v_left,u_right,v_right\n1,2,3,4\n5,6,7,8\n")
    err(["fit", "--points", str(csv), "--out", str(tmp_path / "b.json")], "too few matched points")
