"""The sizing report: measured flash, RAM, stack, instructions and estimated cycles per sample
on each target, with bit-exactness against the reference on the same run."""
import copy
import json
import tempfile
from pathlib import Path

import numpy as np

from ..codegen import emit, verify
from ..design.assembly import coefficients
from ..analysis import simulate as sim
from .profiles import build_image, for_design, profile
from ..codegen.verify import Lockstep, Report, _dims


#: the plant orders added to the design's own for the fit of cycles against the order
PROBE_STEPS = (16, 48)
PROBE_SAMPLES = 20


def _probe_design(design, order, precision):
    """The design's settings on a random stable plant of ``order`` (a probe for the cycles at
    that order); None if no seed of a few gives a design."""
    from ..design.assembly import build
    from ..design.plant import Plant, random_stable
    for seed in range(5):
        G = random_stable(order, seed=1000 + order + seed, dt=design.plant.dt)
        cfg = copy.deepcopy(design.config)
        cfg["precision"] = precision
        cfg.setdefault("realization", {})["kind"] = design.realization
        try:
            d = build(cfg, plant=Plant("probe", G, None))
            coefficients(d)
            return d
        except Exception:  # noqa: BLE001  (a random plant the design refuses: the next seed)
            continue
    return None


def _emulated(design, p, toolchain, tmp, sub="gen"):
    """The design's C cross-compiled with the harness and loaded in the emulator: (the
    TargetRegulator, the Emulator, the generated files, the header's dimensions, the ELF)."""
    from .emulate import Emulator, TargetRegulator
    gen = Path(tmp) / sub
    emit.generate(design, gen, p.precision)
    files = emit.render(design, p.precision)
    dm = _dims(files[f"{design.name}.h"], design.name.upper())
    elf = build_image(p, gen, design.name, tmp, toolchain)
    emu = Emulator(elf, p)
    treg = TargetRegulator(emu, design.name, p.precision, dm, verify.delay_length(coefficients(design)["basis"]))
    return treg, emu, files, dm, elf


def _cycles_at(design, p, toolchain, tmp):
    """Max estimated cycles per sample of ``design`` on profile ``p`` over PROBE_SAMPLES samples
    of random measurements, and its order n."""
    treg, _, _, dm, _ = _emulated(design, p, toolchain, tmp, f"probe{design.G.n}")
    rng = np.random.default_rng(0)
    for y in 0.05 * rng.standard_normal(PROBE_SAMPLES):
        treg.update(y)      # and the command it prepares, as the firmware reads it
    cyc = np.array(treg.update_cycles) + np.array(treg.output_cycles)
    return dm["NT"], float(cyc.max())


def largest_order(design, p, toolchain, budget, fraction, n0, c0):
    """The largest plant order whose cycles fit in ``fraction`` of the period, measured: a
    first guess from a least-squares fit of the cycles at the design's order and at
    PROBE_STEPS more (a line for the modal realization, whose work grows linearly with the
    order; a parabola for the dense one), then probes at that order and around it until the
    largest order that fits and the next one that does not are both measured. Returns (that
    order, capped at the order bound, and every measured (order, cycles) point)."""
    from ..design.plant import MAX_ORDER
    limit = fraction * budget
    pts = {n0: c0}
    with tempfile.TemporaryDirectory(prefix="ykgen-probe-") as tmp:
        def cycles(order):
            """Cycles at plant order ``order`` (None when no probe designs there)."""
            if order not in pts:
                pd = _probe_design(design, order, p.precision)
                pts[order] = None if pd is None else _cycles_at(pd, p, toolchain, tmp)[1]
            return pts[order]

        for step in PROBE_STEPS:
            cycles(design.G.n + step)
        known = sorted((n, c) for n, c in pts.items() if c is not None)
        if c0 > limit:
            return 0, known
        x, yv = np.array([q[0] for q in known], float), np.array([q[1] for q in known])
        coef = np.polyfit(x, yv, 2 if design.realization == "dense" and len(known) >= 3 else 1)
        guess = max([n for n in range(1, MAX_ORDER + 1) if np.polyval(coef, n) <= limit] or [design.G.n])
        # bracket: lo fits, hi does not (or is past the bound), then bisect between them
        lo, hi = design.G.n, None
        n = max(min(guess, MAX_ORDER), lo)
        step = 4
        while hi is None:
            c = cycles(n)
            if c is not None and c <= limit:
                lo = n
                if n >= MAX_ORDER:
                    break
                n = min(n + step, MAX_ORDER)
            else:
                hi = n
                n = max(lo, n - step)
            step *= 2
        while hi is not None and hi - lo > 1:
            mid = (lo + hi) // 2
            c = cycles(mid)
            if c is not None and c <= limit:
                lo = mid
            else:
                hi = mid
    return lo, sorted((n, c) for n, c in pts.items() if c is not None)


