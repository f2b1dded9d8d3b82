"""The input policy of focalnav.core.imageio / core.textio: crafted headers, wrong formats, bad
encodings are refused with one clear error naming the file, before anything large is allocated."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.core.imageio import (
    MAX_ARRAY_BYTES,
    check_npz_headers,
    load_image,
)
from focalnav.core.textio import read_text

_spec = importlib.util.spec_from_file_location("hostile_files", Path(__file__).parents[1] / "hostile_files.py")
hostile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hostile)


def test_png_header_claiming_20000_squared_refused(tmp_path: Path) -> None:
    path = hostile.png_header_only(tmp_path / "bomb.png")
    assert path.stat().st_size == 45
    with pytest.raises(InputError, match=r"bomb\.png: its header declares .*pixels"):
        load_image(path)


def test_npy_header_claiming_terabytes_refused(tmp_path: Path) -> None:
    path = hostile.npy_huge_header(tmp_path / "huge.npy")
    assert path.stat().st_size == 128
    with pytest.raises(InputError, match=r"huge\.npy: its header declares a 1000000x1000000 float64"
                                         r" array \(7\.3 TiB\)") as info:
        load_image(path)
    assert "pickle" not in str(info.value)


def test_npy_object_refused_without_pickle_advice(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="Python objects") as info:
        load_image(hostile.npy_object(tmp_path / "obj.npy"))
    assert "pickle" not in str(info.value)


def test_truncated_npy(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    np.save(path, np.zeros((50, 50)))
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(InputError, match=r"t\.npy: truncated"):
        load_image(path)


@pytest.mark.parametrize("maker", ["gif_named", "tiff_named"])
def test_other_formats_behind_a_png_suffix_refused(tmp_path: Path, maker: str) -> None:
    path = getattr(hostile, maker)(tmp_path / "x.png")
    with pytest.raises(InputError, match=r"x\.png: corrupt or undecodable image: not a PNG image"):
        load_image(path)
    jpg = getattr(hostile, maker)(tmp_path / "y.jpg")
    with pytest.raises(InputError, match=r"y\.jpg: corrupt or undecodable image: not a JPEG image"):
        load_image(jpg)


def _peak_rss_mb(code: str) -> tuple[float, str]:
    """Run ``code`` in a fresh interpreter; its peak resident memory (MB) and stderr."""
    # VmHWM belongs to this process image (ru_maxrss would count the forking parent's pages)
    wrapper = (code + "\nfor line in open('/proc/self/status'):\n"
               "    if line.startswith('VmHWM:'):\n        print(int(line.split()[1]) / 1024)")
    res = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True,
                         timeout=120, check=True)
    return float(res.stdout.split()[-1]), res.stderr


@pytest.mark.skipif(sys.platform != "linux", reason="peak memory read from /proc/self/status (Linux)")
def test_refusing_a_bomb_peaks_under_100_mb(tmp_path: Path) -> None:
    bomb = hostile.png_bomb(tmp_path / "bomb.png")  # 10000 x 10000, ~100 KB
    huge = hostile.npy_huge_header(tmp_path / "huge.npy")
    assert bomb.stat().st_size < 200_000
    code = (f"from focalnav.core.imageio import load_image\n"
            f"from focalnav.core.errors import InputError\n"
            f"for p in ({str(bomb)!r}, {str(huge)!r}):\n"
            f"    try:\n        load_image(p)\n    except InputError as e:\n"
            f"        print('refused', e)\n    else:\n        raise SystemExit('decoded ' + p)\n")
    peak, err = _peak_rss_mb(code)
    assert err == ""  # no Pillow / NumPy warnings
    assert peak < 100, f"peak {peak:.0f} MB"
    # the baseline that exposes a limit doing nothing: decoding the same PNG really costs more
    peak_decode, _ = _peak_rss_mb(
        f"from PIL import Image\nImage.MAX_IMAGE_PIXELS = None\n"
        f"import numpy as np\nnp.asarray(Image.open({str(bomb)!r}))\n")
    assert peak_decode > peak + 80


def test_npz_headers_checked(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    member = hostile.npy_huge_header(tmp_path / "w.npy")
    with zipfile.ZipFile(path, "w") as zf:
        zf.write(member, "weights.npy")
    with pytest.raises(InputError, match=r"m\.npz \[weights\.npy\]: its header declares"):
        check_npz_headers(path)
    ok = tmp_path / "ok.npz"
    np.savez(ok, a=np.zeros(3))
    check_npz_headers(ok)
    two = tmp_path / "two.npz"
    half = MAX_ARRAY_BYTES // 8 // 2 + 1
    with zipfile.ZipFile(two, "w") as zf:
        for name in ("a.npy", "b.npy"):
            zf.write(hostile.npy_huge_header(tmp_path / name, shape=(half,)), name)
    with pytest.raises(InputError, match="together"):
        check_npz_headers(two)
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(InputError, match=r"bad\.npz: not an \.npz archive"):
        check_npz_headers(tmp_path / "bad.npz")


def test_read_text_names_file_and_line(tmp_path: Path) -> None:
    path = hostile.not_utf8(tmp_path / "imu.csv")
    with pytest.raises(InputError, match=r"imu\.csv: IMU CSV is not UTF-8 text \(line 3"):
        read_text(path, what="IMU CSV")
    with pytest.raises(InputError, match="no such"):
        read_text(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="is a folder"):
        read_text(tmp_path)
    with pytest.raises(InputError, match="more than"):
        read_text(path, max_bytes=10)
    (tmp_path / "bom.txt").write_bytes("\ufeffa,b\n".encode())
    assert read_text(tmp_path / "bom.txt") == "a,b\n"
