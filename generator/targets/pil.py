"""Processor-in-the-loop (``ykgen pil``): the firmware example, built for a target, runs in
unicorn as the regulator of the closed-loop simulation.

The emulator models the example's simulated board (docs/firmware.md): its memories, the
sampling timer, the interrupt controller and the converters. Every sample it raises the
timer interrupt the way the core would (Cortex-M: an exception frame on the stack and
EXC_RETURN in LR; RISC-V: mepc, mcause, mstatus and a jump to mtvec); the interrupt handler
writes the DAC, reads the ADC and returns through the core's own exception return (qemu's
EXC_RETURN detection on Cortex-M, ``mret`` on RISC-V). The main loop then runs until it is
back at its WFI.

``simulate.run`` drives the plant and calls the regulator's ``output()`` before the
sample's measurement exists. The emulation therefore pauses right after the handler's DAC
write: ``output()`` returns that command, and ``update(y)`` puts y in the ADC register and
lets the handler finish. A handler that reads the ADC before writing the DAC cannot be
served this way, and that order is reported as the error it is.

The Python reference (``ykgen.codegen.reference.Regulator``) runs alongside; every DAC value is
compared with its command as bits.
"""
import dataclasses
import os
import struct
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import YkgenError

def _examples_dir():
    """The firmware examples: shipped in the package (ykgen.firmware_examples), which in a
    checkout or an editable install is the repository's firmware_examples/."""
    import importlib.resources
    try:
        return Path(str(importlib.resources.files("ykgen.firmware_examples")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "firmware_examples"


EXAMPLES = _examples_dir()

# qemu's exception numbers, as unicorn's UC_HOOK_INTR reports them (target/arm/cpu.h)
ARM_EXCP_NAMES = {1: "undefined instruction", 2: "SVC", 3: "prefetch abort (bad fetch address)",
                  4: "data abort", 5: "IRQ", 7: "breakpoint", 17: "NOCP UsageFault (FPU disabled)",
                  18: "INVSTATE UsageFault", 22: "unaligned access"}
ARM_EXCP_EXCEPTION_EXIT = 8
RV_CAUSES = {0: "instruction address misaligned", 1: "instruction access fault", 2: "illegal instruction",
             3: "breakpoint", 4: "load address misaligned", 5: "load access fault",
             6: "store address misaligned", 7: "store access fault", 8: "ecall from U-mode",
             11: "ecall from M-mode"}

ISR_LIMIT = 2_000_000        # instructions one interrupt may take before it counts as hung
THREAD_LIMIT = 1_000_000     # main-loop instructions between two interrupts
RESET_LIMIT = 20_000_000     # from reset to the first WFI


@dataclass
class Board:
    """One simulated board: what ``bsp_sim.c`` and the linker script of an example assume."""
    example: str
    sources: tuple           # in the Makefile's link order
    linker_script: str
    entry: str
    memories: tuple          # (base, size, writable)
    clock_hz: float
    arch: str
    cpu: str                 # unicorn CPU model constant name
    adc: int
    dac: int


M4_BOARD = Board("cortex_m4f", ("app.c", "bsp_sim.c", "startup.c"), "cortex_m4f.ld", "Reset_Handler",
                 ((0x00000000, 512 * 1024, False), (0x20000000, 64 * 1024, True)), 25e6, "arm",
                 "UC_CPU_ARM_CORTEX_M4", 0x40020000, 0x40020004)
RV_BOARD = Board("riscv_softcore", ("start.S", "app.c", "bsp_sim.c"), "riscv_softcore.ld", "_start",
                 ((0x00000000, 64 * 1024, False), (0x80000000, 16 * 1024, True)), 100e6, "riscv",
                 "UC_CPU_RISCV32_ANY", 0xF0000000, 0xF0000004)
BOARDS = {
    "cortex-m4f": M4_BOARD,
    "rv32imf": RV_BOARD,
    # no F unit in the SiFive E31 model: an F instruction in the soft-float image would trap
    "rv32imac": dataclasses.replace(RV_BOARD, cpu="UC_CPU_RISCV32_SIFIVE_E31"),
}

# Cortex-M4 board registers
TIMER_BASE, TIMER_IRQ = 0x40000000, 8
SCS_BASE = 0xE000E000
NVIC_ISER0, NVIC_ICER0, SCB_VTOR, SCB_CPACR = 0xE000E100, 0xE000E180, 0xE000ED08, 0xE000ED88
# RISC-V SoC registers
CLINT_BASE = 0xFFF40000
MTIMECMP, MTIME = CLINT_BASE + 0x4000, CLINT_BASE + 0xBFF8
MCAUSE_MTI = 0x80000007


def board(target):
    if target in BOARDS:
        return BOARDS[target]
    from .profiles import PROFILES
    if target in PROFILES:
        raise YkgenError(f"no firmware example for target '{target}'; ykgen pil runs {', '.join(BOARDS)}")
    from ..errors import did_you_mean
    raise YkgenError(f"unknown target '{target}'{did_you_mean(target, BOARDS)}; ykgen pil runs {', '.join(BOARDS)}")


def example_dir(b, examples=None):
    d = Path(examples or EXAMPLES) / b.example
    if not (d / b.linker_script).exists():
        raise YkgenError(f"the firmware example '{d}' is missing (ykgen pil runs from a source checkout)")
    return d


def build_firmware(target, gen_dir, name, workdir, toolchain="zig", examples=None):
    """Compile the example for ``target`` around the regulator in ``gen_dir``, with the flags
    of its Makefile and the compiler of the target's profile; returns the ELF path.
    ``examples``: another directory of firmware examples (default: the checkout's)."""
    from .profiles import COMMON, compiler_command, profile
    b = board(target)
    p = profile(target)
    src = example_dir(b, examples)
    gen_dir, workdir = Path(gen_dir).resolve(), Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    cc = compiler_command(p, toolchain)
    ldflags = ["-T", str(src / b.linker_script), f"-Wl,-e,{b.entry}"]
    toolflags, libs = [], []
    if toolchain != "zig":
        toolflags.append("-fno-tree-loop-distribute-patterns")
        if b.arch == "riscv":
            # GCC 12's default ISA spec puts the CSR instructions in Zicsr, which -march may
            # not name without picking the wrong multilib (the example's Makefile does the same)
            toolflags.append("-misa-spec=2.2")
        ldflags += ["-nostdlib", "-nostartfiles"]
        libs = ["-lgcc"]
    cflags = COMMON + ["-ffreestanding", "-fno-builtin", "-fno-unwind-tables", "-fno-asynchronous-unwind-tables",
                       "-Wall", "-Wextra"] + toolflags
    cpp = ["-I", str(src), "-I", str(gen_dir), f"-DYK_NAME={name}", f"-DYK_UNAME={name.upper()}",
           f'-DYK_HEADER="{name}.h"']
    if "typedef int32_t" in (gen_dir / f"{name}.h").read_text():
        cpp.append("-DBSP_Q31")     # the converters exchange q31 words (bsp.h), as the Makefile sets
    env = dict(os.environ)
    env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(Path.home() / ".cache" / "ykgen-zig"))
    objs = []

    def run(cmd, what):
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if r.returncode != 0:
            raise YkgenError(f"building the {b.example} firmware for {target} failed ({what}):\n{r.stderr.strip()}")

    for s in [*b.sources, None]:
        path = gen_dir / f"{name}.c" if s is None else src / s
        # the regulator's object apart from the example's, whatever the design is called
        obj = workdir / (("gen_" if s is None else "") + path.stem + ".o")
        flags = toolflags if path.suffix == ".S" else cflags + cpp
        run([*cc, *flags, "-c", str(path), "-o", str(obj)], path.name)
        objs.append(str(obj))
    elf = workdir / "firmware.elf"
    run([*cc, *cflags, *ldflags, *objs, *libs, "-o", str(elf)], "link")
    return elf


# -- the emulated board ------------------------------------------------------------------------

class Fault(Exception):
    """Raised inside the emulation; becomes a YkgenError with the machine's context."""


@dataclass
class Access:
    sample: int        # -1: before the first interrupt
    phase: str         # "reset", "isr" or "main"
    op: str            # "R" or "W"
    register: str
    value: int
    pc: int


class Machine:
    """A firmware image on its simulated board, with the sampling interrupt raised on demand."""

    def __init__(self, elf_path, target, trace=True):
        import capstone
        import unicorn
        from elftools.elf.elffile import ELFFile
        self.target, self.b = target, board(target)
        self.U = unicorn
        with open(elf_path, "rb") as fh:
            elf = ELFFile(fh)
            symtab = elf.get_section_by_name(".symtab")
            if symtab is None:
                raise YkgenError(f"'{elf_path}' has no symbol table (stripped); build without -s")
            self.symbols = {s.name: (s["st_value"], s["st_size"]) for s in symtab.iter_symbols() if s.name}
            # the load addresses: .data sits in code memory until the startup copies it
            segs = [(s["p_paddr"], s.data()) for s in elf.iter_segments()
                    if s["p_type"] == "PT_LOAD" and s["p_filesz"]]
        if self.b.arch == "arm":
            from unicorn import arm_const as A
            self.A = A
            self.uc = unicorn.Uc(unicorn.UC_ARCH_ARM, unicorn.UC_MODE_THUMB)
            # not UC_MODE_MCLASS: that forces a Cortex-M33 whatever model is set
            self.uc.ctl_set_cpu_model(getattr(A, self.b.cpu))
            self.cs = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
            self.PC = A.UC_ARM_REG_PC
        else:
            from unicorn import riscv_const as R
            self.R = R
            self.uc = unicorn.Uc(unicorn.UC_ARCH_RISCV, unicorn.UC_MODE_RISCV32)
            self.uc.ctl_set_cpu_model(getattr(R, self.b.cpu))
            self.cs = capstone.Cs(capstone.CS_ARCH_RISCV, capstone.CS_MODE_RISCV32 | capstone.CS_MODE_RISCVC)
            self.PC = R.UC_RISCV_REG_PC
        self.cs.detail = True
        P = unicorn
        for base, size, writable in self.b.memories:
            self.uc.mem_map(base, size, P.UC_PROT_READ | P.UC_PROT_EXEC | (P.UC_PROT_WRITE if writable else 0))
        for addr, data in segs:
            if not any(base <= addr and addr + len(data) <= base + size for base, size, _ in self.b.memories):
                raise YkgenError(f"the image puts {len(data)} bytes at 0x{addr:08x}, outside the {self.b.example} "
                                 "board's memories (check the linker script)")
            self.uc.mem_write(addr, data)

        self.trace = [] if trace else None
        self.sample = -1
        self.phase = "reset"
        self.fault = None
        self.paused_at = None        # the DAC store the handler was stopped after
        self.dac_value = None        # bits written this interrupt
        self.adc_value = 0           # bits the ADC register holds
        self.adc_reads = 0
        self.fpu_enabled = self.b.arch != "arm"
        self.count = 0
        self.blocks = {}
        self.block = None
        self.until = None
        self.uc.hook_add(P.UC_HOOK_BLOCK, self._on_block)
        self.uc.hook_add(P.UC_HOOK_INTR, self._on_intr)
        self.uc.mmio_map(self.b.adc & ~0xFFF, 0x1000, self._conv_read, None, self._conv_write, None)
        if self.b.arch == "arm":
            self.timer = {"ctrl": 0, "value": 0, "reload": 0, "intstatus": 0}
            self.scs = {}
            self.uc.mmio_map(TIMER_BASE, 0x1000, self._timer_read, None, self._timer_write, None)
            self.uc.mmio_map(SCS_BASE, 0x1000, self._scs_read, None, self._scs_write, None)
        else:
            self.mtime = 0
            self.mtimecmp = 0xFFFFFFFFFFFFFFFF
            self.uc.mmio_map(CLINT_BASE, 0x10000, self._clint_read, None, self._clint_write, None)
        self.idle_pc, self.idle_size = self._find_wfi()

    # -- helpers ---------------------------------------------------------------------------
    def sym(self, name):
        if name not in self.symbols:
            raise YkgenError(f"the firmware image has no symbol '{name}'")
        return self.symbols[name][0]

    def pc(self):
        return self.uc.reg_read(self.PC) & ~1

    def _insn(self, addr):
        try:
            return next(self.cs.disasm(bytes(self.uc.mem_read(addr & ~1, 4)), addr & ~1))
        except Exception:
            return None

    def _where(self, addr):
        ins = self._insn(addr)
        what = f"{ins.mnemonic} {ins.op_str}" if ins else "(undecodable)"
        best = max(((v, n) for n, (v, s) in self.symbols.items() if (v & ~1) <= addr < (v & ~1) + max(s, 1)),
                   default=None)
        fn = f" in {best[1]}" if best else ""
        return f"0x{addr:08x}{fn}: {what}"

    def _find_wfi(self):
        addr, size = self.sym("bsp_wait_for_interrupt"), self.symbols["bsp_wait_for_interrupt"][1]
        addr &= ~1
        for ins in self.cs.disasm(bytes(self.uc.mem_read(addr, max(size, 4))), addr):
            if ins.mnemonic.split(".")[0] == "wfi":
                return ins.address, ins.size
        raise YkgenError("bsp_wait_for_interrupt has no WFI instruction: the emulator cannot find the idle point")

    def _log(self, op, register, value):
        if self.trace is not None:
            self.trace.append(Access(self.sample, self.phase, op, register, value, self.pc()))

    def _stop(self, message):
        if self.fault is None:
            self.fault = message
        self.uc.emu_stop()

    # -- instruction counting ---------------------------------------------------------------
    def _on_block(self, uc, addr, size, _):
        if addr == self.until:
            return  # the stop address: not executed
        b = self.blocks.get((addr, size))
        if b is None:
            code = bytes(uc.mem_read(addr, size))
            insns = list(self.cs.disasm(code, addr))
            if not insns:
                self._stop(f"cannot decode the instructions at 0x{addr:08x}")
                return
            fp = any(i.mnemonic.startswith("v") for i in insns) if self.b.arch == "arm" else False
            b = self.blocks[(addr, size)] = ([i.address for i in insns], fp)
        self.block = b
        self.count += len(b[0])
        if b[1] and not self.fpu_enabled:
            # the core would raise a NOCP UsageFault; unicorn's FPU is on from reset
            self._stop(f"a floating-point instruction ran with CP10/CP11 disabled in CPACR (NOCP UsageFault), in "
                       f"the block at {self._where(addr)}")

    # -- converters -------------------------------------------------------------------------
    def _conv_read(self, uc, offset, size, _):
        addr = (self.b.adc & ~0xFFF) + offset
        if addr != self.b.adc or size != 4:
            self._stop(f"read of {size} bytes at 0x{addr:08x}: not the ADC data register (32 bits at "
                       f"0x{self.b.adc:08x})")
            return 0
        self._log("R", "ADC", self.adc_value)
        if self.phase == "isr":
            if self.dac_value is None:
                self._stop("the interrupt read the ADC before it wrote the DAC: the command would wait for this "
                           "sample's measurement and the update's computation")
                return 0
            self.adc_reads += 1
        return self.adc_value

    def _conv_write(self, uc, offset, size, value, _):
        addr = (self.b.adc & ~0xFFF) + offset
        if addr != self.b.dac or size != 4:
            self._stop(f"write of {size} bytes at 0x{addr:08x}: not the DAC data register (32 bits at "
                       f"0x{self.b.dac:08x})")
            return
        value &= 0xFFFFFFFF
        self._log("W", "DAC", value)
        if self.phase != "isr":
            return
        if self.dac_value is not None:
            self._stop("the interrupt wrote the DAC twice")
            return
        self.dac_value = value
        pc = self.pc()
        ins = self._insn(pc)
        # The store has completed when this runs and the PC still names it: resuming at the
        # next instruction is exact only when nothing of the store is left to do.
        if ins is None or (self.b.arch == "arm" and (ins.writeback or ins.cc not in (0, 15))):
            self._stop(f"cannot pause after the DAC store at {self._where(pc)} (writeback or conditional)")
            return
        self.paused_at = pc + ins.size
        # the rest of this block has not run: it is counted again when the emulation resumes
        if self.block is not None:
            self.count -= sum(1 for a in self.block[0] if a > pc)
        uc.emu_stop()

    # -- Cortex-M4 board: timer and system control space ----------------------------------------
    TIMER_REGS = {0x0: "ctrl", 0x4: "value", 0x8: "reload", 0xC: "intstatus"}

    def _timer_read(self, uc, offset, size, _):
        reg = self.TIMER_REGS.get(offset)
        if reg is None:
            self._stop(f"read of an undefined timer register at 0x{TIMER_BASE + offset:08x}")
            return 0
        self._log("R", f"TIMER0.{reg.upper()}", self.timer[reg])
        return self.timer[reg]

    def _timer_write(self, uc, offset, size, value, _):
        reg = self.TIMER_REGS.get(offset)
        if reg is None:
            self._stop(f"write to an undefined timer register at 0x{TIMER_BASE + offset:08x}")
            return
        self._log("W", f"TIMER0.{'INTCLEAR' if reg == 'intstatus' else reg.upper()}", value)
        if reg == "intstatus":
            if value & 1:
                self.timer["intstatus"] = 0
        else:
            self.timer[reg] = value & 0xFFFFFFFF

    def _scs_read(self, uc, offset, size, _):
        addr = SCS_BASE + offset
        if addr == NVIC_ICER0:
            addr = NVIC_ISER0
        return self.scs.get(addr, 0)

    def _scs_write(self, uc, offset, size, value, _):
        addr = SCS_BASE + offset
        if addr == NVIC_ISER0:
            self.scs[addr] = self.scs.get(addr, 0) | value
            self._log("W", "NVIC.ISER0", value)
        elif addr == NVIC_ICER0:
            self.scs[NVIC_ISER0] = self.scs.get(NVIC_ISER0, 0) & ~value
            self._log("W", "NVIC.ICER0", value)
        else:
            self.scs[addr] = value
            if addr == SCB_CPACR:
                self.fpu_enabled = (value >> 20) & 0xF == 0xF
                self._log("W", "SCB.CPACR", value)
            elif addr == SCB_VTOR:
                self._log("W", "SCB.VTOR", value)

    # -- RISC-V SoC: the CLINT's mtime and mtimecmp ------------------------------------------
    def _clint_read(self, uc, offset, size, _):
        addr = CLINT_BASE + offset
        for base, val, name in ((MTIME, self.mtime, "MTIME"), (MTIMECMP, self.mtimecmp, "MTIMECMP")):
            if addr in (base, base + 4):
                word = (val >> (32 if addr == base + 4 else 0)) & 0xFFFFFFFF
                self._log("R", name + ("H" if addr == base + 4 else ""), word)
                return word
        return 0

    def _clint_write(self, uc, offset, size, value, _):
        addr = CLINT_BASE + offset
        value &= 0xFFFFFFFF
        if addr in (MTIMECMP, MTIMECMP + 4):
            hi = addr == MTIMECMP + 4
            self._log("W", "MTIMECMP" + ("H" if hi else ""), value)
            if hi:
                self.mtimecmp = (self.mtimecmp & 0xFFFFFFFF) | (value << 32)
            else:
                self.mtimecmp = (self.mtimecmp & ~0xFFFFFFFF) | value
        elif addr in (MTIME, MTIME + 4):
            self._stop("the firmware wrote mtime; the sampling clock must run free")

    # -- exceptions ----------------------------------------------------------------------------
    def _on_intr(self, uc, intno, _):
        if self.b.arch == "arm":
            if intno == ARM_EXCP_EXCEPTION_EXIT and self.phase == "isr":
                self._arm_exception_return()
                return
            what = ARM_EXCP_NAMES.get(intno, f"exception {intno}")
            self._stop(f"{what} at {self._where(self.pc())}")
        else:
            # unicorn reports the cause instead of taking the trap, so mcause and mepc are not
            # set; its PC may already be past the faulting instruction
            self._stop(f"trap: {RV_CAUSES.get(intno, f'cause {intno}')}, PC {self._where(self.pc())}")

    def _run(self, begin, until, limit, what):
        self.until = until
        self.fault = None
        start = self.count
        if self.b.arch == "arm":
            begin |= 1
        try:
            self.uc.emu_start(begin, until, count=limit)
        except self.U.UcError as e:
            if self.fault is None:
                self.fault = f"{e} at {self._where(self.pc())}"
        if self.fault is not None:
            raise Fault(f"{what}: {self.fault}")
        return self.count - start

    def reset(self):
        """From the reset vector to the main loop's first WFI."""
        if self.b.arch == "arm":
            A = self.A
            sp, entry = struct.unpack("<II", bytes(self.uc.mem_read(self.b.memories[0][0], 8)))
            self.uc.reg_write(A.UC_ARM_REG_MSP, sp)
            self.uc.reg_write(A.UC_ARM_REG_SP, sp)
        else:
            entry = self.b.memories[0][0]   # the SoC boots at the start of instruction memory
        n = self._run(entry, self.idle_pc, RESET_LIMIT, "from reset to the main loop")
        if self.pc() != self.idle_pc:
            raise Fault(f"the firmware did not reach its WFI within {RESET_LIMIT} instructions of reset "
                        f"(stopped at {self._where(self.pc())})")
        self.reset_count = n
        return n

    # -- the sampling interrupt -------------------------------------------------------------------
    def raise_interrupt(self, k):
        """Take the sampling interrupt at the WFI and run the handler up to its DAC write."""
        self.sample, self.phase = k, "isr"
        self.dac_value, self.adc_reads, self.paused_at = None, 0, None
        ret = self.idle_pc + self.idle_size  # an interrupt that ends a WFI returns after it
        self.isr_count = 0
        if self.b.arch == "arm":
            handler = self._arm_exception_entry(ret)
        else:
            handler = self._rv_trap_entry(ret)
        self.return_pc = ret
        self.isr_count += self._run(handler, ret, ISR_LIMIT, f"interrupt {k}")
        if self.dac_value is None:
            if self.pc() == ret:
                raise Fault(f"interrupt {k}: the handler returned without writing the DAC")
            raise Fault(f"interrupt {k}: no DAC write within {ISR_LIMIT} instructions (stopped at "
                        f"{self._where(self.pc())})")
        return self.dac_value

    def finish_interrupt(self, y_bits):
        """Give the ADC this sample's measurement, finish the handler, run the main loop to WFI."""
        k = self.sample
        self.adc_value = y_bits
        self.isr_count += self._run(self.paused_at, self.return_pc, ISR_LIMIT, f"interrupt {k}")
        if self.pc() != self.return_pc:
            raise Fault(f"interrupt {k} did not return within {ISR_LIMIT} instructions "
                        f"(stopped at {self._where(self.pc())})")
        if self.adc_reads == 0:
            raise Fault(f"interrupt {k}: the handler never read the ADC")
        self._check_rearmed(k)
        self.phase = "main"
        self.thread_count = self._run(self.return_pc, self.idle_pc, THREAD_LIMIT, f"the main loop after interrupt {k}")
        if self.pc() != self.idle_pc:
            raise Fault(f"the main loop did not come back to its WFI within {THREAD_LIMIT} instructions after "
                        f"interrupt {k} (stopped at {self._where(self.pc())})")
        return self.isr_count, self.thread_count

    def sample_rate(self):
        """The rate the firmware programmed its sampling timer to."""
        if self.b.arch == "arm":
            return self.b.clock_hz / (self.timer["reload"] + 1)
        return self.b.clock_hz / max(1, self.period)

    # Cortex-M4: exception entry and return (ARMv7-M ARM, B1.5.6 and B1.5.8)
    def _arm_exception_entry(self, ret):
        A, uc = self.A, self.uc
        t = self.timer
        if not (t["ctrl"] & 0x1 and t["ctrl"] & 0x8):
            raise Fault(f"sample {self.sample}: the sampling timer is not running with its interrupt enabled "
                        f"(TIMER0.CTRL = 0x{t['ctrl']:x})")
        if not self.scs.get(NVIC_ISER0, 0) >> TIMER_IRQ & 1:
            raise Fault(f"sample {self.sample}: IRQ {TIMER_IRQ} (the timer) is not enabled in the NVIC")
        if uc.reg_read(A.UC_ARM_REG_PRIMASK) & 1:
            raise Fault(f"sample {self.sample}: interrupts are masked (PRIMASK) at the WFI")
        t["intstatus"] = 1
        sp = uc.reg_read(A.UC_ARM_REG_SP)
        control = uc.reg_read(A.UC_ARM_REG_CONTROL)
        fpca = bool(control & 0x4)
        xpsr = uc.reg_read(A.UC_ARM_REG_XPSR)
        words = [uc.reg_read(r) for r in (A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3,
                                          A.UC_ARM_REG_R12, A.UC_ARM_REG_LR)]
        frame = 0x68 if fpca else 0x20
        align = (sp - frame) & 4      # CCR.STKALIGN: frames are 8-byte aligned
        sp = sp - frame - align
        # bit 9 tells the return to undo the alignment; bit 24 (Thumb) must be set
        stacked_xpsr = (xpsr & ~(1 << 9)) | (1 << 9 if align else 0) | (1 << 24)
        data = struct.pack("<8I", *words, ret, stacked_xpsr)
        if fpca:
            s = [uc.reg_read(getattr(A, f"UC_ARM_REG_S{i}")) for i in range(16)]
            data += struct.pack("<18I", *s, uc.reg_read(A.UC_ARM_REG_FPSCR), 0)
        uc.mem_write(sp, data)
        uc.reg_write(A.UC_ARM_REG_SP, sp)
        self.exc_return = 0xFFFFFFE9 if fpca else 0xFFFFFFF9   # thread mode, main stack
        uc.reg_write(A.UC_ARM_REG_LR, self.exc_return)
        if fpca:
            uc.reg_write(A.UC_ARM_REG_CONTROL, control & ~0x4)
        uc.reg_write(A.UC_ARM_REG_IPSR, 16 + TIMER_IRQ)
        # unicorn recomputes its cached mode flags on a CPSR write; without it the handler
        # would be translated as thread code and EXC_RETURN would not be recognized
        uc.reg_write(A.UC_ARM_REG_CPSR, uc.reg_read(A.UC_ARM_REG_CPSR))
        vtor = self.scs.get(SCB_VTOR, 0)
        handler = struct.unpack("<I", bytes(uc.mem_read(vtor + 4 * (16 + TIMER_IRQ), 4)))[0]
        if not handler & 1:
            raise Fault(f"the vector of IRQ {TIMER_IRQ} (0x{handler:08x}) is not a Thumb address")
        return handler & ~1

    def _arm_exception_return(self):
        A, uc = self.A, self.uc
        exc = (self.pc() | 1) & 0xFFFFFFFF
        if exc != self.exc_return:
            self._stop(f"the handler returned with EXC_RETURN 0x{exc:08x}, not the 0x{self.exc_return:08x} it "
                       "was entered with")
            return
        sp = uc.reg_read(A.UC_ARM_REG_SP)
        w = struct.unpack("<8I", bytes(uc.mem_read(sp, 32)))
        for r, v in zip((A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3, A.UC_ARM_REG_R12,
                         A.UC_ARM_REG_LR), w):
            uc.reg_write(r, v)
        frame = 0x20
        if not exc & 0x10:
            f = struct.unpack("<17I", bytes(uc.mem_read(sp + 32, 68)))
            for i in range(16):
                uc.reg_write(getattr(A, f"UC_ARM_REG_S{i}"), f[i])
            uc.reg_write(A.UC_ARM_REG_FPSCR, f[16])
            uc.reg_write(A.UC_ARM_REG_CONTROL, uc.reg_read(A.UC_ARM_REG_CONTROL) | 0x4)
            frame = 0x68
        sp += frame + (4 if w[7] & (1 << 9) else 0)
        uc.reg_write(A.UC_ARM_REG_SP, sp)
        uc.reg_write(A.UC_ARM_REG_XPSR, w[7] & ~(1 << 9))
        uc.reg_write(A.UC_ARM_REG_IPSR, 0)
        uc.reg_write(A.UC_ARM_REG_CPSR, uc.reg_read(A.UC_ARM_REG_CPSR))
        uc.reg_write(A.UC_ARM_REG_PC, w[6] | 1)
        self.block = None
        uc.emu_stop()

    # RISC-V: a machine timer interrupt (privileged spec, 3.1.6.1 and 3.3.2); mret is qemu's
    def _rv_trap_entry(self, ret):
        R, uc = self.R, self.uc
        ms = uc.reg_read(R.UC_RISCV_REG_MSTATUS)
        mie = uc.reg_read(R.UC_RISCV_REG_MIE)
        if not mie >> 7 & 1:
            raise Fault(f"sample {self.sample}: the machine timer interrupt is not enabled (mie.MTIE)")
        if not ms >> 3 & 1:
            raise Fault(f"sample {self.sample}: interrupts are disabled (mstatus.MIE) at the WFI")
        if self.mtimecmp == 0xFFFFFFFFFFFFFFFF:
            raise Fault(f"sample {self.sample}: mtimecmp was never set")
        self.mtime = self.mtimecmp       # the instant the interrupt becomes pending
        self.deadline = self.mtimecmp
        ms = (ms & ~((1 << 3) | (1 << 7) | (3 << 11))) | ((ms >> 3 & 1) << 7) | (3 << 11)
        uc.reg_write(R.UC_RISCV_REG_MSTATUS, ms)
        uc.reg_write(R.UC_RISCV_REG_MEPC, ret)
        uc.reg_write(R.UC_RISCV_REG_MCAUSE, MCAUSE_MTI)
        uc.reg_write(R.UC_RISCV_REG_MTVAL, 0)
        tvec = uc.reg_read(R.UC_RISCV_REG_MTVEC)
        return (tvec & ~3) + (4 * 7 if tvec & 3 == 1 else 0)

    def _check_rearmed(self, k):
        if self.b.arch == "arm":
            if self.timer["intstatus"]:
                raise Fault(f"interrupt {k} returned with the timer's interrupt flag still set: it would be taken "
                            "again at once (clear it with TIMER0.INTCLEAR)")
        elif self.mtimecmp <= self.mtime:
            raise Fault(f"interrupt {k} returned with mtimecmp <= mtime: the timer interrupt is still pending")
        elif k == 0:
            self.period = self.mtimecmp - self.deadline

    def read(self, name, nbytes, offset=0):
        return bytes(self.uc.mem_read(self.sym(name) + offset, nbytes))


# -- the firmware as the loop's regulator --------------------------------------------------------

def _bits(x):
    return int(np.asarray(x, np.float32).view(np.uint32))


def _hex(b):
    from ..codegen.verify import _hexbits
    return _hexbits(np.uint32(b).view(np.float32))


class FirmwareRegulator:
    """The firmware on its board, with the interface simulate.run drives; the reference
    regulator runs alongside, and each DAC value is compared with its command as bits."""

    def __init__(self, machine, ref, dims):
        from ..codegen.verify import LAYOUT, state_sizes
        self.m, self.ref = machine, ref
        # q31: the converters' registers hold the measurement and command words
        self.q31 = dims.get("real") == "int32_t"
        self.dims = dims
        sizes = state_sizes(dims)
        self.nq = dims["NQ"]
        self.theta_offset = 4 * sum(sizes[k] for k in LAYOUT[:LAYOUT.index("theta")])
        self.k = 0
        self.compared = self.identical = 0
        self.mismatch = None
        self.isr_counts, self.main_counts = [], []
        self.telemetry_checked = 0
        self.telemetry_mismatch = None
        self._last_snapshot = 0
        self.theta = self._theta()

    def _theta(self):
        if self.q31:
            th = np.frombuffer(self.m.read("app_regulator", 4 * self.nq, self.theta_offset), np.int32)
            return th * 2.0 ** -self.dims["F_theta"]
        return np.frombuffer(self.m.read("app_regulator", 4 * self.nq, self.theta_offset), np.float32).copy()

    def output(self):
        try:
            fw = self.m.raise_interrupt(self.k)
        except Fault as e:
            raise YkgenError(f"pil on {self.m.target}: {e}") from None
        if self.q31:
            ref = self.ref.output_word() & 0xFFFFFFFF
            self.compared += 1
            if fw == ref:
                self.identical += 1
            elif self.mismatch is None:
                self.mismatch = {"sample": self.k, "firmware": int(np.uint32(fw).view(np.int32)),
                                 "reference": int(np.uint32(ref).view(np.int32))}
            return int(np.uint32(fw).view(np.int32)) * 2.0 ** -self.dims["F_u"]
        ref = _bits(self.ref.output())
        self.compared += 1
        f_nan = np.isnan(np.uint32(fw).view(np.float32))
        r_nan = np.isnan(np.uint32(ref).view(np.float32))
        if fw == ref or (f_nan and r_nan):
            self.identical += 1
        elif self.mismatch is None:
            self.mismatch = {"sample": self.k, "firmware": _hex(fw), "reference": _hex(ref)}
        return np.uint32(fw).view(np.float32)

    def update(self, y):
        if self.q31:
            from ..codegen.fixed import word_of
            word = word_of(y, self.dims["F_y"]) & 0xFFFFFFFF
        else:
            word = _bits(np.float32(y))   # the rounding the reference applies to its measurement
        try:
            isr, main = self.m.finish_interrupt(word)
        except Fault as e:
            raise YkgenError(f"pil on {self.m.target}: {e}") from None
        self.isr_counts.append(isr)
        self.main_counts.append(main)
        self.ref.update(y)
        self.theta = self._theta()
        self._check_telemetry()
        self.k += 1

    def _check_telemetry(self):
        """A snapshot the main loop took after this interrupt holds this sample's theta."""
        raw = self.m.read("app_telemetry", 20 + 4 * self.nq)
        sample = struct.unpack_from("<I", raw)[0]
        if sample == self._last_snapshot:
            return
        self._last_snapshot = sample
        self.telemetry_checked += 1
        th = np.frombuffer(raw[20:], np.uint32)
        if self.q31:
            want = np.asarray(self.ref.th, np.int64).astype(np.int32).view(np.uint32)
        else:
            want = np.asarray(self.ref.theta, np.float32).view(np.uint32)
        if sample != self.k + 1 or not np.array_equal(th, want):
            if self.telemetry_mismatch is None:
                self.telemetry_mismatch = {"sample": self.k, "snapshot_sample": int(sample)}


def run_pil(design, target, scenario="case1", seconds=None, toolchain="zig", keep_trace=True, examples=None,
            elf=None):
    """Build the example for ``target``, run ``scenario`` with the firmware as the regulator;
    returns a dict of the metrics, the counts and the comparison (and the Machine's trace).
    ``elf``: run this image instead, built from the example and this design's generated code
    (by its Makefile or CMake, say)."""
    from ..codegen import emit
    from ..analysis import simulate as sim
    from .profiles import for_design, profile
    from ..codegen.verify import _dims
    b = board(target)
    p, d = for_design(profile(target), design)
    sc = sim.shortened(sim.scenario(design, scenario), seconds)
    example_dir(b, examples)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ykgen-pil-") as tmp:
        gen = Path(tmp) / "gen"
        emit.generate(d, gen, p.precision)
        dims = _dims((gen / f"{d.name}.h").read_text(), d.name.upper())
        if elf is None:
            elf = build_firmware(target, gen, d.name, Path(tmp) / "build", toolchain, examples)
        t_build = time.perf_counter() - t0
        m = Machine(elf, target, trace=keep_trace)
        try:
            m.reset()
        except Fault as e:
            raise YkgenError(f"pil on {target}: {e}") from None
        ref = sim.new_regulator(d, p.precision)
        reg = FirmwareRegulator(m, ref, dims)
        runner = getattr(sim, "fault_run", None) or sim.run
        t1 = time.perf_counter()
        r = runner(d, sc, p.precision, regulator=reg)
        t_run = time.perf_counter() - t1
    rate = m.sample_rate()
    if abs(rate - d.plant.fs) > 1e-3 * d.plant.fs:
        raise YkgenError(f"pil on {target}: the firmware's timer interrupts at {rate:g} Hz, the design samples at "
                         f"{d.plant.fs:g} Hz")
    isr = np.array(reg.isr_counts)
    main = np.array(reg.main_counts)
    metrics = dict(r.metrics)
    metrics["precision"] = p.precision
    out = {
        "design": d.name, "plant": d.plant.name, "target": target, "toolchain": toolchain,
        "scenario": sc.name, "seconds": sc.duration_s, "samples": int(len(isr)),
        "sample_rate_hz": rate, "board_clock_hz": b.clock_hz,
        "metrics": metrics,
        "interrupt_instructions": {"min": int(isr.min()), "median": float(np.median(isr)), "max": int(isr.max())},
        "main_loop_instructions": {"min": int(main.min()), "median": float(np.median(main)),
                                   "max": int(main.max())},
        "reset_instructions": int(m.reset_count),
        "commands_compared": reg.compared, "commands_identical": reg.identical,
        "bit_exact": reg.mismatch is None and reg.compared == len(isr), "mismatch": reg.mismatch,
        "telemetry_snapshots_checked": reg.telemetry_checked, "telemetry_mismatch": reg.telemetry_mismatch,
        "build_s": t_build, "emulation_s": t_run, "wall_s": time.perf_counter() - t0,
    }
    if keep_trace:
        out["trace"] = m.trace
    return out


def order_violations(trace):
    """Samples whose interrupt did not write the DAC before its first ADC read, from the
    trace of register accesses."""
    first = {}
    for a in trace:
        if a.phase == "isr" and a.register in ("DAC", "ADC"):
            first.setdefault(a.sample, []).append(a.register)
    return sorted(k for k, regs in first.items() if regs[0] != "DAC" or "ADC" not in regs)


def summary(r):
    i, mi = r["interrupt_instructions"], r["main_loop_instructions"]
    lines = [f"pil: {r['design']} firmware on {r['target']} ({r['toolchain']}), {r['samples']} interrupts at "
             f"{r['sample_rate_hz']:g} Hz ({r['seconds']:g} s of {r['scenario']})",
             f"  instructions per interrupt min / median / max: {i['min']} / {i['median']:.0f} / {i['max']}; "
             f"main loop between interrupts: {mi['min']} / {mi['median']:.0f} / {mi['max']}",
             f"  DAC commands compared with the reference as bits: {r['commands_compared']}, identical: "
             f"{r['commands_identical']}" + ("" if r["bit_exact"] else " -- MISMATCH")]
    if r["mismatch"]:
        mm = r["mismatch"]
        lines.append(f"  first mismatch at sample {mm['sample']}: firmware {mm['firmware']}, "
                     f"reference {mm['reference']}")
    lines.append(f"  telemetry snapshots checked against the reference theta: {r['telemetry_snapshots_checked']}"
                 + (f" -- MISMATCH at sample {r['telemetry_mismatch']['sample']}" if r["telemetry_mismatch"]
                    else ""))
    lines.append(f"  build {r['build_s']:.1f} s, emulation {r['emulation_s']:.1f} s")
    return "\n".join(lines)
