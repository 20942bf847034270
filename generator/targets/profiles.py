"""Target profiles, cross-compilation and emulation for the sizing report (``ykgen size``).

A profile holds the compiler flags (the ziglang package by default; the OS's GNU toolchains
when asked for), the emulator's CPU model and a per-instruction-class cycle model. The firmware
image is the generated regulator plus a tiny harness with one instance in .bss and a mailbox
for the measurement and the command, so the emulator calls NAME_init / NAME_update /
NAME_output through argument-free wrappers, the same on every ABI.
"""
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path


from ..errors import YkgenError, did_you_mean

COMMON = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math"]


@dataclass
class Profile:
    name: str
    description: str
    arch: str               # "arm" or "riscv"
    precision: str          # the working type this target runs in hardware or software
    zig: list
    gnu: tuple              # (compiler, flags)
    cpu: str                # unicorn CPU model constant name
    has_fpu: bool
    cycles: dict = field(default_factory=dict)   # class -> cycles; "taken" = branch penalty
    cycle_source: str = ""
    clock_hz: float = 168e6  # the clock such a core typically runs at: the cycle budget's default
    clock_source: str = ""


# Cycle models. Cortex-M4: the Cortex-M4 Technical Reference Manual (ARM DDI 0439), chapter 3
# "Instruction timing" and the FPU chapter: single-cycle ALU and MUL, LDR 2, STR 2 (no
# pipelining assumed), LDM/STM/PUSH/POP 1+N, a taken branch 1+P with P = 2 (pipeline refill on
# a zero-wait-state flash), VADD/VSUB/VMUL/VNEG/VMOV/VCMP 1, VDIV/VSQRT 14, VLDR/VSTR 2,
# VLDM/VSTM/VPUSH/VPOP 1+N.
M4 = {"alu": 1, "mul": 1, "div": 12, "load": 2, "store": 2, "multi": 1, "multi_per_reg": 1,
      "branch": 1, "taken": 2, "fp": 1, "fdiv": 14, "fload": 2, "fstore": 2, "dp": 1, "ddiv": 14}
# Cortex-M7 (ARM DDI 0489): dual issue ignored; double-precision VADD/VMUL 1-2 (2 taken),
# VDIV.F64 about 30 cycles.
M7 = dict(M4, taken=1, dp=2, ddiv=30, fdiv=14)
# Cortex-M0+ (ARM DDI 0484): single-cycle ALU and MUL (fast multiplier option), LDR/STR 2,
# taken branch 2 (1+P, P = 1), BL 3.
M0P = {"alu": 1, "mul": 1, "div": 1, "load": 2, "store": 2, "multi": 1, "multi_per_reg": 1,
       "branch": 1, "taken": 1, "fp": 1, "fdiv": 1, "fload": 2, "fstore": 2, "dp": 1, "ddiv": 1}
# A generic in-order five-stage RV32 soft-core (VexRiscv / NEORV32 class): ALU 1, load 2 (one
# load-use stall), store 1, taken branch 3, MUL 1, DIV 34; FPU: FADD/FMUL 4, FDIV 20.
RV = {"alu": 1, "mul": 1, "div": 34, "load": 2, "store": 1, "multi": 1, "multi_per_reg": 1,
      "branch": 1, "taken": 2, "fp": 4, "fdiv": 20, "fload": 2, "fstore": 1, "dp": 4, "ddiv": 20}

PROFILES = {
    "cortex-m4f": Profile("cortex-m4f", "Cortex-M4F, single-precision FPU (float32)", "arm", "float32",
                          ["-target", "thumb-freestanding-eabihf", "-mcpu=cortex_m4+vfp4d16sp", "-mfloat-abi=hard"],
                          ("arm-none-eabi-gcc", ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]),
                          "UC_CPU_ARM_CORTEX_M4", True, M4, "Cortex-M4 TRM (ARM DDI 0439) instruction timing",
                          168e6, "STM32F4 class"),
    "cortex-m7d": Profile("cortex-m7d", "Cortex-M7, double-precision FPU (float64)", "arm", "float64",
                          ["-target", "thumb-freestanding-eabihf", "-mcpu=cortex_m7+fp_armv8d16", "-mfloat-abi=hard"],
                          ("arm-none-eabi-gcc", ["-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"]),
                          "UC_CPU_ARM_CORTEX_M7", True, M7, "Cortex-M7 TRM (ARM DDI 0489), single issue assumed",
                          216e6, "STM32F76x class"),
    "cortex-m0plus": Profile("cortex-m0plus", "Cortex-M0+, no FPU (soft float)", "arm", "float32",
                             ["-target", "thumb-freestanding-eabi", "-mcpu=cortex_m0plus", "-mfloat-abi=soft"],
                             ("arm-none-eabi-gcc", ["-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft"]),
                             "UC_CPU_ARM_CORTEX_M0", False, M0P, "Cortex-M0+ TRM (ARM DDI 0484)",
                             133e6, "RP2040 class"),
    "rv32imf": Profile("rv32imf", "RV32IMF soft-core with an FPU (float32)", "riscv", "float32",
                       ["-target", "riscv32-freestanding", "-mcpu=generic_rv32+m+f", "-mabi=ilp32f"],
                       ("riscv64-unknown-elf-gcc", ["-march=rv32imf", "-mabi=ilp32f"]),
                       "UC_CPU_RISCV32_ANY", True, RV, "generic in-order 5-stage RV32 core (estimate)",
                       100e6, "a VexRiscv or NEORV32 on a mid-range FPGA"),
    "rv32imac": Profile("rv32imac", "RV32IMAC soft-core without FPU (soft float)", "riscv", "float32",
                        ["-target", "riscv32-freestanding", "-mcpu=generic_rv32+m+a+c", "-mabi=ilp32"],
                        ("riscv64-unknown-elf-gcc", ["-march=rv32imac", "-mabi=ilp32"]),
                        "UC_CPU_RISCV32_SIFIVE_E31", False, RV, "generic in-order 5-stage RV32 core (estimate)",
                        100e6, "a VexRiscv or NEORV32 on a mid-range FPGA"),
}

