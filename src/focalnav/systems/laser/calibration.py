"""Laser system, calibration: the fitted map from a dot's pixel position to its distance, one per
pointer, each pointer's image line, and the calibration table and JSON files.

Ranging (:class:`Calibration`)
------------------------------
A table of (position px, distance m) pairs -- positions unique, distances strictly monotone in
position -- fitted by one method:

- ``"lagrange"`` -- the paper's global Lagrange polynomial through every node (Algorithm 3,
  equation 1), faithful; it oscillates between unevenly spaced nodes (kept for the
  reproduction, never the default);
- ``"local"`` -- piecewise cubic Lagrange: on each interval, the polynomial through the two
  nodes bracketing it and one more on each side (fewer at the table's ends);
- ``"pchip"`` -- monotone piecewise cubic Hermite (:class:`scipy.interpolate.PchipInterpolator`);
- ``"triangulation"`` -- a least-squares fit of a pinhole camera's triangulation of a straight
  beam, ``D = 1 / (alpha * position + beta) - d0`` (exact for any camera and beam placement;
  ``d0`` is the term for the camera sitting behind the robot's front, which the model before
  issue 17's fix, ``D = h / tan(a * position + b)``, lacked:
  :func:`~focalnav.systems.laser.interpolate.fit_triangulation`).

:data:`DEFAULT_METHOD` is ``"auto"``: the method is chosen by held-out error on the table
itself -- of the robust methods (:data:`ROBUST_METHODS`), the one with the smallest
leave-one-out rms error (:func:`choose_method`; PCHIP for tables under 4 points). No single
method wins everywhere: on pinhole rigs the triangulation model averages the pixel noise
(0.1-1 % held out) where the interpolants follow it, on the paper's Table 1 (not a pinhole
curve) it is 1.7 times PCHIP's leave-one-out error; docs/laser.md has the numbers
(``python benchmarks/laser.py --accuracy``).

Positions outside the table's span are not extrapolated: the estimate has no distance and is
flagged ``"near"`` (closer than the nearest calibrated distance) or ``"far"``. Decisions fail
safe: :meth:`Calibration.obstacle_distance` gives a ``"near"`` dot distance 0 (too near: stop
and turn), never the table's first distance.

One calibration per pointer (:class:`RigCalibration`)
-----------------------------------------------------
The left and right pointer each have their own table and fit (a pointer 1 cm or 0.5 deg off
its twin ranges 16-73 % off with the twin's table), and each its own :class:`ImageLine`: a
pointer's dot moves along a fixed line in the image as the distance changes (every point of
its beam projects onto that line), fitted to the dots seen during calibration; the detector
rejects candidates off it. A dot's *position* is its column from the image edge on its own
side: ``col`` for the left dot, ``width - 1 - col`` for the right one.

Files: a JSON object ``{"format": "focalnav-laser-calibration", "version": 2, "left": {...},
"right": {...}}`` with each pointer's method, table and fit (and ``"line"``). Version 1 files
(one table, no pointers) are still read: the one table serves both pointers, the right dot's
position mirrored, as before (:meth:`RigCalibration.mirrored`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError
from focalnav.core.imageio import write_text_atomic
from focalnav.systems.laser.interpolate import (
    fit_triangulation,
    lagrange_eval,
    local_lagrange_eval,
    pchip_eval,
    triangulation_eval,
)

#: Ranging methods of :class:`Calibration`.
METHODS = ("lagrange", "local", "pchip", "triangulation")
#: The methods that do not oscillate between nodes (candidates for the default).
ROBUST_METHODS = ("local", "pchip", "triangulation")
#: The default method: per table, the robust method of smallest leave-one-out error
#: (:func:`choose_method`; see the module docstring).
DEFAULT_METHOD = "auto"
#: Status of a :class:`RangeEstimate`.
STATUSES = ("ok", "near", "far", "missing")
#: Format tag of calibration JSON files.
CALIBRATION_FORMAT = "focalnav-laser-calibration"
#: The pointers, in the order of every (left, right) pair.
POINTERS = ("left", "right")


@dataclass(frozen=True)
class RangeEstimate:
    """One dot's distance.

    Attributes
    ----------
    position : float, px in the table's convention (NaN if the dot is missing)
    distance_m : float, m; NaN unless ``status == "ok"``
    status : "ok", "near" (position beyond the nearest calibrated one, or a fit that gives
        no positive distance there), "far" (beyond the farthest) or "missing" (no dot)
    """

    position: float
    distance_m: float
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _row_names(rows: Sequence[str] | None, n: int) -> list[str]:
    if rows is None:
        return [f"row {k + 1}" for k in range(n)]
    if len(rows) != n:
        raise InputError(f"calibration table: {n} points but {len(rows)} row names")
    return [str(r) for r in rows]


def check_table(positions: Any, distances: Any, *, rows: Sequence[str] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """A calibration table, checked and sorted by position.

    Parameters
    ----------
    positions, distances : array-like (n,), px and m
    rows : names of the n rows for messages (default ``"row 1"``, ...; files pass their lines)

    Returns
    -------
    (positions, distances) : float64 arrays (n,), positions strictly increasing

    Raises
    ------
    InputError naming the offending rows: fewer than 2 points, NaN, a non-positive distance,
    duplicate positions, or distances that are not strictly monotone in position (a table
    whose pixel-vs-distance curve turns back cannot be inverted).
    """
    p = check_real_array(positions, "calibration positions", ndim=1).astype(np.float64)
    d = check_real_array(distances, "calibration distances", ndim=1).astype(np.float64)
    if p.shape != d.shape:
        raise InputError(f"calibration table: {p.size} positions but {d.size} distances")
    if p.size < 2:
        raise InputError(f"calibration table needs at least 2 points, got {p.size}")
    names = _row_names(rows, p.size)
    bad = np.nonzero(d <= 0)[0]
    if bad.size:
        raise InputError(f"calibration distances must be > 0 m, got {d[bad[0]]:g} ({names[bad[0]]})")
    order = np.argsort(p, kind="stable")
    p, d = p[order], d[order]
    names = [names[k] for k in order]
    dup = np.nonzero(np.diff(p) == 0)[0]
    if dup.size:
        k = int(dup[0])
        raise InputError(f"calibration table has a duplicate pixel position {p[k]:g}"
                         f" ({names[k]} and {names[k + 1]})")
    step = np.sign(np.diff(d))
    direction = 1.0 if d[-1] > d[0] else -1.0
    wrong = np.nonzero(step != direction)[0]
    if wrong.size:
        k = int(wrong[0])
        trend = "increase" if direction > 0 else "decrease"
        raise InputError(
            f"calibration table is not monotone: distances must strictly {trend} with the pixel"
            f" position, but {names[k]} ({p[k]:g} px, {d[k]:g} m) and {names[k + 1]}"
            f" ({p[k + 1]:g} px, {d[k + 1]:g} m) do not"
            f"{f' ({wrong.size} such pairs)' if wrong.size > 1 else ''}")
    return p, d


def _read_text(path: Path, what: str) -> str:
    """A UTF-8 text file's contents; InputError naming the file when it cannot be read."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what} file") from None
    except (UnicodeDecodeError, IsADirectoryError) as exc:
        raise InputError(f"{path}: cannot read {what} ({exc})") from None


