"""Texture registry, mip pyramids and sampling."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, InputError
from focalnav.world.textures import TEXTURE_SIZE, Texture, get_texture, texture_names


def test_registry_names_and_range() -> None:
    names = texture_names()
    for name in ("brick", "grass", "gravel", "flat", "checker", "stripes", "noise", "rings"):
        assert name in names
        tex = get_texture(name)
        assert tex.image.shape == (TEXTURE_SIZE, TEXTURE_SIZE)
        assert tex.image.dtype == np.float32
        assert 0.0 <= tex.image.min() and tex.image.max() <= 1.0
        assert get_texture(name) is tex  # cached


def test_unknown_texture_lists_known() -> None:
    with pytest.raises(ConfigError, match="brick"):
        get_texture("marble")


def test_noise_seeded_and_deterministic() -> None:
    a = get_texture("noise:3").image
    b = get_texture("noise:3").image
    c = get_texture("noise:4").image
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_pyramid_box_filter() -> None:
    tex = get_texture("brick")
    assert tex.n_levels == 10
    l0, l1 = tex.level(0), tex.level(1)
    np.testing.assert_allclose(l1, l0.reshape(256, 2, 256, 2).mean(axis=(1, 3)), atol=1e-6)
    assert tex.level(9).shape == (1, 1)
    np.testing.assert_allclose(tex.mean, l0.mean(), rtol=1e-5)


def test_sample_level0_texel_centres_and_wrap() -> None:
    tex = get_texture("gravel")
    n = tex.size
    rows, cols = np.array([0, 10, 511]), np.array([0, 300, 511])
    u = (cols + 0.5) / n
    v = (rows + 0.5) / n
    for filt in ("trilinear", "nearest", "point"):
        got = tex.sample(u, v, 0.0, filter=filt)
        np.testing.assert_allclose(got, tex.image[rows, cols], atol=1e-6)
        np.testing.assert_allclose(tex.sample(u + 3.0, v - 2.0, 0.0, filter=filt), got, atol=1e-5)


def test_sample_large_footprint_gives_mean() -> None:
    tex = get_texture("checker")
    u = np.random.default_rng(0).random(100) * 10
    got = tex.sample(u, u * 0.7, 2.0)
    np.testing.assert_allclose(got, tex.mean, atol=1e-6)


def test_bilinear_interpolates_between_texels() -> None:
    tex = get_texture("stripes")
    img = tex.image
    # halfway between two texel centres across the stripe edge at column 256
    u = np.array([256 / 512])
    got = tex.sample(u, np.array([0.25]), 0.0)
    np.testing.assert_allclose(got, 0.5 * (img[128, 255] + img[128, 256]), atol=1e-6)


def test_bad_filter_and_bad_image() -> None:
    with pytest.raises(ConfigError, match="filter"):
        get_texture("flat").sample(np.zeros(2), np.zeros(2), 0.0, filter="cubic")
    with pytest.raises(InputError):
        Texture("odd", np.zeros((5, 5)))
    with pytest.raises(InputError):
        Texture("nan", np.full((4, 4), np.nan))
