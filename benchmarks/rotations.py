"""focalnav.core.geometry's rotation helpers against scipy.spatial.transform.Rotation.

The question (issue 25): should the hand-written helpers give way to scipy's ``Rotation``? They
are called on one rotation at a time in per-step code (simulation steps, sensor mounts, MCAP
export), so the per-call cost is what matters. The script checks first that both give the same
rotations (largest element difference over 200 random attitudes), then times single calls of
each, interleaved, best of ``--repeat`` rounds, and prints scipy/ours per call and a verdict:
"keep" where scipy is slower per call for every helper, "replace" otherwise.

    python benchmarks/rotations.py [--calls 2000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import timeit

import numpy as np
from scipy.spatial.transform import Rotation

from focalnav.core import geometry as g


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=2000, help="calls per timing round")
    ap.add_argument("--repeat", type=int, default=5, help="rounds; the best is kept")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    rpy = rng.uniform(-1.5, 1.5, (200, 3))
    mats = [g.euler_to_matrix(*a) for a in rpy]
    quats = [g.quat_wxyz_from_matrix(m) for m in mats]
    diffs = {
        "euler_to_matrix": max(np.abs(g.euler_to_matrix(r, p, y)
                                      - Rotation.from_euler("ZYX", [y, p, r]).as_matrix()).max() for r, p, y in rpy),
        "matrix_from_quat_wxyz": max(np.abs(g.matrix_from_quat_wxyz(q)
                                            - Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix()).max() for q in quats),
        # q and -q are the same rotation
        "quat_wxyz_from_matrix": max(min(np.abs(g.quat_wxyz_from_matrix(m) - s * np.roll(Rotation.from_matrix(m).as_quat(), 1)).max()
                                         for s in (1.0, -1.0)) for m in mats),
    }
    m, q, (r, p, y) = mats[0], quats[0], rpy[0]
    cases = {
        "euler_to_matrix": (lambda: g.euler_to_matrix(r, p, y),
                            lambda: Rotation.from_euler("ZYX", [y, p, r]).as_matrix()),
        "matrix_from_quat_wxyz": (lambda: g.matrix_from_quat_wxyz(q),
                                  lambda: Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix()),
        "quat_wxyz_from_matrix": (lambda: g.quat_wxyz_from_matrix(m),
                                  lambda: np.roll(Rotation.from_matrix(m).as_quat(), 1)),
    }
    ratios = []
    for name, (ours, theirs) in cases.items():
        best_ours = best_sp = float("inf")
        for _ in range(args.repeat):  # interleaved rounds: load changes hit both alike
            best_ours = min(best_ours, timeit.timeit(ours, number=args.calls) / args.calls)
            best_sp = min(best_sp, timeit.timeit(theirs, number=args.calls) / args.calls)
        ratios.append(best_sp / best_ours)
        print(f"{name}: ours {best_ours * 1e6:.1f} us, scipy {best_sp * 1e6:.1f} us per call,"
              f" scipy/ours {ratios[-1]:.1f}x; largest difference {diffs[name]:.1e}")
    agree = max(diffs.values()) < 1e-12
    verdict = "keep" if min(ratios) > 1.0 and agree else "replace"
    print(f"verdict: {verdict} (scipy/ours {min(ratios):.1f}-{max(ratios):.1f}x per call;"
          f" {'agree' if agree else 'DISAGREE'} to {max(diffs.values()):.1e})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
