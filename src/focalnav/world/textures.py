"""Named grey textures with mip-map pyramids, sampled without shimmer at any distance.

Textures are square float32 grey images (0..1, linear), power-of-two sized (512 x 512 for the
registry's), that repeat: texture coordinates ``(u, v)`` are in *repeats*, so ``u = 1.5`` is the
middle of the second copy; ``u`` runs along image columns, ``v`` along image rows.

Registry (:func:`get_texture`, :func:`texture_names`):

- real images bundled with scikit-image (no download), made seamless for tiling by a cross-fade
  with a half-shifted copy: ``brick``, ``grass``, ``gravel``;
- procedural: ``flat`` (constant 1, so the material's albedo alone sets the grey level),
  ``checker`` (2 x 2 squares per repeat, 0.1 / 0.9), ``stripes`` (2 vertical stripes per repeat),
  ``noise`` (seeded fractal value noise, deterministic; ``noise:SEED`` picks another seed),
  ``rings`` (a concentric black/white ring target filling one repeat).

:func:`register_texture` adds a user image under a new name. Textures load lazily and are cached.

Mip-mapping: level ``l`` halves level ``l - 1`` by a 2 x 2 box filter, down to 1 x 1. A sample
with a footprint of ``fp`` repeats per pixel uses level ``log2(fp * size)``: ``"trilinear"``
blends bilinear samples of the two nearest levels (OpenGL's LINEAR_MIPMAP_LINEAR);
``"nearest"`` blends nearest-texel samples of the two levels (NEAREST_MIPMAP_LINEAR, 4x
cheaper); ``"point"`` takes the nearest texel of the nearest level (NEAREST_MIPMAP_NEAREST,
cheaper again, what the renderer uses by default).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError

#: Size (texels per side) of every registry texture.
TEXTURE_SIZE = 512

FILTERS = ("trilinear", "nearest", "point")


def _pyramid(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat float32 concatenation of all mip levels and the (levels,) int64 start offsets."""
    levels = [image.astype(np.float32)]
    while levels[-1].shape[0] > 1:
        a = levels[-1]
        levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    offsets = np.cumsum([0] + [lv.size for lv in levels[:-1]]).astype(np.int64)
    return np.concatenate([lv.ravel() for lv in levels]).astype(np.float32), offsets


@dataclass(frozen=True, eq=False)
class Texture:
    """A repeating square grey texture with its mip-map pyramid.

    Attributes
    ----------
    name : str
    image : ndarray of shape (N, N), float32, grey 0..1 (N a power of two)
    flat : ndarray (sum of level sizes,), float32: all mip levels, level 0 first, row-major
    level_offsets : ndarray (L,), int64: start of level l in ``flat`` (level l is N >> l square)
    """

    name: str
    image: np.ndarray
    flat: np.ndarray = field(init=False, repr=False)
    level_offsets: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        img = check_real_array(self.image, f"texture {self.name!r}", ndim=2).astype(np.float32)
        n = img.shape[0]
        if img.shape[1] != n or n < 1 or n & (n - 1):
            raise InputError(f"texture {self.name!r} must be square with a power-of-two side, "
                             f"got {img.shape}")
        img = np.ascontiguousarray(img)
        img.flags.writeable = False
        flat, offsets = _pyramid(img)
        flat.flags.writeable = False
        offsets.flags.writeable = False
        object.__setattr__(self, "image", img)
        object.__setattr__(self, "flat", flat)
        object.__setattr__(self, "level_offsets", offsets)

    @property
    def size(self) -> int:
        return int(self.image.shape[0])

    @property
    def n_levels(self) -> int:
        return len(self.level_offsets)

    def level(self, index: int) -> np.ndarray:
        """Mip level ``index`` as an (N >> index, N >> index) float32 view."""
        n = self.size >> index
        start = int(self.level_offsets[index])
        return self.flat[start:start + n * n].reshape(n, n)

    @property
    def mean(self) -> float:
        return float(self.flat[-1])

    def sample(self, u: np.ndarray, v: np.ndarray, footprint: np.ndarray | float = 0.0, *,
               filter: str = "trilinear") -> np.ndarray:
        """Sample at texture coordinates ``(u, v)`` (repeats, wrapping).

        Parameters
        ----------
        u, v : array_like, same shape, repeats (u along columns, v along rows)
        footprint : array_like broadcastable to u, repeats per pixel (>= 0); 0 samples level 0
        filter : "trilinear", "nearest" or "point" (see the module docstring)

        Returns
        -------
        ndarray of u's shape, float32, grey 0..1
        """
        if filter not in FILTERS:
            raise ConfigError(f"filter must be one of {FILTERS}, got {filter!r}")
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        fp = np.broadcast_to(np.asarray(footprint, dtype=np.float64), u.shape)
        with np.errstate(divide="ignore"):
            lvl = np.log2(np.maximum(fp, 0.0) * self.size)
        lvl = np.clip(lvl, 0.0, self.n_levels - 1).astype(np.float32)
        return sample_pyramid(self.flat, np.int32(0), self.size, u, v, lvl, filter=filter)


