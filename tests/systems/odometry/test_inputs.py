"""The odometry inputs' one CSV reader (``read_csv_columns`` / the attitude, height, readings and
frame-time files): values against numpy's own CSV parser, errors naming the file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.systems.odometry import inputs, read_csv_columns


def test_columns_equal_numpy_loadtxt(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    a = np.column_stack([np.arange(20) * 0.01, rng.normal(size=(20, 3))])
    p = tmp_path / "att.csv"
    p.write_text("\ufeff# a comment\nT,Roll,pitch,yaw\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in a) + "\n")
    got = read_csv_columns(p, ("t", "yaw", "roll"), "attitude")
    ref = np.loadtxt(p, delimiter=",", skiprows=2, encoding="utf-8-sig")
    np.testing.assert_array_equal(got["t"], ref[:, 0])
    np.testing.assert_array_equal(got["yaw"], ref[:, 3])
    np.testing.assert_array_equal(got["roll"], ref[:, 1])
    # the attitude reader goes through the same parser
    t, rpy = inputs.read_attitude_csv(p)
    np.testing.assert_array_equal(t, ref[:, 0])
    np.testing.assert_allclose(rpy[:, :2], ref[:, 1:3])


@pytest.mark.parametrize(("text", "match"), [
    ("t,x\n0,1\n0,2\n", r"bad\.csv:3: times \(column t\) must be strictly increasing"),
    ("t,x\n0,1\n1,nan\n", r"bad\.csv:3: NaN or infinite value"),
    ("t,x\n0,1\n1,a\n", r"bad\.csv:3: not a number"),
    ("t,x\n0,1,2\n", r"bad\.csv:2: 3 fields, the header has 2"),
    ("t,y\n0,1\n", r"lacks column\(s\) x"),
    ("t,x\n", r"needs a header row and at least one data row"),
])
def test_bad_csv_names_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_csv_columns(p, ("t", "x"), "test")


def test_missing_and_binary_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_csv_columns(tmp_path / "none.csv", ("t",), "test")
    (tmp_path / "b.csv").write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(InputError, match=r"b\.csv"):
        inputs.read_height_csv(tmp_path / "b.csv")
    with pytest.raises(InputError, match="no such file"):
        inputs.read_frame_times(tmp_path / "none.txt", 3)
