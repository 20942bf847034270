"""Sizing on emulated targets: bit-exactness, FPU use, counts checked against an independent
hand count, budgets, bad input."""
import json
import subprocess
import sys

import pytest

from ykgen.design import assembly as D
from ykgen.targets import sizing, profiles as targets
from ykgen.targets.emulate import Emulator
from ykgen.errors import YkgenError

ALL = list(targets.PROFILES)


@pytest.mark.parametrize("target", ALL)
@pytest.mark.parametrize("spec", ["strut", "gipsa"])
def test_bit_exact_on_every_target(spec, target, figure_source):
    if spec == "strut":
        # `ykgen size strut` on every target, the run docs/sizing.md quotes
        _, doc = figure_source("size-strut")
        r = next(t for t in doc["targets"] if t["target"] == target)
    else:
        r = sizing.size_target(D.load_design(spec), target, 168e6, seconds=0.05)
    assert r["bit_exact"], r["mismatch"]
    assert r["values_compared"] > 1000
    if not targets.PROFILES[target].has_fpu:
        # soft float: no FP instruction in the image nor executed (and the E31 / M0 models
        # have no FPU: one would fault)
        assert r["fp_instructions_in_text"] == 0 and r["fp_instructions_executed"] == 0
        assert r["library_bytes"] > 0   # the soft-float helpers
    else:
        assert r["fp_instructions_executed"] > 0


def test_m4f_uses_the_single_precision_fpu():
    r = sizing.size_target(D.load_design("strut"), "cortex-m4f", 168e6, seconds=0.02)
    assert "vmul.f32" in r["mnemonics"] and "vadd.f32" in r["mnemonics"]
    assert not any(m.endswith(".f64") for m in r["mnemonics"])
    assert r["flash_bytes"] > 1000 and r["ram_bytes"] == r["state_bytes"]


def test_counts_against_a_hand_count(tmp_path):
    """A naked function of exactly five 16-bit Thumb instructions: the emulator must count 5,
    and the ELF must hold 10 bytes for it; neither number comes from the code under test."""
    src = tmp_path / "k.c"
    src.write_text("""
__attribute__((naked)) void ykh_init(void) {
    __asm__ volatile("movs r0, #1\\n adds r0, r0, #2\\n adds r0, r0, #3\\n adds r0, r0, #4\\n bx lr\\n");
}
void ykh_update(void) {}
void ykh_output(void) {}
""")
    p = targets.profile("cortex-m4f")
    elf = tmp_path / "k.elf"
    cmd = targets.compiler_command(p, "zig")
    subprocess.run([*cmd, "-O2", "-fno-unwind-tables", "-fno-asynchronous-unwind-tables", str(src), "-o", str(elf),
                    "-Wl,-e,ykh_init"], check=True)
    emu = Emulator(elf, p)
    n, cycles = emu.call("ykh_init")
    assert n == 5
    assert emu.sym_values["ykh_init"][1] == 10
    assert cycles == 4 * 1 + 1 + 2  # four ALU ops, one branch, taken (back to the caller)


def _size_cli(*args, compare=False):
    return subprocess.run([sys.executable, "-m", "ykgen.cli", "size", "strut", "--target", "cortex-m4f",
                           "--seconds", "0.02", *args, *([] if compare else ["--no-compare"])],
                          capture_output=True, text=True)


def test_budgets_fail_when_over_and_pass_when_under(tmp_path):
    # each budget judged on its own: one line per budget exceeded, naming it
    p = _size_cli("--budget-flash", "100", "--budget-cycles", "10", "--budget-ram", "10")
    assert p.returncode == 1
    over = [ln for ln in p.stdout.splitlines() if ln.startswith("over budget: cortex-m4f: ")]
    assert len(over) == 3, p.stdout
    assert "cycles > budget 10" in over[0] and "flash" in over[1] and "> budget 100" in over[1]
    assert "RAM" in over[2] and "> budget 10" in over[2]
    p = _size_cli("--budget-flash", "1e6", "--budget-ram", "1e6", "--budget-cycles", "1e9", "--json", str(tmp_path / "s.json"),
                  compare=True)
    assert p.returncode == 0, p.stdout + p.stderr
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["ok"] and doc["targets"][0]["bit_exact"]
    # the dense realization of the same design, beside the modal one, with the ratio
    dense = doc["dense_comparison"]
    assert dense["target"] == "cortex-m4f, dense" and dense["bit_exact"]
    ratio = dense["instructions"]["max"] / doc["targets"][0]["instructions"]["max"]
    assert ratio > 1.2 and f"{ratio:.2f} x fewer instructions" in p.stdout
    assert "| cortex-m4f, dense (float32, 168 MHz) |" in p.stdout


def test_size_bad_input():
    p = subprocess.run([sys.executable, "-m", "ykgen.cli", "size", "strut", "--target", "z80"], capture_output=True, text=True)
    assert p.returncode == 2 and "unknown target 'z80'" in p.stderr
    p = subprocess.run([sys.executable, "-m", "ykgen.cli", "size", "--list-targets"], capture_output=True, text=True)
    assert p.returncode == 0 and all(t in p.stdout for t in ALL)
    # each target at the clock its class of part runs at
    assert "cortex-m0plus  Cortex-M0+, no FPU (soft float); 133 MHz (RP2040 class)" in p.stdout
    assert "rv32imac       RV32IMAC soft-core without FPU (soft float); 100 MHz" in p.stdout


def test_missing_gnu_toolchain_names_the_package(monkeypatch):
    monkeypatch.setattr(targets.shutil, "which", lambda name: None)
    with pytest.raises(YkgenError, match="apt-get install gcc-arm-none-eabi"):
        targets.compiler_command(targets.profile("cortex-m4f"), "gnu")
    with pytest.raises(YkgenError, match="gcc-riscv64-unknown-elf"):
        targets.compiler_command(targets.profile("rv32imf"), "gnu")


def test_largest_order_holds_when_measured_there(figure_source):
    """The largest order that fits (the dense realization on the M4F, whose work grows with
    the square of the order), checked by emulating a plant of that order and one of a few
    more states: the first within the period's fraction, the second over it."""
    import copy
    import tempfile
    _, doc = figure_source("size-fit")
    row = doc["dense_comparison"]
    n = row["largest_order_n"]
    assert n is not None and 11 < n < 59
    d = copy.copy(D.load_design("strut"))
    d.realization = "dense"
    p = targets.profile("cortex-m4f")
    limit = row["largest_order_fraction"] * row["clock_hz"] / row["sample_rate_hz"]
    with tempfile.TemporaryDirectory() as tmp:
        _, at = sizing._cycles_at(sizing._probe_design(d, n, "float32"), p, "zig", tmp)
        _, beyond = sizing._cycles_at(sizing._probe_design(d, n + 1, "float32"), p, "zig", tmp)
    assert at <= limit and beyond > limit, (n, at, beyond, limit)
