"""Cross-check with JSS (the vendored, independent SDK simulator) at error level 0.

Skipped, saying why, when JSS's build dependencies are missing (.ci/run installs them). The
first run builds JSS into a cache folder (a few minutes); later runs reuse it.

JSS's registers are int16: its bus2 (every division) rounds ``-x / 2`` to an integer, half to
even, where the chip's analog registers (and focalnav's) do not round. The examples that halve
(box3x3, gaussian3x3/5x5, lat) are therefore compared with focalnav running under
:class:`IntegerHalvingPPA`, focalnav's chip with JSS's rounding after each bus2, and, apart,
focalnav's plain result against the filter the example means (scipy.ndimage), which JSS misses
by up to 32 LSB (docs/scamp5.md, "Where JSS is wrong").
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import jss_build

from focalnav.ppa import chip
from focalnav.ppa.sdk import interpreter, run_program

pytestmark = pytest.mark.slow
_REASON = jss_build.missing_build_deps()
if _REASON:
    pytest.skip(_REASON, allow_module_level=True)

EXAMPLES = jss_build.VENDOR / "examples" / "scamp5"
#: JSS examples without divisions: focalnav as it is agrees with JSS within 1 LSB
PLAIN = ("horizontal_sobel.txt", "vertical_sobel.txt", "multiple_sobel.txt", "motion.txt")
#: JSS examples that halve: they agree once JSS's integer rounding of bus2 is emulated
HALVING = ("box3x3.txt", "gaussian3x3.txt", "gaussian5x5.txt", "lat.txt")


class IntegerHalvingPPA(chip.PPA):
    """focalnav's chip with JSS's arithmetic for bus2: both destinations rounded to an integer,
    half to even (JSS: ``cv::multiply(a0, 0.5, scratch)`` into an int16 matrix,
    src/simulator/buses/analogue_bus.cpp:77-97), where FLAG is set. A test-side emulation only."""

    def bus2(self, dst0: str, dst1: str, *srcs: str) -> None:
        super().bus2(dst0, dst1, *srcs)
        for d in (dst0, dst1):
            self.store_analog(d, np.rint(self.peek(d)))


@functools.cache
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


def _max_diff(exe: Path, example: str, workdir: Path) -> dict[str, dict[str, int]]:
    program = EXAMPLES / example
    out = {}
    for name, image in _images().items():
        ours = run_program(program.read_text(), [image], source=example).registers()
        theirs = jss_build.run_program(exe, program, image, workdir / name)
        assert len(ours) >= 3 and set(ours) <= set(theirs)
        out[name] = _compare(ours, theirs)
    return out


def _within_one_lsb(diff: dict[str, int]) -> bool:
    return all(d <= (0 if reg.startswith(("R", "F")) else 1) for reg, d in diff.items())


@pytest.mark.parametrize("example", PLAIN)
def test_jss_examples_match_within_one_lsb(exe, tmp_path, example):
    for name, diff in _max_diff(exe, example, tmp_path).items():
        assert _within_one_lsb(diff), (name, diff)


@pytest.mark.parametrize("example", HALVING)
def test_halving_examples_match_jss_with_its_integer_rounding(exe, tmp_path, example, monkeypatch):
    plain = _max_diff(exe, example, tmp_path / "plain")
    # the documented deviation is real: without the emulation some register is off by > 1 LSB
    assert not all(_within_one_lsb(d) for d in plain.values()), plain
    monkeypatch.setattr(interpreter, "PPA", IntegerHalvingPPA)
    for name, diff in _max_diff(exe, example, tmp_path / "emulated").items():
        assert _within_one_lsb(diff), (name, diff)


#: the filter each halving example means, on the full-range image a = grey - 128 (zero outside)
#: and the border it is compared without (there the examples' cascaded zero-filled shifts are not
#: a zero-padded filter); gaussian5x5 is covered by the emulation test only
_MEANT = {
    "box3x3.txt": ("A", 1, lambda a: _correlate(a, np.ones((3, 3)) / 64)),
    "gaussian3x3.txt": ("A", 1, lambda a: _correlate(a, np.outer([1, 2, 1], [1, 2, 1]) / 16)),
    "lat.txt": ("C", 3, lambda a: a - _correlate(a, np.ones((7, 7)) / 64) + 35),
}


def _correlate(a: np.ndarray, weights: np.ndarray) -> np.ndarray:
    from scipy import ndimage

    return ndimage.correlate(a, weights, mode="constant", cval=0.0)


@pytest.mark.parametrize("example", sorted(_MEANT))
def test_focalnav_gives_the_meant_filter_where_jss_rounds(exe, tmp_path, example):
    """focalnav's plain result is the filter within the read-out's 0.5 LSB; JSS's is not."""
    reg, border, meant = _MEANT[example]
    inner = (slice(border, -border),) * 2
    for name, image in _images().items():
        ref = np.clip(meant(image.astype(np.float64) - 128), -128, 127)[inner]
        ours = run_program((EXAMPLES / example).read_text(), [image]).analog[reg][inner]
        theirs = np.clip(jss_build.run_program(exe, EXAMPLES / example, image, tmp_path / name)[reg], -128, 127)
        assert np.abs(ours - ref).max() <= 0.5 + 1e-6, name
        assert np.abs(theirs[inner] - ref).max() > 4, name


