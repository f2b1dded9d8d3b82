"""FAST-16 on the chip: fused == program (registers and counts), program == independent
reference, synthetic corners, symmetry, monotonicity, noise, config and register errors."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core import config as cfg
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa import PPA, ChipConfig
from focalnav.ppa.kernels.fast import (
    FAST_MARGIN,
    RING_OFFSETS,
    FastConfig,
    fast16,
    fast16_counts,
    fast16_reference,
    opencv_fast_agreement,
)

from .conftest import real_image

COMPARED = ("A", "B", "C", "D", "E", "F", *(f"R{i}" for i in range(13)), "FLAG")  # all but NEWS


def _image(kind: str, shape: tuple[int, int] = (48, 100), seed: int = 0) -> np.ndarray:
    """Grey image 0..255, float32 (H, W)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    if kind == "random":
        return rng.uniform(0, 255, shape).astype(np.float32)
    if kind == "blocks":
        coarse = rng.uniform(0, 255, (h // 6 + 1, w // 6 + 1))
        return np.kron(coarse, np.ones((6, 6)))[:h, :w].astype(np.float32)
    if kind == "flat":
        return np.full(shape, 90, np.float32)
    return real_image(kind, shape)


def _chip(img: np.ndarray, *, fused: bool = True, batch: int | None = None, error: int = 0,
          seed: int = 0, boundary: float = 0.0) -> PPA:
    """A chip with the image captured into A (as the pipeline does) and the other registers
    holding seeded junk, so that any register the kernel must not touch is checked."""
    h, w = img.shape[-2:]
    ppa = PPA(ChipConfig(height=h, width=w, analog_boundary=boundary), batch=batch, error=error,
              rng=seed, fused=fused)
    junk = np.random.default_rng(99)
    for name in ("D", "E", "F"):
        ppa.load_analog(name, junk.uniform(-50, 50, ppa.shape).astype(np.float32))
    for i in range(13):
        ppa.load_digital(f"R{i}", junk.random(ppa.shape) < 0.5)
    ppa.capture(img / np.float32(255))
    ppa.mov("A", "PIX")
    return ppa


def _run(img: np.ndarray, config: FastConfig | None = None, **kw) -> PPA:
    ppa = _chip(img, **kw)
    fast16(ppa, config or FastConfig())
    return ppa


def _corners(img: np.ndarray, config: FastConfig | None = None) -> np.ndarray:
    return _run(img, config).peek("R12")


def _assert_same_chips(a: PPA, b: PPA) -> None:
    for name in COMPARED:
        np.testing.assert_array_equal(a.peek(name), b.peek(name), err_msg=name)
    assert a.counts().by_name == b.counts().by_name


CONFIGS = [
    FastConfig(),
    FastConfig(threshold=0, arc=1),
    FastConfig(threshold=5, arc=2, dark=False),
    FastConfig(threshold=20, arc=11, bright=False, clear_border=False),
    FastConfig(threshold=8, arc=9, clear_border=False),
    FastConfig(threshold=3, arc=7, bright=False),
]
CONFIG_IDS = ["default", "t0-arc1", "arc2-bright", "arc11-dark-edge", "arc9-edge", "arc7-dark"]


# ---------------------------------------------------------------- fused == program
@pytest.mark.parametrize("config", CONFIGS, ids=CONFIG_IDS)
@pytest.mark.parametrize("kind", ["random", "blocks", "flat", "camera"])
def test_fused_equals_program(kind: str, config: FastConfig) -> None:
    img = _image(kind)
    _assert_same_chips(_run(img, config, fused=True), _run(img, config, fused=False))


@pytest.mark.parametrize("name", ["camera", "astronaut", "brick"])
@pytest.mark.parametrize("batch", [None, 2])
def test_fused_equals_program_real_256(name: str, batch: int | None) -> None:
    img = real_image(name)
    if batch is not None:
        img = np.stack([img, img[::-1, ::-1].copy()])
    fused = _run(img, fused=True, batch=batch)
    _assert_same_chips(fused, _run(img, fused=False, batch=batch))
    if batch is not None:  # each chip of the batch is the single-chip result
        for k in range(batch):
            np.testing.assert_array_equal(fused.peek("R12")[k], _corners(img[k]))


@pytest.mark.parametrize("shape", [(1, 1), (3, 5), (5, 7), (9, 9), (10, 13), (12, 70), (17, 130)])
@pytest.mark.parametrize("config", [FastConfig(threshold=4), FastConfig(threshold=4, arc=3, clear_border=False)],
                         ids=["default", "arc3-edge"])
def test_fused_equals_program_small(shape: tuple[int, int], config: FastConfig) -> None:
    img = _image("random", shape, seed=shape[0] * 100 + shape[1])
    _assert_same_chips(_run(img, config, fused=True), _run(img, config, fused=False))


@pytest.mark.parametrize("boundary", [60.0, -20.0])
def test_fused_equals_program_analog_boundary(boundary: float) -> None:
    img = _image("blocks", (30, 70), seed=3)
    config = FastConfig(threshold=6, clear_border=False)
    fused = _run(img, config, fused=True, boundary=boundary)
    _assert_same_chips(fused, _run(img, config, fused=False, boundary=boundary))
    # a bright boundary makes dark corners of the dark edge PEs; they stay off the interior
    inner = fused.peek("R12")[FAST_MARGIN:-FAST_MARGIN, FAST_MARGIN:-FAST_MARGIN]
    plain = _corners(img, config)[FAST_MARGIN:-FAST_MARGIN, FAST_MARGIN:-FAST_MARGIN]
    np.testing.assert_array_equal(inner, plain)


def test_counts_match_fast16_counts() -> None:
    for config in CONFIGS:
        ppa = _chip(_image("random", (20, 20)))
        before = ppa.counts()
        fast16(ppa, config)
        assert ppa.counter.since(before).by_name == fast16_counts(config).by_name
    counts = fast16_counts()
    assert counts.by_name == {"bus": 200, "where": 50, "all": 50, "digital": 370, "set": 1}
    assert counts.chip_time_s == pytest.approx(671 / 10e6)


# ---------------------------------------------------------------- program == reference
@pytest.mark.parametrize("config", CONFIGS, ids=CONFIG_IDS)
@pytest.mark.parametrize("kind", ["random", "blocks", "camera", "brick"])
def test_program_equals_reference(kind: str, config: FastConfig) -> None:
    img = _image(kind)
    ppa = _run(img, config, fused=False)
    ref = fast16_reference(ppa.peek("A"), config)
    got = ppa.peek("R12")
    if config.clear_border:
        np.testing.assert_array_equal(got, ref)
    else:  # the chip's samples near the edge depend on its path of moves (module docstring)
        m = FAST_MARGIN
        np.testing.assert_array_equal(got[m:-m, m:-m], ref[m:-m, m:-m])


def test_reference_real_256() -> None:
    for name in ("camera", "astronaut", "brick"):
        ppa = _run(real_image(name))
        corners = ppa.peek("R12")
        np.testing.assert_array_equal(corners, fast16_reference(ppa.peek("A")))
        assert 0.005 < corners.mean() < 0.05  # a sensible density at the default threshold


# ---------------------------------------------------------------- synthetic corners
SQUARE = (10, 12, 19, 21)  # rows 10..19, cols 12..21 (inclusive) of a 32 x 34 image


def _square(inside: float, outside: float) -> np.ndarray:
    img = np.full((32, 34), outside, np.float32)
    r0, c0, r1, c1 = SQUARE
    img[r0:r1 + 1, c0:c1 + 1] = inside
    return img


def _square_corners(arc: int) -> set[tuple[int, int]]:
    """At each corner of the square the corner PE itself has 11 consecutive outside samples;
    with arc <= 10 its two neighbours inside along the sides (10 outside samples) pass too."""
    r0, c0, r1, c1 = SQUARE
    out = {(r0, c0), (r0, c1), (r1, c0), (r1, c1)}
    if arc <= 10:
        out |= {(r0, c0 + 1), (r0 + 1, c0), (r0, c1 - 1), (r0 + 1, c1),
                (r1, c0 + 1), (r1 - 1, c0), (r1, c1 - 1), (r1 - 1, c1)}
    return out


@pytest.mark.parametrize("arc", [10, 11])
@pytest.mark.parametrize("fused", [True, False])
def test_bright_square_corners(arc: int, fused: bool) -> None:
    config = FastConfig(arc=arc)
    corners = _run(_square(200, 20), config, fused=fused).peek("R12")
    assert {tuple(map(int, rc)) for rc in np.argwhere(corners)} == _square_corners(arc)
    # the bright square's corner PEs pass the dark test (samples darker than the centre)
    np.testing.assert_array_equal(_corners(_square(200, 20), FastConfig(arc=arc, bright=False)), corners)
    assert not _corners(_square(200, 20), FastConfig(arc=arc, dark=False)).any()
    # a dark square on a bright background: the same PEs, through the bright test
    np.testing.assert_array_equal(_corners(_square(20, 200), FastConfig(arc=arc, dark=False)), corners)
    assert not _corners(_square(20, 200), FastConfig(arc=arc, bright=False)).any()


def test_no_corners_in_flat_images_or_on_straight_edges() -> None:
    assert not _corners(_image("flat")).any()
    img = np.full((40, 40), 30, np.float32)
    img[:, 20:] = 220  # a vertical step
    img[30:, :] = 220  # and a horizontal one
    corners = _corners(img)
    assert not corners[:, :15].any()  # away from the L's inner corner
    assert not corners[:25, :].any()
    # the only corners are at the inner corner of the L (row 30, col 19 region)
    assert corners.sum() > 0
    rows, cols = np.nonzero(corners)
    assert rows.min() >= 28 and cols.max() <= 21


def test_contrast_must_exceed_the_threshold() -> None:
    step = 10 * 255 / 127  # t = 10 LSB of the 0..127 capture in grey levels of 0..255
    assert not _corners(_square(20 + step - 0.5, 20)).any()
    assert {tuple(map(int, rc)) for rc in np.argwhere(_corners(_square(20 + step + 0.5, 20)))} == _square_corners(10)


# ---------------------------------------------------------------- symmetry, monotonicity
@pytest.mark.parametrize("k", [1, 2, 3])
def test_rotation_by_90_degrees(k: int) -> None:
    img = real_image("camera", (128, 128))
    corners = _corners(img)
    assert corners.any()
    np.testing.assert_array_equal(_corners(np.rot90(img, k).copy()), np.rot90(corners, k))


def test_mirror() -> None:
    img = real_image("astronaut", (96, 112))
    corners = _corners(img)
    np.testing.assert_array_equal(_corners(img[:, ::-1].copy()), corners[:, ::-1])
    np.testing.assert_array_equal(_corners(img[::-1].copy()), corners[::-1])


def test_ring_is_the_5x5_perimeter_in_one_pe_steps() -> None:
    assert len(set(RING_OFFSETS)) == 16
    assert all(max(abs(r), abs(c)) == 2 for r, c in RING_OFFSETS)
    for (r0, c0), (r1, c1) in zip(RING_OFFSETS, RING_OFFSETS[1:] + RING_OFFSETS[:1], strict=True):
        assert abs(r1 - r0) + abs(c1 - c0) == 1


def test_threshold_monotone() -> None:
    img = real_image("brick", (96, 96))
    previous = None
    for t in (0, 3, 6, 10, 20, 40, 127):
        corners = _corners(img, FastConfig(threshold=t))
        if previous is not None:
            assert not (corners & ~previous).any(), t
        previous = corners
    assert not previous.any()


def test_arc_monotone() -> None:
    img = real_image("camera", (80, 80))
    previous = None
    for arc in range(1, 12):
        corners = _corners(img, FastConfig(threshold=5, arc=arc))
        if previous is not None:
            assert not (corners & ~previous).any(), arc
        previous = corners


# ---------------------------------------------------------------- noise
@pytest.mark.parametrize("level", [1, 2, 3])
def test_noise_levels_seeded(level: int) -> None:
    img = real_image("camera", (64, 64))
    config = FastConfig(threshold=6)
    clean = _corners(img, config)
    a = _run(img, config, error=level, seed=5).peek("R12")
    b = _run(img, config, error=level, seed=5).peek("R12")
    c = _run(img, config, error=level, seed=6).peek("R12")
    np.testing.assert_array_equal(a, b)
    assert (a != clean).any()
    assert (a != c).any()
    assert (a == clean).mean() > 0.9  # noise perturbs, it does not scramble


# ---------------------------------------------------------------- registers and config
@pytest.mark.parametrize("fused", [True, False])
def test_untouched_registers(fused: bool) -> None:
    img = _image("camera", (24, 40))
    before = _chip(img, fused=fused)
    after = _run(img, fused=fused)
    for name in ("A", "D", "E", "F", "R0", "R11"):  # arc = 10 uses R1..R10 and R12
        np.testing.assert_array_equal(after.peek(name), before.peek(name), err_msg=name)
    assert after.peek("FLAG").all()


def test_custom_registers() -> None:
    img = _image("blocks", (20, 30))
    config = FastConfig(arc=4)
    default = _corners(img, config)
    for fused in (True, False):
        ppa = _chip(img, fused=fused)
        ppa.mov("E", "A")
        before = ppa.peek("R12")
        fast16(ppa, config, src="E", dst="R9", sample="F", diff="D", dregs=("R1", "R3", "R5", "R7"))
        np.testing.assert_array_equal(ppa.peek("R9"), default)
        np.testing.assert_array_equal(ppa.peek("R12"), before)


@pytest.mark.parametrize("kwargs", [
    {"dst": "R1"}, {"dst": "FLAG"}, {"dst": "R13"}, {"sample": "A"}, {"diff": "NEWS"},
    {"sample": "PIX"}, {"src": "NEWS"}, {"src": "Q"}, {"sample": "C"},
    {"dregs": ("R1", "R2")}, {"dregs": (*(f"R{i}" for i in range(1, 10)), "FLAG")},
])
def test_bad_registers(kwargs: dict) -> None:
    ppa = _chip(_image("random", (12, 12)))
    with pytest.raises(InputError):
        fast16(ppa, FastConfig(), **kwargs)


@pytest.mark.parametrize("kwargs", [
    {"threshold": -1}, {"threshold": 128}, {"threshold": 1.5}, {"threshold": True},
    {"arc": 0}, {"arc": 12}, {"arc": 16}, {"arc": 9.0}, {"bright": 1}, {"clear_border": "yes"},
    {"bright": False, "dark": False},
])
def test_bad_config(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        FastConfig(**kwargs)


def test_config_mapping_round_trip() -> None:
    config = cfg.from_mapping(FastConfig, {"threshold": 12, "arc": 9, "dark": False})
    assert config == FastConfig(threshold=12, arc=9, dark=False)
    with pytest.raises(ConfigError):
        cfg.from_mapping(FastConfig, {"treshold": 12})


# ---------------------------------------------------------------- OpenCV agreement
def test_opencv_agreement() -> None:
    res = opencv_fast_agreement(real_image("camera"), FastConfig())
    assert res["opencv_threshold"] == 20.0
    assert res["ours_count"] > 300 and res["opencv_count"] > res["ours_count"]
    assert 0.85 < res["ours_matched"] <= 1.0  # ours are nearly all near an OpenCV corner
    assert 0.6 < res["opencv_matched"] <= 1.0
    with pytest.raises(InputError):
        opencv_fast_agreement(np.zeros((4, 4, 3)), FastConfig())
    with pytest.raises(InputError):
        fast16_reference(np.zeros(5))


def _cumsum_reference(image: np.ndarray, config: FastConfig, boundary: float) -> np.ndarray:
    """The plain cumulative-sum window test that fast16_reference's lookup table replaced."""
    img = image.astype(np.float32)
    h, w = img.shape
    offsets = [(r, c) for r in range(-2, 3) for c in range(-2, 3) if max(abs(r), abs(c)) == 2]
    offsets.sort(key=lambda o: np.arctan2(o[1], -o[0]) % (2 * np.pi))
    padded = np.pad(img, 2, constant_values=np.float32(boundary))
    samples = np.stack([padded[2 + r:2 + r + h, 2 + c:2 + c + w] for r, c in offsets])
    t = np.float32(config.threshold)
    out = np.zeros((h, w), bool)
    for on, passed in ((config.bright, samples - img > t), (config.dark, img - samples > t)):
        if on:
            ring = np.concatenate([passed, passed[:config.arc - 1]]).astype(np.int32)
            csum = np.concatenate([np.zeros((1, h, w), np.int32), np.cumsum(ring, axis=0)])
            out |= ((csum[config.arc:config.arc + 16] - csum[:16]) == config.arc).any(axis=0)
    if config.clear_border:
        m = FAST_MARGIN
        out[:m], out[h - m:], out[:, :m], out[:, w - m:] = False, False, False, False
    return out


@pytest.mark.parametrize("arc", [1, 5, 9, 10, 11])
def test_fast16_reference_equals_the_cumsum_window_test(arc: int) -> None:
    rng = np.random.default_rng(arc)
    image = np.rint(rng.uniform(0, 127, (40, 57))).astype(np.float32)  # ties at the threshold
    image[10:20, 10:30] = 60.0
    for bright, dark, clear, boundary in ((True, True, True, 0.0), (True, False, False, 50.0),
                                          (False, True, False, 127.0)):
        config = FastConfig(threshold=int(rng.integers(0, 20)), arc=arc, bright=bright, dark=dark,
                            clear_border=clear)
        got = fast16_reference(image, config, boundary=boundary)
        np.testing.assert_array_equal(got, _cumsum_reference(image, config, boundary))


@pytest.mark.parametrize("shape", [(1, 256, 256), (3, 37, 70), (2, 9, 130), (1, 5, 1), (2, 6, 8),
                                   (1, 7, 65)])
@pytest.mark.parametrize("polarities", [("bright", "dark"), ("bright",), ("dark",)])
def test_packed_ring_tests_equal_plain_numpy(shape: tuple[int, int, int],
                                             polarities: tuple[str, ...]) -> None:
    """The compiled ring tests with packed words written directly (issue 20) equal the plain
    numpy planes d = fl(sample - centre) > t / < -t packed by bits.pack, on odd and narrow
    widths, ties at +-t and a non-zero boundary, call after call (reused buffers)."""
    from focalnav.ppa import bits
    from focalnav.ppa.kernels.fast import RING_OFFSETS, _passed_words

    rng = np.random.default_rng(sum(shape))
    for bnd, t in ((0.0, 10.0), (-3.0, 0.0), (20.0, 5.0)):
        a = np.round(rng.uniform(0, 40, shape)).astype(np.float32)
        a[..., ::3, :] += np.float32(0.5)
        got = _passed_words(a, np.float32(bnd), np.float32(t), polarities)
        nb, h, w = shape
        pad = np.full((nb, h + 4, w + 4), np.float32(bnd), np.float32)
        pad[:, 2:h + 2, 2:w + 2] = a
        diffs = [pad[:, 2 + dr:2 + dr + h, 2 + dc:2 + dc + w] - a for dr, dc in RING_OFFSETS]
        diffs.append(np.float32(bnd) - a)
        d = np.stack(diffs)  # (17, B, H, W)
        for pol in polarities:
            plane = d > np.float32(t) if pol == "bright" else d < -np.float32(t)
            assert (plane.sum() > 0) and (~plane).sum() > 0
            np.testing.assert_array_equal(got[pol], bits.pack(plane), err_msg=f"{pol} {bnd} {t}")
