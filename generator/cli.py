"""The ``ykgen`` command line. A user's mistake prints one line naming the problem and exits 2;
nothing is half-written and no file ykgen did not write is replaced (ykgen.outputs)."""
import argparse
import json
import math
import signal
import sys
from pathlib import Path


from .errors import YkgenError


def _write_json(path, kind, doc):
    from . import __version__
    from .outputs import write_file
    write_file(path, json.dumps({"ykgen": __version__, "output": kind, **doc}, indent=2) + "\n", kind)


def _check_json(path, kind):
    """Fail before any work when the JSON target cannot be written or is not ykgen's own."""
    from .outputs import check_file
    check_file(path, kind)


def _platform(d):
    """The platform commands' module when ``d`` is a platform design, else None."""
    from .platform import commands
    if not commands.is_platform(d):
        return None
    if getattr(d, "precision", None) == "q31":
        raise YkgenError("precision q31 takes a single-channel design; the platform runs in float32 or float64")
    return commands


def _float_only(d, command):
    """Refuse q31 in a command that runs the float reference only."""
    if getattr(d, "precision", None) == "q31":
        raise YkgenError(f"ykgen {command} runs in float32 or float64, and this design's precision is q31: "
                         "pass --precision float32 (generate, verify, simulate, size, pil and ranges take q31)")
    return d


def _single(d, command):
    """Refuse a platform design in a command that takes one channel."""
    if _platform(d):
        _platform(d).unsupported(command)
    return d


def _positive(value, option, integer=False, at_most=None, zero_ok=False):
    """Check a numeric option; its message names the option."""
    ok = math.isfinite(value) and (value >= 0 if zero_ok else value > 0)
    if not ok:
        raise YkgenError(f"{option} must be {'non-negative' if zero_ok else 'positive'} and finite, got {value:g}")
    if at_most is not None and value > at_most:
        raise YkgenError(f"{option} must be at most {at_most:g}, got {value:g}")


def cmd_examples(args):
    from .design.assembly import EXAMPLES, example_text
    if args.name:
        sys.stdout.write(example_text(args.name))
        return 0
    w = max(map(len, EXAMPLES))
    for k, v in EXAMPLES.items():
        print(f"{k:<{w}}  {v}")
    return 0


def _overrides(args):
    ov = {}
    if getattr(args, "precision", None):
        ov["precision"] = args.precision
    return ov


def cmd_design(args):
    from .design.assembly import load_design
    from .analysis.report_text import design_summary
    from .design.assembly import coefficients
    from .design import uncertainty
    d = load_design(args.design, _overrides(args))
    if _platform(d):
        return _platform(d).design(args, d)
    coefficients(d)   # the realizations `generate` needs: a design it would refuse is refused here
    print(design_summary(d))
    res = uncertainty.check(d)
    if res is not None:
        print(uncertainty.summary(d, res))
        return 0 if res["met"] else 1
    return 0


def cmd_simulate(args):
    from .design.assembly import load_design
    from .analysis import simulate as sim
    _check_json(args.json, "simulate")
    d = load_design(args.design, _overrides(args))
    if _platform(d):
        return _platform(d).simulate(args, d, _write_json)
    if args.true_plant:
        d = sim.on_plant(d, _single(load_design(args.true_plant), "simulate --true-plant").plant,
                         f"the true plant ({args.true_plant})")
    names = sim.expand_names(d, args.scenario or sim.scenario_names(d))
    scenarios = [sim.scenario(d, n) for n in names]  # all checked before any runs
    make = None
    if args.engine == "c":
        from .codegen.verify import compiled
        make = compiled(d)
    results = []
    for sc in scenarios:
        r = sim.fault_run(d, sc, make_regulator=make)
        m = dict(r.metrics)
        m["precision"] = d.precision
        results.append(m)
        print(_format_metrics(d, m))
    if args.json:
        _write_json(args.json, "simulate", {"design": d.name, "plant": d.plant.name, "precision": d.precision,
                                            "sample_rate_hz": d.plant.fs, "scenarios": results})
    return 0


