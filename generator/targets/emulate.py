"""Running a target image in unicorn: calls through the harness, instruction and estimated
cycle counts per call, stack high-water mark, and reads of the regulator's state.

Instructions are counted per basic block (UC_HOOK_BLOCK), each block decoded once with
capstone and costed with the profile's cycle model; a block that does not fall through to
the next one ended in a taken branch and pays the profile's penalty.
"""
import struct

import numpy as np

from elftools.elf.elffile import ELFFile

from ..codegen.verify import STATUS_FIELDS
from ..errors import YkgenError

#: the bytes of NAME_t's integer fields after its reals: head_r, head_v, status, adapt, then
#: the other status fields' counters (docs/firmware.md)
INT_BYTES = (3 + len(STATUS_FIELDS)) * 4

STACK_TOP = 0x2F000000
STACK_SIZE = 0x10000
RET = 0x2FF00000
PAINT = 0xA5


class Emulator:
    def __init__(self, elf_path, p):
        import unicorn
        import capstone
        self.p = p
        with open(elf_path, "rb") as fh:
            elf = ELFFile(fh)
            if elf.get_section_by_name(".symtab") is None:
                raise YkgenError(f"'{elf_path}' has no symbol table (stripped); build without -s")
            self.symbols = {s.name: s for s in elf.get_section_by_name(".symtab").iter_symbols() if s.name}
            self.segments = [(s["p_vaddr"], s["p_memsz"], s.data()) for s in elf.iter_segments() if s["p_type"] == "PT_LOAD"]
            self.sections = {s.name: s for s in elf.iter_sections()}
            ss = elf.get_section_by_name(".stack_sizes")
            self.stack_sizes_raw = ss.data() if ss is not None else b""
            self.sym_values = {s.name: (s["st_value"], s["st_size"], s["st_info"]["type"], s["st_info"]["bind"],
                                        s["st_shndx"]) for s in self.symbols.values()}
            self.section_names = {i: s.name for i, s in enumerate(elf.iter_sections())}
        uc_c = unicorn
        if p.arch == "arm":
            from unicorn import arm_const as A
            self.uc = uc_c.Uc(uc_c.UC_ARCH_ARM, uc_c.UC_MODE_THUMB)
            self.uc.ctl_set_cpu_model(getattr(A, p.cpu))
            self.cs = capstone.Cs(capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
        else:
            from unicorn import riscv_const as R
            self.uc = uc_c.Uc(uc_c.UC_ARCH_RISCV, uc_c.UC_MODE_RISCV32)
            self.uc.ctl_set_cpu_model(getattr(R, p.cpu))
            self.cs = capstone.Cs(capstone.CS_ARCH_RISCV, capstone.CS_MODE_RISCV32 | capstone.CS_MODE_RISCVC)
        self.unicorn = uc_c
        mapped = []
        for addr, size, data in self.segments:
            a, e = addr & ~0xFFF, (addr + size + 0xFFF) & ~0xFFF
            for lo, hi in mapped:  # segments may share a page
                if a < hi and e > lo:
                    a = max(a, hi)
            if e > a:
                self.uc.mem_map(a, e - a)
                mapped.append((a, e))
            self.uc.mem_write(addr, data)
        self.uc.mem_map(STACK_TOP - STACK_SIZE, STACK_SIZE)
        self.uc.mem_map(RET, 0x1000)
        if p.arch == "arm":
            self.uc.reg_write(A.UC_ARM_REG_FPEXC, 0x40000000) if p.has_fpu else None
        else:
            if p.has_fpu:
                ms = self.uc.reg_read(R.UC_RISCV_REG_MSTATUS)
                self.uc.reg_write(R.UC_RISCV_REG_MSTATUS, ms | (1 << 13))
        self.blocks = {}
        self.count = 0
        self.cycles = 0
        self.prev_end = None
        self.fp_instructions = 0
        self.uc.hook_add(uc_c.UC_HOOK_BLOCK, self._on_block)

    # -- costing --------------------------------------------------------------------------
    def _classify(self, insn):
        m = insn.mnemonic.lower().split(".")[0]
        c = self.p.cycles
        full = insn.mnemonic.lower()
        if self.p.arch == "arm":
            if m.startswith("v"):
                if m in ("vdiv", "vsqrt"):
                    return c["ddiv"] if ".f64" in full else c["fdiv"]
                if m in ("vldr",):
                    return c["fload"]
                if m in ("vstr",):
                    return c["fstore"]
                if m in ("vpush", "vpop", "vldm", "vstm", "vldmia", "vstmia", "vstmdb"):
                    return c["multi"] + c["multi_per_reg"] * max(1, insn.op_str.count(",") + 1)
                return c["dp"] if ".f64" in full else c["fp"]
            if m.startswith(("ldr", "ldrb", "ldrh", "ldrsb", "ldrsh", "ldrd")):
                return c["load"]
            if m.startswith(("str",)):
                return c["store"]
            if m in ("push", "pop", "ldm", "stm", "ldmia", "stmia", "stmdb"):
                return c["multi"] + c["multi_per_reg"] * (insn.op_str.count(",") + 1)
            if m in ("mul", "muls", "mla", "mls", "smull", "umull"):
                return c["mul"]
            if m in ("sdiv", "udiv"):
                return c["div"]
            return c["alu"]
        # RISC-V
        if m.startswith("f") and m not in ("fence",):
            if m.startswith(("flw", "fld")):
                return c["fload"]
            if m.startswith(("fsw", "fsd")):
                return c["fstore"]
            if m.startswith(("fdiv", "fsqrt")):
                return c["fdiv"]
            return c["fp"]
        if m in ("lw", "lh", "lb", "lhu", "lbu") or full.startswith(("c.lw", "c.lwsp")):
            return c["load"]
        if m in ("sw", "sh", "sb") or full.startswith(("c.sw", "c.swsp")):
            return c["store"]
        if m in ("mul", "mulh", "mulhu", "mulhsu"):
            return c["mul"]
        if m in ("div", "divu", "rem", "remu"):
            return c["div"]
        return c["alu"]

    def _is_fp(self, insn):
        m = insn.mnemonic.lower()
        if self.p.arch == "arm":
            return m.startswith("v")
        return m.startswith("f") and not m.startswith("fence")

    def _decode(self, addr, size):
        code = bytes(self.uc.mem_read(addr, size))
        n = cyc = fp = 0
        for insn in self.cs.disasm(code, addr):
            n += 1
            cyc += self._classify(insn)
            fp += self._is_fp(insn)
        if n == 0:
            raise YkgenError(f"emulator: cannot decode the instructions at 0x{addr:08x}")
        return n, cyc, fp

    def _on_block(self, uc, addr, size, _):
        b = self.blocks.get((addr, size))
        if b is None:
            b = self.blocks[(addr, size)] = self._decode(addr, size)
        self.count += b[0]
        self.cycles += b[1]
        self.fp_instructions += b[2]
        if self.prev_end is not None and self.prev_end != addr:
            self.cycles += self.p.cycles["taken"]
        self.prev_end = addr + size

    def static_fp_count(self, elf_path):
        """Floating-point instructions anywhere in .text, by disassembly (a soft-float image
        must have none)."""
        with open(elf_path, "rb") as fh:
            sec = ELFFile(fh).get_section_by_name(".text")
            code, base = sec.data(), sec["sh_addr"]
        self.cs.skipdata = True
        n = sum(self._is_fp(i) for i in self.cs.disasm(code, base))
        self.cs.skipdata = False
        return n

    def mnemonics(self, elf_path):
        with open(elf_path, "rb") as fh:
            sec = ELFFile(fh).get_section_by_name(".text")
            code, base = sec.data(), sec["sh_addr"]
        self.cs.skipdata = True
        out = {i.mnemonic for i in self.cs.disasm(code, base)}
        self.cs.skipdata = False
        return out

    # -- calls and memory ------------------------------------------------------------------
    def addr(self, name):
        if name not in self.sym_values:
            raise YkgenError(f"the image has no symbol '{name}'")
        return self.sym_values[name][0]

    def call(self, name):
        """Run one harness function; returns (instructions, estimated cycles)."""
        uc = self.unicorn
        self.count = self.cycles = 0
        self.prev_end = None
        entry = self.addr(name)
        if self.p.arch == "arm":
            from unicorn import arm_const as A
            self.uc.reg_write(A.UC_ARM_REG_SP, STACK_TOP - 8)
            self.uc.reg_write(A.UC_ARM_REG_LR, RET | 1)
            begin = entry | 1
        else:
            from unicorn import riscv_const as R
            self.uc.reg_write(R.UC_RISCV_REG_SP, STACK_TOP - 16)
            self.uc.reg_write(R.UC_RISCV_REG_RA, RET)
            begin = entry
        try:
            self.uc.emu_start(begin, RET, count=10_000_000)
        except uc.UcError as e:
            pc = self.uc.reg_read(uc.arm_const.UC_ARM_REG_PC if self.p.arch == "arm" else uc.riscv_const.UC_RISCV_REG_PC)
            try:
                ins = next(self.cs.disasm(bytes(self.uc.mem_read(pc & ~1, 4)), pc & ~1))
                what = f"{ins.mnemonic} {ins.op_str}"
            except Exception:
                what = "(undecodable)"
            raise YkgenError(f"emulator fault on {self.p.name} in {name}: {e} at 0x{pc:08x}: {what}") from None
        # the return to the caller is a taken branch; emulation stops before a block there
        self.cycles += self.p.cycles["taken"]
        return self.count, self.cycles

    def write_real(self, name, value, precision):
        fmt = {"float32": "<f", "float64": "<d", "q31": "<i"}[precision]
        self.uc.mem_write(self.addr(name), struct.pack(fmt, value))

    def read(self, name, nbytes, offset=0):
        return bytes(self.uc.mem_read(self.addr(name) + offset, nbytes))

    def paint_stack(self):
        self.uc.mem_write(STACK_TOP - STACK_SIZE, bytes([PAINT]) * STACK_SIZE)

    def stack_used(self):
        mem = bytes(self.uc.mem_read(STACK_TOP - STACK_SIZE, STACK_SIZE))
        for i, b in enumerate(mem):
            if b != PAINT:
                return STACK_SIZE - i - 8  # below the initial SP, less the 8 bytes above it
        return 0

    def static_stack(self):
        """Per-function stack sizes from .stack_sizes (address, ULEB128 size), by name."""
        by_addr = {v[0] & ~1: k for k, v in self.sym_values.items() if v[2] == "STT_FUNC"}
        out, data, i = {}, self.stack_sizes_raw, 0
        while i + 4 <= len(data):
            addr = struct.unpack_from("<I", data, i)[0]
            i += 4
            val = shift = 0
            while True:
                b = data[i]
                i += 1
                val |= (b & 0x7F) << shift
                shift += 7
                if not b & 0x80:
                    break
            out[by_addr.get(addr & ~1, hex(addr))] = val
        return out


class TargetRegulator:
    """The emulated regulator with the interface verify.Lockstep uses."""

    def __init__(self, emu, name, precision, dm, delay_len):
        self.emu, self.name, self.precision = emu, name, precision
        self.t = {"float32": np.float32, "float64": np.float64, "q31": np.int32}[precision]
        self.q31 = precision == "q31"
        self.dm, self.delay_len = dm, delay_len
        self.update_counts, self.update_cycles = [], []
        self.output_counts, self.output_cycles = [], []
        emu.paint_stack()
        emu.call("ykh_init")

    def output(self):
        n, c = self.emu.call("ykh_output")
        self.output_counts.append(n)
        self.output_cycles.append(c)
        u = np.frombuffer(self.emu.read("ykh_out", np.dtype(self.t).itemsize), self.t)[0]
        return int(u) * 2.0 ** -self.dm["F_u"] if self.q31 else u

    def update(self, y):
        if self.q31:
            from ..codegen.fixed import word_of
            self.emu.write_real("ykh_in", word_of(y, self.dm["F_y"]), self.precision)
        else:
            self.emu.write_real("ykh_in", float(y), self.precision)
        n, c = self.emu.call("ykh_update")
        self.update_counts.append(n)
        self.update_cycles.append(c)
        self.output()  # the firmware reads the prepared command every sample

    def raw_state(self, nbytes):
        raw = self.emu.read("ykh_state", nbytes + INT_BYTES + (4 if self.q31 else 0))
        vec = np.frombuffer(raw[:nbytes], self.t)
        ints = struct.unpack_from("<iiIi" + "I" * (len(STATUS_FIELDS) - 1 + self.q31), raw, nbytes)
        return vec, ints[:2], ints[2:3] + ints[4:]
