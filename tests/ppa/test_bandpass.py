"""Spatial band-pass (uniform areas, Fig. 4 of the proximity paper): fused vs program, vs the
scipy reference of the same filter, vs a true Gaussian DoG (fill-rate tolerance), semantics,
registers kept, config errors."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core import config as cfg
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa import PPA, ChipConfig
from focalnav.ppa.kernels.bandpass import (
    BandpassConfig,
    gaussian_sigma,
    uniform_areas,
    uniform_areas_gaussian,
    uniform_areas_reference,
    uniform_fill_rates,
)
from focalnav.ppa.kernels.erosion import grid_windows

from .conftest import real_image, synthetic_image

SHAPE = (48, 100)
CONFIGS = {
    "default": BandpassConfig(),
    "weak1": BandpassConfig(strong_blur=2, weak_blur=1, threshold=1),
    "no-morph": BandpassConfig(opening_steps=0, smoothing=0),
    "heavy": BandpassConfig(threshold=6, opening_steps=3, smoothing=2),
    "open-only": BandpassConfig(opening_steps=1, smoothing=0, threshold=0),
}


def _image(kind: str, shape=SHAPE, seed: int = 0) -> np.ndarray:
    return synthetic_image(kind, shape, seed)


KINDS = ("random", "blocks", "flat", "half", "camera", "brick", "grass", "gravel")


def _chip(fused: bool, images: np.ndarray, batch=None, shape=SHAPE, **kw) -> PPA:
    ppa = PPA(ChipConfig(*shape), batch=batch, fused=fused, **kw)
    ppa.capture(images / np.float32(255))
    ppa.mov("A", "PIX")
    ppa.load_digital("R0", np.eye(*shape, dtype=bool) if batch is None else np.stack([np.eye(*shape, dtype=bool)] * batch))
    ppa.load_digital("R12", ppa.peek("R0"))
    ppa.load_analog("D", images / 3)
    return ppa


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("kind", KINDS)
def test_fused_equals_program_and_reference(kind: str, name: str) -> None:
    config = CONFIGS[name]
    img = _image(kind)
    chips = [_chip(f, img) for f in (True, False)]
    for ppa in chips:
        ppa.counter.reset()
        uniform_areas(ppa, config)
    fast, slow = chips
    for reg in ("A", "B", "C", "D", "R0", "R10", "R11", "R12", "FLAG"):
        np.testing.assert_array_equal(fast.peek(reg), slow.peek(reg), err_msg=reg)
    assert fast.counts() == slow.counts()
    assert fast.flag_all
    uniform = fast.peek("R10")
    a = fast.peek("A")
    # independent scipy reference: at most a handful of PEs differ by float rounding at the
    # threshold (blur sums in another order), amplified by the morphology at most 4x
    assert np.count_nonzero(uniform != uniform_areas_reference(a, config)) <= 8
    # integer-valued images blur exactly in float32 in both: identical
    ppa = PPA(ChipConfig(*SHAPE))
    ppa.load_analog("A", np.rint(a))
    uniform_areas(ppa, config)
    np.testing.assert_array_equal(ppa.peek("R10"), uniform_areas_reference(np.rint(a), config))
    counts = fast.counts().by_name
    assert counts["blur"] == config.strong_blur + config.weak_blur
    steps = 2 * (config.opening_steps + config.smoothing)
    assert counts.get("dnews", 0) == steps
    assert counts["bus"] == 7 and counts["where"] == 2 and counts["all"] == 2


@pytest.mark.parametrize("fused", [True, False])
def test_batch_matches_single(fused: bool) -> None:
    imgs = np.stack([_image("camera"), _image("half", seed=2)])
    ppa = _chip(fused, imgs, batch=2)
    uniform_areas(ppa)
    out = ppa.peek("R10")
    for b in range(2):
        single = _chip(fused, imgs[b])
        uniform_areas(single)
        np.testing.assert_array_equal(out[b], single.peek("R10"))
    other = _chip(not fused, imgs, batch=2)
    uniform_areas(other)
    for reg in ("B", "C", "R10", "R11"):
        np.testing.assert_array_equal(out if reg == "R10" else ppa.peek(reg), other.peek(reg), err_msg=reg)
    assert ppa.counts() == other.counts()


def test_registers_kept_and_temporaries() -> None:
    img = _image("camera")
    for fused in (True, False):
        ppa = _chip(fused, img)
        keep = {r: ppa.peek(r) for r in ("A", "D", "E", "F", "R0", "R12", "R1")}
        uniform_areas(ppa, src="A", dst="R3", tmp=("E", "F"), dtmp="R4")
        for r, v in keep.items():
            if r not in ("E", "F"):
                np.testing.assert_array_equal(ppa.peek(r), v, err_msg=r)
        np.testing.assert_array_equal(ppa.peek("F"), keep["F"])  # weak blur 0: C-role unused
        np.testing.assert_array_equal(ppa.peek("R3"), uniform_areas_reference(ppa.peek("A")))


def test_semantics() -> None:
    """Flat image: all uniform; noise: nothing uniform; half-half: the flat half (minus the
    filter's reach into the noise) is flagged."""
    wins = grid_windows(*SHAPE, 1, 2)
    out = {}
    for kind in ("flat", "random", "half"):
        ppa = _chip(True, _image(kind))
        uniform_areas(ppa)
        out[kind] = uniform_fill_rates(ppa, wins)
    np.testing.assert_array_equal(out["flat"], [1.0, 1.0])
    assert out["random"].max() < 0.02
    left, right = out["half"]
    assert left > 0.85 and right < 0.02


def test_gaussian_dog_agrees_on_fill_rates() -> None:
    """The chip blur is 'similar enough' to a Gaussian: the fill rates of the 2 x 5 receptive
    fields agree with a scipy Gaussian DoG (sigma = sqrt(3 / 2) PE, the variance of three
    [1, 2, 1] / 4 blurs) within 0.03 per field and 0.01 on average, at 256 x 256."""
    assert gaussian_sigma(3) == pytest.approx(np.sqrt(1.5))
    wins = grid_windows(256, 256, 2, 5)
    for name in ("camera", "brick", "grass", "astronaut", "coffee", "rocket"):
        ppa = _chip(True, real_image(name), shape=(256, 256))
        uniform_areas(ppa)
        rates = uniform_fill_rates(ppa, wins)
        g = uniform_areas_gaussian(ppa.peek("A"))
        g_rates = np.array([g[r0:r1 + 1, c0:c1 + 1].mean() for r0, c0, r1, c1 in wins])
        diff = np.abs(rates - g_rates)
        assert diff.max() <= 0.03 and diff.mean() <= 0.01, (name, diff)


@pytest.mark.parametrize("name", ["camera", "astronaut", "brick"])
def test_noise_levels_keep_fill_rates(name: str) -> None:
    """With the default threshold, level-3 chip errors move fill rates by < 0.08 (HDR capture
    as in the pipeline); textures stay feature-rich."""
    shape = (96, 128)
    wins = grid_windows(*shape, 2, 5)
    rates = []
    for level in (0, 3):
        ppa = PPA(ChipConfig(*shape), error=level, rng=7)
        ppa.capture_hdr("A", real_image(name, shape) / np.float32(255))
        uniform_areas(ppa)
        rates.append(uniform_fill_rates(ppa, wins))
    assert np.abs(rates[0] - rates[1]).max() < 0.08
    ppa = PPA(ChipConfig(*shape))
    ppa.capture_hdr("A", real_image("grass", shape) / np.float32(255))
    uniform_areas(ppa)
    assert uniform_fill_rates(ppa, wins).max() < 0.05


def test_chip_time_default() -> None:
    ppa = _chip(True, _image("camera"), shape=SHAPE)
    ppa.counter.reset()
    uniform_areas(ppa)
    c = ppa.counts()
    # 3 blurs, 7 buses, 2 where/all pairs, 2 digital; opening 2 + closing 1: 3 erosions (NOT,
    # dnews, AND_NOT) and 3 dilations (dnews, OR)
    assert c.by_name == {"blur": 3, "bus": 7, "where": 2, "all": 2, "digital": 2 + 3 * 2 + 3, "dnews": 6}
    assert c.chip_time_s < 46e-6  # Table I: 46 us for the band-pass stage


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="weak_blur"):
        BandpassConfig(strong_blur=2, weak_blur=2)
    with pytest.raises(ConfigError, match="strong_blur"):
        BandpassConfig(strong_blur=0)
    with pytest.raises(ConfigError, match="threshold"):
        BandpassConfig(threshold=-1)
    with pytest.raises(ConfigError, match="opening_steps"):
        cfg.from_mapping(BandpassConfig, {"opening_steps": -2})
    with pytest.raises(ConfigError, match="unknown config key"):
        cfg.from_mapping(BandpassConfig, {"sigma": 1})
    assert cfg.from_mapping(BandpassConfig, cfg.to_mapping(BandpassConfig())) == BandpassConfig()


@pytest.mark.parametrize("fused", [True, False])
def test_bad_registers(fused: bool) -> None:
    ppa = _chip(fused, _image("camera"))
    with pytest.raises(InputError, match="temporaries"):
        uniform_areas(ppa, tmp=("A", "C"))
    with pytest.raises(InputError, match="temporaries"):
        uniform_areas(ppa, tmp=("B", "B"))
    with pytest.raises(InputError, match="distinct"):
        uniform_areas(ppa, dst="R10", dtmp="R10")
    with pytest.raises(InputError, match="R0-R12"):
        uniform_areas(ppa, dst="FLAG")
    with pytest.raises(InputError, match="2-D"):
        uniform_areas_reference(np.zeros((2, 3, 4)))
