"""Error levels 1-3: the injected error has the documented statistics (256 x 256 PEs, tolerances
from the sample size); seeded reproducibility; level 0 is exact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from focalnav.core.errors import InputError
from focalnav.ppa import PPA, ChipConfig, ErrorModel, noise
from focalnav.ppa.noise import NoiseBank, noisy_write, soft_saturate

N_SIDE = 256
N = N_SIDE * N_SIDE
CHIP = ChipConfig(N_SIDE, N_SIDE)
QUIET = {"transfer_sigma": 0.0, "in_sigma": 0.0, "capture_sigma": 0.0,
         "global_sum_relative_sigma": 0.0, "fpn_sigma": 0.0, "pixel_gain_sigma": 0.0}


def _check_gaussian(err: np.ndarray, sigma: float, *, n: int | None = None, mean: float = 0.0) -> None:
    """mean within 5 standard errors, std within 5 standard errors of a normal's std."""
    err = np.asarray(err, np.float64).ravel()
    n = n or err.size
    assert abs(err.mean() - mean) < 5 * sigma / math.sqrt(n) + 1e-7, (err.mean(), mean)
    assert abs(err.std() - sigma) < 5 * sigma / math.sqrt(2 * n) + 1e-7, (err.std(), sigma)


def _chip(rng_seed: int = 1, **error) -> tuple[PPA, np.ndarray]:
    level = error.pop("level", 1)
    ppa = PPA(CHIP, error=ErrorModel(level=level, **{**QUIET, **error}), rng=rng_seed)
    a = np.random.default_rng(99).uniform(-100, 100, (N_SIDE, N_SIDE)).astype(np.float32)
    ppa.load_analog("A", a)
    return ppa, a.astype(np.float64)


@pytest.mark.parametrize("sigma", [0.09, 0.5])
def test_transfer_noise_per_bus_write(sigma: float) -> None:
    ppa, a = _chip(transfer_sigma=sigma)
    assert not ppa.fused_exact
    ppa.neg("E", "A")  # 1 write
    e1 = ppa.peek("E") + a
    _check_gaussian(e1, sigma)
    ppa.mov("F", "A")  # 2 writes: -(-a + n1) + n2
    _check_gaussian(ppa.peek("F") - a, math.sqrt(2) * sigma)
    ppa.add("D", "A", "A")
    _check_gaussian(ppa.peek("D") - 2 * a, math.sqrt(2) * sigma)
    ppa.neg("E", "A")  # a fresh draw: independent of the first
    e2 = ppa.peek("E") + a
    assert abs(np.corrcoef(e1.ravel(), e2.ravel())[0, 1]) < 5 / math.sqrt(N)
    ppa.bus2("B", "C", "A")  # one bus, two writes: each its own error
    _check_gaussian(ppa.peek("B") + a / 2, sigma)
    assert not np.array_equal(ppa.peek("B"), ppa.peek("C"))


def test_transfer_relative_sigma() -> None:
    rel = 0.01
    ppa, a = _chip(transfer_relative_sigma=rel)
    ppa.neg("E", "A")
    err = ppa.peek("E") + a
    _check_gaussian(err / np.abs(a), rel)  # std proportional to |value|
    big = np.abs(a) > 50
    assert err[big].std() > 2 * err[~big].std()


def test_transfer_loss_is_systematic() -> None:
    loss = 0.07
    ppa, a = _chip(transfer_loss=loss)
    ppa.neg("E", "A")
    np.testing.assert_allclose(ppa.peek("E"), -a * (1 - loss), rtol=1e-6, atol=1e-5)
    ppa.mov("F", "A")  # two writes, two losses
    np.testing.assert_allclose(ppa.peek("F"), a * (1 - loss) ** 2, rtol=1e-6, atol=1e-5)


@pytest.mark.parametrize("in_sigma", [0.5, 2.0])
def test_in_error(in_sigma: float) -> None:
    ppa, _ = _chip(in_sigma=in_sigma)
    ppa.load("E", 10)
    _check_gaussian(ppa.peek("E") - 10, in_sigma)
    ppa.set_in(-20)
    ppa.bus("F", "IN")
    ppa.bus("D", "IN")  # each read of IN draws afresh
    _check_gaussian(ppa.peek("F") - 20, in_sigma)
    assert not np.array_equal(ppa.peek("F"), ppa.peek("D"))
    # with transfer noise too: load = IN read + 2 writes
    ppa2, _ = _chip(in_sigma=in_sigma, transfer_sigma=0.3)
    ppa2.load("E", 10)
    _check_gaussian(ppa2.peek("E") - 10, math.sqrt(in_sigma ** 2 + 2 * 0.3 ** 2))