def cmd_robustness(args):
    from .design.assembly import load_design
    from .analysis import mismatch
    from .codegen.verify import compiled
    _check_json(args.json, "robustness")
    if args.plot:
        from .outputs import check_new_or_own
        if not args.plot.endswith(".png"):
            raise YkgenError(f"--plot: '{args.plot}' must be a .png file")
        check_new_or_own(args.plot)
    d = _float_only(_single(load_design(args.design, _overrides(args)), "robustness"), "robustness")
    if args.closed_loop and d.supervisor is None:
        raise YkgenError("--closed-loop compares the loop with and without the supervisor: this design has "
                         "[supervisor] enabled = false")
    make = compiled(d) if args.engine == "c" or args.closed_loop else None
    rows, n_theta = mismatch.robustness_map(d, make if args.engine == "c" else None)
    print(f"design {d.name}: the loop on a true plant that differs from the model; 'frozen' is the worst of the "
          f"{n_theta} theta values the adaptation reaches on case one and case two (no supervisor)")
    if args.closed_loop:
        import dataclasses
        mismatch.closed_loop(d, rows, make, compiled(dataclasses.replace(d, supervisor=None)))
        print(f"closed loop: case two on each true plant, the worst 1 s window after the first second over the "
              f"central loop alone's (more than {mismatch.OVER_DB:g} dB: worse than no adaptation)")
    print(mismatch.markdown(rows))
    if args.plot:
        mismatch.plot(rows, args.plot)
    if args.json:
        _write_json(args.json, "robustness", {"design": d.name, "thetas": n_theta, "rows": rows})
    return 0


def _format_metrics(d, m):
    lines = [f"scenario {m['scenario']} ({d.plant.name}, {d.precision}, noise std {m['noise_std']:g}):"]
    lines.append("  | tones (Hz) | sigma off | sigma on | 20 lg(On/Off) | min tone suppression | "
                 "max amplification | response |")
    lines.append("  |---|---|---|---|---|---|---|")
    for s in m["segments"]:
        tones = ", ".join(f"{t:g}" for t in s["tones_hz"])
        lines.append(
            f"  | {tones} | {s['sigma_off']:.4f} | {s['sigma_on']:.4f} | {s['attenuation_db']:.2f} dB | "
            f"{s['min_tone_suppression_db']:.1f} dB | {s['max_amplification_db']:.1f} dB at "
            f"{s['max_amplification_hz']:.0f} Hz | {s['response_time_s']:.3f} s |")
    for i, seg in enumerate(m["segments"]):
        if "recovery_s" in seg:
            lines.append(f"  change {i} ({seg['start_s']:g} s): within 1 dB of a run that had these tones from its "
                         f"start {seg['recovery_s']:.3f} s after the change")
    for f in m.get("recovery", []):
        lines.append(f"  {f['kind']} fault {f['start_s']:g}-{f['end_s']:g} s: back within 1 dB of the fault-free "
                     f"run {f['recovery_s']:.3f} s after its end")
    steps = f", supervisor steps {m['supervisor_steps']}" if "supervisor_steps" in m else ""
    lines.append(f"  max |theta| {m['max_abs_theta']:.2f}, max |u| {m['max_abs_u']:.3f}{steps}")
    return "\n".join(lines)


def _design_overrides(args):
    ov = _overrides(args)
    if getattr(args, "prefix", None) is not None:
        from .config import _prefix
        try:
            _prefix(args.prefix, None)
        except YkgenError as e:
            raise YkgenError(f"--prefix: {e.problem}") from None
        ov["name"] = args.prefix
    return ov


