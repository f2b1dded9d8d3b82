"""``proximity-control-latency-v1``: latency from image capture to the networks' outputs
(proximity paper IV-D: three N = 12 networks take 220 us on the Cortex-M4; control latency
under 4 ms).

Each trial renders frames of a proximity room, runs the 40-feature pipeline on the simulated
SCAMP-5 for the chip time (cost model) and our wall time, and adds the three networks of
hidden size N: their time on a Cortex-M4F model at 204 MHz
(:class:`focalnav.systems.proximity.latency.McuModel`) and our NumPy ``step`` time.

Profiles: ``quick`` N = 12 on 6 frames; ``full`` N = 4, 8, 12, 16 on 30 frames.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.proximity.features import PAPER_TOTAL_US, latency_table, scenario_frames
from focalnav.systems.proximity.latency import PAPER_LATENCY_MS, PAPER_NETWORKS_US, control_latency

SCENARIO = "proximity-train-room-a-v1"


def _trials(profile: str) -> Sequence[Trial]:
    if profile == "quick":
        return [Trial("N12", {"n_hidden": 12, "frames": 6, "scenario": SCENARIO}, seed=0)]
    return [Trial(f"N{n:02d}", {"n_hidden": n, "frames": 30, "scenario": SCENARIO}, seed=0) for n in (4, 8, 12, 16)]


@functools.lru_cache(maxsize=4)
def _chip(scenario: str, frames: int, seed: int) -> tuple[float, float]:
    rows = latency_table(scenario_frames(scenario, frames, seed=seed), seed=seed)
    return sum(r.chip_us for r in rows) * 1e-6, sum(r.wall_us for r in rows) * 1e-6


def _run(trial: Trial) -> list[Metric]:
    n = int(trial.params["n_hidden"])
    chip_s, wall_s = _chip(str(trial.params["scenario"]), int(trial.params["frames"]), trial.seed)
    lat = control_latency(chip_s, wall_s, n_hidden=n, seed=trial.seed)
    at12 = n == 12
    return [
        Metric("chip_time", lat.chip_s * 1e3, "ms", paper=float(np.mean(PAPER_TOTAL_US)) / 1e3,
               note="40-feature pipeline, cost model; Table I 2.5-3.5 ms",
               paper_kind="range", paper_high=PAPER_TOTAL_US[1] / 1e3, better="lower"),
        Metric("networks_mcu_time", lat.networks_mcu_s * 1e6, "us", paper=PAPER_NETWORKS_US if at12 else None,
               note="three networks on a Cortex-M4F model at 204 MHz" + ("; paper IV-D, N = 12" if at12 else "")),
        Metric("control_latency", lat.total_s * 1e3, "ms", paper=PAPER_LATENCY_MS,
               note="chip + networks on the MCU; paper: under 4 ms", paper_kind="upper_bound",
               better="lower", headline="control latency (chip + three networks) under 4 ms"),
        Metric("under_4ms", float(lat.total_s < PAPER_LATENCY_MS * 1e-3), "", note="1 = meets the paper's bound"),
        Metric("networks_wall_time", lat.networks_wall_s * 1e6, "us", note="our NumPy step of the three networks (median)"),
        Metric("pipeline_wall_time", lat.pipeline_wall_s * 1e3, "ms", note="our simulated feature pipeline per frame"),
        Metric("network_params", float(lat.n_params), "", paper=700.0 if at12 else None, paper_kind="upper_bound",
               note="one 40-N-1 layer-recurrent network; the paper: < 700"),
    ]


def _figures(rows, out_dir: Path) -> list[Path]:
    by = {}
    for r in rows:
        by.setdefault(int(r.params["n_hidden"]), {})[r.metric] = r.value
    if not by:
        return []
    ns = sorted(by)
    fig = new_figure(6.0, 3.4)
    ax = fig.add_subplot()
    x = np.arange(len(ns))
    chip = np.array([by[n].get("chip_time", np.nan) for n in ns])
    nets = np.array([by[n].get("networks_mcu_time", np.nan) for n in ns]) / 1e3
    ax.bar(x, chip, 0.5, label="chip (cost model)", color="#4a7ab0")
    ax.bar(x, nets, 0.5, bottom=chip, label="3 networks, Cortex-M4F model", color="#d9a441")
    ax.axhline(PAPER_LATENCY_MS, color="tab:red", ls="--", lw=1, label="paper: < 4 ms")
    ax.set_xticks(x, [f"N = {n}" for n in ns])
    ax.set_xlabel("hidden units per network, N")
    ax.set_ylabel("latency per control step (ms)")
    ax.legend(fontsize=7)
    ax.set_title("proximity control latency (paper IV-D)")
    return [save_png(fig, out_dir / "proximity-control-latency.png", caption=(
        "Time from image capture to the three networks' outputs for each network size N: the feature "
        "pipeline's chip time from the PPA cost model (blue) with the three networks on a Cortex-M4F "
        "model stacked on top (yellow). Bars below the red dashed line meet the paper's < 4 ms."))]


EXPERIMENT = register(Experiment(
    id="proximity-control-latency-v1",
    title="Proximity control latency: chip time + three networks on a Cortex-M4 (paper IV-D)",
    summary=("Latency from image capture to the three networks' outputs: the 40-feature "
             "pipeline's chip time from the PPA cost model plus the three layer-recurrent "
             "networks on a Cortex-M4F model at 204 MHz, next to the paper's 220 us for the "
             "networks (N = 12) and under 4 ms in all; with our simulator's wall times."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run,
    figures=_figures,
    departures=(
        "The M4's per-operation cycle costs (4 per multiply-accumulate, 250 per tanhf, 2 per add, "
        "20 per layer) are assumptions; the paper measured 220 us on hardware.",
        "Chip time uses the cost model of proximity-latency-v1 (10 MHz, one cycle per "
        "instruction): it undercounts Table I's instruction-bound stages (see that experiment).",
    ),
))
