"""Cross-check with JSS (the vendored, independent SDK simulator) at error level 0.

Skipped, saying why, when JSS's build dependencies are missing (.ci/run installs them). The
first run builds JSS into a cache folder (a few minutes); later runs reuse it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import jss_build

from focalnav.ppa.sdk import run_program

pytestmark = pytest.mark.slow
_REASON = jss_build.missing_build_deps()
if _REASON:
    pytest.skip(_REASON, allow_module_level=True)

EXAMPLES = jss_build.VENDOR / "examples" / "scamp5"
#: JSS examples that agree with focalnav within 1 LSB on every register; the division-based
#: ones (box3x3, gaussian3x3/5x5, lat) do not: see docs/scamp5.md
MATCHING = ("horizontal_sobel.txt", "vertical_sobel.txt", "multiple_sobel.txt", "motion.txt")


def _images() -> dict[str, np.ndarray]:
    import cv2
    from skimage import color, data

    grey = {"camera": data.camera(), "astronaut": (color.rgb2gray(data.astronaut()) * 255).round().astype(np.uint8),
            "brick": data.brick()}
    return {k: cv2.resize(v, (256, 256), interpolation=cv2.INTER_AREA) for k, v in grey.items()}


@pytest.fixture(scope="module")
def exe():
    return jss_build.build()


def _compare(ours: dict, theirs: dict) -> dict[str, int]:
    out = {}
    for reg, v in ours.items():
        t = theirs[reg]
        if v.dtype == bool:
            out[reg] = int((v != t).sum())
        else:  # JSS's int16 registers do not saturate at the ADC range: read them out as the chip does
            out[reg] = int(np.abs(v.astype(int) - np.clip(t, -128, 127).astype(int)).max())
    return out


@pytest.mark.parametrize("example", MATCHING)
def test_jss_examples_match_within_one_lsb(exe, tmp_path, example):
    program = EXAMPLES / example
    for name, image in _images().items():
        ours = run_program(program.read_text(), [image], source=example).registers()
        theirs = jss_build.run_program(exe, program, image, tmp_path / name)
        diff = _compare(ours, theirs)
        assert len(ours) >= 3
        assert all(d <= (0 if reg.startswith(("R", "F")) else 1) for reg, d in diff.items()), (name, diff)


@pytest.mark.parametrize("macro", ["divq(C, A);", "diva(A, B, C);", "div(B, C, A);", "neg(C, A);",
                                   "abs(C, A);", "add(C, A, D);", "sub(C, A, D);",
                                   "movx(C, A, east);", "addx(C, A, D, north);", "OR(R5, R6, R7);"])
def test_single_macros_match_jss(exe, tmp_path, macro):
    """One macro after get_image: every register within 1 LSB except NEWS after a neighbour
    move (JSS leaves the shifted value there, the SDK's decomposition -x0)."""
    program = tmp_path / "p.txt"
    program.write_text(f"get_image(A, D);\n{macro}\n")
    image = _images()["camera"]
    ours = run_program(program.read_text(), [image]).registers()
    diff = _compare(ours, jss_build.run_program(exe, program, image, tmp_path / "out"))
    if "x(" in macro:
        diff.pop("NEWS")
    assert all(d <= 1 for d in diff.values()), diff