def test_capture_noise() -> None:
    ppa, _ = _chip(capture_sigma=0.5)
    ppa.capture(np.full((N_SIDE, N_SIDE), 0.5))
    _check_gaussian(ppa.peek("PIX") - 63.5, 0.5)
    first = ppa.peek("PIX")
    ppa.capture(np.full((N_SIDE, N_SIDE), 0.5))
    assert not np.array_equal(first, ppa.peek("PIX")), "temporal noise changes per capture"
    ppa.capture(np.zeros((N_SIDE, N_SIDE)))
    assert ppa.peek("PIX").min() >= 0, "still clipped to the range"


def test_global_sum_relative_error() -> None:
    rel = 0.05
    n_chips = 4000
    ppa = PPA(ChipConfig(4, 4), batch=n_chips, error=ErrorModel(level=1, **{**QUIET, "global_sum_relative_sigma": rel}))
    ppa.load_analog("A", np.full((n_chips, 4, 4), 10.0))
    sums = ppa.global_sum("A")
    _check_gaussian(sums / 160 - 1, rel)
    ppa0 = PPA(ChipConfig(4, 4), batch=3, error=ErrorModel(level=1, **QUIET))
    ppa0.load_analog("A", np.full((3, 4, 4), 10.0))
    np.testing.assert_array_equal(ppa0.global_sum("A"), [160.0] * 3)


def test_soft_saturate_function() -> None:
    v = np.linspace(-2000, 2000, 40001)
    out = v.copy()
    bound = soft_saturate(out, 128.0, 256.0)  # in place; returns a bound of |out|
    assert np.abs(out).max() <= bound + 1e-9
    inside = np.abs(v) <= 128
    np.testing.assert_array_equal(out[inside], v[inside])  # identity below the knee
    assert np.all(np.diff(out) > 0), "strictly monotone"
    assert np.all(np.abs(out) < 256), "bounded by the limit"
    assert out[-1] == pytest.approx(256, abs=1e-6) and out[0] == pytest.approx(-256, abs=1e-6)
    np.testing.assert_allclose(out, -out[::-1])  # odd
    # continuous with slope 1 at the knee
    k = np.array([128.0, 128.001])
    soft_saturate(k, 128.0, 256.0)
    assert np.diff(k)[0] == pytest.approx(0.001, rel=1e-3)
    x = np.array([150.0])
    soft_saturate(x, 128.0, 256.0)
    assert x[0] == pytest.approx(128 + 128 * math.tanh(22 / 128))


@pytest.mark.parametrize("noisy", [False, True])
def test_level2_soft_saturation_example(noisy: bool) -> None:
    """in(70) + in(80) stores about 150, reads back as 127, and halving gives about 75."""
    error = ErrorModel(level=2) if noisy else ErrorModel(level=2, **QUIET)
    ppa = PPA(CHIP, error=error, rng=3)
    ppa.load("A", 70)
    ppa.load("B", 80)
    ppa.add("C", "A", "B")
    stored = ppa.peek("C")
    assert abs(stored.mean() - 150) < 1.0
    assert stored.max() < 256 and stored.mean() < 150  # compressed, not clipped
    assert np.all(ppa.read("C") == 127)
    ppa.div2("D", "C")
    assert abs(ppa.peek("D").mean() - 75) < 1.0
    assert np.all(np.abs(ppa.read("D") - 75) <= 3)
    if not noisy:
        def f(x: float) -> float:
            arr = np.array([x], np.float64)
            soft_saturate(arr, 128.0, 256.0)
            return float(arr[0])

        assert stored[0, 0] == pytest.approx(f(-f(-150.0)), abs=1e-4)


def test_level2_writes_saturate_softly() -> None:
    ppa = PPA(ChipConfig(1, 801), error=ErrorModel(level=2, **QUIET))
    v = np.arange(-400, 401, dtype=np.float32).reshape(1, -1)
    ppa.load_analog("A", v)
    ppa.neg("B", "A")
    out = -ppa.peek("B")[0]
    inside = np.abs(v[0]) <= 128
    np.testing.assert_array_equal(out[inside], v[0][inside])
    assert np.all(np.diff(out) > 0) and np.abs(out).max() < 256
    ppa1 = PPA(ChipConfig(1, 801), error=ErrorModel(level=1, **QUIET))
    ppa1.load_analog("A", v)
    ppa1.neg("B", "A")
    np.testing.assert_array_equal(-ppa1.peek("B")[0], v[0])  # level 1 has no saturation


