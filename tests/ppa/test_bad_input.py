"""Bad input raises a FocalnavError subclass whose message names the problem."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core.errors import ConfigError, FocalnavError, InputError
from focalnav.ppa import PPA, ChipConfig, CostModel, ErrorModel
from focalnav.ppa.kernels import (
    ErosionConfig,
    FloodInvertConfig,
    erosion_steps,
    get_kernel,
    run_kernel,
)

SHAPE = (6, 70)


@pytest.fixture
def ppa() -> PPA:
    return PPA(ChipConfig(*SHAPE))


def _raises(exc: type[FocalnavError], match: str):
    assert issubclass(exc, FocalnavError)
    return pytest.raises(exc, match=match)


@pytest.mark.parametrize(("values", "match"), [
    (np.zeros((5, 70)), "expected shape"),
    (np.zeros((2, *SHAPE)), "expected shape"),
    (np.zeros(SHAPE, object), "numeric"),
    (np.full(SHAPE, "a"), "numeric"),
    (np.zeros(SHAPE, complex), "complex"),
    (np.full(SHAPE, np.nan), "NaN"),
    (np.full(SHAPE, np.inf), "NaN or infinite"),
], ids=["rows", "batch", "object", "str", "complex", "nan", "inf"])
@pytest.mark.parametrize("target", ["load_analog", "load_digital", "capture"])
def test_bad_arrays(ppa: PPA, target: str, values, match: str) -> None:
    with _raises(InputError, match):
        if target == "capture":
            ppa.capture(values)
        else:
            getattr(ppa, target)("A" if target == "load_analog" else "R1", values)


def test_capture_values(ppa: PPA) -> None:
    with _raises(InputError, "irradiance must be >= 0"):
        ppa.capture(np.full(SHAPE, -0.1))
    for exposure in (0, -1.0, float("nan")):
        with _raises(InputError, "exposure must be > 0"):
            ppa.capture(np.ones(SHAPE), exposure=exposure)
    with _raises(InputError, "exposures must not be empty"):
        ppa.capture_hdr("A", np.ones(SHAPE), exposures=())


@pytest.mark.parametrize("call", [
    lambda p: p.bus("Q", "A"), lambda p: p.mov("G", "A"), lambda p: p.add("a", "A", "B"),
    lambda p: p.load_analog("R1", np.zeros(SHAPE)), lambda p: p.blur("Z", "A"),
])
def test_unknown_analog_destination(ppa: PPA, call) -> None:
    with _raises(InputError, "unknown analog register"):
        call(ppa)


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("call", [
    lambda p: p.bus("A", "Q"), lambda p: p.mov("A", "R1"), lambda p: p.add("A", "B", "XX"),
    lambda p: p.sub("A", "nope", "B"), lambda p: p.where("R0"), lambda p: p.div2("A", "G"),
    lambda p: p.movx("A", "H", "north"),
])
def test_unknown_analog_source(call, fused: bool) -> None:
    with _raises(InputError, "unknown analog source"):
        call(PPA(ChipConfig(*SHAPE), fused=fused))


@pytest.mark.parametrize("name", ["PIX", "IN", "XN", "XE", "XS", "XW"])
@pytest.mark.parametrize("fused", [True, False])
def test_read_only_sources(name: str, fused: bool) -> None:
    ppa = PPA(ChipConfig(*SHAPE), fused=fused)
    for call in (lambda: ppa.bus(name, "A"), lambda: ppa.mov(name, "A"),
                 lambda: ppa.add(name, "A", "B"), lambda: ppa.load(name, 3),
                 lambda: ppa.load_analog(name, np.zeros(SHAPE)), lambda: ppa.blur(name, "A"),
                 lambda: ppa.bus2("A", name, "B")):
        with _raises(InputError, "read-only"):
            call()


@pytest.mark.parametrize("call", [
    lambda p: p.OR("R13", "R1"), lambda p: p.AND("R1", "R2", "X"), lambda p: p.NOT("A", "R1"),
    lambda p: p.copy("R1", "r2"), lambda p: p.dnews("R1", "R99"), lambda p: p.flood("R1", "R2", "M"),
    lambda p: p.global_or("A"), lambda p: p.global_count("FLAG2"), lambda p: p.events("R20"),
    lambda p: p.bounding_box("B"), lambda p: p.load_rect("Q", 0, 0, 1, 1), lambda p: p.set("R-1", True),
    lambda p: p.MUX("R1", "R2", "R3", "Z"), lambda p: p.load_digital("A", np.zeros(SHAPE, bool)),
    lambda p: p.global_sum("A", mask="R77"), lambda p: p.read_digital("NEWS"),
    lambda p: p.binarise("R14", "A"),
])
def test_unknown_digital_register(ppa: PPA, call) -> None:
    with _raises(InputError, "unknown digital register"):
        call(ppa)


def test_unknown_register_peek(ppa: PPA) -> None:
    with _raises(InputError, "unknown register 'R42'"):
        ppa.peek("R42")


@pytest.mark.parametrize("direction", ["up", "North", "n", ""])
def test_unknown_direction(ppa: PPA, direction: str) -> None:
    with _raises(InputError, "unknown direction"):
        ppa.movx("A", "B", direction)
    with _raises(InputError, "unknown direction"):
        ppa.dnews("R1", "R2", ("east", direction))


def test_source_counts_and_misc(ppa: PPA) -> None:
    with _raises(InputError, "1 to 4 sources"):
        ppa.bus("A")
    with _raises(InputError, "1 to 4 sources"):
        ppa.bus("A", "B", "C", "D", "E", "F")
    with _raises(InputError, "1 to 4 sources"):
        ppa.bus2("A", "B")
    with _raises(InputError, "two different destinations"):
        ppa.bus2("A", "A", "B")
    with _raises(InputError, "1 to 4 sources"):
        ppa.OR("R1", "R2", "R3", "R4", "R5", "R6")
    with _raises(InputError, "1 to 4 sources"):
        ppa.AND("R1")
    with _raises(InputError, "at least one direction"):
        ppa.dnews("R1", "R2", ())
    with _raises(InputError, "max_steps must be None or an integer >= 0"):
        ppa.flood("R1", "R2", "R3", max_steps=-1)
    with _raises(InputError, "limit must be >= 0"):
        ppa.events("R1", limit=-1)
    for times in (-1, 1.5, "2"):
        with _raises(InputError, "blur times"):
            ppa.blur("A", "B", times)  # type: ignore[arg-type]
    for value in (1.5, True, "3", None):
        with _raises(InputError, "IN takes an integer"):
            ppa.set_in(value)  # type: ignore[arg-type]
    for src in ("IN", "XN", "R1"):
        with _raises(InputError, "needs an analog register or PIX"):
            ppa.read(src)
        with _raises(InputError, "needs an analog register or PIX"):
            ppa.global_sum(src)
    with _raises(InputError, "packed words"):
        ppa.store_digital_words("R1", np.zeros((1, 6, 1), np.uint64))


@pytest.mark.parametrize("fused", [True, False])
def test_news_temporary_misuse(fused: bool) -> None:
    ppa = PPA(ChipConfig(*SHAPE), fused=fused)
    with _raises(InputError, "NEWS"):
        ppa.abs("NEWS", "A")
    with _raises(InputError, "NEWS"):
        ppa.abs("A", "NEWS")
    with _raises(InputError, "div2 cannot write NEWS"):
        ppa.div2("NEWS", "A")


@pytest.mark.parametrize("rect", [(-1, 0, 2, 2), (0, 0, 6, 2), (0, 0, 2, 70), (3, 0, 2, 5),
                                  (0, 5, 2, 4)])
def test_rectangle_outside_the_array(ppa: PPA, rect) -> None:
    with _raises(InputError, "not inside the 6 x 70 array"):
        ppa.load_rect("R1", *rect)


@pytest.mark.parametrize("batch", [0, -2, 1.5, "3"])
def test_bad_batch(batch) -> None:
    with _raises(InputError, "batch must be a positive integer"):
        PPA(ChipConfig(*SHAPE), batch=batch)


@pytest.mark.parametrize(("factory", "field"), [
    (lambda: ErrorModel(level=5), "level"), (lambda: ErrorModel(level=-1), "level"),
    (lambda: ErrorModel(transfer_sigma=-0.1), "transfer_sigma"),
    (lambda: ErrorModel(transfer_loss=1.0), "transfer_loss"),
    (lambda: ErrorModel(saturation_knee=0), "saturation_knee"),
    (lambda: ErrorModel(saturation_knee=200, saturation_limit=150), "saturation_limit"),
    (lambda: ErrorModel(fpn_sigma=float("nan")), "fpn_sigma"),
    (lambda: ChipConfig(height=0), "height"), (lambda: ChipConfig(width=5000), "width"),
    (lambda: CostModel(clock_hz=0), "clock_hz"), (lambda: CostModel(flood_cycles=0), "flood_cycles"),
    (lambda: CostModel(readout_frame_s=-1.0), "readout_frame_s"),
    (lambda: PPA(ChipConfig(4, 4), error=7), "level"),
    (lambda: ErosionConfig(grid_rows=0), "grid_rows"),
    (lambda: FloodInvertConfig(operations=-1), "operations"),
])
def test_out_of_range_config(factory, field: str) -> None:
    with _raises(ConfigError, field):
        factory()


def test_grid_that_does_not_fit() -> None:
    ppa = PPA(ChipConfig(4, 4))
    with _raises(InputError, "does not fit"):
        erosion_steps(ppa, ErosionConfig(grid_rows=5))


def test_run_kernel_errors() -> None:
    img = np.zeros((8, 8))
    with _raises(InputError, "unknown kernel 'sobel'"):
        run_kernel("sobel", [img])
    with _raises(InputError, "unknown kernel"):
        get_kernel("")
    with _raises(InputError, "takes 2 frame"):
        run_kernel("erosion-steps", [img])
    with _raises(InputError, "takes 1 frame"):
        run_kernel("edges", [img, img])
    with _raises(InputError, "2-D grey image"):
        run_kernel("edges", [np.zeros((8, 8, 3))])
    with _raises(InputError, "frames differ in shape"):
        run_kernel("erosion-steps", [img, np.zeros((8, 9))])
    with _raises(InputError, "NaN or infinite"):
        run_kernel("edges", [np.full((8, 8), np.nan)])
    with _raises(InputError, ">= 0"):
        run_kernel("edges", [np.full((8, 8), -1.0)])
    with _raises(InputError, "real numeric"):
        run_kernel("edges", [np.zeros((8, 8), complex)])
    with _raises(InputError, "real numeric"):
        run_kernel("edges", [np.full((8, 8), "x")])
    with _raises(InputError, "noise level"):
        run_kernel("edges", [img], noise_level=4)
    with _raises(InputError, "chip is 16 x 16"):
        run_kernel("edges", [img], chip=ChipConfig(16, 16))
    with _raises(ConfigError, "unknown config key thresh"):
        run_kernel("edges", [img], params={"thresh": 3})
    with _raises(ConfigError, "threshold"):
        run_kernel("edges", [img], params={"threshold": 999})
    with _raises(ConfigError, "grid_rows"):
        run_kernel("erosion-steps", [img, img], params={"grid_rows": "two"})
    with _raises(ConfigError, "remove_isolated"):
        run_kernel("edges", [img], params={"remove_isolated": "maybe"})


def test_bad_batch_seed_and_max_steps() -> None:
    with _raises(InputError, "batch must be a positive integer"):
        PPA(batch=True)
    with _raises(InputError, "seed must be a non-negative integer"):
        PPA(rng=-1)
    with _raises(InputError, "rng must be a numpy Generator"):
        PPA(rng="seed")  # type: ignore[arg-type]
    with _raises(InputError, "max_steps must be None or an integer"):
        PPA().flood("R1", "R2", "R3", max_steps=1.5)  # type: ignore[arg-type]
