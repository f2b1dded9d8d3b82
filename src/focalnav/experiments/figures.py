"""Small helpers for experiments' figure functions: matplotlib without pyplot's global state.

Figures are made with :class:`matplotlib.figure.Figure` directly (no ``pyplot``, no GUI
backend, nothing left open), imported lazily so that importing an experiment stays cheap.
:func:`save_png` applies the report's figure rules to every figure it writes: at least
:data:`DPI` dots per inch, no text smaller than :data:`MIN_FONT_PT`, legends outside the axes
(so they never cover data), and a caption stored in the PNG (its ``Description`` text chunk),
which the report shows under the figure.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Resolution of every saved figure, dots per inch.
DPI = 150
#: Smallest font size of any text in a saved figure, points.
MIN_FONT_PT = 9.0

logger = logging.getLogger(__name__)


def new_figure(width_in: float = 6.4, height_in: float = 4.0, **kwargs: Any) -> Figure:
    """A new matplotlib figure of ``width_in`` x ``height_in`` inches (constrained layout)."""
    from matplotlib.figure import Figure

    kwargs.setdefault("layout", "constrained")
    return Figure(figsize=(width_in, height_in), **kwargs)


def enforce_style(fig: Figure, *, legends_outside: bool = True) -> None:
    """Raise every text of ``fig`` (titles, labels, tick labels, legends, annotations) to at
    least :data:`MIN_FONT_PT`, and move each axes legend to the right of its axes."""
    from matplotlib.text import Text

    fig.draw_without_rendering()  # creates the tick labels
    for ax in fig.axes:
        legend = ax.get_legend()
        if legends_outside and legend is not None:
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                          borderaxespad=0.0, fontsize=MIN_FONT_PT)
    for text in fig.findobj(Text):
        if text.get_fontsize() < MIN_FONT_PT:
            text.set_fontsize(MIN_FONT_PT)
    wrap_labels(fig, layout=False)  # the draw above placed the axes; texts are measured anew


def wrap_labels(fig: Figure, *, layout: bool = True) -> int:
    """Break each axes title wider than its axes, and each y-axis label taller than its axes,
    into lines that fit (at spaces), so text raised to :data:`MIN_FONT_PT` is not cut off at
    the figure's edge or drawn over its neighbours; constrained layout then makes room for the
    extra lines. Returns how many texts were wrapped.

    ``layout=False`` skips laying the figure out first (a full draw, seconds for a big figure)
    where the caller just did: axes keep their places, and each text is measured at its current
    font size either way."""
    if layout:
        fig.draw_without_rendering()
    wrapped = 0
    for _ in range(3):  # wrapping one text can narrow the others' axes: lay out and check again
        changed = _wrap_pass(fig)
        wrapped += changed
        if not changed:
            break
        fig.draw_without_rendering()
    return wrapped


def _wrap_pass(fig: Figure) -> int:
    import textwrap

    wrapped = 0
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        box = ax.get_window_extent()
        for text, length, room in ((ax.title, lambda b: b.width, box.width),
                                   (ax.yaxis.label, lambda b: b.height, box.height)):
            content = text.get_text()
            if not content or not text.get_visible() or room <= 0:
                continue
            size = length(text.get_window_extent())
            if size <= room:
                continue
            # characters per line in proportion to the longest line's share of the room
            chars = max(12, int(max(len(line) for line in content.split("\n")) * room / size * 0.95))
            text.set_text(textwrap.fill(content.replace("\n", " "), chars, break_on_hyphens=False,
                                        break_long_words=False))
            wrapped += 1
    return wrapped


def save_png(fig: Figure, path: str | Path, *, dpi: int = DPI, caption: str = "",
             legends_outside: bool = True) -> Path:
    """Write ``fig`` as a PNG file and return its path.

    Parameters
    ----------
    fig : Figure
    path : str or Path
        Target file (``.png``).
    dpi : int
        Resolution; raised to :data:`DPI` if lower.
    caption : str
        What the figure shows and how to read it (stored in the PNG's ``Description`` chunk;
        the report prints it under the figure). Without one a warning is logged.
    legends_outside : bool
        Move axes legends outside the axes (see :func:`enforce_style`).
    """
    path = Path(path)
    enforce_style(fig, legends_outside=legends_outside)
    for ax in fig.axes:
        if ax.axison and ax.get_visible() and not (ax.get_xlabel() and ax.get_ylabel()) \
                and not ax.images:
            logger.warning("%s: axes %r lacks an axis label (with its unit)", path.name,
                           ax.get_title())
    if not caption:
        logger.warning("%s: no caption given", path.name)
    metadata = {"Description": caption} if caption else {}
    fig.savefig(path, format="png", dpi=max(int(dpi), DPI), metadata=metadata)
    return path
