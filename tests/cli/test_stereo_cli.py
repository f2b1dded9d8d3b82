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
    assert rep["verdict"] in ("good", "usable")
    assert _both(["detect", str(pairs[0]), str(pairs[1]), "--mapping", str(out), "--json"]) == 0
    clear = json.loads(capsys.readouterr().out)
    assert clear["decision"] == "go" and all(r > 0.97 for r in clear["r"].values())
    # the default is the normalised match score with its own T (not the paper's NProd at 0.95)
    assert clear["score"] == "match-norm" and clear["thresholds"] == {"left-front": 0.97, "front": 0.97,
                                                                      "right-front": 0.97}
    assert set(clear["road_correction_px"]) == {"at_top", "per_row"}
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


@pytest.fixture(scope="module")
def fitted_run(pairs: list[Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One mapping (CLI defaults, no cross-validation) shared by the tests below (read only) and
    what the fit printed."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("fit") / "m.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert _both(["fit", *map(str, pairs[:4]), "--roi", ROI, "--out", str(out), "--no-cv"]) == 0
    return out, buf.getvalue()


@pytest.fixture(scope="module")
def fitted(fitted_run: tuple[Path, str]) -> Path:
    return fitted_run[0]


def test_fit_without_cv_and_overwrite(pairs: list[Path], fitted_run: tuple[Path, str], tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    # the shared fit (the same command this test ran itself before: one 2-pair fit less)
    out = tmp_path / "m.json"
    shutil.copy(fitted_run[0], out)
    text = fitted_run[1]
    assert "no cross-validation" in text and "plane check" in text
    data = json.loads(out.read_text())
    assert data["loo_px"] is None and len(data["homography"]) == 3
    before = out.read_text()
    # (--no-cv: the cross-validated fit and its verdict are test_fit_and_detect_on_images')
    assert _both(["fit", *map(str, pairs[:2]), "--roi", ROI, "--out", str(out), "--json", "--overwrite",
                  "--no-cv"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["loo_px"] is None and rep["n_points"] > 50 and out.read_text() != before


def test_calibrate_threshold_writes_a_config_detect_reads(pairs: list[Path], fitted: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    m = fitted
    capsys.readouterr()
    t = tmp_path / "t.toml"
    clear = [str(p) for p in pairs[:4]]
    assert _both(["calibrate-threshold", *clear, "--mapping", str(m), "--margin", "0.02", "--out", str(t),
                  "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["pairs"] == 2 and rep["score"] == "match-norm"
    for name, thr in rep["thresholds"].items():
        assert thr == pytest.approx(max(rep["lowest"][name] - 0.02, 1e-6), abs=1e-6)
    assert 'score = "match-norm"' in t.read_text()
    assert _both(["detect", str(pairs[4]), str(pairs[5]), "--mapping", str(m), "--config", str(t), "--json"]) == 0
    hit = json.loads(capsys.readouterr().out)
    assert [hit["thresholds"][n] for n in ("left-front", "front", "right-front")] == \
        pytest.approx(list(rep["thresholds"].values()), abs=1e-6)
    assert _both(["calibrate-threshold", *clear, "--mapping", str(m), "--out", str(t)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert _both(["calibrate-threshold", clear[0], "--mapping", str(m)]) == 2
    assert "LEFT RIGHT" in capsys.readouterr().err


def test_map_points_against_the_network(pairs: list[Path], fitted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from focalnav.systems.stereo import StereoMapping

    m = fitted
    pts = tmp_path / "p.csv"
    pts.write_text("x_left,y_left\n100,150\n200.5,180\n")
    out = tmp_path / "o.csv"
    assert _both(["map", "--mapping", str(m), str(pts), "--out", str(out)]) == 0
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "x_left,y_left,x_right,y_right"
    want = StereoMapping.load(m)(np.array([[100, 150], [200.5, 180]], float))
    assert np.allclose(rows[:, 2:], want, atol=1e-3) and np.allclose(rows[:, :2], [[100, 150], [200.5, 180]])
    capsys.readouterr()
    bad = tmp_path / "bad.csv"
    bad.write_text("u,v\n1,2\n")
    assert _both(["map", "--mapping", str(m), str(bad), "--out", str(tmp_path / "x.csv")]) == 2
    assert "x_left,y_left" in capsys.readouterr().err
    nan = tmp_path / "nan.csv"
    nan.write_text("x_left,y_left\nnan,2\n")
    assert _both(["map", "--mapping", str(m), str(nan), "--out", str(tmp_path / "y.csv")]) == 2
    assert "finite" in capsys.readouterr().err


def test_sequence_mode(pairs: list[Path], fitted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    m = fitted
    ld, rd = tmp_path / "L", tmp_path / "R"
    ld.mkdir()
    rd.mkdir()
    for k, src in enumerate([0, 1, 2, 0]):  # clear, clear, obstacle, clear
        shutil.copy(pairs[2 * src], ld / f"{k:06d}.png")
        shutil.copy(pairs[2 * src + 1], rd / f"{k:06d}.png")
    csv, plot = tmp_path / "s.csv", tmp_path / "s.png"
    capsys.readouterr()
    assert _both(["detect", "--left-dir", str(ld), "--right-dir", str(rd), "--mapping", str(m), "--json",
                  "--csv", str(csv), "--plot", str(plot)]) == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["frame"] for r in recs] == [0, 1, 2, 3] and recs[0]["left"] == "000000.png"
    assert [r["decision"] for r in recs] == ["go", "go", "stop", "go"]
    table = csv.read_text().splitlines()
    assert len(table) == 5 and table[0].startswith("frame,left,right,r_left-front")
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _both(["detect", "--left-dir", str(ld), "--right-dir", str(rd), "--mapping", str(m), "--csv",
                  str(csv)]) == 2
    assert "already exists" in capsys.readouterr().err
    (rd / "000003.png").unlink()
    assert _both(["detect", "--left-dir", str(ld), "--right-dir", str(rd), "--mapping", str(m)]) == 2
    assert "one folder only" in capsys.readouterr().err
    assert _both(["detect", "--left-dir", str(ld), "--mapping", str(m)]) == 2
    assert "--right-dir" in capsys.readouterr().err


def test_detect_refuses_an_roi_outside_the_fit(pairs: list[Path], fitted: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    m = fitted
    capsys.readouterr()
    wide = ["detect", str(pairs[0]), str(pairs[1]), "--mapping", str(m), "--roi", "0,60,320,240"]
    assert _both(wide) == 2
    assert "outside the region the mapping was fitted in" in capsys.readouterr().err
    assert _both([*wide, "--allow-extrapolation"]) == 0
    assert "focalnav: warning:" in capsys.readouterr().err


def _untimed(text: str) -> str:
    """The output with its timings (which differ between runs) blanked."""
    import re

    return re.sub(r'\d+\.\d+ ms|"time_ms": [\d.]+|,[\d.]+$', "T", text, flags=re.M)


def _by(norm: bool, vdisp: bool, second: str = "v-disparity") -> str | None:
    """Which detector flagged a sub-region, written out here (not the library's helper)."""
    return {(True, True): "both", (True, False): "match-norm", (False, True): second}.get((norm, vdisp))


def test_fuse_flags_are_the_fused_detectors(pairs: list[Path], fitted: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """--fuse: per sub-region flags, their source and the decision as FusedDetector.step_both in
    the library on the same pairs; --fuse none: the same output as no --fuse (timings aside)."""
    import shutil

    from focalnav.cli.stereo import FUSE
    from focalnav.systems.stereo import SUBREGIONS, StereoMapping
    from focalnav.systems.stereo.baselines import VDisparityConfig
    from focalnav.systems.stereo.files import DEFAULT_CONFIG, load_pair, read_config
    from focalnav.systems.stereo.fused import FUSE_VDISP, HALF_VDISP, FusedDetector

    assert FUSE == ("none", *FUSE_VDISP)
    from focalnav.systems.stereo.files import _fuse_config
    from focalnav.systems.stereo.plane_cue import PLANE_FILL

    assert _fuse_config("plane-fill", DEFAULT_CONFIG) is PLANE_FILL  # the same path as plane's below
    mapping = StereoMapping.load(fitted)
    ld, rd = tmp_path / "L", tmp_path / "R"
    ld.mkdir()
    rd.mkdir()
    frames = [2, 0, 2]  # obstacle, clear, obstacle
    for k, src in enumerate(frames):
        shutil.copy(pairs[2 * src], ld / f"{k:06d}.png")
        shutil.copy(pairs[2 * src + 1], rd / f"{k:06d}.png")
    loaded = [load_pair(pairs[2 * s], pairs[2 * s + 1]) for s in frames]
    shape = loaded[0][0].shape
    capsys.readouterr()
    from focalnav.systems.stereo.plane_cue import PLANE_CUE

    for fuse, vdisp in (("vdisp", VDisparityConfig()), ("vdisp-half", HALF_VDISP), ("plane", PLANE_CUE)):
        second = "road-plane" if fuse == "plane" else "v-disparity"
        lib = FusedDetector(mapping, mapping.roi, shape, DEFAULT_CONFIG, vdisp=vdisp)
        want = [lib.step_both(a, b) for a, b in loaded]
        # one pair: a fresh detector, as the first frame of the sequence; T = 0.6 leaves the front
        # (match-norm 0.68 here) to v-disparity alone
        sources = set()
        for t in (None, 0.6):
            cfg = DEFAULT_CONFIG if t is None else read_config(None, threshold=t)
            w = FusedDetector(mapping, mapping.roi, shape, cfg, vdisp=vdisp).step_both(*loaded[0])
            extra = [] if t is None else ["--threshold", str(t)]
            assert _both(["detect", str(pairs[4]), str(pairs[5]), "--mapping", str(fitted), "--fuse", fuse,
                          "--json", *extra]) == 0
            got = json.loads(capsys.readouterr().out)
            by = [_by(a, b, second) for a, b in zip(w.norm.obstacle, w.vdisp.obstacle, strict=True)]
            assert got["fuse"] == fuse and got["decision"] == w.detection.decision
            assert [got["obstacle"][n] for n in SUBREGIONS] == w.detection.obstacle.tolist()
            assert [got["flagged_by"][n] for n in SUBREGIONS] == by
            assert [got["r"][n] for n in SUBREGIONS] == pytest.approx(w.norm.r, abs=1e-6)
            assert [got["vdisp_fraction"][n] for n in SUBREGIONS] == pytest.approx(1 - w.vdisp.r, abs=1e-6)
            sources.update(by)
        assert {"both", second, None} <= sources or (fuse == "plane" and None in sources)
        # the sequence: one detector stepped over the frames
        csv, plot = tmp_path / f"{fuse}.csv", tmp_path / f"{fuse}.png"
        assert _both(["detect", "--left-dir", str(ld), "--right-dir", str(rd), "--mapping", str(fitted),
                      "--fuse", fuse, "--json", "--csv", str(csv), "--plot", str(plot)]) == 0
        assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        rows = csv.read_text().splitlines()
        head = rows[0].split(",")
        for rec, row, w in zip(recs, rows[1:], want, strict=True):
            by = [_by(a, b, second) for a, b in zip(w.norm.obstacle, w.vdisp.obstacle, strict=True)]
            assert [rec["flagged_by"][n] for n in SUBREGIONS] == by
            assert [rec["obstacle"][n] for n in SUBREGIONS] == w.detection.obstacle.tolist()
            assert rec["decision"] == w.detection.decision
            cells = dict(zip(head, row.split(","), strict=True))
            assert [cells[f"by_{n}"] or None for n in SUBREGIONS] == by
        assert recs[0]["decision"] == "stop" and recs[1]["decision"] == "go"
    # --fuse none is the default, byte for byte but for the timings
    seq = ["detect", "--left-dir", str(ld), "--right-dir", str(rd), "--mapping", str(fitted)]
    one = ["detect", str(pairs[4]), str(pairs[5]), "--mapping", str(fitted)]
    for argv in (one, [*one, "--json"], seq, [*seq, "--json"]):
        assert _both(argv) == 0
        plain = capsys.readouterr().out
        assert _both([*argv, "--fuse", "none"]) == 0
        assert _untimed(capsys.readouterr().out) == _untimed(plain) and "flagged_by" not in plain
    # refused, one line each, before anything is written
    m = str(fitted)
    for argv, needle in (([*one, "--fuse", "vdisp", "--score", "match"], "match-norm score only"),
                         ([*seq, "--fuse", "vdisp-half", "--score", "nprod"], "match-norm score only"),
                         ([*one, "--fuse", "vdisp", "--debug", str(tmp_path / "d")], "--debug"),
                         ([*one, "--fuse", "sgbm"], "--fuse 'sgbm' is not one of none, vdisp, vdisp-half, plane"),
                         (["detect", "--left-dir", str(ld), "--mapping", m, "--fuse", "vdisp"], "--right-dir")):
        assert _both(argv) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("focalnav: error:") and needle in lines[0], lines
    assert not (tmp_path / "d").exists()
