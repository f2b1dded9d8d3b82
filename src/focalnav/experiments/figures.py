"""Small helpers for experiments' figure functions: matplotlib without pyplot's global state.

Figures are made with :class:`matplotlib.figure.Figure` directly (no ``pyplot``, no GUI
backend, nothing left open), imported lazily so that importing an experiment stays cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def new_figure(width_in: float = 6.4, height_in: float = 4.0, **kwargs: Any) -> Figure:
    """A new matplotlib figure of ``width_in`` x ``height_in`` inches (constrained layout)."""
    from matplotlib.figure import Figure

    kwargs.setdefault("layout", "constrained")
    return Figure(figsize=(width_in, height_in), **kwargs)


def save_png(fig: Figure, path: str | Path, *, dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG file and return its path."""
    path = Path(path)
    fig.savefig(path, format="png", dpi=dpi)
    return path
