"""Cycles on a soft-core's RTL: the regulator on VexRiscv (LiteX's IMAC configuration, RV32IMAC
with instruction and data caches), its Verilog from the pythondata-cpu-vexriscv package,
simulated cycle by cycle with Verilator (docs/sizing.md, "Cycles on the RTL").

The SoC (rtl_tb.cpp): the core, instruction memory at 0, data memory at 0x40000000 (both
behind the core's caches, single-cycle Wishbone SRAM), and the converters at 0xF0000000
(uncached). The firmware initializes the regulator and then, every sample, reads the ADC (the
read waits for the sampling instant), marks the start, calls NAME_update and NAME_output,
writes the DAC and marks the end; the SoC counts the cycles between the marks (the work the
emulator's estimate counts: update and output) and records the DAC value. The measurements are the reference's closed-loop run of the scenario, so that with
bit-exact commands (checked: every DAC value against the reference's command, as bits) the
RTL runs the same closed loop.

Without Verilator or the Verilog, the rest of ykgen works and this target says what is
missing. The simulator is built once per Verilog and testbench (about 15 s) and cached.
"""
import hashlib
import os
import shutil
import struct
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..errors import YkgenError
from .profiles import COMMON, PROFILES, compiler_command

TARGET = "vexriscv-rtl"
DESCRIPTION = ("VexRiscv RV32IMAC soft-core with caches (LiteX IMAC), its RTL simulated by Verilator (float32, soft, "
               "or q31)")
CLOCK_HZ = 100e6
#: at most this many samples on the RTL (about 0.15 s of simulation each for the strut)
MAX_SAMPLES = 200
VARIANT = "VexRiscv_IMAC.v"
IMEM_SIZE = DMEM_SIZE = 64 * 1024
DMEM_BASE = 0x40000000

LINKER = """MEMORY
{
    IMEM (rx)  : ORIGIN = 0x00000000, LENGTH = 64K
    DMEM (rwx) : ORIGIN = 0x40000000, LENGTH = 64K
}
ENTRY(_start)
SECTIONS
{
    .text : { KEEP(*(.text.start)) *(.text .text.*) } > IMEM
    .rodata : { *(.rodata .rodata.* .srodata .srodata.*) . = ALIGN(4); } > IMEM
    .data : ALIGN(4)
    {
        __data_start = .;
        *(.data .data.*)
        __global_pointer$ = . + 0x800;
        *(.sdata .sdata.*)
        . = ALIGN(4);
        __data_end = .;
    } > DMEM AT > IMEM
    __data_load = LOADADDR(.data);
    .bss (NOLOAD) : ALIGN(4)
    {
        __bss_start = .;
        *(.sbss .sbss.* .bss .bss.* COMMON)
        . = ALIGN(4);
        __bss_end = .;
    } > DMEM
    __stack_top = ORIGIN(DMEM) + LENGTH(DMEM);
}
"""

MAIN = """#include <stdint.h>
#include "{name}.h"
#define ADC (*(volatile {name}_real_t *)0xF0000000u)
#define DAC (*(volatile {name}_real_t *)0xF0000004u)
#define MARK (*(volatile uint32_t *)0xF0000008u)
{name}_t ykr_state;
/* the trap vector the firmware example's start.S installs: no trap is expected here */
__attribute__((aligned(4))) void bsp_trap_entry(void)
{{
    for (;;) {{
    }}
}}
int main(void)
{{
    {name}_init(&ykr_state);
    for (;;) {{
        {name}_real_t y = ADC;   /* waits for the sampling instant */
        MARK = 1u;
        {name}_update(&ykr_state, y);
        DAC = {name}_output(&ykr_state);
        MARK = 2u;
    }}
}}
"""


def missing():
    """What this target lacks here, as a sentence; None when it can run."""
    if shutil.which("verilator") is None:
        return "Verilator is not installed (Debian: apt-get install verilator)"
    try:
        verilog()
    except ImportError:
        return "the VexRiscv Verilog is not installed (pip install pythondata-cpu-vexriscv)"
    return None


def verilog():
    import pythondata_cpu_vexriscv
    return Path(pythondata_cpu_vexriscv.data_location) / VARIANT


def _cache_dir():
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ykgen-rtl"


