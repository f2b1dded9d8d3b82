"""Every command x every bad-input class (issue 19): exit 2, exactly one ``focalnav: error:``
line naming the file or option, no new file left behind, every existing file unchanged (hashes
of the whole working folder before and after).

Each row is ``(id, argv template, words the error line must contain)``; ``{name}`` in a template
is a path inside the test's folder, made by the ``world`` fixture. Rows reproduce the examples of
issue 19 first, then repeat the same classes (oversized or foreign images, crafted headers, bad
encodings, existing targets, links, ranges) for every other command.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from focalnav.cli.main import main

_spec = importlib.util.spec_from_file_location("hostile_files", Path(__file__).parents[1] / "hostile_files.py")
hostile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hostile)

DATA = Path(__file__).parents[2] / "src" / "focalnav" / "data"


def _png(path: Path, seed: int, shape: tuple[int, int] = (64, 80)) -> Path:
    from PIL import Image

    Image.fromarray(np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)).save(path)
    return path


def _vofail_model(path: Path, *, patch_shape: object, weight: float) -> Path:
    header = {"format": "focalnav-vofail-cnn-1", "config": {}, "patch_shape": patch_shape,
              "train_loss": [], "val_accuracy": []}
    np.savez(path, __header__=np.frombuffer(json.dumps(header).encode(), np.uint8),
             **{"w:conv.weight": np.full((2, 1, 3, 3), weight, np.float32)})
    return path


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder every row runs in: good inputs, hostile inputs and existing user files."""
    root = tmp_path_factory.mktemp("matrix")
    _png(root / "a.png", 1)
    _png(root / "b.png", 2)
    _png(root / "small.png", 3, (4, 4))
    hostile.png_header_only(root / "bomb.png")
    hostile.npy_huge_header(root / "huge.npy")
    hostile.npy_object(root / "obj.npy")
    hostile.gif_named(root / "gif.png")
    hostile.tiff_named(root / "tiff.jpg")
    hostile.not_utf8(root / "imu.csv")
    hostile.not_utf8(root / "latin.tum", "# t x y z qx qy qz qw\n0 0 0 0 0 0 0 1\n")
    hostile.not_utf8(root / "config.toml", "threshold = 0.5\n")
    (root / "ref.tum").write_text("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n")
    # existing user files that no command may touch
    (root / "t.tum").write_text("user's trajectory\n")
    (root / "x.mcap").write_bytes(b"user's mcap")
    (root / "f.egomotion.npy").write_bytes(b"user's egomotion")
    (root / "cal.json.tmp").write_text("user's temp file\n")
    for folder in ("o", "d", "r"):
        (root / folder).mkdir()
    (root / "o" / "user.png").write_bytes(b"user's frame")
    (root / "d" / "remapped.png").write_bytes(b"user's debug image")
    (root / "r" / "report.html").write_text("user's report")
    (root / "r" / "log.txt").write_text("user's log")
    (root / "victim.txt").write_text("precious")
    (root / "link.npy").symlink_to(root / "victim.txt")
    # episode, run folder, calibration, stereo mapping and points
    from focalnav.world.episode import Episode, save_episode

    rng = np.random.default_rng(5)
    q = rng.normal(size=(10, 4))
    save_episode(root / "ep.npz", Episode(timestamps=np.arange(10) * 0.1, positions_xyz=rng.normal(size=(10, 3)),
                                          quat_wxyz=q / np.linalg.norm(q, axis=1, keepdims=True)))
    run_dir = root / "run"
    run_dir.mkdir()
    from focalnav.experiments.store import ResultStore

    ResultStore.create(run_dir / "results.sqlite").close()
    shutil.copy(DATA / "laser_table1.csv", root / "table.csv")
    big = "\n".join(["position_px,distance_m"] + [f"{i * 0.1:.1f},{0.06 + i * 1e-3:.4f}" for i in range(2000)])
    (root / "table2000.csv").write_text(big + "\n")
    old = os.getcwd()
    os.chdir(root)
    try:
        assert main(["laser", "calibrate", "table.csv", "--out", "cal.json"]) == 0
        assert main(["stereo", "fit", "--points", str(DATA / "stereo" / "table1.csv"), "--out", "map.json"]) == 0
    finally:
        os.chdir(old)
    (root / "points-col.csv").write_text("u_left,v_left,u_right,v_right,bogus\n1,2,3,4,5\n")
    (root / "points-same.csv").write_text("u_left,v_left,u_right,v_right\n" + "10,20,12,20\n" * 30)
    (root / "points-huge.csv").write_text("u_left,v_left,u_right,v_right\n"
                                          + "".join(f"{i}e300,{i},{i + 1},{i}\n" for i in range(1, 12)))
    mapping = json.loads((root / "map.json").read_text())
    mapping["surprise"] = 1
    (root / "map-unknown.json").write_text(json.dumps(mapping))
    _vofail_model(root / "nan-model.npz", patch_shape=[16, 16], weight=float("nan"))
    _vofail_model(root / "zero-patch.npz", patch_shape=[0, 16], weight=0.0)
    _vofail_model(root / "neg-patch.npz", patch_shape=[-4, 16], weight=0.0)
    (root / "kernel.txt").write_text("garbage kernel\n")
    hostile.not_utf8(root / "latin.json", '{"format": "x",\n')
    return root