def over_budget(rows, cycles=None, flash=None, ram=None):
    """One line for each budget a sizing row exceeds and for each row that is not bit-exact."""
    over = []
    for r in rows:
        if cycles is not None and r["cycles_estimate"]["max"] > cycles:
            over.append(f"over budget: {r['target']}: {r['cycles_estimate']['max']} cycles > budget {cycles}")
        if flash is not None and r["flash_bytes"] > flash:
            over.append(f"over budget: {r['target']}: flash {r['flash_bytes']} B > budget {flash}")
        if ram is not None and r["ram_bytes"] > ram:
            over.append(f"over budget: {r['target']}: RAM {r['ram_bytes']} B > budget {ram}")
        if not r["bit_exact"]:
            over.append(f"{r['target']}: NOT bit-exact: {r['mismatch']}")
    return over


def image_sizes(emu, prefixes):
    """(code, coefficients, library) bytes of the regulator in an image, from the symbol table:
    the functions and objects named with one of ``prefixes``, the runtime's static functions
    the compiler kept out of line (the regulator's code too), and every other function but the
    harness's (the library: soft float, compiler runtime)."""
    code = coeff = lib = 0
    for name, (val, size, typ, bind, shndx) in emu.sym_values.items():
        if not size:
            continue
        sect = emu.section_names.get(shndx, "") if isinstance(shndx, int) else ""
        if typ == "STT_FUNC":
            if name.startswith(tuple(prefixes) + ("ykrt_", "ykq_")):
                code += size
            elif not name.startswith("ykh_"):
                lib += size
        elif typ == "STT_OBJECT" and name.startswith(tuple(prefixes)) and sect.startswith((".rodata", ".data", ".text")):
            coeff += size
    return code, coeff, lib


