"""The stereo system on a user's own files: fit a mapping from pairs or points, detect in a pair.

Library functions behind ``focalnav stereo fit`` and ``focalnav stereo detect``; they read
images with :func:`focalnav.core.imageio.load_image` (PNG, JPEG or .npy; colour becomes grey)
and never overwrite an existing output file.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.config import load as load_config
from focalnav.core.errors import InputError
from focalnav.core.imageio import load_image
from focalnav.systems.stereo.config import Roi, StereoConfig, check_pair, check_roi
from focalnav.systems.stereo.detector import StereoDetection, detect
from focalnav.systems.stereo.mapping import StereoMapping, fit_from_pairs, fit_mapping
from focalnav.systems.stereo.points import load_points_csv
from focalnav.systems.stereo.remap_table import build_remap_table

DEFAULT_CONFIG = StereoConfig()


def read_config(path: str | Path | None, **overrides) -> StereoConfig:
    """The config in a TOML/JSON file (unknown keys rejected), or the defaults; then ``overrides``."""
    from focalnav.core.config import replace

    config = StereoConfig() if path is None else load_config(StereoConfig, path)
    changes = {k: v for k, v in overrides.items() if v is not None}
    return replace(config, **changes) if changes else config


def _fresh(out: str | Path) -> Path:
    out = Path(out)
    if out.exists():
        raise InputError(f"{out} exists; choose another --out (nothing is overwritten)")
    if not out.parent.exists():
        raise InputError(f"cannot write {out}: folder {out.parent} does not exist")
    return out


def load_pair(left: str | Path, right: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Both images as float32 grey (H, W); different sizes raise InputError naming the files."""
    a, b = load_image(left), load_image(right)
    if a.shape != b.shape:
        raise InputError(f"{left} is {a.shape[1]} x {a.shape[0]} but {right} is {b.shape[1]} x {b.shape[0]}:"
                         " the images of a pair must be the same size")
    return a, b


@dataclass(frozen=True)
class FitReport:
    """What ``stereo fit`` did: the mapping written, its errors (px) and the matches found."""

    path: Path
    mapping: StereoMapping
    n_matches: int
    n_corners_left: int
    n_corners_right: int


def fit_files(images: Sequence[str | Path], roi: Roi, out: str | Path, config: StereoConfig = DEFAULT_CONFIG,
              *, seed: int = 0) -> FitReport:
    """Fit a mapping on obstacle-free pairs ``images = [L1, R1, L2, R2, ...]`` within ``roi``."""
    if len(images) == 0 or len(images) % 2:
        raise InputError(f"give stereo pairs as LEFT RIGHT [LEFT RIGHT ...]; got {len(images)} image(s)")
    out = _fresh(out)
    pairs = [load_pair(images[i], images[i + 1]) for i in range(0, len(images), 2)]
    check_roi(roi, pairs[0][0].shape)
    mapping, matches = fit_from_pairs(pairs, roi, config, rng=seed)
    mapping.save(out)
    return FitReport(out, mapping, len(matches), matches.n_left, matches.n_right)


def fit_points_file(points: str | Path, out: str | Path, config: StereoConfig = DEFAULT_CONFIG, *,
                    seed: int = 0) -> FitReport:
    """Fit a mapping on matched points from a CSV (columns u_left, v_left, u_right, v_right)."""
    out = _fresh(out)
    left, right = load_points_csv(points)
    mapping = fit_mapping(left, right, config, rng=seed)
    mapping.save(out)
    return FitReport(out, mapping, len(left), 0, 0)


def detect_files(left: str | Path, right: str | Path, mapping_path: str | Path, *, roi: Roi | None = None,
                 config: StereoConfig = DEFAULT_CONFIG, debug_dir: str | Path | None = None) -> StereoDetection:
    """R per sub-region and the decision for one pair; ``debug_dir`` gets ``remapped.png``,
    ``right-roi.png`` and ``difference.png`` (grey levels clipped to 0..255) and the same as
    float32 ``debug.npz``; with ``score="match-lr"`` also ``pixels.png`` (the disparity check:
    255 counted as obstacle, 128 dropped as occluded road, 64 flagged but unexplained, 0 not
    flagged). The result carries the check (``.check``) with that score."""
    mapping = StereoMapping.load(mapping_path)
    a, b = check_pair(*load_pair(left, right))
    if mapping.image_shape is not None and tuple(mapping.image_shape) != a.shape:
        h, w = mapping.image_shape
        raise InputError(f"images are {a.shape[1]} x {a.shape[0]} but the mapping was fitted on {w} x {h} images")
    roi = roi if roi is not None else mapping.roi
    if roi is None:
        raise InputError(f"{mapping_path} stores no ROI (fitted from points): give --roi x0,y0,x1,y1")
    roi = check_roi(roi, a.shape)
    table = build_remap_table(mapping, roi, a.shape)
    if not table.valid.any():
        raise InputError("the mapping sends no pixel of the ROI inside the left image: wrong mapping or ROI?")
    det = detect(a, b, table, config, images=debug_dir is not None or config.score == "match-lr")
    if debug_dir is not None:
        write_debug(debug_dir, det, b, roi)
    return det


def write_debug(debug_dir: str | Path, det: StereoDetection, right: np.ndarray, roi: Roi) -> list[Path]:
    """The remapped left image, the right ROI and their difference as PNG and NPZ files."""
    import cv2

    from focalnav.core.imageio import write_npz

    out = Path(debug_dir)
    out.mkdir(parents=True, exist_ok=True)
    x0, y0, x1, y1 = roi
    images = {"remapped": det.remapped, "right-roi": right[y0:y1, x0:x1], "difference": det.difference}
    if det.check is not None:
        c = det.check
        images["pixels"] = np.select([c.counted, c.occluded, c.disagree], [255.0, 128.0, 64.0], 0.0)
    paths = []
    for name, img in images.items():
        ok, data = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
        if not ok:  # pragma: no cover
            raise InputError(f"could not encode {name}.png")
        path = out / f"{name}.png"
        path.write_bytes(data.tobytes())
        paths.append(path)
    paths.append(write_npz(out / "debug.npz", {k.replace("-", "_"): np.asarray(v, np.float32)
                                                for k, v in images.items()}))
    return paths
