"""Export the instruction stream a focalnav kernel issues as SCAMP-5d SDK code.

:func:`record_kernel` runs a registered kernel (:data:`focalnav.ppa.kernels.KERNELS`)
instruction by instruction (``fused=False``) on a chip that records each instruction call;
:func:`to_kernel_text` writes the recorded stream in the SDK's kernel language, which
:func:`focalnav.ppa.sdk.run_program` (and JSS, and the SDK's kernel macros) read back.

Each focalnav instruction is written as the SDK macro whose micro-operations are the same on
focalnav's chip (``mov``, ``add``, ``sub``, ``movx``, ``divq`` for ``div2``, ``scamp5_in`` for
``load``, ``MUX(d, a, b, a)`` for a two-source AND, ``CLR_IF`` for AND-NOT, ...), or as its
bus micro-operations where no macro matches (``abs``, ``neg``), so that running the export
gives the same registers. The SDK's macros use R0 and R12 as scratch (AND, NAND, XOR, IMP,
PROP; JSS's DNEWS too) and DNEWS uses R1-R4 as its direction enables: a kernel's R0 and R12,
and its R1-R4 when it uses DNEWS, are renamed to registers it does not use (the mapping is in
the header and in :attr:`Export.register_map`).

Host read-outs (global OR, count, sum, events, bounding box) are written as the SDK's
``scamp5_global_*``/``scamp5_scan_*`` calls at the place they were issued. The SDK's sums take
no mask: a masked global sum is written as a spare analog register zeroed, the source copied
into it under ``WHERE(mask)`` and a plain sum of it (:func:`_masked_sum`). A kernel whose host
decides what to issue next from such a read-out (erosion until empty) is recorded for the given
input: the exported text repeats what the host did on that input; its loop is not recovered
(``Export.host_dependent`` says so).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from focalnav.core.errors import InputError
from focalnav.ppa.chip import PPA, ChipConfig
from focalnav.ppa.sdk.interpreter import DIGITAL_NAMES, SDK_TO_CHIP_DIRECTION

#: PPA methods recorded as one instruction each. Composite methods (dilate, erode) are not
#: listed: the instructions they issue are recorded instead. capture_hdr is not exportable.
RECORDED = ("capture", "binarise", "bus", "bus2", "bus3", "neg", "mov", "add", "sub", "abs", "div2", "movx",
            "load", "set_in", "blur", "where", "all", "set", "load_rect", "copy", "OR", "AND",
            "XOR", "NOR", "NAND", "NOT", "AND_NOT", "MUX", "dnews", "flood", "global_or",
            "global_count", "global_sum", "events", "bounding_box", "read", "read_digital",
            "store_analog", "store_digital_words")
HOST_READS = ("global_or", "global_count", "global_sum", "events", "bounding_box")
_CHIP_TO_SDK_DIRECTION = {v: k for k, v in SDK_TO_CHIP_DIRECTION.items()}


@dataclass(frozen=True)
class Call:
    """One recorded instruction: PPA method name, positional and keyword arguments."""

    method: str
    args: tuple[Any, ...]
    kwargs: Mapping[str, Any]
    result: Any = None  # what a host read-out returned (None for the others)
    flag_all: bool = True  # FLAG was set everywhere when the instruction was issued


@dataclass(frozen=True)
class Recording:
    """A kernel's recorded run: its calls, the chip it ran on and the registers it wrote."""

    kernel: str
    calls: tuple[Call, ...]
    ppa: PPA
    written: frozenset[str]


@dataclass(frozen=True)
class Export:
    """SDK code of a recorded kernel.

    Attributes
    ----------
    text : str
        Kernel-language program (one macro per line, ``//`` comments).
    register_map : dict of str to str
        focalnav digital register -> SDK register it was renamed to (identity when no renaming).
    host_dependent : bool
        True when the kernel read values back to the host (the stream may depend on them).
    """

    text: str
    register_map: Mapping[str, str]
    host_dependent: bool


