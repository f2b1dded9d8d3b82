"""Proximity system, part 1: the on-sensor feature pipeline (40 values per frame).

Per frame, on a simulated SCAMP-5 (the proximity paper, section II-C and Table I):

=====================  ===================================================================
stage                  what the chip does
=====================  ===================================================================
``exposure``           move the last frame to D, HDR capture of the new one into A
``egomotion``          the global shift of D minimising the SAD to A, via GlobalSum
``fast``               FAST-16 corners of A on the 5 x 5 perimeter -> R12
``corner_scan``        last frame's corners (R0) shifted by the egomotion and dilated mask
                       this frame's: static / dynamic corners, read out as events per field
``parallax``           |A - D| > t -> R5 (motion parallax image)
``parallax_steps``     Algorithm 1's erosion step count per receptive field
``bandpass``           |Blur(3) - Blur(0)| binarised, inverted, opened, smoothed -> R10
``bandpass_readout``   fill rate of R10 per receptive field
=====================  ===================================================================

The 40 values are ordered feature type major, receptive field minor:
``[parallax (10), band-pass fill (10), static corners (10), dynamic corners (10)]``, each
block over the 2 x 5 grid of receptive fields row by row from the top-left, matching the
paper's input masks M (M = 1100: parallax + band-pass). :func:`mirror` maps a vector to the
vector of the left-right mirrored image (exact for the corner and band-pass blocks; the
parallax block's alternating erosion is not mirror symmetric, so it is an approximation, as
the paper's augmentation was).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from focalnav.core.config import param, validate
from focalnav.core.errors import InputError
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.costs import InstructionCounts
from focalnav.ppa.kernels.bandpass import BandpassConfig, uniform_areas
from focalnav.ppa.kernels.corner_motion import corner_motion
from focalnav.ppa.kernels.egomotion import EgomotionConfig, egomotion
from focalnav.ppa.kernels.erosion import grid_windows, motion_mask, window_erosion_steps
from focalnav.ppa.kernels.fast import FastConfig, fast16
from focalnav.ppa.kernels.windows import window_counts, window_fill_rates
from focalnav.ppa.noise import ErrorModel

STAGES = ("exposure", "egomotion", "fast", "corner_scan", "parallax", "parallax_steps",
          "bandpass", "bandpass_readout")
#: Table I of the proximity paper: stage -> (name in the paper, time low, time high) in us.
PAPER_TABLE_I = {
    "exposure": ("Exposure Result Processing", 30.0, 30.0),
    "egomotion": ("Image Global Motion Estimation", 702.0, 702.0),
    "fast": ("FAST-16 Corner Detection", 600.0, 600.0),
    "corner_scan": ("Corner Points Scanning", 680.0, 680.0),
    "parallax": ("Motion Parallax", 10.0, 10.0),
    "parallax_steps": ("Motion Parallax Erosion Step Count", 54.0, 1000.0),
    "bandpass": ("Spatial Band-pass Filter", 46.0, 46.0),
    "bandpass_readout": ("Spatial Band-pass Area Fill-rate Readout", 360.0, 360.0),
}
PAPER_TOTAL_US = (2500.0, 3500.0)
FEATURE_TYPES = ("parallax", "bandpass", "static_corners", "dynamic_corners")


@dataclass(frozen=True)
class ProximityFeatureConfig:
    """Parameters of the 40-feature pipeline (defaults: the paper's where it gives them)."""

    grid_rows: int = param(2, "rows of receptive fields (paper: 2)", ge=1, le=16)
    grid_cols: int = param(5, "columns of receptive fields (paper: 5)", ge=1, le=16)
    hdr_exposures: tuple[float, ...] = param((1.0, 0.25, 1.0 / 16), "relative exposures of the HDR capture (assumption)")
    parallax_threshold: int = param(10, "t of Algorithm 1 on |A - B| (LSB of the 0..127 image; stated choice)", ge=-128, le=127)
    corner_dilate_steps: int = param(1, "dilation of the shifted previous corners (paper: one step)", ge=0, le=8)
    use_events: bool = param(True, "read corner counts as events (the paper's EventReadout)")
    fast: FastConfig = field(default_factory=FastConfig)
    bandpass: BandpassConfig = field(default_factory=BandpassConfig)
    egomotion: EgomotionConfig = field(default_factory=EgomotionConfig)

    def __post_init__(self) -> None:
        validate(self)
        if not self.hdr_exposures or any(not e > 0 for e in self.hdr_exposures):
            raise InputError("hdr_exposures must be a non-empty list of positive exposures")

    @property
    def n_fields(self) -> int:
        return self.grid_rows * self.grid_cols


#: Named chip set-ups (a data set or experiment names one, so stored results keep their meaning).
#: ``v1``: the defaults above (exposures 1, 1/4, 1/16: the rendered rooms, irradiance <= ~0.5,
#: fill only 0-37 of the 0..127 register; egomotion +-4 x +-2 PE, reasoned for 250 fps,
#: saturates in ~28-47% of frames at the 50 Hz loop). ``v2``: exposures 8, 2, 1/2 (register A
#: spans ~44-103 in training room A), egomotion +-16 x +-3 PE (no saturated frame over 4 s of
#: scripted training driving, where |dx| reaches 15 PE) at ~4x its chip time, band-pass
#: threshold 2 LSB (mean fill 0.77 there instead of 0.94). Measured on training room A only.
FEATURE_SETUPS: dict[str, ProximityFeatureConfig] = {
    "v1": ProximityFeatureConfig(),
    "v2": ProximityFeatureConfig(hdr_exposures=(8.0, 2.0, 0.5),
                                 egomotion=EgomotionConfig(max_shift_x=16, max_shift_y=3, margin=16),
                                 bandpass=BandpassConfig(threshold=2)),
}


def feature_setup(name: str) -> ProximityFeatureConfig:
    """The config of a named set-up (:data:`FEATURE_SETUPS`); an unknown name raises InputError."""
    if name not in FEATURE_SETUPS:
        raise InputError(f"unknown feature set-up {name!r} (known: {', '.join(FEATURE_SETUPS)})")
    return FEATURE_SETUPS[name]


def egomotion_saturation(egomotion: np.ndarray, config: ProximityFeatureConfig) -> float:
    """Share of frames whose egomotion (T, 2) (dx, dy) px sits on the edge of the search window
    (|dx| = max_shift_x or |dy| = max_shift_y, where either is > 0): the image moved at least
    that far, probably farther, and the corner matching then labels static corners dynamic."""
    ego = np.asarray(egomotion)
    if ego.ndim != 2 or ego.shape[1] != 2 or len(ego) == 0:
        raise InputError(f"egomotion must have shape (T, 2) with T >= 1, got {ego.shape}")
    e = config.egomotion
    hit = np.zeros(len(ego), bool)
    if e.max_shift_x:
        hit |= np.abs(ego[:, 0]) >= e.max_shift_x
    if e.max_shift_y:
        hit |= np.abs(ego[:, 1]) >= e.max_shift_y
    return float(hit.mean())


def feature_names(config: ProximityFeatureConfig = ProximityFeatureConfig()) -> list[str]:
    """Names of the vector's entries, e.g. ``parallax/r0c0``, in vector order."""
    return [f"{kind}/r{r}c{c}" for kind in FEATURE_TYPES
            for r in range(config.grid_rows) for c in range(config.grid_cols)]


def mirror(vector: np.ndarray, config: ProximityFeatureConfig = ProximityFeatureConfig()) -> np.ndarray:
    """The feature vector of the left-right mirrored image: within each feature type's block
    the receptive-field columns are reversed. Works on (..., 4 * n_fields) arrays."""
    v = np.asarray(vector)
    n = 4 * config.n_fields
    if v.shape[-1] != n:
        raise InputError(f"expected feature vectors of length {n}, got shape {v.shape}")
    blocks = v.reshape(*v.shape[:-1], 4, config.grid_rows, config.grid_cols)
    return blocks[..., ::-1].reshape(v.shape).copy()


def mask_features(vector: np.ndarray, mask: str) -> np.ndarray:
    """Select the feature types of a paper-style mask, e.g. ``"1100"`` (parallax + band-pass)."""
    if len(mask) != 4 or set(mask) - {"0", "1"} or mask == "0000":
        raise InputError(f"mask must be 4 characters of 0/1 with at least one 1, got {mask!r}")
    v = np.asarray(vector)
    n = v.shape[-1] // 4
    keep = np.concatenate([np.arange(k * n, (k + 1) * n) for k in range(4) if mask[k] == "1"])
    return v[..., keep]


@dataclass(frozen=True)
class FeatureFrame:
    """The pipeline's output for one frame.

    Attributes
    ----------
    vector : ndarray (40,) or (B, 40), float32 (see the module docstring for the order)
    egomotion : ndarray (2,) or (B, 2), int64, (dx, dy) px: current(r, c) ~ previous(r - dy, c - dx)
    stage_counts : dict stage -> InstructionCounts (chip cost of each stage)
    stage_wall_s : dict stage -> float, host time of the simulation of each stage (s)
    first : bool, no previous frame (parallax 0, egomotion 0, every corner static)
    """

    vector: np.ndarray
    egomotion: np.ndarray
    stage_counts: dict[str, InstructionCounts]
    stage_wall_s: dict[str, float]
    first: bool

    @property
    def chip_time_s(self) -> float:
        """Estimated chip time of the whole frame (s)."""
        return sum(c.chip_time_s for c in self.stage_counts.values())


class ProximityFeatures:
    """The stateful pipeline: ``reset(seed=...)`` then ``step(irradiance)`` per frame.

    Parameters
    ----------
    config : ProximityFeatureConfig
    chip : ChipConfig, optional (default 256 x 256)
    error : error level 0-3 or ErrorModel
    batch : None or B (B robots' chips in lock-step)
    fused : allow fused array code at level 0 (same results, faster)
    """

    def __init__(self, config: ProximityFeatureConfig | None = None, *, chip: ChipConfig | None = None,
                 error: int | ErrorModel = 0, batch: int | None = None, fused: bool = True) -> None:
        self.config = config or ProximityFeatureConfig()
        self.chip = chip or ChipConfig()
        self.error = error
        self.batch = batch
        self.fused = fused
        self.windows = grid_windows(self.chip.height, self.chip.width,
                                    self.config.grid_rows, self.config.grid_cols)
        self.reset(seed=0)

    def reset(self, *, seed: int = 0) -> None:
        """A fresh chip (its noise drawn from ``seed``) and no previous frame."""
        self.ppa = PPA(self.chip, batch=self.batch, error=self.error, rng=seed, fused=self.fused)
        self._has_previous = False

    def step(self, irradiance: np.ndarray) -> FeatureFrame:
        """Process one frame of linear irradiance ((H, W) or (B, H, W), >= 0; 1 saturates the
        longest exposure)."""
        cfg = self.config
        ppa = self.ppa
        counts: dict[str, InstructionCounts] = {}
        wall: dict[str, float] = {}
        first = not self._has_previous

        def stage(name: str, fn):
            before = ppa.counts()
            start = time.perf_counter()
            out = fn()
            wall[name] = time.perf_counter() - start
            counts[name] = ppa.counter.since(before)
            return out

        def exposure() -> None:
            if not first:
                ppa.mov("D", "A")  # the last frame becomes the previous one
            ppa.capture_hdr("A", irradiance, exposures=cfg.hdr_exposures)
            if first:
                ppa.mov("D", "A")  # no previous frame: compare the frame with itself

        stage("exposure", exposure)
        shift = stage("egomotion", lambda: egomotion(ppa, cfg.egomotion, current="A", previous="D"))
        stage("fast", lambda: fast16(ppa, cfg.fast, src="A", dst="R12"))
        if first:
            ppa.copy("R0", "R12")

        def corner_scan():
            corner_motion(ppa, shift, corners="R12", previous="R0", static_dst="R9",
                          dynamic_dst="R8", dilate_steps=cfg.corner_dilate_steps)
            static = window_counts(ppa, "R9", self.windows, use_events=cfg.use_events)
            dynamic = window_counts(ppa, "R8", self.windows, use_events=cfg.use_events)
            return static, dynamic

        static, dynamic = stage("corner_scan", corner_scan)
        stage("parallax", lambda: motion_mask(ppa, cfg.parallax_threshold, current="A", previous="D",
                                              dst="R5", tmp="C"))
        steps = stage("parallax_steps", lambda: window_erosion_steps(ppa, self.windows,
                                                                    dregs=("R5", "R6", "R7", "R8")))
        stage("bandpass", lambda: uniform_areas(ppa, cfg.bandpass, src="A", dst="R10"))
        fill = stage("bandpass_readout", lambda: window_fill_rates(ppa, "R10", self.windows))
        ppa.copy("R0", "R12")  # this frame's corners are the next frame's previous ones
        self._has_previous = True
        vector = np.concatenate([np.asarray(steps, np.float32), np.asarray(fill, np.float32),
                                 np.asarray(static, np.float32), np.asarray(dynamic, np.float32)], axis=-1)
        return FeatureFrame(vector=vector, egomotion=np.asarray(shift, np.int64), stage_counts=counts,
                            stage_wall_s=wall, first=first)


@dataclass(frozen=True)
class FeatureSequence:
    """Features of a frame sequence.

    Attributes
    ----------
    vectors : ndarray (T, 40), float32
    egomotion : ndarray (T, 2), int64, px
    chip_time_s : ndarray (T,), estimated chip time per frame (s)
    wall_time_s : ndarray (T,), host time per frame (s)
    """

    vectors: np.ndarray
    egomotion: np.ndarray
    chip_time_s: np.ndarray
    wall_time_s: np.ndarray


def extract_features(frames: Sequence[np.ndarray] | np.ndarray, *,
                     config: ProximityFeatureConfig | None = None, error: int | ErrorModel = 0,
                     seed: int = 0) -> FeatureSequence:
    """Run the pipeline over frames of linear irradiance ((T, H, W) or a list of (H, W))."""
    frames = list(frames)
    if not frames:
        raise InputError("no frames given")
    shapes = {np.shape(f) for f in frames}
    if len(shapes) != 1:
        raise InputError(f"frames differ in size: {sorted(shapes)}")
    h, w = np.shape(frames[0])[-2:]
    pipeline = ProximityFeatures(config, chip=ChipConfig(height=h, width=w), error=error)
    pipeline.reset(seed=seed)
    outs = [pipeline.step(f) for f in frames]
    return FeatureSequence(
        vectors=np.stack([o.vector for o in outs]).astype(np.float32),
        egomotion=np.stack([o.egomotion for o in outs]),
        chip_time_s=np.array([o.chip_time_s for o in outs]),
        wall_time_s=np.array([sum(o.stage_wall_s.values()) for o in outs]))


@dataclass(frozen=True)
class LatencyRow:
    """One stage of the latency table (times in us)."""

    stage: str
    paper_name: str
    instructions: float
    chip_us: float
    paper_low_us: float
    paper_high_us: float
    wall_us: float


def latency_table(frames: Sequence[np.ndarray], *, config: ProximityFeatureConfig | None = None,
                  error: int | ErrorModel = 0, seed: int = 0) -> list[LatencyRow]:
    """Mean per-stage instruction count, estimated chip time and simulator wall time over the
    frames after the first (which has no previous frame), next to Table I."""
    frames = list(frames)
    if len(frames) < 2:
        raise InputError("the latency table needs at least 2 frames (the first has no previous one)")
    h, w = np.shape(frames[0])[-2:]
    pipeline = ProximityFeatures(config, chip=ChipConfig(height=h, width=w), error=error)
    pipeline.reset(seed=seed)
    outs = [pipeline.step(f) for f in frames][1:]
    rows = []
    for stage_name in STAGES:
        name, low, high = PAPER_TABLE_I[stage_name]
        rows.append(LatencyRow(
            stage_name, name,
            float(np.mean([o.stage_counts[stage_name].total for o in outs])),
            float(np.mean([o.stage_counts[stage_name].chip_time_s for o in outs])) * 1e6,
            low, high,
            float(np.mean([o.stage_wall_s[stage_name] for o in outs])) * 1e6))
    return rows


def format_latency_table(rows: Sequence[LatencyRow]) -> str:
    """The latency table as text, with a total line."""
    head = f"{'stage':44s} {'instr':>7s} {'chip us':>9s} {'paper us':>11s} {'sim us':>9s}"
    lines = [head, "-" * len(head)]
    for r in rows:
        paper = f"{r.paper_low_us:.0f}" if r.paper_low_us == r.paper_high_us else f"{r.paper_low_us:.0f}-{r.paper_high_us:.0f}"
        lines.append(f"{r.paper_name:44s} {r.instructions:7.0f} {r.chip_us:9.1f} {paper:>11s} {r.wall_us:9.1f}")
    lines.append("-" * len(head))
    total_chip = sum(r.chip_us for r in rows)
    total_wall = sum(r.wall_us for r in rows)
    paper_total = f"{PAPER_TOTAL_US[0]:.0f}-{PAPER_TOTAL_US[1]:.0f}"
    lines.append(f"{'Total':44s} {sum(r.instructions for r in rows):7.0f} {total_chip:9.1f} "
                 f"{paper_total:>11s} {total_wall:9.1f}")
    return "\n".join(lines)


def scenario_frames(scenario_id: str = "proximity-train-room-a-v1", n_frames: int = 20, *,
                    seed: int = 0, camera: str = "ppa") -> list[np.ndarray]:
    """``n_frames`` consecutive frames (linear irradiance, (H, W) float32) of a scenario's
    camera, driving its route at the loop rate (50 Hz for the proximity scenarios)."""
    from focalnav.world.drive import drive_scenario
    from focalnav.world.scenarios import get_scenario

    scenario = get_scenario(scenario_id)
    if n_frames < 1:
        raise InputError(f"n_frames must be >= 1, got {n_frames}")
    episode = drive_scenario(scenario, seed=seed, duration_s=(n_frames - 1) / scenario.rate_hz,
                             frames=True, frame_every=1)
    if camera not in episode.frames:
        raise InputError(f"scenario {scenario_id} has no camera {camera!r} (has {sorted(episode.frames)})")
    return list(episode.frames[camera][:n_frames])
