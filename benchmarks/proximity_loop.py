"""Benchmark of the closed proximity loop: real-time factor of the avoidance trial at 50 Hz,
and where each step's host time goes (render, features, networks, physics and the rest).

Run: ``python benchmarks/proximity_loop.py [--duration S] [--repeat R] [--levels 0 3]``.
Each repeat runs :func:`focalnav.systems.proximity.avoid.run_avoidance_trial` (RC car,
``proximity-test-room-v1``, networks mode, seed 0) once per error level, the levels interleaved
within a repeat, on one core (OpenCV threads 1); the repeat with the least CPU time per level is kept (the machine
is shared). The three networks are untrained ``layrecnet``s (12 hidden units, mask 1111, weights
drawn from a fixed seed): a step costs what a trained one costs, and their readings only steer
the car. Stage times are the trial's own (:class:`~focalnav.systems.proximity.avoid.StageTimes`,
a few clock reads per step around the render, feature and network calls and around the
simulated run; the numbers the report shows for ``proximity-avoidance-v6``); "physics and
rest" is the run's CPU time minus those (vehicle dynamics, collision checks, IR sensors,
controller, bookkeeping, the feature masking before the networks). Only the loop is timed:
the trial's set-up (scene, the chip's fixed-pattern maps; ~0.2 s at level 3) is not. Until
this change the benchmark wrapped the same calls with ``unittest.mock`` and timed the whole
trial call; on one run (load 2.9) the wrapped and the trial's own stage times agreed within
0.12 ms per step, the set-up then adding ~2.2 ms per step at level 3 in a 2 s trial.

Real-time factor = simulated seconds / seconds taken (> 1: faster than real time), printed
for wall time and for the process's CPU time. The verdicts use CPU time: on a shared machine
wall time also counts the time the process waited for a core, while CPU time is the one core's
work (cache contention from other jobs still inflates it, so it errs on the slow side). On an
idle machine the two agree.

Targets (issue 20), each with a verdict computed from the measured number:
- level 0: >= 3x real time at 50 Hz;
- level 3: >= 1x real time at 50 Hz.
"""

from __future__ import annotations

import argparse
import os
import sys

import cv2
import numpy as np

from focalnav.learn.recurrent import LayerRecurrentNet, n_params_for
from focalnav.systems.proximity import avoid
from focalnav.systems.proximity.features import mask_features
from focalnav.systems.proximity.train import TrainedProximityNet

TARGETS = {0: 3.0, 3: 1.0}  # error level -> real-time factor at least
RATE_HZ = 50.0
N_HIDDEN = 12
MASK = "1111"


def untrained_nets(seed: int = 0) -> tuple[TrainedProximityNet, ...]:
    """Three networks (left, centre, right) with small seeded random weights."""
    rng = np.random.default_rng(seed)
    n_in = mask_features(np.zeros(40), MASK).size
    nets = []
    for side in ("left", "centre", "right"):
        params = rng.normal(0.0, 0.1, n_params_for(n_in, N_HIDDEN, 1))
        net = LayerRecurrentNet(n_in, N_HIDDEN, 1, params, input_min=np.zeros(n_in),
                                input_max=np.full(n_in, 20.0), target_min=np.array([0.1]),
                                target_max=np.array([0.8]))
        nets.append(TrainedProximityNet(net=net, side=side, mask=MASK, n_hidden=N_HIDDEN, sample=0,
                                        lead=0, trainer="none", train_mse=np.nan, test_mse=(),
                                        mean_test_mse=np.nan, epochs=0, train_s=0.0,
                                        n_train_sequences=0))
    return tuple(nets)


def timed_trial(level: int, nets, duration_s: float, seed: int) -> dict[str, float]:
    """One trial at error ``level``: CPU seconds per stage (the trial's
    :class:`~focalnav.systems.proximity.avoid.StageTimes`), wall and CPU totals of the loop,
    simulated time."""
    trial = avoid.run_avoidance_trial("car", nets, seed=seed, duration_s=duration_s, error=level,
                                      rate_hz=RATE_HZ)
    st = trial.stage_times
    n = st.steps
    return {"render": st.render_ms * n / 1e3, "features": st.features_ms * n / 1e3,
            "nets": st.networks_ms * n / 1e3, "physics and rest": st.rest_ms * n / 1e3,
            "total": st.wall_ms * n / 1e3, "cpu": st.total_ms * n / 1e3,
            "simulated": n / RATE_HZ, "steps": n}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated seconds per trial")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 3], choices=range(4))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    nets = untrained_nets()
    timed_trial(args.levels[0], nets, 0.1, args.seed)  # warm-up: imports, numba cache, textures
    best: dict[int, dict[str, float]] = {}
    for _ in range(args.repeat):
        for level in args.levels:
            t = timed_trial(level, nets, args.duration, args.seed)
            if level not in best or t["cpu"] < best[level]["cpu"]:
                best[level] = t
    print(f"Closed proximity loop, RC car, networks mode, {RATE_HZ:.0f} Hz, {args.duration:g} s "
          f"requested (a collision ends a run sooner: steps / {RATE_HZ:.0f} Hz is what was simulated), "
          f"best of {args.repeat}, one core\n")
    stages = ("render", "features", "nets", "physics and rest")
    head = (f"{'level':>5} {'steps':>5} " + " ".join(f"{s:>16}" for s in stages)
            + f" {'ms/step':>8} {'x real (wall)':>13} {'x real (CPU)':>12}")
    print("stage columns: CPU time per step; ms/step: wall time per step")
    print(head + "\n" + "-" * len(head))
    for level in args.levels:
        t = best[level]
        n = t["steps"]
        cells = " ".join(f"{t[s] / n * 1e3:13.2f} ms" for s in stages)  # CPU time per step
        print(f"{level:>5} {n:>5.0f} {cells} {t['total'] / n * 1e3:8.2f} "
              f"{t['simulated'] / t['total']:13.2f} {t['simulated'] / t['cpu']:12.2f}")
    print("\nTargets (issue 20):")
    for level in args.levels:
        if level in TARGETS:
            rt = best[level]["simulated"] / best[level]["cpu"]
            ok = rt >= TARGETS[level]
            print(f"  level {level}: >= {TARGETS[level]:g}x real time at {RATE_HZ:.0f} Hz (CPU time): "
                  f"{rt:.2f}x ({'met' if ok else 'NOT met'})")
    print(f"\n  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