def cmd_generate(args):
    from .design.assembly import load_design
    from .codegen import emit
    from .outputs import check_dir
    check_dir(Path(args.output), "generate", "the generated code")  # before any work
    from .design import uncertainty
    d = load_design(args.design, _design_overrides(args))
    if _platform(d):
        return _platform(d).generate(args, d)
    res = uncertainty.check(d)
    if res is not None and not res["met"]:
        # like a budget that is not met: the run fails, and nothing is written
        print("not generated: the design does not hold its stated uncertainty: " + uncertainty.failure(res))
        return 1
    files = emit.generate(d, args.output)
    print(f"wrote {len(files)} files to {args.output}: {', '.join(files)}")
    return 0


def cmd_verify(args):
    from .design.assembly import load_design
    from .codegen import emit
    from .codegen import verify as ver
    from .analysis import simulate as sim
    _check_json(args.json, "verify")
    _positive(args.random, "--random", at_most=ver.MAX_RANDOM_RUNS, zero_ok=True)
    _positive(args.random_samples, "--random-samples", at_most=ver.MAX_RANDOM_SAMPLES)
    matrix_wanted = bool(args.matrix or args.cc or args.cflags)
    if matrix_wanted:
        from .codegen.matrix import compilers
        found = compilers()
        for c in args.cc or []:
            if c not in found:
                raise YkgenError(f"--cc {c}: not found (known: gcc, clang, zig; found here: {', '.join(found) or 'none'})")
    ov = _design_overrides(args)
    precisions = None
    if args.precision == "both":
        ov.pop("precision", None)
        precisions = ["float32", "float64"]
    d = load_design(args.design, ov)
    if _platform(d):
        if matrix_wanted or args.scenario:
            raise YkgenError("a platform is verified on case one, case two and random sequences; --matrix, --cc, "
                             "--cflags and --scenario take a single-channel design")
        return _platform(d).verify(args, d, _write_json)
    scen = sim.expand_names(d, args.scenario or sim.scenario_names(d))
    for n in scen:
        sim.scenario(d, n)  # unknown names fail before any work
    doc = {"design": d.name, "plant": d.plant.name, "precisions": [], "files": [], "ok": True}
    if args.against:
        against = Path(args.against)
        prec = ver.check_against(against, d.name, lambda p: emit.serialize(d, p), lambda p: emit.render(d, p), doc)
        precisions = [prec]
        dirs = {prec: against}
    else:
        precisions = precisions or [d.precision]
        dirs = {}
    tmp_root = None
    try:
        for prec in precisions:
            if prec not in dirs:
                import tempfile
                tmp_root = tmp_root or tempfile.mkdtemp(prefix="ykgen-gen-")
                dirs[prec] = Path(tmp_root) / prec
                emit.generate(d, dirs[prec], prec)
            if matrix_wanted:
                doc["ok"] = _verify_matrix(args, d, dirs[prec], prec, scen, doc) and doc["ok"]
                continue
            rep = ver.verify_dir(d, dirs[prec], prec, scen, args.random, args.random_samples)
            entry = {"precision": prec, "ok": rep.ok, "runs": rep.runs, "values_compared": rep.values,
                     "mismatch": None if rep.ok else rep.mismatch.__dict__}
            doc["precisions"].append(entry)
            doc["ok"] = doc["ok"] and rep.ok
            samples = sum(r["samples"] for r in rep.runs)
            print(f"{prec}: {len(rep.runs)} runs, {samples} samples, {rep.values} values compared as bits: "
                  + ("all identical" if rep.ok else "MISMATCH"))
            for r in rep.runs:
                print(f"  {r['run']}: {r['samples']} samples, {r['values']} values")
            if not rep.ok:
                m = rep.mismatch
                where = "after init" if m.sample < 0 else f"after update {m.sample}"
                print(f"  first mismatch: {m.run}, {where}, state '{m.field}'[{m.index}]: "
                      f"reference {m.reference}, C {m.c}")
    finally:
        if tmp_root:
            import shutil
            shutil.rmtree(tmp_root, ignore_errors=True)
    if args.json:
        _write_json(args.json, "verify", doc)
    return 0 if doc["ok"] else 1


