"""Static vs dynamic corners: this frame's corners masked by the previous frame's, shifted by
the egomotion and dilated (proximity paper, section III-C.3, Fig. 5).

With the egomotion ``(dx, dy)`` of :func:`~focalnav.ppa.kernels.egomotion.egomotion`
(``current(r, c) ~= previous(r - dy, c - dx)``) the previous corner mask is moved to where its
corners should be now, ``M(r, c) = previous(r - dy, c - dx)`` (0 for what comes in from beyond
the edge), dilated by ``dilate_steps`` 4-connected steps, and then

* ``static = corners AND M`` (a corner that was there, up to the dilation, in the last frame),
* ``dynamic = corners AND NOT M`` (a corner that moved differently from the global motion).

The caller counts both per receptive field with
:func:`~focalnav.ppa.kernels.windows.window_counts`.

Program (digital registers; ``corners`` and ``previous`` read only, never written):

1. shift: ``|dx|`` single-direction ``dnews`` steps (reads from the west for ``dx > 0``, from
   the east for ``dx < 0``), then ``|dy|`` (north for ``dy > 0``, south for ``dy < 0``), with
   boundary 0; the first step reads ``previous`` and writes ``shifted``, later ones work in
   place on ``shifted``;
2. dilation: per step ``dnews(dtmp, x)`` (all four directions, boundary 0) and
   ``OR(shifted, x, dtmp)``;
3. ``AND(static_dst, corners, x)``, ``AND_NOT(dynamic_dst, corners, x)``, where ``x`` is the
   last register written (``previous`` itself when the shift is 0 and ``dilate_steps`` is 0).

Batches: all chips of a batch execute one instruction stream, so the shift steps are the
union over the chips (per direction, the most any chip needs). A chip that needs fewer steps
in a direction keeps its mask for the extra ones (its own controller would not issue them;
the simulator restores that chip's ``shifted`` after the step). The counts are those of the
union stream. With fusion enabled (``ppa.fused_digital``, at every error level: digital
operations have no error) the same result, registers and counts come from array code on the
packed words.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from focalnav.core.errors import InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import DIRECTIONS, PPA


def _as_shifts(ppa: PPA, shift) -> np.ndarray:
    """(n_chips, 2) int64 shifts from (2,) or (B, 2)."""
    arr = np.asarray(shift)
    n_chips = 1 if ppa.batch is None else ppa.batch
    if arr.dtype.kind not in "iu" and not (arr.dtype.kind == "f" and np.all(np.isfinite(arr))
                                            and np.all(arr == np.round(arr))):
        raise InputError(f"shift must hold integers (dx, dy), got {shift!r}")
    arr = arr.astype(np.int64)
    if arr.shape == (2,):
        arr = np.broadcast_to(arr, (n_chips, 2))
    if arr.shape != (n_chips, 2):
        want = "(2,)" if ppa.batch is None else f"(2,) or ({n_chips}, 2)"
        raise InputError(f"shift must have shape {want}, got {np.asarray(shift).shape}")
    h, w = ppa.config.height, ppa.config.width
    if (np.abs(arr[:, 0]) >= w).any() or (np.abs(arr[:, 1]) >= h).any():
        raise InputError(f"shift {arr.tolist()} moves everything out of the {h} x {w} array")
    return arr


def shift_plan(shifts: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The union step stream of (n_chips, 2) shifts: (direction read, which chips take the
    step (n_chips,) bool) per dnews, x steps first (west, east), then y (north, south)."""
    plan = []
    dx, dy = shifts[:, 0], shifts[:, 1]
    for direction, amount in (("west", dx), ("east", -dx), ("north", dy), ("south", -dy)):
        for k in range(int(max(amount.max(), 0))):
            plan.append((direction, amount > k))
    return plan


