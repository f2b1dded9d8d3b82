"""Instruction counting and chip-time estimation.

Every instruction the simulated controller issues is counted by name. Each name has a kind
(``analog``: a bus micro-operation or blur; ``flag``: where/all; ``digital``: one binary-register
operation; ``flood``: an asynchronous propagation; ``global``: a read-out reduction; ``capture``;
``readout``) and a cost in clock cycles plus, for read-outs, a fixed duration. Macros such as
``mov`` or ``abs`` count the micro-operations they are made of, so the chip-time estimate is the
same whether a kernel ran instruction by instruction or as fused array code.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache

from focalnav.core.config import param, validate


@dataclass(frozen=True)
class OpCost:
    """Cost of one instruction: its kind, controller cycles and a fixed extra duration (s)."""

    kind: str
    cycles: int = 1
    extra_s: float = 0.0


@dataclass(frozen=True)
class CostModel:
    """Timing assumptions for the chip-time estimate (SCAMP-5: ~10 MHz instruction clock)."""

    clock_hz: float = param(10e6, "controller instruction clock (Hz)", gt=0)
    analog_cycles: int = param(1, "cycles of one bus micro-operation or blur (assumption)", ge=1)
    flag_cycles: int = param(1, "cycles of where/all (assumption)", ge=1)
    digital_cycles: int = param(1, "cycles of one digital instruction (assumption)", ge=1)
    flood_cycles: int = param(20, "cycles of one asynchronous flood (REFERENCE: < 20 clocks)", ge=1)
    global_or_s: float = param(0.2e-6, "time of a global OR read-out (s; assumption)", ge=0)
    global_count_s: float = param(14e-6, "time of a global count (s; SDK global_sum_16 figure)", ge=0)
    global_sum_s: float = param(14e-6, "time of a global sum (s; SDK global_sum_16 figure)", ge=0)
    event_s: float = param(0.16e-6, "read-out time per event (2 bytes; assumption)", ge=0)
    readout_frame_s: float = param(2.5e-3, "time to read out a whole 8-bit frame (s; assumption)", ge=0)
    capture_s: float = param(10e-6, "time of one capture, exposure excluded (s; assumption)", ge=0)

    def __post_init__(self) -> None:
        validate(self)

    def op_cost(self, name: str) -> OpCost:
        return _op_costs(self)[name]


@lru_cache(maxsize=64)
def _op_costs(model: CostModel) -> dict[str, OpCost]:
    """Cost of each instruction name under ``model`` (cached: a frozen model's table never
    changes; callers must not mutate the dict)."""
    analog = OpCost("analog", model.analog_cycles)
    digital = OpCost("digital", model.digital_cycles)
    flag = OpCost("flag", model.flag_cycles)
    return {
        "bus": analog, "blur": analog,
        "where": flag, "all": flag,
        "digital": digital, "dnews": digital, "set": digital,
        "flood": OpCost("flood", model.flood_cycles),
        "global_or": OpCost("global", 1, model.global_or_s),
        "global_count": OpCost("global", 1, model.global_count_s),
        "global_sum": OpCost("global", 1, model.global_sum_s),
        "event": OpCost("readout", 0, model.event_s),
        "readout_frame": OpCost("readout", 0, model.readout_frame_s),
        "capture": OpCost("capture", 1, model.capture_s),
        # an idle controller cycle (the SDK's nop(), and its rpix() pixel resets)
        "nop": OpCost("control", 1),
    }


INSTRUCTION_NAMES = tuple(_op_costs(CostModel()))


@dataclass(frozen=True)
class InstructionCounts:
    """Instructions executed, by name, and the estimated chip time.

    Attributes
    ----------
    by_name : dict of str to int
        Count of each instruction name (``bus``, ``blur``, ``where``, ``digital``, ``flood``, ...).
    by_kind : dict of str to int
        The same counts summed by kind (``analog``, ``flag``, ``digital``, ...).
    cycles : int
        Controller cycles of all instructions.
    chip_time_s : float
        Estimated chip time: cycles / clock plus the fixed durations of read-outs (s).
    """

    by_name: dict[str, int] = field(default_factory=dict)
    by_kind: dict[str, int] = field(default_factory=dict)
    cycles: int = 0
    chip_time_s: float = 0.0

    @property
    def total(self) -> int:
        return sum(self.by_name.values())

    def to_dict(self) -> dict[str, int]:
        """Counts by kind and by name (prefixed ``op:``) plus ``total`` and ``cycles``."""
        out = dict(sorted(self.by_kind.items()))
        out.update({f"op:{k}": v for k, v in sorted(self.by_name.items())})
        out["total"] = self.total
        out["cycles"] = self.cycles
        return out


class CostCounter:
    """Mutable tally of instructions; :meth:`snapshot` gives frozen :class:`InstructionCounts`."""

    def __init__(self, model: CostModel | None = None) -> None:
        self.model = model or CostModel()
        self._costs = _op_costs(self.model)
        self.counts: Counter[str] = Counter()

    def add(self, name: str, n: int = 1) -> None:
        if name not in self._costs:
            raise KeyError(f"unknown instruction name {name!r}")
        if n:  # no zero entries: counts compare equal however they were reached
            self.counts[name] += n

    def reset(self) -> None:
        self.counts.clear()

    def snapshot(self) -> InstructionCounts:
        return self._summary(dict(self.counts))

    def _summary(self, by_name: dict[str, int]) -> InstructionCounts:
        by_kind: dict[str, int] = {}
        cycles = 0
        extra = 0.0
        for name, n in by_name.items():
            cost = self._costs[name]
            by_kind[cost.kind] = by_kind.get(cost.kind, 0) + n
            cycles += cost.cycles * n
            extra += cost.extra_s * n
        return InstructionCounts(
            by_name=by_name, by_kind=by_kind, cycles=cycles,
            chip_time_s=cycles / self.model.clock_hz + extra)

    def since(self, before: InstructionCounts) -> InstructionCounts:
        """Counts accumulated after ``before`` was taken."""
        old = before.by_name
        diff = {k: v - old.get(k, 0) for k, v in self.counts.items()}
        diff.update({k: -v for k, v in old.items() if k not in self.counts})  # after a reset()
        return self._summary({k: v for k, v in diff.items() if v})