def _verify_matrix(args, d, directory, prec, scen, doc):
    """The compiler and flag matrix on the inputs of the usual proof; True when all identical."""
    import tempfile
    from .codegen import matrix
    seqs = matrix.record(d, prec, _dims_of(directory, d.name), scen, args.random, args.random_samples)
    with tempfile.TemporaryDirectory(prefix="ykgen-matrix-") as wd:
        rows = matrix.run_matrix(d, directory, prec, seqs, args.cc, args.cflags, wd)
    samples = sum(len(q.ys) for q in seqs)
    print(f"{prec}: {len(rows)} builds, each on {len(seqs)} runs of {samples} samples, every state compared as bits")
    print(matrix.markdown(rows))
    ok = all(r["ok"] for r in rows)
    doc["matrix"] = doc.get("matrix", []) + [dict(r, precision=prec) for r in rows]
    print("all identical" if ok else "NOT identical on every build: see the rows above")
    return ok


def _dims_of(directory, name):
    from .codegen.verify import _dims
    return _dims((Path(directory) / f"{name}.h").read_text(), name.upper())


def cmd_size(args):
    from .design.assembly import load_design
    from .targets import sizing
    from .targets.profiles import PROFILES
    from .targets import rtl
    if args.list_targets:
        w = max(map(len, PROFILES))
        for k, p in PROFILES.items():
            print(f"{k:<{w}}  {p.description}; {p.clock_hz / 1e6:g} MHz ({p.clock_source}); cycle model: "
                  f"{p.cycle_source}")
        why = rtl.missing()
        print(f"{rtl.TARGET:<{w}}  {rtl.DESCRIPTION}; {rtl.CLOCK_HZ / 1e6:g} MHz; cycles counted on the RTL"
              + (f" (not available here: {why})" if why else ""))
        return 0
    _check_json(args.json, "size")
    targets = args.target or ["cortex-m4f"]
    from .targets.profiles import profile
    want_rtl = rtl.TARGET in targets
    targets = [t for t in targets if t != rtl.TARGET]
    for t in targets:
        profile(t)  # unknown names fail before any work
    if want_rtl and rtl.missing():
        raise YkgenError(f"--target {rtl.TARGET}: {rtl.missing()}; the other targets need neither")
    if args.clock_hz is not None:
        _positive(args.clock_hz, "--clock-hz", at_most=1e11)
    _positive(args.fraction, "--fraction", at_most=1.0)
    _positive(args.seconds, "--seconds", at_most=3600.0)
    for opt in ("budget_cycles", "budget_flash", "budget_ram"):
        if getattr(args, opt) is not None:
            _positive(getattr(args, opt), "--" + opt.replace("_", "-"))
    d = load_design(args.design, _design_overrides(args))
    if _platform(d):
        if want_rtl:
            raise YkgenError(f"--target {rtl.TARGET} takes a single-channel design")
        return _platform(d).size(args, d, targets or ["cortex-m4f"], _write_json)
    if want_rtl and not targets:
        return _size_rtl(args, d, rtl, None)
    jobs = [(d, t) for t in targets]
    if d.realization == "modal" and not args.no_compare:
        # the same design in the dense realization, on the first target, for comparison
        ov = dict(_design_overrides(args))
        ov["realization.kind"] = "dense"
        jobs.append((load_design(args.design, ov), targets[0]))
    rows = sizing.size_many(jobs, args.clock_hz, args.scenario, args.seconds, args.toolchain, args.fraction,
                            args.fit_orders)
    compare = None
    if len(rows) > len(targets):
        compare = rows.pop()
        compare["target"] = f"{targets[0]}, dense"
    if not args.target:
        print("target cortex-m4f (the default; choose with --target, see --list-targets)")
    clocks = ", ".join(f"{r['target']} {r['clock_hz'] / 1e6:g} MHz" for r in rows)
    print(f"design {d.name} ({d.plant.name}, {d.plant.fs:g} Hz, {d.realization}), clock {clocks}, "
          f"{rows[0]['samples']} samples of scenario {args.scenario}; cycles are estimates from each core's "
          "documented instruction timings")
    print(sizing.markdown(rows + ([compare] if compare else [])))
    if compare:
        ratio = compare["instructions"]["max"] / rows[0]["instructions"]["max"]
        print(f"the modal realization runs {ratio:.2f} x fewer instructions a sample than the dense one on {targets[0]}")
    over = sizing.over_budget(rows, args.budget_cycles, args.budget_flash, args.budget_ram)
    for line in over:
        print(line)
    doc = {"design": d.name, "targets": rows, "dense_comparison": compare, "ok": not over}
    if want_rtl:
        return _size_rtl(args, d, rtl, doc) or (1 if over else 0)
    if args.json:
        _write_json(args.json, "size", doc)
    return 1 if over else 0