def simulator():
    """The Verilator build of the SoC: built on first use, then cached by content."""
    why = missing()
    if why:
        raise YkgenError(f"the RTL target cannot run: {why}")
    src = verilog()
    tb = Path(__file__).with_name("rtl_tb.cpp")
    ver = subprocess.run(["verilator", "--version"], capture_output=True, text=True).stdout.strip()
    key = hashlib.sha256(src.read_bytes() + tb.read_bytes() + ver.encode()).hexdigest()[:16]
    exe = _cache_dir() / key / "obj_dir" / "VVexRiscv"
    if exe.exists():
        return exe
    work = Path(tempfile.mkdtemp(prefix="build-", dir=_cache_dir().mkdir(parents=True, exist_ok=True) or _cache_dir()))
    shutil.copy(src, work / VARIANT)
    shutil.copy(tb, work / "rtl_tb.cpp")
    r = subprocess.run(["verilator", "--cc", VARIANT, "--top-module", "VexRiscv", "--exe", "rtl_tb.cpp", "--build",
                        "-j", "2", "-O2", "-Wno-fatal", "-Wno-lint", "-Wno-style", "-CFLAGS", "-O1"],
                       cwd=work, capture_output=True, text=True)
    if r.returncode != 0:
        raise YkgenError(f"building the RTL simulator failed:\n{r.stderr.strip()[-2000:]}")
    final = exe.parent.parent
    if not final.exists():
        os.replace(work, final)
    else:
        shutil.rmtree(work, ignore_errors=True)
    return exe


