"""Where the shared real recordings are (``../shared/data/real`` beside the repository)."""

from __future__ import annotations

from pathlib import Path

import pytest

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"


@pytest.fixture
def real() -> Path:
    if not REAL.is_dir():
        pytest.skip(f"shared real recordings not found at {REAL}")
    return REAL
