"""``focalnav vofail predict`` through ``focalnav.cli.main.main``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.cli.main import main


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, tiny_vofail_cnn) -> dict[str, Path]:
    """The tiny trained model, a 48 x 108 RGB PNG textured in columns 0-47 and flat beyond, and its
    mirror image as a grey .npy."""
    model = tiny_vofail_cnn
    d = tmp_path_factory.mktemp("vofail-cli")
    grey = np.full((48, 108), 200.0)
    grey[:, :48] = 128 + np.random.default_rng(3).normal(0, 40, (48, 48))
    grey = np.clip(grey, 0, 255).astype(np.uint8)
    Image.fromarray(np.dstack([grey] * 3)).save(d / "half.png")
    np.save(d / "mirror.npy", grey[:, ::-1].copy())
    return {"model": model.save(d / "model.npz"), "png": d / "half.png", "npy": d / "mirror.npy", "dir": d}


def test_predict_json_and_table(files, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["vofail", "predict", str(files["png"]), str(files["npy"]), "--model", str(files["model"])]
    assert main([*argv, "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["images"]
    assert [g["image"] for g in got] == [str(files["png"]), str(files["npy"])]
    for rec, textured_left in zip(got, (True, False), strict=True):
        assert (rec["height_px"], rec["width_px"]) == (48, 108) and rec["grid_hw"] == [6, 5]
        assert rec["patch_hw"] == rec["footprint_hw"] == rec["stride_hw"] == [8, 24] and rec["overlay"] is None
        boxes = np.array([[p["row0"], p["col0"], p["row1"], p["col1"]] for p in rec["patches"]])
        assert len(boxes) == 30 and rec["n_good"] + rec["n_poor"] == 30
        cover = np.zeros((48, 108), int)
        for r0, c0, r1, c1 in boxes:
            cover[r0:r1, c0:c1] += 1
        assert cover.min() == 1 and sorted(set(boxes[:, 1])) == [0, 24, 48, 72, 84]  # last flush right
        textured = boxes[:, 3] <= 48 if textured_left else boxes[:, 1] >= 60
        flat = boxes[:, 1] >= 48 if textured_left else boxes[:, 3] <= 60
        p = np.array([q["p_good"] for q in rec["patches"]])
        assert p[textured].min() > 0.8 and p[flat].max() < 0.2
        assert all(q["label"] == ("good" if q["p_good"] >= 0.5 else "poor") for q in rec["patches"])
    assert got[0]["n_good"] == 12
    assert main([*argv, "--stride", "4,12", "--threshold", "0.9", "--json"]) == 0
    dense = json.loads(capsys.readouterr().out)["images"][0]
    assert dense["stride_hw"] == [4, 12] and dense["grid_hw"] == [11, 8] and dense["threshold"] == 0.9
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{files['png']}: 48 x 108 px, 30 patches of 8 x 24 px, stride 8 x 24: 12 good, 18 poor (p_good >= 0.5)"
    assert out[1].split() == ["rows", "0-23", "24-47", "48-71", "72-95", "84-107"]
    row = out[2].split()
    assert row[0] == "0-7" and float(row[1]) > 0.8 and float(row[5]) < 0.2 and len(out) == 2 * 8


def test_grid_writes_overlays(files, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    out = tmp_path / "over"
    argv = ["vofail", "predict", str(files["png"]), str(files["npy"]), "--model", str(files["model"])]
    assert main([*argv, "--grid", "--out", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["images"]
    assert [g["overlay"] for g in got] == [str(out / "half-vofail.png"), str(out / "mirror-vofail.png")]
    for name, good_left in (("half", True), ("mirror", False)):
        with Image.open(out / f"{name}-vofail.png") as im:
            assert im.size == (108, 48) and im.mode == "RGB"
            a = np.asarray(im).astype(int)
        greener = (a[..., 1] > a[..., 0]).mean(axis=0)  # fraction of green-dominated pixels per column
        left, right = greener[:40].mean(), greener[76:].mean()  # wholly textured or flat patches
        assert (left > 0.9 and right < 0.1) if good_left else (left < 0.1 and right > 0.9)
    # --out alone draws too; --grid alone draws into runs/vofail-predict-<timestamp>
    assert main([*argv[:3], "--model", str(files["model"]), "--out", str(tmp_path / "o2")]) == 0
    assert "overlay: " in capsys.readouterr().out and (tmp_path / "o2" / "half-vofail.png").is_file()
    monkeypatch.chdir(tmp_path)
    assert main([*argv[:3], "--model", str(files["model"]), "--grid"]) == 0
    capsys.readouterr()
    assert len(list((tmp_path / "runs").glob("vofail-predict-*/half-vofail.png"))) == 1
    # --scale 2: footprints of 4 x 12 image px, enlarged to the model's 8 x 24
    assert main([*argv[:3], "--model", str(files["model"]), "--scale", "2", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)["images"][0]
    assert rec["footprint_hw"] == [4, 12] and rec["patch_hw"] == [8, 24] and rec["grid_hw"] == [12, 9]


@pytest.mark.parametrize("argv, message", [
    (["{missing_png}", "--model", "{model}"], "nope.png: no such file"),
    (["{junk_png}", "--model", "{model}"], "junk.png: corrupt or undecodable image"),
    (["{png}", "--model", "{missing_model}"], "model file {missing_model} does not exist"),
    (["{png}", "--model", "{junk_model}"], "model.safetensors is not an NPZ archive"),
    (["{png}", "--model", "{json_model}"], "cal.json is not an NPZ archive"),
    (["{png}", "--model", "{other_npz}"], "other.npz is corrupt or not a focalnav VO-failure CNN"),
    (["{png}", "--model", "{cut_npz}"], "cut.npz"),
    (["{png}", "--model", "{dir}"], "is a folder"),
    (["{small}", "--model", "{model}"], "small.png: image of 6 x 108 px is smaller than one patch of 8 x 24 px"),
    (["{png}", "--model", "{model}", "--scale", "0.1"], "smaller than one patch of 80 x 240 px"),
    (["{png}", "{png2}", "--model", "{model}", "--grid", "--out", "{dir}"], "would both draw half-vofail.png"),
    (["{png}", "--model", "{model}", "--scale", "-1"], "scale"),
])
def test_bad_input_is_one_line(files, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv, message) -> None:
    paths = {k: str(v) for k, v in files.items()}
    paths["missing_png"] = str(tmp_path / "nope.png")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    paths["junk_png"] = str(tmp_path / "junk.png")
    paths["missing_model"] = str(tmp_path / "none.npz")
    (tmp_path / "model.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    paths["junk_model"] = str(tmp_path / "model.safetensors")
    (tmp_path / "cal.json").write_text('{"method": "pchip"}', encoding="utf-8")
    paths["json_model"] = str(tmp_path / "cal.json")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    paths["other_npz"] = str(tmp_path / "other.npz")
    (tmp_path / "cut.npz").write_bytes(files["model"].read_bytes()[:-200])
    paths["cut_npz"] = str(tmp_path / "cut.npz")
    Image.fromarray(np.zeros((6, 108), np.uint8)).save(tmp_path / "small.png")
    paths["small"] = str(tmp_path / "small.png")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "half.png").write_bytes(files["png"].read_bytes())
    paths["png2"] = str(tmp_path / "b" / "half.png")
    paths["dir"] = str(tmp_path)
    status = main(["vofail", "predict", *(a.format(**paths) for a in argv)])
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert status == 2 and len(err) == 1 and err[0].startswith("focalnav: error: ") and cap.out == ""
    assert message.format(**paths) in err[0], err
    assert not (tmp_path / "half-vofail.png").exists()  # nothing drawn before the error


@pytest.mark.parametrize("extra", [["--stride", "0"], ["--stride", "a,b"], ["--threshold", "1.5"]])
def test_bad_options_are_usage_errors(files, capsys: pytest.CaptureFixture[str], extra) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["vofail", "predict", str(files["png"]), "--model", str(files["model"]), *extra])
    assert exc.value.code == 2 and "Traceback" not in capsys.readouterr().err


def test_without_torch_names_the_extra(files, capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ImportError
    status = main(["vofail", "predict", str(files["png"]), "--model", str(files["model"])])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "pip install 'focalnav[torch]'" in err[0], err


def test_json_prints_model_info_and_warns_on_stderr(files, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                    tiny_vofail_cnn, vofail_patches) -> None:
    from focalnav.learn.vofail_cnn import ModelInfo, summarise_patches

    x, _ = vofail_patches(160, 0)
    info = ModelInfo(label="since-restart", label_definition="good = error since restart < 1 m",
                     image_hw=(240, 320), camera={"f_px": 160.0, "pp_px": [159.5, 119.5], "height_m": 1.4,
                                                  "pitch_deg": 8.0, "baseline_m": 0.24},
                     training_courses=(1, 2), profile="quick", data_summary=summarise_patches(x))
    smoke = tiny_vofail_cnn.with_info(info).save(tmp_path / "smoke.npz")
    flat = tmp_path / "flat.npy"
    np.save(flat, np.full((48, 108), 128, np.uint8))
    like = tmp_path / "like.npy"  # 24 training patches tiled: training-like by construction
    np.save(like, np.vstack([np.hstack(list(x[i:i + 4])) for i in range(0, 24, 4)]).astype(np.uint8))
    assert main(["vofail", "predict", str(like), str(flat), "--model", str(smoke), "--json"]) == 0
    cap = capsys.readouterr()
    got = json.loads(cap.out)
    m = got["model"]
    assert m["label"] == "since-restart" and m["image_hw"] == [240, 320] and m["training_courses"] == [1, 2]
    assert m["profile"] == "quick" and m["camera"]["height_m"] == 1.4 and m["patch_hw"] == [8, 24]
    assert m["data_summary"]["n_patches"] == len(x) and "SMOKE MODEL" in m["warnings"][0]
    err = cap.err.splitlines()
    assert err[0].startswith("focalnav: warning: SMOKE MODEL")
    # the flat image's std and gradient lie far below every training patch's; the half-textured one's do not
    assert any(str(flat) in e and "std outside the training range" in e for e in err)
    assert not any(str(like) in e for e in err)
    assert got["images"][1]["warnings"] and not got["images"][0]["warnings"]
    # a model file without the record (the tiny fixture's, like a format-1 file) says so
    assert main(["vofail", "predict", str(flat), "--model", str(files["model"])]) == 0
    err = capsys.readouterr().err
    assert "does not record its training data" in err and "SMOKE" not in err


def test_float_images_in_0_1_are_refused(files, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    unit = tmp_path / "unit.npy"
    np.save(unit, np.random.default_rng(0).random((48, 108)).astype(np.float32))
    assert main(["vofail", "predict", str(unit), "--model", str(files["model"])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("focalnav: error:") and "multiply by 255" in err[0]


def test_label_writes_npz_and_json_and_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t = np.arange(120) * 0.1
    x = np.arange(120) * 0.1
    for name, xyz in (("gt", np.column_stack([x, 0 * x, 0 * x])), ("vo", np.column_stack([1.2 * x, 0 * x, 0 * x]))):
        (tmp_path / f"{name}.txt").write_text("".join(f"{a:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} 0 0 0 1\n"
                                                      for a, p in zip(t, xyz, strict=True)))
    (tmp_path / "img").mkdir()
    for a in t[::3]:
        Image.fromarray(np.full((48, 128), 100, np.uint8)).save(tmp_path / "img" / f"{a:.6f}.png")
    argv = ["vofail", "label", "--trajectory", str(tmp_path / "vo.txt"), "--reference", str(tmp_path / "gt.txt"),
            "--images", str(tmp_path / "img"), "--out", str(tmp_path / "own"), "--align", "none",
            "--restart-m", "1", "--lead-m", "1", "--window-m", "2", "--local-good-m", "0.5"]
    assert main(argv) == 0
    out = capsys.readouterr()
    assert "wrote" in out.out and "focalnav: warning:" in out.err
    summary = json.loads((tmp_path / "own.json").read_text())
    with np.load(tmp_path / "own.npz") as z:
        assert z["patches"].shape[1:] == (16, 96) and summary["patches"] == len(z["patches"])
        assert summary["since_restart"]["good"] == int(z["good_since_restart"].sum())
    assert summary["restarts"] >= 1 and summary["settings"]["lead_m"] == 1.0
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("focalnav: error:") and "own." in err[0]
    assert main([*argv, "--overwrite"]) == 0


def _tum_folder(root: Path, images: list[np.ndarray], t0: float = 1305031102.0, dt: float = 0.1) -> Path:
    """Grey images as a TUM RGB-D folder: rgb/<stamp>.png (lossless) listed in rgb.txt."""
    (root / "rgb").mkdir(parents=True)
    lines = ["# timestamp filename"]
    for k, img in enumerate(images):
        t = t0 + k * dt
        Image.fromarray(img).save(root / "rgb" / f"{t:.6f}.png")
        lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    return root


def test_predict_reads_recordings_frame_by_frame(files, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import cv2

    grey = np.asarray(Image.open(files["png"]).convert("L"))
    root = _tum_folder(tmp_path / "fr1", [grey, grey[:, ::-1].copy()])
    model = ["--model", str(files["model"])]
    assert main(["vofail", "predict", str(files["png"]), str(files["npy"]), *model, "--json"]) == 0
    want = json.loads(capsys.readouterr().out)["images"]
    assert main(["vofail", "predict", f"tum:{root}", *model, "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["images"]
    assert [Path(g["image"]).name for g in got] == ["1305031102.000000.png", "1305031102.100000.png"]
    for g, w in zip(got, want, strict=True):  # lossless frames: the very same predictions
        assert [p["p_good"] for p in g["patches"]] == [p["p_good"] for p in w["patches"]]
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (108, 48), isColor=False)
    for _ in range(3):
        writer.write(grey)
    writer.release()
    out = tmp_path / "ov"
    assert main(["vofail", "predict", f"video:{video}", *model, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"{video}#0: 48 x 108 px, 30 patches") and f"{video}#2:" in text
    assert sorted(p.name for p in out.iterdir()) == [f"clip-{k:06d}-vofail.png" for k in range(3)]


@pytest.mark.parametrize("spec, message", [
    ("euroc:{tmp}/nowhere", "no such file or folder (euroc source)"),
    ("video:", "has no path after video:"),
    ("video:{tmp}/junk.mp4", "junk.mp4"),
])
def test_predict_bad_source_is_one_line(files, tmp_path: Path, capsys: pytest.CaptureFixture[str], spec, message) -> None:
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    status = main(["vofail", "predict", spec.format(tmp=tmp_path), "--model", str(files["model"]),
                   "--out", str(tmp_path / "o")])
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert status == 2 and len(err) == 1 and err[0].startswith("focalnav: error: ") and cap.out == ""
    assert message.format(tmp=tmp_path) in err[0], err
    assert not (tmp_path / "o").exists()


def _label_run(tmp_path: Path) -> tuple[list[str], np.ndarray]:
    t = np.arange(120) * 0.1
    x = np.arange(120) * 0.1
    for name, xyz in (("gt", np.column_stack([x, 0 * x, 0 * x])), ("vo", np.column_stack([1.2 * x, 0 * x, 0 * x]))):
        (tmp_path / f"{name}.txt").write_text("".join(f"{a:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} 0 0 0 1\n"
                                                      for a, p in zip(t, xyz, strict=True)))
    argv = ["vofail", "label", "--trajectory", str(tmp_path / "vo.txt"), "--reference", str(tmp_path / "gt.txt"),
            "--align", "none", "--restart-m", "1", "--lead-m", "1", "--window-m", "2", "--local-good-m", "0.5"]
    return argv, t[::3]


def test_label_takes_a_recording_with_its_own_stamps(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv, stamps = _label_run(tmp_path)
    rng = np.random.default_rng(5)
    images = [rng.integers(0, 256, (48, 128), dtype=np.uint8) for _ in stamps]
    (tmp_path / "img").mkdir()
    for a, img in zip(stamps, images, strict=True):
        Image.fromarray(img).save(tmp_path / "img" / f"{a:.6f}.png")
    root = _tum_folder(tmp_path / "tum", images, t0=0.0, dt=0.3)
    assert main([*argv, "--images", str(tmp_path / "img"), "--out", str(tmp_path / "folder")]) == 0
    assert main([*argv, "--images", f"tum:{root}", "--out", str(tmp_path / "tum-run")]) == 0
    capsys.readouterr()
    with np.load(tmp_path / "folder.npz") as a, np.load(tmp_path / "tum-run.npz") as b:
        assert len(a["patches"]) > 5
        for key in ("patches", "stamp_s", "target_stamp_s", "good_since_restart", "good_local", "image_names"):
            np.testing.assert_array_equal(a[key], b[key])
    assert json.loads((tmp_path / "tum-run.json").read_text())["settings"]["images"] == f"tum:{root}"


@pytest.mark.parametrize("spec, message", [
    ("euroc:{tmp}/nowhere", "no such file or folder (euroc source)"),
    ("video:{tmp}/junk.mp4", "junk.mp4"),
])
def test_label_bad_source_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], spec, message) -> None:
    argv, _ = _label_run(tmp_path)
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    assert main([*argv, "--images", spec.format(tmp=tmp_path), "--out", str(tmp_path / "own")]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("focalnav: error: ") and message.format(tmp=tmp_path) in err[0], err
    assert not (tmp_path / "own.npz").exists()
