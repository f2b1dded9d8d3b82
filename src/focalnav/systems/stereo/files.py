"""The stereo system on a user's own files: fit a mapping from pairs or points, detect in a pair.

Library functions behind ``focalnav stereo fit`` and ``focalnav stereo detect``; they read
images with :func:`focalnav.core.imageio.load_image` (PNG, JPEG or .npy; colour becomes grey)
and never overwrite an existing output file.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from focalnav.core.config import load as load_config
from focalnav.core.errors import InputError
from focalnav.core.imageio import load_image
from focalnav.core.output import Outputs, check_targets
from focalnav.systems.stereo.config import (  # DEFAULT_CONFIG, USER_DEFAULTS: re-exported
    DEFAULT_CONFIG,
    USER_DEFAULTS,
    Roi,
    StereoConfig,
    check_pair,
    check_roi,
)
from focalnav.systems.stereo.detector import (
    StereoDetection,
    StereoDetector,
    calibrate_pairs,
)
from focalnav.systems.stereo.mapping import StereoMapping, fit_from_pairs, fit_mapping
from focalnav.systems.stereo.points import load_points_csv

# USER_DEFAULTS and DEFAULT_CONFIG live in config.py (fused.py needs them without importing this
# module, which builds fused detectors); they are re-exported here, where they always were.


def read_config(path: str | Path | None, **overrides) -> StereoConfig:
    """:data:`USER_DEFAULTS`, overridden by a TOML/JSON file's settings (unknown keys rejected),
    then by ``overrides`` (None: not given)."""
    from focalnav.core.config import from_mapping, to_mapping

    data = dict(USER_DEFAULTS)
    if path is not None:
        given = load_config(StereoConfig, path)  # validates the file, names bad keys
        defaults = to_mapping(StereoConfig())
        data.update({k: v for k, v in to_mapping(given).items() if v != defaults[k]})
        data.update(_file_keys(path))
    data.update({k: v for k, v in overrides.items() if v is not None})
    return from_mapping(StereoConfig, data)


def _file_keys(path: str | Path) -> dict:
    """The keys a config file sets, as written (a file may set a default value explicitly)."""
    import json
    import tomllib

    text = Path(path).read_text(encoding="utf-8")
    return json.loads(text) if Path(path).suffix == ".json" else tomllib.loads(text)


def _fresh(out: str | Path, overwrite: bool = False) -> Path:
    out = Path(out)
    if out.exists() and not overwrite:
        raise InputError(f"{out} exists; choose another --out or give --overwrite")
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
    warnings: tuple[str, ...] = ()


def fit_files(images: Sequence[str | Path], roi: Roi, out: str | Path, config: StereoConfig = DEFAULT_CONFIG,
              *, seed: int = 0, cross_validation: bool = True, overwrite: bool = False) -> FitReport:
    """Fit a mapping on obstacle-free pairs ``images = [L1, R1, L2, R2, ...]`` within ``roi``.

    The report's ``warnings`` name what looks wrong: most matches off the road plane (the ROI
    holds an obstacle), a large plane residual, a held-out error that is not ``good``."""
    if len(images) == 0 or len(images) % 2:
        raise InputError(f"give stereo pairs as LEFT RIGHT [LEFT RIGHT ...]; got {len(images)} image(s)")
    out = _fresh(out, overwrite)
    pairs = [load_pair(images[i], images[i + 1]) for i in range(0, len(images), 2)]
    check_roi(roi, pairs[0][0].shape)
    mapping, matches = fit_from_pairs(pairs, roi, config, rng=seed, cross_validation=cross_validation)
    mapping.save(out)
    return FitReport(out, mapping, len(matches), matches.n_left, matches.n_right, fit_warnings(mapping))


def fit_warnings(mapping: StereoMapping) -> tuple[str, ...]:
    """What a user should know about a fit (empty: nothing)."""
    out = []
    n = mapping.n_points
    if mapping.homography is not None and mapping.n_rejected > n:
        out.append(f"the plane check rejected {mapping.n_rejected} matches, more than the {n} it kept:"
                   " much of the ROI is not road (an obstacle?); fit on obstacle-free pairs")
    if np.isfinite(mapping.plane_rms_px) and mapping.plane_rms_px > 1.0:
        out.append(f"the training points lie {mapping.plane_rms_px:.2f} px RMS from one road plane")
    if mapping.verdict in ("usable", "poor"):
        out.append(f"held-out error {mapping.loo_px:.2f} px is {mapping.verdict} (good: <= 1 px)")
    return tuple(out)


def fit_points_file(points: str | Path, out: str | Path, config: StereoConfig = DEFAULT_CONFIG, *,
                    seed: int = 0, cross_validation: bool = True, overwrite: bool = False) -> FitReport:
    """Fit a mapping on matched points from a CSV (columns u_left, v_left, u_right, v_right)."""
    out = _fresh(out, overwrite)
    left, right = load_points_csv(points)
    mapping = fit_mapping(left, right, config, rng=seed, cross_validation=cross_validation)
    mapping.save(out)
    return FitReport(out, mapping, len(left), 0, 0, fit_warnings(mapping))


def outside_fit(roi: Roi, mapping: StereoMapping) -> float:
    """Fraction of ``roi``'s pixels outside the ROI the mapping was fitted in (0 without one):
    there the network extrapolates, and a 2-4-2 net extrapolates badly."""
    if mapping.roi is None:
        return 0.0
    x0, y0, x1, y1 = roi
    a0, b0, a1, b1 = mapping.roi
    inside = max(0, min(x1, a1) - max(x0, a0)) * max(0, min(y1, b1) - max(y0, b0))
    return 1.0 - inside / ((x1 - x0) * (y1 - y0))


#: Most of a detection ROI that may lie outside the fitted one before detect refuses it.
MAX_OUTSIDE = 0.05


def detector_for(mapping_path: str | Path, image_shape: tuple[int, int], *, roi: Roi | None = None,
                 config: StereoConfig = DEFAULT_CONFIG,
                 allow_extrapolation: bool = False) -> tuple[StereoDetector, tuple[str, ...]]:
    """The mapping's detector for images of ``image_shape`` (the remap table built once) and
    warnings. Refuses (InputError) images of another size than the fit's, an ROI more than
    :data:`MAX_OUTSIDE` outside the fitted ROI (unless ``allow_extrapolation``: then a
    warning), and a mapping that sends no ROI pixel into the left image; warns when more than
    10 % of the ROI has no valid remap."""
    mapping = StereoMapping.load(mapping_path)
    if mapping.image_shape is not None and tuple(mapping.image_shape) != tuple(image_shape):
        h, w = mapping.image_shape
        raise InputError(f"images are {image_shape[1]} x {image_shape[0]} but the mapping was fitted on"
                         f" {w} x {h} images")
    roi = roi if roi is not None else mapping.roi
    if roi is None:
        raise InputError(f"{mapping_path} stores no ROI (fitted from points): give --roi x0,y0,x1,y1")
    roi = check_roi(roi, image_shape)
    warnings = []
    out = outside_fit(roi, mapping)
    if out > MAX_OUTSIDE:
        msg = (f"{100 * out:.0f} % of the ROI {','.join(map(str, roi))} lies outside the region the mapping was"
               f" fitted in ({','.join(map(str, mapping.roi))}): the network would extrapolate")
        if not allow_extrapolation:
            raise InputError(msg + "; fit on a region covering it, or give --allow-extrapolation")
        warnings.append(msg)
    det = StereoDetector(mapping, roi, tuple(image_shape), config)
    valid = float(det.table.valid.mean())
    if valid == 0:
        raise InputError("the mapping sends no pixel of the ROI inside the left image: wrong mapping or ROI?")
    if valid < 0.9:
        warnings.append(f"{100 * (1 - valid):.0f} % of the ROI maps outside the left image (not scored)")
    return det, tuple(warnings)


def detect_files(left: str | Path, right: str | Path, mapping_path: str | Path, *, roi: Roi | None = None,
                 config: StereoConfig = DEFAULT_CONFIG, debug_dir: str | Path | None = None,
                 allow_extrapolation: bool = False) -> StereoDetection:
    """R per sub-region and the decision for one pair; ``debug_dir`` gets ``remapped.png``,
    ``right-roi.png`` and ``difference.png`` (grey levels clipped to 0..255) and the same as
    float32 ``debug.npz``; with ``score="match-lr"`` also ``pixels.png`` (the disparity check:
    255 counted as obstacle, 128 dropped as occluded road, 64 flagged but unexplained, 0 not
    flagged). The result carries the check (``.check``) with that score. Checks as
    :func:`detector_for` (its warnings are dropped here; :func:`detect_files_checked` keeps them)."""
    return detect_files_checked(left, right, mapping_path, roi=roi, config=config, debug_dir=debug_dir,
                                allow_extrapolation=allow_extrapolation)[0]


def detect_files_checked(left: str | Path, right: str | Path, mapping_path: str | Path, *, roi: Roi | None = None,
                         config: StereoConfig = DEFAULT_CONFIG, debug_dir: str | Path | None = None,
                         allow_extrapolation: bool = False, overwrite: bool = False,
                         ) -> tuple[StereoDetection, tuple[str, ...]]:
    """:func:`detect_files` with the warnings of :func:`detector_for`. A ``debug_dir`` that
    holds files is refused (before anything is read) unless ``overwrite``."""
    if debug_dir is not None:
        check_targets(folders=[debug_dir], overwrite=overwrite)
    a, b = check_pair(*load_pair(left, right))
    det, warnings = detector_for(mapping_path, a.shape, roi=roi, config=config,
                                 allow_extrapolation=allow_extrapolation)
    res = det.step(a, b, images=debug_dir is not None or config.score == "match-lr")
    if debug_dir is not None:
        write_debug(debug_dir, res, b, det.roi, overwrite=overwrite)
    return res, warnings


def _fuse_config(fuse: str, config: StereoConfig):
    """The v-disparity config of ``--fuse`` mode ``fuse`` (InputError for an unknown one, or a
    score other than match-norm: the fusion was evaluated with match-norm only)."""
    from focalnav.systems.stereo.fused import FUSE_VDISP

    if fuse not in FUSE_VDISP:
        raise InputError(f"unknown fusion {fuse!r}: choose none, {', '.join(FUSE_VDISP)}")
    if config.score != "match-norm":
        raise InputError(f"--fuse {fuse} ORs a disparity cue with the match-norm score only (stereo-robust-v5"
                         f" evaluated that); got score {config.score!r}")
    return FUSE_VDISP[fuse]


def fused_detector_for(mapping_path: str | Path, image_shape: tuple[int, int], fuse: str, *,
                       roi: Roi | None = None, config: StereoConfig = DEFAULT_CONFIG,
                       allow_extrapolation: bool = False):
    """:func:`detector_for`'s match-norm detector (same checks, same warnings) ORed with the
    v-disparity of ``fuse`` (``"vdisp"``: SGBM on the whole frame; ``"vdisp-half"``:
    :data:`~focalnav.systems.stereo.fused.HALF_VDISP`) as a
    :class:`~focalnav.systems.stereo.fused.FusedDetector`; returns it and the warnings."""
    from focalnav.systems.stereo.fused import FusedDetector

    vdisp = _fuse_config(fuse, config)
    det, warnings = detector_for(mapping_path, image_shape, roi=roi, config=config,
                                 allow_extrapolation=allow_extrapolation)
    return FusedDetector.around(det, vdisp), warnings


def detect_files_fused(left: str | Path, right: str | Path, mapping_path: str | Path, fuse: str, *,
                       roi: Roi | None = None, config: StereoConfig = DEFAULT_CONFIG,
                       allow_extrapolation: bool = False):
    """One pair through :func:`fused_detector_for`'s detector: its
    :class:`~focalnav.systems.stereo.fused.FusedDetection` (both detectors' results) and the
    warnings. No debug images (each detector has its own)."""
    _fuse_config(fuse, config)  # before anything is read
    a, b = check_pair(*load_pair(left, right))
    det, warnings = fused_detector_for(mapping_path, a.shape, fuse, roi=roi, config=config,
                                       allow_extrapolation=allow_extrapolation)
    return det.step_both(a, b), warnings


def calibrate_threshold_files(images: Sequence[str | Path], mapping_path: str | Path, *, roi: Roi | None = None,
                              config: StereoConfig = DEFAULT_CONFIG, margin: float = 0.01,
                              allow_extrapolation: bool = False) -> tuple[tuple[float, float, float], np.ndarray]:
    """T per sub-region from obstacle-free pairs ``[L1, R1, L2, R2, ...]``: each sub-region's
    lowest score less ``margin`` (:func:`calibrate_region_thresholds`). Returns the thresholds
    and the scores (pairs, 3). Each pair is scored on its own (no memory between pairs)."""
    if len(images) == 0 or len(images) % 2:
        raise InputError(f"give clear-road pairs as LEFT RIGHT [LEFT RIGHT ...]; got {len(images)} image(s)")
    if not 0 <= margin < 1:
        raise InputError(f"the margin must be in [0, 1), got {margin}")
    pairs = [load_pair(images[i], images[i + 1]) for i in range(0, len(images), 2)]
    det, _ = detector_for(mapping_path, pairs[0][0].shape, roi=roi, config=config,
                          allow_extrapolation=allow_extrapolation)
    for k, (a, _) in enumerate(pairs):
        if a.shape != pairs[0][0].shape:
            raise InputError(f"pair {k + 1} ({images[2 * k]}) is not the size of the first pair")
    return calibrate_pairs(pairs, det.table, config, margin=margin)


def map_points_file(mapping_path: str | Path, points: str | Path, out: str | Path, *,
                    overwrite: bool = False) -> np.ndarray:
    """Map left points through the mapping: reads a CSV with columns ``x_left,y_left`` (px),
    writes ``x_left,y_left,x_right,y_right`` to ``out`` (atomically). Returns the (N, 4) rows."""
    from focalnav.core.output import check_targets, write_text_atomic

    mapping = StereoMapping.load(mapping_path)
    xy = read_xy_csv(points)
    check_targets(files=[out], overwrite=overwrite)
    rows = np.c_[xy, mapping(xy)]
    text = "x_left,y_left,x_right,y_right\n" + "".join(",".join(f"{v:.4f}" for v in row) + "\n" for row in rows)
    write_text_atomic(out, text)
    return rows


def read_xy_csv(path: str | Path) -> np.ndarray:
    """(N, 2) float64 from a CSV with a header naming ``x_left`` and ``y_left`` (other columns
    ignored); a missing file, missing column, empty table or non-finite value is an InputError."""
    import csv

    path = Path(path)
    if not path.is_file():
        raise InputError(f"points file not found: {path}")
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        names = [n.strip() for n in (reader.fieldnames or [])]
        if "x_left" not in names or "y_left" not in names:
            raise InputError(f"{path}: needs columns x_left,y_left, has {','.join(names) or 'none'}")
        reader.fieldnames = names
        try:
            xy = np.array([[float(r["x_left"]), float(r["y_left"])] for r in reader], np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{path}: non-numeric point ({exc})") from None
    if xy.size == 0:
        raise InputError(f"{path}: no points")
    if not np.isfinite(xy).all():
        raise InputError(f"{path}: points must be finite (NaN or infinity found)")
    return xy.reshape(-1, 2)


@dataclass(frozen=True)
class FrameRecord:
    """One frame of sequence mode: its index and file names, scores (3,), flags (3,), the
    decision and the time of the step (s)."""

    index: int
    left: str
    right: str
    r: tuple[float, float, float]
    obstacle: tuple[bool, bool, bool]
    decision: str
    time_s: float
    #: with ``fuse``: which detector flagged each sub-region (``match-norm``, ``v-disparity`` or
    #: ``road-plane``, ``both`` or None) and v-disparity's obstacle fraction per sub-region; None without
    by: tuple[str | None, str | None, str | None] | None = None
    vdisp_fraction: tuple[float, float, float] | None = None


def sequence_pairs(left_dir: str | Path, right_dir: str | Path) -> list[tuple[Path, Path]]:
    """The image files of two folders paired by name (sorted); a file in one folder only, an
    empty or missing folder is an InputError."""
    from focalnav.core.imageio import IMAGE_SUFFIXES

    folders = [Path(left_dir), Path(right_dir)]
    names = []
    for f in folders:
        if not f.is_dir():
            raise InputError(f"{f}: no such folder")
        names.append({p.name for p in f.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()})
    only = sorted(names[0] ^ names[1])
    if only:
        raise InputError(f"{only[0]} is in one folder only: the left and right folders must hold the same file names")
    if not names[0]:
        raise InputError(f"{folders[0]}: no images (PNG, JPEG or .npy)")
    return [(folders[0] / n, folders[1] / n) for n in sorted(names[0])]


def detect_sequence(left_dir: str | Path, right_dir: str | Path, mapping_path: str | Path, *,
                    roi: Roi | None = None, config: StereoConfig = DEFAULT_CONFIG,
                    allow_extrapolation: bool = False,
                    on_frame: Callable[[FrameRecord], None] | None = None,
                    source: str | None = None, fuse: str | None = None,
                    ) -> tuple[list[FrameRecord], tuple[str, ...]]:
    """Sequence mode: one :class:`StereoDetector` (the remap table built once, the road
    correction pooled over recent frames) stepped over the pairs of two folders
    (:func:`sequence_pairs`), or of a stereo recording ``source`` (a :mod:`focalnav.io` spec:
    ``kitti:DIR:00``, ``kitti-raw:DIR``, ``euroc:DIR``; then the folders are not used);
    ``on_frame`` sees each record as it is made. Returns the records and the warnings of
    :func:`detector_for`. ``fuse`` (``"vdisp"``, ``"vdisp-half"``; None: match-norm alone):
    the :func:`fused_detector_for` detector, ``r`` match-norm's score, ``obstacle`` either
    detector's flag, and each record's ``by`` and ``vdisp_fraction``."""
    if fuse is not None:
        _fuse_config(fuse, config)  # before anything is read
    if source is not None:
        from focalnav.io import iter_stereo

        # read lazily, one pair at a time; both names are the left frame's (same frame number)
        pairs = ((Path(f.name), Path(f.name), f.left, f.right) for f in iter_stereo(source))
    else:
        pairs = ((lp, rp, *load_pair(lp, rp)) for lp, rp in sequence_pairs(left_dir, right_dir))
    det = warnings = None
    records = []
    for k, (lp, rp, a, b) in enumerate(pairs):
        if det is None:
            if fuse is not None:
                det, warnings = fused_detector_for(mapping_path, a.shape, fuse, roi=roi, config=config,
                                                   allow_extrapolation=allow_extrapolation)
            else:
                det, warnings = detector_for(mapping_path, a.shape, roi=roi, config=config,
                                             allow_extrapolation=allow_extrapolation)
        elif a.shape != det.image_shape:
            raise InputError(f"{lp} is {a.shape[1]} x {a.shape[0]}, the sequence's first frame"
                             f" {det.image_shape[1]} x {det.image_shape[0]}")
        extra = {}
        if fuse is not None:
            from focalnav.systems.stereo.fused import flagged_by

            both = det.step_both(a, b)
            res = both.detection
            extra = {"by": flagged_by(both), "vdisp_fraction": tuple(float(v) for v in both.vdisp_fraction)}
        else:
            res = det.step(a, b)
        rec = FrameRecord(k, lp.name, rp.name, tuple(float(v) for v in res.r),  # type: ignore[arg-type]
                          tuple(bool(v) for v in res.obstacle), res.decision, res.time_s,  # type: ignore[arg-type]
                          **extra)
        records.append(rec)
        if on_frame is not None:
            on_frame(rec)
    return records, warnings or ()


def sequence_csv(records: Sequence[FrameRecord]) -> str:
    """The records as CSV text: frame, left, right, r and obstacle per sub-region, decision, time_ms;
    records of a fused run (``by`` set) add ``by_<sub-region>`` (match-norm, v-disparity or
    road-plane (``--fuse plane``), both or empty) and ``vdisp_<sub-region>`` (the second
    detector's obstacle fraction) before ``decision``."""
    from focalnav.systems.stereo.config import SUBREGIONS

    fused = bool(records) and records[0].by is not None
    extra = [*(f"by_{n}" for n in SUBREGIONS), *(f"vdisp_{n}" for n in SUBREGIONS)] if fused else []
    head = ["frame", "left", "right", *(f"r_{n}" for n in SUBREGIONS), *(f"obstacle_{n}" for n in SUBREGIONS),
            *extra, "decision", "time_ms"]
    lines = [",".join(head)]
    for r in records:
        cols = [*(b or "" for b in r.by), *(f"{v:.6f}" for v in r.vdisp_fraction)] if fused else []  # type: ignore[union-attr]
        lines.append(",".join([str(r.index), r.left, r.right, *(f"{v:.6f}" for v in r.r),
                               *(str(int(o)) for o in r.obstacle), *cols, r.decision, f"{r.time_s * 1e3:.3f}"]))
    return "\n".join(lines) + "\n"


def sequence_plot(records: Sequence[FrameRecord], thresholds: Sequence[float], path: str | Path) -> Path:
    """Scores over time per sub-region with their thresholds (the paper's Fig. 10), as PNG."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from focalnav.core.output import write_atomic
    from focalnav.systems.stereo.config import SUBREGIONS

    r = np.array([rec.r for rec in records])
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, SUBREGIONS, strict=True)):
        ax.plot(r[:, k], "-", lw=1.2, label="score")
        ax.axhline(thresholds[k], color="tab:red", lw=0.8, ls="--", label=f"T = {thresholds[k]:g}")
        flagged = r[:, k] < thresholds[k]
        ax.plot(np.nonzero(flagged)[0], r[flagged, k], "x", color="tab:red", ms=4)
        if records and records[0].by is not None:  # a fused run: the second detector's own flags too
            vd = np.array([rec.by[k] not in (None, "match-norm") for rec in records])  # type: ignore[index]
            ax.plot(np.nonzero(vd)[0], r[vd, k], "^", mfc="none", color="tab:purple", ms=6, label="disparity detector")
        ax.set_ylabel(name)
        ax.legend(loc="lower left", fontsize=7)
    axes[-1].set_xlabel("frame")
    fig.suptitle("stereo detect: score per sub-region (x: obstacle)" if not records or records[0].by is None
                 else "stereo detect: match-norm score per sub-region (x: its obstacle; ^: the disparity detector's)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return write_atomic(path, lambda fh: fh.write(buf.getvalue()))


def write_debug(debug_dir: str | Path, det: StereoDetection, right: np.ndarray, roi: Roi, *,
                overwrite: bool = False) -> list[Path]:
    """The remapped left image, the right ROI and their difference as PNG and NPZ files, written
    together (:class:`focalnav.core.output.Outputs`: a folder holding files is refused unless
    ``overwrite``)."""
    import cv2

    out = Path(debug_dir)
    x0, y0, x1, y1 = roi
    images = {"remapped": det.remapped, "right-roi": right[y0:y1, x0:x1], "difference": det.difference}
    if det.check is not None:
        c = det.check
        images["pixels"] = np.select([c.counted, c.occluded, c.disagree], [255.0, 128.0, 64.0], 0.0)
    paths = []
    with Outputs(folders=[out], overwrite=overwrite) as outputs:
        for name, img in images.items():
            ok, data = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
            if not ok:  # pragma: no cover
                raise InputError(f"could not encode {name}.png")
            paths.append(outputs.write_bytes(out / f"{name}.png", data.tobytes()))
        paths.append(outputs.write_npz(out / "debug.npz", {k.replace("-", "_"): np.asarray(v, np.float32)
                                                            for k, v in images.items()}))
    return paths