def _size_rtl(args, d, rtl, doc):
    """The RTL soft-core's cycles beside the rv32imac estimate (docs/sizing.md)."""
    samples = max(2, min(rtl.MAX_SAMPLES, int(round(args.seconds * d.plant.fs))))
    clock = args.clock_hz or rtl.CLOCK_HZ
    r = rtl.compare(d, args.scenario, samples, clock, args.toolchain)
    print(rtl.summary(r, args.scenario))
    ok = r["bit_exact"] and (args.budget_cycles is None or r["cycles_max"] <= args.budget_cycles)
    if not r["bit_exact"]:
        print(f"{rtl.TARGET}: NOT bit-exact: {r['mismatch']}")
    elif not ok:
        print(f"over budget: {rtl.TARGET}: {r['cycles_max']} cycles > budget {args.budget_cycles}")
    doc = doc or {"design": d.name, "targets": [], "dense_comparison": None, "ok": True}
    doc["rtl"] = r
    doc["ok"] = doc["ok"] and ok
    if args.json:
        _write_json(args.json, "size", doc)
    return 0 if doc["ok"] else 1


def cmd_ranges(args):
    from .design import load_design
    from .analysis import ranges
    _check_json(args.json, "ranges")
    if args.seconds is not None:
        _positive(args.seconds, "--seconds", at_most=3600.0)
    d = _single(load_design(args.design, _overrides(args)), "ranges")
    from .analysis import simulate as sim
    if d.precision == "q31":
        return _ranges_q31(args, d)
    names = sim.expand_names(d, args.scenario) if args.scenario else None
    for n in names or []:
        sim.scenario(d, n)  # unknown names fail before any work
    doc = ranges.analyse(d, names, seconds=args.seconds)
    print(f"design {d.name}: each signal's analytic bound, its largest value over {', '.join(doc['scenarios'])} and "
          f"random sequences at the measurement limit (float64 reference), and the signed 32-bit format that holds it")
    print(ranges.markdown(doc))
    if args.json:
        _write_json(args.json, "ranges", doc)
    return 0


def _ranges_q31(args, d):
    """The q31 plan's formats: what ``generate --precision q31`` emits."""
    from .codegen import fixed
    if args.scenario or args.seconds is not None:
        raise YkgenError("--precision q31 shows the formats the q31 code uses, from the design's scenarios and "
                         "fault scenarios: --scenario and --seconds do not apply")
    P = fixed.plan(d)
    print(f"design {d.name}, q31: each signal's bound (analytic, or 4 x its largest value over "
          f"{', '.join(P['scenarios'])} where that is 16 x tighter), its format (Qm.n, n fraction bits), and the "
          f"headroom of that format over the largest value simulated; division: {P['division']}")
    print(fixed.markdown(P))
    if args.json:
        _write_json(args.json, "ranges", {"design": d.name, "precision": "q31", "division": P["division"],
                                          "scenarios": P["scenarios"], "signals": fixed.table(P)})
    return 0


