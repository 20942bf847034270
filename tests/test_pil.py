"""Firmware examples and processor-in-the-loop: the examples build through their Makefiles,
the emulated firmware regulates the simulated plant with the reference's commands bit for
bit, and its interrupt's register accesses come in the right order."""
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import capstone
import numpy as np
import pytest
from elftools.elf.elffile import ELFFile

from ykgen.codegen import emit
from ykgen.targets import pil
from ykgen.analysis import simulate as sim
from ykgen.errors import YkgenError

EXAMPLES = Path(__file__).resolve().parent.parent / "firmware_examples"
SECONDS = 0.5          # 1000 samples of the strut: the adaptation is well under way
BUILDS = [("cortex_m4f", "cortex-m4f", []), ("riscv_softcore", "rv32imf", []),
          ("riscv_softcore", "rv32imac", ["ARCH=rv32imac"])]


def _f64_bits(x):
    return struct.unpack("<Q", struct.pack("<d", x))[0]


@pytest.fixture(scope="module")
def gen_strut(strut, tmp_path_factory):
    d = tmp_path_factory.mktemp("gen") / "strut"
    emit.generate(strut, d, "float32")
    return d


_runs = {}


@pytest.fixture(scope="module")
def pil_run(strut):
    """One PIL run per target, shared by the tests that read it."""
    def get(target):
        if target not in _runs:
            _runs[target] = pil.run_pil(strut, target, "case1", SECONDS)
        return _runs[target]
    return get


def _text(elf):
    with open(elf, "rb") as fh:
        e = ELFFile(fh)
        sec = e.get_section_by_name(".text")
        syms = {s.name: s["st_value"] for s in e.get_section_by_name(".symtab").iter_symbols() if s.name}
        vec = e.get_section_by_name(".isr_vector")
        return sec.data(), sec["sh_addr"], syms, (vec.data() if vec is not None else None)


@pytest.mark.parametrize("example,target,extra", BUILDS, ids=[b[1] for b in BUILDS])
def test_example_builds_with_make_from_fresh_code(example, target, extra, gen_strut, tmp_path):
    build = tmp_path / "build"
    r = subprocess.run(["make", "-C", str(EXAMPLES / example), f"GEN={gen_strut}", f"BUILD={build}",
                        f"PYTHON={sys.executable}", *extra], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "warning" not in r.stderr
    elf = build / "firmware.elf"
    code, base, syms, vectors = _text(elf)
    for name in ("app_regulator", "strut_update", "strut_output", "bsp_wait_for_interrupt"):
        assert name in syms
    if target == "cortex-m4f":
        # the timer's vector (IRQ 8) is the application's handler, as a Thumb address
        entry = struct.unpack_from("<I", vectors, 4 * (16 + 8))[0]
        assert entry == syms["TIMER0_IRQHandler"] and entry & 1
        cs = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
        fp = lambda m: m.startswith("v") and ".f32" in m  # noqa: E731
    else:
        cs = capstone.Cs(capstone.CS_ARCH_RISCV, capstone.CS_MODE_RISCV32 | capstone.CS_MODE_RISCVC)
        fp = lambda m: m.startswith("f") and not m.startswith("fence")  # noqa: E731
    cs.skipdata = True
    n_fp = sum(fp(i.mnemonic) for i in cs.disasm(code, base))
    if target == "rv32imac":
        assert n_fp == 0     # float32 in software: not one F instruction
    else:
        assert n_fp > 100
    # the image ykgen pil runs is the Makefile's, instruction for instruction
    same = pil.build_firmware(target, gen_strut, "strut", tmp_path / "pil")
    assert _text(same)[0] == code


@pytest.mark.parametrize("target", ["cortex-m4f", "rv32imf"])
def test_pil_case1_is_bit_exact_with_the_host_attenuation(target, strut, pil_run):
    r = pil_run(target)
    n = int(round(SECONDS * strut.plant.fs))
    assert r["samples"] == n and r["commands_compared"] == n
    assert r["commands_identical"] == n and r["bit_exact"], r["mismatch"]
    assert r["telemetry_snapshots_checked"] >= 4 and r["telemetry_mismatch"] is None
    assert r["sample_rate_hz"] == strut.plant.fs
    host = sim.run(strut, sim.shortened(sim.scenario(strut, "case1"), SECONDS), "float32").metrics
    seg_pil, seg_host = r["metrics"]["segments"][0], host["segments"][0]
    assert _f64_bits(seg_pil["attenuation_db"]) == _f64_bits(seg_host["attenuation_db"])
    assert seg_pil["attenuation_db"] < -10.0   # it does regulate
    assert _f64_bits(r["metrics"]["max_abs_theta"]) == _f64_bits(host["max_abs_theta"])
    i = r["interrupt_instructions"]
    assert 1000 < i["min"] <= i["median"] <= i["max"] < 10000


def test_interrupt_writes_the_dac_before_it_reads_the_adc(pil_run):
    r = pil_run("cortex-m4f")
    per_sample = {}
    for a in r["trace"]:
        if a.phase == "isr" and a.register in ("DAC", "ADC"):
            per_sample.setdefault(a.sample, []).append((a.op, a.register))
    assert sorted(per_sample) == list(range(r["samples"]))
    for k, acc in per_sample.items():
        assert acc == [("W", "DAC"), ("R", "ADC")], (k, acc)
    assert pil.order_violations(r["trace"]) == []
    # and the timer's flag is cleared in every interrupt, or it would re-enter at once
    acks = {a.sample for a in r["trace"] if a.phase == "isr" and a.register == "TIMER0.INTCLEAR"}
    assert acks == set(range(r["samples"]))


def _variant(tmp_path, example, fname, old, new):
    root = tmp_path / "examples"
    shutil.copytree(EXAMPLES / example, root / example)
    p = root / example / fname
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))
    return root


