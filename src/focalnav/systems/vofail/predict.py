"""Predicted VO tracking quality for the patches of a user's own image (``focalnav vofail predict``).

A trained VO-failure CNN (:class:`~focalnav.learn.vofail_cnn.TrainedCNN`, saved as NPZ without
pickle) rates a grey patch of its training shape ``(h, w)`` (16 x 96 px on our 320 x 240
images, the paper's 100 x 600 on 800 x 600) with p(good), the probability that VO tracking
stays good (error < 1 m) when the vehicle drives to the place the patch shows. The paper
rates patches at the back-projected positions of one future path; for an arbitrary image
without a path this module rates a whole grid of patches instead.

The grid (:class:`PatchGrid`, :func:`grid_boxes`): every patch covers a *footprint* of
``round(h / scale) x round(w / scale)`` image pixels (``scale`` = 1: exactly the model's
patch shape); footprints are tiled from the top-left corner with a stride (default: the
footprint, i.e. non-overlapping tiles), and where the stride leaves a margin at the bottom or
right edge one more row / column of patches is placed flush with that edge, so no patch
leaves the image and, with a stride no larger than the footprint, every pixel is in some
patch (a larger stride samples the image sparsely, with gaps). Patches are ordered row-major. A footprint that
differs from the model's patch shape is resized to it (OpenCV ``INTER_AREA`` when shrinking,
``INTER_LINEAR`` when enlarging), which lets a model trained at our 320 x 240 resolution rate
an image of another resolution (``scale`` = 320 / image width).

Images: (H, W) grey or (H, W, 3|4) RGB(A), uint8 (0..255), uint16 (scaled by 255 / 65535) or
float (taken as grey levels 0..255, *not* 0..1); RGB is converted to grey with ITU-R BT.601
luma (0.299 R + 0.587 G + 0.114 B) like :func:`focalnav.core.imageio.load_image`. A float
image whose values all lie in 0..1 and are not all whole numbers (i.e. scaled to 0..1, not a
0/1 mask decoded from a PNG) is **refused** rather than rescaled: a guess either way would be
silently wrong for some image, and the message says to multiply by 255.

Warnings (:func:`input_warnings`, ``PatchPredictions.warnings``): where the model file records
a data summary (:class:`~focalnav.learn.vofail_cnn.ModelInfo`), an image more than half of
whose patches have a mean, standard deviation or RMS gradient outside the 1st..99th percentile
of the training patches gets a warning naming the statistic (the CNN's p(good) there is an
extrapolation); a model trained with the quick profile gets a loud smoke-model warning; a
model file without the record gets a warning that nothing can be checked.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import FocalnavError, InputError
from focalnav.learn.vofail_cnn import PATCH_STATISTICS, TrainedCNN, load_cnn, patch_statistics

#: Overlay colours (R, G, B) of p(good) = 0 (poor) and 1 (good); linear in between.
POOR_RGB = (220, 40, 40)
GOOD_RGB = (40, 200, 40)

_LUMA_601 = np.array([0.299, 0.587, 0.114])


@dataclass(frozen=True)
class PatchGrid:
    """Where patches are cut (see the module docstring)."""

    stride_h: int = param(0, "rows between patch tops (image px); 0 = the footprint height", ge=0, le=1_000_000)
    stride_w: int = param(0, "columns between patch lefts (image px); 0 = the footprint width", ge=0, le=1_000_000)
    scale: float = param(1.0, "image px -> model px: a patch covers (h / scale, w / scale) image px", gt=0, le=100)

    def __post_init__(self) -> None:
        validate(self)

    def footprint(self, patch_hw: tuple[int, int]) -> tuple[int, int]:
        """(rows, cols) of image pixels one patch of the model's ``patch_hw`` covers."""
        return tuple(max(1, round(n / self.scale)) for n in patch_hw)  # type: ignore[return-value]

    def stride(self, patch_hw: tuple[int, int]) -> tuple[int, int]:
        """(rows, cols) between neighbouring patches in image pixels."""
        fh, fw = self.footprint(patch_hw)
        return (self.stride_h or fh, self.stride_w or fw)


def _starts(length: int, size: int, stride: int) -> np.ndarray:
    starts = list(range(0, length - size + 1, stride))
    if starts[-1] + size < length:
        starts.append(length - size)
    return np.array(starts, np.int64)