def cmd_report(args):
    from .design.assembly import load_design
    from .analysis import report
    from .outputs import check_dir
    if args.segment_seconds is not None:
        _positive(args.segment_seconds, "--segment-seconds", at_most=3600.0)
    check_dir(Path(args.output), "report", "the report")  # before any work
    d = load_design(args.design, _overrides(args))
    _float_only(d, "report")
    if _platform(d):
        from .platform import report as platform_report
        from .platform.proof import compiled
        doc = platform_report.build(d, args.output, make=compiled(d), segment_s=args.segment_seconds)
        print(f"wrote {args.output}/report.html and report.md with {len(doc['figures'])} figures")
        return 0
    # a progress bar is for a person watching: none in a log or a pipe
    doc = report.build(d, args.output, segment_s=args.segment_seconds, progress=not args.quiet and sys.stderr.isatty())
    print(f"wrote {args.output}/report.html and report.md with {len(doc['figures'])} figures")
    return 0


def cmd_pil(args):
    from .design.assembly import load_design
    from .targets import pil
    _check_json(args.json, "pil")
    if args.seconds is not None:
        _positive(args.seconds, "--seconds", at_most=3600.0)
    pil.board(args.target)  # unknown names fail before any work
    d = _single(load_design(args.design, _design_overrides(args)), "pil")
    r = pil.run_pil(d, args.target, args.scenario, args.seconds, args.toolchain, keep_trace=False)
    print(_format_metrics(d, r["metrics"]))
    print(pil.summary(r))
    if args.json:
        _write_json(args.json, "pil", r)
    return 0 if r["bit_exact"] and not r["telemetry_mismatch"] else 1


PREFIX_HELP = ("the C prefix of every generated name and file (default: the design's name; lowercase "
               "letters, digits and _, docs/design-file.md)")


DESIGN_HELP = "a design file (.toml) or a built-in example's name (default: strut; see ykgen examples)"
PRECISION_HELP = "the working type (default: the design file's precision, else float32)"
#: q31 is the fixed-point precision (docs/fixed-point.md)
ALL_PRECISIONS = ("float32", "float64", "q31")
SCENARIO_HELP = ("scenario name (repeatable; default: case1, case2 and the design's own; \"faults\": every "
                 "fault scenario)")


def _design_args(s, precision=("float32", "float64"), prefix=False):
    s.add_argument("design", nargs="?", default="strut", help=DESIGN_HELP)
    s.add_argument("--precision", choices=precision, help=PRECISION_HELP)
    if prefix:
        s.add_argument("--prefix", help=PREFIX_HELP)


def _json_arg(s, what):
    s.add_argument("--json", metavar="FILE", help=f"also write {what} as JSON to FILE (a new file, or an earlier "
                                                  "JSON report of the same command)")


def _command(sub, name, func, text):
    s = sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")
    s.set_defaults(func=func)
    return s