def record_kernel(name: str, frames: Sequence[np.ndarray], *,
                  params: Mapping[str, Any] | None = None) -> Recording:
    """Run registered kernel ``name`` on ``frames`` (grey 0..255, (H, W)) instruction by
    instruction and record every instruction it issues."""
    from focalnav.core import config as cfg
    from focalnav.ppa import kernels as registry

    spec = registry.get_kernel(name)
    frames = [np.asarray(f, np.float32) for f in frames]
    if len(frames) != spec.n_frames:
        raise InputError(f"kernel {name!r} takes {spec.n_frames} frame(s), got {len(frames)}")
    config = cfg.from_mapping(spec.config_cls, dict(params or {}))
    h, w = frames[0].shape
    ppa = PPA(ChipConfig(height=h, width=w), fused=False)
    calls: list[Call] = []
    depth = [0]

    def wrap(method_name: str):
        inner = getattr(ppa, method_name)

        def recorded(*args, **kwargs):
            outer = depth[0] == 0
            flag_all = ppa.flag_all
            depth[0] += 1
            try:
                result = inner(*args, **kwargs)
            finally:
                depth[0] -= 1
            if outer:
                calls.append(Call(method_name, args, dict(kwargs),
                                  result if method_name in HOST_READS else None, flag_all))
            return result
        return recorded

    for m in RECORDED:
        setattr(ppa, m, wrap(m))
    spec.run(ppa, frames, config)
    for m in RECORDED:
        delattr(ppa, m)
    written = set()
    for call in calls:
        written.update(_writes(call))
    return Recording(name, tuple(calls), ppa, frozenset(written))


def _writes(call: Call) -> set[str]:
    m, a = call.method, call.args
    if m in ("bus", "neg", "mov", "add", "sub", "div2", "movx", "load", "blur"):
        return {a[0], "NEWS"} if m not in ("bus", "neg", "blur") else {a[0]}
    if m == "bus2":
        return {a[0], a[1]}
    if m == "bus3":
        return set(a[:3])
    if m == "abs":
        return {a[0], "NEWS", "FLAG"}
    if m in ("where", "all"):
        return {"FLAG"}
    if m == "binarise":
        return {a[0], "FLAG"}
    if m in ("set", "load_rect", "copy", "OR", "AND", "XOR", "NOR", "NAND", "NOT", "AND_NOT",
             "MUX", "dnews", "flood", "store_analog", "store_digital_words"):
        return {a[0]}
    return set()


def _digital_names(calls: Sequence[Call]) -> list[str]:
    used: dict[str, None] = {}
    for call in calls:
        for x in (*call.args, *call.kwargs.values()):
            if isinstance(x, str) and x in DIGITAL_NAMES:
                used[x] = None
    return list(used)


#: the SDK macros' own digital scratch registers: AND/NAND (R0 := NOT y, R12 := NOT x), ANDX,
#: IMP, XOR (R0), PROP0/PROP1 (R12 flooded through the R0 mask); JSS's DNEWS is built from four
#: ANDs and leaves R0 and R12 changed too (docs/scamp5.md). An exported value is never kept there.
SDK_SCRATCH_DIGITAL = ("R0", "R12")


def _register_map(calls: Sequence[Call]) -> dict[str, str]:
    """focalnav digital register -> SDK register: R0 and R12 (:data:`SDK_SCRATCH_DIGITAL`)
    always, and R1-R4 (DNEWS's direction enables) in a kernel that uses DNEWS, are renamed to
    registers the kernel does not use."""
    used = _digital_names(calls)
    reserved = set(SDK_SCRATCH_DIGITAL)
    if any(c.method == "dnews" for c in calls):
        reserved |= {"R1", "R2", "R3", "R4"}
    free = [r for r in DIGITAL_NAMES if r not in reserved and r not in used]
    mapping = {}
    for r in used:
        if r in reserved:
            if not free:
                raise InputError(f"the kernel uses too many digital registers to keep "
                                 f"{', '.join(sorted(reserved))} free for the SDK's macros")
            mapping[r] = free.pop(0)
        else:
            mapping[r] = r
    return mapping