IMAGE_COMMANDS = {
    "ppa-run": ["ppa", "run", "edges", "{img}", "--out", "new-ppa"],
    "proximity-features": ["proximity", "features", "a.png", "{img}", "--out", "new-feats.npy"],
    "odometry-run": ["odometry", "run", "a.png", "{img}", "--out", "new.tum", "--height-m", "1"],
    "laser-range": ["laser", "range", "{img}", "--calibration", "cal.json"],
    "stereo-fit": ["stereo", "fit", "{img}", "b.png", "--roi", "0,0,40,40", "--out", "new-map.json"],
    "stereo-detect": ["stereo", "detect", "{img}", "b.png", "--mapping", "map.json", "--roi", "0,0,40,40"],
    "vofail-predict": ["vofail", "predict", "{img}", "--model", "nan-model.npz"],
    # commands added while issue 19 was open
    "ppa-export": ["ppa", "export", "edges", "{img}", "--out", "new-kernel.txt"],
    "laser-calibrate-frames": ["laser", "calibrate-frames", "{img}", "a.png", "--distances", "0.5,1",
                               "--out", "new-lf"],
    "laser-detect": ["laser", "detect", "{img}"],
    "stereo-calibrate-threshold": ["stereo", "calibrate-threshold", "{img}", "b.png", "--mapping", "map.json",
                                   "--roi", "0,0,40,40", "--out", "new-th.json"],
}
BAD_IMAGES = {"png-header-20000": "bomb.png", "npy-header-7TiB": "huge.npy", "npy-object": "obj.npy",
              "gif-as-png": "gif.png", "tiff-as-jpg": "tiff.jpg"}

