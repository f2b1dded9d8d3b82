"""Matched-point files: CSV of ``u_left, v_left, u_right, v_right`` and the paper's Table 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from focalnav.core.errors import InputError

POINT_COLUMNS = ("u_left", "v_left", "u_right", "v_right")


def parse_points_csv(text: str, *, source: str = "points") -> tuple[np.ndarray, np.ndarray]:
    """Matched points from CSV text: a header naming the columns ``u_left, v_left, u_right,
    v_right`` (any order, extra columns ignored), then one match per line; ``#`` lines are
    comments. Returns (left (N, 2), right (N, 2)) float64 px."""
    lines = [ln.strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise InputError(f"{source}: no header line (need columns {', '.join(POINT_COLUMNS)})")
    header = [h.strip().lower() for h in lines[0].split(",")]
    missing = [c for c in POINT_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{source}: missing column(s) {', '.join(missing)} in header {lines[0]!r}")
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
        rows.append(vals)
    if not rows:
        raise InputError(f"{source}: no data lines")
    arr = np.asarray(rows, np.float64)
    return arr[:, :2].copy(), arr[:, 2:].copy()


def load_points_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """:func:`parse_points_csv` of a file (a missing or undecodable file raises InputError)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"points file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text (CSV) file") from None
    return parse_points_csv(text, source=str(path))


def paper_table1() -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1: 17 matched feature points, (left (17, 2), right (17, 2)) px (u, v)."""
    from importlib.resources import files

    text = files("focalnav").joinpath("data/stereo/table1.csv").read_text(encoding="utf-8")
    return parse_points_csv(text, source="Table 1 data")
