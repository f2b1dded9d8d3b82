"""Yaw/pitch egomotion by exhaustive SAD search with GlobalSum: known shifts of real textures
(exact at level 0, within 1 PE at level 3), the sign convention, ties, fused vs program
(shift, registers, counts), the numpy reference, chip time, config and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.core import config as cfg
from focalnav.core.errors import ConfigError, InputError
from focalnav.ppa import PPA, ChipConfig
from focalnav.ppa.kernels import egomotion as ego_mod
from focalnav.ppa.kernels.egomotion import EgomotionConfig, egomotion, egomotion_reference

from .conftest import real_image

SHAPE = (64, 96)
TEXTURES = ("brick", "grass", "gravel", "camera")


def _pair(name: str, dx: int, dy: int, shape=SHAPE, seed: int = 0):
    """(current, previous) grey 0..255 crops of a real texture with
    current(r, c) = previous(r - dy, c - dx) exactly (both cut from one larger crop)."""
    h, w = shape
    pad = 12
    if name == "random":
        big = np.random.default_rng(seed).uniform(0, 255, (h + 2 * pad, w + 2 * pad)).astype(np.float32)
    else:
        big = real_image(name, (h + 2 * pad, w + 2 * pad), crop=True)
    prev = big[pad:pad + h, pad:pad + w]
    cur = big[pad - dy:pad - dy + h, pad - dx:pad - dx + w]
    return np.ascontiguousarray(cur), np.ascontiguousarray(prev)


def _chip(cur, prev, *, fused=True, batch=None, shape=SHAPE, **kw) -> PPA:
    ppa = PPA(ChipConfig(*shape), batch=batch, fused=fused, **kw)
    ppa.capture(prev / np.float32(255))
    ppa.mov("D", "PIX")
    ppa.capture(cur / np.float32(255))
    ppa.mov("A", "PIX")
    return ppa


SHIFTS = [(0, 0), (3, 0), (-4, 1), (1, -2), (4, 2), (-2, -1)]


@pytest.mark.parametrize("name", TEXTURES)
def test_recovers_known_shifts_level0(name: str) -> None:
    for dx, dy in SHIFTS:
        cur, prev = _pair(name, dx, dy)
        ppa = _chip(cur, prev)
        assert egomotion(ppa).tolist() == [dx, dy]
        assert egomotion_reference(ppa.peek("A"), ppa.peek("D")).tolist() == [dx, dy]
    # the program agrees (one shift per texture keeps the test fast)
    cur, prev = _pair(name, -3, 2)
    assert egomotion(_chip(cur, prev, fused=False)).tolist() == [-3, 2]


@pytest.mark.parametrize("name", TEXTURES)
def test_recovers_shifts_within_one_pe_level3(name: str) -> None:
    shifts = [(2, 1), (-4, -2)]
    cur = np.stack([_pair(name, dx, dy)[0] for dx, dy in shifts])
    prev = np.stack([_pair(name, dx, dy)[1] for dx, dy in shifts])
    ppa = _chip(cur, prev, batch=2, error=3, rng=11)
    out = egomotion(ppa)
    assert np.abs(out - np.array(shifts)).max() <= 1, out


def test_sign_convention() -> None:
    """Content moving east (to larger columns) and south gives dx > 0, dy > 0."""
    prev = np.zeros(SHAPE, np.float32)
    prev[20:30, 30:45] = 200
    cur = np.zeros(SHAPE, np.float32)
    cur[22:32, 33:48] = 200  # moved 3 columns east, 2 rows south
    for fused in (True, False):
        ppa = _chip(cur, prev, fused=fused)
        assert egomotion(ppa).tolist() == [3, 2]
        ppa = _chip(prev, cur, fused=fused)
        assert egomotion(ppa).tolist() == [-3, -2]


def _load(ppa: PPA, cur, prev) -> None:
    ppa.load_analog("A", cur)
    ppa.load_analog("D", prev)


@pytest.mark.parametrize("fused", [True, False])
def test_ties(fused: bool) -> None:
    h, w = SHAPE
    r, c = np.mgrid[:h, :w]
    cases = {
        # flat frames: every candidate ties, the zero shift wins
        "flat": (np.full(SHAPE, 50.0), np.full(SHAPE, 50.0), [0, 0]),
        # stripes of period 2 moved by one column: dx = +-1, +-3 tie; +1 is first in search order
        "stripes": ((c % 2) * 40.0 + 10, ((c + 1) % 2) * 40.0 + 10, [1, 0]),
        # period-3 stripes moved by -1 column match dx = -1, 2, -4: the smallest |shift| wins
        "stripes3": ((c % 3) * 30.0, ((c - 1) % 3) * 30.0, [-1, 0]),
        # a checkerboard moved by one: (+-1, 0) and (0, +-1) tie, |dy| smallest wins, then +1
        "checker": (((r + c) % 2) * 60.0, ((r + c + 1) % 2) * 60.0, [1, 0]),
        # rows of period 2 moved by one row: only dy = +-1 (and +-3) tie; dy = +1 comes first
        "rows": ((r % 2) * 60.0, ((r + 1) % 2) * 60.0, [0, 1]),
    }
    for name, (cur, prev, want) in cases.items():
        ppa = PPA(ChipConfig(*SHAPE), fused=fused)
        _load(ppa, cur, prev)
        assert egomotion(ppa).tolist() == want, name
        assert egomotion_reference(cur, prev).tolist() == want, name


def _run_both(cur, prev, config, batch=None, tmp=("B", "E", "F")):
    out = []
    for fused in (True, False):
        ppa = _chip(cur, prev, fused=fused, batch=batch)
        ppa.load_analog("C", np.ones(ppa.shape))
        ppa.load_digital("R0", np.ones(ppa.shape, bool))
        ppa.load_digital("R12", np.eye(*SHAPE, dtype=bool) if batch is None else np.ones(ppa.shape, bool))
        keep = {r: ppa.peek(r) for r in ("A", "C", "D", "R0", "R12")}
        ppa.counter.reset()
        shift = egomotion(ppa, config, tmp=tmp)
        for r, v in keep.items():
            np.testing.assert_array_equal(ppa.peek(r), v, err_msg=f"{r} changed")
        out.append((shift, ppa))
    (s_f, fast), (s_s, slow) = out
    np.testing.assert_array_equal(s_f, s_s)
    for r in (*tmp, "R11", "FLAG"):
        np.testing.assert_array_equal(fast.peek(r), slow.peek(r), err_msg=r)
    assert fast.counts() == slow.counts()
    assert fast.flag_all and slow.flag_all
    return s_f, fast


CONFIGS = {
    "default": EgomotionConfig(),
    "x-only": EgomotionConfig(max_shift_x=3, max_shift_y=0, margin=3),
    "y-only": EgomotionConfig(max_shift_x=0, max_shift_y=3, margin=5),
    "none": EgomotionConfig(max_shift_x=0, max_shift_y=0, margin=0),
    "wide": EgomotionConfig(max_shift_x=6, max_shift_y=1, margin=6),
}


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("kind", ["random", "camera", "gravel", "random-unrelated"])
def test_fused_equals_program(kind: str, name: str) -> None:
    config = CONFIGS[name]
    if kind == "random-unrelated":  # no true shift: SADs close together, the exact stage decides
        cur, _ = _pair("random", 0, 0, seed=1)
        _, prev = _pair("random", 0, 0, seed=2)
    else:
        cur, prev = _pair(kind.split("-")[0], 2, -1)
    shift, ppa = _run_both(cur, prev, config)
    assert shift.dtype == np.int64 and shift.shape == (2,)
    np.testing.assert_array_equal(shift, egomotion_reference(ppa.peek("A"), ppa.peek("D"), config))
    n = (2 * config.max_shift_x + 1) * (2 * config.max_shift_y + 1)
    assert ppa.counts().by_name["global_sum"] == n
    if config.max_shift_y == 0:
        np.testing.assert_array_equal(ppa.peek("E"), 0)  # untouched
    if kind != "random-unrelated" and config.max_shift_x >= 2 and config.max_shift_y >= 1:
        assert shift.tolist() == [2, -1]


def test_fused_equals_program_batch_and_other_temporaries() -> None:
    pairs = [_pair("brick", 4, 2), _pair("random", -1, 0, seed=4)]
    cur = np.stack([p[0] for p in pairs])
    prev = np.stack([p[1] for p in pairs])
    shift, _ = _run_both(cur, prev, EgomotionConfig(), batch=2, tmp=("F", "B", "E"))
    assert shift.shape == (2, 2) and shift.tolist() == [[4, 2], [-1, 0]]


def test_fused_with_analog_boundary_and_clipping() -> None:
    """Large differences (|d| > 127: the global sum clips) and a non-zero edge value."""
    rng = np.random.default_rng(5)
    cur = rng.uniform(-128, 127, SHAPE)
    prev = np.roll(cur, (-1, -2), axis=(0, 1))  # cur(r, c) = prev(r - 1, c - 2)
    res = []
    for fused in (True, False):
        ppa = PPA(ChipConfig(*SHAPE, analog_boundary=30.0), fused=fused)
        ppa.load_analog("A", cur)
        ppa.load_analog("D", prev)
        res.append((egomotion(ppa), ppa.peek("B"), ppa.peek("E"), ppa.peek("F"), ppa.counts()))
    assert res[0][0].tolist() == [2, 1]
    for a, b in zip(res[0], res[1], strict=True):
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b


@pytest.mark.parametrize("batch", [None, 2])
def test_chip_sad_is_the_global_sum(batch) -> None:
    """The fused path's exact stage reproduces PPA.global_sum bit for bit."""
    cur, prev = _pair("camera", 1, 1)
    ppa = _chip(cur, prev, batch=batch) if batch is None else _chip(np.stack([cur, prev]), np.stack([prev, cur]), batch=2)
    config = EgomotionConfig()
    region = ego_mod._region(config, *SHAPE)
    ppa.load_rect("R3", *region)
    for dx, dy in [(0, 0), (2, -1), (-4, 2)]:
        ppa.load_analog("E", np.roll(ppa.peek("D"), (dy, dx), axis=(-2, -1)))
        ppa.sub("B", "A", "E")
        ppa.abs("B", "B")
        want = np.atleast_1d(ppa.global_sum("B", mask="R3"))
        cur_p, prev_p = ppa.plane("A"), ppa.plane("D")
        got = [ego_mod._chip_sad(cur_p[k], prev_p[k], region, dx, dy) for k in range(len(want))]
        assert got == want.tolist()