def _header(rec: Recording, regmap: Mapping[str, str], what: str) -> list[str]:
    lines = [f"// focalnav kernel {rec.kernel!r}, exported {what}",
             f"// chip {rec.ppa.config.height} x {rec.ppa.config.width}; each get_image takes the next input image"]
    renamed = {k: v for k, v in regmap.items() if k != v}
    if renamed:
        lines.append("// digital registers renamed (SDK macros use R0 and R12 as scratch, DNEWS R1-R4): "
                     + ", ".join(f"{k}->{v}" for k, v in renamed.items()))
    return lines


def _spare_analog(calls: Sequence[Call]) -> str | None:
    """An analog register (A-F) the recorded stream never names, or None."""
    named = {x for c in calls for x in (*c.args, *c.kwargs.values()) if isinstance(x, str)}
    return next((x for x in "ABCDEF" if x not in named), None)


def _masked_sum(rec: Recording, call: Call, mask: str, scratch: str | None) -> list[str]:
    """The SDK's sums take no mask: ``global_sum(src, mask=m)`` is written as a spare register
    zeroed, ``src`` copied into it where ``m`` is set, and a plain sum of it (1 + 2 buses and a
    WHERE/ALL pair more than focalnav's masked sum)."""
    src = call.args[0]
    if scratch is None:
        raise InputError(f"kernel {rec.kernel!r}: a masked global sum needs a spare analog register"
                         " (A-F) to be exported, and the kernel uses all six")
    if not call.flag_all:
        raise InputError(f"kernel {rec.kernel!r}: a masked global sum issued while FLAG is not set"
                         " everywhere is not exportable (its WHERE would replace that FLAG)")
    return [f"bus({scratch});  // masked global_sum({src}, {mask}): {scratch} := 0,",
            f"WHERE({mask});", f"mov({scratch}, {src});  // {scratch} := {src} where {mask}",
            "ALL();", f"scamp5_global_sum_64({scratch});"]


