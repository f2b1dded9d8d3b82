"""Proximity system: control latency from image capture to the three networks' outputs
(paper IV-D: Table I's chip time, 220 us for the three N = 12 networks on the Cortex-M4, under
4 ms in all).

- Chip time: the 40-feature pipeline's instruction counts through the PPA cost model
  (:func:`focalnav.systems.proximity.features.latency_table`).
- Network time on the MCU: operation counts of one step (:func:`focalnav.learn.step_operations`)
  times per-operation cycle costs of a Cortex-M4F (:class:`McuModel`; assumed figures, stated
  below), at the LPC4357's 204 MHz.
- Our wall time: the simulated pipeline and the three networks' ``step`` in NumPy, measured.

Cortex-M4F figures (assumed; the paper gives only the 220 us total): single-precision FPU, a
multiply-accumulate with its two operand loads from SRAM about 4 cycles in plain C, ``tanhf``
from a C library about 250 cycles, 20 cycles of loop and call overhead per layer.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from focalnav.core.errors import InputError
from focalnav.learn import LayerRecurrentNet, step_operations

#: Paper IV-D: the three networks (N = 12) on the M4 core, and the control latency bound.
PAPER_NETWORKS_US = 220.0
PAPER_LATENCY_MS = 4.0


@dataclass(frozen=True)
class McuModel:
    """Cycle costs of a microcontroller core running the networks (defaults: Cortex-M4F at the
    paper's LPC4357 clock; the per-operation cycles are assumptions, see the module docstring)."""

    clock_hz: float = 204e6
    cycles_per_mac: float = 4.0
    cycles_per_add: float = 2.0
    cycles_per_tanh: float = 250.0
    cycles_per_layer: float = 20.0

    def __post_init__(self) -> None:
        for name in ("clock_hz", "cycles_per_mac", "cycles_per_add", "cycles_per_tanh", "cycles_per_layer"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0) or (name == "clock_hz" and v == 0):
                raise InputError(f"McuModel.{name} must be a finite number > 0, got {v!r}")

    def step_seconds(self, n_in: int, n_hidden: int, n_out: int = 1) -> float:
        """Time (s) of one step of one network on this core."""
        ops = step_operations(n_in, n_hidden, n_out)
        cycles = (ops.macs * self.cycles_per_mac + ops.adds * self.cycles_per_add
                  + ops.tanh * self.cycles_per_tanh + 3 * self.cycles_per_layer)
        return cycles / self.clock_hz


CORTEX_M4 = McuModel()


@dataclass(frozen=True)
class ControlLatency:
    """Latency of one control step.

    Attributes
    ----------
    chip_s : float, s, estimated chip time of the 40-feature pipeline (cost model)
    networks_mcu_s : float, s, the three networks on the MCU model
    total_s : float, s, chip_s + networks_mcu_s (the controller itself is negligible, as in the paper)
    networks_wall_s : float, s, our NumPy ``step`` of the three networks, measured (median)
    pipeline_wall_s : float, s, our simulated feature pipeline, measured (mean per frame)
    n_params : int, parameters of one network
    """

    chip_s: float
    networks_mcu_s: float
    total_s: float
    networks_wall_s: float
    pipeline_wall_s: float
    n_params: int


def networks_wall_time(nets: Sequence[LayerRecurrentNet], *, steps: int = 200, seed: int = 0) -> float:
    """Median wall time (s) of stepping every network in ``nets`` once, over ``steps`` steps of
    seeded random inputs."""
    if steps < 1 or not nets:
        raise InputError("networks_wall_time needs at least one network and one step")
    rng = np.random.default_rng(seed)
    xs = [rng.uniform(-1, 1, size=(steps, n.n_in)) for n in nets]
    for n in nets:
        n.reset()
    times = np.empty(steps)
    for k in range(steps):
        start = time.perf_counter()
        for n, x in zip(nets, xs, strict=True):
            n.step(x[k])
        times[k] = time.perf_counter() - start
    return float(np.median(times))


def control_latency(chip_s: float, pipeline_wall_s: float, *, n_in: int = 40, n_hidden: int = 12,
                    n_nets: int = 3, mcu: McuModel = CORTEX_M4, seed: int = 0) -> ControlLatency:
    """The latency of one control step with ``n_nets`` networks of ``n_in``-``n_hidden``-1
    (weights drawn from ``seed``: the time does not depend on them)."""
    if not (np.isfinite(chip_s) and chip_s >= 0 and np.isfinite(pipeline_wall_s) and pipeline_wall_s >= 0):
        raise InputError(f"chip_s and pipeline_wall_s must be finite and >= 0, got {chip_s!r}, {pipeline_wall_s!r}")
    nets = [LayerRecurrentNet.create(n_in, n_hidden, 1, rng=seed * 1000 + k) for k in range(n_nets)]
    mcu_s = n_nets * mcu.step_seconds(n_in, n_hidden, 1)
    return ControlLatency(chip_s=float(chip_s), networks_mcu_s=mcu_s, total_s=float(chip_s) + mcu_s,
                          networks_wall_s=networks_wall_time(nets, seed=seed), pipeline_wall_s=float(pipeline_wall_s),
                          n_params=nets[0].n_params)


__all__ = ["CORTEX_M4", "PAPER_LATENCY_MS", "PAPER_NETWORKS_US", "ControlLatency", "McuModel", "control_latency",
           "networks_wall_time"]
