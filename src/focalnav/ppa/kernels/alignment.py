"""Key-frame image-alignment visual odometry on the chip (Bose et al. 2017; the VO paper 2.2.1).

Each frame is captured in HDR (``capture_hdr``) and turned into a binary edge image
(:func:`~focalnav.ppa.kernels.edges.edges`: neighbour differences, abs, threshold, isolated
points removed). The edge image ``E`` is aligned with a stored key-frame edge image ``K`` by a
transform ``T = (tx, ty, r, s)``: ``s`` scale steps, then ``r`` rotation steps (two skews),
then an integer translation ``(tx, ty)`` (PE). The warped image is ``W_T(E)`` and the alignment
strength is ``count(W_T(E) AND K) / count(K)``.

Search (per frame, starting from the previous frame's ``T``): each iteration tests the four
opposite pairs -- ``tx +- 1`` (right/left), ``ty +- 1`` (down/up), ``r +- 1`` (clockwise /
anticlockwise), ``s +- 1`` (up/down scale) -- in that order, and moves to the better of a pair
if it beats the current strength (ties: the ``+`` side). Iterations stop when no pair moves or
after ``iterations``. A new key-frame (the current edges) is taken when the strength falls
below ``min_strength`` or the transform passes a limit (``max_shift`` PE, ``max_rotation_steps``,
``max_scale_steps``), as in REFERENCE.md (30 px, 30 rotation steps, 16 scale steps).

Warps are exact sequences of masked one-PE shifts, the way the chip moves binary images:
``load_rect(M, band)``, ``dnews(S, X, dir)`` and ``MUX(X, M, S, X)`` (3 instructions) shift the
rows (or columns) of one band by one PE with zeros entering at the array edge. With the PE
offsets from the array centre ``x = c + 0.5 - W/2``, ``y = r + 0.5 - H/2``:

- scale by ``s`` steps (magnification ``1 + s * scale_step``): level ``m = 1..`` moves every
  column with ``|x| >= (m - 0.5) / (|s| scale_step)`` one PE outwards (``s > 0``) or inwards,
  then the same for rows; column x ends up moved by ``round(|s| scale_step |x|)``;
- rotate by ``r`` steps (angle ``r * rotation_step`` rad, clockwise on the image): a horizontal
  skew, row y moved by ``-round(a y)`` along x (``a = r * rotation_step``), then a vertical skew,
  column x moved by ``round(a x)`` along y, each built level by level like the scale;
- translate: ``tx`` dnews reads from the west (``tx > 0``) or east, ``ty`` from the north or
  south: ``out(r, c) = in(r - ty, c - tx)``.

So ``W_T(E)(p) = E(p - t)`` for a pure translation, and the image motion of the content from
the key-frame to the current frame is ``u = (-tx, -ty)`` (PE; column, row).

The alignment is digital, and digital instructions are exact at every error level, so the
fused array code (precomputed index maps for each ``(r, s)``, slicing for translations, the
same instruction counts) is used at every level unless ``fused=False``; it equals the
instruction-by-instruction program exactly (tested). Registers: ``A`` the HDR image (B, C
edge temporaries), ``R1`` current edges (R2, R3 edge temporaries), ``R5`` key-frame edges,
``R6`` the scaled and rotated current edges, ``R7`` the translated candidate, ``R4``, ``R8``,
``R9`` temporaries (unspecified after a frame).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import cv2
import numpy as np

from focalnav.core.arrays import check_real_array
from focalnav.core.config import param, validate
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa import bits
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.costs import InstructionCounts
from focalnav.ppa.kernels.edges import EdgesConfig, edges

_READ = {"east": "west", "west": "east", "south": "north", "north": "south"}  # content dir -> read dir


@dataclass(frozen=True)
class AlignmentConfig:
    """Parameters of :class:`AlignmentVO`."""

    edge_threshold: int = param(12, "edge threshold on |dx| + |dy| of the HDR image (LSB; the start value "
                                "when edge_fraction > 0)", ge=1, le=127)
    edge_fraction: float = param(0.07, "keep the key-frame edge fraction near this by moving the threshold "
                                 "1 LSB per key-frame when the count is off by more than 2x (0: fixed threshold)", ge=0, le=0.5)
    hdr: bool = param(True, "HDR capture (exposures 1, 1/4, 1/16 folded by halving) instead of one exposure")
    exposure: float = param(1.0, "exposure multiplier of the capture(s)", gt=0)
    rotation_step: float = param(1.0 / 128.0, "rotation per step (rad); 1/128: one PE at radius 128", gt=0, le=0.1)
    scale_step: float = param(1.0 / 128.0, "relative scale change per step; 1/128: one PE at radius 128",
                              gt=0, le=0.1)
    iterations: int = param(6, "alignment iterations per frame at most (stops when no pair improves; the paper: usually one)", ge=1, le=64)
    min_strength: float = param(0.25, "take a new key-frame when the strength falls below this", ge=0, le=1)
    max_shift: int = param(30, "take a new key-frame when |tx| or |ty| exceeds this (PE)", ge=1, le=2048)
    max_rotation_steps: int = param(30, "take a new key-frame when |r| exceeds this", ge=0, le=1024)
    max_scale_steps: int = param(16, "take a new key-frame when |s| exceeds this", ge=0, le=1024)
    subpixel: str = param("triangle", "refine each frame's tx, ty and r by a sub-step peak interpolation of "
                          "the neighbour strengths the search measured: triangle, parabola or none",
                          choices=("triangle", "parabola", "none"))

    def __post_init__(self) -> None:
        validate(self)

    @property
    def edges(self) -> EdgesConfig:
        return EdgesConfig(threshold=self.edge_threshold)

    def edges_at(self, threshold: int) -> EdgesConfig:
        return EdgesConfig(threshold=int(threshold))


@dataclass(frozen=True)
class AlignmentStep:
    """What one frame produced.

    Attributes
    ----------
    tx, ty : int, translation of the transform to the key-frame (PE)
    rotation_steps, scale_steps : int
    rotation_rad : float, ``(rotation_steps + refine[2]) * rotation_step`` (clockwise on the image)
    scale : float, ``1 + scale_steps * scale_step``
    strength : float, AND-count / key-frame edge count of the final transform (0..1)
    motion_px : (2,) float64, image motion since the previous frame (col, row) (PE): the change
        of ``u = (-tx - refine[0], -ty - refine[1])`` measured against the key-frame in use when
        this frame arrived (the sub-step refinement included)
    rotation_delta_rad, scale_delta : float, change since the previous frame
    new_key : bool, this frame became the key-frame (after its alignment)
    key_edges : int, edge count of the key-frame it was aligned with
    iterations : int, iterations run
    counts : InstructionCounts, instructions of this frame (capture, edges, alignment)
    refine : (3,) float64, sub-step offsets (tx, ty, r) of the strength peak from the integer
        transform (``AlignmentConfig.subpixel``; zeros where off, or where the search's last
        iteration did not score both neighbours of the final transform). A new key-frame bakes
        the transform into the track; unrefined, a key-frame taken when the shift first passes a
        limit (the true shift just past the half step) rounds it up by a fraction of a step
    """

    tx: int
    ty: int
    rotation_steps: int
    scale_steps: int
    rotation_rad: float
    scale: float
    strength: float
    motion_px: np.ndarray
    rotation_delta_rad: float
    scale_delta: float
    new_key: bool
    key_edges: int
    iterations: int
    counts: InstructionCounts
    refine: np.ndarray = field(default_factory=lambda: np.zeros(3))


def peak_offset(minus: float, centre: float, plus: float, method: str = "triangle") -> float:
    """Sub-step offset (-0.5..0.5) of a peak from its sampled maximum ``centre`` given the
    strengths one step below and above: ``triangle`` fits a symmetric V (the overlap of thin
    edges falls linearly with the shift), ``parabola`` a parabola; 0 when ``centre`` is not a
    maximum or the three are equal."""
    if not (centre >= minus and centre >= plus) or centre == min(minus, plus):
        return 0.0
    if method == "parabola":
        d = (plus - minus) / (2.0 * (2.0 * centre - plus - minus))
    else:
        d = (plus - minus) / (2.0 * (centre - min(minus, plus)))
    return float(np.clip(d, -0.5, 0.5))


# ---------------------------------------------------------------------------- warp plans
def _levels(amount: float, half: float) -> list[float]:
    """Thresholds |offset| >= (m - 0.5) / amount for m = 1.. while inside ``half``."""
    if amount <= 0:
        return []
    out = []
    m = 1
    while (m - 0.5) / amount <= half:
        out.append((m - 0.5) / amount)
        m += 1
    return out


def warp_plan(height: int, width: int, rotation_steps: int, scale_steps: int,
              config: AlignmentConfig) -> tuple[tuple[str, int, int, str], ...]:
    """The masked one-PE shifts that scale then rotate: tuples ``(axis, lo, hi, read)`` --
    ``axis`` ``rows`` (the band is rows lo..hi, shifted along x) or ``cols`` (columns lo..hi,
    shifted along y), ``read`` the dnews direction."""
    ops: list[tuple[str, int, int, str]] = []
    xs = np.arange(width) + 0.5 - width / 2
    ys = np.arange(height) + 0.5 - height / 2

    def band(offsets: np.ndarray, select: np.ndarray) -> tuple[int, int] | None:
        idx = np.flatnonzero(select)
        return (int(idx[0]), int(idx[-1])) if idx.size else None

    s = scale_steps
    if s:
        amount = abs(s) * config.scale_step
        for axis, offs, (out_pos, out_neg) in (("cols", xs, ("east", "west")), ("rows", ys, ("south", "north"))):
            for thr in _levels(amount, float(np.abs(offs).max())):
                for sel, content in ((offs >= thr, out_pos), (offs <= -thr, out_neg)):
                    b = band(offs, sel)
                    if b is None:
                        continue
                    if s < 0:
                        content = _READ[content]  # shrink: content moves inwards
                    # cols: x offset selects columns, content moves along x: a column band
                    # shifted along x is a masked east/west shift of those columns
                    ops.append(("colsx" if axis == "cols" else "rowsy", *b, _READ[content]))
    r = rotation_steps
    if r:
        a = abs(r) * config.rotation_step
        sign = 1 if r > 0 else -1
        # horizontal skew: row y moves by -sign * round(a |y|) * sign(y) along x
        for thr in _levels(a, float(np.abs(ys).max())):
            for sel, ysign in ((ys <= -thr, -1), (ys >= thr, 1)):
                b = band(ys, sel)
                if b is None:
                    continue
                content = "east" if -sign * ysign > 0 else "west"
                ops.append(("rows", *b, _READ[content]))
        # vertical skew: column x moves by sign * round(a |x|) * sign(x) along y
        for thr in _levels(a, float(np.abs(xs).max())):
            for sel, xsign in ((xs >= thr, 1), (xs <= -thr, -1)):
                b = band(xs, sel)
                if b is None:
                    continue
                content = "south" if sign * xsign > 0 else "north"
                ops.append(("cols", *b, _READ[content]))
    return tuple(ops)


def _op_rect(op: tuple[str, int, int, str], height: int, width: int) -> tuple[int, int, int, int]:
    axis, lo, hi, _ = op
    if axis in ("rows", "rowsy"):
        return lo, 0, hi, width - 1
    return 0, lo, height - 1, hi


def _shift_plane(x: np.ndarray, read: str, fill) -> np.ndarray:
    """out = x read from its ``read`` neighbour (zeros / ``fill`` beyond the edge)."""
    out = np.empty_like(x)
    if read == "west":
        out[:, 1:] = x[:, :-1]
        out[:, 0] = fill
    elif read == "east":
        out[:, :-1] = x[:, 1:]
        out[:, -1] = fill
    elif read == "north":
        out[1:] = x[:-1]
        out[0] = fill
    else:
        out[:-1] = x[1:]
        out[-1] = fill
    return out


def _index_map(height: int, width: int, plan: tuple) -> np.ndarray:
    """Flat gather map (H * W,) int32 of a plan run on an index image (H * W: outside)."""
    idx = np.arange(height * width, dtype=np.int32).reshape(height, width)
    outside = np.int32(height * width)
    for op in plan:
        r0, c0, r1, c1 = _op_rect(op, height, width)
        read = op[3]
        if read in ("west", "east"):  # a row band (all columns) shifted along x
            band = idx[r0:r1 + 1, c0:c1 + 1]
            if c0 == 0 and c1 == width - 1:
                band[:] = _shift_plane(band, read, outside)
            else:  # a column band shifted along x: reads one column beyond it
                lo, hi = max(c0 - 1, 0), min(c1 + 1, width - 1)
                src = idx[r0:r1 + 1, lo:hi + 1]
                sh = _shift_plane(src, read, outside)
                band[:] = sh[:, c0 - lo:c0 - lo + (c1 - c0 + 1)]
                if read == "west" and c0 == 0:
                    band[:, 0] = outside
                if read == "east" and c1 == width - 1:
                    band[:, -1] = outside
        else:  # shifted along y
            if r0 == 0 and r1 == height - 1:
                band = idx[:, c0:c1 + 1]
                band[:] = _shift_plane(band, read, outside)
            else:
                lo, hi = max(r0 - 1, 0), min(r1 + 1, height - 1)
                src = idx[lo:hi + 1, c0:c1 + 1]
                sh = _shift_plane(src, read, outside)
                band = idx[r0:r1 + 1, c0:c1 + 1]
                band[:] = sh[r0 - lo:r0 - lo + (r1 - r0 + 1)]
                if read == "north" and r0 == 0:
                    band[0] = outside
                if read == "south" and r1 == height - 1:
                    band[-1] = outside
    return idx.ravel()


def _shift_bool(x: np.ndarray, tx: int, ty: int, out: np.ndarray) -> np.ndarray:
    """out(r, c) = x(r - ty, c - tx), False outside."""
    h, w = x.shape
    out.fill(False)
    if abs(tx) >= w or abs(ty) >= h:
        return out
    rs_out = slice(max(ty, 0), h + min(ty, 0))
    rs_in = slice(max(-ty, 0), h - max(ty, 0))
    cs_out = slice(max(tx, 0), w + min(tx, 0))
    cs_in = slice(max(-tx, 0), w - max(tx, 0))
    out[rs_out, cs_out] = x[rs_in, cs_in]
    return out


# ---------------------------------------------------------------------------- executors
class _Program:
    """The alignment's digital steps instruction by instruction on the PPA."""

    def __init__(self, ppa: PPA, config: AlignmentConfig) -> None:
        self.ppa, self.config = ppa, config
        self.h, self.w = ppa.config.height, ppa.config.width

    def begin(self, reset: bool = True) -> None:
        pass

    def warp(self, r: int, s: int) -> None:
        p = self.ppa
        p.copy("R6", "R1")
        for op in warp_plan(self.h, self.w, r, s, self.config):
            p.load_rect("R8", *_op_rect(op, self.h, self.w))
            p.dnews("R4", "R6", op[3])
            p.MUX("R6", "R8", "R4", "R6")

    def score(self, tx: int, ty: int) -> int:
        p = self.ppa
        p.copy("R7", "R6")
        for _ in range(abs(tx)):
            p.dnews("R7", "R7", "west" if tx > 0 else "east")
        for _ in range(abs(ty)):
            p.dnews("R7", "R7", "north" if ty > 0 else "south")
        p.AND("R9", "R7", "R5")
        return int(p.global_count("R9"))

    def make_key(self) -> int:
        self.ppa.copy("R5", "R1")
        return int(self.ppa.global_count("R5"))

    def end(self) -> None:
        pass


