"""Matched-point files: CSV of ``u_left, v_left, u_right, v_right`` and the paper's Table 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError

POINT_COLUMNS = ("u_left", "v_left", "u_right", "v_right")
#: Largest |coordinate| a points file may hold, px (a sensor is at most a few thousand wide).
MAX_COORD_PX = 1e5
#: Fewest distinct matches a points file must hold (the 2-4-2 network has 22 weights; the
#: mapping fit needs 8 matches).
MIN_DISTINCT_MATCHES = 8


def parse_points_csv(text: str, *, source: str = "points") -> tuple[np.ndarray, np.ndarray]:
    """Matched points from CSV text: a header naming the columns ``u_left, v_left, u_right,
    v_right`` (any order; other columns are refused), then one match per line; ``#`` lines
    are comments. Coordinates must be finite and within +-MAX_COORD_PX; at least
    MIN_DISTINCT_MATCHES distinct matches. Returns (left (N, 2), right (N, 2)) float64 px."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise InputError(f"{source}: no header line (need columns {', '.join(POINT_COLUMNS)})")
    header = [h.strip().lower() for h in lines[0].split(",")]
    missing = [c for c in POINT_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{source}: missing column(s) {', '.join(missing)} in header {lines[0]!r}")
    unknown = [c for c in header if c not in POINT_COLUMNS]
    if unknown:  # a misspelt column would otherwise be dropped silently
        raise InputError(f"{source}: unknown column(s) {', '.join(unknown)} in header {lines[0]!r}"
                         f" (known: {', '.join(POINT_COLUMNS)})")
    cols = [header.index(c) for c in POINT_COLUMNS]
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        parts = ln.split(",")
        if len(parts) != len(header):
            raise InputError(f"{source}: data line {n} has {len(parts)} fields, the header {len(header)}")
        try:
            vals = [float(parts[c]) for c in cols]
        except ValueError:
            raise InputError(f"{source}: data line {n} holds a non-number: {ln!r}") from None
        if not all(np.isfinite(vals)):
            raise InputError(f"{source}: data line {n} holds NaN or infinity: {ln!r}")
        if max(abs(v) for v in vals) > MAX_COORD_PX:
            raise InputError(f"{source}: data line {n} holds a coordinate beyond"
                             f" +-{MAX_COORD_PX:g} px: {ln!r}")
        rows.append(vals)
    if not rows:
        raise InputError(f"{source}: no data lines")
    arr = np.asarray(rows, np.float64)
    n_distinct = len(np.unique(arr, axis=0))
    if n_distinct < MIN_DISTINCT_MATCHES:  # copies of one match fit anything with RMS 0
        raise InputError(f"{source}: too few matched points: {n_distinct} distinct among"
                         f" {len(arr)} lines (a mapping needs at least {MIN_DISTINCT_MATCHES})")
    return arr[:, :2].copy(), arr[:, 2:].copy()


def load_points_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """:func:`parse_points_csv` of a file (a missing or undecodable file raises InputError)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"points file not found: {path}")
    from focalnav.core.textio import read_text

    return parse_points_csv(read_text(path, what="points CSV"), source=str(path))


def paper_table1() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1: 17 matched feature points, (left (17, 2), right (17, 2)) px (u, v)."""
    from importlib.resources import files

    text = files("focalnav").joinpath("data/stereo/table1.csv").read_text(encoding="utf-8")
    return parse_points_csv(text, source="Table 1 data")
