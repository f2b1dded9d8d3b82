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