def size_target(design, target, clock_hz=None, scenario="case1", seconds=2.0, toolchain="zig",
                fraction=0.5, fit_orders=False):
    """The sizing row of ``design`` on ``target`` at ``clock_hz`` (None: the target's own clock)."""
    p, d = for_design(profile(target), design)
    clock_hz = clock_hz or p.clock_hz
    with tempfile.TemporaryDirectory(prefix="ykgen-size-") as tmp:
        treg, emu, files, dm, elf = _emulated(d, p, toolchain, tmp)
        c = json.loads(files[f"{d.name}.json"])["coefficients"]
        ref = sim.new_regulator(d, p.precision)
        rep = Report(p.precision)
        ls = Lockstep(treg, ref, rep, f"scenario {scenario} on {target}")
        sc = sim.shortened(sim.scenario(d, scenario), seconds)
        runner = sim.fault_run if sc.faults else sim.run
        run = runner(d, sc, p.precision, on_sample=ls.step, regulator=ref)
        ls.finish()
        # sizes of the regulator alone, from the symbol table
        pre = d.name + "_"
        code, coeff, lib = image_sizes(emu, (pre,))
        state = emu.sym_values["ykh_state"][1]
        sect_size = {k: emu.sections[k]["sh_size"] for k in (".text", ".rodata", ".data", ".bss") if k in emu.sections}
        stat = emu.static_stack()
        stack_static = max([v for k, v in stat.items() if str(k).startswith(pre)] or [0])
        stack_dyn = emu.stack_used()
        fp_static = emu.static_fp_count(elf)
        mnemonics = sorted(emu.mnemonics(elf))
    upd = np.array(treg.update_counts)
    out = np.array(treg.output_counts)
    tot = upd + out
    cyc = np.array(treg.update_cycles) + np.array(treg.output_cycles)
    budget = clock_hz / d.plant.fs
    flops = emit.flop_count(c)
    N, NT = dm["N"], dm["NT"]
    fits, probes = (largest_order(d, p, toolchain, budget, fraction, NT, float(np.max(cyc))) if fit_orders
                    else (None, []))
    return {
        "target": target, "description": p.description, "precision": p.precision, "toolchain": toolchain,
        "clock_hz": clock_hz, "sample_rate_hz": d.plant.fs, "order_n": NT, "order_N": N,
        "flash_bytes": int(code + coeff + lib), "code_bytes": int(code), "coefficient_bytes": int(coeff),
        "library_bytes": int(lib), "ram_bytes": int(state), "state_bytes": int(state),
        "sections": {k: int(v) for k, v in sect_size.items()},
        "stack_static_bytes": int(stack_static), "stack_measured_bytes": int(stack_dyn),
        "samples": int(len(upd)),
        "instructions": {"min": int(tot.min()), "median": float(np.median(tot)), "max": int(tot.max()),
                         "update_max": int(upd.max()), "output_max": int(out.max())},
        "cycles_estimate": {"median": float(np.median(cyc)), "max": int(cyc.max()), "model": p.cycle_source},
        "period_fraction": float(cyc.max() / budget),
        "flops": int(flops), "instructions_per_flop": float(tot.max() / flops),
        "largest_order_n": fits, "largest_order_fraction": fraction,
        "largest_order_points": [[int(a), float(b)] for a, b in probes],
        "fp_instructions_executed": int(emu.fp_instructions), "fp_instructions_in_text": int(fp_static),
        "mnemonics": mnemonics,
        "bit_exact": rep.ok, "values_compared": rep.values,
        "mismatch": None if rep.ok else rep.mismatch.__dict__,
        "attenuation_db": run.metrics["segments"][0]["attenuation_db"],
    }


def _size_job(args):
    return size_target(*args)


def size_many(jobs, clock_hz, scenario, seconds, toolchain, fraction, fit_orders=False):
    """size_target for each (design, target), in parallel processes when the machine has more
    than one core (each job compiles, emulates and runs the reference on its own); the rows come
    back in the order of ``jobs``, and the first error is raised as it would be in sequence."""
    import os
    args = [(d, t, clock_hz, scenario, seconds, toolchain, fraction, fit_orders) for d, t in jobs]
    workers = min(len(args), os.cpu_count() or 1)
    if workers <= 1:
        return [_size_job(a) for a in args]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_size_job, args))


def _largest(r):
    from ..design.plant import MAX_ORDER
    n = r["largest_order_n"]
    if n is None:
        return "-"
    return f">= {n}" if n >= MAX_ORDER else str(n)


def markdown(rows):
    lines = ["| target | flash (code + coeff + lib) | RAM | stack static / measured | instr/sample min / median / max "
             "(update + output) | est. cycles max | % of period | flops | instr/flop | largest n | bit-exact |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        i = r["instructions"]
        lines.append(
            f"| {r['target']} ({r['precision']}, {r['clock_hz'] / 1e6:g} MHz) | {r['flash_bytes']} B ({r['code_bytes']} + {r['coefficient_bytes']} + "
            f"{r['library_bytes']}) | {r['ram_bytes']} B | {r['stack_static_bytes']} / {r['stack_measured_bytes']} B | "
            f"{i['min']} / {i['median']:.0f} / {i['max']} ({i['update_max']} + {i['output_max']}) | "
            f"{r['cycles_estimate']['max']} | {100 * r['period_fraction']:.2f} % | {r['flops']} | "
            f"{r['instructions_per_flop']:.2f} | {_largest(r)} | "
            f"{'yes' if r['bit_exact'] else 'NO'} ({r['values_compared']} values) |")
    return "\n".join(lines)
