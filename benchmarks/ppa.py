"""Benchmark of the PPA simulator: time per instruction by class, against the fastest honest
numpy/OpenCV peer computing the same thing, and error level 3 against level 0.

Run: ``python benchmarks/ppa.py [--quick]``. 256 x 256 chips, B = 1 and B = 64, error levels 0
and 3, on two input sets: ``range`` (values within +-60 LSB: no write can reach the saturation
knee) and ``knee`` (within +-120 LSB: sums pass the 128 LSB knee, so level 3 runs its soft
saturation). For every operation the chip at level 0, at level 3 and the peer are timed in one
loop, interleaved, minimum over repeats (the machine is shared), one core (OpenCV threads 1),
in the process's CPU time by default (``--clock cpu``; ``--clock wall`` for wall time).

Peers: the numpy/OpenCV call doing the same arithmetic; ``dnews all 4`` is ``cv2.dilate`` with
the 4-neighbour cross *without* its centre (an OR of the 4 neighbours, zero beyond the edge);
``flood`` is ``scipy.ndimage.binary_propagation`` of the seeds inside the mask (the chip's seed
semantics; the outputs are checked equal).

Targets, each with a verdict computed from the measured numbers:
- issue 2: analog op <= 10 us per micro-instruction at level 0 (B = 1); digital op <= 2 us;
  B = 64 per frame <= 0.8x B = 1;
- issue 20: level 3 per analog instruction <= 3x level 0 (B = 1), on both input sets.
"""

from __future__ import annotations

import argparse
import sys
import time
import timeit

import cv2
import numpy as np
from scipy import ndimage

from focalnav.ppa import PPA, ChipConfig

H = W = 256
AMPLITUDE = {"range": 60.0, "knee": 120.0}


def make_chip(batch: int | None, level: int, amplitude: float) -> PPA:
    rng = np.random.default_rng(0)
    ppa = PPA(ChipConfig(height=H, width=W), batch=batch, error=level, rng=1)
    shape = ppa.shape
    for name in ("A", "B", "C", "D"):
        ppa.load_analog(name, rng.uniform(-amplitude, amplitude, shape).astype(np.float32))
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


