from __future__ import annotations

import json
import subprocess
import sys
import types
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.cli.main import main
from focalnav.core.errors import FocalnavError, InputError
from focalnav.experiments.registry import Experiment

# -- a fake focalnav.ppa.kernels with the real module's contract ---------------------------------


@dataclass(frozen=True)
class FakeSpec:
    name: str
    summary: str
    n_frames: int

    def parameters(self) -> list[tuple[str, object, str]]:
        return [("threshold", 40.0, "edge threshold (LSB)")]


@dataclass(frozen=True)
class FakeConfig:
    threshold: float = 40.0
    clock_hz: float = 10e6


@dataclass(frozen=True)
class FakeCounts:
    analog: int
    digital: int

    def to_dict(self) -> dict[str, int]:
        return {"analog": self.analog, "digital": self.digital,
                "total": self.analog + self.digital}


@dataclass(frozen=True)
class FakeResult:
    outputs: Mapping[str, np.ndarray]
    counts: FakeCounts
    chip_time_s: float
    config: FakeConfig = field(default_factory=FakeConfig)


SPECS = (FakeSpec("edges", "binary edge image", 1), FakeSpec("diff", "frame difference", 2))


def fake_run_kernel(name: str, frames: Sequence[np.ndarray], *,
                    params: Mapping[str, object] | None = None, noise_level: int = 0,
                    seed: int = 0) -> FakeResult:
    spec = {s.name: s for s in SPECS}.get(name)
    if spec is None:
        raise FocalnavError(f"unknown kernel {name!r}")
    if len(frames) != spec.n_frames:
        raise InputError(f"kernel {name} needs {spec.n_frames} frames, got {len(frames)}")
    unknown = sorted(set(params or {}) - {"threshold"})
    if unknown:
        raise FocalnavError(f"unknown parameter {unknown[0]!r} of kernel {name}")
    threshold = float((params or {}).get("threshold", 40.0))
    for f in frames:
        assert f.dtype == np.float32 and f.ndim == 2
    if spec.n_frames == 1:
        out = {"edges": frames[0] > threshold}
    else:
        out = {"diff": frames[1] - frames[0], "moved": np.abs(frames[1] - frames[0]) > threshold}
    return FakeResult(out, FakeCounts(10 + noise_level, 5 + seed), 1.5e-6,
                      FakeConfig(threshold=threshold))


@pytest.fixture
def fake_kernels(monkeypatch: pytest.MonkeyPatch) -> types.ModuleType:
    mod = types.ModuleType("focalnav.ppa.kernels")
    mod.list_kernels = lambda: SPECS  # type: ignore[attr-defined]
    mod.run_kernel = fake_run_kernel  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "focalnav.ppa.kernels", mod)
    return mod


