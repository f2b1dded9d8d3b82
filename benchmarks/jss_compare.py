"""JSS as an external anchor: the same SCAMP-5 instruction list timed in JSS and in focalnav.

Run: ``FOCALNAV_JSS_BUILD=/path/to/jss_dump python benchmarks/jss_compare.py [--repeat N]``.
``FOCALNAV_JSS_BUILD`` is the ``jss_dump`` driver built by ``tests/ppa/sdk/jss_build.py`` (or
its cache folder); without it the script says so and exits 0. The instruction list is JSS's
``examples/scamp5/horizontal_sobel.txt`` (a Sobel-like kernel: get_image, movx, 2 addx, sub2x),
in two forms: ``frame``, the kernel as it runs on a camera frame (``get_image(A, D)`` and the
four compute lines) repeated ``N`` times, and ``chained``, the four compute lines repeated ``N``
times after one get_image. Chained, the values grow with every repetition until every PE of
every write is far past the saturation knee (and at level 0 overflow to inf/NaN): the worst case
of the level-3 saturation path, not a kernel anyone runs; ``frame`` keeps the values of one
Sobel pass on an image (saturating in patches only). Both simulators are timed as whole runs of
the text (parse, set-up, execution) with ``N`` and with 1 repetition, and the time of one
repetition is their difference / (N - 1), so start-up and image loading cancel; minimum over
repeats, interleaved; CPU time (this process's and the JSS child's, ``--clock cpu``, the
default) or wall time (``--clock wall``). focalnav runs it through
:func:`focalnav.ppa.sdk.run_program` at error levels 0 and 3 (JSS has no noise), each
``get_image`` capturing the same image. Target (issue 20): the Sobel-like kernel at level 3 <=
1.0x JSS (the ``frame`` form; the ``chained`` ratio is printed beside it).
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


def program(repetitions: int, form: str = "chained") -> str:
    """The instruction list: ``frame``: (get_image + the Sobel lines) x N; ``chained``:
    get_image + (the Sobel lines) x N."""
    if form == "frame":
        return "\n".join(["get_image(A, D);", *SOBEL] * repetitions) + "\n"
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
    forms = ("frame", "chained")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        texts = {}
        for form in forms:
            for reps in (1, n):
                texts[(form, reps)] = program(reps, form)
                (work / f"{form}{reps}.txt").write_text(texts[(form, reps)])

        def jss(form: str, reps: int) -> None:
            jss_build.run_program(exe, work / f"{form}{reps}.txt", image, work / f"out{form}{reps}")

        def ours(level: int, form: str, reps: int) -> None:
            run_program(texts[(form, reps)], [image] * reps, noise_level=level)

        runs = {}
        for form in forms:
            for r in (1, n):
                runs[(form, "jss", r)] = lambda f=form, r=r: jss(f, r)
                for level in (0, 3):
                    runs[(form, f"L{level}", r)] = lambda lv=level, f=form, r=r: ours(lv, f, r)
        best = dict.fromkeys(runs, np.inf)
        with np.errstate(all="ignore"):  # chained level 0 overflows (see the docstring)
            for fn in runs.values():  # warm-up
                fn()
            for _ in range(args.repeat):
                for key, fn in runs.items():
                    start = clock()
                    fn()
                    best[key] = min(best[key], clock() - start)
    print(f"Sobel-like instruction list (horizontal_sobel.txt), 256 x 256, one core, "
          f"{n} vs 1 repetitions, best of {args.repeat}, {args.clock} time:")
    ratios = {}
    for form in forms:
        per = {who: (best[(form, who, n)] - best[(form, who, 1)]) / (n - 1)
               for who in ("jss", "L0", "L3")}
        print(f"\n  {form}: {'get_image + list, per frame' if form == 'frame' else 'list after list, every PE saturated (worst case)'}")
        for who, label in (("jss", "JSS (no noise)"), ("L0", "focalnav level 0"),
                           ("L3", "focalnav level 3")):
            print(f"    {label:18} {per[who] * 1e3:8.3f} ms per list   ratio to JSS "
                  f"{per[who] / per['jss']:5.2f}")
        ratios[form] = per["L3"] / per["jss"]
    ratio = ratios["frame"]
    print(f"\n  target (issue 20): Sobel-like kernel at level 3 <= 1.0x JSS (per frame): {ratio:.2f}x "
          f"({'met' if ratio <= 1.0 else 'NOT met'}); chained, every PE saturated: "
          f"{ratios['chained']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