def build_parser():
    from . import __version__
    from .targets.profiles import PROFILES
    p = argparse.ArgumentParser(prog="ykgen", description="Adaptive Youla-Kucera vibration regulators: design "
                                "in Python, fixed-size C99 out, proven bit for bit against the reference.")
    p.add_argument("--version", action="version", version=f"ykgen {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    e = _command(sub, "examples", cmd_examples, "list the built-in examples, or print one's design file")
    e.add_argument("name", nargs="?", help="an example's name: print its design file")
    s = _command(sub, "design", cmd_design, "print the design: poles, theta*, sensitivity peaks, robustness")
    _design_args(s)
    s = _command(sub, "simulate", cmd_simulate, "simulate scenarios in closed loop and print the metrics")
    _design_args(s, ALL_PRECISIONS)
    s.add_argument("--scenario", action="append", help=SCENARIO_HELP)
    s.add_argument("--true-plant", metavar="DESIGN",
                   help="simulate on this design's plant (a built-in name or a design file) instead of the "
                        "design's own model: e.g. a design from an identified model on the structure it came from")
    s.add_argument("--engine", choices=("reference", "c"), default="reference",
                   help="what runs the regulator: the Python reference (default), or the generated C compiled "
                        "on this host, which gives the same bits (ykgen verify checks them) many times faster")
    _json_arg(s, "the metrics")
    s = _command(sub, "robustness", cmd_robustness,
                 "map where the loop holds on true plants that differ from the design model")
    _design_args(s)
    s.add_argument("--engine", choices=("reference", "c"), default="reference",
                   help="what runs the regulator for the theta values reached (as for simulate)")
    s.add_argument("--closed-loop", action="store_true",
                   help="also run case two on each true plant with and without the supervisor (the generated C "
                        "compiled on this host) and compare it with the central loop alone")
    s.add_argument("--plot", metavar="FILE", help="also plot the map to FILE (a new .png)")
    _json_arg(s, "the map")
    g = _command(sub, "generate", cmd_generate, "emit the C99 regulator (NAME.h, NAME.c, ykrt.h, NAME.json, ...)")
    _design_args(g, ALL_PRECISIONS, prefix=True)
    g.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output directory: new, empty, or an unchanged earlier output of ykgen generate "
                        "(replaced whole; docs/generate.md)")
    v = _command(sub, "verify", cmd_verify, "compile the emitted C and compare it with the reference, bit for bit")
    _design_args(v, ALL_PRECISIONS + ("both",), prefix=True)
    v.add_argument("--against", metavar="DIR", help="check this generated directory (its hash, its files, its "
                                                    "code) instead of a fresh one")
    v.add_argument("--scenario", action="append", help=SCENARIO_HELP)
    v.add_argument("--random", type=int, default=3, metavar="N",
                   help="random input sequences (default: 3; at most 100)")
    v.add_argument("--random-samples", type=int, default=2000, metavar="M",
                   help="samples of each random sequence (default: 2000; at most 1000000)")
    v.add_argument("--matrix", action="store_true",
                   help="build with every host compiler found (gcc, zig's clang, clang) and every flag set of the "
                        "default matrix (-O0 to -O3, -Os, with and without -march=native) and compare each")
    v.add_argument("--cc", action="append", choices=("gcc", "clang", "zig"),
                   help="a compiler of the matrix (repeatable; default: every one found)")
    v.add_argument("--cflags", action="append", metavar="FLAGS",
                   help="a flag set of the matrix, e.g. \"-std=c99 -O3 -march=native\" (repeatable; default: the "
                        "matrix of docs/verify.md)")
    _json_arg(v, "the report")
    rp = _command(sub, "report", cmd_report, "write the design report: HTML and Markdown with the paper's figures")
    _design_args(rp)
    rp.add_argument("-o", "--output", required=True, metavar="DIR",
                    help="output directory: new, empty, or an unchanged earlier report (replaced whole)")
    rp.add_argument("--segment-seconds", type=float, metavar="S",
                    help="cut every scenario segment to S seconds, a quick look (default: the whole segments)")
    rp.add_argument("--quiet", action="store_true", help="no progress bar (there is none unless stderr is a terminal)")
    g2 = _command(sub, "ranges", cmd_ranges, "bound every signal of the step, analytically and in simulation, and "
                  "give the 32-bit fixed-point format each needs")
    _design_args(g2, precision=ALL_PRECISIONS)
    g2.add_argument("--scenario", action="append", help="scenario name (repeatable; default: case1, case2, the "
                    "design's own and the fault scenarios but the 25 s silence)")
    g2.add_argument("--seconds", type=float, metavar="S", help="seconds of each scenario to simulate, a fault "
                    "scenario's fault and one second after it kept (default: all)")
    _json_arg(g2, "the table")
    z = _command(sub, "size", cmd_size, "cross-compile, emulate and size the regulator on target cores")
    _design_args(z, ALL_PRECISIONS, prefix=True)
    z.add_argument("--target", action="append", metavar="TARGET",
                   help=f"a target profile (repeatable; default: cortex-m4f; one of {', '.join(PROFILES)})")
    z.add_argument("--list-targets", action="store_true", help="list the target profiles and exit")
    z.add_argument("--clock-hz", type=float, metavar="HZ",
                   help="the core clock in Hz for the cycle budget, for every target (default: each target's own "
                        "typical clock, see --list-targets)")
    z.add_argument("--scenario", default="case1", help="the scenario to emulate (default: case1)")
    z.add_argument("--seconds", type=float, default=0.5, metavar="S",
                   help="seconds of the scenario to emulate (default: 0.5)")
    z.add_argument("--no-compare", action="store_true",
                   help="skip the dense realization's row (by default sized on the first target beside the modal one)")
    z.add_argument("--toolchain", choices=("zig", "gnu"), default="zig",
                   help="zig (pip install ziglang; the default) or the OS's GNU cross toolchains")
    z.add_argument("--fraction", type=float, default=0.5, metavar="F",
                   help="the fraction of the sampling period the regulator may take, for the largest model order "
                        "that fits (default: 0.5; in (0, 1])")
    z.add_argument("--fit-orders", action="store_true",
                   help="also measure the cycles with plants of 16 and 48 more states (the design's settings, random "
                        "plants) and give the largest order that fits in --fraction of the period from the fit")
    z.add_argument("--budget-cycles", type=float, metavar="N",
                   help="fail (exit 1) when the worst sample takes more cycles than N")
    z.add_argument("--budget-flash", type=float, metavar="BYTES", help="fail when the flash exceeds BYTES")
    z.add_argument("--budget-ram", type=float, metavar="BYTES", help="fail when the RAM exceeds BYTES")
    _json_arg(z, "the sizing report")
    q = _command(sub, "pil", cmd_pil, "run the firmware example in an emulator as the regulator of a scenario")
    _design_args(q, ALL_PRECISIONS, prefix=True)
    q.add_argument("--target", required=True, metavar="TARGET",
                   help="the emulated board: cortex-m4f, rv32imf or rv32imac")
    q.add_argument("--scenario", default="case1", help="the scenario to run (default: case1)")
    q.add_argument("--seconds", type=float, metavar="S", help="seconds of the scenario to run (default: all of it)")
    q.add_argument("--toolchain", choices=("zig", "gnu"), default="zig",
                   help="zig (pip install ziglang; the default) or the OS's GNU cross toolchains")
    _json_arg(q, "the run's figures and telemetry")
    from .identification.commands import add_parsers
    add_parsers(sub, _command)
    return p


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every cleanup runs (temporary files and
    directories are removed; an output is either swapped in whole or not at all)."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _one_blas_thread():
    """One BLAS thread for the command: ykgen's matrices are small (order 128 at most), where a
    threaded BLAS gains nothing, and on a busy machine its spinning threads made `ykgen design`
    at order 100 take several times as long (benchmarks/bench_order.py --busy)."""
    import numpy  # noqa: F401  (the limit applies to the BLAS libraries already loaded)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def main(argv=None):
    args = build_parser().parse_args(argv)
    import os
    try:
        os.getcwd()
    except FileNotFoundError:
        # the shell's directory was removed under it: every relative path would fail later
        print("ykgen: error: the current directory no longer exists; cd to an existing one", file=sys.stderr)
        return 2
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread (an embedding program): leave its handler alone
        pass
    try:
        with _one_blas_thread():
            return args.func(args)
    except YkgenError as e:
        print(f"ykgen: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ykgen: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (ykgen ... | head): stop quietly, as other command-line tools do
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except Terminated:
        print("ykgen: terminated", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def console(argv=None):
    """The ``ykgen`` command: main(), and on SIGTERM, once every cleanup has run, an exit that
    skips the interpreter's finalization. Torn down in the middle of a computation, a
    library's native thread can crash it (a fatal error and SIGABRT in place of status 143)."""
    rc = main(argv)
    if rc == 143:
        import os
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    return rc


if __name__ == "__main__":
    sys.exit(console())