def _translate(rec: Recording, regmap: Mapping[str, str]) -> list[tuple[list[str], Call | None]]:
    """Each recorded instruction as kernel-language lines, in order; host read-outs carry their
    call (the others None)."""

    def r(x: str) -> str:
        return regmap.get(x, x)

    out: list[tuple[list[str], Call | None]] = []
    calls = list(rec.calls)
    scratch = _spare_analog(calls)
    i = 0
    while i < len(calls):
        call = calls[i]
        m, a, kw = call.method, call.args, call.kwargs
        i += 1
        lines: list[str] = []
        out.append((lines, call if m in HOST_READS else None))
        if m == "capture":
            nxt = calls[i] if i < len(calls) else None
            if kw.get("full_range") or kw.get("exposure", 1.0) != 1.0 or nxt is None \
                    or nxt.method != "mov" or nxt.args[1] != "PIX":
                raise InputError(f"kernel {rec.kernel!r}: only a half-range capture followed by"
                                 " mov(dst, PIX) can be exported (get_image)")
            lines.append(f"get_image({nxt.args[0]});")
            i += 1
        elif m in ("store_analog", "store_digital_words"):
            raise InputError(f"kernel {rec.kernel!r} wrote a register from fused array code; not exportable")
        elif m in ("bus", "bus2", "bus3", "mov", "add", "sub", "where"):
            if m == "add" and len(a) != 3:
                raise InputError("add takes 2 sources")
            lines.append(f"{m}({', '.join(a)});")
        elif m == "all":
            lines.append("all();")
        elif m == "binarise":
            lines += [f"where({a[1]});  // binarise({a[0]}, {a[1]})", f"MOV({r(a[0])}, FLAG);", "all();"]
        elif m == "neg":
            lines.append(f"bus({a[0]}, {a[1]});  // neg")
        elif m == "abs":
            d, s = a
            lines += [f"bus(NEWS, {s});  // abs({d}, {s})", f"bus({d}, NEWS);", "where(NEWS);",
                      f"bus({d}, {s});", "all();"]
        elif m == "div2":
            lines.append(f"divq({a[0]}, {a[1]});")
        elif m == "movx":
            lines.append(f"movx({a[0]}, {a[1]}, {_CHIP_TO_SDK_DIRECTION[a[2]]});")
        elif m == "load":
            lines.append(f"scamp5_in({a[0]}, {int(a[1])});")
        elif m == "set_in":
            lines.append(f"scamp5_load_in({int(a[0])});")
        elif m == "blur":
            times = a[2] if len(a) > 2 else kw.get("times", 1)
            if kw.get("axis", "both") != "both" or times < 1:
                raise InputError("only full 2-D blurs (times >= 1) are exported")
            lines.append(f"blur({a[0]}, {a[1]});")
            lines += [f"blur({a[0]}, {a[0]});"] * (times - 1)
        elif m == "set":
            lines.append(f"{'SET' if a[1] else 'CLR'}({r(a[0])});")
        elif m == "load_rect":
            lines.append(f"scamp5_load_rect({r(a[0])}, {', '.join(str(int(v)) for v in a[1:5])});")
        elif m == "copy":
            lines.append(f"MOV({r(a[0])}, {r(a[1])});")
        elif m in ("OR", "NOR"):
            srcs = [r(x) for x in a[1:]]
            if len(srcs) == 1:
                lines.append(f"{'MOV' if m == 'OR' else 'NOT'}({r(a[0])}, {srcs[0]});")
            else:
                lines.append(f"{m}({r(a[0])}, {', '.join(srcs)});")
        elif m == "NOT":
            lines.append(f"NOT({r(a[0])}, {r(a[1])});")
        elif m in ("AND", "NAND"):
            d, srcs = r(a[0]), [r(x) for x in a[1:]]
            if d in srcs:  # AND commutes: start from the destination, then fold the rest in
                srcs = [d] + [x for x in srcs if x != d]
            if len(srcs) == 1:
                lines.append(f"MOV({d}, {srcs[0]});")
            else:
                lines.append(f"MUX({d}, {srcs[0]}, {srcs[1]}, {srcs[0]});  // AND")
                for s in srcs[2:]:
                    lines.append(f"MUX({d}, {d}, {s}, {d});  // AND")
            if m == "NAND":
                lines.append(f"NOT({d}, {d});")
        elif m == "AND_NOT":
            d, x, y = r(a[0]), r(a[1]), r(a[2])
            if d != x:
                if d == y:
                    raise InputError("AND_NOT(d, a, d) is not exportable")
                lines.append(f"MOV({d}, {x});")
            lines.append(f"CLR_IF({d}, {y});  // AND_NOT")
        elif m == "MUX":
            lines.append(f"MUX({', '.join(r(x) for x in a)});")
        elif m == "dnews":
            directions = a[2] if len(a) > 2 else kw.get("directions", tuple(SDK_TO_CHIP_DIRECTION.values()))
            if isinstance(directions, str):
                directions = (directions,)
            boundary = kw.get("boundary", False)
            dirs = "|".join(_CHIP_TO_SDK_DIRECTION[d] for d in directions)
            lines.append(f"DNEWS({r(a[0])}, {r(a[1])}, {dirs}, {int(bool(boundary))});")
        elif m == "flood":
            d, seeds, mask = r(a[0]), r(a[1]), r(a[2])
            if kw.get("max_steps") is not None:
                raise InputError("a flood with max_steps is not exportable")
            if d != seeds:
                if d == mask:
                    raise InputError("flood into its mask is not exportable")
                lines.append(f"MOV({d}, {seeds});")
            lines.append(f"scamp5_flood({d}, {mask}, {int(bool(kw.get('boundary_as_source', False)))});")
        elif m in HOST_READS:
            if m == "global_sum":
                if kw.get("mask") is not None:  # kernel lines first, the host's read after them
                    *kernel_lines, read_line = _masked_sum(rec, call, r(kw["mask"]), scratch)
                    out[-1] = (kernel_lines, None)
                    out.append(([read_line], call))
                else:
                    lines.append(f"scamp5_global_sum_64({a[0]});")
            elif m == "global_or":
                lines.append(f"scamp5_global_or({r(a[0])});")
            elif m == "global_count":
                lines.append(f"scamp5_global_count({r(a[0])});")
            elif m == "events":
                lines.append(f"scamp5_scan_events({r(a[0])}, {int(kw.get('limit', 4000))});")
            else:
                lines.append(f"scamp5_scan_boundingbox({r(a[0])});")
        elif m in ("read", "read_digital"):
            lines.append(f"display();  // read-out of {a[0]}")
        else:  # XOR and anything new
            raise InputError(f"kernel {rec.kernel!r}: instruction {m} has no SDK export")
    return out


