"""Baselines for VO-failure prediction (issue 16), to stand beside the CNN in one table.

- :func:`nearest_neighbour_proba`: the label of the nearest training patch on raw (block-averaged)
  pixels -- no learning; it exposes a test set made of near-copies of training places.
- :func:`texture_stat_features` + :func:`~focalnav.learn.vofail_cnn.fit_logistic`: a grey-level
  histogram and gradient energies at two scales, class-balanced logistic regression.
- :func:`region_lookup_proba`: the training good-fraction of the test patch's ground region --
  an **oracle reference**: it is told the region, which a deployed predictor never is.
- :func:`split_warnings`: what is wrong with a split (an empty part, a part with one class).

Patches are grey (P, h, w) uint8 or numbers 0..255; labels are bool (True = good tracking).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from focalnav.core.errors import InputError
from focalnav.core.rng import as_generator


def _patches(x: object, what: str) -> np.ndarray:
    a = np.asarray(x)
    if a.ndim != 3 or a.shape[1] < 2 or a.shape[2] < 2:
        raise InputError(f"{what} must have shape (P, h >= 2, w >= 2), got {a.shape}")
    if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
        raise InputError(f"{what} must be finite numbers (grey levels 0..255)")
    return a.astype(np.float64)


def _block_mean(x: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    gh, gw = grid
    p, h, w = x.shape
    rows = np.linspace(0, h, gh + 1).astype(int)
    cols = np.linspace(0, w, gw + 1).astype(int)
    out = np.empty((p, gh, gw))
    for i in range(gh):
        for j in range(gw):
            out[:, i, j] = x[:, rows[i]:max(rows[i + 1], rows[i] + 1), cols[j]:max(cols[j + 1], cols[j] + 1)].mean(
                axis=(1, 2))
    return out.reshape(p, -1)


def nearest_neighbour_proba(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, *,
                            grid: tuple[int, int] = (4, 24), k: int = 1, max_train: int = 20000,
                            rng: np.random.Generator | int | None = 0) -> np.ndarray:
    """p(good) (Q,) of each test patch: the mean label of its ``k`` nearest training patches in
    Euclidean distance of block-averaged pixels (``grid`` blocks), from at most ``max_train``
    training patches (a seeded subset). With k = 1 the output is 0 or 1."""
    xt = _patches(x_train, "x_train")
    xq = _patches(x_test, "x_test")
    y = np.asarray(y_train, bool)
    if y.shape != (len(xt),) or len(xt) == 0:
        raise InputError(f"y_train must have shape ({len(xt)},) with at least one label, got {y.shape}")
    if xt.shape[1:] != xq.shape[1:]:
        raise InputError(f"train {xt.shape[1:]} and test {xq.shape[1:]} patches differ in size")
    if not 1 <= k <= len(xt):
        raise InputError(f"k must be in [1, {len(xt)}], got {k}")
    if len(xt) > max_train:
        keep = as_generator(rng).choice(len(xt), max_train, replace=False)
        xt, y = xt[keep], y[keep]
    tree = cKDTree(_block_mean(xt, grid))
    _, idx = tree.query(_block_mean(xq, grid), k=k)
    idx = np.asarray(idx).reshape(len(xq), k)
    return y[idx].mean(axis=1).astype(float)


def texture_stat_features(patches: np.ndarray, *, bins: int = 8) -> np.ndarray:
    """Texture statistics (P, bins + 6) of grey patches (P, h, w): a ``bins``-bin grey-level
    histogram (fractions, 0..255), mean and std, and the gradient energy (mean squared
    horizontal and vertical difference) at full and half resolution."""
    x = _patches(patches, "patches")
    hist = np.stack([np.histogram(p, bins=bins, range=(0.0, 256.0))[0] for p in x]) / (x.shape[1] * x.shape[2])
    feats = [hist, x.mean(axis=(1, 2))[:, None], x.std(axis=(1, 2))[:, None]]
    for img in (x, _half(x)):
        feats.append((np.diff(img, axis=2) ** 2).mean(axis=(1, 2))[:, None])
        feats.append((np.diff(img, axis=1) ** 2).mean(axis=(1, 2))[:, None])
    return np.log1p(np.column_stack(feats))  # energies span decades


def _half(x: np.ndarray) -> np.ndarray:
    h, w = (x.shape[1] // 2) * 2, (x.shape[2] // 2) * 2
    if h < 2 or w < 2:
        return x
    return x[:, :h, :w].reshape(len(x), h // 2, 2, w // 2, 2).mean(axis=(2, 4))


def region_lookup_proba(regions_train: tuple[str, ...] | np.ndarray, y_train: np.ndarray,
                        regions_test: tuple[str, ...] | np.ndarray) -> np.ndarray:
    """ORACLE reference: p(good) (Q,) = the training good-fraction of each test patch's ground
    region (told the region); a region absent from training gets the overall training rate."""
    rt = np.asarray(regions_train)
    y = np.asarray(y_train, bool)
    if y.shape != rt.shape or len(y) == 0:
        raise InputError(f"y_train {y.shape} and regions_train {rt.shape} must match and be non-empty")
    rate = {r: float(y[rt == r].mean()) for r in np.unique(rt)}
    overall = float(y.mean())
    return np.array([rate.get(r, overall) for r in np.asarray(regions_test)], float)


def split_warnings(parts: dict[str, np.ndarray]) -> list[str]:
    """Warnings for a split: each part (name -> (n,) bool labels) that is empty or holds only
    one class (its balanced accuracy would be undefined and its accuracy misleading)."""
    out = []
    for name, y in parts.items():
        y = np.asarray(y, bool)
        if y.size == 0:
            out.append(f"split part {name!r} is empty")
        elif y.all() or not y.any():
            out.append(f"split part {name!r} holds only {'good' if y.all() else 'poor'} labels ({y.size} patches)")
    return out


__all__ = ["nearest_neighbour_proba", "region_lookup_proba", "split_warnings", "texture_stat_features"]