def corner_motion(ppa: PPA, shift: Sequence[int] | np.ndarray, *, corners: str = "R12",
                  previous: str = "R0", static_dst: str = "R9", dynamic_dst: str = "R8",
                  dilate_steps: int = 1, tmp: tuple[str, str] = ("R7", "R6")) -> None:
    """Split this frame's corners into static and dynamic ones.

    Parameters
    ----------
    ppa : PPA
        The chip (or batch of chips).
    shift : array-like of shape (2,) or (B, 2), int
        Egomotion (dx, dy) in PE, ``current(r, c) ~= previous(r - dy, c - dx)``.
    corners : str
        This frame's corner mask (read only).
    previous : str
        The previous frame's corner mask (read only).
    static_dst, dynamic_dst : str
        Results: corners covered / not covered by the shifted, dilated previous mask.
    dilate_steps : int
        4-connected dilation steps of the shifted mask (the paper: 1).
    tmp : (str, str)
        Digital temporaries: the shifted, dilated mask and the dilation's neighbour read.
    """
    shifted, dtmp = tmp
    names = (corners, previous, static_dst, dynamic_dst, shifted, dtmp)
    for name in names:
        if name not in ppa.words or name == "FLAG":
            raise InputError(f"corner_motion needs digital registers R0-R12, got {name!r}")
    writes = (static_dst, dynamic_dst, shifted, dtmp)
    if len(set(writes)) != 4 or set(writes) & {corners, previous}:
        raise InputError(f"corner_motion's outputs and temporaries {writes} must be distinct and "
                         f"differ from corners ({corners!r}) and previous ({previous!r})")
    if not isinstance(dilate_steps, (int, np.integer)) or isinstance(dilate_steps, bool) or dilate_steps < 0:
        raise InputError(f"dilate_steps must be an integer >= 0, got {dilate_steps!r}")
    plan = shift_plan(_as_shifts(ppa, shift))
    if ppa.fused_digital:  # digital only: exact at every error level
        _corner_motion_fused(ppa, plan, int(dilate_steps), corners, previous, static_dst,
                             dynamic_dst, shifted, dtmp)
        return
    x = previous
    for direction, take in plan:
        before = ppa.words[x].copy() if not take.all() else None
        ppa.dnews(shifted, x, direction, boundary=False)
        if before is not None:  # chips that skip this step keep their mask (see module doc)
            words = ppa.words[shifted].copy()
            words[~take] = before[~take]
            ppa.store_digital_words(shifted, words)
        x = shifted
    for _ in range(dilate_steps):
        ppa.dnews(dtmp, x, DIRECTIONS, boundary=False)
        ppa.OR(shifted, x, dtmp)
        x = shifted
    ppa.AND(static_dst, corners, x)
    ppa.AND_NOT(dynamic_dst, corners, x)


def _corner_motion_fused(ppa: PPA, plan, dilate_steps: int, corners: str, previous: str,
                         static_dst: str, dynamic_dst: str, shifted: str, dtmp: str) -> None:
    width = ppa.config.width
    words = ppa.words
    x = words[previous]
    for direction, take in plan:
        new = bits.neighbour_or(x, width, (direction,), False)
        if not take.all():
            new[~take] = x[~take]
        x = new
    t = None
    for _ in range(dilate_steps):
        t = bits.neighbour_or(x, width, DIRECTIONS, False)
        x = x | t
    c = words[corners]
    static = c & x
    dynamic = c & ~x
    if plan or dilate_steps:
        ppa.store_digital_words(shifted, x)
    if t is not None:
        ppa.store_digital_words(dtmp, t)
    ppa.store_digital_words(static_dst, static)
    ppa.store_digital_words(dynamic_dst, dynamic)
    ppa.counter.add("dnews", len(plan) + dilate_steps)
    ppa.counter.add("digital", dilate_steps + 2)


def corner_motion_reference(corners: np.ndarray, previous: np.ndarray, shift: Sequence[int], *,
                            dilate_steps: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Independent reference with numpy slicing and scipy.ndimage.binary_dilation: bool (H, W)
    (static, dynamic) of one chip's corner masks and integer shift (dx, dy)."""
    from scipy import ndimage

    cur = np.asarray(corners, bool)
    prev = np.asarray(previous, bool)
    dx, dy = (int(v) for v in shift)
    h, w = prev.shape
    moved = np.zeros_like(prev)
    rs, rd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    cs, cd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    moved[rd, cd] = prev[rs, cs]
    if dilate_steps:
        cross = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], bool)
        moved = ndimage.binary_dilation(moved, structure=cross, iterations=dilate_steps, border_value=0)
    return cur & moved, cur & ~moved