def peers(batch: int, amplitude: float):
    """The fastest plain numpy/OpenCV operation computing the same thing, on float32/bool
    (uint8 where OpenCV needs it) arrays of the same values as :func:`make_chip`'s."""
    rng = np.random.default_rng(0)
    shape = (batch, H, W)
    a, b, _, _ = (rng.uniform(-amplitude, amplitude, shape).astype(np.float32) for _ in range(4))
    c = np.empty_like(a)
    p, q, _ = (rng.random(shape) > 0.5 for _ in range(3))  # R1, R2, R3 of make_chip
    m = rng.random(shape) > 0.3  # R4
    r = np.empty_like(p)
    p8, r8 = p.view(np.uint8), r.view(np.uint8)
    flat = a.reshape(-1, W)
    out_flat = c.reshape(-1, W)
    cross = ndimage.generate_binary_structure(2, 1)
    ring = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], np.uint8)  # the 4 neighbours, not the PE

    def shift_east():
        c[..., :, :-1] = a[..., :, 1:]
        c[..., :, -1] = 0

    def shift_east_bool():
        r[..., :, :-1] = p[..., :, 1:]
        r[..., :, -1] = False

    def dilate4():
        for k in range(batch):
            cv2.dilate(p8[k], ring, dst=r8[k], borderType=cv2.BORDER_CONSTANT, borderValue=0)

    def flood():
        for k in range(batch):
            ndimage.binary_propagation(p[k] & m[k], structure=cross, mask=m[k], output=r[k])

    def blur():
        for k in range(batch):
            cv2.GaussianBlur(a[k], (3, 3), 0, dst=c[k], borderType=cv2.BORDER_REPLICATE)

    def check(ppa: PPA) -> None:
        """The peers of dnews all 4 and flood compute what the chip computes."""
        ppa.dnews("R5", "R1")
        dilate4()
        assert np.array_equal(ppa.peek("R5").reshape(shape), r), "dnews peer differs"
        ppa.flood("R5", "R1", "R4")
        flood()
        assert np.array_equal(ppa.peek("R5").reshape(shape), r), "flood peer differs"

    return check, {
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


CLOCK = [time.process_time]  # --clock: process CPU time (default) or wall time


def interleaved(fns: dict[str, object], number: int, repeat: int) -> dict[str, float]:
    """Minimum seconds per call of each callable, timed round-robin ``repeat`` times."""
    for fn in fns.values():
        fn()
    best = dict.fromkeys(fns, np.inf)
    for _ in range(repeat):
        for key, fn in fns.items():
            best[key] = min(best[key], timeit.timeit(fn, number=number, timer=CLOCK[0]) / number)
    return best


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (noisier)")
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                        help="cpu: this process's CPU time (robust to a busy machine; default)")
    args = parser.parse_args(argv)
    CLOCK[0] = time.process_time if args.clock == "cpu" else time.perf_counter
    cv2.setNumThreads(1)
    repeat = 3 if args.quick else 7
    res: dict[tuple, float] = {}
    print(f"PPA simulator benchmark, {H} x {W}, one core; {args.clock} times per frame (total / B)\n")
    header = (f"{'inputs':6} {'B':>3} {'class':8} {'operation':13} {'L0 us':>8} {'L3 us':>8} "
              f"{'peer us':>8} {'L0/peer':>8} {'L3/L0':>6}")
    print(header)
    print("-" * len(header))
    names = [(cls, n, micro) for cls, n, micro, _ in cases(make_chip(None, 0, 60.0))]
    for inputs, amp in AMPLITUDE.items():
        for batch in (1, 64):
            b = None if batch == 1 else batch
            chips = {lv: make_chip(b, lv, amp) for lv in (0, 3)}
            check, peer = peers(batch, amp)
            check(make_chip(b, 0, amp))
            ours = {lv: {n: fn for _, n, _, fn in cases(chip)} for lv, chip in chips.items()}
            for cls, name, _ in names:
                number = max(1, (200 if batch == 1 else 4) // (20 if name == "flood" else 1))
                t = interleaved({"L0": ours[0][name], "L3": ours[3][name], "peer": peer[name]},
                                number, repeat)
                for key, value in t.items():
                    res[(inputs, batch, key, name)] = value / batch
                t0, t3, tp = (res[(inputs, batch, k, name)] for k in ("L0", "L3", "peer"))
                print(f"{inputs:6} {batch:>3} {cls:8} {name:13} {t0 * 1e6:8.2f} {t3 * 1e6:8.2f} "
                      f"{tp * 1e6:8.2f} {t0 / tp:8.2f} {t3 / t0:6.2f}")
            print()
    analog = [(n, m) for c, n, m in names if c == "analog"]
    print("Targets (B = 1 unless said):")
    worst0 = max(res[("range", 1, "L0", n)] / m for n, m in analog)
    print(f"  issue 2: analog level 0 <= 10 us per micro-instruction: worst {worst0 * 1e6:.1f} us"
          f" ({verdict(worst0 <= 10e-6)})")
    digital = [res[("range", 1, "L0", n)] for c, n, _ in names if c == "digital" and n != "flood"]
    print(f"  issue 2: digital op <= 2 us (no flood): worst {max(digital) * 1e6:.2f} us"
          f" ({verdict(max(digital) <= 2e-6)})")
    for level in ("L0", "L3"):
        ratios = {n: res[("range", 64, level, n)] / res[("range", 1, level, n)] for _, n, _ in names}
        worst = max(ratios, key=ratios.get)
        print(f"  issue 2: B = 64 per frame <= 0.8x B = 1 at {level}: worst {worst} "
              f"{ratios[worst]:.2f}, median {np.median(list(ratios.values())):.2f} "
              f"({verdict(ratios[worst] <= 0.8)})")
    for inputs in AMPLITUDE:
        ratios = {n: res[(inputs, 1, "L3", n)] / res[(inputs, 1, "L0", n)] for n, _ in analog}
        worst = max(ratios, key=ratios.get)
        print(f"  issue 20: level 3 <= 3x level 0 per analog instruction, {inputs} inputs: worst "
              f"{worst} {ratios[worst]:.2f}x, median {np.median(list(ratios.values())):.2f}x "
              f"({verdict(ratios[worst] <= 3.0)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
