"""On-sensor kernels and a registry to run them on images.

Each kernel is a function that issues instructions to a :class:`~focalnav.ppa.chip.PPA`
(``edges``, ``erosion_steps``, ``flood_invert``). :func:`run_kernel` captures the given frames
on a fresh chip, runs one kernel and returns its outputs and instruction counts; it is what
``focalnav ppa run`` calls.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core import config as cfg
from focalnav.core.arrays import check_real_array
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.costs import InstructionCounts
from focalnav.ppa.kernels.edges import EdgesConfig, edges, edges_reference
from focalnav.ppa.kernels.erosion import (
    ErosionConfig,
    erosion_steps,
    erosion_steps_reference,
    grid_windows,
)
from focalnav.ppa.kernels.flood import (
    FloodInvertConfig,
    flood_invert,
    flood_invert_reference,
    targets_by_ring_count,
)

__all__ = [
    "EdgesConfig", "ErosionConfig", "FloodInvertConfig", "KernelResult", "KernelSpec",
    "edges", "edges_reference", "erosion_steps", "erosion_steps_reference", "flood_invert",
    "flood_invert_reference", "get_kernel", "grid_windows", "list_kernels", "run_kernel",
    "targets_by_ring_count",
]


@dataclass(frozen=True)
class KernelResult:
    """What one kernel run produced.

    Attributes
    ----------
    outputs : dict of str to ndarray
        Named outputs (see each kernel's ``outputs`` description), read on the host.
    counts : InstructionCounts
        Instructions the kernel executed (capture included) and the estimated chip time.
    config : dataclass
        The kernel parameters used.
    """

    outputs: Mapping[str, np.ndarray]
    counts: InstructionCounts
    config: Any

    @property
    def chip_time_s(self) -> float:
        """Estimated chip time of the run (s)."""
        return self.counts.chip_time_s


@dataclass(frozen=True)
class KernelSpec:
    """A registered kernel: its name, what it does, frames it needs and its parameters."""

    name: str
    summary: str
    n_frames: int
    config_cls: type
    outputs: Mapping[str, str]
    run: Callable[[PPA, Sequence[np.ndarray], Any], dict[str, np.ndarray]]

    def parameters(self) -> list[tuple[str, Any, str]]:
        """(name, default, doc) of each parameter."""
        return cfg.describe(self.config_cls)


def _capture(ppa: PPA, frame: np.ndarray, dst: str) -> None:
    ppa.capture(frame / np.float32(255.0))
    ppa.mov(dst, "PIX")


def _run_edges(ppa: PPA, frames: Sequence[np.ndarray], config: EdgesConfig) -> dict[str, np.ndarray]:
    _capture(ppa, frames[0], "A")
    edges(ppa, config, src="A", dst="R1")
    return {"edges": ppa.peek("R1"), "image": ppa.peek("A")}


def _run_erosion(ppa: PPA, frames: Sequence[np.ndarray], config: ErosionConfig) -> dict[str, np.ndarray]:
    _capture(ppa, frames[0], "B")
    _capture(ppa, frames[1], "A")
    steps = erosion_steps(ppa, config, current="A", previous="B")
    return {"steps": steps, "motion": ppa.peek("R5")}


def _run_flood(ppa: PPA, frames: Sequence[np.ndarray], config: FloodInvertConfig) -> dict[str, np.ndarray]:
    _capture(ppa, frames[0], "A")
    mask, bbox, vanish = flood_invert(ppa, config, src="A")
    box = np.array(bbox if bbox is not None else (-1, -1, -1, -1), np.int32)
    return {"mask": mask, "bbox": box, "vanish_op": vanish}


def _run_fast(ppa: PPA, frames: Sequence[np.ndarray], config) -> dict[str, np.ndarray]:
    from focalnav.ppa.kernels.fast import fast16

    _capture(ppa, frames[0], "A")
    fast16(ppa, config, src="A", dst="R12")
    corners = ppa.peek("R12")
    return {"corners": corners, "events": ppa.events("R12")}


def _run_bandpass(ppa: PPA, frames: Sequence[np.ndarray], config) -> dict[str, np.ndarray]:
    from focalnav.ppa.kernels.bandpass import uniform_areas

    _capture(ppa, frames[0], "A")
    uniform_areas(ppa, config, src="A", dst="R10")
    return {"uniform": ppa.peek("R10")}


def _run_egomotion(ppa: PPA, frames: Sequence[np.ndarray], config) -> dict[str, np.ndarray]:
    from focalnav.ppa.kernels.egomotion import egomotion

    _capture(ppa, frames[0], "D")
    _capture(ppa, frames[1], "A")
    return {"shift": np.asarray(egomotion(ppa, config, current="A", previous="D"), np.int64)}


def _lazy_config(module: str, name: str) -> type:
    import importlib

    return getattr(importlib.import_module(f"focalnav.ppa.kernels.{module}"), name)


KERNELS: dict[str, KernelSpec] = {
    spec.name: spec for spec in (
        KernelSpec("edges", "binary edge image: |dx| + |dy| > threshold, isolated points removed",
                   1, EdgesConfig,
                   {"edges": "bool (H, W) edge image", "image": "float32 (H, W) captured image (LSB)"},
                   _run_edges),
        KernelSpec("erosion-steps", "proximity paper Algorithm 1: erosion steps of |current - previous| > t per window",
                   2, ErosionConfig,
                   {"steps": "int64 (grid_rows, grid_cols) erosion steps",
                    "motion": "bool (H, W) motion mask |A - B| > t"},
                   _run_erosion),
        KernelSpec("flood-invert", "target extraction: N flood-from-border + invert operations, bounding box",
                   1, FloodInvertConfig,
                   {"mask": "bool (H, W) survivors", "bbox": "int32 (4,) row0, col0, row1, col1 (-1: none)",
                    "vanish_op": "int16 (H, W) operation at which each survivor vanished"},
                   _run_flood),
        KernelSpec("fast16", "FAST-16 corners on the chip's 5 x 5 perimeter (proximity paper, Chen's SCAMP-5 FAST)",
                   1, _lazy_config("fast", "FastConfig"),
                   {"corners": "bool (H, W) corner mask", "events": "int32 (N, 2) corner (row, col) read out as events"},
                   _run_fast),
        KernelSpec("bandpass", "uniform areas: |Blur(3) - Blur(0)| <= t, inverted, opened, smoothed (proximity Fig. 4)",
                   1, _lazy_config("bandpass", "BandpassConfig"),
                   {"uniform": "bool (H, W) uniform-area mask"}, _run_bandpass),
        KernelSpec("egomotion", "global shift (dx, dy) of the previous frame minimising the SAD, by GlobalSum",
                   2, _lazy_config("egomotion", "EgomotionConfig"),
                   {"shift": "int64 (2,) dx, dy: current(r, c) ~ previous(r - dy, c - dx)"}, _run_egomotion),
    )
}


def list_kernels() -> tuple[KernelSpec, ...]:
    """Every registered kernel, sorted by name."""
    return tuple(KERNELS[k] for k in sorted(KERNELS))


def get_kernel(name: str) -> KernelSpec:
    try:
        return KERNELS[name]
    except KeyError:
        raise InputError(f"unknown kernel {name!r} (known: {', '.join(sorted(KERNELS))})") from None


def _check_frame(frame: np.ndarray, index: int) -> np.ndarray:
    what = f"frame {index}"
    arr = check_real_array(frame, what)
    if arr.ndim != 2:
        raise InputError(f"{what}: expected a 2-D grey image (H, W), got shape {arr.shape}")
    arr = arr.astype(np.float32)
    if arr.size and arr.min() < 0:
        raise InputError(f"{what}: grey values must be >= 0 (0..255), got {arr.min()}")
    return arr


def run_kernel(name: str, frames: Sequence[np.ndarray], *,
               params: Mapping[str, Any] | None = None, noise_level: int = 0, seed: int = 0,
               fused: bool = True, chip: ChipConfig | None = None) -> KernelResult:
    """Capture ``frames`` on a fresh chip and run kernel ``name``.

    Parameters
    ----------
    name : str
        A kernel of :func:`list_kernels`.
    frames : sequence of ndarray of shape (H, W)
        Grey images 0..255 (brighter values saturate); as many as the kernel's ``n_frames``
        (previous frame first). The chip is H x W.
    params : mapping, optional
        Kernel parameters by name; strings are converted (CLI ``--param``).
    noise_level : int
        Error-model level 0-3.
    seed : int
        Seed of the chip's random draws.
    fused : bool
        Allow fused array code at level 0 (same results).
    """
    spec = get_kernel(name)
    if isinstance(frames, np.ndarray) and frames.ndim == 2:
        frames = [frames]
    frames = [_check_frame(f, i) for i, f in enumerate(frames)]
    if len(frames) != spec.n_frames:
        raise InputError(f"kernel {name!r} takes {spec.n_frames} frame(s), got {len(frames)}")
    if len({f.shape for f in frames}) != 1:
        raise InputError(f"frames differ in shape: {[f.shape for f in frames]}")
    try:
        config = cfg.from_mapping(spec.config_cls, dict(params or {}))
    except ConfigError as exc:
        raise ConfigError(f"kernel {name!r}: {exc}") from None
    if noise_level not in (0, 1, 2, 3):
        raise InputError(f"noise level must be 0, 1, 2 or 3, got {noise_level!r}")
    h, w = frames[0].shape
    chip_config = chip or ChipConfig(height=h, width=w)
    if (chip_config.height, chip_config.width) != (h, w):
        raise InputError(f"frames are {h} x {w} but the chip is {chip_config.height} x {chip_config.width}")
    ppa = PPA(chip_config, error=noise_level, rng=seed, fused=fused)
    outputs = spec.run(ppa, frames, config)
    return KernelResult(outputs=outputs, counts=ppa.counts(), config=config)


def config_dict(result: KernelResult) -> dict[str, Any]:
    """The parameters of a result as a plain dict."""
    return dataclasses.asdict(result.config)
