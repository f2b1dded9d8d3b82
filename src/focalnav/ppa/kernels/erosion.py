"""Motion-parallax erosion steps: Algorithm 1 of the proximity paper, per window of a grid.

Program (A current frame, B previous frame):

1. ``R_a = |A - B| > t`` (sub, abs, subtract IN(t), 1-bit ADC);
2. for each window of the grid: ``R_b = R_a AND R_w`` (R_w a rectangle load), steps = 0;
   while ``GlobalOr(R_b)``: ``R_c = NOT R_b``; ``R_d`` = OR of R_c's north and east neighbours
   when steps is odd, of its south and west neighbours when even (outside the array counts
   as 0 in R_b, so 1 in R_c); ``R_b = R_b AND NOT R_d``; steps += 1.
3. The step count is the width of the widest motion edge in the window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import PPA


@dataclass(frozen=True)
class ErosionConfig:
    """Parameters of :func:`erosion_steps`."""

    threshold: int = param(10, "threshold t on |current - previous| (LSB of the 0..127 image)", ge=-128, le=127)
    grid_rows: int = param(1, "rows of the window grid (the proximity paper uses 2)", ge=1, le=64)
    grid_cols: int = param(1, "columns of the window grid (the proximity paper uses 5)", ge=1, le=64)

    def __post_init__(self) -> None:
        validate(self)


def grid_windows(height: int, width: int, rows: int, cols: int) -> list[tuple[int, int, int, int]]:
    """Cells of a rows x cols grid over an H x W array, row-major, as inclusive
    (row0, col0, row1, col1); edges at round(i * H / rows)."""
    if rows > height or cols > width:
        raise InputError(f"a {rows} x {cols} grid does not fit a {height} x {width} array")
    r_edges = [round(i * height / rows) for i in range(rows + 1)]
    c_edges = [round(j * width / cols) for j in range(cols + 1)]
    return [(r_edges[i], c_edges[j], r_edges[i + 1] - 1, c_edges[j + 1] - 1)
            for i in range(rows) for j in range(cols)]


def motion_mask(ppa: PPA, threshold: int, *, current: str = "A", previous: str = "B",
                dst: str = "R5", tmp: str = "C") -> None:
    """``dst = |current - previous| > threshold`` (Algorithm 1, line 7)."""
    ppa.sub(tmp, current, previous)
    ppa.abs(tmp, tmp)
    ppa.set_in(threshold)
    ppa.sub(tmp, tmp, "IN")
    ppa.binarise(dst, tmp)


def erosion_steps(ppa: PPA, config: ErosionConfig = ErosionConfig(), *, current: str = "A",
                  previous: str = "B", tmp: str = "C",
                  dregs: tuple[str, str, str, str] = ("R5", "R6", "R7", "R8")) -> np.ndarray:
    """Erosion step count per grid window of the motion mask of two frames (Algorithm 1):
    :func:`motion_mask` into ``dregs[0]``, then :func:`window_erosion_steps`.

    Returns
    -------
    steps : ndarray of shape (grid_rows, grid_cols) or (B, grid_rows, grid_cols), int64
        Steps until the window's motion mask is eroded away (0 for no motion).
    """
    motion_mask(ppa, config.threshold, current=current, previous=previous, dst=dregs[0], tmp=tmp)
    windows = grid_windows(ppa.config.height, ppa.config.width, config.grid_rows, config.grid_cols)
    steps = window_erosion_steps(ppa, windows, dregs=dregs)
    shape = (config.grid_rows, config.grid_cols)
    return steps.reshape(shape) if ppa.batch is None else steps.reshape(-1, *shape)


def window_erosion_steps(ppa: PPA, windows, *,
                         dregs: tuple[str, str, str, str] = ("R5", "R6", "R7", "R8")) -> np.ndarray:
    """Algorithm 1's loop (lines 8-20) for each window: ``R_b = R_a AND R_w``, then erode with
    alternating S|W and N|E steps until ``GlobalOr`` is false. ``dregs`` = (R_a: the motion
    mask, read only; R_b, R_c, R_d: temporaries).

    Returns
    -------
    steps : ndarray (n_windows,) or (B, n_windows), int64
    """
    ra, rw_b, rc, rd = dregs
    n_chips = 1 if ppa.batch is None else ppa.batch
    if ppa.fused_digital and windows:  # digital only: exact at every error level
        steps = _all_windows_fused(ppa, [tuple(w) for w in windows], ra, rw_b, rc, rd)
        return steps[0] if ppa.batch is None else steps
    steps = np.zeros((n_chips, len(windows)), np.int64)
    for k, (r0, c0, r1, c1) in enumerate(windows):
        ppa.load_rect(rw_b, r0, c0, r1, c1)
        ppa.AND(rw_b, ra, rw_b)
        done = np.zeros(n_chips, bool)
        count = 0
        while True:
            alive = np.atleast_1d(ppa.global_or(rw_b))
            done |= ~alive
            if done.all():
                break
            ppa.NOT(rc, rw_b)
            ppa.dnews(rd, rc, _erosion_directions(count), boundary=True)
            ppa.AND_NOT(rw_b, rw_b, rd)
            count += 1
            steps[~done, k] += 1
    return steps[0] if ppa.batch is None else steps


@numba.njit(cache=True, nogil=True, error_model="numpy", boundscheck=False)
def _erode_planes(sub, width, steps, last_comp):  # pragma: no cover - compiled
    """Erode each plane of ``sub`` ((P, nw, h) words of ``width`` columns, in place) as the
    program's loop does until it is empty: R_c = NOT R_b, R_d = R_c's S|W neighbours (even
    steps) or N|E ones (odd), outside set, R_b &= NOT R_d -- :func:`bits.neighbour_or`'s word
    operations. ``steps[p]``: iterations until empty; ``last_comp[p]``: R_c of its last
    iteration (all valid bits set if it was empty from the start)."""
    n_p, nw, h = sub.shape
    full = np.uint64(0xFFFFFFFFFFFFFFFF)
    rest = width % 64
    tail = full if rest == 0 else (np.uint64(1) << np.uint64(rest)) - np.uint64(1)
    top = np.uint64(1) << np.uint64((width - 1) % 64)
    one, sh = np.uint64(1), np.uint64(63)
    comp = np.empty((nw, h), np.uint64)
    d = np.empty((nw, h), np.uint64)
    # element loops only: an array assignment (a[i, :] = ..., a[p] = b) compiles numba's
    # shape-mismatch error path with its string formatting, ~8 s of cold compile
    for p in range(n_p):
        x = sub[p]
        for k in range(nw):
            m = tail if k == nw - 1 else full
            for r in range(h):
                comp[k, r] = m
        count = 0
        while True:
            alive = np.uint64(0)
            for k in range(nw):
                for r in range(h):
                    alive |= x[k, r]
            if alive == 0:
                break
            for k in range(nw):
                m = tail if k == nw - 1 else full
                for r in range(h):
                    comp[k, r] = ~x[k, r] & m
            if count % 2 == 0:  # south, then west (bits.neighbour_or's order)
                for k in range(nw):
                    for r in range(h - 1):
                        d[k, r] = comp[k, r + 1]
                    d[k, h - 1] = tail if k == nw - 1 else full
                    for r in range(h):
                        w = d[k, r] | (comp[k, r] << one)
                        if k > 0:
                            w |= comp[k - 1, r] >> sh
                        else:
                            w |= one
                        if k == nw - 1:
                            w &= tail
                        d[k, r] = w
            else:  # north, then east
                for k in range(nw):
                    d[k, 0] = tail if k == nw - 1 else full
                    for r in range(1, h):
                        d[k, r] = comp[k, r - 1]
                    for r in range(h):
                        w = d[k, r] | (comp[k, r] >> one)
                        if k < nw - 1:
                            w |= comp[k + 1, r] << sh
                        else:
                            w |= top
                        d[k, r] = w
            for k in range(nw):
                for r in range(h):
                    x[k, r] &= ~d[k, r]
            count += 1
        steps[p] = count
        for k in range(nw):
            for r in range(h):
                last_comp[p, k, r] = comp[k, r]


def _all_windows_fused(ppa: PPA, windows: list[tuple[int, int, int, int]], ra: str, rb: str,
                       rc: str, rd: str) -> np.ndarray:
    """Every window's loop at once: the windows' bits stacked (zero-padded to the largest
    window, which erodes like the zeros outside a window) and eroded plane by plane in one
    compiled call (:func:`_erode_planes`). Same steps, counts and final registers as the
    program, which runs the windows one after another.

    Returns steps (B, n_windows) int64."""
    width = ppa.config.width
    plane = bits.unpack(ppa.words[ra], width)
    n_chips, k_win = plane.shape[0], len(windows)
    hm = max(r1 - r0 + 1 for r0, _, r1, _ in windows)
    wm = max(c1 - c0 + 1 for _, c0, _, c1 in windows)
    stack = np.zeros((k_win, n_chips, hm, wm), bool)
    for k, (r0, c0, r1, c1) in enumerate(windows):
        stack[k, :, :r1 - r0 + 1, :c1 - c0 + 1] = plane[:, r0:r1 + 1, c0:c1 + 1]
    sub = bits.pack(stack.reshape(k_win * n_chips, hm, wm))
    steps = np.zeros(k_win * n_chips, np.int64)
    last_comp = np.empty_like(sub)
    _erode_planes(sub, wm, steps, last_comp)
    # each window's lock-step loop count: until its last chip's plane is empty
    iterations = steps.reshape(k_win, n_chips).max(axis=1)
    ppa.counter.add("set", k_win)
    ppa.counter.add("digital", int(k_win + 2 * iterations.sum()))
    ppa.counter.add("dnews", int(iterations.sum()))
    ppa.counter.add("global_or", int(iterations.sum() + k_win))
    # final registers: those of the last window that eroded anything (later ones leave
    # R_c and R_d alone and R_b empty): R_b empty, R_c that window's complement at its last
    # iteration (all set on chips whose plane emptied sooner), R_d its neighbour OR
    busy = np.flatnonzero(iterations)
    ppa.store_digital_words(rb, np.zeros_like(ppa.words[ra]))
    if busy.size:
        k = int(busy[-1])
        r0, c0, r1, c1 = windows[k]
        chips = slice(k * n_chips, (k + 1) * n_chips)
        comp = bits.unpack(last_comp[chips], wm)[:, :r1 - r0 + 1, :c1 - c0 + 1]
        comp[steps[chips] < iterations[k]] = True
        ppa.store_digital_words(rc, _embed(ppa, comp, windows[k], fill=True))
        ppa.store_digital_words(rd, _embed_window_dnews(ppa, rc, int(iterations[k]) - 1))
    return steps.reshape(k_win, n_chips).T.copy()


def _embed(ppa: PPA, window_plane: np.ndarray, window: tuple[int, int, int, int], *,
           fill: bool) -> np.ndarray:
    r0, c0, r1, c1 = window
    full = np.full((window_plane.shape[0], ppa.config.height, ppa.config.width), fill)
    full[:, r0:r1 + 1, c0:c1 + 1] = window_plane
    return bits.pack(full)


def _embed_window_dnews(ppa: PPA, rc: str, last_count: int) -> np.ndarray:
    return bits.neighbour_or(ppa.words[rc], ppa.config.width, _erosion_directions(last_count), True)


def _erosion_directions(step: int) -> tuple[str, str]:
    """Algorithm 1: N|E of the complement on odd steps, S|W on even ones."""
    return ("north", "east") if step % 2 == 1 else ("south", "west")


def erosion_steps_reference(current: np.ndarray, previous: np.ndarray,
                            config: ErosionConfig = ErosionConfig()) -> np.ndarray:
    """Independent reference with scipy.ndimage.binary_erosion: (grid_rows, grid_cols) steps."""
    from scipy import ndimage

    moving = np.abs(np.asarray(current, np.float32) - np.asarray(previous, np.float32)) - np.float32(config.threshold) > 0
    h, w = moving.shape
    # structures keep a pixel only if it and its (south, west) / (north, east) neighbours are set
    even = np.array([[0, 0, 0], [1, 1, 0], [0, 1, 0]], bool)
    odd = np.array([[0, 1, 0], [0, 1, 1], [0, 0, 0]], bool)
    out = np.zeros(config.grid_rows * config.grid_cols, np.int64)
    for k, (r0, c0, r1, c1) in enumerate(grid_windows(h, w, config.grid_rows, config.grid_cols)):
        region = moving[r0:r1 + 1, c0:c1 + 1]
        n = 0
        while region.any():
            region = ndimage.binary_erosion(region, structure=even if n % 2 == 0 else odd, border_value=0)
            n += 1
        out[k] = n
    return out.reshape(config.grid_rows, config.grid_cols)