#: the minimal reproduction in docs/scamp5.md: 8 halved four times and doubled four times
DIVISION_REPRO = """scamp5_in(A, 8);
divq(B, A);
divq(C, B);
divq(B, C);
divq(C, B);
add(B, C, C);
add(C, B, B);
add(B, C, C);
add(C, B, B);
"""


def test_jss_division_rounding_minimal_reproduction(exe, tmp_path, monkeypatch):
    program = tmp_path / "repro.txt"
    program.write_text(DIVISION_REPRO)
    image = np.full((4, 4), 128, np.uint8)
    theirs = jss_build.run_program(exe, program, image, tmp_path / "out")
    assert (theirs["C"] == 0).all()  # 8 / 2 / 2 / 2 = 1; 1 / 2 = 0.5 rounds to 0 (half to even)
    assert (run_program(DIVISION_REPRO, [image]).analog["C"] == 8).all()  # analog halving keeps 0.5
    monkeypatch.setattr(interpreter, "PPA", IntegerHalvingPPA)
    assert (run_program(DIVISION_REPRO, [image]).analog["C"] == 0).all()  # the emulation is JSS's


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



def _jss_form(text: str) -> str:
    """An exported kernel in the forms JSS's text parser accepts: ``get_image(X)`` as the
    full-range ``get_image(X, spare)`` (JSS's one-argument form gives 0; the caller feeds JSS
    the half-range image + 128), ``scamp5_load_in(v)`` as ``scamp5_in(NEWS, v)`` (the int8
    overload does not parse; NEWS is written again before it is read), ``DNEWS(d, s, dirs, b)``
    as the SDK's CLR/SET of R1-R4 and ``DNEWS0``/``DNEWS1`` (JSS cannot parse the direction set)."""
    import re

    used = set(re.findall(r"\b[A-F]\b", text))
    spare = next(r for r in "FEDCBA" if r not in used)
    text = re.sub(r"get_image\((\w+)\);", rf"get_image(\1, {spare});", text)
    text = re.sub(r"scamp5_load_in\((-?\d+)\);", r"scamp5_in(NEWS, \1);", text)
    enables = {"south": "R1", "west": "R2", "north": "R3", "east": "R4"}

    def dnews(m: re.Match) -> str:
        on = ", ".join(enables[d] for d in m.group(3).split("|"))
        return f"CLR(R1, R2, R3, R4);\nSET({on});\nDNEWS{m.group(4)}({m.group(1)}, {m.group(2)});"

    return re.sub(r"DNEWS\((\w+), (\w+), ([a-z|]+), ([01])\);", dnews, text)


def test_exported_edges_kernel_runs_on_jss(exe, tmp_path):
    """The exported edges kernel on JSS: every register within 1 LSB except R0 (the renamed
    output register; JSS differs there on 2-14 % of the pixels, cause not found yet, see
    docs/scamp5.md). Inputs are half-range images with integer values, so that JSS's int16
    registers hold what focalnav's do. Other kernels are not run on JSS: fast16 and
    erosion-steps load rectangles (JSS's scamp5_load_rect swaps rows and columns), flood-invert
    floods (JSS's scamp5_flood writes nothing), bandpass blurs (focalnav's blur instruction is
    not the SDK's)."""
    from focalnav.ppa.sdk.export import export_kernel

    for name, image in _images().items():
        half = np.rint(image.astype(np.float64) * 127 / 255)
        frames = [(half * 255 / 127).astype(np.float32)]
        text = export_kernel("edges", frames).text
        ours = run_program(text, frames).registers()
        program = tmp_path / f"edges_{name}.txt"
        program.write_text(_jss_form(text))
        theirs = jss_build.run_program(exe, program, (half + 128).astype(np.uint8), tmp_path / name)
        diff = _compare(ours, theirs)
        assert diff.pop("R0") < 0.15 * image.size, name
        assert len(diff) >= 8 and _within_one_lsb(diff), (name, diff)