def test_level3_fixed_pattern_offset() -> None:
    fpn = 0.05
    ppa, a = _chip(level=3, fpn_sigma=fpn)
    ppa.neg("E", "A")
    ppa.neg("F", "A")
    off1 = ppa.peek("E") + a
    off2 = ppa.peek("F") + a
    np.testing.assert_allclose(off1, off2, atol=1e-5)  # the same offset for a PE on every write
    _check_gaussian(off1, fpn)  # std fpn_sigma across PEs
    ppa.load_analog("B", np.full((N_SIDE, N_SIDE), 17.0))
    ppa.neg("C", "B")
    np.testing.assert_allclose(ppa.peek("C") + 17, off1, atol=1e-5)  # does not depend on the value
    ppa.mov("D", "A")  # -(-a + o) + o: the offset of a double negation cancels
    np.testing.assert_allclose(ppa.peek("D"), a, atol=1e-4)


def test_level3_pixel_gain() -> None:
    gain = 0.01
    ppa, _ = _chip(level=3, pixel_gain_sigma=gain)
    ppa.capture(np.full((N_SIDE, N_SIDE), 0.5))
    g1 = ppa.peek("PIX") / 63.5 - 1
    _check_gaussian(g1, gain)
    ppa.capture(np.full((N_SIDE, N_SIDE), 0.25))
    np.testing.assert_allclose(ppa.peek("PIX") / 31.75 - 1, g1, atol=1e-5)  # fixed per PE


def test_level3_with_defaults_combines_errors() -> None:
    ppa, a = _chip(level=3, transfer_sigma=0.09, fpn_sigma=0.05)
    ppa.neg("E", "A")
    _check_gaussian(ppa.peek("E") + a, math.hypot(0.09, 0.05))


def _program(level: int, seed: int, **error) -> list[np.ndarray]:
    ppa = PPA(ChipConfig(32, 70), error=ErrorModel(level=level, **error), rng=seed)
    rng = np.random.default_rng(0)
    ppa.capture(rng.uniform(0, 1, (32, 70)))
    ppa.mov("A", "PIX")
    ppa.load("B", 30)
    ppa.sub("C", "A", "B")
    ppa.abs("C", "C")
    ppa.blur("D", "C", 2)
    ppa.div2("E", "D")
    ppa.binarise("R1", "C")
    return [ppa.peek(r) for r in ("A", "B", "C", "D", "E", "PIX", "R1")] + [np.array(ppa.global_sum("E"))]


