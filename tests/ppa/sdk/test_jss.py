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
    as the SDK's CLR/SET of R1-R4 and ``DNEWS0``/``DNEWS1`` (JSS cannot parse the direction set),
    ``MUX(l, x, y, z)`` as ``MUX(l, x, z, y)`` (JSS's MUX picks the other source)."""
    import re

    used = set(re.findall(r"\b[A-F]\b", text))
    spare = next(r for r in "FEDCBA" if r not in used)
    text = re.sub(r"get_image\((\w+)\);", rf"get_image(\1, {spare});", text)
    text = re.sub(r"scamp5_load_in\((-?\d+)\);", r"scamp5_in(NEWS, \1);", text)
    enables = {"south": "R1", "west": "R2", "north": "R3", "east": "R4"}

    def dnews(m: re.Match) -> str:
        on = ", ".join(enables[d] for d in m.group(3).split("|"))
        return f"CLR(R1, R2, R3, R4);\nSET({on});\nDNEWS{m.group(4)}({m.group(1)}, {m.group(2)});"

    text = re.sub(r"MUX\((\w+), (\w+), (\w+), (\w+)\);", r"MUX(\1, \2, \4, \3);", text)
    return re.sub(r"DNEWS\((\w+), (\w+), ([a-z|]+), ([01])\);", dnews, text)


def _jss_dnews_enabled(original):
    """focalnav's DNEWS0/DNEWS1 with JSS's side effects: JSS builds them from four AND macros
    (east, north, west, south; scamp5.cpp:826-876), each ``R0 := NOT enable, R12 := NOT
    neighbour``, so afterwards R0 = NOT R1 and R12 = NOT (the source's south neighbour), then
    the destination is written. A test-side emulation only."""
    from focalnav.ppa import bits

    def run(c, d, src, boundary):
        ppa = c.ppa
        south = bits.neighbour_or(ppa.words[src].copy(), ppa.config.width,
                                  (interpreter.SDK_TO_CHIP_DIRECTION["south"],), boundary)
        not_r1 = ~bits.unpack(ppa.words["R1"], ppa.config.width)
        not_south = ~bits.unpack(south, ppa.config.width)
        original(c, d, src, boundary)
        for reg, plane in (("R12", not_south), ("R0", not_r1)):
            if reg != d:
                ppa.store_digital_words(reg, bits.pack(plane))
                c.written.add(reg)
    return run


#: the minimal reproduction in docs/scamp5.md: DNEWS0 south of a pattern, R0 set and R12
#: cleared before; the SDK's DNEWS0 writes only its destination
DNEWS_REPRO = """get_image(A, D);
where(A);
MOV(R6, FLAG);
all();
SET(R0);
CLR(R12);
CLR(R1, R2, R3, R4);
SET(R1);
DNEWS0(R5, R6);
"""


def test_jss_dnews_changes_r0_and_r12_minimal_reproduction(exe, tmp_path, monkeypatch):
    program = tmp_path / "dnews.txt"
    program.write_text(DNEWS_REPRO)
    image = np.full((8, 8), 100, np.uint8)
    image[2:5, 3:7] = 200  # R6: a 3 x 4 block
    theirs = jss_build.run_program(exe, program, image, tmp_path / "out")
    ours = run_program(DNEWS_REPRO, [image]).registers()
    assert theirs["R6"].sum() == ours["R6"].sum() == 12 and (theirs["R5"] == ours["R5"]).all()  # the DNEWS itself agrees
    assert not theirs["R0"].any() and ours["R0"].all()  # JSS: R0 = NOT R1; focalnav keeps R0 = 1
    np.testing.assert_array_equal(theirs["R12"], ~theirs["R5"])  # JSS: R12 = NOT south neighbour
    assert not ours["R12"].any()
    monkeypatch.setattr(interpreter, "_dnews_enabled", _jss_dnews_enabled(interpreter._dnews_enabled))
    diff = _compare(run_program(DNEWS_REPRO, [image]).registers(), theirs)
    assert {"R0", "R12"} <= set(diff) and _within_one_lsb(diff), diff


#: the minimal reproduction in docs/scamp5.md: MUX(Rl, Rx, Ry, Rz) is Ry where Rx is set
MUX_REPRO = """SET(R5);
CLR(R6);
SET(R7);
MUX(R8, R5, R6, R7);
CLR(R9);
MUX(R10, R9, R6, R7);
"""


def test_jss_mux_swaps_its_sources_minimal_reproduction(exe, tmp_path):
    """The SDK (and JSS's own comments, scamp5.cpp:810, digital_bus.cpp:206): ``Rl := Ry IF
    Rx = 1, Rl := Rz IF Rx = 0``; JSS computes ``(Ry AND NOT Rx) OR (Rz AND Rx)``, the reverse."""
    program = tmp_path / "mux.txt"
    program.write_text(MUX_REPRO)
    image = np.full((4, 4), 128, np.uint8)
    theirs = jss_build.run_program(exe, program, image, tmp_path / "out")
    ours = run_program(MUX_REPRO, [image]).registers()
    assert not ours["R8"].any() and ours["R10"].all()  # Rx = 1 -> Ry = 0; Rx = 0 -> Rz = 1
    assert theirs["R8"].all() and not theirs["R10"].any()  # JSS: the other source each time
    program.write_text(_jss_form(MUX_REPRO))  # the test's workaround: JSS given MUX(l, x, z, y)
    theirs = jss_build.run_program(exe, program, image, tmp_path / "swapped")
    assert all((ours[r] == theirs[r]).all() for r in ("R8", "R10"))


@functools.cache
def _exact_half_range_grey() -> np.ndarray:
    """Per half-range level h = 0..127 a float32 grey value that focalnav's half-range capture
    (float32 grey / 255 * 127) turns into exactly h: h * 255 / 127 rounded to float32 misses h
    by an ulp for 61 levels, and a threshold that sits on such a level then flips where(B)."""
    f32 = np.float32
    out = np.empty(128, f32)
    for h in range(128):
        g = f32(h * 255 / 127)
        for candidate in (g, np.nextafter(g, f32(0)), np.nextafter(g, f32(256))):
            if f32(f32(candidate / f32(255)) * f32(127)) == f32(h):
                out[h] = candidate
                break
        else:
            raise AssertionError(f"no float32 grey value captures to {h}")
    return out


def _edges_on_jss(exe, workdir: Path, name: str, image: np.ndarray, *, output_in_r0: bool = False):
    """The exported edges kernel run in focalnav and on JSS: (focalnav registers, JSS registers).
    Inputs are half-range images with integer values, so that JSS's int16 registers hold what
    focalnav's do. ``output_in_r0``: the kernel's output register renamed to R0, as the exporter
    did before it kept R0 and R12 free."""
    import re

    from focalnav.ppa.sdk.export import export_kernel

    half = np.rint(image.astype(np.float64) * 127 / 255).astype(np.intp)
    frames = [_exact_half_range_grey()[half]]
    exported = export_kernel("edges", frames)
    text = exported.text
    if output_in_r0:
        text = re.sub(rf"\b{exported.register_map['R1']}\b", "R0", text)
    ours = run_program(text, frames).registers()
    workdir.mkdir(parents=True, exist_ok=True)
    program = workdir / f"edges_{name}.txt"
    program.write_text(_jss_form(text))
    theirs = jss_build.run_program(exe, program, (half + 128).astype(np.uint8), workdir / name)
    return ours, theirs


def test_exported_edges_kernel_runs_on_jss(exe, tmp_path, monkeypatch):
    """The exported edges kernel on JSS: every register within 1 LSB (digital ones equal) on the
    three images. The exporter keeps R0 and R12 (the SDK macros' scratch, which JSS's DNEWS
    also overwrites) free, so R0 is not written by focalnav; with JSS's DNEWS emulated, R0 and
    R12 too agree exactly. Other kernels are not run on JSS: fast16 and erosion-steps load
    rectangles (JSS's scamp5_load_rect swaps rows and columns), flood-invert floods (JSS's
    scamp5_flood writes nothing), bandpass blurs (focalnav's blur instruction is not the SDK's),
    egomotion sums (JSS's scamp5_global_sum_64 sums overlapping rectangles)."""
    for name, image in _images().items():
        ours, theirs = _edges_on_jss(exe, tmp_path / "plain", name, image)
        assert "R0" not in ours and "R12" not in ours
        diff = _compare(ours, theirs)
        assert len(diff) >= 12 and not any(diff.values()), (name, diff)  # integers: exactly equal
    monkeypatch.setattr(interpreter, "_dnews_enabled", _jss_dnews_enabled(interpreter._dnews_enabled))
    for name, image in _images().items():
        ours, theirs = _edges_on_jss(exe, tmp_path / "emulated", name, image)
        diff = _compare(ours, theirs)
        assert {"R0", "R12"} <= set(diff) and not any(diff.values()), (name, diff)


def test_edges_output_in_r0_differs_on_jss_only_by_its_dnews(exe, tmp_path, monkeypatch):
    """The earlier export kept edges' output in R0: JSS's DNEWS then overwrote it (R0 = NOT R1
    = 0 after each DNEWS), so R0 differed on every edge pixel (7-14 %). With JSS's DNEWS
    emulated, focalnav gives JSS's R0 exactly: that is the whole difference."""
    for name, image in _images().items():
        ours, theirs = _edges_on_jss(exe, tmp_path / "plain", name, image, output_in_r0=True)
        assert not theirs["R0"].any() and ours["R0"].mean() > 0.05, name
        diff = _compare(ours, theirs)
        assert diff.pop("R0") == ours["R0"].sum() and not any(diff.values()), (name, diff)
    monkeypatch.setattr(interpreter, "_dnews_enabled", _jss_dnews_enabled(interpreter._dnews_enabled))
    for name, image in _images().items():
        ours, theirs = _edges_on_jss(exe, tmp_path / "emulated", name, image, output_in_r0=True)
        diff = _compare(ours, theirs)
        assert "R0" in diff and not any(diff.values()), (name, diff)


def test_jss_global_sum_64_aborts(exe, tmp_path):
    """Why exported egomotion is not run on JSS: its scamp5_global_sum_64 takes rectangles that
    reach past the array (scamp5.cpp:1129-1143) and OpenCV aborts."""
    program = tmp_path / "sum.txt"
    program.write_text("get_image(A, D);\nscamp5_global_sum_64(A);\n")
    with pytest.raises(RuntimeError, match="roi"):
        jss_build.run_program(exe, program, np.full((64, 64), 128, np.uint8), tmp_path / "out")
