"""The ykgen commands on a platform design (plant.example = "hexapod")."""
from pathlib import Path


from ..errors import YkgenError
from . import hexapod
from .multi import N_CHANNELS, check

REMEDY = ('set design_on = "modal" in [hexapod]: one regulator per strut-space mode, which the coupling '
          'does not reach (docs/hexapod.md)')


def is_platform(d):
    from .multi import PlatformDesign
    return isinstance(d, PlatformDesign)


def unsupported(command):
    raise YkgenError(f"ykgen {command} takes a single-channel design, not a platform: run it on one strut "
                     f"(ykgen {command} strut); design, generate, verify, simulate, size and report take the platform")


def summary(pd):
    from ..analysis.report_text import design_summary
    hx = pd.platform
    h = pd.config["hexapod"]
    m, _, _ = hexapod.modes(hx)
    lines = [f"platform {pd.name}: cubic hexapod of {N_CHANNELS} struts at {pd.fs:g} Hz, {hx.n} states; payload "
             f"{h['payload_mass_kg']:g} kg; coupling index {hx.coupling():.4f} (coupling_scale "
             f"{h['coupling_scale']:g}); strut spread {h['strut_spread']:g}",
             "payload mass seen by each strut-space mode (kg): " + ", ".join(f"{x:.4g}" for x in m),
             f"design_on = {h['design_on']!r}: " + ", ".join(
                 f"{u} for channel{'s' if len(idx) > 1 else ''} {', '.join(str(i) for i in idx)} ({d.plant.name})"
                 for u, (d, idx) in zip(pd.unit_names(), pd.groups))]
    for u, (d, _) in zip(pd.unit_names(), pd.groups):
        lines.append("")
        lines.append(design_summary(d).replace(f"design {d.name}:", f"unit {u}:", 1))
    return "\n".join(lines)


def coupled_text(rows, ok):
    lines = ["", "coupled platform, the six loops closed with theta frozen (largest |pole|):"]
    for name, r in rows:
        lines.append(f"  {name}: {r:.6f} {'stable' if r < 1 else 'UNSTABLE'}")
    lines.append("the coupled loop is stable at every frozen theta" if ok else
                 "NOT stable on the coupled platform: " + REMEDY)
    return "\n".join(lines)


def design(args, pd):
    print(summary(pd))
    rows, ok = check(pd)
    print(coupled_text(rows, ok))
    return 0 if ok else 1


def generate(args, pd):
    from . import codegen
    rows, ok = check(pd)
    if not ok:
        worst = max(rows, key=lambda r: r[1])
        print(f"not generated: the coupled loop is unstable with {worst[0]} (largest |pole| {worst[1]:.6f}); " + REMEDY)
        return 1
    files = codegen.generate(pd, args.output)
    print(f"wrote {len(files)} files to {args.output}: {', '.join(files)}")
    return 0


def verify(args, pd, write_json):
    import tempfile
    import shutil
    from . import codegen, proof
    from ..codegen import verify as ver
    prec = pd.precision if args.precision in (None, "both") else args.precision
    if args.precision == "both":
        raise YkgenError("--precision both: a platform is verified in one precision at a time")
    doc = {"design": pd.name, "plant": "hexapod", "precision": prec, "files": [], "ok": True}
    tmp = None
    try:
        if args.against:
            directory = Path(args.against)
            doc["precision"] = prec = ver.check_against(directory, pd.name, lambda p: codegen.serialize(pd, p),
                                                        lambda p: codegen.render(pd, p), doc)
        else:
            tmp = tempfile.mkdtemp(prefix="ykgen-gen-")
            directory = Path(tmp) / "out"
            codegen.generate(pd, directory, prec)
        units, plat = proof.verify_all(pd, directory, prec, ("case1", "case2"), min(args.random, 3),
                                       args.random_samples)
        doc["units"] = []
        for u, idx, rep in units:
            samples = sum(r["samples"] for r in rep.runs)
            print(f"{prec}: unit {u} (channels {', '.join(str(i) for i in idx)}): {len(rep.runs)} runs, {samples} "
                  f"samples, {rep.values} values compared as bits: " + ("all identical" if rep.ok else "MISMATCH"))
            doc["units"].append({"unit": u, "channels": idx, "ok": rep.ok, "runs": rep.runs,
                                 "mismatch": None if rep.ok else rep.mismatch.__dict__})
            doc["ok"] = doc["ok"] and rep.ok
            if not rep.ok:
                m = rep.mismatch
                print(f"  first mismatch: {m.run}, after update {m.sample}, state '{m.field}'[{m.index}]: "
                      f"reference {m.reference}, C {m.c}")
        if plat is not None:
            samples = sum(r["samples"] for r in plat["runs"])
            print(f"{prec}: platform unit {pd.name}: {len(plat['runs'])} runs on the coupled platform and random "
                  f"sequences, {samples} samples, the {N_CHANNELS} commands and every channel's theta and status "
                  "compared as bits: " + ("all identical" if plat["ok"] else "MISMATCH"))
            if not plat["ok"]:
                print("  first mismatch: " + plat["mismatch"])
            doc["platform"] = plat
            doc["ok"] = doc["ok"] and plat["ok"]
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        write_json(args.json, "verify", doc)
    return 0 if doc["ok"] else 1


