"""Baselines of the VO-failure prediction table (issue 16)."""

import numpy as np
import pytest
from skimage.measure import block_reduce

from focalnav.core.errors import InputError
from focalnav.learn.vofail_baselines import (
    nearest_neighbour_proba,
    region_lookup_proba,
    split_warnings,
    texture_stat_features,
)
from focalnav.learn.vofail_cnn import classification_metrics, fit_logistic


def _patches(rng, n, contrast):
    base = rng.uniform(60, 200, (n, 1, 1))
    return np.clip(base + rng.normal(0, 1, (n, 16, 96)) * np.asarray(contrast).reshape(-1, 1, 1), 0, 255)


def test_nearest_neighbour_matches_brute_force_on_block_means():
    rng = np.random.default_rng(1)
    xt, xq = rng.uniform(0, 255, (50, 16, 96)), rng.uniform(0, 255, (20, 16, 96))
    y = rng.random(50) < 0.5
    p = nearest_neighbour_proba(xt, y, xq, grid=(4, 24))
    # oracle: scikit-image block means (4 x 4 blocks) and a brute-force numpy distance
    ft = block_reduce(xt, (1, 4, 4), np.mean).reshape(50, -1)
    fq = block_reduce(xq, (1, 4, 4), np.mean).reshape(20, -1)
    nn = ((fq[:, None, :] - ft[None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
    assert np.array_equal(p, y[nn].astype(float))
    # a copy of a training patch gets its label
    assert nearest_neighbour_proba(xt, y, xt[:5]).tolist() == y[:5].astype(float).tolist()
    with pytest.raises(InputError, match="differ in size"):
        nearest_neighbour_proba(xt, y, xq[:, :8])
    with pytest.raises(InputError, match="y_train"):
        nearest_neighbour_proba(xt, y[:3], xq)


def test_texture_statistics_separate_textured_from_flat():
    rng = np.random.default_rng(2)
    contrast = np.where(rng.random(400) < 0.5, 30.0, 2.0)
    x = _patches(rng, 400, contrast)
    y = contrast > 10  # textured = good
    f = texture_stat_features(x)
    assert f.shape == (400, 14) and np.isfinite(f).all()
    model = fit_logistic(f[:300], y[:300])
    m = classification_metrics(y[300:], model.predict_proba(f[300:]))
    assert m["balanced_accuracy"] > 0.95
    # the histogram rows sum to one (before log1p)
    assert np.allclose(np.expm1(f[:, :8]).sum(axis=1), 1.0)


def test_region_lookup_is_the_training_rate_of_the_region():
    p = region_lookup_proba(("a", "a", "b", "b", "b"), np.array([1, 1, 0, 0, 1], bool), ("b", "a", "c"))
    assert p == pytest.approx([1 / 3, 1.0, 0.6])


def test_split_warnings_name_empty_and_one_class_parts():
    w = split_warnings({"train": np.array([1, 0], bool), "val": np.zeros(0, bool), "test": np.ones(4, bool)})
    assert w == ["split part 'val' is empty", "split part 'test' holds only good labels (4 patches)"]
    assert split_warnings({"train": np.array([1, 0], bool)}) == []
