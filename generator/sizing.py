"""The sizing report: measured flash, RAM, stack, instructions and estimated cycles per sample
on each target, with bit-exactness against the reference on the same run."""
import copy
import json
import tempfile
from pathlib import Path

import numpy as np

from . import emit, verify
from .design import coefficients
from . import simulate as sim
from .reference import Regulator
from .targets import build_image, profile
from .verify import Lockstep, Report, _dims


def _flops_at_order(coeffs, N, NT):
    """The designed flop count with the observer and T12 resized to orders N and NT (modal:
    pairs only), the rest unchanged; for the largest order that fits."""
    c = copy.deepcopy(coeffs)
    for key, n in (("observer", N), ("t12", NT)):
        c[key] = {"kind": c[key]["kind"], "n_pairs": n // 2, "n_real": n % 2, "n_dense": 0,
                  "A": np.zeros((n, n))}
    c["obs_C"] = np.zeros(N)
    c["t12_C"] = np.zeros(NT)
    return emit.flop_count(c)


def size_target(design, target, clock_hz, scenario="case1", seconds=2.0, toolchain="zig",
                fraction=0.5):
    p = profile(target)
    d = design
    if d.precision != p.precision:
        d = copy.copy(design)
        d.precision = p.precision
    with tempfile.TemporaryDirectory(prefix="ykgen-size-") as tmp:
        gen = Path(tmp) / "gen"
        emit.generate(d, gen, p.precision)
        files = emit.render(d, p.precision)
        doc = json.loads(files[f"{d.name}.json"])
        dm = _dims(files[f"{d.name}.h"], d.name.upper())
        elf = build_image(p, gen, d.name, tmp, toolchain)
        from .emulate import Emulator, TargetRegulator
        emu = Emulator(elf, p)
        c = doc["coefficients"]
        b = c["basis"]
        delay_len = verify.delay_length(b)
        treg = TargetRegulator(emu, d.name, p.precision, dm, delay_len)
        ref = Regulator(coefficients(d), p.precision)
        rep = Report(p.precision)
        ls = Lockstep(treg, ref, rep, f"scenario {scenario} on {target}")
        sc = sim.shortened(sim.scenario(d, scenario), seconds)
        runner = sim.fault_run if sc.faults else sim.run
        run = runner(d, sc, p.precision, on_sample=ls.step, regulator=ref)
        ls.finish()
        # sizes of the regulator alone, from the symbol table
        code = coeff = lib = 0
        pre = d.name + "_"
        for name, (val, size, typ, bind, shndx) in emu.sym_values.items():
            if not size:
                continue
            sect = emu.section_names.get(shndx, "") if isinstance(shndx, int) else ""
            if typ == "STT_FUNC":
                # the runtime's static functions the compiler kept out of line are the regulator's code
                if name.startswith((pre, "ykrt_")):
                    code += size
                elif not name.startswith("ykh_"):
                    lib += size
            elif typ == "STT_OBJECT" and name.startswith(pre) and sect.startswith((".rodata", ".data", ".text")):
                coeff += size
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
    cpf = float(np.max(cyc)) / flops
    nb = N - NT
    fits = NT
    while cpf * _flops_at_order(c, fits + 1 + nb, fits + 1) <= fraction * budget and fits < 2000:
        fits += 1
    if cpf * _flops_at_order(c, NT + nb, NT) > fraction * budget:
        fits = 0
        while cpf * _flops_at_order(c, fits + 1 + nb, fits + 1) <= fraction * budget:
            fits += 1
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
        "largest_order_n": int(fits), "largest_order_fraction": fraction,
        "fp_instructions_executed": int(emu.fp_instructions), "fp_instructions_in_text": int(fp_static),
        "mnemonics": mnemonics,
        "bit_exact": rep.ok, "values_compared": rep.values,
        "mismatch": None if rep.ok else rep.mismatch.__dict__,
        "attenuation_db": run.metrics["segments"][0]["attenuation_db"],
    }


def _size_job(args):
    return size_target(*args)


def size_many(jobs, clock_hz, scenario, seconds, toolchain, fraction):
    """size_target for each (design, target), in parallel processes when the machine has more
    than one core (each job compiles, emulates and runs the reference on its own); the rows come
    back in the order of ``jobs``, and the first error is raised as it would be in sequence."""
    import os
    args = [(d, t, clock_hz, scenario, seconds, toolchain, fraction) for d, t in jobs]
    workers = min(len(args), os.cpu_count() or 1)
    if workers <= 1:
        return [_size_job(a) for a in args]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_size_job, args))


def markdown(rows):
    lines = ["| target | flash (code + coeff + lib) | RAM | stack static / measured | instr/sample min / median / max "
             "(update + output) | est. cycles max | % of period | flops | instr/flop | largest n | bit-exact |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        i = r["instructions"]
        lines.append(
            f"| {r['target']} ({r['precision']}) | {r['flash_bytes']} B ({r['code_bytes']} + {r['coefficient_bytes']} + "
            f"{r['library_bytes']}) | {r['ram_bytes']} B | {r['stack_static_bytes']} / {r['stack_measured_bytes']} B | "
            f"{i['min']} / {i['median']:.0f} / {i['max']} ({i['update_max']} + {i['output_max']}) | "
            f"{r['cycles_estimate']['max']} | {100 * r['period_fraction']:.2f} % | {r['flops']} | "
            f"{r['instructions_per_flop']:.2f} | {r['largest_order_n']} | "
            f"{'yes' if r['bit_exact'] else 'NO'} ({r['values_compared']} values) |")
    return "\n".join(lines)
