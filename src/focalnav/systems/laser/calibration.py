"""Laser system, calibration: the fitted map from a dot's pixel position to its distance, and the
calibration table and JSON files.

Ranging (:class:`Calibration`)
------------------------------
A table of (position px, distance m) pairs, strictly unique positions, fitted by one method:

- ``"lagrange"`` -- the paper's global Lagrange polynomial through every node (Algorithm 3,
  equation 1), faithful; it oscillates between unevenly spaced nodes;
- ``"local"`` -- piecewise cubic Lagrange: on each interval, the polynomial through the two
  nodes bracketing it and one more on each side (fewer at the table's ends);
- ``"pchip"`` -- monotone piecewise cubic Hermite (Fritsch-Carlson slopes, as SciPy's
  PchipInterpolator);
- ``"triangulation"`` -- a least-squares fit of the physical model
  ``D = h / tan(pfc * rpc + ro)`` with ``pfc = c - position`` pixels from the image centre
  (written ``D = h / tan(a * position + b)``, ``a = -rpc``, ``b = rpc * c + ro``).

Positions outside the table's span are not extrapolated: the estimate has no distance and is
flagged ``"near"`` (closer than the nearest calibrated distance) or ``"far"``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError
from focalnav.systems.laser.interpolate import (
    fit_triangulation,
    hermite_eval,
    lagrange_eval,
    local_lagrange_eval,
    pchip_slopes,
    triangulation_eval,
)

#: Ranging methods of :class:`Calibration`.
METHODS = ("lagrange", "local", "pchip", "triangulation")
#: Status of a :class:`RangeEstimate`.
STATUSES = ("ok", "near", "far", "missing")
#: Format tag of calibration JSON files.
CALIBRATION_FORMAT = "focalnav-laser-calibration"


@dataclass(frozen=True)
class RangeEstimate:
    """One dot's distance.

    Attributes
    ----------
    position : float, px in the table's convention (NaN if the dot is missing)
    distance_m : float, m; NaN unless ``status == "ok"``
    status : "ok", "near" (position beyond the nearest calibrated one), "far" (beyond the
        farthest) or "missing" (no dot)
    """

    position: float
    distance_m: float
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _check_table(positions: Any, distances: Any) -> tuple[np.ndarray, np.ndarray]:
    p = check_real_array(positions, "calibration positions", ndim=1).astype(np.float64)
    d = check_real_array(distances, "calibration distances", ndim=1).astype(np.float64)
    if p.shape != d.shape:
        raise InputError(f"calibration table: {p.size} positions but {d.size} distances")
    if p.size < 2:
        raise InputError(f"calibration table needs at least 2 points, got {p.size}")
    if np.any(d <= 0):
        raise InputError(f"calibration distances must be > 0 m, got {d[d <= 0][0]:g}")
    order = np.argsort(p, kind="stable")
    p, d = p[order], d[order]
    dup = np.nonzero(np.diff(p) == 0)[0]
    if dup.size:
        raise InputError(f"calibration table has a duplicate pixel position {p[dup[0]]:g}")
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
    """A fitted pixel-position -> distance map (see the module docstring).

    Attributes
    ----------
    method : one of :data:`METHODS`
    positions : ndarray (n,), float64, px, strictly increasing
    distances_m : ndarray (n,), float64, m
    params : tuple of float, the fitted model parameters (``(h, a, b)`` for triangulation;
        node slopes for pchip; empty otherwise)
    fit_rms : float, relative rms residual at the nodes (0 for the interpolants)
    """

    method: str
    positions: np.ndarray
    distances_m: np.ndarray
    params: tuple[float, ...] = ()
    fit_rms: float = 0.0
    local_order: int = 3

    @classmethod
    def fit(cls, positions: Any, distances_m: Any, method: str = "lagrange", *,
            local_order: int = 3) -> Calibration:
        """Fit ``method`` to the table; raises InputError for a bad table (fewer than 2 points,
        a duplicate or non-finite position, a non-positive distance) and ConfigError for an
        unknown method."""
        if method not in METHODS:
            raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
        if isinstance(local_order, bool) or not isinstance(local_order, int) or local_order < 1:
            raise ConfigError(f"local_order must be an integer >= 1, got {local_order!r}")
        p, d = _check_table(positions, distances_m)
        params: tuple[float, ...] = ()
        rms = 0.0
        if method == "pchip":
            params = tuple(float(v) for v in pchip_slopes(p, d))
        elif method == "triangulation":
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
            out = hermite_eval(self.positions, self.distances_m, np.asarray(self.params), xq)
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
            return RangeEstimate(x, math.nan, "near" if d <= 0 else "far")
        return RangeEstimate(x, d, "ok")

    def obstacle_distance(self, estimate: RangeEstimate) -> float:
        """The distance (m) a decision should use for ``estimate``: its distance when ranged,
        the nearest calibrated distance when ``"near"``, and ``inf`` (nothing in range) when
        ``"far"`` or ``"missing"``."""
        if estimate.ok:
            return estimate.distance_m
        if estimate.status == "near":
            return float(self.distances_m.min())
        return math.inf

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format": CALIBRATION_FORMAT, "version": 1, "method": self.method,
            "positions_px": [float(v) for v in self.positions],
            "distances_m": [float(v) for v in self.distances_m],
            "fit_rms": self.fit_rms}
        if self.method == "local":
            out["local_order"] = self.local_order
        if self.method == "triangulation":
            h, a, b = self.params
            out["triangulation"] = {"h_m": h, "a_rad_per_px": a, "b_rad": b}
        return out

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "calibration") -> Calibration:
        if not isinstance(data, dict):
            raise InputError(f"{where}: expected a JSON object")
        known = {"format", "version", "method", "positions_px", "distances_m", "fit_rms",
                 "local_order", "triangulation"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
        if data.get("format") != CALIBRATION_FORMAT:
            raise InputError(f"{where}: not a laser calibration file (format must be {CALIBRATION_FORMAT!r})")
        if data.get("version") != 1:
            raise InputError(f"{where}: unsupported version {data.get('version')!r}")
        for key in ("method", "positions_px", "distances_m"):
            if key not in data:
                raise InputError(f"{where}: missing key {key!r}")
        pos, dist = data["positions_px"], data["distances_m"]
        if not isinstance(pos, list) or not isinstance(dist, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos + dist):
            raise InputError(f"{where}: positions_px and distances_m must be lists of numbers")
        try:
            return cls.fit(pos, dist, data["method"], local_order=int(data.get("local_order", 3)))
        except (InputError, ConfigError) as exc:
            raise InputError(f"{where}: {exc}") from None

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the calibration as JSON (atomically); refuses to overwrite."""
        path = Path(path)
        if path.exists():
            raise InputError(f"{path} exists; choose another --out")
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Calibration:
        path = Path(path)
        text = _read_text(path, "calibration")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: invalid JSON ({exc})") from None
        return cls.from_dict(data, where=str(path))