HARNESS = """#include "{name}.h"
{name}_t ykh_state;
volatile {name}_real_t ykh_in;
volatile {name}_real_t ykh_out;
void ykh_init(void) {{ {name}_init(&ykh_state); }}
void ykh_output(void) {{ ykh_out = {name}_output(&ykh_state); }}
void ykh_update(void) {{ {name}_update(&ykh_state, ykh_in); }}
"""


def for_design(p, design):
    """(profile, design) as a target runs them: the profile's precision (what the core runs in
    hardware or software), unless the design asks for q31, which runs on every core; the
    design copied to that precision when it differs."""
    import copy
    if design.precision == "q31":
        p = copy.copy(p)
        p.precision = "q31"
    d = design
    if d.precision != p.precision:
        d = copy.copy(design)
        d.precision = p.precision
    return p, d


def profile(name):
    if name not in PROFILES:
        raise YkgenError(f"unknown target '{name}'{did_you_mean(name, PROFILES)}; known: {', '.join(PROFILES)}")
    return PROFILES[name]


def compiler_command(p, toolchain):
    """The compiler argv prefix and its flags for a profile."""
    if toolchain == "zig":
        try:
            import ziglang  # noqa: F401
        except ImportError:
            raise YkgenError("the zig toolchain is missing: pip install ziglang (the PyPI package "
                             "bundles clang and lld for ARM and RISC-V)") from None
        return [sys.executable, "-m", "ziglang", "cc", *p.zig]
    cc, flags = p.gnu
    if shutil.which(cc) is None:
        pkg = "gcc-arm-none-eabi libnewlib-arm-none-eabi" if p.arch == "arm" else "gcc-riscv64-unknown-elf"
        raise YkgenError(f"{cc} is not on PATH (Debian: apt-get install {pkg}), or use --toolchain zig")
    return [cc, *flags]


def build_image(p, gen_dir, name, workdir, toolchain="zig", harness=None, units=()):
    """Cross-compile the regulator with the harness (HARNESS, or the text ``harness``) and the
    sources of ``units`` beside NAME.c; returns the ELF path."""
    workdir = Path(workdir)
    h = workdir / "ykh_harness.c"
    h.write_text(harness if harness is not None else HARNESS.format(name=name))
    elf = workdir / f"{name}-{p.name}.elf"
    cmd = compiler_command(p, toolchain)
    flags = COMMON + ["-fno-unwind-tables", "-fno-asynchronous-unwind-tables", "-I", str(gen_dir)]
    if toolchain == "zig":
        flags += ["-fstack-size-section", "-Wl,-e,ykh_init", "-Wl,-u,ykh_update", "-Wl,-u,ykh_output"]
        if p.has_fpu and (p.precision != "q31" or "#define YKQ_NEWTON" in (Path(gen_dir) / f"{name}.c").read_text()):
            # nothing to link from a library: without it zig does not build its compiler-rt for the
            # target first (about 15 s the first time for each target); a soft-float core needs it,
            # and so does q31's 64-bit division (fixed_point.division = "divide")
            flags.append("-nostdlib")
    else:
        flags += ["-fstack-usage", "-fno-tree-loop-distribute-patterns", "-nostdlib", "-Wl,-e,ykh_init",
                  "-Wl,-u,ykh_update", "-Wl,-u,ykh_output"]
    libs = [] if toolchain == "zig" else ["-lgcc"]
    env = dict(os.environ)
    env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(Path.home() / ".cache" / "ykgen-zig"))
    srcs = [str(Path(gen_dir) / f"{u}.c") for u in (name, *units)]
    r = subprocess.run([*cmd, *flags, str(h), *srcs, "-o", str(elf), *libs],
                       capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise YkgenError(f"compiling for {p.name} failed:\n{r.stderr.strip()}")
    return elf
