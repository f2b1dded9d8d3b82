"""Validation of arrays handed in by users: one place for the shape, dtype and NaN checks."""

from __future__ import annotations

import numpy as np

from focalnav.core.errors import InputError


def check_real_array(values: object, what: str, *, shape: tuple[int, ...] | None = None,
                     ndim: int | None = None) -> np.ndarray:
    """Return ``values`` as an ndarray after checking it is real-valued (bool, integer or
    float), has ``shape`` / ``ndim`` if given, and holds no NaN or infinity.

    Raises
    ------
    InputError
        Naming ``what`` and the problem.
    """
    arr = np.asarray(values)
    if arr.dtype == object or np.iscomplexobj(arr) or not (
            np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InputError(f"{what}: expected a real numeric array, got dtype {arr.dtype}")
    if ndim is not None and arr.ndim != ndim:
        raise InputError(f"{what}: expected {ndim} dimensions, got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise InputError(f"{what}: expected shape {shape}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise InputError(f"{what}: contains NaN or infinite values")
    return arr