def format_metrics(pd, m):
    from ..config import DOF_NAMES
    lines = [f"scenario {m['scenario']} on the coupled platform ({pd.precision}):"]
    lines.append("  | strut | " + " | ".join(f"segment {i + 1}: min tone suppression, response"
                                              for i in range(len(m["struts"][0]["segments"]))) + " |")
    lines.append("  |---|" + "---|" * len(m["struts"][0]["segments"]))
    for i, s in enumerate(m["struts"]):
        lines.append(f"  | {i + 1} | " + " | ".join(f"{seg['min_tone_suppression_db']:.1f} dB, "
                                                   f"{seg['response_time_s']:.3f} s" for seg in s["segments"]) + " |")
    lines.append("  payload acceleration, min tone suppression: " + ", ".join(
        f"{d['dof']} {d['min_tone_suppression_db']:.1f} dB" for d in m["dofs"]))
    lines.append(f"  worst strut {m['min_strut_suppression_db']:.1f} dB, worst payload DOF "
                 f"{m['min_dof_suppression_db']:.1f} dB, max |u| {m['max_abs_u']:.3f}, status (all channels) "
                 f"{m['status']:#x}")
    assert len(DOF_NAMES) == N_CHANNELS
    return "\n".join(lines)


def simulate(args, pd, write_json):
    from . import run as prun
    if args.true_plant:
        raise YkgenError("--true-plant takes a single-channel design; perturb the platform in [hexapod] instead "
                         "(coupling_scale, strut_spread)")
    names = args.scenario or prun.scenario_names(pd)
    if "faults" in names:
        names = [n for n in names if n != "faults"] + ["fault-nan", "fault-stuck", "fault-spike", *prun.STRUT_FAULTS]
    scenarios = [prun.scenario(pd, n) for n in names]
    make = None
    if args.engine == "c":
        from .proof import compiled
        make = compiled(pd)
    results = []
    for sc in scenarios:
        r = prun.run(pd, sc, regulator=make() if make else None)
        results.append(r.metrics)
        print(format_metrics(pd, r.metrics))
    if args.json:
        write_json(args.json, "simulate", {"design": pd.name, "plant": "hexapod", "precision": pd.precision,
                                            "sample_rate_hz": pd.fs, "scenarios": results})
    return 0



def size(args, pd, targets, write_json):
    from . import sizing
    if args.fit_orders:
        raise YkgenError("--fit-orders takes a single-channel design")
    rows = [sizing.size_platform(pd, t, args.clock_hz, args.scenario, args.seconds, args.toolchain) for t in targets]
    clocks = ", ".join(f"{r['target']} {r['clock_hz'] / 1e6:g} MHz" for r in rows)
    print(f"platform {pd.name} ({N_CHANNELS} channels as one unit, {pd.fs:g} Hz), clock {clocks}, "
          f"{rows[0]['samples']} samples of scenario {args.scenario} on the coupled platform; cycles are estimates "
          "from each core's documented instruction timings")
    print(sizing.markdown(rows))
    from ..targets.sizing import over_budget
    over = over_budget(rows, args.budget_cycles, args.budget_flash, args.budget_ram)
    for line in over:
        print(line)
    if args.json:
        write_json(args.json, "size", {"design": pd.name, "targets": rows, "ok": not over})
    return 1 if over else 0
