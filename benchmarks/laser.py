"""Benchmark of the laser system's per-frame work on one core: dot detection + ranging.

Run: ``python benchmarks/laser.py [--frames N] [--repeat N]``. Renders 640 x 480 webcam frames
of a wall with the two laser dots (the simulated webcam of ``focalnav.systems.laser.sim``),
normal and over-exposed (a bright wall at 2.5x gain: a sixth of the picture saturated), then
times per frame, interleaved in one loop,

- the baseline: an OpenCV colour threshold (``cv2.inRange`` on red, connected components, the
  two largest blobs' centroids),
- the robust detector + each pointer's line + PCHIP ranging (the target: <= 15 ms per frame),
- the faithful detector (Algorithms 1-2, vectorised) + the global Lagrange polynomial,

and prints each time, its ratio to the baseline and a verdict against the 15 ms target.
Timings are the best of the repeats: machines are shared.

``python benchmarks/laser.py --accuracy`` prints instead the ranging accuracy behind the default
method (docs/laser.md): held-out rms error of every method and of ``auto`` on the pinhole
tables (selection seeds 0-9, test seeds 1000-1004), Table 1's leave-one-out error, and the
``calibrate-frames`` rig (rendered walls at 8 distances) on both held-out wall sets, each
beside a nearest-node lookup (the table's closest position's distance: a method that does
nothing useful between nodes).
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from focalnav.core.geometry import FORWARD_CAM2BODY, Pose
from focalnav.systems.laser.calibration import Calibration, RigCalibration, paper_table
from focalnav.systems.laser.ranging import range_frame
from focalnav.systems.laser.sim import WebcamConfig, render_laser_frame, rig, wall_scene
from focalnav.world.scenarios import CameraMount

TARGET_MS = 15.0


def frames(n: int, *, over: bool) -> list[np.ndarray]:
    _, pointers = rig()
    mount = CameraMount("webcam", 640, 480, 60.0, Pose(FORWARD_CAM2BODY, [0.08, 0.0, 0.15]), 15.0)
    rng = np.random.default_rng(0)
    kw = {"albedo": 0.95, "texture": "noise"} if over else {}
    return [render_laser_frame(wall_scene(float(d), **kw), mount, pointers, Pose(), webcam=WebcamConfig(),
                               rng=rng, gain=2.5 if over else 1.0).rgb
            for d in np.linspace(0.1, 1.3, n)]


def opencv_threshold(rgb: np.ndarray) -> tuple[float, float]:
    """The baseline: red pixels by a colour range, the two largest blobs' centroid columns."""
    mask = cv2.inRange(rgb, (200, 0, 0), (255, 230, 230))
    n, _, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    order = np.argsort(stats[1:, cv2.CC_STAT_AREA])[::-1][:2] + 1
    cols = sorted(float(cents[k, 0]) for k in order) if n > 1 else []
    return (cols[0] if cols else np.nan), (cols[1] if len(cols) > 1 else np.nan)


def nearest_node(cal: Calibration, positions: np.ndarray) -> np.ndarray:
    """The baseline estimator: the distance of the table's nearest position (NaN outside)."""
    x = np.asarray(positions, float)
    k = np.abs(x[..., None] - cal.positions).argmin(axis=-1)
    lo, hi = cal.span
    return np.where((x >= lo) & (x <= hi), cal.distances_m[k], np.nan)


def _rms_pct(est: np.ndarray, true: np.ndarray) -> str:
    ok = np.isfinite(est)
    rel = (est[ok] - true[ok]) / true[ok]
    return f"{100 * np.sqrt(np.mean(rel ** 2)):6.2f} %" + ("" if ok.all() else f" ({(~ok).sum()} unranged)")


