"""Laser system, frames: one frame's two dots detected (:mod:`focalnav.systems.laser.detect`) and
each ranged with its pointer's calibration; calibrating both pointers from frames of a wall at
measured distances; reading a colour image.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.laser.calibration import (
    DEFAULT_METHOD,
    METHODS,
    POINTERS,
    Calibration,
    ImageLine,
    MethodReport,
    RangeEstimate,
    RigCalibration,
    assess_table,
    table_csv,
)
from focalnav.systems.laser.detect import (
    DotDetection,
    RobustDetectorConfig,
    detect_dots,
    detect_robust,
)


@dataclass(frozen=True)
class LaserFrame:
    """Detection and ranging of one frame.

    Attributes
    ----------
    detection : DotDetection
    left, right : RangeEstimate
    """

    detection: DotDetection
    left: RangeEstimate
    right: RangeEstimate


def range_frame(rgb: Any, calibration: RigCalibration | Calibration, *, detector: str = "robust",
                robust: RobustDetectorConfig | None = None) -> LaserFrame:
    """Detect the two dots in ``rgb`` (H, W, 3) uint8 and range each with its pointer's
    calibration (one :class:`Calibration` serves both, the right dot mirrored). The robust
    detector keeps to each pointer's image line where the calibration has one."""
    rig = calibration if isinstance(calibration, RigCalibration) else RigCalibration.mirrored(calibration)
    if detector == "robust":
        lines = rig.lines if any(ln is not None for ln in rig.lines) else None
        det = detect_robust(rgb, config=robust, lines=lines)
    else:
        det = detect_dots(rgb, detector)
    left, right = rig.estimates(det.positions)
    return LaserFrame(det, left, right)