ROWS: list[tuple[str, list[str], tuple[str, ...]]] = [
    # 1. silent overwrites
    ("odometry-out-exists", ["odometry", "run", "a.png", "b.png", "--out", "t.tum", "--height-m", "1"],
     ("t.tum", "already exists", "--overwrite")),
    ("export-tum-exists", ["export", "ep.npz", "--tum", "t.tum"], ("t.tum", "already exists")),
    ("export-mcap-exists", ["export", "ep.npz", "--mcap", "x.mcap"], ("x.mcap", "already exists")),
    ("export-run-mcap-exists", ["export", "run", "--mcap", "x.mcap"], ("x.mcap", "already exists")),
    ("export-same-target-twice", ["export", "ep.npz", "--tum", "x.txt", "--kitti", "x.txt"],
     ("x.txt", "named twice")),
    ("export-second-exists", ["export", "ep.npz", "--kitti", "new.kitti", "--tum", "t.tum"],
     ("t.tum", "already exists")),
    ("world-render-folder", ["world", "render", "proximity-test-room-v1", "--frames", "1", "--out", "o"],
     ("o", "not empty")),
    ("proximity-egomotion-exists", ["proximity", "features", "a.png", "b.png", "--out", "f.npy"],
     ("f.egomotion.npy", "already exists")),
    ("proximity-out-symlink", ["proximity", "features", "a.png", "b.png", "--out", "link.npy"],
     ("link.npy", "symbolic link")),
    ("vofail-out-folder", ["vofail", "predict", "a.png", "--model", "nan-model.npz", "--out", "o"],
     ("o", "not empty")),
    ("reproduce-user-folder", ["reproduce", "--only", "proximity-approach-v2", "--out", "r", "-q"],
     ("r", "not empty")),
    ("ppa-run-folder", ["ppa", "run", "edges", "a.png", "--out", "o"], ("o", "not empty")),
    # 2. tracebacks -> one line (encodings; the images are the IMAGE_COMMANDS rows)
    ("eval-traj-latin1", ["eval", "traj", "--ref", "latin.tum", "--est", "ref.tum"], ("latin.tum", "UTF-8", "line 3")),
    ("odometry-imu-latin1", ["odometry", "run", "a.png", "b.png", "--out", "new.tum", "--height-m", "1",
                             "--imu", "imu.csv"], ("imu.csv", "text")),
    ("stereo-config-latin1", ["stereo", "fit", "--points", str(DATA / "stereo" / "table1.csv"),
                              "--out", "new-map.json", "--config", "config.toml"], ("config.toml", "UTF-8")),
    ("vofail-zero-patch", ["vofail", "predict", "a.png", "--model", "zero-patch.npz"], ("zero-patch.npz", "patch_shape")),
    ("vofail-negative-patch", ["vofail", "predict", "a.png", "--model", "neg-patch.npz"], ("neg-patch.npz", "patch_shape")),
    # 3. half-written outputs
    ("ppa-run-fails-on-second", ["ppa", "run", "erosion-steps", "a.png", "b.png", "small.png", "--out", "new-ppa"],
     ("small",)),
    # 4. ranges
    *[(f"odometry-fov-{v}", ["odometry", "run", "a.png", "b.png", "--out", "new.tum", "--height-m", "1",
                             f"--fov-deg={v}"], ("--fov-deg",)) for v in ("0", "-50", "180", "360", "nan")],
    ("odometry-fps-tiny", ["odometry", "run", "a.png", "b.png", "--out", "new.tum", "--height-m", "1",
                           "--fps", "1e-300"], ("--fps",)),
    ("odometry-fps-inf", ["odometry", "run", "a.png", "b.png", "--out", "new.tum", "--height-m", "1",
                          "--fps", "inf"], ("--fps",)),
    ("odometry-height-huge", ["odometry", "run", "a.png", "b.png", "--out", "new.tum", "--height-m", "1e308"],
     ("--height-m",)),
    ("laser-distance-nan", ["laser", "distance", "nan", "--calibration", "cal.json"], ("nan",)),
    ("laser-table-2000", ["laser", "calibrate", "table2000.csv", "--out", "new-cal.json"], ("table2000.csv",)),
    ("stereo-points-unknown-column", ["stereo", "fit", "--points", "points-col.csv", "--out", "new-map.json"],
     ("points-col.csv", "bogus")),
    ("stereo-points-identical", ["stereo", "fit", "--points", "points-same.csv", "--out", "new-map.json"],
     ("points-same.csv",)),
    ("stereo-points-1e300", ["stereo", "fit", "--points", "points-huge.csv", "--out", "new-map.json"],
     ("points-huge.csv",)),
    ("stereo-mapping-unknown-key", ["stereo", "detect", "a.png", "b.png", "--mapping", "map-unknown.json",
                                    "--roi", "0,0,40,40"], ("map-unknown.json", "surprise")),
    ("vofail-nan-weights", ["vofail", "predict", "a.png", "--model", "nan-model.npz"], ("nan-model.npz", "NaN")),
    ("proximity-latency-frames", ["proximity", "latency", "--frames", "100000000"], ("--frames",)),
    ("reproduce-workers", ["reproduce", "--only", "proximity-approach-v2", "--workers", "100000",
                           "--out", "new-run", "-q"], ("--workers",)),
    ("world-render-frames", ["world", "render", "proximity-test-room-v1", "--frames", "100000",
                             "--out", "new-render"], ("frames",)),
    # the same classes for the other commands
    ("report-not-a-run", ["report", "o"], ("o",)),
    ("export-episode-huge-member", ["export", "huge-ep.npz", "--tum", "new2.tum"], ("huge-ep.npz",)),
    ("eval-traj-missing", ["eval", "traj", "--ref", "missing.tum", "--est", "ref.tum"], ("missing.tum",)),
    ("laser-calibration-latin1", ["laser", "distance", "10", "--calibration", "imu.csv"], ("imu.csv",)),
    ("stereo-detect-debug-folder", ["stereo", "detect", "a.png", "b.png", "--mapping", "map.json",
                                    "--roi", "0,0,40,40", "--debug", "d"], ("d", "not empty")),
    ("stereo-detect-fuse-score", ["stereo", "detect", "a.png", "b.png", "--mapping", "map.json", "--roi", "0,0,40,40",
                                  "--fuse", "vdisp", "--score", "match"], ("--fuse vdisp", "match-norm")),
    ("stereo-detect-fuse-unknown", ["stereo", "detect", "a.png", "b.png", "--mapping", "map.json",
                                    "--fuse", "sgbm"], ("--fuse", "sgbm")),
    ("laser-calibrate-out-exists", ["laser", "calibrate", "table.csv", "--out", "t.tum"], ("t.tum",)),
    # commands added while issue 19 was open: existing targets, bad text, bad files
    ("ppa-run-kernel-garbage", ["ppa", "run-kernel", "kernel.txt", "a.png", "--out", "new-k"], ("kernel.txt",)),
    ("ppa-export-out-exists", ["ppa", "export", "edges", "a.png", "--out", "t.tum"], ("t.tum", "already exists")),
    # without --model the shipped networks are used (the missing-file case: tests/cli/test_proximity_cli.py)
    ("proximity-estimate-missing-frame", ["proximity", "estimate", "a.png", "no-such-frame.png"],
     ("no-such-frame.png",)),
    ("proximity-estimate-huge-model", ["proximity", "estimate", "a.png", "b.png", "--model", "huge-ep.npz"],
     ("huge-ep.npz",)),
    ("proximity-estimate-latin1-model", ["proximity", "estimate", "a.png", "b.png", "--model", "latin.json"],
     ("latin.json",)),
    ("world-record-out-exists", ["world", "record", "proximity-test-room-v1", "--out", "ep.npz",
                                 "--duration", "0.1"], ("ep.npz", "already exists")),
    ("world-record-out-suffix", ["world", "record", "proximity-test-room-v1", "--out", "t.tum",
                                 "--duration", "0.1"], ("t.tum",)),
    ("stereo-threshold-out-exists", ["stereo", "calibrate-threshold", "a.png", "b.png", "--mapping", "map.json",
                                     "--roi", "0,0,40,40", "--out", "t.tum"], ("t.tum", "already exists")),
    ("stereo-map-unknown-column", ["stereo", "map", "points-col.csv", "--mapping", "map.json", "--out", "new.csv"],
     ("points-col.csv",)),
    ("export-rosbag-folder", ["export", "ep.npz", "--rosbag", "o"], ("o", "not empty")),
    ("vofail-label-latin1", ["vofail", "label", "--trajectory", "latin.tum", "--reference", "ref.tum",
                             "--images", "o", "--out", "new-label"], ("o",)),
    ("inspect-latin1", ["inspect", "latin.tum"], ("latin.tum", "UTF-8", "line 3")),
    ("inspect-huge-episode", ["inspect", "huge-ep.npz"], ("huge-ep.npz",)),
]
for command, template in IMAGE_COMMANDS.items():
    for klass, name in BAD_IMAGES.items():
        ROWS.append((f"{command}-{klass}", [a.replace("{img}", name) for a in template], (name,)))