def parse_table_csv(text: str, *, where: str = "table") -> tuple[np.ndarray, np.ndarray]:
    """Parse a calibration table: two columns ``position, distance_m`` (comma, semicolon, tab
    or spaces), an optional header line and ``#`` comments. Raises InputError naming the line
    of a non-numeric, non-finite or missing value."""
    pos, dist = [], []
    rows = []
    for lineno, raw in enumerate(io.StringIO(text), start=1):
        line = raw.split("#", 1)[0].strip()
        if line:
            rows.append((lineno, line))
    if not rows:
        raise InputError(f"{where}: empty calibration table")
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
    if not pos:
        raise InputError(f"{where}: no numeric rows")
    return np.array(pos), np.array(dist)


def read_table(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a calibration table CSV (see :func:`parse_table_csv`)."""
    path = Path(path)
    p, d = parse_table_csv(_read_text(path, "table"), where=str(path))
    _check_table(p, d)  # errors name the problem (duplicates, too few points)
    return p, d


def paper_table() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1 (pixel position, distance m), shipped as package data."""
    text = resources.files("focalnav").joinpath("data/laser_table1.csv").read_text(encoding="utf-8")
    return parse_table_csv(text, where="laser_table1.csv")


def calibrate_file(table: str | os.PathLike[str], out: str | os.PathLike[str], *,
                   method: str = "lagrange") -> Calibration:
    """``focalnav laser calibrate``: fit ``method`` to a table file and save it as JSON."""
    p, d = read_table(table)
    cal = Calibration.fit(p, d, method)
    cal.save(out)
    return cal


__all__ = ["CALIBRATION_FORMAT", "METHODS", "STATUSES", "Calibration", "RangeEstimate", "calibrate_file",
           "paper_table", "parse_table_csv", "read_table"]
