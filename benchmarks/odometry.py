"""Benchmark of the odometry system's per-frame work on one core, on the same frames.

Run: ``python benchmarks/odometry.py [--frames N] [--repeat R]``. Flies the multirotor 8 m at
5 m AGL over the simulated field at 200 Hz, renders the downward camera's frames once, then
times, per frame,

- the on-sensor key-frame alignment VO at error level 0 (the baseline of the ratios) and at
  error level 3 (noise needs the micro-op path),
- the PX4FLOW-style flow sensor (64 x 64 binned, 8 x 8 blocks, +-8 px SAD),
- the conventional OpenCV VO (feature tracking + 4-DOF similarity fit),
- the odometry system's TrackingVO (the level-0 VO with its constant-velocity search start),

and prints frames/s and the ratio to the level-0 VO measured in the same run. The issue's target:
the simulated on-sensor VO at level 0 runs >= 200 frames/s on one core (real time for the paper's
200 Hz flights). The peers are interleaved -- each repeat runs one pass of every peer, in turn,
so that a change of the shared machine's load hits them all alike -- and each peer's best pass
counts. Two rates per peer: frames per wall-clock second and frames per second of this
process's CPU time (``time.process_time``: what one core would give it alone; on a shared,
loaded machine the wall-clock rate measures the load). The verdict uses the CPU-time rate
when the machine is loaded (1-minute load average above the cores) and says which.

``--speed-limit`` measures instead how fast the VO can be flown: sequences cut from the
upsampled scikit-image moon photograph (4x, cubic) at constant image speeds (ramped up over 40
frames, 30 deg course, 120 frames or fewer at the highest speeds), read by the plain search and by TrackingVO (prediction);
the ratio of the measured to the true motion and the frames flagged saturated, and the speed in
m/s at 5 m AGL and 200 Hz (the paper's flights) for each px/frame.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from focalnav.ppa.kernels.alignment import AlignmentVO
from focalnav.systems.odometry import mission
from focalnav.systems.odometry.opencv_vo import OpenCVVO
from focalnav.systems.odometry.px4flow import PX4Flow
from focalnav.systems.odometry.vo import TrackingVO


def frames(n: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    flight = mission.fly(waypoints=np.array([[8.0, 12.5, 5.0]]), start=(0.0, 12.5, 5.0, 0.0),
                         frame_rate_hz=200, seed=1)
    irr = [mission.render_frame(flight, int(s)) for s in flight.frame_steps[:n]]
    grey = [np.clip(np.round(f * 255), 0, 255).astype(np.uint8) for f in irr]
    return irr, grey


def one_pass(make, inputs: list[np.ndarray]) -> tuple[float, float]:
    """Frames/s of one pass over ``inputs`` with a fresh pipeline from ``make()``: per wall-clock
    second and per second of this process's CPU time."""
    step = make()
    start, cpu = time.perf_counter(), time.process_time()
    for x in inputs:
        step(x)
    return len(inputs) / (time.perf_counter() - start), len(inputs) / max(time.process_time() - cpu, 1e-9)


def interleaved_rates(peers: dict, repeat: int) -> dict[str, tuple[float, float]]:
    """Best (wall, CPU-time) frames/s of each peer ``{name: (make, inputs)}`` over ``repeat``
    rounds, every round one pass of each peer in turn (interleaved)."""
    best = dict.fromkeys(peers, (0.0, 0.0))
    for _ in range(repeat):
        for name, (make, inputs) in peers.items():
            wall, cpu = one_pass(make, inputs)
            best[name] = (max(best[name][0], wall), max(best[name][1], cpu))
    return best


def speed_limit(speeds=(1, 2, 4, 6, 8, 12, 16, 24), n: int = 120, ramp: int = 40) -> list[tuple]:
    """(px/frame, ratio plain, saturated plain, ratio predicted, saturated predicted) per speed."""
    import math

    import cv2
    from skimage import data

    big = cv2.resize(data.moon(), None, fx=4, fy=4, interpolation=cv2.INTER_CUBIC).astype(np.float32)
    h, w = big.shape
    c = math.radians(30)
    rows = []
    for v in speeds:
        m = min(n, ramp + int(1100 / v))  # stay inside the 2048 px photograph
        speed = np.minimum(np.arange(m) / ramp, 1.0) * v
        pos = np.cumsum(speed[:, None] * [math.cos(c), math.sin(c)], axis=0)
        pos -= pos.mean(axis=0)
        frames = [big[int(h / 2 - y) - 128:int(h / 2 - y) + 128, int(w / 2 + x) - 128:int(w / 2 + x) + 128] / 255.0
                  for x, y in np.round(pos).astype(int)]
        d = np.round(pos[-1]).astype(int) - np.round(pos[0]).astype(int)
        true = np.array([-d[0], d[1]], float)  # content (col, row): the camera east / north, the content west / down
        out = [v]
        for predict in (False, True):
            vo = TrackingVO(predict=predict)
            steps = [vo.step(f) for f in frames]
            total = np.sum([s.motion_px for s in steps], axis=0)
            out += [float(total @ true / (true @ true)), sum(s.saturated for s in steps)]
        rows.append(tuple(out))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=400, help="frames per pass (default 400: 2 s at 200 Hz)")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best counts (default 3)")
    ap.add_argument("--speed-limit", action="store_true", help="measure the VO's speed limit instead")
    args = ap.parse_args(argv)
    if args.speed_limit:
        from focalnav.systems.odometry.geometry import metres_per_pixel

        mps = float(metres_per_pixel(5.0)) * 200.0  # m/s per px/frame at 5 m, 200 Hz
        print("px/frame  m/s@5m,200Hz  plain: read/true saturated  predicted: read/true saturated")
        for v, r0, s0, r1, s1 in speed_limit():
            print(f"{v:8g}  {v * mps:12.1f}  {r0:17.3f} {s0:9d}  {r1:21.3f} {s1:9d}")
        return 0
    import os

    import cv2

    cv2.setNumThreads(1)  # one core, as the chip simulation
    irr, grey = frames(args.frames)
    load = os.getloadavg()[0]
    cores = os.cpu_count() or 1
    print(f"{len(irr)} frames of {irr[0].shape[1]} x {irr[0].shape[0]}, best of {args.repeat} interleaved "
          f"rounds, one core")
    rates = interleaved_rates({
        "on-sensor VO, level 0": (lambda: AlignmentVO(noise_level=0).step, irr),
        "on-sensor VO, level 3": (lambda: AlignmentVO(noise_level=3).step, irr),
        "TrackingVO, level 0": (lambda: TrackingVO(noise_level=0).step, irr),
        "PX4FLOW-style": (lambda: PX4Flow(focal_px=274.5).step, grey),
        "OpenCV VO": (lambda: OpenCVVO().step, grey),
    }, args.repeat)
    base_wall, base_cpu = rates["on-sensor VO, level 0"]
    print(f"{'':24s} {'wall':>8s}           {'CPU time':>8s}")
    for name, (wall, cpu) in rates.items():
        print(f"{name:24s} {wall:8.0f} frames/s {cpu:8.0f} frames/s   x{cpu / base_cpu:5.2f} of on-sensor VO level 0 "
              f"(CPU time; wall x{wall / base_wall:4.2f})")
    loaded = load > cores
    base = base_cpu if loaded else base_wall
    which = (f"CPU-time rate (load {load:.1f} on {cores} cores: the wall-clock rate measures the load)" if loaded
             else f"wall-clock rate (load {load:.1f} on {cores} cores)")
    print(f"target >= 200 frames/s for the level-0 VO: {'met' if base >= 200 else 'NOT met'} ({base:.0f}, {which})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