KNOWN_GAPS: dict[str, str] = {}


_snapshot = hostile.tree_hashes


@pytest.fixture(scope="module")
def huge_episode(world: Path) -> Path:
    member = hostile.npy_huge_header(world / "huge-member.npy")
    with zipfile.ZipFile(world / "huge-ep.npz", "w") as zf:
        zf.write(member, "positions_xyz.npy")
    member.unlink()
    return world / "huge-ep.npz"


@pytest.mark.parametrize(("row_id", "argv", "words"), ROWS, ids=[r[0] for r in ROWS])
def test_bad_input_gives_one_line_and_touches_nothing(row_id: str, argv: list[str], words: tuple[str, ...],
                                                      world: Path, huge_episode: Path,
                                                      capsys: pytest.CaptureFixture[str],
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    if row_id in KNOWN_GAPS:
        pytest.xfail(KNOWN_GAPS[row_id])
    monkeypatch.chdir(world)
    before = _snapshot(world)
    capsys.readouterr()
    try:
        code = main(argv)
    finally:
        after = _snapshot(world)
        for rel in sorted(set(after) - set(before), reverse=True):  # keep later rows independent
            p = world / rel
            p.rmdir() if p.is_dir() and not p.is_symlink() else p.unlink()
    captured = capsys.readouterr()
    lines = [ln for ln in captured.err.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("focalnav: error:")]
    assert code == 2, f"exit {code}; stderr: {captured.err!r}"
    assert len(errors) == 1 and "Traceback" not in captured.err, captured.err
    for word in words:
        assert word in errors[0], f"{word!r} not in {errors[0]!r}"
    assert "allow_pickle" not in errors[0]
    assert after == before  # no new file (no temp), nothing changed


def test_user_tmp_file_beside_an_output_survives(world: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """``laser calibrate --out cal.json`` beside a user's ``cal.json.tmp``: the temp name is unique."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cal.json.tmp").write_text("user's temp file\n")
    shutil.copy(world / "table.csv", tmp_path / "table.csv")
    assert main(["laser", "calibrate", "table.csv", "--out", "cal.json"]) == 0
    assert (tmp_path / "cal.json.tmp").read_text() == "user's temp file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cal.json", "cal.json.tmp", "table.csv"]


def test_overwrite_flag_replaces(world: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same refusals pass with ``--overwrite`` (so the refusal is the policy, not a bug)."""
    monkeypatch.chdir(tmp_path)
    shutil.copy(world / "ep.npz", tmp_path / "ep.npz")
    (tmp_path / "t.tum").write_text("old\n")
    assert main(["export", "ep.npz", "--tum", "t.tum"]) == 2
    assert main(["export", "ep.npz", "--tum", "t.tum", "--overwrite"]) == 0
    assert (tmp_path / "t.tum").read_text().startswith("# timestamp")


def _sigterm_script(out: Path) -> str:
    return ("import sys, time\n"
            "from focalnav.cli.main import main\n"
            "from focalnav.experiments import registry\n"
            "from focalnav.experiments.registry import Experiment, Metric, Trial\n"
            "def trials(profile):\n    return [Trial(f't{i}', {}, i) for i in range(50)]\n"
            "def run_trial(trial):\n"
            "    print('trial', trial.key, file=sys.stderr, flush=True)\n"
            "    time.sleep(0.2)\n    return [Metric('x', 1.0, 'm')]\n"
            "registry.register(Experiment(id='slow-test-v1', title='slow', summary='s', paper=None,"
            " departures=(), trials=trials, run_trial=run_trial))\n"
            f"sys.exit(main(['reproduce', '--only', 'slow-test-v1', '--out', {str(out)!r}]))\n")


@pytest.mark.skipif(sys.platform == "win32", reason="SIGTERM is a POSIX signal")
def test_sigterm_is_handled_like_ctrl_c(tmp_path: Path) -> None:
    import signal

    from focalnav.experiments.store import ResultStore

    out = tmp_path / "run"
    with subprocess.Popen([sys.executable, "-c", _sigterm_script(out)], stderr=subprocess.PIPE,
                          text=True) as proc:
        assert proc.stderr is not None
        for line in proc.stderr:
            if line.startswith("trial t2"):
                break
        proc.send_signal(signal.SIGTERM)
        rest = proc.stderr.read()
        assert proc.wait(timeout=30) == 143
    assert "focalnav: terminated; finished trials are kept in" in rest
    assert "--resume" in rest
    with ResultStore.open(out / "results.sqlite") as store:
        assert store.runs()[-1].status == "interrupted"
        assert 1 <= len(store.finished_trial_keys("slow-test-v1")) < 50
