"""``focalnav laser calibrate|range|distance`` through ``focalnav.cli.main.main``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.cli.main import main


def _table(tmp_path: Path) -> Path:
    p = tmp_path / "table.csv"
    p.write_text("position_px,distance_m\n0,0.06\n1,0.065\n5,0.067\n10,0.07\n30,0.075\n50,0.08\n"
                 "70,0.15\n96,0.28\n128,0.56\n135,0.84\n143,1.12\n150,1.4\n", encoding="utf-8")
    return p


def _dots_png(tmp_path: Path, cols: tuple[float, float], name: str = "f.png") -> Path:
    img = np.full((120, 320, 3), 90, np.uint8)
    rr, cc = np.mgrid[0:120, 0:320]
    for c in cols:
        d = np.hypot(rr - 80, cc - c)
        img[d <= 7] = (255, 170, 170)
        img[d <= 4] = (255, 255, 255)
    path = tmp_path / name
    Image.fromarray(img).save(path)
    return path


def test_calibrate_distance_and_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cal = tmp_path / "cal.json"
    assert main(["laser", "calibrate", str(_table(tmp_path)), "--out", str(cal), "--method", "pchip"]) == 0
    assert "pchip over 12 points" in capsys.readouterr().out
    assert json.loads(cal.read_text())["method"] == "pchip"
    assert main(["laser", "distance", "96", "200", "-4", "--calibration", str(cal), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got[0] == {"position_px": 96.0, "distance_m": 0.28, "status": "ok"}
    assert got[1]["status"] == "far" and got[1]["distance_m"] is None and got[2]["status"] == "near"
    assert main(["laser", "distance", "100", "--calibration", str(cal)]) == 0
    assert "-> 0.3" in capsys.readouterr().out
    # a frame with two symmetric dots near the image edges: both near, equal -> reverse
    near = _dots_png(tmp_path, (60.0, 259.0), "near.png")
    far = _dots_png(tmp_path, (140.0, 179.0), "far.png")
    empty = tmp_path / "empty.png"
    Image.fromarray(np.full((120, 320, 3), 90, np.uint8)).save(empty)
    assert main(["laser", "range", str(near), str(far), str(empty), "--calibration", str(cal), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["left"]["position_px"] == pytest.approx(60, abs=0.3)
    assert rows[0]["decision"] == "reverse" and rows[1]["decision"] == "forward"
    assert rows[1]["left"]["distance_m"] > 0.3
    assert rows[2]["left"]["status"] == "missing" and rows[2]["decision"] == "forward"
    assert main(["laser", "range", str(near), "--calibration", str(cal), "--detector", "faithful"]) == 0
    assert "decision reverse" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["laser", "distance", "abc", "--calibration", "{cal}"], "pixel position 'abc' is not a number"),
    (["laser", "distance", "5", "--calibration", "{missing}"], "no such calibration file"),
    (["laser", "range", "{junk}", "--calibration", "{cal}"], "junk.png: corrupt"),
    (["laser", "range", "{grey}", "--calibration", "{cal}"], "expected a colour image"),
    (["laser", "calibrate", "{dup}", "--out", "{new}"], "duplicate pixel position 5"),
    (["laser", "calibrate", "{text}", "--out", "{new}"], "line 3: non-numeric"),
    (["laser", "calibrate", "{one}", "--out", "{new}"], "at least 2 points"),
    (["laser", "calibrate", "{table}", "--out", "{cal}"], "exists"),
    (["laser", "range", "{badcal}", "--calibration", "{badcal}"], "unknown key 'colour'"),
])
def test_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv, message) -> None:
    table = _table(tmp_path)
    cal = tmp_path / "cal.json"
    assert main(["laser", "calibrate", str(table), "--out", str(cal)]) == 0
    capsys.readouterr()
    files = {"cal": cal, "table": table, "missing": tmp_path / "nope.json", "new": tmp_path / "new.json"}
    for name, text in (("dup", "5,0.1\n5,0.2\n7,0.3\n"), ("text", "p,d\n1,0.1\nx,0.2\n"), ("one", "1,0.1\n")):
        files[name] = tmp_path / f"{name}.csv"
        files[name].write_text(text, encoding="utf-8")
    files["junk"] = tmp_path / "junk.png"
    files["junk"].write_bytes(b"not a png")
    files["grey"] = tmp_path / "grey.npy"
    np.save(files["grey"], np.zeros((10, 10), np.uint8))
    files["badcal"] = tmp_path / "badcal.json"
    files["badcal"].write_text(json.dumps({**json.loads(cal.read_text()), "colour": 1}), encoding="utf-8")
    status = main([a.format(**files) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and message in err[0], err