def read_rgb(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a colour image (PNG/JPEG via Pillow, or an (H, W, 3) uint8 .npy) as (H, W, 3)
    uint8; raises InputError naming the file for a missing, corrupt or grey image."""
    from focalnav.core.imageio import decode_image_file

    path = Path(path)
    arr = decode_image_file(path)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise InputError(f"{path}: expected a colour image (H, W, 3), got shape {arr.shape}")
    if arr.dtype != np.uint8:
        raise InputError(f"{path}: expected 8-bit colour, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr[..., :3])




@dataclass(frozen=True, eq=False)
class FramesCalibration:
    """What :func:`calibrate_frames` made.

    Attributes
    ----------
    calibration : RigCalibration, each pointer's table, fit and image line
    tables : (left, right) ``(positions px, distances m)`` arrays, the tables fitted (one row
        per distance: the median over that distance's frames)
    reports : (left, right) tuples of MethodReport (leave-one-out error of every method)
    detections : tuple of DotDetection, one per frame
    """

    calibration: RigCalibration
    tables: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    reports: tuple[tuple[MethodReport, ...], tuple[MethodReport, ...]]
    detections: tuple[DotDetection, ...]


def calibrate_frames(frames: Sequence[Any], distances_m: Sequence[float], *, method: str = DEFAULT_METHOD,
                     detector: str = "robust", names: Sequence[str] | None = None,
                     robust: RobustDetectorConfig | None = None) -> FramesCalibration:
    """Calibrate both pointers from frames of a flat surface square to the robot at measured
    distances (``focalnav laser calibrate-frames``).

    Parameters
    ----------
    frames : sequence of ndarray (H, W, 3) uint8, all the same size
    distances_m : the surface's distance (m) in each frame; several frames may share one
        (their dot positions are averaged by the median)
    method : the ranging method fitted to each pointer's table
    detector : "robust" (default) or "faithful"
    names : a name per frame for messages (default ``"frame 1"``, ...)

    Each frame's two dots are detected without a calibration; each pointer's table is its
    dot's position (own-side convention) per distance, checked by
    :func:`~focalnav.systems.laser.calibration.check_table` (errors name the frames), and its
    image line is fitted to all its dots. Raises InputError for a frame count that does not
    match the distances, frames of different sizes, a non-positive distance, fewer than two
    distances where a pointer's dot was found, or a frame with no dot at all.
    """
    if method not in (*METHODS, "auto"):
        raise ConfigError(f"method must be one of {[*METHODS, 'auto']}, got {method!r}")
    frames = list(frames)
    dist = [float(d) for d in distances_m]
    names = [f"frame {k + 1}" for k in range(len(frames))] if names is None else [str(n) for n in names]
    if len(frames) != len(dist) or len(names) != len(frames):
        raise InputError(f"{len(frames)} frames but {len(dist)} distances; give one distance per frame")
    if not frames:
        raise InputError("no calibration frames given")
    for name, d in zip(names, dist, strict=True):
        if not (math.isfinite(d) and d > 0):
            raise InputError(f"{name}: distance must be a number > 0 m, got {d:g}")
    dets = []
    size = None
    for name, rgb in zip(names, frames, strict=True):
        arr = np.asarray(rgb)
        if size is None:
            size = arr.shape[:2]
        elif arr.shape[:2] != size:
            raise InputError(f"{name}: size {arr.shape[1]} x {arr.shape[0]} differs from the first frame's"
                             f" {size[1]} x {size[0]}")
        det = detect_robust(arr, config=robust) if detector == "robust" else detect_dots(arr, detector)
        if det.n_found == 0:
            raise InputError(f"{name}: no laser dot found (a calibration frame must show the dots)")
        dets.append(det)
    assert size is not None
    cals, tables, reports, lines = [], [], [], []
    for side, pointer in enumerate(POINTERS):
        pos_by_d: dict[float, list[float]] = {}
        who: dict[float, list[str]] = {}
        cols, rows = [], []
        for name, d, det in zip(names, dist, dets, strict=True):
            p = det.positions[side]
            if math.isfinite(p):
                pos_by_d.setdefault(d, []).append(p)
                who.setdefault(d, []).append(name)
                cols.append(det.left_col if side == 0 else det.right_col)
                rows.append(det.left_row if side == 0 else det.right_row)
        if len(pos_by_d) < 2:
            raise InputError(f"the {pointer} dot was found at {len(pos_by_d)} distance(s); a table needs at least 2")
        ds = np.array(sorted(pos_by_d))
        ps = np.array([float(np.median(pos_by_d[d])) for d in ds])
        labels = [f"{'+'.join(who[d])} ({d:g} m)" for d in ds]
        try:
            cals.append(Calibration.fit(ps, ds, method, rows=labels))
        except InputError as exc:
            raise InputError(f"{pointer} pointer: {exc}") from None
        tables.append((ps, ds))
        reports.append(assess_table(ps, ds))
        ok = np.isfinite(cols) & np.isfinite(rows)
        lines.append(ImageLine.fit(np.asarray(cols)[ok], np.asarray(rows)[ok]) if ok.sum() >= 2 else None)
    rig = RigCalibration(cals[0], cals[1], (lines[0], lines[1]), (int(size[1]), int(size[0])))
    return FramesCalibration(rig, (tables[0], tables[1]), (reports[0], reports[1]), tuple(dets))


def parse_distances(text: str) -> list[float]:
    """``"0.3,0.5,1"`` -> [0.3, 0.5, 1.0]; InputError naming a bad entry."""
    out = []
    for item in text.split(","):
        try:
            v = float(item)
        except ValueError:
            raise InputError(f"distance {item.strip()!r} is not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"distance {item.strip()!r} must be a number > 0 m")
        out.append(v)
    return out


def read_frame_list(path: str | os.PathLike[str]) -> tuple[list[Path], list[float]]:
    """A CSV of ``frame,distance_m`` rows (optional header, ``#`` comments); frame paths
    relative to the CSV's folder. InputError naming the line of a bad row."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such frame list") from None
    except (UnicodeDecodeError, IsADirectoryError) as exc:
        raise InputError(f"{path}: cannot read the frame list ({exc})") from None
    frames, dists = [], []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if len(cells) != 2:
            raise InputError(f"{path}, line {lineno}: expected 2 columns (frame, distance_m), got {len(cells)}")
        try:
            d = float(cells[1])
        except ValueError:
            if not frames and not dists:  # a header
                continue
            raise InputError(f"{path}, line {lineno}: distance {cells[1]!r} is not a number") from None
        if not (math.isfinite(d) and d > 0):
            raise InputError(f"{path}, line {lineno}: distance must be > 0 m, got {cells[1]!r}")
        frames.append(path.parent / cells[0])
        dists.append(d)
    if not frames:
        raise InputError(f"{path}: no frames listed")
    return frames, dists


def _plot_png(fc: FramesCalibration, side: int) -> bytes:
    """A pixel-vs-distance plot of one pointer's table and fit (PNG bytes)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    cal = fc.calibration.pointers[side]
    ps, ds = fc.tables[side]
    fig = Figure(figsize=(5, 3.6), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    x = np.linspace(ps[0], ps[-1], 400)
    ax.plot(x, cal.distance(x), lw=1, label=f"{cal.method} fit")
    ax.plot(ps, ds, "ko", ms=4, label="calibration frames")
    ax.set_xlabel("dot position (px from its own image edge)")
    ax.set_ylabel("distance (m)")
    ax.set_title(f"{POINTERS[side]} pointer", fontsize=9)
    ax.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def write_frames_calibration(fc: FramesCalibration, out_dir: str | os.PathLike[str], *,
                             overwrite: bool = False) -> list[Path]:
    """Write ``calibration.json``, ``table_left.csv``, ``table_right.csv``, ``plot_left.png``
    and ``plot_right.png`` into ``out_dir`` (made if missing), each atomically; refuses to
    replace an existing one unless ``overwrite`` (checked for all before anything is written)."""
    from focalnav.core.imageio import write_atomic, write_text_atomic

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} exists and is not a folder")
    paths = [out / "calibration.json", *(out / f"table_{p}.csv" for p in POINTERS),
             *(out / f"plot_{p}.png" for p in POINTERS)]
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise InputError(f"{existing[0]} exists; choose another --out or pass --overwrite")
    out.mkdir(parents=True, exist_ok=True)
    fc.calibration.save(paths[0], overwrite=overwrite)
    for side in range(2):
        ps, ds = fc.tables[side]
        note = ("right pointer: position = image width - 1 - column" if side else "left pointer: position = column")
        write_text_atomic(paths[1 + side], table_csv(ps, ds, comment=f"focalnav laser calibrate-frames, {note}"))
        png = _plot_png(fc, side)
        write_atomic(paths[3 + side], lambda fh, data=png: fh.write(data))
    return paths


__all__ = ["FramesCalibration", "LaserFrame", "calibrate_frames", "parse_distances", "range_frame", "read_frame_list",
           "read_rgb", "write_frames_calibration"]
