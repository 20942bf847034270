"""The platform unit on a target: the six channels cross-compiled as one image, run in the
emulator on the coupled platform's scenario in lockstep with the reference, and measured as
one unit (flash, RAM, stack, instructions and estimated cycles per sample)."""
import struct
import tempfile
from pathlib import Path

import numpy as np

from ..analysis import simulate as sim
from ..targets.profiles import build_image, profile
from ..targets.sizing import image_sizes
from . import codegen
from . import run as prun
from .multi import N_CHANNELS

HARNESS = """#include "{name}.h"
{name}_t ykh_state;
volatile {name}_real_t ykh_in[{n}];
volatile {name}_real_t ykh_out[{n}];
void ykh_init(void) {{ {name}_init(&ykh_state); }}
void ykh_output(void)
{{
    {name}_real_t u[{n}];
    int i;
    {name}_output(&ykh_state, u);
    for (i = 0; i < {n}; ++i) {{ ykh_out[i] = u[i]; }}
}}
void ykh_update(void)
{{
    {name}_real_t y[{n}];
    int i;
    for (i = 0; i < {n}; ++i) {{ y[i] = ykh_in[i]; }}
    {name}_update(&ykh_state, y);
}}
"""


class _Target:
    """The emulated platform unit with PlatformRegulator's interface; counts each call."""

    def __init__(self, emu, precision):
        self.emu = emu
        self.t = np.float32 if precision == "float32" else np.float64
        self.fmt = "<f" if precision == "float32" else "<d"
        self.size = np.dtype(self.t).itemsize
        self.counts, self.cycles = [], []
        emu.paint_stack()
        emu.call("ykh_init")
        self._pending = (0, 0)

    def output(self):
        n, c = self.emu.call("ykh_output")
        self._pending = (self._pending[0] + n, self._pending[1] + c)
        return np.frombuffer(self.emu.read("ykh_out", self.size * N_CHANNELS), self.t).copy()

    def update(self, y):
        self.emu.uc.mem_write(self.emu.addr("ykh_in"), b"".join(struct.pack(self.fmt, float(v)) for v in y))
        n, c = self.emu.call("ykh_update")
        self._pending = (n, c)
        u = self.output()      # the firmware reads the prepared commands every sample
        self.counts.append(self._pending[0])
        self.cycles.append(self._pending[1])
        self._pending = (0, 0)
        return u


def size_platform(pd, target, clock_hz=None, scenario="case1", seconds=0.5, toolchain="zig"):
    p = profile(target)
    clock_hz = clock_hz or p.clock_hz
    import dataclasses
    d = pd if pd.precision == p.precision else dataclasses.replace(pd, precision=p.precision)
    from ..targets.emulate import Emulator
    with tempfile.TemporaryDirectory(prefix="ykgen-size-") as tmp:
        gen = Path(tmp) / "gen"
        codegen.generate(d, gen, p.precision)
        units = d.unit_names()
        elf = build_image(p, gen, d.name, tmp, toolchain, HARNESS.format(name=d.name, n=N_CHANNELS), units)
        emu = Emulator(elf, p)
        tgt = _Target(emu, p.precision)
        ref = prun.PlatformRegulator(d, p.precision)
        mismatch = []

        def step(k, y, reg):
            u = tgt.update(y)
            r = reg.output()
            if not mismatch and u.view(np.uint8).tobytes() != np.asarray(r, tgt.t).view(np.uint8).tobytes():
                mismatch.append(f"sample {k}: commands differ (target {u}, reference {r})")
        sc = sim.shortened(prun.scenario(d, scenario), seconds)
        run = prun.run(d, sc, p.precision, regulator=ref, on_sample=step)
        pres = tuple(f"{u}_" for u in [d.name] + units)
        code, coeff, lib = image_sizes(emu, pres)
        state = emu.sym_values["ykh_state"][1]
        stat = emu.static_stack()
        stack_static = max([v for k, v in stat.items() if str(k).startswith(pres)] or [0])
        stack_dyn = emu.stack_used()
    cyc = np.array(tgt.cycles)
    ins = np.array(tgt.counts)
    budget = clock_hz / d.fs
    return {
        "target": target, "description": p.description, "precision": p.precision, "toolchain": toolchain,
        "clock_hz": clock_hz, "sample_rate_hz": d.fs, "channels": N_CHANNELS, "units": units,
        "flash_bytes": int(code + coeff + lib), "code_bytes": int(code), "coefficient_bytes": int(coeff),
        "library_bytes": int(lib), "ram_bytes": int(state), "stack_static_bytes": int(stack_static),
        "stack_measured_bytes": int(stack_dyn), "samples": int(len(cyc)),
        "instructions": {"median": float(np.median(ins)), "max": int(ins.max())},
        "cycles_estimate": {"median": float(np.median(cyc)), "max": int(cyc.max()), "model": p.cycle_source},
        "period_fraction": float(cyc.max() / budget),
        "bit_exact": not mismatch, "mismatch": mismatch[0] if mismatch else None,
        "min_strut_suppression_db": run.metrics["min_strut_suppression_db"],
    }


def markdown(rows):
    out = ["| target | clock | flash | RAM | stack | instructions/sample (max) | cycles/sample (est., max) | "
           "of the period | bit-exact |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['target']} | {r['clock_hz'] / 1e6:g} MHz | {r['flash_bytes']} B | {r['ram_bytes']} B | "
                   f"{max(r['stack_static_bytes'], r['stack_measured_bytes'])} B | {r['instructions']['max']} | "
                   f"{r['cycles_estimate']['max']} | {100 * r['period_fraction']:.1f} % | "
                   f"{'yes' if r['bit_exact'] else 'NO'} |")
    return "\n".join(out)