class _Fused:
    """The same steps as array code with the same instruction counts."""

    def __init__(self, ppa: PPA, config: AlignmentConfig, cache: OrderedDict) -> None:
        self.ppa, self.config, self.cache = ppa, config, cache
        self.h, self.w = ppa.config.height, ppa.config.width
        self.key = np.zeros((self.h, self.w), bool)
        self.warped = np.zeros((self.h, self.w), bool)
        self.cand = np.zeros((self.h, self.w), bool)
        self.n: dict[str, int] = {}

    def _add(self, name: str, k: int = 1) -> None:
        self.n[name] = self.n.get(name, 0) + k

    def begin(self, reset: bool = True) -> None:
        self.cur = bits.unpack(self.ppa.words["R1"], self.w)[0].view(np.uint8)
        if reset:
            self.n = {}
        self.frame_warps: dict[tuple[int, int], np.ndarray] = {}  # this frame's warps by (r, s)
        self.frame_warps_ops: dict[tuple[int, int], int] = {}

    def warp(self, r: int, s: int) -> None:
        if r == 0 and s == 0:
            np.copyto(self.warped, self.cur.view(bool))
            self._add("digital")
            return
        done = self.frame_warps.get((r, s))
        if done is not None:  # the chip warps again; the result is the same
            np.copyto(self.warped, done)
            n_ops = self.frame_warps_ops[(r, s)]
            self._add("digital", 1 + n_ops)
            self._add("set", n_ops)
            self._add("dnews", n_ops)
            return
        key = (self.h, self.w, r, s, self.config.rotation_step, self.config.scale_step)
        entry = self.cache.get(key)
        if entry is None:
            plan = warp_plan(self.h, self.w, r, s, self.config)
            imap = _index_map(self.h, self.w, plan).reshape(self.h, self.w)
            outside = imap == self.h * self.w
            rows, cols = np.divmod(imap, self.w)
            mx = np.where(outside, -1, cols).astype(np.float32)
            my = np.where(outside, -1, rows).astype(np.float32)
            m1, m2 = cv2.convertMaps(mx, my, cv2.CV_16SC2, nninterpolation=True)
            entry = (m1, m2, len(plan))
            self.cache[key] = entry
            if len(self.cache) > 256:
                self.cache.popitem(last=False)
        else:
            self.cache.move_to_end(key)
        m1, m2, n_ops = entry
        # nearest-neighbour gather at integer coordinates, zeros outside: the plan's result
        cv2.remap(self.cur, m1, m2, cv2.INTER_NEAREST, dst=self.warped.view(np.uint8),
                  borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        self.frame_warps[(r, s)] = self.warped.copy()
        self.frame_warps_ops[(r, s)] = n_ops
        self._add("digital", 1 + n_ops)
        self._add("set", n_ops)
        self._add("dnews", n_ops)

    def score(self, tx: int, ty: int) -> int:
        _shift_bool(self.warped, tx, ty, self.cand)
        self._add("digital", 2)
        self._add("dnews", abs(tx) + abs(ty))
        self._add("global_count")
        return int(np.count_nonzero(self.cand & self.key))

    def make_key(self) -> int:
        np.copyto(self.key, self.cur.view(bool))
        self._add("digital")
        self._add("global_count")
        return int(np.count_nonzero(self.key))

    def end(self) -> None:
        p = self.ppa
        for reg, plane in (("R5", self.key), ("R6", self.warped), ("R7", self.cand)):
            p.store_digital_words(reg, bits.pack(plane[None]) if p.batch is None else bits.pack(plane))
        for name, k in self.n.items():
            p.counter.add(name, k)


# ---------------------------------------------------------------------------- the VO
#: Remap tables of recent (size, r, s, steps), shared by every fused VO (LRU, 256 x ~320 KB).
_MAP_CACHE: OrderedDict = OrderedDict()


@dataclass
class _State:
    t: list[int] = field(default_factory=lambda: [0, 0, 0, 0])  # tx, ty, r, s
    key_edges: int = 0
    has_key: bool = False
    refine: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the last frame's sub-step offsets


class AlignmentVO:
    """On-sensor key-frame image-alignment VO: ``reset()``, then ``step(frame)`` per frame.

    Parameters
    ----------
    config : AlignmentConfig
    height, width : int, chip size (the paper's 256 x 256)
    noise_level : int, error-model level 0-3 of the simulated chip
    seed : int, seed of the chip's noise
    fused : bool, run the alignment as fused array code (exact; see the module doc)
    """

    def __init__(self, config: AlignmentConfig | None = None, *, height: int = 256, width: int = 256,
                 noise_level: int = 0, seed: int = 0, fused: bool = True) -> None:
        self.config = config or AlignmentConfig()
        if not isinstance(self.config, AlignmentConfig):
            raise ConfigError(f"config must be an AlignmentConfig, got {type(self.config).__name__}")
        if noise_level not in (0, 1, 2, 3):
            raise InputError(f"noise level must be 0, 1, 2 or 3, got {noise_level!r}")
        self.height, self.width = int(height), int(width)
        self.noise_level, self.fused = noise_level, bool(fused)
        self.reset(seed=seed)

    def reset(self, *, seed: int = 0) -> None:
        """A fresh chip; the next frame becomes the first key-frame."""
        self.ppa = PPA(ChipConfig(height=self.height, width=self.width), error=self.noise_level, rng=seed,
                       fused=self.fused)
        self._state = _State()
        self.threshold = self.config.edge_threshold
        self._exec = _Fused(self.ppa, self.config, _MAP_CACHE) if self.fused else _Program(self.ppa, self.config)

    @property
    def has_key(self) -> bool:
        """A key-frame is held (the next frame is aligned, not taken as the first key-frame)."""
        return self._state.has_key

    def shift_search_start(self, dtx: int, dty: int) -> None:
        """Start the next frame's search from the current transform moved by (``dtx``, ``dty``)
        PE (a predicted shift, e.g. constant velocity: content moving by ``+u`` px moves the
        transform by ``-u``). The next step's ``motion_px`` is measured from the moved start, so
        the caller adds the prediction back. No effect before the first key-frame."""
        if self._state.has_key:
            self._state.t[0] += int(dtx)
            self._state.t[1] += int(dty)

    def capture(self, irradiance: np.ndarray) -> None:
        """Capture (HDR or single) into ``A`` and compute the edge image into ``R1``."""
        img = check_real_array(irradiance, "frame", shape=(self.height, self.width)).astype(np.float32)
        if img.size and img.min() < 0:
            raise InputError(f"frame: irradiance must be >= 0, got {img.min()}")
        cfg = self.config
        if cfg.hdr:
            self.ppa.capture_hdr("A", img, exposures=(cfg.exposure, cfg.exposure / 4, cfg.exposure / 16))
        else:
            self.ppa.capture(img, exposure=cfg.exposure)
            self.ppa.mov("A", "PIX")
        edges(self.ppa, cfg.edges_at(self.threshold), src="A", dst="R1")

    def step(self, irradiance: np.ndarray) -> AlignmentStep:
        """Capture one frame (linear irradiance (H, W), 1 = saturation at exposure 1), align it
        with the key-frame and return the transform, strength and motion."""
        before = self.ppa.counts()
        self.capture(irradiance)
        return self._align(before)

    def _band(self) -> tuple[float, float]:
        n = self.height * self.width
        f = self.config.edge_fraction
        return f / 2 * n, f * 2 * n

    def _adapt(self, key_edges: int) -> bool:
        """The controller's threshold rule: 1 LSB down (up) when the key-frame has too few (too
        many) edges; True if it changed."""
        if not self.config.edge_fraction:
            return False
        lo, hi = self._band()
        if key_edges < lo and self.threshold > 1:
            self.threshold -= 1
            return True
        if key_edges > hi and self.threshold < 127:
            self.threshold += 1
            return True
        return False

    def _first_key(self, ex) -> int:
        """The first key-frame: recompute the edges of A until their count is in the band (at
        most 40 threshold steps)."""
        n = ex.make_key()
        for _ in range(40):
            if not self._adapt(n):
                break
            edges(self.ppa, self.config.edges_at(self.threshold), src="A", dst="R1")
            ex.begin(reset=False)
            n = ex.make_key()
        return n

    def _align(self, before) -> AlignmentStep:
        cfg, st, ex = self.config, self._state, self._exec
        ex.begin()
        prev = list(st.t)
        iters = 0
        around: dict[int, tuple[tuple[int, ...], int, int, int]] = {}  # axis -> (base, centre, +, -)
        if not st.has_key:
            st.key_edges = self._first_key(ex)
            st.has_key = True
            st.t = [0, 0, 0, 0]
            strength = 1.0 if st.key_edges else 0.0
            key_used = st.key_edges
            new_key = True
        else:
            key_used = st.key_edges
            t = list(st.t)
            ex.warp(t[2], t[3])
            warped_rs = (t[2], t[3])
            best = ex.score(t[0], t[1])
            for _ in range(cfg.iterations):
                iters += 1
                moved = False
                for axis in range(4):
                    scores = []
                    for sign in (1, -1):
                        c = list(t)
                        c[axis] += sign
                        if axis >= 2:
                            ex.warp(c[2], c[3])
                            warped_rs = (c[2], c[3])
                        scores.append((ex.score(c[0], c[1]), sign, c))
                    around[axis] = (tuple(t), best, scores[0][0], scores[1][0])
                    sc, _, c = max(scores, key=lambda z: (z[0], z[1]))
                    if sc > best:
                        best, t, moved = sc, c, True
                    if axis >= 2 and warped_rs != (t[2], t[3]):
                        ex.warp(t[2], t[3])
                        warped_rs = (t[2], t[3])
                if not moved:
                    break
            strength = best / key_used if key_used else 0.0
            st.t = t
            new_key = (strength < cfg.min_strength or max(abs(t[0]), abs(t[1])) > cfg.max_shift
                       or abs(t[2]) > cfg.max_rotation_steps or abs(t[3]) > cfg.max_scale_steps)
        t_final = list(st.t)
        refine = np.zeros(3)
        if iters and cfg.subpixel != "none":
            for axis in range(3):  # tx, ty, r: what the track and the headings take from the chip
                base, centre, plus, minus = around.get(axis, ((), 0, 0, 0))
                if base == tuple(t_final):
                    refine[axis] = peak_offset(minus, centre, plus, cfg.subpixel)
        if new_key and iters:
            st.key_edges = ex.make_key()
            self._adapt(st.key_edges)
        ex.end()
        motion = np.array([-(t_final[0] - prev[0]), -(t_final[1] - prev[1])], float) if iters else np.zeros(2)
        if iters:
            motion -= refine[:2] - st.refine[:2]
        dr = (t_final[2] + refine[2] - prev[2] - st.refine[2]) * cfg.rotation_step if iters else 0.0
        ds = (t_final[3] - prev[3]) * cfg.scale_step if iters else 0.0
        st.refine = refine.copy()
        if new_key:
            st.t = [0, 0, 0, 0]
            st.refine = np.zeros(3)
        counts = self.ppa.counter.since(before)
        return AlignmentStep(tx=t_final[0], ty=t_final[1], rotation_steps=t_final[2], scale_steps=t_final[3],
                             rotation_rad=(t_final[2] + refine[2]) * cfg.rotation_step,
                             scale=1 + t_final[3] * cfg.scale_step,
                             strength=float(strength), motion_px=motion, rotation_delta_rad=float(dr),
                             scale_delta=float(ds), new_key=bool(new_key), key_edges=int(key_used),
                             iterations=iters, counts=counts, refine=refine)


def align_pair(key: np.ndarray, current: np.ndarray, *, config: AlignmentConfig | None = None,
               noise_level: int = 0, seed: int = 0, fused: bool = True, iterations: int = 64) -> AlignmentStep:
    """Align grey frame ``current`` (H, W) with key-frame ``key`` (0..255 grey, as for
    ``focalnav ppa run``) from the identity, iterating until no pair improves (at most
    ``iterations``); the key-frame limits do not apply. For tests and the ``alignment`` kernel."""
    k = check_real_array(key, "key frame", ndim=2)
    c = check_real_array(current, "current frame", ndim=2)
    if k.shape != c.shape:
        raise InputError(f"frames differ in shape: {k.shape} vs {c.shape}")
    base = config or AlignmentConfig()
    cfg = AlignmentConfig(**{**base.__dict__, "iterations": iterations, "min_strength": 0.0,
                             "max_shift": 2048, "max_rotation_steps": 1024, "max_scale_steps": 1024})
    vo = AlignmentVO(cfg, height=k.shape[0], width=k.shape[1], noise_level=noise_level, seed=seed, fused=fused)
    vo.step(np.asarray(k, np.float32) / 255.0)
    return vo.step(np.asarray(c, np.float32) / 255.0)


__all__ = ["AlignmentConfig", "AlignmentStep", "AlignmentVO", "align_pair", "peak_offset", "warp_plan"]