def test_chip_time_default() -> None:
    cur, prev = _pair("camera", 0, 0, shape=(256, 256))
    ppa = _chip(cur, prev, shape=(256, 256))
    ppa.counter.reset()
    egomotion(ppa)
    c = ppa.counts()
    # 4 + 5 * 8 movx, 45 candidates of 5 buses + where + all + global sum, one rectangle load
    assert c.by_name == {"set": 1, "bus": 2 * 44 + 5 * 45, "where": 45, "all": 45, "global_sum": 45}
    assert 0.6e-3 < c.chip_time_s < 0.702e-3  # Table I: 702 us


def test_config_and_input_errors() -> None:
    with pytest.raises(ConfigError, match="margin"):
        EgomotionConfig(max_shift_x=5, margin=4)
    with pytest.raises(ConfigError, match="max_shift_y"):
        EgomotionConfig(max_shift_y=-1)
    with pytest.raises(ConfigError, match="unknown config key"):
        cfg.from_mapping(EgomotionConfig, {"max_shift": 3})
    assert cfg.from_mapping(EgomotionConfig, {"max_shift_x": "3"}).max_shift_x == 3
    ppa = PPA(ChipConfig(16, 40))
    with pytest.raises(InputError, match="no evaluation region"):
        egomotion(ppa)
    ppa = PPA(ChipConfig(*SHAPE))
    with pytest.raises(InputError, match="temporaries"):
        egomotion(ppa, tmp=("B", "B", "F"))
    with pytest.raises(InputError, match="temporaries"):
        egomotion(ppa, tmp=("A", "E", "F"))
    with pytest.raises(InputError, match="temporaries"):
        egomotion(ppa, tmp=("NEWS", "E", "F"))
    with pytest.raises(InputError, match="mask"):
        egomotion(ppa, mask="FLAG")
    with pytest.raises(InputError, match="one shape"):
        egomotion_reference(np.zeros(SHAPE), np.zeros((64, 95)))
    assert ppa.counts().total == 0


def test_reference_sad_table() -> None:
    cur, prev = _pair("gravel", -2, 1)
    shift, sad = egomotion_reference(cur, prev, EgomotionConfig(), return_sad=True)
    assert shift.tolist() == [-2, 1] and sad.shape == (5, 9)
    assert sad[1 + 2, -2 + 4] == 0 and (np.delete(sad.ravel(), (1 + 2) * 9 + 2) > 0).all()