def sample_pyramid(flat: np.ndarray, base: np.ndarray | np.int64, size: int, u: np.ndarray,
                   v: np.ndarray, level: np.ndarray, *, filter: str = "nearest") -> np.ndarray:
    """Sample mip pyramids stored like :attr:`Texture.flat` (all of side ``size``).

    Parameters
    ----------
    flat : ndarray, float32, one or more concatenated pyramids
    base : int or int32 ndarray broadcastable to u: start of each sample's pyramid in ``flat``
    size : int, power of two, level-0 side of every pyramid
    u, v : ndarray, repeats (any float dtype)
    level : ndarray, float32, mip level in [0, log2(size)]
    filter : "trilinear", "nearest" or "point" (see the module docstring)

    Returns
    -------
    ndarray of u's shape, float32
    """
    log_n = size.bit_length() - 1
    bilinear = filter == "trilinear"
    if filter == "point":
        l0 = (level + np.float32(0.5)).astype(np.int32)
        passes = ((np.minimum(l0, log_n), None),)
    else:
        l0 = level.astype(np.int32)  # level >= 0, so truncation is floor
        frac = level - l0
        passes = ((l0, 1.0 - frac), (np.minimum(l0 + 1, log_n), frac))
    below_one = np.float32(1.0 - 2.0 ** -24)
    uf = np.minimum((u - np.floor(u)).astype(np.float32, copy=False), below_one)
    vf = np.minimum((v - np.floor(v)).astype(np.float32, copy=False), below_one)
    base = np.asarray(base, dtype=np.int32)
    size2 = np.float32(size * size)
    out = None
    for lv, weight in passes:
        n = np.ldexp(np.float32(size), -lv)  # float32 side of the level, exact
        # start of the level inside its pyramid: 4 (size^2 - n^2) / 3, exact in float32
        start = (size2 - n * n) * np.float32(4.0)
        start /= np.float32(3.0)
        if bilinear:
            ni = n.astype(np.int32)
            mask = ni - 1
            x = uf * n - np.float32(0.5)
            y = vf * n - np.float32(0.5)
            x0 = np.floor(x)
            y0 = np.floor(y)
            fx = x - x0
            fy = y - y0
            ix0 = x0.astype(np.int32) & mask
            iy0 = y0.astype(np.int32) & mask
            ix1 = (ix0 + 1) & mask
            iy1 = (iy0 + 1) & mask
            st = base + start.astype(np.int32)
            r0 = st + iy0 * ni
            r1 = st + iy1 * ni
            top = flat[r0 + ix0] * (1 - fx) + flat[r0 + ix1] * fx
            bot = flat[r1 + ix0] * (1 - fx) + flat[r1 + ix1] * fx
            val = top * (1 - fy) + bot * fy
        else:
            off = np.floor(vf * n)
            off *= n
            off += np.floor(uf * n)
            off += start
            idx = off.astype(np.int32)
            idx += base
            val = np.take(flat, idx)
        if weight is not None:
            val *= weight
        if out is None:
            out = val
        else:
            out += val
    return np.asarray(out, dtype=np.float32)


# ----------------------------------------------------------------------------- registry