def grid_boxes(image_hw: tuple[int, int], patch_hw: tuple[int, int],
               grid: PatchGrid | None = None) -> tuple[np.ndarray, tuple[int, int]]:
    """Patch boxes of the grid over an image.

    Parameters
    ----------
    image_hw : (H, W), px
    patch_hw : (h, w), the model's patch shape (px)
    grid : PatchGrid, default ``PatchGrid()``

    Returns
    -------
    boxes : ndarray (P, 4), int64, (row0, col0, row1, col1) image px, row1/col1 exclusive,
        row-major
    grid_hw : (rows, cols) of patches, rows * cols = P

    Raises
    ------
    InputError
        The image is smaller than one footprint.
    """
    g = grid or PatchGrid()
    H, W = (int(v) for v in image_hw)
    fh, fw = g.footprint(patch_hw)
    sh, sw = g.stride(patch_hw)
    if H < fh or W < fw:
        how = "" if g.scale == 1 else f" (the model's {patch_hw[0]} x {patch_hw[1]} px at scale {g.scale:g})"
        raise InputError(f"image of {H} x {W} px is smaller than one patch of {fh} x {fw} px{how}")
    rows, cols = _starts(H, fh, sh), _starts(W, fw, sw)
    r0, c0 = (a.ravel() for a in np.meshgrid(rows, cols, indexing="ij"))
    return np.column_stack([r0, c0, r0 + fh, c0 + fw]), (len(rows), len(cols))


