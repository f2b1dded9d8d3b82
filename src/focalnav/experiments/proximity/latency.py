"""``proximity-latency-v1``: the proximity paper's Table I from the cost model.

Frames rendered by the world simulator (a proximity room, the RC car driving its route at
50 Hz) go through the 40-feature pipeline on the simulated SCAMP-5. Each trial reports, per
stage, the instruction count and the estimated chip time next to Table I, the simulator's own
wall time, and, for the whole frame, the chip time against the paper's 2.5-3.5 ms, the wall
time of the conventional OpenCV/NumPy version of the same features on the same frames, and the
correlation of the PPA's features with that version per feature type.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from focalnav.experiments.figures import new_figure, save_png
from focalnav.experiments.registry import Experiment, Metric, Trial, register
from focalnav.systems.proximity.baseline import baseline_features
from focalnav.systems.proximity.features import (
    FEATURE_TYPES,
    PAPER_TABLE_I,
    PAPER_TOTAL_US,
    STAGES,
    extract_features,
    latency_table,
    scenario_frames,
)


def _trials(profile: str) -> Sequence[Trial]:
    if profile == "quick":
        return [Trial("train-room-a/noise0", {"scenario": "proximity-train-room-a-v1", "frames": 6,
                                              "noise_level": 0}, seed=0)]
    return [Trial(f"{sc.split('-', 1)[1].removesuffix('-v1')}/noise{lvl}",
                  {"scenario": sc, "frames": 30, "noise_level": lvl}, seed=0)
            for sc in ("proximity-train-room-a-v1", "proximity-train-room-b-v1", "proximity-test-room-v1")
            for lvl in (0, 3)]


def _run(trial: Trial) -> list[Metric]:
    import time

    frames = scenario_frames(trial.params["scenario"], int(trial.params["frames"]), seed=trial.seed)
    level = int(trial.params["noise_level"])
    rows = latency_table(frames, error=level, seed=trial.seed)
    metrics = []
    for row in rows:
        exact = row.paper_low_us == row.paper_high_us
        metrics.append(Metric(f"{row.stage}/chip_time", row.chip_us, "us",
                              paper=row.paper_low_us if exact else None,
                              note=f"Table I: {row.paper_name}"
                                   + ("" if exact else f", {row.paper_low_us:.0f}-{row.paper_high_us:.0f} us")))
        metrics.append(Metric(f"{row.stage}/instructions", row.instructions, "instructions"))
        metrics.append(Metric(f"{row.stage}/sim_time", row.wall_us, "us", note="simulator, one core"))
    # cycles per instruction that would make the instruction-bound stages match Table I
    bound = [r for r in rows if r.stage in ("fast", "parallax", "bandpass") and r.instructions]
    fit = [r.paper_low_us * 1e-6 * 10e6 / r.instructions for r in bound]
    metrics.append(Metric("implied_cycles_per_instruction", float(np.median(fit)), "cycles",
                          note="median over FAST, parallax, band-pass of Table I time x 10 MHz / our "
                               "instruction count; our cost model assumes 1"))
    total_chip = sum(r.chip_us for r in rows)
    metrics.append(Metric("total/chip_time", total_chip, "us", paper=float(PAPER_TOTAL_US[0]),
                          note="Table I total 2500-3500 us", paper_kind="range",
                          paper_high=float(PAPER_TOTAL_US[1]), better="lower"))
    metrics.append(Metric("total/sim_time", sum(r.wall_us for r in rows) / 1e3, "ms",
                          note="simulated 40-feature pipeline per frame, one core"))
    seq = extract_features(frames, error=level, seed=trial.seed)
    start = time.perf_counter()
    base, _ = baseline_features(frames)
    base_ms = (time.perf_counter() - start) / len(frames) * 1e3
    metrics.append(Metric("baseline/time", base_ms, "ms", note="OpenCV/NumPy version, per frame"))
    n = seq.vectors.shape[1] // 4
    for k, kind in enumerate(FEATURE_TYPES):
        a = seq.vectors[1:, k * n:(k + 1) * n].ravel()
        b = base[1:, k * n:(k + 1) * n].ravel()
        same = float(np.mean(a == b))
        corr = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else (1.0 if same == 1.0 else 0.0)
        metrics.append(Metric(f"baseline/{kind}/correlation", corr, "",
                              note="PPA vs OpenCV features, frames 2..T"))
        metrics.append(Metric(f"baseline/{kind}/equal", same, "fraction"))
    return metrics


def _figures(rows, out_dir: Path) -> list[Path]:
    fig = new_figure(7.5, 3.6)
    ax = fig.add_subplot()
    level0 = [r for r in rows if r.params.get("noise_level") == 0]
    ours = [float(np.mean([r.value for r in level0 if r.metric == f"{s}/chip_time"])) for s in STAGES]
    low = [PAPER_TABLE_I[s][1] for s in STAGES]
    high = [PAPER_TABLE_I[s][2] for s in STAGES]
    x = np.arange(len(STAGES))
    ax.bar(x - 0.2, ours, 0.4, label="ours (cost model)", color="#4a7ab0")
    ax.bar(x + 0.2, high, 0.4, label="paper, Table I (upper value)", color="#d9a441")
    ax.bar(x + 0.2, low, 0.4, label="paper, Table I (lower value)", color="#b07a1a")
    ax.set_xticks(x, [s.replace("_", " ") for s in STAGES], fontsize=7, rotation=30, ha="right")
    ax.set_xlabel("pipeline stage")
    ax.set_ylabel("time per frame (us)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("proximity pipeline latency by stage")
    return [save_png(fig, out_dir / "proximity-latency.png", caption=(
        "Chip time per frame of each stage of the 40-feature pipeline on a log scale: ours from the PPA "
        "cost model at error level 0 (blue) beside the paper's Table I (yellow bar up to its upper "
        "value, the darker part up to its lower value where Table I gives a range)."))]


EXPERIMENT = register(Experiment(
    id="proximity-latency-v1",
    title="Proximity features: per-stage latency vs the paper's Table I",
    summary=("Renders a proximity room with the world simulator, runs the 40-feature on-sensor "
             "pipeline (HDR capture, egomotion by GlobalSum, FAST-16, static/dynamic corners by "
             "events, motion parallax and its erosion step count, band-pass fill rate) on the "
             "simulated SCAMP-5, and puts each stage's estimated chip time next to Table I "
             "(2.5-3.5 ms in all), with the simulator's time and the conventional OpenCV version's."),
    paper="proximity-estimation-on-sensor-features",
    trials=_trials,
    run_trial=_run,
    figures=_figures,
    departures=(
        "Chip times come from instruction counts at an assumed 10 MHz, 1 cycle per instruction, "
        "plus assumed read-out durations (focalnav.ppa.costs); the paper measured hardware.",
        "Frames are rendered by focalnav.world (a room with textured boxes), not recorded.",
        "Thresholds, blur strengths and the HDR exposures are stated choices where the paper "
        "gives none (focalnav.systems.proximity.ProximityFeatureConfig).",
    ),
))
