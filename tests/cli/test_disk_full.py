"""Commands on a full disk (a small tmpfs mounted for the test): exit 2 with one line naming the
cause, and no 0-byte, half-written or temporary file left behind."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from focalnav.cli.main import main


def _can_mount() -> str | None:
    if sys.platform != "linux":
        return "tmpfs mounts are Linux only"
    if os.geteuid() != 0:
        return "mounting a small tmpfs needs root"
    if shutil.which("mount") is None:
        return "no mount command"
    return None


@pytest.fixture
def full_disk(tmp_path: Path):
    """A 1 MiB tmpfs, filled but for a few KiB; yields its path, unmounts after."""
    reason = _can_mount()
    if reason:
        pytest.skip(reason)
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")
    try:
        filler = mnt / "filler"
        with open(filler, "wb", buffering=0) as fh:
            try:
                while True:
                    fh.write(b"\1" * 4096)
            except OSError:
                pass
        os.truncate(filler, filler.stat().st_size - 4096)  # one page left
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def _inputs(folder: Path) -> dict[str, Path]:
    from PIL import Image

    from focalnav.world.episode import Episode, save_episode

    rng = np.random.default_rng(0)
    a, b = folder / "a.png", folder / "b.png"
    Image.fromarray(rng.integers(0, 256, (96, 128), dtype=np.uint8)).save(a)
    Image.fromarray(rng.integers(0, 256, (96, 128), dtype=np.uint8)).save(b)
    q = rng.normal(size=(3000, 4))
    ep = save_episode(folder / "ep.npz", Episode(timestamps=np.arange(3000) * 0.01,
                                                 positions_xyz=rng.normal(size=(3000, 3)),
                                                 quat_wxyz=q / np.linalg.norm(q, axis=1, keepdims=True)))
    return {"a": a, "b": b, "ep": ep}


def test_commands_on_a_full_disk_leave_nothing(full_disk: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "in"
    src.mkdir()
    f = _inputs(src)
    out = full_disk
    commands = {
        "proximity-features": ["proximity", "features", str(f["a"]), str(f["b"]), str(f["a"]),
                               "--out", str(out / "feat.npy"), "--baseline"],
        "export-tum-kitti": ["export", str(f["ep"]), "--tum", str(out / "t.tum"), "--kitti", str(out / "t.kitti")],
        "odometry-run": ["odometry", "run", *[str(f["ab"[k % 2]]) for k in range(160)], "--out", str(out / "o.tum"),
                         "--height-m", "1"],  # 160 poses: more than the page left
        "ppa-run": ["ppa", "run", "edges", str(f["a"]), str(f["b"]), "--out", str(out / "ppa")],
        "world-render": ["world", "render", "proximity-test-room-v1", "--frames", "2", "--out", str(out / "w")],
        "reproduce": ["reproduce", "--only", "proximity-approach-v2", "--out", str(out / "run"), "-q"],
    }
    failures, hit = [], []
    for name, argv in commands.items():
        before = sorted(p.name for p in out.iterdir())
        capsys.readouterr()
        code = main(argv)
        err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
        after = sorted(p.name for p in out.iterdir())
        if code == 0:  # it fitted after all: then its files must be whole; remove them
            for p in set(after) - set(before):
                shutil.rmtree(out / p) if (out / p).is_dir() else (out / p).unlink()
            continue
        ok = (code == 2 and len(err) == 1 and err[0].startswith("focalnav: error:")
              and ("No space left" in err[0] or "disk is full" in err[0]) and after == before)
        if not ok:
            failures.append(f"{name}: exit {code}, stderr {err}, new {sorted(set(after) - set(before))}")
        hit.append(name)
    assert not failures, "\n".join(failures)
    # every command here writes more than the one 4 KiB page left, so each must really have hit the full disk
    assert hit == list(commands)


def test_store_on_a_full_disk_is_not_left_empty(full_disk: Path) -> None:
    from focalnav.core.errors import FocalnavError
    from focalnav.experiments.store import ResultStore

    with pytest.raises(FocalnavError, match=r"disk is full|No space left"):
        ResultStore.create(full_disk / "results.sqlite")
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler"]
