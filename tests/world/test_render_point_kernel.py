"""The renderer's compiled point-filter texture sampling (issue 20) equals
textures.sample_pyramid(filter="point") bit for bit."""

from __future__ import annotations

import numpy as np

from focalnav.world import render as R
from focalnav.world.textures import TEXTURE_SIZE, sample_pyramid


def test_point_samples_equal_sample_pyramid() -> None:
    rng = np.random.default_rng(11)
    per = TEXTURE_SIZE * TEXTURE_SIZE * 4 // 3 + 1  # one pyramid's length in the atlas
    flat = rng.random(3 * per + 8).astype(np.float32)
    n = 20000
    for scale in (0.01, 3.0, 300.0):
        u = rng.normal(0, scale, n).astype(np.float32)
        v = rng.normal(0, scale, n).astype(np.float32)
        u[:50] = np.float32(1.0) - np.float32(2.0 ** -25)  # rounds to the last texel
        v[50:100] = -np.float32(1e-9)
        u[100:150] = np.float32(-7.0)
        level = np.clip(rng.uniform(-1.0, R._LOG_N + 1.0, n), 0.0, R._LOG_N).astype(np.float32)
        level[150:200] = np.float32(0.5)  # rounds up
        level[200:250] = np.float32(R._LOG_N)
        base = (rng.integers(0, 3, n) * per).astype(np.int32)
        ref = sample_pyramid(flat, base, TEXTURE_SIZE, u, v, level, filter="point")
        got = R._sample(flat, base, u, v, level, "point")
        assert got.dtype == ref.dtype == np.float32 and got.shape == ref.shape
        assert np.array_equal(got.view(np.uint32), ref.view(np.uint32))
        # a different filter goes through sample_pyramid unchanged
        tri = R._sample(flat, base, u, v, level, "trilinear")
        np.testing.assert_array_equal(tri, sample_pyramid(flat, base, TEXTURE_SIZE, u, v, level,
                                                          filter="trilinear"))