@pytest.mark.parametrize("level", [1, 2, 3])
def test_same_seed_identical_different_seed_different(level: int) -> None:
    a, b, c = _program(level, 5), _program(level, 5), _program(level, 6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
    zero = _program(0, 5)
    assert not np.array_equal(a[3], zero[3]), "noise changes the result"


def test_levels_differ() -> None:
    outs = [_program(level, 5)[4] for level in range(4)]
    for i, j in [(0, 1), (0, 2), (0, 3), (1, 3), (2, 3)]:
        assert not np.array_equal(outs[i], outs[j])
    # the program stays below the saturation knee: level 2 adds nothing to level 1 there
    assert np.array_equal(outs[1], outs[2])


def test_level0_has_no_noise_whatever_the_parameters() -> None:
    loud = {"transfer_sigma": 5.0, "in_sigma": 5.0, "capture_sigma": 5.0, "fpn_sigma": 5.0,
            "global_sum_relative_sigma": 0.5, "pixel_gain_sigma": 0.5, "transfer_loss": 0.5}
    a = _program(0, 1, **loud)
    b = _program(0, 2)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    ppa = PPA(ChipConfig(8, 8), error=ErrorModel(level=0, **loud), rng=4)
    ppa.load("A", 100)
    ppa.add("A", "A", "A")  # no saturation at level 0 either
    assert np.all(ppa.peek("A") == 200)


def test_noise_bank_draws() -> None:
    scaled = NoiseBank(np.random.default_rng(0), 1000, scale=0.5, min_bank=5000)
    d = np.stack([scaled.draw((1000,)) for _ in range(200)])
    assert abs(d.std() - 0.5) < 0.02 and np.abs(d).max() <= scaled.max_abs
    bank = NoiseBank(np.random.default_rng(0), 1000, min_bank=5000)
    draws = [bank.draw((10, 100)) for _ in range(5000)]
    assert draws[0].shape == (10, 100) and draws[0].dtype == np.float32
    assert not np.array_equal(draws[0], draws[1])
    allv = np.stack(draws[:200]).ravel()
    assert abs(allv.mean()) < 0.05 and abs(allv.std() - 1) < 0.05


# ---------------------------------------------------------------- the fused write (noisy_write)
def _step_by_step(value, noise, fpn, scale, saturation):
    """The numpy form the fused pass replaces: loss, noise, soft saturation, fixed pattern."""
    v = value.copy()
    if scale != 1.0:
        v *= np.float32(scale)
    if noise is not None:
        v += noise
    if saturation is not None:
        soft_saturate(v, *saturation)
    if fpn is not None:
        v += fpn
    return v


@pytest.mark.parametrize("scale", [1.0, 0.93])
@pytest.mark.parametrize("with_fpn", [False, True])
def test_noisy_write_bit_identical_inside_the_knee(scale: float, with_fpn: bool) -> None:
    rng = np.random.default_rng(7)
    value = rng.uniform(-120, 120, (3, 50, 70)).astype(np.float32)  # 10500: not a block multiple
    noise = (rng.standard_normal(value.shape) * 0.09).astype(np.float32)
    fpn = (rng.standard_normal(value.shape) * 0.05).astype(np.float32) if with_fpn else None
    for saturation in (None, (128.0, 256.0)):  # nothing reaches the knee: saturation is a no-op
        out = value.copy()
        noisy_write(out, noise=noise, fpn=fpn, scale=scale, saturation=saturation)
        np.testing.assert_array_equal(out, _step_by_step(value, noise, fpn, scale, None))


@pytest.mark.parametrize("knee, limit, with_fpn, scale", [
    (128.0, 256.0, True, 1.0), (100.0, 130.0, True, 1.0),
    # each branch of the out-of-place saturation pass (noise._saturate_into): no fixed
    # pattern, and with the transfer loss
    (128.0, 256.0, False, 1.0), (128.0, 256.0, False, 0.93), (100.0, 130.0, True, 0.93)])
def test_noisy_write_saturation_within_two_ulp_of_numpy_tanh(knee: float, limit: float,
                                                              with_fpn: bool, scale: float) -> None:
    """The only change of the fused pass: its float32 tanh; <= 2 ulp of the stored value,
    only beyond the knee, and still bounded by the limit."""
    rng = np.random.default_rng(8)
    value = rng.uniform(-600, 600, 65536 + 17).astype(np.float32)
    noise = (rng.standard_normal(value.shape) * 0.5).astype(np.float32)
    fpn = (rng.standard_normal(value.shape) * 0.05).astype(np.float32) if with_fpn else None
    out = value.copy()
    noisy_write(out, noise=noise, fpn=fpn, scale=scale, saturation=(knee, limit))
    ref = _step_by_step(value, noise, fpn, scale, (knee, limit))
    inside = np.abs(value * np.float32(scale) + noise) <= knee
    assert inside.sum() > 1000 and (~inside).sum() > 1000
    np.testing.assert_array_equal(out[inside], ref[inside])
    ulp = np.abs(out - ref) / np.spacing(np.abs(ref))
    assert ulp.max() <= 2.0, ulp.max()
    assert np.abs(out - (0 if fpn is None else fpn)).max() <= limit


def test_noisy_write_refuses_bad_arrays() -> None:
    value = np.zeros((4, 4), np.float32)
    with pytest.raises(ValueError, match="float32"):
        noisy_write(value.astype(np.float64))
    with pytest.raises(ValueError, match="size"):
        noisy_write(value, noise=np.zeros(15, np.float32))


def test_level3_chip_matches_step_by_step_model_near_the_knee() -> None:
    """A chip write at level 3 is the documented model: -(a + b) + transfer draw, saturated,
    plus the chip's fixed pattern (within the 2-ulp tanh tolerance)."""
    ppa = PPA(CHIP, error=3, rng=4)
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 127, (N_SIDE, N_SIDE)).astype(np.float32)
    ppa.load_analog("A", a)
    ppa.load_analog("B", a)
    twin = PPA(CHIP, error=3, rng=4)  # same seed: the same bank and offsets
    draw = twin._transfer_bank.draw((N_SIDE, N_SIDE)).copy()
    ppa.bus("E", "A", "B")
    ref = _step_by_step(-(a + a), draw, ppa._fpn[0], 1.0, (128.0, 256.0))
    got = ppa.peek("E")
    assert (np.abs(a + a) > 129).mean() > 0.4  # the saturation path really runs
    assert (np.abs(got - ref) / np.spacing(np.abs(ref))).max() <= 2.0


