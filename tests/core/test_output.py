"""The output policy (focalnav.core.output): refuse existing targets, stage, commit, roll back."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import FocalnavError
from focalnav.core.output import (
    OutputExistsError,
    Outputs,
    check_targets,
    write_atomic,
    write_json_atomic,
    write_text_atomic,
)

_spec = importlib.util.spec_from_file_location("hostile_files", Path(__file__).parents[1] / "hostile_files.py")
hostile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hostile)
_tree = hostile.tree_hashes


def test_existing_file_refused_and_kept(tmp_path):
    target = tmp_path / "t.tum"
    target.write_text("user data")
    with pytest.raises(OutputExistsError, match=r"t\.tum: already exists.*--overwrite"):
        check_targets([target])
    with pytest.raises(OutputExistsError, match=r"t\.tum"), Outputs(files=[target]) as out:
        out.write_text(target, "new")
    assert target.read_text() == "user data"


def test_overwrite_replaces(tmp_path):
    target = tmp_path / "t.tum"
    target.write_text("old")
    with Outputs(files=[target], overwrite=True) as out:
        out.write_text(target, "new")
    assert target.read_text() == "new"
    assert out.committed == [target]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.tum"]


def test_same_target_twice_refused(tmp_path):
    with pytest.raises(OutputExistsError, match="named twice"):
        check_targets([tmp_path / "x.txt", tmp_path / "sub" / ".." / "x.txt"])
    with pytest.raises(OutputExistsError, match="named twice"):
        check_targets([tmp_path / "x.txt", tmp_path / "x.txt"], overwrite=True)


def test_non_empty_folder_refused_empty_accepted(tmp_path):
    folder = tmp_path / "o"
    folder.mkdir()
    check_targets(folders=[folder])  # empty is fine
    (folder / "report.html").write_text("mine")
    with pytest.raises(OutputExistsError, match="not empty"):
        check_targets(folders=[folder])
    check_targets(folders=[folder], overwrite=True)
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputExistsError, match="not a folder"):
        check_targets(folders=[tmp_path / "f"], overwrite=True)
    with pytest.raises(OutputExistsError, match="is a folder"):
        check_targets([folder], overwrite=True)


def test_symlink_target_never_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "out.npy"
    link.symlink_to(victim)
    with pytest.raises(OutputExistsError, match="symbolic link"):
        check_targets([link])
    with Outputs(files=[link], overwrite=True) as out:
        out.write_npy(link, np.zeros(3))
    assert victim.read_text() == "precious"
    assert not link.is_symlink()
    np.testing.assert_array_equal(np.load(link, allow_pickle=False), np.zeros(3))
    dir_link = tmp_path / "d"
    dir_link.symlink_to(tmp_path / "real", target_is_directory=True)
    (tmp_path / "real").mkdir()
    with pytest.raises(OutputExistsError, match="symbolic link"):
        check_targets(folders=[dir_link], overwrite=True)


def test_failure_leaves_nothing_behind(tmp_path):
    before = _tree(tmp_path)
    a, b = tmp_path / "new" / "a.npz", tmp_path / "new" / "b.npz"
    with pytest.raises(RuntimeError, match="boom"), Outputs(files=[a, b]) as out:
        out.write_npz(a, {"x": np.arange(3)})
        assert not a.exists()  # staged, not committed
        raise RuntimeError("boom")
    assert _tree(tmp_path) == before  # no file, no temp, no created folder


def test_writer_error_removes_temp(tmp_path):
    target = tmp_path / "x.bin"

    def bad(fh):
        fh.write(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space"):
        write_atomic(target, bad)
    assert list(tmp_path.iterdir()) == []


def test_user_tmp_file_untouched(tmp_path):
    user_tmp = tmp_path / "cal.json.tmp"
    user_tmp.write_text("user's")
    write_json_atomic(tmp_path / "cal.json", {"a": 1})
    assert user_tmp.read_text() == "user's"
    assert json.loads((tmp_path / "cal.json").read_text()) == {"a": 1}


def test_json_refuses_non_finite(tmp_path):
    with pytest.raises(FocalnavError, match="non-finite"):
        write_json_atomic(tmp_path / "x.json", {"a": float("inf")})
    assert list(tmp_path.iterdir()) == []


def test_folder_transaction_and_undeclared_write(tmp_path):
    folder = tmp_path / "frames"
    with Outputs(folders=[folder]) as out:
        for i in range(3):
            out.write_png(folder / f"f{i}.png", np.full((4, 5), i, np.uint8))
    assert sorted(p.name for p in folder.iterdir()) == ["f0.png", "f1.png", "f2.png"]
    existing = tmp_path / "elsewhere.txt"
    existing.write_text("keep")
    with pytest.raises(OutputExistsError, match="elsewhere"), Outputs(folders=[tmp_path / "g"]) as out:
        out.write_text(tmp_path / "g" / "ok.txt", "x")
        out.write_text(existing, "no")  # not declared: checked when written, before any commit
    assert existing.read_text() == "keep"
    assert not (tmp_path / "g").exists()


def test_write_twice_refused(tmp_path):
    with pytest.raises(OutputExistsError, match="twice"), Outputs(folders=[tmp_path / "o"]) as out:
        out.write_text(tmp_path / "o" / "a", "1")
        out.write_text(tmp_path / "o" / "a", "2")
    assert not (tmp_path / "o").exists()


def test_text_atomic_roundtrip(tmp_path):
    p = write_text_atomic(tmp_path / "t.txt", "héllo\n")
    assert p.read_text(encoding="utf-8") == "héllo\n"