@dataclass(frozen=True, eq=False)
class Calibration:
    """One pointer's fitted pixel-position -> distance map (see the module docstring).

    Attributes
    ----------
    method : one of :data:`METHODS`
    positions : ndarray (n,), float64, px, strictly increasing
    distances_m : ndarray (n,), float64, m, strictly monotone
    params : tuple of float, the fitted model parameters (``(alpha, beta, d0)`` for triangulation;
        empty otherwise)
    fit_rms : float, relative rms residual at the nodes (0 for the interpolants)
    local_order : int, degree of the local Lagrange pieces
    """

    method: str
    positions: np.ndarray
    distances_m: np.ndarray
    params: tuple[float, ...] = ()
    fit_rms: float = 0.0
    local_order: int = 3

    @classmethod
    def fit(cls, positions: Any, distances_m: Any, method: str = DEFAULT_METHOD, *,
            local_order: int = 3, rows: Sequence[str] | None = None) -> Calibration:
        """Fit ``method`` (or ``"auto"``: :func:`choose_method`) to the table; raises
        InputError for a bad table (see :func:`check_table`; ``rows`` names its rows) and
        ConfigError for an unknown method."""
        if method == "auto":
            p, d = check_table(positions, distances_m, rows=rows)
            method = choose_method(p, d)
        if method not in METHODS:
            raise ConfigError(f"method must be one of {[*METHODS, 'auto']}, got {method!r}")
        if isinstance(local_order, bool) or not isinstance(local_order, int) or local_order < 1:
            raise ConfigError(f"local_order must be an integer >= 1, got {local_order!r}")
        p, d = check_table(positions, distances_m, rows=rows)
        params: tuple[float, ...] = ()
        rms = 0.0
        if method == "triangulation":
            tri, rms = fit_triangulation(p, d)
            params = tri
        p.flags.writeable = False
        d.flags.writeable = False
        return cls(method, p, d, params, rms, local_order)

    @property
    def span(self) -> tuple[float, float]:
        """(smallest, largest) calibrated position (px)."""
        return float(self.positions[0]), float(self.positions[-1])

    @property
    def near_at_low(self) -> bool:
        """Whether small positions mean near obstacles (distance grows with position)."""
        return bool(self.distances_m[-1] >= self.distances_m[0])

    @property
    def nearest_m(self) -> float:
        """The nearest calibrated distance (m)."""
        return float(self.distances_m.min())

    def distance(self, positions: Any) -> np.ndarray:
        """Distance (m) at ``positions`` (any shape, px); NaN outside the calibrated span and
        where a position is NaN (see :meth:`estimate` for the flags)."""
        x = np.asarray(positions, dtype=np.float64)
        if x.dtype == object or not np.issubdtype(x.dtype, np.floating):
            raise InputError("positions must be numbers")
        lo, hi = self.span
        inside = np.isfinite(x) & (x >= lo) & (x <= hi)
        xq = np.where(inside, x, lo)
        if self.method == "lagrange":
            out = lagrange_eval(self.positions, self.distances_m, xq)
        elif self.method == "local":
            out = local_lagrange_eval(self.positions, self.distances_m, xq, order=self.local_order)
        elif self.method == "pchip":
            out = pchip_eval(self.positions, self.distances_m, xq)
        else:
            out = triangulation_eval(self.params, xq)  # type: ignore[arg-type]
        return np.where(inside, out, np.nan)

    def estimate(self, position: float) -> RangeEstimate:
        """The flagged distance of one dot at ``position`` (px; NaN = no dot)."""
        x = float(position)
        if math.isnan(x):
            return RangeEstimate(x, math.nan, "missing")
        lo, hi = self.span
        if x < lo or x > hi:
            low_side = x < lo
            near = low_side == self.near_at_low
            return RangeEstimate(x, math.nan, "near" if near else "far")
        d = float(self.distance(np.array([x]))[0])
        if not (math.isfinite(d) and d > 0):  # a global polynomial can swing below zero
            return RangeEstimate(x, math.nan, "near" if not d > 0 else "far")
        return RangeEstimate(x, d, "ok")

    def obstacle_distance(self, estimate: RangeEstimate) -> float:
        """The distance (m) a decision should use for ``estimate``, failing safe: its distance
        when ranged; 0 when ``"near"`` (nearer than anything calibrated, or a fit that gives
        no positive distance: too near, stop and turn -- never the table's first distance,
        which may lie beyond the stop threshold); ``inf`` (nothing in range on that side)
        when ``"far"`` or ``"missing"``."""
        if estimate.ok:
            return estimate.distance_m
        if estimate.status == "near":
            return 0.0
        return math.inf

    # ------------------------------------------------------------------ dicts
    def to_dict(self) -> dict[str, Any]:
        """One pointer's entry of a calibration file."""
        out: dict[str, Any] = {
            "method": self.method,
            "positions_px": [float(v) for v in self.positions],
            "distances_m": [float(v) for v in self.distances_m],
            "fit_rms": self.fit_rms}
        if self.method == "local":
            out["local_order"] = self.local_order
        if self.method == "triangulation":
            alpha, beta, d0 = self.params
            out["triangulation"] = {"model": "D = 1 / (alpha * position + beta) - d0",
                                    "alpha_per_m_px": alpha, "beta_per_m": beta, "d0_m": d0}
        return out

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "calibration",
                  extra_keys: Sequence[str] = ()) -> Calibration:
        """Read one pointer's entry (the keys of :meth:`to_dict`; ``extra_keys`` allowed and
        ignored)."""
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a JSON object")
        known = {"method", "positions_px", "distances_m", "fit_rms", "local_order", "triangulation",
                 *extra_keys}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
        for key in ("method", "positions_px", "distances_m"):
            if key not in data:
                raise InputError(f"{where}: missing key {key!r}")
        pos, dist = data["positions_px"], data["distances_m"]
        if not isinstance(pos, list) or not isinstance(dist, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos + dist):
            raise InputError(f"{where}: positions_px and distances_m must be lists of numbers")
        order = data.get("local_order", 3)
        if isinstance(order, bool) or not isinstance(order, int):
            raise InputError(f"{where}: local_order must be an integer, got {order!r}")
        try:
            return cls.fit(pos, dist, data["method"], local_order=order)
        except (InputError, ConfigError) as exc:
            raise InputError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class ImageLine:
    """The image line a pointer's dot moves along, ``(col, row) = point + s * direction``.

    Attributes
    ----------
    point : (col, row), px, a point of the line (the mean of the fitted dots)
    direction : (dcol, drow), unit vector
    rms_px : float, rms distance of the fitted dots from the line (px)
    tolerance_px : float, candidates farther than this from the line are not this pointer's dot
    """

    point: tuple[float, float]
    direction: tuple[float, float]
    rms_px: float
    tolerance_px: float

    @classmethod
    def fit(cls, cols: Any, rows: Any, *, min_tolerance_px: float = 4.0) -> ImageLine:
        """Total-least-squares line through the dots ``(cols, rows)`` (n >= 2, not all at one
        point); tolerance ``max(min_tolerance_px, 4 * rms)``."""
        c = check_real_array(cols, "line columns", ndim=1).astype(np.float64)
        r = check_real_array(rows, "line rows", ndim=1).astype(np.float64)
        if c.shape != r.shape or c.size < 2:
            raise InputError(f"an image line needs at least 2 dots with a column and a row, got {c.size}")
        pts = np.column_stack([c, r])
        mean = pts.mean(axis=0)
        _, s, vt = np.linalg.svd(pts - mean, full_matrices=False)
        if s[0] < 1e-9:
            raise InputError("an image line needs dots at two different places (all were at one point)")
        direction = vt[0] / np.linalg.norm(vt[0])
        if direction[0] < 0:
            direction = -direction
        normal = np.array([-direction[1], direction[0]])
        rms = float(np.sqrt(np.mean(((pts - mean) @ normal) ** 2)))
        return cls((float(mean[0]), float(mean[1])), (float(direction[0]), float(direction[1])),
                   rms, float(max(min_tolerance_px, 4.0 * rms)))

    def offset(self, cols: Any, rows: Any) -> np.ndarray:
        """Distance (px) of points ``(cols, rows)`` (same shape) from the line."""
        dc = np.asarray(cols, np.float64) - self.point[0]
        dr = np.asarray(rows, np.float64) - self.point[1]
        return np.abs(dc * -self.direction[1] + dr * self.direction[0])

    def to_dict(self) -> dict[str, Any]:
        return {"point_colrow_px": list(self.point), "direction_colrow": list(self.direction),
                "rms_px": self.rms_px, "tolerance_px": self.tolerance_px}

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "line") -> ImageLine:
        keys = {"point_colrow_px", "direction_colrow", "rms_px", "tolerance_px"}
        if not isinstance(data, dict) or set(data) != keys:
            raise InputError(f"{where}: a line needs exactly the keys {', '.join(sorted(keys))}")
        try:
            point = tuple(float(v) for v in data["point_colrow_px"])
            direction = np.array([float(v) for v in data["direction_colrow"]])
            rms, tol = float(data["rms_px"]), float(data["tolerance_px"])
        except (TypeError, ValueError):
            raise InputError(f"{where}: line values must be numbers") from None
        norm = float(np.linalg.norm(direction)) if direction.size == 2 else 0.0
        if len(point) != 2 or not (math.isfinite(norm) and norm > 0) or not all(map(math.isfinite, point)) \
                or not (math.isfinite(tol) and tol > 0) or not (math.isfinite(rms) and rms >= 0):
            raise InputError(f"{where}: a line needs a finite point, a non-zero direction and a tolerance > 0")
        direction = direction / norm
        return cls((point[0], point[1]), (float(direction[0]), float(direction[1])), rms, tol)