def test_an_interrupt_that_reads_the_adc_first_is_caught(strut, tmp_path):
    dac = "    bsp_dac_write(YK(output)(&app_regulator));\n"
    upd = "    YK(update)(&app_regulator, bsp_adc_read());\n"
    root = _variant(tmp_path, "riscv_softcore", "app.c", dac + "    bsp_timer_ack();\n" + upd,
                    "    bsp_timer_ack();\n" + upd + dac)
    with pytest.raises(YkgenError, match="read the ADC before it wrote the DAC"):
        pil.run_pil(strut, "rv32imf", "case1", 0.01, examples=root)


def test_firmware_faults_become_clear_errors(strut, tmp_path):
    # without CP10/CP11 enabled the M4's first FP instruction is a NOCP UsageFault
    root = _variant(tmp_path, "cortex_m4f", "startup.c", "SCB_CPACR |= 0xFu << 20;", "")
    with pytest.raises(YkgenError, match="NOCP"):
        pil.run_pil(strut, "cortex-m4f", "case1", 0.01, examples=root)
    # with mstatus.FS left Off the first F instruction is an illegal instruction
    root = _variant(tmp_path / "rv", "riscv_softcore", "start.S", "csrs mstatus, t0", "nop")
    with pytest.raises(YkgenError, match="illegal instruction"):
        pil.run_pil(strut, "rv32imf", "case1", 0.01, examples=root)
    # a compiler error names the file
    root = _variant(tmp_path / "b", "cortex_m4f", "app.c", "app_samples = app_samples + 1u;", "app_samples = ;")
    with pytest.raises(YkgenError, match="app.c"):
        pil.run_pil(strut, "cortex-m4f", "case1", 0.01, examples=root)


def test_a_changed_command_is_a_mismatch_and_exit_1(strut, tmp_path, monkeypatch, capsys):
    # one ulp-sized nudge on the DAC value: the plant still runs, the comparison must not pass
    root = _variant(tmp_path, "cortex_m4f", "app.c", "bsp_dac_write(YK(output)(&app_regulator));",
                    "bsp_dac_write(YK(output)(&app_regulator) + 1e-30f);")
    r = pil.run_pil(strut, "cortex-m4f", "case1", 0.01, keep_trace=False, examples=root)
    assert not r["bit_exact"] and r["commands_identical"] < r["commands_compared"] == 20
    assert r["mismatch"]["sample"] == 0 and r["mismatch"]["reference"].startswith("0x00000000")
    from ykgen.cli import main
    monkeypatch.setattr(pil, "EXAMPLES", root)
    assert main(["pil", "--target", "cortex-m4f", "--seconds", "0.01"]) == 1
    assert "first mismatch at sample 0" in capsys.readouterr().out