def as_grey(image: object, what: str = "image") -> np.ndarray:
    """(H, W) float32 grey levels 0..255 of an (H, W) or (H, W, 3|4) image (module docstring)."""
    a = np.asarray(image)
    if a.dtype == np.bool_ or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise InputError(f"{what} must hold integer or float grey levels, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = a[..., :3].astype(np.float64) @ _LUMA_601
        if np.asarray(image).dtype == np.uint16:
            a = a / 257.0
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    elif a.ndim != 2:
        raise InputError(f"{what} must be (H, W) grey or (H, W, 3) RGB, got shape {a.shape}")
    if a.dtype == np.uint16:
        a = a / 257.0
    a = a.astype(np.float32)
    if a.size == 0:
        raise InputError(f"{what} is empty (shape {a.shape})")
    if not np.isfinite(a).all():
        raise InputError(f"{what} contains NaN or infinite values")
    if a.min() < 0 or a.max() > 255.001:
        raise InputError(f"{what} must hold grey levels 0..255, got {a.min():g}..{a.max():g}")
    if np.issubdtype(np.asarray(image).dtype, np.floating) and a.max() <= 1.0 and (a != np.round(a)).any():
        raise InputError(f"{what} holds float values in 0..1 ({a.min():g}..{a.max():g}); float images are read as"
                         " grey levels 0..255: multiply by 255 (or save as 8-bit PNG)")
    return a


@dataclass(frozen=True)
class PatchPredictions:
    """Predicted tracking quality of the patches of one image.

    Attributes
    ----------
    image_hw : (H, W), px
    patch_hw : (h, w), the model's patch shape (px)
    footprint_hw, stride_hw : (rows, cols) image px one patch covers / between patches
    grid_hw : (rows, cols) of patches
    boxes : ndarray (P, 4), int64, (row0, col0, row1, col1) image px, ends exclusive, row-major
    p_good : ndarray (P,), float64, predicted probability of good tracking (error < 1 m)
    threshold : float, a patch is "good" when p_good >= threshold
    warnings : tuple of str, :func:`input_warnings` (input unlike the training data, smoke model)
    """

    image_hw: tuple[int, int]
    patch_hw: tuple[int, int]
    footprint_hw: tuple[int, int]
    stride_hw: tuple[int, int]
    grid_hw: tuple[int, int]
    boxes: np.ndarray
    p_good: np.ndarray
    threshold: float = 0.5
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return len(self.p_good)

    @property
    def good(self) -> np.ndarray:
        """(P,) bool, p_good >= threshold."""
        return self.p_good >= self.threshold

    @property
    def labels(self) -> tuple[str, ...]:
        """"good" or "poor" per patch."""
        return tuple("good" if g else "poor" for g in self.good)

    def p_grid(self) -> np.ndarray:
        """p_good as a (rows, cols) array in grid order."""
        return self.p_good.reshape(self.grid_hw)


def _torch_check() -> None:
    try:
        import torch  # noqa: F401
    except ImportError:
        raise FocalnavError("predicting VO tracking quality needs PyTorch: pip install 'focalnav[torch]'") from None


def load_model(path: str | Path) -> TrainedCNN:
    """Read a VO-failure CNN written by ``TrainedCNN.save`` (NPZ, no pickle).

    Raises FocalnavError naming the extra ``focalnav[torch]`` without PyTorch, and InputError
    naming the file when it is missing, a folder, not an NPZ archive (e.g. a safetensors,
    JSON or pickle file) or an NPZ that is not a focalnav VO-failure CNN.
    """
    _torch_check()
    return load_cnn(path)


def cut_grid(image: object, boxes: np.ndarray, patch_hw: tuple[int, int], *, what: str = "image") -> np.ndarray:
    """(P, h, w) float32 grey patches of ``boxes`` (P, 4) (see :func:`grid_boxes`) of an image,
    each footprint resized to ``patch_hw`` where it differs."""
    grey = as_grey(image, what)
    h, w = patch_hw
    out = np.empty((len(boxes), h, w), np.float32)
    for i, (r0, c0, r1, c1) in enumerate(np.asarray(boxes, np.int64)):
        crop = grey[r0:r1, c0:c1]
        if crop.shape != (h, w):
            import cv2

            shrink = crop.shape[0] >= h and crop.shape[1] >= w
            crop = cv2.resize(crop, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        out[i] = crop
    return out


#: An image is warned about when more than this fraction of its patches lie outside the
#: training 1st..99th percentile of a statistic.
OUTSIDE_FRACTION_WARN = 0.5


def model_warnings(model: TrainedCNN) -> tuple[str, ...]:
    """Warnings about the model itself: a quick-profile (smoke) model, a file without a record
    of what it was trained on."""
    info = model.info
    out = []
    if info.is_smoke:
        out.append("SMOKE MODEL: this model was trained with the quick profile (a few patches, a few epochs) to"
                   " test the pipeline; its p(good) is NOT a prediction of VO failure -- use a full-profile model")
    if info.data_summary is None:
        out.append("the model file does not record its training data (label, camera, profile, patch statistics"
                   " unknown: an old or hand-made file); inputs unlike the training data cannot be detected")
    return tuple(out)


def input_warnings(patches: np.ndarray, model: TrainedCNN, *, what: str = "image") -> tuple[str, ...]:
    """Warnings when the patches (P, h, w) of one image are unlike the model's training patches:
    for each statistic of :func:`~focalnav.learn.vofail_cnn.patch_statistics` (mean, std, RMS
    gradient), more than :data:`OUTSIDE_FRACTION_WARN` of the patches outside the training
    1st..99th percentile. Empty when the model records no data summary (see
    :func:`model_warnings`)."""
    summary = model.info.data_summary
    if summary is None or len(patches) == 0:
        return ()
    st = patch_statistics(patches)
    out = []
    for j, name in enumerate(PATCH_STATISTICS):
        lo, hi = float(summary[name]["p1"]), float(summary[name]["p99"])
        outside = (st[:, j] < lo) | (st[:, j] > hi)
        if outside.mean() > OUTSIDE_FRACTION_WARN:
            out.append(f"{what}: {int(outside.sum())} of {len(st)} patches have a {name} outside the training range"
                       f" ({lo:.1f}..{hi:.1f} grey levels, 1st..99th percentile; this image's median"
                       f" {np.median(st[:, j]):.1f}): the image is unlike the training data, p(good) is an"
                       " extrapolation")
    return tuple(out)


def predict_patches(image: object, model: TrainedCNN, grid: PatchGrid | None = None, *,
                    threshold: float = 0.5, what: str = "image") -> PatchPredictions:
    """p(good) of every patch of the grid over ``image``.

    Parameters
    ----------
    image : ndarray (H, W) or (H, W, 3|4), grey levels (module docstring)
    model : TrainedCNN
    grid : PatchGrid, default ``PatchGrid()`` (non-overlapping tiles of the model's patch shape)
    threshold : float in (0, 1), a patch is "good" when p_good >= threshold
    what : name of the image in error messages (e.g. its file name)

    Raises
    ------
    InputError
        Bad image, or an image smaller than one patch (the message names ``what``).
    """
    if not 0 < threshold < 1:
        raise InputError(f"threshold must be in (0, 1), got {threshold!r}")
    g = grid or PatchGrid()
    grey = as_grey(image, what)
    patch_hw = tuple(int(v) for v in model.patch_shape)
    try:
        boxes, grid_hw = grid_boxes(grey.shape, patch_hw, g)
    except InputError as exc:
        raise InputError(f"{what}: {exc}") from None
    patches = cut_grid(grey, boxes, patch_hw, what=what)
    p = np.asarray(model.predict_proba(patches), np.float64)
    return PatchPredictions(tuple(grey.shape), patch_hw, g.footprint(patch_hw), g.stride(patch_hw),
                            grid_hw, boxes, p, float(threshold), input_warnings(patches, model, what=what))


def _colour(p: np.ndarray) -> np.ndarray:
    p = np.clip(np.asarray(p, np.float64), 0, 1)[..., None]
    return (1 - p) * np.array(POOR_RGB, np.float64) + p * np.array(GOOD_RGB, np.float64)


def draw_overlay(image: object, pred: PatchPredictions, *, alpha: float = 0.45) -> np.ndarray:
    """The image with its patches coloured by p(good).

    Every pixel is blended (weight ``alpha``) with the colour of the mean p_good of the patches
    covering it, from :data:`POOR_RGB` (p = 0) to :data:`GOOD_RGB` (p = 1). When the patches do
    not overlap each gets an outline in its colour and, if it is large enough (>= 12 x 30 px),
    its p_good printed in it.

    Returns
    -------
    overlay : ndarray (H, W, 3), uint8, RGB
    """
    grey = as_grey(image)
    if grey.shape != tuple(pred.image_hw):
        raise InputError(f"image of shape {grey.shape} is not the predicted one {tuple(pred.image_hw)}")
    if not 0 <= alpha <= 1:
        raise InputError(f"alpha must be in [0, 1], got {alpha!r}")
    total = np.zeros(grey.shape)
    count = np.zeros(grey.shape)
    for (r0, c0, r1, c1), p in zip(pred.boxes, pred.p_good, strict=True):
        total[r0:r1, c0:c1] += p
        count[r0:r1, c0:c1] += 1
    mean_p = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    base = np.repeat(grey[..., None].astype(np.float64), 3, axis=2)
    blend = np.where((count > 0)[..., None], (1 - alpha) * base + alpha * _colour(mean_p), base)
    out = np.clip(np.rint(blend), 0, 255).astype(np.uint8)
    fh, fw = pred.footprint_hw
    if pred.stride_hw[0] >= fh and pred.stride_hw[1] >= fw:  # tiles (the edge row/column may overlap)
        import cv2

        for (r0, c0, r1, c1), p in zip(pred.boxes, pred.p_good, strict=True):
            colour = tuple(int(v) for v in np.rint(_colour(p)))
            out[r0, c0:c1] = out[r1 - 1, c0:c1] = colour
            out[r0:r1, c0] = out[r0:r1, c1 - 1] = colour
            if fh >= 12 and fw >= 30:
                cv2.putText(out, f"{p:.2f}", (int(c0) + 3, int(r0) + min(fh - 3, 11)), cv2.FONT_HERSHEY_SIMPLEX,
                            0.33, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def overlay_png(image: object, pred: PatchPredictions) -> bytes:
    """:func:`draw_overlay` encoded as an RGB PNG file's bytes."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(draw_overlay(image, pred), "RGB").save(buf, format="PNG")
    return buf.getvalue()


def write_overlay(path: str | Path, image: object, pred: PatchPredictions) -> Path:
    """Draw :func:`draw_overlay` and write it as an RGB PNG (atomically)."""
    from focalnav.core.imageio import write_atomic

    data = overlay_png(image, pred)
    return write_atomic(path, lambda fh: fh.write(data))


__all__ = ["GOOD_RGB", "POOR_RGB", "PatchGrid", "PatchPredictions", "as_grey", "cut_grid", "draw_overlay",
           "grid_boxes", "input_warnings", "load_model", "model_warnings", "overlay_png", "predict_patches", "write_overlay"]
