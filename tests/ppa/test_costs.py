"""Instruction counts and chip-time estimates."""

from __future__ import annotations

import numpy as np
import pytest

from focalnav.ppa import PPA, ChipConfig, CostModel
from focalnav.ppa.costs import INSTRUCTION_NAMES, CostCounter, InstructionCounts

# macro -> counts of its micro-operations (the table of focalnav.ppa.chip's docstring)
MACROS = {
    "neg": (lambda p: p.neg("A", "B"), {"bus": 1}),
    "mov": (lambda p: p.mov("A", "B"), {"bus": 2}),
    "add": (lambda p: p.add("A", "B", "C"), {"bus": 2}),
    "sub": (lambda p: p.sub("A", "B", "C"), {"bus": 2}),
    "abs": (lambda p: p.abs("A", "B"), {"bus": 3, "where": 1, "all": 1}),
    "div2": (lambda p: p.div2("A", "B"), {"bus": 2}),
    "movx": (lambda p: p.movx("A", "B", "west"), {"bus": 2}),
    "load": (lambda p: p.load("A", 5), {"bus": 2}),
    "bus3": (lambda p: p.bus("A", "B", "C", "D"), {"bus": 1}),
    "bus2": (lambda p: p.bus2("A", "D", "B"), {"bus": 1}),
    "set_in": (lambda p: p.set_in(3), {}),
    "blur0": (lambda p: p.blur("A", "B", 0), {"bus": 2}),
    "blur3": (lambda p: p.blur("A", "B", 3), {"blur": 3}),
    "where": (lambda p: p.where("B"), {"where": 1}),
    "all": (lambda p: p.all(), {"all": 1}),
    "binarise": (lambda p: p.binarise("R1", "B"), {"where": 1, "digital": 1, "all": 1}),
    "OR": (lambda p: p.OR("R1", "R2", "R3", "R4"), {"digital": 1}),
    "NOT": (lambda p: p.NOT("R1", "R2"), {"digital": 1}),
    "MUX": (lambda p: p.MUX("R1", "R2", "R3", "R4"), {"digital": 1}),
    "dnews": (lambda p: p.dnews("R1", "R2", ("north", "east")), {"dnews": 1}),
    "set": (lambda p: p.set("R1", True), {"set": 1}),
    "load_rect": (lambda p: p.load_rect("R1", 0, 0, 1, 1), {"set": 1}),
    "flood": (lambda p: p.flood("R1", "R2", "R3"), {"flood": 1}),
    "global_or": (lambda p: p.global_or("R1"), {"global_or": 1}),
    "global_count": (lambda p: p.global_count("R1"), {"global_count": 1}),
    "global_sum": (lambda p: p.global_sum("A"), {"global_sum": 1}),
    "bbox": (lambda p: p.bounding_box("R2"), {"global_or": 4 * 6}),  # log2(64) steps
    "read": (lambda p: p.read("A"), {"readout_frame": 1}),
    "capture": (lambda p: p.capture(np.zeros((40, 64))), {"capture": 1}),
}


def _fresh(fused: bool, masked: bool) -> PPA:
    rng = np.random.default_rng(0)
    ppa = PPA(ChipConfig(40, 64), fused=fused)
    for r in "ABCD":
        ppa.load_analog(r, rng.normal(0, 30, (40, 64)))
    for r in ("R2", "R3", "R4"):
        ppa.load_digital(r, rng.random((40, 64)) < 0.5)
    if masked:
        ppa.load_digital("FLAG", rng.random((40, 64)) < 0.5)
    return ppa


@pytest.mark.parametrize("masked", [False, True])
@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("macro", list(MACROS))
def test_counts_per_macro(macro: str, fused: bool, masked: bool) -> None:
    program, expected = MACROS[macro]
    ppa = _fresh(fused, masked)
    before = ppa.counts()
    assert before.total == 0
    program(ppa)
    counts = ppa.counts()
    assert {k: v for k, v in counts.by_name.items() if v} == expected
    assert counts.total == sum(expected.values())


def test_events_count_per_event() -> None:
    ppa = PPA(ChipConfig(8, 8))
    p = np.zeros((8, 8), bool)
    p[1, 2] = p[5, 5] = p[7, 0] = True
    ppa.load_digital("R1", p)
    ppa.events("R1", limit=2)
    assert ppa.counts().by_name == {"event": 2, "global_or": 1}