def to_kernel_text(rec: Recording) -> Export:
    """The kernel-language program of a recording (see the module docstring)."""
    regmap = _register_map(rec.calls)
    lines = _header(rec, regmap, "instruction stream")
    entries = _translate(rec, regmap)
    for text, _ in entries:
        lines += text
    host_dependent = any(call is not None for _, call in entries)
    return Export("\n".join(lines) + "\n", regmap, host_dependent)


def export_kernel(name: str, frames: Sequence[np.ndarray], *,
                  params: Mapping[str, Any] | None = None) -> Export:
    """Record kernel ``name`` on ``frames`` and write it as SDK kernel-language text."""
    return to_kernel_text(record_kernel(name, frames, params=params))


# ---------------------------------------------------------------- SDK-style C++ (host code)
@dataclass(frozen=True)
class _Block:
    lines: tuple[str, ...]


@dataclass(frozen=True)
class _Read:
    line: str  # the kernel-language form, e.g. "scamp5_global_or(R6);"
    call: Call


@dataclass(frozen=True)
class _Loop:
    """``for (step = 0;; step++) { if (!read) break; bodies[step % len(bodies)] }``"""

    read: _Read
    bodies: tuple[_Block, ...]
    seen: int  # iterations on the recorded input


def _items(entries: Sequence[tuple[list[str], Call | None]]) -> list[_Block | _Read]:
    items: list[_Block | _Read] = []
    for lines, call in entries:
        if call is not None:
            items.append(_Read(lines[0], call))
        elif lines:
            if items and isinstance(items[-1], _Block):
                items[-1] = _Block(items[-1].lines + tuple(lines))
            else:
                items.append(_Block(tuple(lines)))
    return items


def _period(bodies: Sequence[_Block]) -> int:
    """Smallest p with bodies[k] == bodies[k % p] for every k."""
    for p in range(1, len(bodies) + 1):
        if all(b == bodies[k % p] for k, b in enumerate(bodies)):
            return p
    return max(len(bodies), 1)


def _fold_loops(items: list[_Block | _Read]) -> list[_Block | _Read | _Loop]:
    """Fold ``while (global_or(r)) body`` runs of the recorded stream: the same global OR read
    true before each body and false after the last. The body's period (the erosion loop
    alternates two bodies) is inferred from the iterations seen."""
    out: list[_Block | _Read | _Loop] = []
    i = 0
    while i < len(items):
        it = items[i]
        if isinstance(it, _Read) and it.call.method == "global_or":
            bodies: list[_Block] = []
            j = i
            while (j + 2 < len(items) and bool(items[j].call.result)  # type: ignore[union-attr]
                   and isinstance(items[j + 1], _Block) and isinstance(items[j + 2], _Read)
                   and items[j + 2].line == it.line):  # type: ignore[union-attr]
                bodies.append(items[j + 1])  # type: ignore[arg-type]
                j += 2
            if bodies and not bool(items[j].call.result):  # type: ignore[union-attr]
                p = _period(bodies)
                out.append(_Loop(it, tuple(bodies[:p]), len(bodies)))
                i = j + 1
                continue
        out.append(it)
        i += 1
    return out