# ---------------------------------------------------------------- fused noisy macros (macro_write)
def _noisy_twins(level: int, batch: int | None, amplitude: float = 125.0,
                 **error) -> tuple[PPA, PPA]:
    """Two chips of one seed: the fused macro kernel, and the micro-operation program with
    each write's error applied by the step-by-step path (numpy sum + noisy_write)."""
    rng = np.random.default_rng(11)
    chips = []
    for fused in (True, False):
        ppa = PPA(ChipConfig(24, 70), batch=batch, error=ErrorModel(level=level, **error), rng=8)
        if not fused:
            ppa._noisy_macros = ppa._write_kernel = False  # the reference: one write at a time
        chips.append(ppa)
    shape = chips[0].shape
    values = {r: rng.uniform(-amplitude, amplitude, shape).astype(np.float32) for r in "ABCDEF"}
    light = rng.uniform(0, 1, shape)
    for ppa in chips:
        ppa.capture(light)
        for r, v in values.items():
            ppa.load_analog(r, v)
    return chips[0], chips[1]


@pytest.mark.parametrize("level,error,amplitude", [
    (1, {}, 125.0), (2, {"transfer_loss": 0.07}, 125.0), (3, {}, 125.0),
    (3, {"transfer_sigma": 0.0}, 125.0),
    # inside the knee: the unmasked macros run as one pass per PE (noise._fused_macro)
    (3, {}, 20.0), (2, {"transfer_loss": 0.07}, 20.0)])
@pytest.mark.parametrize("batch", [None, 3])
@pytest.mark.parametrize("seed", range(3))
def test_fused_noisy_macros_bit_identical_to_the_program(level: int, error: dict, amplitude: float,
                                                         batch: int | None, seed: int) -> None:
    """Random macro sequences (sources aliasing destinations, NEWS, IN and neighbour sources,
    values past the knee or inside it, where() masks, global sums between) leave every register
    and every later random draw exactly as the micro-operation program with per-write errors
    does."""
    fused, ref = _noisy_twins(level, batch, amplitude, **error)
    rng = np.random.default_rng(seed)
    regs = ["A", "B", "C", "D", "E", "F", "NEWS"]
    for _ in range(60):
        op = int(rng.integers(0, 12))
        a, b, c = (str(x) for x in rng.choice(regs, 3))
        src = str(rng.choice([*regs, "PIX", "IN", "XE", "XS"]))
        d = str(rng.choice(["north", "east", "south", "west"]))
        value = int(rng.integers(-128, 128))
        if op in (4, 6) and not fused.flag_all:
            op = 0  # abs / movx under a mask read unspecified NEWS (see the chip's docstring)
        for ppa in (fused, ref):
            _apply_macro(ppa, op, a, b, c, src, d, value)
    for r in regs:
        np.testing.assert_array_equal(fused.peek(r), ref.peek(r), err_msg=r)
    assert fused.counts() == ref.counts()
    np.testing.assert_array_equal(fused.global_sum("A"), ref.global_sum("A"))  # rng in step
    np.testing.assert_array_equal(fused._transfer_bank.draw(fused._shape) if fused._transfer_bank else 0,
                                  ref._transfer_bank.draw(ref._shape) if ref._transfer_bank else 0)


@pytest.mark.parametrize("amplitude", [20.0, 125.0])
@pytest.mark.parametrize("batch", [None, 2])
def test_fused_macros_in_place_bit_identical(amplitude: float, batch: int | None) -> None:
    """Macros whose destination is their source (abs(A, A) runs its own compiled loop, the
    third write reading what the second wrote), as the one-write-at-a-time program."""
    fused, ref = _noisy_twins(3, batch, amplitude)
    for ppa in (fused, ref):
        for _ in range(2):
            ppa.abs("A", "A")
            ppa.mov("B", "B")
            ppa.add("C", "C", "C")
            ppa.sub("D", "D", "E")
            ppa.div2("E", "E")
            ppa.movx("F", "F", "south")
            ppa.bus("A", "A", "B")
    for r in ("A", "B", "C", "D", "E", "F", "NEWS"):
        np.testing.assert_array_equal(fused.peek(r), ref.peek(r), err_msg=r)