def _seamless(img: np.ndarray) -> np.ndarray:
    """Cross-fade with a half-shifted copy so the image tiles without seams (contrast kept)."""
    n = img.shape[0]
    w1 = np.sin(np.pi * (np.arange(n) + 0.5) / n) ** 2
    w = np.outer(w1, w1)
    shifted = np.roll(img, (n // 2, n // 2), axis=(0, 1))
    mean = img.mean()
    mix = w * img + (1 - w) * shifted
    out = mean + (mix - mean) / np.sqrt(w ** 2 + (1 - w) ** 2)
    return np.clip(out, 0.0, 1.0)


def _skimage(name: str) -> Callable[[], np.ndarray]:
    def load() -> np.ndarray:
        try:
            from skimage import data
        except ImportError as exc:  # pragma: no cover - scikit-image is a dependency
            raise ConfigError("texture needs scikit-image (pip install scikit-image)") from exc
        img = np.asarray(getattr(data, name)(), dtype=np.float64)
        if img.ndim == 3:
            img = img[..., :3] @ np.array([0.299, 0.587, 0.114])
        img = img / 255.0
        if img.shape != (TEXTURE_SIZE, TEXTURE_SIZE):
            import cv2
            img = cv2.resize(img, (TEXTURE_SIZE, TEXTURE_SIZE), interpolation=cv2.INTER_AREA)
        return _seamless(img)
    return load


def _grid() -> tuple[np.ndarray, np.ndarray]:
    c = (np.arange(TEXTURE_SIZE) + 0.5) / TEXTURE_SIZE
    return np.meshgrid(c, c)  # (u, v) per texel


def _flat() -> np.ndarray:
    return np.ones((TEXTURE_SIZE, TEXTURE_SIZE))


def _checker() -> np.ndarray:
    u, v = _grid()
    return np.where((np.floor(2 * u) + np.floor(2 * v)) % 2 == 0, 0.9, 0.1)


def _stripes() -> np.ndarray:
    u, _ = _grid()
    return np.where(np.floor(2 * u) % 2 == 0, 0.9, 0.1)


def _rings() -> np.ndarray:
    u, v = _grid()
    r = np.hypot(u - 0.5, v - 0.5) / 0.5  # 0 at the centre, 1 at the repeat's inscribed circle
    band = np.floor(r * 8)
    img = np.where(band % 2 == 0, 0.05, 0.95)
    img[r < 1 / 16] = 0.05
    return np.where(r < 1.0, img, 0.95)


def _noise(seed: int) -> Callable[[], np.ndarray]:
    def make() -> np.ndarray:
        import cv2
        rng = np.random.default_rng(seed)
        img = np.zeros((TEXTURE_SIZE, TEXTURE_SIZE))
        amp, total = 1.0, 0.0
        for cells in (4, 8, 16, 32, 64, 128):
            grid = rng.random((cells, cells))
            tiled = np.pad(grid, 1, mode="wrap")  # periodic interpolation
            scale = TEXTURE_SIZE // cells
            big = cv2.resize(tiled, ((cells + 2) * scale, (cells + 2) * scale),
                             interpolation=cv2.INTER_CUBIC)
            img += amp * big[scale:-scale, scale:-scale]
            total += amp
            amp *= 0.6
        img /= total
        img = (img - img.min()) / (img.max() - img.min())
        return 0.1 + 0.8 * img
    return make


_LOADERS: dict[str, Callable[[], np.ndarray]] = {
    "flat": _flat,
    "checker": _checker,
    "stripes": _stripes,
    "noise": _noise(0),
    "rings": _rings,
    "brick": _skimage("brick"),
    "grass": _skimage("grass"),
    "gravel": _skimage("gravel"),
}
_CACHE: dict[str, Texture] = {}
_LOCK = threading.Lock()


def texture_names() -> tuple[str, ...]:
    """Names :func:`get_texture` knows (``noise:SEED`` variants not listed)."""
    return tuple(sorted(_LOADERS))


def register_texture(name: str, image: np.ndarray) -> Texture:
    """Register a user grey image (H, W) 0..1 under ``name``; it is resized to 512 x 512.

    Raises ConfigError if the name is taken."""
    if name in _LOADERS or ":" in name:
        raise ConfigError(f"texture name {name!r} is taken or invalid")
    img = check_real_array(image, f"texture {name!r}", ndim=2).astype(np.float64)
    if img.shape != (TEXTURE_SIZE, TEXTURE_SIZE):
        import cv2
        img = cv2.resize(img, (TEXTURE_SIZE, TEXTURE_SIZE), interpolation=cv2.INTER_AREA)
    tex = Texture(name, np.clip(img, 0.0, 1.0))
    with _LOCK:
        _LOADERS[name] = lambda: img
        _CACHE[name] = tex
    return tex


def get_texture(name: str) -> Texture:
    """The texture called ``name`` (loaded on first use, then cached).

    Raises
    ------
    ConfigError
        For an unknown name, listing the known ones.
    """
    tex = _CACHE.get(name)
    if tex is not None:
        return tex
    loader = _LOADERS.get(name)
    if loader is None and isinstance(name, str) and name.startswith("noise:"):
        try:
            loader = _noise(int(name.split(":", 1)[1]))
        except ValueError:
            loader = None
    if loader is None:
        raise ConfigError(f"unknown texture {name!r}; known textures: "
                          f"{', '.join(texture_names())} (and noise:SEED)")
    tex = Texture(name, loader())
    with _LOCK:
        _CACHE.setdefault(name, tex)
    return _CACHE[name]
