"""Shared pieces of the environments: normalised actions, image spaces, the vehicle loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.envs import require_gymnasium

gym = require_gymnasium()
spaces = gym.spaces

OBSERVATIONS = ("features", "image", "both")


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise InputError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_positive(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number > 0, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a number > 0, got {value!r}")
    return v


def unit_box(n: int) -> Any:
    """Actions: a float32 Box in [-1, 1]^n."""
    return spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)


def image_box(height: int, width: int, channels: int) -> Any:
    """uint8 (H, W, C) images in [0, 255]."""
    return spaces.Box(0, 255, shape=(height, width, channels), dtype=np.uint8)


def clip_action(space: Any, action: Any) -> np.ndarray:
    """``action`` as a float64 array of the space's shape, clipped into it (NaN raises)."""
    try:
        a = np.asarray(action, dtype=np.float64).reshape(space.shape)
    except (TypeError, ValueError):
        raise InputError(f"action must be {space.shape[0]} numbers in [-1, 1], got {action!r}") \
            from None
    if not np.isfinite(a).all():
        raise InputError(f"action must be finite, got {a.tolist()}")
    return np.clip(a, space.low, space.high)