@pytest.mark.parametrize("batch", [None, 2])
def test_fused_knee_macros_bit_identical_with_loose_bounds(batch: int | None) -> None:
    """mov/add/sub/div2/movx/bus (1-4 sources) with saturation checked on every write (bounds
    forced loose, as after captures: div2 and mov then take the block-wise knee pass too, with
    their own draws), aliased operands included, as the one-write-at-a-time program."""
    fused, ref = _noisy_twins(3, batch, 125.0)
    steps = [("div2", "A", "B"), ("mov", "C", "A"), ("add", "D", "D", "B"), ("sub", "E", "C", "E"),
             ("div2", "F", "F"), ("mov", "NEWS", "D"), ("add", "B", "NEWS", "A"),
             ("sub", "A", "A", "A"), ("bus", "C", "XE", "B"), ("movx", "B", "C", "east"),
             ("movx", "A", "A", "north"), ("movx", "F", "B", "west"), ("movx", "E", "D", "south"),
             ("bus", "D", "A", "B", "C"), ("bus", "E", "E", "A", "XW", "C"),
             ("bus", "F", "A", "B", "C", "D"), ("bus", "A", "B", "A", "C", "XN")]
    for name, *args in steps:
        for ppa in (fused, ref):
            for r in ppa._bound:
                ppa._bound[r] = 300.0  # loose: every write checks the knee
            getattr(ppa, name)(*args)
    for r in ("A", "B", "C", "D", "E", "F", "NEWS"):
        np.testing.assert_array_equal(fused.peek(r), ref.peek(r), err_msg=r)
    assert fused.counts() == ref.counts()


@pytest.mark.parametrize("direction", [0, 1, 2, 3])
def test_macro_write_neighbour_into_news_reads_news_before_writing(direction: int) -> None:
    """bus(NEWS, X<d>, B) through macro_write, saturation checked, unmasked: the neighbour is
    the NEWS before the write (a block-wise pass would read rows / columns of NEWS already
    written going north or west): as the masked path (shift first) bit for bit and as numpy's
    shift + noisy_write."""
    rng = np.random.default_rng(3)
    shape = (1, 6, 70)  # (B, H, W) as the chip's planes (no other numba specialisation); W
    # not a multiple of the 64-PE blocks
    news0 = rng.uniform(-200, 200, shape).astype(np.float32)
    b = rng.uniform(-200, 200, shape).astype(np.float32)
    bank = rng.standard_normal(1000).astype(np.float32)
    fpn = (0.05 * rng.standard_normal(shape)).astype(np.float32)
    scratch = tuple(np.empty(shape, np.float32) for _ in range(3))
    out = []
    for mask in (None, np.ones(shape[1:], np.uint8)):
        news = news0.copy()
        noise.macro_write(noise.OP_BUS, [news, b], news, news, bank=bank, offsets=[5], fpn=fpn,
                          mask=mask, scratch=scratch, scale=0.97, saturation=(128.0, 256.0),
                          neighbour=(0, direction))
        out.append(news)
    np.testing.assert_array_equal(out[0], out[1])
    dy, dx = ((-1, 0), (0, 1), (1, 0), (0, -1))[direction]  # north: row - 1, east: col + 1
    padded = np.pad(news0[0], 1)  # boundary 0 beyond the edge
    shifted = padded[1 + dy:1 + dy + shape[1], 1 + dx:1 + dx + shape[2]][None]
    ref = -(shifted + b)
    noisy_write(ref, noise=bank[5:5 + ref.size].reshape(shape), fpn=fpn, scale=0.97,
                saturation=(128.0, 256.0))
    np.testing.assert_allclose(out[0], ref, rtol=0, atol=1e-3)


@pytest.mark.parametrize(("op", "neighbour", "what"), [
    (noise.OP_MOV, (0, 1), "bus"), (noise.OP_BUS, (2, 1), "slot"), (noise.OP_BUS, (0, 4), "direction")])
