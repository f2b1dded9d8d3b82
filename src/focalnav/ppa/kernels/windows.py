"""Per-window read-out of a binary register: event counts and fill rates per receptive field.

Program, for each window (an inclusive rectangle ``(row0, col0, row1, col1)``, e.g. a cell
of :func:`~focalnav.ppa.kernels.erosion.grid_windows`), in the order given:

1. ``tmp = rect(window)`` (one rectangle load, counted as ``set``),
2. ``tmp = src AND tmp`` (one digital instruction),
3. read out: either the event read-out of ``tmp`` (the proximity paper's *EventReadout*: the
   coordinates of every set PE, 2 bytes each, counted per event plus one global OR; the count
   is the number of events, at most ``event_limit``) or one ``global_count`` of ``tmp``.

Registers: ``src`` is read only; digital ``tmp`` (default ``R11``) is overwritten and holds
the last window's ``src AND rect`` afterwards; analog registers and FLAG are not touched.

With fusion enabled (``ppa.fused_digital``, at every error level: digital operations have no
error) the loop runs as array code on the unpacked plane with the same counts, the same
instruction counts and the same final ``tmp``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import cv2
import numpy as np

from focalnav.core.errors import InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import PPA

Window = tuple[int, int, int, int]


def _check_windows(ppa: PPA, windows: Sequence[Sequence[int]]) -> tuple[Window, ...]:
    h, w = ppa.config.height, ppa.config.width
    out = []
    for k, win in enumerate(windows):
        try:
            r0, c0, r1, c1 = (int(v) for v in win)
        except (TypeError, ValueError):
            raise InputError(f"window {k}: expected (row0, col0, row1, col1), got {win!r}") from None
        if not (0 <= r0 <= r1 < h and 0 <= c0 <= c1 < w):
            raise InputError(f"window {k}: rectangle ({r0}, {c0}, {r1}, {c1}) is not inside "
                             f"the {h} x {w} array")
        out.append((r0, c0, r1, c1))
    return tuple(out)


@functools.lru_cache(maxsize=64)
def _rect_words(height: int, width: int, window: Window) -> np.ndarray:
    """Packed words (1, nw, H) of one rectangle (read-only, cached)."""
    r0, c0, r1, c1 = window
    plane = np.zeros((1, height, width), bool)
    plane[:, r0:r1 + 1, c0:c1 + 1] = True
    words = bits.pack(plane)
    words.setflags(write=False)
    return words


def window_counts(ppa: PPA, src: str, windows: Sequence[Sequence[int]], *, tmp: str = "R11",
                  use_events: bool = True, event_limit: int = 4000) -> np.ndarray:
    """Number of set PEs of digital ``src`` in each window.

    Parameters
    ----------
    ppa : PPA
        The chip (or batch of chips).
    src : str
        Digital register to count (read only).
    windows : sequence of (row0, col0, row1, col1)
        Inclusive rectangles inside the array, processed in order.
    tmp : str
        Digital temporary, distinct from ``src`` (overwritten).
    use_events : bool
        Read each window out as events (coordinates; the count is their number, capped at
        ``event_limit``) as the paper does for corners; ``False`` uses one ``global_count``.
    event_limit : int
        Most events read per window (>= 0).

    Returns
    -------
    counts : ndarray of shape (n,) or (B, n), int64
        Set PEs per window (B for a batch), in the order of ``windows``.
    """
    if tmp == src:
        raise InputError(f"window_counts needs a temporary distinct from src ({src!r})")
    for name in (src, tmp):
        if name not in ppa.words:
            raise InputError(f"unknown digital register {name!r}")
    if tmp == "FLAG":
        raise InputError("window_counts cannot use FLAG as its temporary")
    if not isinstance(event_limit, (int, np.integer)) or isinstance(event_limit, bool) or event_limit < 0:
        raise InputError(f"event_limit must be an integer >= 0, got {event_limit!r}")
    wins = _check_windows(ppa, windows)
    n_chips = 1 if ppa.batch is None else ppa.batch
    counts = np.zeros((n_chips, len(wins)), np.int64)
    if ppa.fused_digital:  # digital only: exact at every error level
        _counts_fused(ppa, src, wins, tmp, use_events, int(event_limit), counts)
    else:
        for k, (r0, c0, r1, c1) in enumerate(wins):
            ppa.load_rect(tmp, r0, c0, r1, c1)
            ppa.AND(tmp, src, tmp)
            if use_events:
                ev = ppa.events(tmp, limit=event_limit)
                ev = [ev] if ppa.batch is None else ev
                counts[:, k] = [len(e) for e in ev]
            else:
                counts[:, k] = np.atleast_1d(ppa.global_count(tmp))
    return counts[0] if ppa.batch is None else counts


def _counts_fused(ppa: PPA, src: str, wins: tuple[Window, ...], tmp: str, use_events: bool,
                  limit: int, counts: np.ndarray) -> None:
    if not wins:
        return
    h, w = ppa.config.height, ppa.config.width
    words = ppa.words[src]
    plane = bits.unpack(words, w)
    r0, c0, r1, c1 = (np.array(x, np.intp) for x in zip(*wins, strict=True))
    for b in range(plane.shape[0]):  # exact integer window sums from one integral image
        s = cv2.integral(plane[b].view(np.uint8), sdepth=cv2.CV_32S)
        counts[b] = s[r1 + 1, c1 + 1] - s[r0, c1 + 1] - s[r1 + 1, c0] + s[r0, c0]
    last = words & _rect_words(h, w, wins[-1])
    ppa.store_digital_words(tmp, last)
    n = len(wins)
    ppa.counter.add("set", n)
    ppa.counter.add("digital", n)
    if use_events:
        np.minimum(counts, limit, out=counts)
        ppa.counter.add("event", int(counts.max(axis=0).sum()))  # per window, the longest read-out
        ppa.counter.add("global_or", n)
    else:
        ppa.counter.add("global_count", n)


def window_fill_rates(ppa: PPA, src: str, windows: Sequence[Sequence[int]], *,
                      tmp: str = "R11") -> np.ndarray:
    """Fraction of set PEs of digital ``src`` per window: ``global_count / area``.

    One rectangle load, one AND and one global count per window (see :func:`window_counts`).

    Returns
    -------
    rates : ndarray of shape (n,) or (B, n), float64
        Fill rate 0..1 of each window.
    """
    wins = _check_windows(ppa, windows)
    counts = window_counts(ppa, src, wins, tmp=tmp, use_events=False)
    area = np.array([(r1 - r0 + 1) * (c1 - c0 + 1) for r0, c0, r1, c1 in wins], np.float64)
    return counts / area if wins else counts.astype(np.float64)


def window_counts_reference(mask: np.ndarray, windows: Sequence[Sequence[int]], *,
                            limit: int | None = None) -> np.ndarray:
    """Independent reference: set pixels of bool ``mask`` (H, W) per inclusive window, (n,)
    int64, optionally capped at ``limit``."""
    m = np.asarray(mask, bool)
    out = np.array([int(m[r0:r1 + 1, c0:c1 + 1].sum()) for r0, c0, r1, c1 in windows], np.int64)
    return out if limit is None else np.minimum(out, limit)
