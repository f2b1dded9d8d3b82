"""Benchmark of the PPA simulator: time per instruction by class, against plain numpy/OpenCV.

Run: ``python benchmarks/ppa.py [--quick]``. For 256 x 256 chips, B = 1 and B = 64, error
levels 0 and 3, it prints the time per instruction per frame (i.e. divided by B), the ratio to
the plain numpy/OpenCV operation doing the same arithmetic measured in the same run, and the
ratio of the B = 64 per-frame cost to the B = 1 cost. One core: OpenCV threads are set to 1.

Targets (issue 2): analog op <= 10 us at level 0 and <= 40 us at level 3 (B = 1); digital op
<= 2 us; B = 64 per frame <= 0.8x B = 1. Timings are minima over repeats: machines are shared.
"""

from __future__ import annotations

import argparse
import sys
import timeit

import cv2
import numpy as np
from scipy import ndimage

from focalnav.ppa import PPA, ChipConfig

H = W = 256


def best_time(fn, number: int, repeat: int) -> float:
    """Minimum seconds per call over ``repeat`` runs of ``number`` calls."""
    fn()
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def make_chip(batch: int | None, level: int) -> PPA:
    rng = np.random.default_rng(0)
    ppa = PPA(ChipConfig(height=H, width=W), batch=batch, error=level, rng=1)
    shape = ppa.shape
    for name in ("A", "B", "C", "D"):
        ppa.load_analog(name, rng.uniform(-60, 60, shape).astype(np.float32))
    for name in ("R1", "R2", "R3"):
        ppa.load_digital(name, rng.random(shape) > 0.5)
    ppa.load_digital("R4", rng.random(shape) > 0.3)
    return ppa


def cases(ppa: PPA):
    """(class, name, micro-instructions, callable) for each operation benchmarked."""
    return [
        ("analog", "bus d=-(a)", 1, lambda: ppa.bus("E", "A")),
        ("analog", "bus d=-(a+b)", 1, lambda: ppa.bus("E", "A", "B")),
        ("analog", "mov", 2, lambda: ppa.mov("E", "A")),
        ("analog", "add", 2, lambda: ppa.add("E", "A", "B")),
        ("analog", "sub", 2, lambda: ppa.sub("E", "A", "B")),
        ("analog", "abs", 5, lambda: ppa.abs("E", "A")),
        ("analog", "div2", 2, lambda: ppa.div2("E", "A")),
        ("analog", "movx east", 2, lambda: ppa.movx("E", "A", "east")),
        ("analog", "blur", 1, lambda: ppa.blur("E", "A")),
        ("digital", "OR", 1, lambda: ppa.OR("R5", "R1", "R2")),
        ("digital", "AND", 1, lambda: ppa.AND("R5", "R1", "R2")),
        ("digital", "NOT", 1, lambda: ppa.NOT("R5", "R1")),
        ("digital", "dnews east", 1, lambda: ppa.dnews("R5", "R1", ("east",))),
        ("digital", "dnews all 4", 1, lambda: ppa.dnews("R5", "R1")),
        ("digital", "flood", 1, lambda: ppa.flood("R5", "R1", "R4")),
        ("global", "global_or", 1, lambda: ppa.global_or("R1")),
        ("global", "global_count", 1, lambda: ppa.global_count("R1")),
        ("global", "global_sum", 1, lambda: ppa.global_sum("A")),
    ]


def baselines(batch: int):
    """The plain numpy/OpenCV operation doing the same arithmetic, on float32/bool arrays."""
    rng = np.random.default_rng(0)
    shape = (batch, H, W)
    a, b, c = (rng.uniform(-60, 60, shape).astype(np.float32) for _ in range(3))
    p, q = rng.random(shape) > 0.5, rng.random(shape) > 0.5
    m = rng.random(shape) > 0.3
    r = np.empty_like(p)
    flat = a.reshape(-1, W)
    out_flat = c.reshape(-1, W)
    cross = ndimage.generate_binary_structure(2, 1)

    def shift_east():
        c[..., :, :-1] = a[..., :, 1:]
        c[..., :, -1] = 0

    def shift_east_bool():
        r[..., :, :-1] = p[..., :, 1:]
        r[..., :, -1] = False

    def dilate4():
        np.logical_or(np.pad(p, ((0, 0), (1, 1), (1, 1)))[:, :-2, 1:-1], np.pad(p, ((0, 0), (1, 1), (1, 1)))[:, 2:, 1:-1], out=r)

    def flood():
        for k in range(batch):
            ndimage.binary_propagation(p[k], structure=cross, mask=m[k])

    def blur():
        for k in range(batch):
            cv2.GaussianBlur(a[k], (3, 3), 0, dst=c[k], borderType=cv2.BORDER_REPLICATE)

    return {
        "bus d=-(a)": lambda: np.negative(a, out=c),
        "bus d=-(a+b)": lambda: np.add(a, b, out=c),
        "mov": lambda: np.copyto(c, a),
        "add": lambda: np.add(a, b, out=c),
        "sub": lambda: np.subtract(a, b, out=c),
        "abs": lambda: np.abs(a, out=c),
        "div2": lambda: np.multiply(a, np.float32(0.5), out=c),
        "movx east": shift_east,
        "blur": blur,
        "OR": lambda: np.logical_or(p, q, out=r),
        "AND": lambda: np.logical_and(p, q, out=r),
        "NOT": lambda: np.logical_not(p, out=r),
        "dnews east": shift_east_bool,
        "dnews all 4": dilate4,
        "flood": flood,
        "global_or": lambda: p.any(),
        "global_count": lambda: np.count_nonzero(p),
        "global_sum": lambda: np.clip(flat, -128, 127, out=out_flat).sum(dtype=np.float64),
    }