@dataclass(frozen=True, eq=False)
class RigCalibration:
    """Both pointers' calibrations (see the module docstring).

    Attributes
    ----------
    left, right : Calibration, each pointer's own table and fit (positions in the own-side
        convention)
    lines : (left, right) ImageLine or None each, the dot's image line (None: not fitted,
        e.g. from a table file)
    image_size : (width, height) px the calibration frames had, or None
    """

    left: Calibration
    right: Calibration
    lines: tuple[ImageLine | None, ImageLine | None] = (None, None)
    image_size: tuple[int, int] | None = None

    @classmethod
    def mirrored(cls, calibration: Calibration) -> RigCalibration:
        """One table for both pointers (the right dot's position mirrored): the version-1
        file and a symmetric rig."""
        return cls(calibration, calibration)

    @property
    def pointers(self) -> tuple[Calibration, Calibration]:
        return self.left, self.right

    @property
    def method(self) -> str:
        """The pointers' method (``"left/right"`` when they differ)."""
        return self.left.method if self.left.method == self.right.method else f"{self.left.method}/{self.right.method}"

    @property
    def distances_m(self) -> np.ndarray:
        """All calibrated distances of both pointers (m, sorted, unique)."""
        return np.union1d(self.left.distances_m, self.right.distances_m)

    def estimates(self, positions: tuple[float, float]) -> tuple[RangeEstimate, RangeEstimate]:
        """(left, right) estimates of the dots at ``positions`` (own-side convention, NaN = none)."""
        return self.left.estimate(positions[0]), self.right.estimate(positions[1])

    def obstacle_distances(self, estimates: tuple[RangeEstimate, RangeEstimate]) -> tuple[float, float]:
        """(left, right) fail-safe decision distances (m; see :meth:`Calibration.obstacle_distance`)."""
        return self.left.obstacle_distance(estimates[0]), self.right.obstacle_distance(estimates[1])

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": CALIBRATION_FORMAT, "version": 2}
        if self.image_size is not None:
            out["image_size_px"] = list(self.image_size)
        for name, cal, line in zip(POINTERS, self.pointers, self.lines, strict=True):
            entry = cal.to_dict()
            if line is not None:
                entry["line"] = line.to_dict()
            out[name] = entry
        return out

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "calibration") -> RigCalibration:
        """Read a version-2 file's object, or a version-1 one (one table: both pointers)."""
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a JSON object")
        if data.get("format") != CALIBRATION_FORMAT:
            raise InputError(f"{where}: not a laser calibration file (format must be {CALIBRATION_FORMAT!r})")
        version = data.get("version")
        if version == 1:
            body = {k: v for k, v in data.items() if k not in ("format", "version")}
            return cls.mirrored(Calibration.from_dict(body, where=where))
        if version != 2:
            raise InputError(f"{where}: unsupported version {version!r} (1 or 2)")
        known = {"format", "version", "image_size_px", *POINTERS}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
        cals, lines = [], []
        for name in POINTERS:
            if name not in data:
                raise InputError(f"{where}: missing key {name!r} (each pointer has its own calibration)")
            entry = data[name]
            cals.append(Calibration.from_dict(entry, where=f"{where}, {name}", extra_keys=("line",)))
            lines.append(ImageLine.from_dict(entry["line"], where=f"{where}, {name} line")
                         if "line" in entry else None)
        size = data.get("image_size_px")
        if size is not None:
            if not (isinstance(size, list) and len(size) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
                raise InputError(f"{where}: image_size_px must be [width, height], positive integers")
            size = (size[0], size[1])
        return cls(cals[0], cals[1], (lines[0], lines[1]), size)

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the calibration as JSON, atomically; refuses an existing file unless
        ``overwrite``."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise InputError(f"{path} exists; choose another --out or pass --overwrite")
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> RigCalibration:
        path = Path(path)
        text = _read_text(path, "calibration")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: invalid JSON ({exc})") from None
        return cls.from_dict(data, where=str(path))


# ---------------------------------------------------------------------- table quality
def loo_errors(positions: np.ndarray, distances: np.ndarray, method: str) -> np.ndarray:
    """Relative errors of ``method`` at each inner node of a table when it is held out and the
    method refitted on the others (the end nodes are kept: nothing may be extrapolated); NaN
    where the refitted method gives no distance. Shape (n - 2,)."""
    p, d = check_table(positions, distances)
    errs = []
    for k in range(1, len(p) - 1):
        keep = np.arange(len(p)) != k
        try:
            est = Calibration.fit(p[keep], d[keep], method).estimate(float(p[k]))
        except InputError:  # too few points left for the method (triangulation needs 3)
            errs.append(np.nan)
            continue
        errs.append((est.distance_m - d[k]) / d[k] if est.ok else np.nan)
    return np.array(errs)


def overshoot(cal: Calibration, *, samples: int = 200) -> float:
    """Largest distance (m) by which the curve leaves ``[min, max]`` of the two nodes around
    it, over all intervals (0 for a curve that never does)."""
    worst = 0.0
    p, d = cal.positions, cal.distances_m
    for k in range(len(p) - 1):
        x = np.linspace(p[k], p[k + 1], samples)
        y = cal.distance(x)
        lo, hi = min(d[k], d[k + 1]), max(d[k], d[k + 1])
        worst = max(worst, float(np.nanmax(np.maximum(lo - y, y - hi))))
    return worst


def choose_method(positions: Any, distances: Any) -> str:
    """The robust method (:data:`ROBUST_METHODS`) with the smallest leave-one-out rms error on
    this table (a method that leaves a held-out node without a distance counts as infinite);
    ``"pchip"`` for tables of fewer than 4 points (too few to hold one out and fit three
    parameters)."""
    p, d = check_table(positions, distances)
    if len(p) < 4:
        return "pchip"
    best, best_err = "pchip", math.inf
    for method in ROBUST_METHODS:
        loo = loo_errors(p, d, method)
        err = math.inf if np.isnan(loo).any() else float(np.sqrt(np.mean(loo ** 2)))
        if err < best_err:
            best, best_err = method, err
    return best


@dataclass(frozen=True)
class MethodReport:
    """How one method fits one table.

    Attributes
    ----------
    method : str
    loo_rms_pct, loo_max_pct : float, %, leave-one-out relative error (rms, largest) over the
        inner nodes; NaN where a held-out node got no distance (then ``loo_failed`` > 0)
    loo_failed : int, held-out nodes the refitted method gave no distance for
    monotone : bool, the curve is monotone over the span like the table
    overshoot_m : float, m, how far it leaves its two nodes' range between nodes
    fit_rms_pct : float, %, residual at the nodes (the triangulation fit; 0 otherwise)
    warnings : tuple of str
    """

    method: str
    loo_rms_pct: float
    loo_max_pct: float
    loo_failed: int
    monotone: bool
    overshoot_m: float
    fit_rms_pct: float
    warnings: tuple[str, ...]


#: Overshoot beyond which a method "oscillates": this fraction of the table's distance span.
OSCILLATION_FRAC = 0.01


def assess_table(positions: Any, distances: Any, *, methods: Sequence[str] = METHODS,
                 samples: int = 100) -> tuple[MethodReport, ...]:
    """Leave-one-out error, monotonicity and oscillation of each method on one table (what
    ``focalnav laser calibrate`` reports). A method is *non-monotone* when its curve turns
    back anywhere inside the span (``samples`` points per interval) and *oscillates* when it
    leaves its two nodes' range by more than :data:`OSCILLATION_FRAC` of the table's distance
    span; both give a warning, as does a leave-one-out node without a distance."""
    p, d = check_table(positions, distances)
    span = float(d.max() - d.min())
    direction = 1.0 if d[-1] > d[0] else -1.0
    out = []
    for method in methods:
        cal = Calibration.fit(p, d, method)
        loo = loo_errors(p, d, method) if len(p) > 2 else np.zeros(0)
        failed = int(np.isnan(loo).sum())
        fin = loo[np.isfinite(loo)]
        rms = float(100 * np.sqrt(np.mean(fin ** 2))) if fin.size else math.nan
        worst = float(100 * np.max(np.abs(fin))) if fin.size else math.nan
        x = np.concatenate([np.linspace(p[k], p[k + 1], samples, endpoint=False) for k in range(len(p) - 1)]
                           + [p[-1:]])
        y = cal.distance(x)
        steps = np.diff(y) * direction
        monotone = bool(np.all(np.isfinite(y)) and np.all(steps >= -1e-12 * max(span, 1e-12)))
        over = overshoot(cal, samples=samples)
        warns = []
        if not monotone:
            k = int(np.argmax(~(steps >= -1e-12 * max(span, 1e-12)) | ~np.isfinite(steps)))
            warns.append(f"{method}: not monotone inside the table's span (turns back near {x[k]:.1f} px);"
                         " a distance there can belong to two positions")
        if over > OSCILLATION_FRAC * span:
            warns.append(f"{method}: oscillates between nodes (leaves its two nodes' range by up to {over:.3g} m)")
        if np.any(np.isfinite(y) & (y <= 0)):
            warns.append(f"{method}: gives distances <= 0 m inside the span")
        if failed:
            warns.append(f"{method}: {failed} held-out node(s) got no distance")
        out.append(MethodReport(method, rms, worst, failed, monotone, over, 100 * cal.fit_rms, tuple(warns)))
    return tuple(out)


# ---------------------------------------------------------------------- table files
#: Most points a calibration table may hold (leave-one-out checks of every method grow with the
#: square of the points: 2000 took 44 s and then ranged wrongly).
MAX_TABLE_ROWS = 200


def parse_table_csv(text: str, *, where: str = "table") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Parse a calibration table: two columns ``position, distance_m`` (comma, semicolon, tab
    or spaces), an optional header line and ``#`` comments. Raises InputError naming the line
    of a non-numeric, non-finite or missing value.

    Returns ``(positions, distances, row_names)`` with ``row_names`` like ``"line 3"``."""
    pos, dist, names = [], [], []
    rows = []
    for lineno, raw in enumerate(io.StringIO(text), start=1):
        line = raw.split("#", 1)[0].strip()
        if line:
            rows.append((lineno, line))
    if not rows:
        raise InputError(f"{where}: empty calibration table")
    if len(rows) > MAX_TABLE_ROWS + 1:  # + a header; the leave-one-out checks are O(n^2) fits
        raise InputError(f"{where}: {len(rows)} rows, more than the {MAX_TABLE_ROWS} points a"
                         " calibration table may hold (the paper's has 12)")
    for k, (lineno, line) in enumerate(rows):
        dialect = "," if "," in line else ";" if ";" in line else None
        cells = next(csv.reader([line], delimiter=dialect)) if dialect else line.split()
        cells = [c.strip() for c in cells if c.strip() != ""]
        if len(cells) != 2:
            raise InputError(f"{where}, line {lineno}: expected 2 columns (position, distance_m), got {len(cells)}")
        try:
            p, d = float(cells[0]), float(cells[1])
        except ValueError:
            if k == 0:  # a header
                continue
            raise InputError(f"{where}, line {lineno}: non-numeric value in {line!r}") from None
        if not (math.isfinite(p) and math.isfinite(d)):
            raise InputError(f"{where}, line {lineno}: non-finite value in {line!r}")
        pos.append(p)
        dist.append(d)
        names.append(f"line {lineno}")
    if not pos:
        raise InputError(f"{where}: no numeric rows")
    return np.array(pos), np.array(dist), names


def read_table(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read and check a calibration table CSV (see :func:`parse_table_csv`, :func:`check_table`;
    errors name the file and its lines). Returns (positions, distances) in file order."""
    path = Path(path)
    p, d, names = parse_table_csv(_read_text(path, "table"), where=str(path))
    try:
        check_table(p, d, rows=names)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return p, d


def table_csv(positions: np.ndarray, distances: np.ndarray, *, comment: str = "") -> str:
    """A table as the CSV :func:`read_table` reads (header, optional ``#`` comment lines)."""
    lines = [f"# {c}" for c in comment.splitlines()] + ["position_px,distance_m"]
    lines += [f"{float(p)!r},{float(d)!r}" for p, d in zip(positions, distances, strict=True)]
    return "\n".join(lines) + "\n"


def paper_table() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1 (pixel position, distance m), shipped as package data."""
    text = resources.files("focalnav").joinpath("data/laser_table1.csv").read_text(encoding="utf-8")
    p, d, _ = parse_table_csv(text, where="laser_table1.csv")
    return p, d


@dataclass(frozen=True, eq=False)
class TableCalibration:
    """What ``focalnav laser calibrate`` made: the calibration written and each table's report.

    Attributes
    ----------
    calibration : RigCalibration
    reports : (left, right) tuples of MethodReport (the same object twice for one table)
    """

    calibration: RigCalibration
    reports: tuple[tuple[MethodReport, ...], tuple[MethodReport, ...]]


def calibrate_file(table: str | os.PathLike[str], out: str | os.PathLike[str], *,
                   method: str = DEFAULT_METHOD, right_table: str | os.PathLike[str] | None = None,
                   overwrite: bool = False) -> TableCalibration:
    """``focalnav laser calibrate``: fit ``method`` to a table file (the left pointer's, and
    the right's from ``right_table``; one table serves both when it is not given) and save the
    calibration as a version-2 JSON file; each table is assessed by :func:`assess_table`."""
    if method not in (*METHODS, "auto"):
        raise ConfigError(f"method must be one of {[*METHODS, 'auto']}, got {method!r}")
    out = Path(out)
    if out.exists() and not overwrite:
        raise InputError(f"{out} exists; choose another --out or pass --overwrite")
    tables = [read_table(table)] + ([read_table(right_table)] if right_table is not None else [])
    cals = [Calibration.fit(p, d, method) for p, d in tables]
    reports = [assess_table(p, d) for p, d in tables]
    if len(cals) == 1:
        rig, reps = RigCalibration.mirrored(cals[0]), (reports[0], reports[0])
    else:
        rig, reps = RigCalibration(cals[0], cals[1]), (reports[0], reports[1])
    rig.save(out, overwrite=overwrite)
    return TableCalibration(rig, reps)


__all__ = ["CALIBRATION_FORMAT", "DEFAULT_METHOD", "METHODS", "OSCILLATION_FRAC", "POINTERS", "ROBUST_METHODS",
           "STATUSES", "Calibration", "ImageLine", "MethodReport", "RangeEstimate", "RigCalibration",
           "TableCalibration", "assess_table", "calibrate_file", "check_table", "choose_method", "loo_errors", "overshoot",
           "paper_table", "parse_table_csv", "read_table", "table_csv"]
