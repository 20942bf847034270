"""The benchmark-grade specification of issue 5 on a design (default: the built-in GIPSA
example), measured in simulation and printed as tables; asserts nothing.

1. For one, two and three simultaneous tones across 50-95 Hz, constant and with step changes
   of frequency (tone sets beyond the design's own tones): every tone suppressed by >= 40 dB
   in the PSD, amplification elsewhere <= 6 / 7 / 9 dB, steady state within 2 s of a change
   (the response time of docs/simulation.md). The limits and the measurement windows are in
   ykgen/spec.py.
2. The adaptive loop on true plants that differ from the design model: every modal frequency
   scaled (poles, and the zeros with them), every modal damping scaled. A run is stable when
   over its last 2 s the regulator still attenuates, its command is inside the actuator's
   range, and the loop with theta frozen at any of its values there has every pole inside
   the unit circle (ykgen/spec.py); the tolerance printed is the range around the model
   within which every tone sequence tried is stable.

    python benchmarks/bench_gipsa_spec.py [DESIGN] [--segment-seconds S] [--precision P]
        [--seed N] [--set KEY=VALUE ...] [--no-robustness] [--processes N] [--engine reference|c]
        [--true-plant DESIGN]

--set overrides one design-file key (dotted, a TOML value), as a what-if on the design.
"""
import argparse
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor

from ykgen.design import assembly as D
from ykgen.analysis import spec

ONE = [[50.0], [62.0], [75.0], [88.0], [95.0]]
TWO = [[50.0, 70.0], [60.0, 80.0], [75.0, 95.0], [55.0, 60.0]]
THREE = [[50.0, 70.0, 90.0], [55.0, 65.0, 85.0], [60.0, 75.0, 95.0]]
STEPS = [[[50.0], [70.0], [95.0]], [[55.0, 80.0], [60.0, 90.0]], [[50.0, 65.0, 80.0], [60.0, 75.0, 95.0]]]
# the perturbed-plant runs: a step sequence each, covering the band's edges
ROBUST = [[[55.0, 80.0], [60.0, 90.0]], [[50.0], [70.0], [95.0]], [[60.0, 75.0, 95.0]], [[50.0, 65.0, 80.0]]]
FREQUENCY_SCALES = (0.96, 0.97, 0.98, 0.99, 1.01, 1.02, 1.03)
DAMPING_SCALES = (0.3, 0.5, 0.7, 1.5, 2.0, 3.0)
ROBUST_SEGMENT_S = 6.0


_ENGINES = {}


def _run(args):
    name, overrides, segments, segment_s, precision, fs, ds, engine, true_plant = args
    d = D.load_design(name, overrides)
    if true_plant:
        from ykgen.analysis import simulate
        d = simulate.on_plant(d, D.load_design(true_plant).plant)
    make = None
    if engine == "c":
        # one compiled regulator per worker process and design: the C gives the reference's bits
        key = (name, repr(sorted(overrides.items())), precision)   # the regulator, whatever the true plant
        if key not in _ENGINES:
            from ykgen.codegen.verify import compiled
            _ENGINES[key] = compiled(d, precision)
        make = _ENGINES[key]
    segs, stab = spec.run(d, segments, segment_s, precision, fs, ds, make_regulator=make)
    return segments, fs, ds, segs, stab["stable"], stab["frozen_radius"]