def accuracy() -> int:
    """Print the accuracy figures of docs/laser.md (see the module docstring)."""
    from focalnav.systems.laser.calibration import METHODS, assess_table
    from focalnav.systems.laser.ranging import calibrate_frames
    from focalnav.systems.laser.sim import pinhole_position, pinhole_table, wall_frames

    names = (*METHODS, "auto")
    for label, seeds in (("selection", range(10)), ("test", range(1000, 1005))):
        print(f"pinhole tables, {label} seeds {seeds.start}-{seeds.stop - 1} (12 points 0.3-4 m, 0.1 px noise),"
              " held-out rms over 300 distances:")
        for seed in seeds:
            pos, dist, params = pinhole_table(seed)
            held = np.random.default_rng(seed + 1).uniform(0.3, 4.0, 300)
            x = pinhole_position(held, params)
            cells = [f"nearest {_rms_pct(nearest_node(Calibration.fit(pos, dist, 'pchip'), x), held)}"]
            for m in names:
                cal = Calibration.fit(pos, dist, m)
                tag = f"auto={cal.method}" if m == "auto" else m
                cells.append(f"{tag} {_rms_pct(cal.distance(x), held)}")
            print(f"  seed {seed:4d}: " + " | ".join(cells))
    pos, dist = paper_table()
    reps = assess_table(pos, dist)
    print("Table 1, leave-one-out rms: " + " | ".join(f"{r.method} {r.loo_rms_pct:.2f} %" for r in reps)
          + f" | auto={Calibration.fit(pos, dist).method}")
    train = [0.1, 0.16, 0.25, 0.35, 0.5, 0.7, 1.0, 1.4]  # as tests/cli/test_laser_cli.py
    rgbs, ds, _ = wall_frames(train, n_frames=1, rng=5)
    tables = calibrate_frames(rgbs, ds).tables
    print(f"calibrate-frames rig, walls at {train} m (seed 5):")
    for side, (tp, td) in enumerate(tables):
        reps = assess_table(tp, td)
        print(f"  {('left', 'right')[side]} leave-one-out rms: "
              + " | ".join(f"{r.method} {r.loo_rms_pct:.2f} %" for r in reps))
    for label, walls, seed in (("held-out set (acceptance)", (0.11, 0.2, 0.42, 0.85, 1.3), 91),
                               ("first held-out set", (0.13, 0.3, 0.6, 1.2), 77)):
        hr, _, sims = wall_frames(walls, n_frames=1, rng=seed)
        true = np.array([s.true_distance_m for s in sims])
        print(f"  {label} {walls} m (seed {seed}), largest |error| over both dots:")
        for m in ("nearest", *names):
            cal_m = calibrate_frames(rgbs, ds, method="pchip" if m == "nearest" else m).calibration
            est = []
            for f in hr:
                fr = range_frame(f, cal_m)
                pos2 = fr.detection.positions
                est.append([nearest_node(c, np.array(q)) for c, q in zip(cal_m.pointers, pos2, strict=True)]
                           if m == "nearest" else [fr.left.distance_m, fr.right.distance_m])
            err = 100 * np.abs(np.array(est, float) - true) / true
            tag = f"auto={cal_m.method}" if m == "auto" else m
            print(f"    {tag:<22s} {np.nanmax(err):6.2f} %   (per wall: "
                  + ", ".join(f"{v:.2f}" for v in np.nanmax(err, axis=1)) + ")")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--accuracy", action="store_true", help="print the ranging accuracy figures instead")
    args = parser.parse_args(argv)
    if args.accuracy:
        return accuracy()
    cv2.setNumThreads(1)
    pos, dist = paper_table()
    lagr = RigCalibration.mirrored(Calibration.fit(pos, dist, "lagrange"))
    pchip = RigCalibration.mirrored(Calibration.fit(pos, dist, "pchip"))
    methods = {"opencv colour threshold (baseline)": opencv_threshold,
               "robust detector + PCHIP": lambda f: range_frame(f, pchip, detector="robust"),
               "faithful (Algorithms 1-2) + Lagrange": lambda f: range_frame(f, lagr, detector="faithful")}
    worst = 0.0
    print(f"laser detection + ranging, 640 x 480, {args.frames} frames per scene, one core (per frame)\n")
    for scene in ("normal", "over-exposed"):
        imgs = frames(args.frames, over=scene == "over-exposed")
        best = dict.fromkeys(methods, np.inf)
        for _ in range(args.repeat):  # interleaved: each repeat times every method once
            for name, fn in methods.items():
                t0 = time.perf_counter()
                for f in imgs:
                    fn(f)
                best[name] = min(best[name], (time.perf_counter() - t0) / len(imgs))
        base = best["opencv colour threshold (baseline)"]
        print(f"  {scene}")
        for name, t in best.items():
            print(f"    {name:<38s} {t * 1e3:7.2f} ms   x{t / base:6.2f}")
        worst = max(worst, best["robust detector + PCHIP"] * 1e3)
    verdict = "PASS" if worst <= TARGET_MS else "FAIL"
    print(f"\n  robust detector, slowest scene: {worst:.2f} ms per frame; target <= {TARGET_MS:g} ms: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
