from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from focalnav.core.errors import InputError
from focalnav.core.imageio import load_image, save_npz


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_grey_png_is_exact(tmp_path: Path, rng: np.random.Generator) -> None:
    grey = rng.integers(0, 256, (12, 17), dtype=np.uint8)
    Image.fromarray(grey).save(tmp_path / "g.png")
    out = load_image(tmp_path / "g.png")
    assert out.dtype == np.float32 and out.shape == (12, 17)
    np.testing.assert_array_equal(out, grey.astype(np.float32))


def test_rgb_png_uses_bt601_luma(tmp_path: Path, rng: np.random.Generator) -> None:
    rgb = rng.integers(0, 256, (9, 8, 3), dtype=np.uint8)
    Image.fromarray(rgb).save(tmp_path / "c.png")
    expected = rgb.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
    np.testing.assert_allclose(load_image(tmp_path / "c.png"), expected, atol=1e-3)


def test_rgba_png_ignores_alpha(tmp_path: Path) -> None:
    rgba = np.zeros((4, 4, 4), dtype=np.uint8)
    rgba[..., 1] = 100
    rgba[..., 3] = 7
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "a.png")
    np.testing.assert_allclose(load_image(tmp_path / "a.png"), 58.7, atol=1e-3)


def test_16bit_png_is_scaled(tmp_path: Path) -> None:
    data = np.array([[0, 65535], [257 * 100, 257 * 200]], dtype=np.uint16)
    Image.fromarray(data).save(tmp_path / "w.png")
    np.testing.assert_allclose(load_image(tmp_path / "w.png"), [[0, 255], [100, 200]], atol=1e-4)


def test_jpeg_loads(tmp_path: Path) -> None:
    Image.fromarray(np.full((16, 20, 3), 128, np.uint8)).save(tmp_path / "j.JPG")
    out = load_image(tmp_path / "j.JPG")
    assert out.shape == (16, 20)
    assert abs(float(out.mean()) - 128) < 2


@pytest.mark.parametrize(("array", "expected"), [
    (np.array([[0, 255]], np.uint8), [[0, 255]]),
    (np.array([[0, 65535]], np.uint16), [[0, 255]]),
    (np.array([[-3.5, 300.25]], np.float64), [[-3.5, 300.25]]),
    (np.array([[1, 2]], np.int32), [[1, 2]]),
])
def test_npy_dtypes(tmp_path: Path, array: np.ndarray, expected: list) -> None:
    np.save(tmp_path / "x.npy", array)
    out = load_image(tmp_path / "x.npy")
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, expected, rtol=1e-6)


def test_npy_rgb_converted(tmp_path: Path) -> None:
    np.save(tmp_path / "x.npy", np.full((3, 3, 3), 10, np.uint8))
    np.testing.assert_allclose(load_image(tmp_path / "x.npy"), 10, atol=1e-4)


@pytest.mark.parametrize(("array", "match"), [
    (np.zeros(5), "shape"),
    (np.zeros((2, 2, 2, 2)), "shape"),
    (np.zeros((3, 3, 2)), "shape"),
    (np.array([[1.0, np.nan]]), "NaN"),
    (np.array([[1.0, np.inf]]), "NaN or infinite"),
    (np.zeros((0, 4)), "empty"),
    (np.array([["a", "b"]]), "dtype"),
])
def test_npy_bad_content(tmp_path: Path, array: np.ndarray, match: str) -> None:
    path = tmp_path / "bad.npy"
    np.save(path, array)
    with pytest.raises(InputError, match=match) as info:
        load_image(path)
    assert str(path) in str(info.value)


def test_npy_object_array_refused(tmp_path: Path) -> None:
    path = tmp_path / "obj.npy"
    np.save(path, np.array([[{"a": 1}]], dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match=r"obj\.npy"):
        load_image(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nope\.png: no such file"):
        load_image(tmp_path / "nope.png")


def test_directory_is_not_an_image(tmp_path: Path) -> None:
    (tmp_path / "d.png").mkdir()
    with pytest.raises(InputError, match="not a regular file"):
        load_image(tmp_path / "d.png")


@pytest.mark.parametrize("name", ["broken.png", "broken.jpg", "broken.npy"])
def test_corrupt_file(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(b"\x89PNG\r\n\x1a\n this is not really an image")
    with pytest.raises(InputError, match=name):
        load_image(path)


def test_truncated_png(tmp_path: Path) -> None:
    path = tmp_path / "t.png"
    Image.fromarray(np.arange(64 * 64, dtype=np.uint8).reshape(64, 64)).save(path)
    path.write_bytes(path.read_bytes()[:60])
    with pytest.raises(InputError, match=r"t\.png"):
        load_image(path)


def test_unsupported_suffix(tmp_path: Path) -> None:
    path = tmp_path / "x.tiff"
    path.write_bytes(b"")
    with pytest.raises(InputError, match=r"unsupported image type '\.tiff'"):
        load_image(path)


def test_save_npz_round_trip(tmp_path: Path) -> None:
    path = save_npz(tmp_path / "o.npz", a=np.arange(6).reshape(2, 3), mask=np.eye(2, dtype=bool))
    assert path == tmp_path / "o.npz"
    with np.load(path, allow_pickle=False) as data:
        assert sorted(data.files) == ["a", "mask"]
        np.testing.assert_array_equal(data["mask"], np.eye(2, dtype=bool))
    assert [p.name for p in tmp_path.iterdir()] == ["o.npz"]


def test_save_npz_refuses_object_arrays(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="pickle"):
        save_npz(tmp_path / "o.npz", a=np.array([None, 1], dtype=object))
    assert not list(tmp_path.iterdir())


def test_save_npz_failure_leaves_old_file_and_no_temp(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    path = save_npz(tmp_path / "o.npz", a=np.zeros(3))
    before = path.read_bytes()

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        save_npz(path, a=np.ones(3))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["o.npz"]
