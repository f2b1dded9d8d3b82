"""Fixtures of the PPA simulator tests: real grey images from scikit-image, resized or cropped."""

from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest

REAL_IMAGES = ("camera", "brick", "grass", "gravel")


@functools.cache
def _load(name: str) -> np.ndarray:
    from skimage import data

    img = getattr(data, name)()
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img, dtype=np.uint8)


def real_image(name: str, shape: tuple[int, int] = (256, 256), *, crop: bool = False) -> np.ndarray:
    """float32 (H, W) grey image 0..255 of skimage.data ``name``: resized (INTER_AREA) or, with
    ``crop``, the top-left-centred crop of that shape."""
    img = _load(name)
    h, w = shape
    if crop:
        r0 = (img.shape[0] - h) // 2
        c0 = (img.shape[1] - w) // 2
        out = img[r0:r0 + h, c0:c0 + w]
    else:
        out = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return out.astype(np.float32)


@pytest.fixture(params=REAL_IMAGES)
def real_name(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def synthetic_image(kind: str, shape: tuple[int, int], seed: int = 0) -> np.ndarray:
    """Grey test image 0..255 (float32): ``random``, ``blocks`` (8 x 8), ``flat`` (120),
    ``half`` (left flat, right noise), ``empty``, ``full``, ``one`` (a single lit pixel), or a
    real texture by name (:func:`real_image`)."""
    h, w = shape
    rng = np.random.default_rng(seed)
    if kind == "random":
        return rng.uniform(0, 255, shape).astype(np.float32)
    if kind == "blocks":
        return np.kron(rng.uniform(0, 255, (h // 8 + 1, w // 8 + 1)), np.ones((8, 8)))[:h, :w].astype(np.float32)
    if kind == "flat":
        return np.full(shape, 120, np.float32)
    if kind == "half":
        out = np.full(shape, 100, np.float32)
        out[:, w // 2:] = rng.uniform(0, 255, (h, w - w // 2))
        return out
    if kind == "empty":
        return np.zeros(shape, np.float32)
    if kind == "full":
        return np.full(shape, 255, np.float32)
    if kind == "one":
        out = np.zeros(shape, np.float32)
        out[h // 3, w // 2] = 255
        return out
    return real_image(kind, shape)
