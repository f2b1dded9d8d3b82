"""JSS as an external anchor: the same SCAMP-5 instruction list timed in JSS and in focalnav.

Run: ``FOCALNAV_JSS_BUILD=/path/to/jss_dump python benchmarks/jss_compare.py [--repeat N]``.
``FOCALNAV_JSS_BUILD`` is the ``jss_dump`` driver built by ``tests/ppa/sdk/jss_build.py`` (or
its cache folder); without it the script says so and exits 0. The instruction list is JSS's
``examples/scamp5/horizontal_sobel.txt`` (a Sobel-like kernel: get_image, movx, 2 addx, sub2x),
its four compute lines repeated ``N`` times after one get_image. Both simulators are timed as
whole runs of the text (parse, set-up, execution) with ``N`` and with 1 repetition, and the time
of one repetition is their difference / (N - 1), so start-up and image loading cancel; minimum
over repeats, interleaved; CPU time (this process's and the JSS child's, ``--clock cpu``, the
default) or wall time (``--clock wall``). focalnav runs it through :func:`focalnav.ppa.sdk.run_program` at
error levels 0 and 3 (JSS has no noise). Target (issue 20): level 3 <= 1.0x JSS.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from focalnav.ppa.sdk import run_program

SOBEL = ["movx(B, A, west);", "addx(A, B, A, east);", "addx(B, B, A, south);",
         "sub2x(A, B, north, north, B);"]


def program(repetitions: int) -> str:
    return "\n".join(["get_image(A, D);", *SOBEL * repetitions]) + "\n"


def cpu_clock() -> float:
    """CPU seconds of this process and its finished children (JSS runs as a child process)."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        usage = resource.getrusage(who)
        total += usage.ru_utime + usage.ru_stime
    return total


def jss_executable() -> tuple[Path | None, str]:
    """The jss_dump driver named by FOCALNAV_JSS_BUILD, or None and why not."""
    value = os.environ.get("FOCALNAV_JSS_BUILD")
    if not value:
        return None, "FOCALNAV_JSS_BUILD is not set (build JSS with tests/ppa/sdk/jss_build.py)"
    path = Path(value)
    for candidate in (path, path / "jss_dump", path / "build" / "jss_dump"):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate, ""
    return None, f"FOCALNAV_JSS_BUILD={value} holds no jss_dump executable"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--repetitions", type=int, default=201,
                        help="N, copies of the list (enough that N - 1 lists outweigh the noise "
                             "of a run's start-up)")
    parser.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                        help="cpu: CPU time of this process and JSS's (robust to a busy machine; "
                             "default)")
    args = parser.parse_args(argv)
    clock = cpu_clock if args.clock == "cpu" else time.perf_counter
    exe, why = jss_executable()
    if exe is None:
        print(f"skipped: {why}")
        return 0
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "ppa" / "sdk"))
    import jss_build  # the test-time JSS helper (config, run)

    cv2.setNumThreads(1)
    from skimage import data

    image = cv2.resize(data.camera(), (256, 256), interpolation=cv2.INTER_AREA)  # uint8 grey
    n = args.repetitions
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        texts = {}
        for reps in (1, n):
            texts[reps] = program(reps)
            (work / f"p{reps}.txt").write_text(texts[reps])

        def jss(reps: int) -> None:
            jss_build.run_program(exe, work / f"p{reps}.txt", image, work / f"out{reps}")

        def ours(level: int, reps: int) -> None:
            run_program(texts[reps], [image], noise_level=level)

        runs = {("jss", r): (lambda r=r: jss(r)) for r in (1, n)}
        for level in (0, 3):
            runs.update({(f"L{level}", r): (lambda lv=level, r=r: ours(lv, r)) for r in (1, n)})
        best = dict.fromkeys(runs, np.inf)
        for fn in runs.values():
            fn()
        for _ in range(args.repeat):
            for key, fn in runs.items():
                start = clock()
                fn()
                best[key] = min(best[key], clock() - start)
    per = {who: (best[(who, n)] - best[(who, 1)]) / (n - 1) for who in ("jss", "L0", "L3")}
    print(f"Sobel-like instruction list (horizontal_sobel.txt), 256 x 256, one core, "
          f"{n} vs 1 repetitions, best of {args.repeat}, {args.clock} time:")
    for who, label in (("jss", "JSS (no noise)"), ("L0", "focalnav level 0"), ("L3", "focalnav level 3")):
        print(f"  {label:18} {per[who] * 1e3:8.3f} ms per list   ratio to JSS {per[who] / per['jss']:5.2f}")
    ratio = per["L3"] / per["jss"]
    print(f"\n  target: level 3 <= 1.0x JSS: {ratio:.2f}x ({'met' if ratio <= 1.0 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