def firmware(gen_dir, name, workdir, toolchain="zig"):
    """The RV32IMAC image of the regulator in ``gen_dir`` with the RTL SoC's driver, the
    firmware example's reset entry and this SoC's memory map."""
    p = PROFILES["rv32imac"]
    w = Path(workdir)
    from .pil import EXAMPLES
    (w / "rtl.ld").write_text(LINKER)
    (w / "main.c").write_text(MAIN.format(name=name))
    start = EXAMPLES / "riscv_softcore" / "start.S"   # the firmware example's reset entry
    elf = w / "rtl.elf"
    cmd = compiler_command(p, toolchain)
    flags = COMMON + ["-ffreestanding", "-fno-builtin", "-fno-unwind-tables", "-fno-asynchronous-unwind-tables",
                      "-I", str(gen_dir), "-T", str(w / "rtl.ld"), "-Wl,-e,_start"]
    env = dict(os.environ)
    env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(Path.home() / ".cache" / "ykgen-zig"))
    extra = [] if toolchain == "zig" else ["-nostdlib", "-nostartfiles", "-misa-spec=2.2"]
    libs = [] if toolchain == "zig" else ["-lgcc"]
    r = subprocess.run([*cmd, *flags, *extra, str(start), str(w / "main.c"), str(Path(gen_dir) / f"{name}.c"),
                        "-o", str(elf), *libs], capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise YkgenError(f"compiling for the RTL soft-core failed:\n{r.stderr.strip()}")
    return elf


def image(elf):
    """IMEM and DMEM as one raw image: every loadable segment at its load address."""
    from elftools.elf.elffile import ELFFile
    mem = bytearray(IMEM_SIZE + DMEM_SIZE)
    with open(elf, "rb") as fh:
        for seg in ELFFile(fh).iter_segments():
            if seg["p_type"] != "PT_LOAD" or not seg["p_filesz"]:
                continue
            a, data = seg["p_paddr"], seg.data()
            if a + len(data) <= IMEM_SIZE:
                mem[a:a + len(data)] = data
            elif DMEM_BASE <= a and a - DMEM_BASE + len(data) <= DMEM_SIZE:
                mem[IMEM_SIZE + a - DMEM_BASE:IMEM_SIZE + a - DMEM_BASE + len(data)] = data
            else:
                raise YkgenError(f"the RTL image does not fit its memories (a segment at 0x{a:08x})")
    return bytes(mem)


def _precision(design):
    """The core has no FPU: float32 in software, or the design's q31."""
    return "q31" if design.precision == "q31" else "float32"


def run(design, scenario="case1", samples=40, clock_hz=100e6, toolchain="zig"):
    """The regulator on the RTL core for ``samples`` samples of the scenario: per-sample
    cycles, and whether every command equals the reference's as bits."""
    from ..analysis import simulate as sim
    from ..codegen import emit
    import copy
    d = copy.copy(design)
    prec = d.precision = _precision(design)
    exe = simulator()
    sc = sim.scenario(d, scenario)
    sc = sim.shortened(sc, samples / d.plant.fs)
    ys, us = [], []
    if prec == "q31":
        from ..codegen.fixed import word_of

        def log(k, y, reg):
            # the converters' registers hold the measurement's and the command's words
            ys.append(word_of(y, reg.F["y"]))
            us.append(reg.output_word() & 0xFFFFFFFF)
    else:
        def log(k, y, reg):
            ys.append(float(np.float32(y)))
            us.append(int(np.float32(reg.output()).view(np.uint32)))
    sim.run(d, sc, prec, regulator=sim.new_regulator(d, prec), on_sample=log)
    ys, us = ys[:samples], us[:samples]
    with tempfile.TemporaryDirectory(prefix="ykgen-rtl-") as tmp:
        t = Path(tmp)
        emit.generate(d, t / "gen", prec)
        elf = firmware(t / "gen", d.name, t, toolchain)
        (t / "mem.bin").write_bytes(image(elf))
        (t / "ys.bin").write_bytes(struct.pack(f"<{len(ys)}{'i' if prec == 'q31' else 'f'}", *ys))
        period = int(round(clock_hz / d.plant.fs))
        r = subprocess.run([str(exe), str(t / "mem.bin"), str(t / "ys.bin"), str(t / "out.txt"), str(period)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise YkgenError(f"the RTL simulation failed: {r.stderr.strip()}")
        rows = [line.split() for line in (t / "out.txt").read_text().splitlines()]
    cycles = np.array([int(a) for a, _ in rows])
    dac = np.array([int(b) for _, b in rows], np.uint32)
    ref = np.array(us, np.uint32)
    bad = np.nonzero(dac != ref[:len(dac)])[0]
    return {"core": "VexRiscv (LiteX IMAC configuration, RV32IMAC, I$ and D$)", "simulator": "Verilator", "precision": prec,
            "samples": int(len(cycles)), "cycles": cycles.tolist(),
            "cycles_max": int(cycles.max()), "cycles_median": float(np.median(cycles)),
            "clock_hz": clock_hz, "period_fraction": float(cycles.max() * d.plant.fs / clock_hz),
            "bit_exact": len(bad) == 0 and len(dac) == samples,
            "mismatch": None if len(bad) == 0 else f"sample {int(bad[0])}: DAC bits {dac[bad[0]]:#010x}, "
                                                  f"reference {ref[bad[0]]:#010x}"}


def compare(design, scenario="case1", samples=40, clock_hz=100e6, toolchain="zig"):
    """The RTL's cycles beside the emulator's estimate for rv32imac on the same measurements,
    and the estimate calibrated against them: one factor, the median ratio over the samples
    after the first (whose caches are cold); the remaining error is the largest relative
    difference of the calibrated estimate from the RTL over those samples."""
    import copy
    from .emulate import Emulator, TargetRegulator
    from .profiles import build_image
    from ..codegen import emit, verify
    from ..design.assembly import coefficients
    from ..analysis import simulate as sim
    d = copy.copy(design)
    prec = d.precision = _precision(design)
    rt = run(d, scenario, samples, clock_hz, toolchain)
    sc = sim.shortened(sim.scenario(d, scenario), samples / d.plant.fs)
    ys = []
    sim.run(d, sc, prec, regulator=sim.new_regulator(d, prec), on_sample=lambda k, y, reg: ys.append(y))
    p = copy.copy(PROFILES["rv32imac"])
    p.precision = prec
    with tempfile.TemporaryDirectory(prefix="ykgen-rtl-") as tmp:
        gen = Path(tmp) / "gen"
        emit.generate(d, gen, prec)
        dm = verify._dims((gen / f"{d.name}.h").read_text(), d.name.upper())
        emu = Emulator(build_image(p, gen, d.name, tmp, toolchain), p)
        treg = TargetRegulator(emu, d.name, prec, dm, verify.delay_length(coefficients(d)["basis"]))
        for y in ys[:samples]:
            treg.update(y)
    est = np.array(treg.update_cycles) + np.array(treg.output_cycles)
    ins = np.array(treg.update_counts) + np.array(treg.output_counts)
    rtl = np.array(rt["cycles"], float)
    n = min(len(est), len(rtl))
    est, rtl, ins = est[:n].astype(float), rtl[:n], ins[:n]
    warm = slice(1, n)
    k = float(np.median(rtl[warm] / est[warm]))
    err = float(np.max(np.abs(rtl[warm] - k * est[warm]) / rtl[warm]))
    return dict(rt, estimate_median=float(np.median(est)), estimate_max=int(est.max()),
                instructions_median=float(np.median(ins)), rtl_cpi=float(np.median(rtl[warm] / ins[warm])),
                estimate_cpi=float(np.median(est[warm] / ins[warm])), calibration=k, calibrated_error=err,
                uncalibrated_error=float(np.max(np.abs(rtl[warm] - est[warm]) / rtl[warm])))


def summary(r, scenario):
    return (f"{TARGET}: {r['core']}, {r.get('precision', 'float32')}, simulated by {r['simulator']} at "
            f"{r['clock_hz'] / 1e6:g} MHz, {r['samples']} "
            f"samples of {scenario}: cycles a sample (update + output) median {r['cycles_median']:.0f}, max "
            f"{r['cycles_max']} ({100 * r['period_fraction']:.2f} % of the period); the emulator's rv32imac estimate on "
            f"the same samples: median {r['estimate_median']:.0f} (CPI {r['estimate_cpi']:.3f} against the RTL's "
            f"{r['rtl_cpi']:.3f}); calibrated by x{r['calibration']:.3f}, the estimate is within "
            f"{100 * r['calibrated_error']:.1f} % of the RTL on every sample after the first "
            f"({100 * r['uncalibrated_error']:.1f} % uncalibrated); bit-exact: "
            f"{'yes' if r['bit_exact'] else 'NO'} ({r['samples']} commands)")