@pytest.fixture
def images(tmp_path: Path) -> list[Path]:
    rng = np.random.default_rng(3)
    paths = []
    for name in ("a", "b", "c"):
        path = tmp_path / "in" / f"{name}.png"
        path.parent.mkdir(exist_ok=True)
        Image.fromarray(rng.integers(0, 256, (8, 10), dtype=np.uint8)).save(path)
        paths.append(path)
    return paths


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("focalnav: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], err
    return lines[0]


# -- list / reproduce / report ------------------------------------------------------------------


def test_list(register_fake: Callable[..., Experiment], capsys: pytest.CaptureFixture[str]) -> None:
    register_fake()
    assert main(["list"]) == 0
    lines = [line.split(None, 1) for line in capsys.readouterr().out.splitlines()]
    assert ["fake-exp-v1", "Fake experiment fake-exp-v1"] in lines
    ids = [line[0] for line in lines]
    assert ids == sorted(ids)


def test_reproduce_and_report(tmp_path: Path, register_fake: Callable[..., Experiment],
                              capsys: pytest.CaptureFixture[str]) -> None:
    register_fake()
    out = tmp_path / "run"
    assert main(["reproduce", "--quick", "--only", "fake-exp-v1", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "[1/1 fake-exp-v1] trial 3/3 ok t2" in captured.err
    assert "report:" in captured.out
    for name in ("results.sqlite", "report.html", "log.txt", "figures/fake-exp-v1/double.png"):
        assert (out / name).is_file(), name
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "report.html").is_file()


def test_reproduce_quiet_and_failed_trial_exit_1(tmp_path: Path,
                                                 register_fake: Callable[..., Experiment],
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    register_fake(fail=("t0",))
    assert main(["reproduce", "-q", "--only", "fake-exp-v1", "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    assert "trial" not in err.split("failed:")[0]  # no progress lines
    assert "failed: fake-exp-v1/t0: ValueError: boom in t0" in err


def test_reproduce_unknown_experiment(tmp_path: Path, register_fake: Callable[..., Experiment],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    register_fake()
    assert main(["reproduce", "--only", "nope-v9", "--out", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "unknown experiment 'nope-v9'", "fake-exp-v1")


def test_reproduce_refuses_existing_run(tmp_path: Path, register_fake: Callable[..., Experiment],
                                        capsys: pytest.CaptureFixture[str]) -> None:
    register_fake()
    args = ["reproduce", "-q", "--only", "fake-exp-v1", "--out", str(tmp_path / "r")]
    assert main(args) == 0
    capsys.readouterr()
    assert main(args) == 2
    _one_line_error(capsys, "already holds results")


def test_reproduce_default_out_dir(tmp_path: Path, register_fake: Callable[..., Experiment],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    register_fake()
    monkeypatch.chdir(tmp_path)
    assert main(["reproduce", "-q", "--only", "fake-exp-v1"]) == 0
    [run] = list((tmp_path / "runs").iterdir())
    assert (run / "results.sqlite").is_file() and run.name.endswith("Z")


def test_reproduce_interrupted(tmp_path: Path, register_fake: Callable[..., Experiment],
                               capsys: pytest.CaptureFixture[str]) -> None:
    register_fake(interrupt="t1")
    assert main(["reproduce", "-q", "--only", "fake-exp-v1", "--out", str(tmp_path / "r")]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_reproduce_resume(tmp_path: Path, register_fake: Callable[..., Experiment],
                          fake_factory: Callable[..., Experiment], capsys: pytest.CaptureFixture[str],
                          monkeypatch: pytest.MonkeyPatch) -> None:
    from focalnav.core.cache import CACHE_ENV
    from focalnav.experiments import registry

    register_fake(interrupt="t1")
    run = tmp_path / "r"
    assert main(["reproduce", "-q", "--only", "fake-exp-v1", "--out", str(run)]) == 130
    assert f"--resume {run}" in capsys.readouterr().err
    registry.unregister("fake-exp-v1")
    registry.register(fake_factory())
    monkeypatch.setenv(CACHE_ENV, "")  # restored after the test; --cache sets it
    assert main(["reproduce", "-q", "--resume", str(run), "--cache", str(tmp_path / "cache")]) == 0
    out = capsys.readouterr().out
    assert "2 trials of 1 experiments" in out and "(1 already stored)" in out
    import os

    assert os.environ[CACHE_ENV] == str((tmp_path / "cache").resolve())
    assert main(["reproduce", "-q", "--resume", str(tmp_path / "nothing")]) == 2
    _one_line_error(capsys, "nothing to resume")
    assert main(["reproduce", "-q", "--full", "--resume", str(run)]) == 2
    _one_line_error(capsys, "cannot resume it as 'full'")
    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--out", str(tmp_path / "x"), "--resume", str(run)])
    assert info.value.code == 2


def test_report_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path)]) == 2
    _one_line_error(capsys, "not a run folder")
    (tmp_path / "results.sqlite").write_bytes(b"\x00garbage" * 64)
    assert main(["report", str(tmp_path)]) == 2
    _one_line_error(capsys, "results.sqlite", "not a focalnav results store")


@pytest.mark.parametrize(("argv", "words"), [
    (["reproduce", "--quick", "--full"], ["reproduce: argument --full: not allowed with argument --quick",
                                          "'focalnav reproduce --help'"]),
    (["reproduce", "--no-such-option"], ["unrecognized arguments: --no-such-option", "'focalnav --help'"]),
    (["stereo", "detect", "l.png", "r.png", "--mapping", "m.json", "--score", "bogus"],
     ["stereo detect: argument --score: invalid choice: 'bogus'", "'focalnav stereo detect --help'"]),
    (["ppa", "run"], ["ppa run: the following arguments are required: KERNEL", "'focalnav ppa run --help'"]),
    ([], ["the following arguments are required: COMMAND"]),
])
def test_usage_error_is_one_line_and_exits_2(argv: list[str], words: list[str],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """A usage error (argparse's) is one ``focalnav: error:`` line naming the command and where
    its help is, like every other error; no usage block."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("focalnav: error: "), err
    for word in words:
        assert word in err[0], (word, err[0])


# -- ppa kernels / ppa run ----------------------------------------------------------------------


def test_ppa_kernels(fake_kernels: types.ModuleType, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ppa", "kernels"]) == 0
    out = capsys.readouterr().out
    assert "edges (1 frame): binary edge image" in out
    assert "diff (2 frames)" in out
    assert "--param threshold=VALUE  (default 40.0)  edge threshold (LSB)" in out


def test_ppa_run_one_frame(tmp_path: Path, fake_kernels: types.ModuleType, images: list[Path],
                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    args = ["ppa", "run", "edges", *map(str, images), "--out", str(out), "--noise", "2",
            "--seed", "4", "--param", "threshold=100"]
    assert main(args) == 0
    assert sorted(p.name for p in out.iterdir()) == ["a.npz", "b.npz", "c.npz", "summary.json"]
    with np.load(out / "b.npz", allow_pickle=False) as data:
        expected = np.asarray(Image.open(images[1]), dtype=np.float32) > 100
        np.testing.assert_array_equal(data["edges"], expected)
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["kernel"], summary["noise_level"], summary["seed"]) == ("edges", 2, 4)
    assert summary["params"] == {"threshold": "100"}
    assert summary["config"] == {"threshold": 100.0, "clock_hz": 10e6}
    first = summary["inputs"][0]
    assert first["inputs"] == [str(images[0])] and first["output"] == "a.npz"
    assert first["counts"] == {"analog": 12, "digital": 9, "total": 21}
    assert first["chip_time_s"] == 1.5e-6
    assert str(out / "summary.json") in capsys.readouterr().out


def test_ppa_run_two_frames_pairs(tmp_path: Path, fake_kernels: types.ModuleType,
                                  images: list[Path]) -> None:
    out = tmp_path / "out"
    assert main(["ppa", "run", "diff", *map(str, images), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["b.npz", "c.npz", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert [e["inputs"] for e in summary["inputs"]] == [[str(images[0]), str(images[1])],
                                                         [str(images[1]), str(images[2])]]
    with np.load(out / "c.npz", allow_pickle=False) as data:
        a, b = (np.asarray(Image.open(p), dtype=np.float32) for p in images[1:])
        np.testing.assert_array_equal(data["diff"], b - a)


def test_ppa_run_missing_image_writes_nothing(tmp_path: Path, fake_kernels: types.ModuleType,
                                              images: list[Path],
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    missing = tmp_path / "in" / "missing.png"
    assert main(["ppa", "run", "edges", str(images[0]), str(missing), "--out", str(out)]) == 2
    _one_line_error(capsys, str(missing), "no such file")
    assert not out.exists()


def test_ppa_run_corrupt_image(tmp_path: Path, fake_kernels: types.ModuleType,
                               images: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "in" / "bad.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not a jpeg")
    assert main(["ppa", "run", "edges", str(images[0]), str(bad), "--out",
                 str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "bad.jpg", "corrupt")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("param", ["threshold", "=3", "two words=1", ""])
def test_ppa_run_malformed_param(tmp_path: Path, fake_kernels: types.ModuleType,
                                 images: list[Path], capsys: pytest.CaptureFixture[str],
                                 param: str) -> None:
    assert main(["ppa", "run", "edges", str(images[0]), "--param", param, "--out",
                 str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "malformed --param", "NAME=VALUE")


def test_ppa_run_repeated_param(tmp_path: Path, fake_kernels: types.ModuleType,
                                images: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ppa", "run", "edges", str(images[0]), "--param", "threshold=1",
                 "--param", "threshold=2", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "more than once")


def test_ppa_run_kernel_errors(tmp_path: Path, fake_kernels: types.ModuleType,
                               images: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ppa", "run", "nope", str(images[0]), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "unknown kernel 'nope'", "edges")
    assert main(["ppa", "run", "edges", str(images[0]), "--param", "speed=3",
                 "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "unknown parameter 'speed'")
    assert not (tmp_path / "o").exists()  # nothing written when the first input fails
    assert main(["ppa", "run", "diff", str(images[0]), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "needs at least 2 images")


def test_ppa_run_refuses_to_overwrite(tmp_path: Path, fake_kernels: types.ModuleType,
                                      images: list[Path],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["ppa", "run", "edges", str(images[0]), "--out", str(out)]) == 0
    before = (out / "a.npz").read_bytes()
    capsys.readouterr()
    assert main(["ppa", "run", "edges", str(images[0]), "--out", str(out)]) == 2
    _one_line_error(capsys, "folder is not empty", "--overwrite")
    assert (out / "a.npz").read_bytes() == before


def test_ppa_run_same_stem_twice(tmp_path: Path, fake_kernels: types.ModuleType,
                                 images: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "other" / "a.png"
    other.parent.mkdir()
    other.write_bytes(images[0].read_bytes())
    assert main(["ppa", "run", "edges", str(images[0]), str(other), "--out",
                 str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "a.npz")


def test_ppa_run_unwritable_out(tmp_path: Path, fake_kernels: types.ModuleType,
                                images: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["ppa", "run", "edges", str(images[0]), "--out", str(blocker / "sub")]) == 2
    _one_line_error(capsys)


def test_python_dash_m(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "focalnav", "--version"], capture_output=True,
                          text=True, check=False, cwd=tmp_path)
    assert done.returncode == 0 and done.stdout.startswith("focalnav ")
    done = subprocess.run([sys.executable, "-m", "focalnav", "report", str(tmp_path)],
                          capture_output=True, text=True, check=False, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("focalnav: error: ") and len(done.stderr.splitlines()) == 1


def test_ppa_run_real_kernels(tmp_path: Path, images: list[Path],
                              capsys: pytest.CaptureFixture[str]) -> None:
    """The real focalnav.ppa.kernels behind the CLI (no fake)."""
    kernels = pytest.importorskip("focalnav.ppa.kernels")
    names = {spec.name: spec for spec in kernels.list_kernels()}
    assert main(["ppa", "kernels"]) == 0
    listing = capsys.readouterr().out
    for name in names:
        assert name in listing
    # the 8 x 10 test images are smaller than egomotion's default evaluation margin
    extra = {"egomotion": ["--param", "margin=2", "--param", "max_shift_x=2", "--param", "max_shift_y=1"]}
    for name, spec in names.items():
        out = tmp_path / name
        assert main(["ppa", "run", name, *map(str, images), "--out", str(out), *extra.get(name, [])]) == 0, name
        summary = json.loads((out / "summary.json").read_text())
        assert len(summary["inputs"]) == len(images) - spec.n_frames + 1
        assert summary["inputs"][0]["counts"]["total"] > 0
        assert summary["inputs"][0]["chip_time_s"] > 0
    assert main(["ppa", "run", "edges", str(images[0]), "--param", "bogus=1",
                 "--out", str(tmp_path / "x")]) == 2
    _one_line_error(capsys, "bogus")