def _tolerance(results, scales, index):
    """The widest [lo, hi] around 1 with every sequence stable at every scale inside it
    (scale 1, the design model, is the first table's)."""
    ok = {s: all(r[4] for r in results if r[index] == s) for s in scales}
    lo = hi = 1.0
    for s in sorted((s for s in scales if s < 1), reverse=True):
        if not ok[s]:
            break
        lo = s
    for s in sorted(s for s in scales if s > 1):
        if not ok[s]:
            break
        hi = s
    return lo, hi


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="gipsa")
    ap.add_argument("--segment-seconds", type=float, default=spec.SEGMENT_S)
    ap.add_argument("--precision", default="float32", choices=("float32", "float64", "q31"))
    ap.add_argument("--seed", type=int, help="simulation.seed (the noise realization)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--no-robustness", action="store_true", help="skip the perturbed-plant runs")
    ap.add_argument("--processes", type=int, default=2, help="worker processes (default: 2)")
    ap.add_argument("--true-plant", metavar="DESIGN", help="run on this design's plant (e.g. the design from an "
                    "identified model on the published one)")
    ap.add_argument("--engine", choices=("reference", "c"), default="reference",
                    help="the Python reference (default) or the generated C compiled on this host (the same bits)")
    a = ap.parse_args(argv)
    ov = {}
    for kv in a.set:
        key, _, value = kv.partition("=")
        ov[key.strip()] = tomllib.loads(f"v = {value}")["v"]
    if a.seed is not None:
        ov["simulation.seed"] = a.seed
    t0 = time.perf_counter()
    jobs = [(a.design, ov, [t], a.segment_seconds, a.precision, 1.0, 1.0, a.engine, a.true_plant) for t in ONE + TWO + THREE]
    jobs += [(a.design, ov, st, a.segment_seconds, a.precision, 1.0, 1.0, a.engine, a.true_plant) for st in STEPS]
    rob = []
    if not a.no_robustness:
        rob = [(a.design, ov, st, ROBUST_SEGMENT_S, a.precision, fs, 1.0, a.engine, a.true_plant) for st in ROBUST for fs in FREQUENCY_SCALES]
        rob += [(a.design, ov, st, ROBUST_SEGMENT_S, a.precision, 1.0, ds, a.engine, a.true_plant) for st in ROBUST for ds in DAMPING_SCALES]
    if a.processes > 1:
        with ProcessPoolExecutor(a.processes) as pool:
            results = list(pool.map(_run, jobs + rob))
    else:
        results = [_run(j) for j in jobs + rob]
    nominal, perturbed = results[:len(jobs)], results[len(jobs):]
    extra = "".join(f", {k} = {v}" for k, v in ov.items()) + (f", on the plant of {a.true_plant}" if a.true_plant else "")
    print(f"design {a.design}{extra}, {a.precision}, {a.segment_seconds:g} s a segment, PSD from "
          f"{spec.SETTLE_S:g} s after each change; limits: tones >= {spec.SUPPRESSION_DB:g} dB, amplification "
          f"<= 6 / 7 / 9 dB (1 / 2 / 3 tones), response <= {spec.RESPONSE_S:g} s")
    print("| tones (Hz) | min tone suppression | max amplification | response | meets |")
    print("|---|---|---|---|---|")
    met = total = 0
    doc = {"segments": [], "by_tone_count": {}}
    for segments, _, _, segs, _, _ in nominal:
        for i, (tones, m) in enumerate(zip(segments, segs)):
            bad = spec.verdict(m)
            met += not bad
            total += 1
            doc["segments"].append({"tones_hz": tones, "after_step": bool(i), "meets": not bad, **m})
            c = doc["by_tone_count"].setdefault(str(len(tones)), {"max_amplification_db": -1e9})
            c["max_amplification_db"] = max(c["max_amplification_db"], m["max_amplification_db"])
            step = " (after a step)" if i else ""
            print(f"| {', '.join(f'{t:g}' for t in tones)}{step} | {m['min_tone_suppression_db']:.1f} dB | "
                  f"{m['max_amplification_db']:.1f} dB at {m['max_amplification_hz']:.0f} Hz | "
                  f"{m['response_time_s']:.3f} s | {'yes' if not bad else 'no: ' + '; '.join(bad)} |")
    print(f"{met} of {total} segments meet every limit")
    doc.update(met=met, total=total,
               min_tone_suppression_db=min(x["min_tone_suppression_db"] for x in doc["segments"]),
               max_response_s=max(x["response_time_s"] for x in doc["segments"]),
               min_response_s=min(x["response_time_s"] for x in doc["segments"]))
    if perturbed:
        print(f"\nperturbed true plant, {ROBUST_SEGMENT_S:g} s a segment: stable or not per tone sequence, and in brackets the largest |pole| of the loop with theta frozen over the last 2 s")
        seqs = [" -> ".join("/".join(f"{t:g}" for t in seg) for seg in st) for st in ROBUST]
        print("| perturbation | " + " | ".join(seqs) + " |")
        print("|---|" + "---|" * len(seqs))
        for label, index, scales in (("frequency", 1, FREQUENCY_SCALES), ("damping", 2, DAMPING_SCALES)):
            for s in scales:
                row = [r for r in perturbed if r[index] == s and r[3 - index] == 1.0]
                marks = [f"{'stable' if r[4] else 'unstable'} ({r[5]:.4f})" for r in row]
                print(f"| {label} x{s:g} | " + " | ".join(marks) + " |")
        flo, fhi = _tolerance([r for r in perturbed if r[2] == 1.0], FREQUENCY_SCALES, 1)
        dlo, dhi = _tolerance([r for r in perturbed if r[1] == 1.0], DAMPING_SCALES, 2)
        print(f"stable for every sequence with the modal frequencies scaled by x{flo:g} to x{fhi:g} "
              f"and the modal dampings by x{dlo:g} to x{dhi:g} (of the scales tried)")
        doc["tolerance"] = {"frequency": [flo, fhi], "damping": [dlo, dhi]}
    print(f"({time.perf_counter() - t0:.0f} s)")
    return doc


if __name__ == "__main__":
    main()
