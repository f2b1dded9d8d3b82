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
    assert json.loads(cal.read_text())["left"]["method"] == "pchip"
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
    (["laser", "range", "{junk}", "--calibration", "{cal}"], "not a PNG image"),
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


def test_calibrate_reports_loo_and_warns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cal = tmp_path / "cal.json"
    assert main(["laser", "calibrate", str(_table(tmp_path)), "--out", str(cal)]) == 0
    out = capsys.readouterr().out
    for method in ("lagrange", "local", "pchip", "triangulation"):
        assert f"    {method}" in out  # a leave-one-out row per method
    assert "auto: smallest leave-one-out error" in out and "pchip (auto" in out  # Table 1 -> pchip
    assert "warning: lagrange: oscillates between nodes" in out
    assert "warning: pchip" not in out
    bad = tmp_path / "bad.csv"
    bad.write_text("p,d\n10,0.3\n20,0.5\n30,0.4\n40,0.9\n", encoding="utf-8")
    assert main(["laser", "calibrate", str(bad), "--out", str(tmp_path / "b.json")]) == 2
    err = capsys.readouterr().err
    assert "not monotone" in err and "line 3" in err and "line 4" in err


def _wall_pngs(tmp_path: Path, distances, *, rng: int, prefix: str) -> tuple[list[Path], list]:
    from focalnav.systems.laser.sim import wall_frames

    rgbs, _, sims = wall_frames(distances, n_frames=1, rng=rng)
    paths = []
    for k, rgb in enumerate(rgbs):
        p = tmp_path / f"{prefix}{k}.png"
        Image.fromarray(rgb).save(p)
        paths.append(p)
    return paths, sims


#: Held-out walls of the calibrate-frames acceptance (1 %), fixed before the model fix of the
#: triangulation was tried on them: distances and frame seed not used anywhere else.
HELD_OUT_WALLS_M, HELD_OUT_SEED = (0.11, 0.2, 0.42, 0.85, 1.3), 91
#: The first held-out set (seen while the old triangulation model failed it at 2.2 %): kept as
#: a regression check at 2.5 %, its numbers reported in docs/laser.md.
FIRST_HELD_OUT_WALLS_M, FIRST_HELD_OUT_SEED = (0.13, 0.3, 0.6, 1.2), 77


def _ranged(tmp_path: Path, capsys: pytest.CaptureFixture[str], cal: Path, walls, seed: int, prefix: str):
    """(estimated, true) distances (n walls, 2 pointers) of walls ranged with ``cal``."""
    paths, sims = _wall_pngs(tmp_path, list(walls), rng=seed, prefix=prefix)
    assert main(["laser", "range", *map(str, paths), "--calibration", str(cal), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert all(row[side]["status"] == "ok" for row in rows for side in ("left", "right")), rows
    est = np.array([[row["left"]["distance_m"], row["right"]["distance_m"]] for row in rows])
    return est, np.array([sim.true_distance_m for sim in sims])


def test_calibrate_frames_reproduces_held_out_ranges(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Rendered frames of a wall at 8 distances -> calibration (default method) -> held-out
    walls ranged within 1 % of the simulator's truth (issue 17's acceptance)."""
    train = [0.1, 0.16, 0.25, 0.35, 0.5, 0.7, 1.0, 1.4]
    paths, _ = _wall_pngs(tmp_path, train, rng=5, prefix="cal")
    out = tmp_path / "rig"
    argv = ["laser", "calibrate-frames", *map(str, paths), "--distances", ",".join(map(str, train)),
            "--out", str(out)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "left:" in text and "right:" in text and "image line rms" in text
    for name in ("calibration.json", "table_left.csv", "table_right.csv", "plot_left.png", "plot_right.png"):
        assert (out / name).stat().st_size > 100, name
    data = json.loads((out / "calibration.json").read_text())
    assert data["version"] == 2 and "line" in data["left"] and len(data["right"]["positions_px"]) == 8
    est, true = _ranged(tmp_path, capsys, out / "calibration.json", HELD_OUT_WALLS_M, HELD_OUT_SEED, "held")
    np.testing.assert_allclose(est, true, rtol=0.01)
    est, true = _ranged(tmp_path, capsys, out / "calibration.json", FIRST_HELD_OUT_WALLS_M, FIRST_HELD_OUT_SEED,
                        "first")
    np.testing.assert_allclose(est, true, rtol=0.025)
    # the same run refuses to overwrite, and a frame list CSV does the same job
    assert main(argv) == 2 and "exists" in capsys.readouterr().err
    listing = tmp_path / "frames.csv"
    listing.write_text("frame,distance_m\n" + "".join(f"{p.name},{d}\n" for p, d in zip(paths, train, strict=True)),
                       encoding="utf-8")
    assert main(["laser", "calibrate-frames", "--list", str(listing), "--out", str(tmp_path / "rig2")]) == 0
    again = json.loads((tmp_path / "rig2" / "calibration.json").read_text())
    assert again["left"]["positions_px"] == data["left"]["positions_px"]


@pytest.mark.parametrize("walls, distances, message", [
    ([0.3, 0.4, 0.5], "0.3,0.5", "3 frames but 2 distances"),
    ([0.3, 0.4, 0.5], "0.3,x,0.5", "distance 'x' is not a number"),
    # two frames of one wall said to be at two distances: the table turns back, rows named
    ([0.4, 0.4, 0.5], "0.3,0.35,0.5", "not monotone"),
])
def test_calibrate_frames_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str], walls, distances,
                                    message) -> None:
    paths, _ = _wall_pngs(tmp_path, walls, rng=1, prefix="f")
    assert main(["laser", "calibrate-frames", *map(str, paths), "--distances", distances,
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    if message == "not monotone":
        assert "f0.png (0.3 m)" in err[0] and "f1.png (0.35 m)" in err[0]
    assert not (tmp_path / "o").exists()


def test_detect_without_calibration_and_no_dot_on_a_real_photo(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    skdata = pytest.importorskip("skimage.data")
    try:
        left, right, _ = skdata.stereo_motorcycle()
    except Exception as exc:  # pragma: no cover - the data set is fetched on first use
        pytest.skip(f"skimage stereo_motorcycle not available: {exc}")
    photos = []
    for name, img in (("moto_left.png", left), ("moto_right.png", right)):
        photos.append(tmp_path / name)
        Image.fromarray(img).save(photos[-1])
    dots = _dots_png(tmp_path, (60.0, 259.0), "dots.png")
    assert main(["laser", "detect", *map(str, photos), str(dots)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].endswith("moto_left.png: no dot") and lines[1].endswith("moto_right.png: no dot")
    assert "left col 60.00" in lines[2] and "right col 259.00" in lines[2]
    assert main(["laser", "detect", str(dots), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)[0]
    assert got["dots"] == 2 and got["left"]["row"] == pytest.approx(80, abs=0.3)