def _cpp_read(read: _Read, var: str) -> list[str]:
    """The host read as SDK C++: the SDK's scans write into a host buffer."""
    args = read.line[read.line.index("(") + 1:read.line.rindex(")")].split(", ")
    m = read.call.method
    if m == "events":
        return [f"uint8_t {var}[2 * {args[1]}];", f"scamp5_scan_events({args[0]}, {var}, {args[1]});"]
    if m == "bounding_box":
        return [f"uint8_t {var}[4];", f"scamp5_scan_boundingbox({args[0]}, {var});"]
    return [f"int {var} = {read.line.rstrip(';')};"]


def _cpp_kernel(block: _Block, indent: str) -> list[str]:
    return [f"{indent}scamp5_kernel_begin();", *(f"{indent}    {x}" for x in block.lines),
            f"{indent}scamp5_kernel_end();"]


def to_host_code(rec: Recording) -> Export:
    """The recording as SCAMP-5d SDK host code (C++): kernel blocks between
    ``scamp5_kernel_begin()`` and ``scamp5_kernel_end()``, host read-outs outside them, and each
    ``while (global_or(r))`` run of the stream folded back into a host loop
    (:func:`focalnav.ppa.sdk.host.run_host_code` runs the result in focalnav)."""
    regmap = _register_map(rec.calls)
    items = _fold_loops(_items(_translate(rec, regmap)))
    lines = _header(rec, regmap, "as SCAMP-5d SDK host code")
    loops = [it for it in items if isinstance(it, _Loop)]
    for k, loop in enumerate(loops):
        lines.append(f"// loop {k + 1}: folded from {loop.seen} iteration(s) on the recorded input;"
                     f" its body repeats with period {len(loop.bodies)}")
    lines += ["#include <scamp5.hpp>", "using namespace SCAMP5_PE;", "", "int main() {",
              "    vs_init();", "    while (1) {", "        vs_frame_loop_control();"]
    ind = " " * 8
    n_var = 0
    for it in items:
        if isinstance(it, _Block):
            lines += _cpp_kernel(it, ind)
        elif isinstance(it, _Read):
            n_var += 1
            lines += [ind + x for x in _cpp_read(it, f"v{n_var}")]
        else:
            reg = it.read.line[it.read.line.index("(") + 1:it.read.line.rindex(")")]
            lines += [f"{ind}for (int step = 0; ; step++) {{",
                      f"{ind}    if (!scamp5_global_or({reg})) break;"]
            if len(it.bodies) == 1:
                lines += _cpp_kernel(it.bodies[0], ind + "    ")
            else:
                for k, body in enumerate(it.bodies):
                    lines.append(f"{ind}    if (step % {len(it.bodies)} == {k}) {{")
                    lines += _cpp_kernel(body, ind + "        ")
                    lines.append(f"{ind}    }}")
            lines.append(f"{ind}}}")
    lines += ["    }", "    return 0;", "}"]
    host_dependent = any(not isinstance(it, _Block) for it in items)
    return Export("\n".join(lines) + "\n", regmap, host_dependent)


def export_host_code(name: str, frames: Sequence[np.ndarray], *,
                     params: Mapping[str, Any] | None = None) -> Export:
    """Record kernel ``name`` on ``frames`` and write it as SDK host code (C++)."""
    return to_host_code(record_kernel(name, frames, params=params))


def export_recording(rec: Recording, fmt: str = "auto") -> Export:
    """``fmt`` "text": :func:`to_kernel_text`; "cpp": :func:`to_host_code`; "auto": host code
    when the kernel read values back to the host, kernel-language text otherwise."""
    if fmt not in ("auto", "text", "cpp"):
        raise InputError(f"unknown export format {fmt!r} (auto, text, cpp)")
    text = to_kernel_text(rec)
    if fmt == "text" or (fmt == "auto" and not text.host_dependent):
        return text
    return to_host_code(rec)