def test_chip_time_is_cycles_over_clock_plus_readouts() -> None:
    model = CostModel(clock_hz=5e6, flood_cycles=7, global_count_s=3e-6, readout_frame_s=1e-3,
                      capture_s=2e-5, event_s=1e-7, global_or_s=5e-7, global_sum_s=4e-6)
    ppa = PPA(ChipConfig(16, 16), cost=model)
    ppa.capture(np.full((16, 16), 0.5))
    ppa.mov("A", "PIX")                      # 2 buses
    ppa.abs("B", "A")                        # 3 buses, where, all
    ppa.blur("C", "B", 2)                    # 2 blurs
    ppa.binarise("R1", "A")                  # where, digital, all
    ppa.flood("R2", "R1", "R1")              # 1 flood = 7 cycles
    ppa.global_count("R2")
    ppa.global_sum("A")
    ppa.global_or("R1")
    ppa.events("R1", limit=3)                # 3 events + 1 global_or
    ppa.read("A")
    c = ppa.counts()
    assert c.by_name == {"capture": 1, "bus": 5, "where": 2, "all": 2, "blur": 2, "digital": 1,
                         "flood": 1, "global_count": 1, "global_sum": 1, "global_or": 2,
                         "event": 3, "readout_frame": 1}
    assert c.by_kind == {"capture": 1, "analog": 7, "flag": 4, "digital": 1, "flood": 1,
                         "global": 4, "readout": 4}
    cycles = 1 + 7 + 4 + 1 + 7 + 4  # events and frame read-outs take 0 cycles
    assert c.cycles == cycles
    extra = 2e-5 + 3e-6 + 4e-6 + 2 * 5e-7 + 3 * 1e-7 + 1e-3
    assert c.chip_time_s == pytest.approx(cycles / 5e6 + extra, rel=1e-12)
    assert c.total == sum(c.by_name.values()) == 22


def test_default_cost_model_values() -> None:
    m = CostModel()
    assert m.clock_hz == 10e6
    assert m.op_cost("bus").kind == "analog" and m.op_cost("bus").cycles == 1
    assert m.op_cost("flood").cycles == m.flood_cycles == 20
    assert m.op_cost("readout_frame").cycles == 0
    assert set(INSTRUCTION_NAMES) >= {"bus", "blur", "where", "all", "digital", "dnews", "set",
                                      "flood", "global_or", "global_count", "global_sum", "event",
                                      "readout_frame", "capture"}
    ppa = PPA(ChipConfig(4, 4))
    for _ in range(10):
        ppa.bus("A", "B")
    assert ppa.counts().chip_time_s == pytest.approx(10 / 10e6)


def test_counter_since_and_reset() -> None:
    counter = CostCounter()
    counter.add("bus", 3)
    counter.add("flood")
    before = counter.snapshot()
    counter.add("bus", 2)
    counter.add("readout_frame")
    diff = counter.since(before)
    assert diff.by_name == {"bus": 2, "readout_frame": 1}
    assert diff.cycles == 2
    assert diff.chip_time_s == pytest.approx(2 / 10e6 + 2.5e-3)
    assert counter.since(counter.snapshot()) == InstructionCounts()
    with pytest.raises(KeyError, match="nonsense"):
        counter.add("nonsense")
    counter.reset()
    assert counter.snapshot().total == 0


def test_ppa_counter_since() -> None:
    ppa = PPA(ChipConfig(8, 8))
    ppa.mov("A", "B")
    mark = ppa.counts()
    ppa.abs("C", "A")
    assert ppa.counter.since(mark).by_name == {"bus": 3, "where": 1, "all": 1}


def test_to_dict_keys() -> None:
    ppa = PPA(ChipConfig(8, 8))
    ppa.add("A", "B", "C")
    ppa.OR("R1", "R2", "R3")
    ppa.global_or("R1")
    d = ppa.counts().to_dict()
    assert d == {"analog": 2, "digital": 1, "global": 1, "op:bus": 2, "op:digital": 1,
                 "op:global_or": 1, "total": 4, "cycles": 4}
    assert list(d)[-2:] == ["total", "cycles"]
    assert InstructionCounts().to_dict() == {"total": 0, "cycles": 0}


def test_since_equals_a_fresh_counter_of_the_difference() -> None:
    """since() (computed in place, issue 20) equals the snapshot of a new counter holding the
    difference, for random instruction mixes, including after a reset."""
    rng = np.random.default_rng(5)
    names = list(INSTRUCTION_NAMES)
    model = CostModel(clock_hz=7e6, global_sum_s=3e-6)
    for case in range(20):
        counter = CostCounter(model)
        first = {n: int(rng.integers(0, 5)) for n in rng.choice(names, 4)}
        for n, k in first.items():
            counter.add(n, k)
        before = counter.snapshot()
        if case % 5 == 4:
            counter.reset()
        later = {n: int(rng.integers(1, 5)) for n in rng.choice(names, 3)}
        for n, k in later.items():
            counter.add(n, k)
        expected = CostCounter(model)
        totals = {n: counter.counts.get(n, 0) - before.by_name.get(n, 0)
                  for n in set(counter.counts) | set(before.by_name)}
        expected.counts.update({n: v for n, v in totals.items() if v})
        got = counter.since(before)
        assert got == expected.snapshot()
        assert got.chip_time_s == pytest.approx(
            sum(v * (model.op_cost(n).cycles / model.clock_hz + model.op_cost(n).extra_s)
                for n, v in totals.items()), rel=1e-12)
