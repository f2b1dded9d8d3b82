"""SDK kernel language: parsing errors, the interpreter's micro-operations, export round trips."""

from __future__ import annotations

import numpy as np
import pytest
from skimage import data

from focalnav.cli.main import main
from focalnav.core.errors import InputError
from focalnav.ppa.kernels import KERNELS
from focalnav.ppa.sdk import run_program
from focalnav.ppa.sdk.export import record_kernel, to_kernel_text

IMAGE = data.camera()[::8, ::8].astype(np.float32)  # 64 x 64, fixed before designing


def test_unknown_macro_on_line_3_is_one_cli_error_line(tmp_path, capsys):
    kernel = tmp_path / "k.txt"
    kernel.write_text("get_image(A, D);\n// a comment\nblurr(B, A);\n")
    image = tmp_path / "i.npy"
    np.save(image, IMAGE.astype(np.uint8))
    assert main(["ppa", "run-kernel", str(kernel), str(image), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith("focalnav: error: ") and f"{kernel}:3:1:" in err[0] and "blurr" in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("text", "where", "what"), [
    ("get_image(A)\nmov(G, A)", ":2:5:", "'G' is not an analog register"),
    ("get_image(A)\nadd(A, B)", ":2:1:", "add takes 3 or 4 argument(s), got 2"),
    ("OR(R5, R13, R1)", ":1:8:", "'R13' is not a digital register"),
    ("movx(A, B, up)", ":1:12:", "'up' is not a direction"),
    ("mov A, B", ":1:1:", "expected one macro call"),
])
def test_errors_name_line_and_column(text, where, what):
    with pytest.raises(InputError) as exc:
        run_program(text, [IMAGE], source="k.txt")
    assert f"k.txt{where}" in str(exc.value) and what in str(exc.value)


def test_too_few_images_is_an_error():
    with pytest.raises(InputError, match="needs input image 2"):
        run_program("get_image(A)\nget_image(B)", [IMAGE])


def test_macros_against_numpy_and_sdk_counts():
    prog = """get_image(A, D);  // full range: A = grey - 128, D = -A
    mov(B, A);
    sub(C, A, B);
    abs(E, D);
    divq(F, A);
    movx(B, A, east);   // the SDK's east is focalnav's west (JSS's TOP_RIGHT origin)
    scamp5_in(C, 15);
    where(A);
    MOV(R5, FLAG);
    all();
    NOT(R6, R5);
    AND(R7, R5, R6);
    display();"""
    res = run_program(prog, [IMAGE])
    full = IMAGE - 128
    a = res.analog
    np.testing.assert_array_equal(a["A"], np.clip(np.rint(full), -128, 127))
    np.testing.assert_array_equal(a["D"], np.clip(np.rint(-full), -128, 127))
    np.testing.assert_array_equal(a["E"], np.clip(np.rint(np.abs(full)), -128, 127))
    np.testing.assert_array_equal(a["F"], np.clip(np.rint(full / 2), -128, 127))
    west = np.zeros_like(full)
    west[:, 1:] = full[:, :-1]
    np.testing.assert_array_equal(a["B"], np.clip(np.rint(west), -128, 127))
    np.testing.assert_array_equal(a["C"], np.full(IMAGE.shape, 15))
    np.testing.assert_array_equal(res.digital["R5"], full > 0)
    assert not res.digital["R7"].any()  # x AND NOT x; the SDK's AND uses R0 and R12
    assert {"R0", "R12"} <= set(res.digital)
    # SDK micro-operations: get_image 3 buses, mov 2, sub 2, abs 4 (+ where, all), divq 2,
    # movx 2, scamp5_in 2; where 1, all 2 (abs's and the program's)
    assert res.counts.by_name["bus"] == 3 + 2 + 2 + 4 + 2 + 2 + 2
    assert res.counts.by_name["where"] == 2 and res.counts.by_name["all"] == 2
    assert res.counts.chip_time_s > 0


def test_noise_levels_perturb_and_are_seeded():
    prog = "get_image(A, D)\nadd(B, A, D)"
    clean = run_program(prog, [IMAGE]).analog["B"]
    assert not clean.any()
    one = run_program(prog, [IMAGE], noise_level=3, seed=1).analog["B"]
    again = run_program(prog, [IMAGE], noise_level=3, seed=1).analog["B"]
    np.testing.assert_array_equal(one, again)
    assert one.any()


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_export_then_import_gives_the_kernels_registers(name):
    spec = KERNELS[name]
    frames = [IMAGE] if spec.n_frames == 1 else [IMAGE, np.roll(IMAGE, 2, axis=1)]
    rec = record_kernel(name, frames)
    exported = to_kernel_text(rec)
    res = run_program(exported.text, frames).registers()
    assert rec.written
    for reg in sorted(rec.written):
        mine = rec.ppa.peek(reg)
        if reg == "NEWS" and name == "egomotion":
            # the masked sum's mov (the SDK's copy goes through NEWS) leaves NEWS = -B inside the
            # mask after the last sum; the kernel leaves NEWS unspecified (docs/scamp5.md)
            mine = np.where(rec.ppa.peek("R11"), -rec.ppa.peek("B"), mine)
        if mine.dtype != bool:
            mine = np.clip(np.rint(mine), -128, 127).astype(np.int16)
        np.testing.assert_array_equal(res[exported.register_map.get(reg, reg)], mine, err_msg=reg)


def _kernel_registers(rec) -> dict[str, np.ndarray]:
    out = {}
    for reg in rec.written:
        v = rec.ppa.peek(reg)
        out[reg] = v if v.dtype == bool else np.clip(np.rint(v), -128, 127).astype(np.int16)
    return out


def _frames(name: str, shift: int = 2) -> list[np.ndarray]:
    return [IMAGE, np.roll(IMAGE, shift, axis=1)][:KERNELS[name].n_frames]


@pytest.mark.parametrize("name", ["erosion-steps", "flood-invert", "fast16"])
def test_host_code_export_reimports_to_the_kernels_registers(name):
    from focalnav.ppa.sdk.export import to_host_code
    from focalnav.ppa.sdk.host import run_host_code

    rec = record_kernel(name, _frames(name))
    exported = to_host_code(rec)
    text = exported.text
    assert exported.host_dependent
    assert text.count("scamp5_kernel_begin();") == text.count("scamp5_kernel_end();") >= 1
    assert "int main() {" in text and "vs_frame_loop_control();" in text
    # host read-outs stay outside the kernel blocks
    for block in text.split("scamp5_kernel_begin();")[1:]:
        assert "scamp5_global" not in block.split("scamp5_kernel_end();")[0]
        assert "scamp5_scan" not in block.split("scamp5_kernel_end();")[0]
    res = run_host_code(text, _frames(name)).registers()
    for reg, mine in _kernel_registers(rec).items():
        np.testing.assert_array_equal(res[exported.register_map.get(reg, reg)], mine, err_msg=reg)


def test_erosion_host_loop_is_folded_and_generalises_to_another_input():
    from focalnav.ppa.sdk.export import to_host_code
    from focalnav.ppa.sdk.host import run_host_code

    rec = record_kernel("erosion-steps", _frames("erosion-steps", 2))
    text = to_host_code(rec).text
    assert "for (int step = 0; ; step++) {" in text and "if (!scamp5_global_or(R6)) break;" in text
    assert "if (step % 2 == 0) {" in text and "if (step % 2 == 1) {" in text  # alternating erosion
    recorded_iterations = sum(c.method == "global_or" for c in rec.calls) - 1
    assert text.count("DNEWS(") == 2 < recorded_iterations  # the loop is not unrolled
    # the code recorded on a 2-pixel shift, run on a 5-pixel shift, erodes longer and still
    # gives the kernel's registers and step count there
    other = record_kernel("erosion-steps", _frames("erosion-steps", 5))
    res = run_host_code(text, _frames("erosion-steps", 5))
    assert sum(c.method == "global_or" for c in other.calls) > recorded_iterations + 1
    assert sum(m == "global_or" for _, m, _ in res.values) == sum(c.method == "global_or" for c in other.calls)
    for reg, mine in _kernel_registers(other).items():
        np.testing.assert_array_equal(res.registers()[reg], mine, err_msg=reg)


@pytest.mark.parametrize(("text", "what"), [
    ("int main() {\n    vs_init();\n    printf(\"x\");\n}\n", ":3:1: not SDK host code"),
    ("scamp5_kernel_begin();\n    get_image(A);\n    blurr(B, A);\nscamp5_kernel_end();\n", ":3:1: unknown macro 'blurr'"),
    ("scamp5_kernel_begin();\n    get_image(A);\n", "without scamp5_kernel_end()"),
    ("for (int step = 0; ; step++) {\n    int v1 = scamp5_global_or(R5);\n}\n", "a folded loop starts with"),
])
def test_host_code_errors_name_the_line(text, what):
    from focalnav.ppa.sdk.host import run_host_code

    with pytest.raises(InputError, match=what.replace("(", r"\(").replace(")", r"\)")):
        run_host_code(text, [IMAGE], source="k.cpp")


def test_cli_export_writes_host_code_for_host_loops_and_text_otherwise(tmp_path, capsys):
    from focalnav.ppa.sdk.host import run_host_code

    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    frames = _frames("erosion-steps")
    np.save(a, frames[0].astype(np.uint8))
    np.save(b, frames[1].astype(np.uint8))
    assert main(["ppa", "export", "erosion-steps", str(a), str(b), "--out", str(tmp_path / "e.cpp")]) == 0
    assert main(["ppa", "export", "erosion-steps", str(a), str(b), "--format", "text",
                 "--out", str(tmp_path / "e.txt")]) == 0
    cpp, txt = (tmp_path / "e.cpp").read_text(), (tmp_path / "e.txt").read_text()
    assert "scamp5_kernel_begin();" in cpp and "scamp5_kernel_begin" not in txt
    want = run_program(txt, frames).registers()
    got = run_host_code(cpp, frames).registers()
    assert set(want) == set(got) and all(np.array_equal(want[k], got[k]) for k in want)
    assert main(["ppa", "export", "erosion-steps", str(a), str(b), "--out", str(tmp_path / "e.cpp")]) == 2
    assert "already exists" in capsys.readouterr().err


def test_egomotion_export_gives_its_sums_and_shift():
    """egomotion's masked global sums are exported as the SDK's construct (spare register
    zeroed, source copied into it under WHERE(mask), plain sum): the re-imported program's 45
    sums equal the kernel's bit for bit, so the host's pick gives the kernel's shift, in the
    kernel-language text and in the host code."""
    from focalnav.ppa.kernels import run_kernel
    from focalnav.ppa.kernels.egomotion import EgomotionConfig, _pick
    from focalnav.ppa.sdk.export import to_host_code
    from focalnav.ppa.sdk.host import run_host_code

    frames = [IMAGE, np.roll(IMAGE, (1, -3), axis=(0, 1))]  # content moved 3 PE west, 1 south
    shift = run_kernel("egomotion", frames).outputs["shift"]
    np.testing.assert_array_equal(shift, [-3, 1])
    rec = record_kernel("egomotion", frames)
    sums = [c.result for c in rec.calls if c.method == "global_sum"]
    config = EgomotionConfig()
    assert len(sums) == len(config.candidates) == 45
    text = to_kernel_text(rec).text
    assert text.count("WHERE(R11);") == text.count("scamp5_global_sum_64(C);") == 45  # C: the spare
    for run in (lambda: run_program(text, frames), lambda: run_host_code(to_host_code(rec).text, frames)):
        res = run()
        got = [v for _, m, v in res.values if m == "global_sum_64"]
        assert got == sums  # exact: the same float sums
        np.testing.assert_array_equal(_pick(config, np.asarray(got)), shift)
    # what the construct costs beyond focalnav's masked sum, per sum: 1 + 2 buses, a WHERE (one
    # digital copy) and an ALL; the 6 nops are get_image's rpix/rpix/nop (focalnav's capture has none)
    exported, kernel = run_program(text, frames).counts.by_name, rec.ppa.counts().by_name
    extra = {k: exported.get(k, 0) - kernel.get(k, 0) for k in {*exported, *kernel}}
    assert {k: v for k, v in extra.items() if v} == {"bus": 45 * 3, "digital": 45, "all": 45, "nop": 6}


def test_egomotion_export_under_noise_finds_the_shift():
    """At error level 3 the exported program (whose masked sums add 3 noisy writes per PE) and
    the kernel itself, instruction by instruction, find the same shift for seeds 0-2."""
    from focalnav.ppa.kernels import run_kernel
    from focalnav.ppa.kernels.egomotion import EgomotionConfig, _pick

    frames = [IMAGE, np.roll(IMAGE, (1, -3), axis=(0, 1))]
    text = to_kernel_text(record_kernel("egomotion", frames)).text
    for seed in range(3):
        res = run_program(text, frames, noise_level=3, seed=seed)
        sums = np.asarray([v for _, m, v in res.values if m == "global_sum_64"])
        kernel = run_kernel("egomotion", frames, noise_level=3, seed=seed, fused=False).outputs["shift"]
        np.testing.assert_array_equal(_pick(EgomotionConfig(), sums), [-3, 1])
        np.testing.assert_array_equal(kernel, [-3, 1])


@pytest.mark.parametrize(("calls", "what"), [
    ([("global_sum", ("B",), {"mask": "R11"}, False)], "while FLAG is not set everywhere"),
    ([*(("mov", (r, "A"), {}, True) for r in "ABCDEF"), ("global_sum", ("B",), {"mask": "R11"}, True)],
     "needs a spare analog register"),
])
def test_masked_sum_that_cannot_be_exported_is_refused(calls, what):
    from focalnav.ppa.chip import PPA, ChipConfig
    from focalnav.ppa.sdk.export import Call, Recording

    rec = Recording("k", tuple(Call(m, a, kw, 1.0 if m == "global_sum" else None, flag)
                               for m, a, kw, flag in calls),
                    PPA(ChipConfig(height=8, width=8)), frozenset())
    with pytest.raises(InputError, match=what):
        to_kernel_text(rec)


def test_exported_values_never_live_in_the_sdk_scratch_registers():
    """R0 and R12 are the SDK macros' scratch (AND/NAND/XOR/IMP, PROP; JSS's DNEWS too): a
    kernel's R0/R12 is renamed, and so are R1-R4 where DNEWS is used."""
    from focalnav.ppa.chip import PPA, ChipConfig
    from focalnav.ppa.sdk.export import SDK_SCRATCH_DIGITAL, Call, Recording

    calls = (Call("set", ("R0", True), {}), Call("copy", ("R12", "R0"), {}),
             Call("dnews", ("R1", "R12"), {}))
    rec = Recording("k", calls, PPA(ChipConfig(height=8, width=8)), frozenset())
    exported = to_kernel_text(rec)
    assert set(exported.register_map) == {"R0", "R12", "R1"}
    assert not {*SDK_SCRATCH_DIGITAL, "R1", "R2", "R3", "R4"} & set(exported.register_map.values())
    res = run_program(exported.text, [IMAGE[:8, :8]]).digital
    assert res[exported.register_map["R0"]].all() and res[exported.register_map["R1"]].all()
    for kernel in sorted(KERNELS):
        regmap = to_kernel_text(record_kernel(kernel, _frames(kernel))).register_map
        assert not set(SDK_SCRATCH_DIGITAL) & set(regmap.values()), kernel