def test_macro_write_refuses_a_neighbour_it_would_not_read(op: int, neighbour: tuple, what: str) -> None:
    """neighbour= only for the bus, with a slot among its sources and a direction 0..3 (another
    macro ignored it on the block-wise path and shifted on the other)."""
    shape = (1, 4, 8)
    a, b = (np.zeros(shape, np.float32) for _ in range(2))
    scratch = tuple(np.empty(shape, np.float32) for _ in range(3))
    with pytest.raises(InputError, match=what):
        noise.macro_write(op, [a, b], a, b, bank=None, offsets=[0], fpn=None, mask=None, scratch=scratch,
                          neighbour=neighbour)


def _apply_macro(ppa: PPA, op: int, a: str, b: str, c: str, src: str, d: str, value: int) -> None:
    ppa.set_in(value)
    if op == 0:
        ppa.mov(a, src)
    elif op == 1:
        ppa.add(a, b, src)
    elif op == 2:
        ppa.sub(a, src, c)
    elif op == 3:
        ppa.bus(a, b, src)
    elif op == 4 and "NEWS" not in (a, b):
        ppa.abs(a, b)
    elif op == 5 and a != "NEWS":
        ppa.div2(a, src)
    elif op == 6:
        ppa.movx(a, src, d)
    elif op == 7:
        ppa.load(a, value)
    elif op == 8 and a != b:
        ppa.bus2(a, b, src, c)
    elif op == 9:
        ppa.where(b)
    elif op == 10:
        ppa.all()
    elif op == 11:
        ppa.global_sum(b)


@pytest.mark.parametrize("level", [2, 3])
@pytest.mark.parametrize("seed", range(3))
def test_register_bounds_stay_rigorous(level: int, seed: int) -> None:
    """The |value| bounds that decide whether saturation is checked (loose ones, and those
    measured after a write that had to check it, issue 20) never fall below a register's
    largest |value|, through random macros whose values pass the knee, masks included."""
    fused, _ = _noisy_twins(level, None)
    rng = np.random.default_rng(100 + seed)
    regs = ["A", "B", "C", "D", "E", "F", "NEWS"]
    for _ in range(80):
        op = int(rng.integers(0, 12))
        a, b, c = (str(x) for x in rng.choice(regs, 3))
        src = str(rng.choice([*regs, "PIX", "IN", "XE", "XS"]))
        d = str(rng.choice(["north", "east", "south", "west"]))
        if op in (4, 6) and not fused.flag_all:
            op = 0
        _apply_macro(fused, op, a, b, c, src, d, int(rng.integers(-128, 128)))
        for r in regs:
            top = float(np.abs(fused.peek(r)).max())
            assert fused._bound[r] >= top, (r, fused._bound[r], top)


def test_measured_bound_spares_the_next_saturation_check(monkeypatch) -> None:
    """sub of two registers of |value| <= 60 whose loose bounds pass the knee checks
    saturation; its result's bound is then measured, so abs of it checks none (same values
    either way: test_fused_noisy_macros_bit_identical_to_the_program)."""
    ppa = PPA(ChipConfig(16, 16), error=3, rng=2)
    rng = np.random.default_rng(0)
    for r in ("A", "B"):
        ppa.load_analog(r, rng.uniform(-60, 60, (16, 16)).astype(np.float32))
    ppa._bound["A"] = ppa._bound["B"] = 127.0  # as after a capture: loose
    calls = []
    real = noise._macro_kernel  # the chip calls it with macro_write's arguments

    def spy(*args):
        calls.append(bool(args[14] & noise._F_KNEE))  # flags: saturation checked
        return real(*args)

    monkeypatch.setattr(noise, "_macro_kernel", spy)
    ppa.sub("C", "A", "B")
    assert ppa._bound["C"] == pytest.approx(float(np.abs(ppa.peek("C")).max()))
    ppa.abs("D", "C")
    assert calls == [True, False]


def test_scaled_draw_equals_numpy_bit_for_bit() -> None:
    """The IN plane's one compiled pass gives numpy's multiply-then-add float32 values."""
    bank = np.random.default_rng(3).standard_normal(5000, dtype=np.float32)
    out = np.empty((2, 7, 33), np.float32)
    for sigma, value, off in ((0.5, -37, 11), (0.013, 127, 4000 - out.size)):
        noise.scaled_draw(out, bank, off, sigma, value)
        expected = bank[off:off + out.size].reshape(out.shape) * np.float32(sigma)
        expected += np.float32(value)
        assert np.array_equal(out.view(np.uint32), expected.view(np.uint32))