def test_soft_float_core_runs_bit_exact(strut):
    r = pil.run_pil(strut, "rv32imac", "case1", 0.02, keep_trace=False)
    assert r["bit_exact"] and r["commands_compared"] == 40, r["mismatch"]
    # the soft-float helpers make the count depend on the data
    assert r["interrupt_instructions"]["max"] > 10 * 2000


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "ykgen.cli", "pil", *args], capture_output=True, text=True)


def test_cli_bad_input_exits_2_and_writes_nothing(tmp_path, capsys):
    from ykgen.cli import main
    out = tmp_path / "pil.json"
    cases = [(["--target", "cortex-m0plus"], "no firmware example for target 'cortex-m0plus'"),
             (["--target", "mips"], "unknown target 'mips'"),
             (["--target", "rv32imf", "--scenario", "case9"], "unknown scenario 'case9'"),
             (["--target", "rv32imf", "--seconds", "-1"], "--seconds must be positive")]
    if shutil.which("arm-none-eabi-gcc") is None:
        cases.append((["--target", "cortex-m4f", "--toolchain", "gnu"], "arm-none-eabi-gcc is not on PATH"))
    for args, msg in cases:
        assert main(["pil", *args, "--json", str(out)]) == 2, args
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, (args, err)
        assert not out.exists()
    assert main(["pil", "--target", "cortex-m4f", "--json", str(tmp_path / "missing" / "x.json")]) == 2
    assert "does not exist" in capsys.readouterr().err
    # and through the installed entry point, the exit status itself
    p = _cli("--target", "cortex-m0plus")
    assert p.returncode == 2 and p.stderr.startswith("ykgen: error: no firmware example")


def test_cli_reports_and_writes_json(tmp_path):
    out = tmp_path / "pil.json"
    p = _cli("gipsa", "--target", "cortex-m4f", "--seconds", "0.1", "--json", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "instructions per interrupt" in p.stdout and "identical: 80" in p.stdout
    import json
    doc = json.loads(out.read_text())
    assert doc["bit_exact"] and doc["samples"] == 80 and doc["target"] == "cortex-m4f"
    assert np.isfinite(doc["metrics"]["segments"][0]["attenuation_db"])


def test_q31_firmware_on_a_core_without_fpu_is_bit_exact_and_integer_only(tmp_path):
    """The q31 regulator in the soft-core example: its Makefile sees the q31 header and builds
    the BSP for words; no floating-point instruction or soft-float routine in the image; every
    DAC word the reference's."""
    from ykgen.design import assembly as D
    d = D.load_design("strut", {"precision": "q31"})
    r = pil.run_pil(d, "rv32imac", "case1", 0.05, keep_trace=False)
    assert r["bit_exact"] and r["commands_compared"] == 100, r["mismatch"]
    assert r["metrics"]["precision"] == "q31"
    from ykgen.codegen import emit
    gen = tmp_path / "gen"
    emit.generate(d, gen, "q31")
    build = tmp_path / "build"
    m = subprocess.run(["make", "-C", str(EXAMPLES / "riscv_softcore"), f"GEN={gen}", f"BUILD={build}",
                        f"PYTHON={sys.executable}", "ARCH=rv32imac"], capture_output=True, text=True)
    assert m.returncode == 0, m.stdout + m.stderr
    assert "-DBSP_Q31" in m.stdout
    code, base, syms, _ = _text(build / "firmware.elf")
    assert not [s for s in syms if s.startswith(("__addsf", "__mulsf", "__divsf", "__floatsi", "__fixsf"))]
    cs = capstone.Cs(capstone.CS_ARCH_RISCV, capstone.CS_MODE_RISCV32 | capstone.CS_MODE_RISCVC)
    cs.skipdata = True
    assert not [i for i in cs.disasm(code, base) if i.mnemonic.startswith("f") and not i.mnemonic.startswith("fence")]