def kernel_times(repeat: int) -> None:
    """Whole kernels per frame at B = 1 and B = 64 (level 0, fused), on random textures."""
    from focalnav.ppa.kernels import (
        EdgesConfig,
        ErosionConfig,
        FloodInvertConfig,
        edges,
        erosion_steps,
        flood_invert,
    )

    rng = np.random.default_rng(0)
    print("\nWhole kernels (level 0), per frame:")
    for name in ("edges", "erosion-steps 2x5", "flood-invert x4"):
        per_frame = {}
        for batch in (1, 64):
            ppa = PPA(ChipConfig(height=H, width=W), batch=None if batch == 1 else batch, rng=0)
            shape = ppa.shape
            ppa.load_analog("A", rng.uniform(0, 127, shape).astype(np.float32))
            ppa.load_analog("B", rng.uniform(0, 127, shape).astype(np.float32))
            if name == "edges":
                def fn(ppa=ppa):
                    edges(ppa, EdgesConfig(threshold=60))
            elif name.startswith("erosion"):
                def fn(ppa=ppa):
                    erosion_steps(ppa, ErosionConfig(threshold=100, grid_rows=2, grid_cols=5))
            else:
                def fn(ppa=ppa):
                    flood_invert(ppa, FloodInvertConfig(operations=4))
            per_frame[batch] = best_time(fn, 3 if batch == 1 else 1, repeat) / batch
        print(f"  {name:18} B=1 {per_frame[1] * 1e6:9.1f} us   B=64 {per_frame[64] * 1e6:9.1f} us"
              f"   ratio {per_frame[64] / per_frame[1]:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    repeat = 3 if args.quick else 7
    results: dict[tuple[int, int, str], float] = {}
    print(f"PPA simulator benchmark, {H} x {W}, one core; times are per frame (total / B)\n")
    header = f"{'B':>3} {'lvl':>3} {'class':8} {'operation':14} {'us/op':>8} {'us/instr':>9} {'numpy us':>9} {'ratio':>6}"
    print(header)
    print("-" * len(header))
    for batch in (1, 64):
        base = baselines(batch)
        base_t = {}
        for level in (0, 3):
            ppa = make_chip(None if batch == 1 else batch, level)
            for cls, name, micro, fn in cases(ppa):
                number = max(1, (400 if batch == 1 else 8) // (20 if name == "flood" else 1))
                t = best_time(fn, number, repeat) / batch
                if name not in base_t:
                    base_t[name] = best_time(base[name], number, repeat) / batch
                results[(batch, level, name)] = t
                print(f"{batch:>3} {level:>3} {cls:8} {name:14} {t * 1e6:8.2f} {t / micro * 1e6:9.2f} "
                      f"{base_t[name] * 1e6:9.2f} {t / base_t[name]:6.2f}")
        print()
    print("B = 64 per-frame cost / B = 1 cost (target <= 0.8):")
    for level in (0, 3):
        row = []
        for _, name, _, _ in cases(make_chip(None, 0)):
            row.append(f"{name}={results[(64, level, name)] / results[(1, level, name)]:.2f}")
        print(f"  level {level}: " + ", ".join(row))
    print("\nTargets at B = 1 (per micro-instruction):")
    for level, limit in ((0, 10e-6), (3, 40e-6)):
        analog = [results[(1, level, n)] / m for c, n, m, _ in cases(make_chip(None, 0)) if c == "analog"]
        print(f"  analog level {level}: worst {max(analog) * 1e6:.1f} us, median {np.median(analog) * 1e6:.1f} us (target {limit * 1e6:.0f} us)")
    digital = [results[(1, 0, n)] for c, n, _, _ in cases(make_chip(None, 0)) if c == "digital" and n != "flood"]
    print(f"  digital (no flood): worst {max(digital) * 1e6:.2f} us, median {np.median(digital) * 1e6:.2f} us (target 2 us)")
    kernel_times(repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
