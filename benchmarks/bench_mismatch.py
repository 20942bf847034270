"""The regulator on true plants that differ from its design model, in closed loop: case one and
case two of a design (default: the built-in strut), the design unchanged, the true plant's
modal frequencies, dampings and gain scaled and one sample of extra delay. Prints, for each
mismatch and each segment, the residual's attenuation and the weakest tone's suppression (dB)
against the regulator off, and the supervisor's actions; asserts nothing.

    python benchmarks/bench_mismatch.py [DESIGN] [--precision P] [--json FILE]

The runs use the generated C compiled on this host (the reference's bits, docs/verify.md).
"""
import argparse
import copy
import json
import time

from ykgen import design as D, simulate as S
from ykgen.verify import compiled

GRID = ([("frequency", v) for v in (0.95, 1.05)] + [("damping", v) for v in (0.5, 2.0)]
        + [("gain", v) for v in (0.7, 1.4)] + [("delay", 1)])


def apply(sc, kind, value):
    sc = copy.copy(sc)
    sc.mismatch = dict(sc.mismatch)
    if kind == "frequency":
        sc.plant_frequency_scale = value
    elif kind == "damping":
        sc.plant_damping_scale = value
    elif kind == "gain":
        sc.mismatch["gain_scale"] = value
    elif kind == "delay":
        sc.mismatch["extra_delay"] = value
    return sc


def measure(design, precision=None):
    make = compiled(design, precision)
    rows = []
    for kind, value in [("nominal", 1.0)] + GRID:
        for name in ("case1", "case2"):
            reg = make()
            r = S.run(design, apply(S.scenario(design, name), kind, value), precision, regulator=reg)
            segs = r.metrics["segments"]
            rows.append({"mismatch": kind, "value": value, "scenario": name,
                         "attenuation_db": [-s["attenuation_db"] for s in segs],
                         "min_tone_suppression_db": [s["min_tone_suppression_db"] for s in segs],
                         "supervisor_actions": int(getattr(reg, "n_supervisor", 0))})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="strut")
    ap.add_argument("--precision", default=None)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    d = D.load_design(a.design)
    t0 = time.perf_counter()
    rows = measure(d, a.precision)
    print(f"design {d.name}: case one and case two on perturbed true plants "
          f"(attenuation / weakest tone's suppression, dB, per segment)")
    print("| mismatch | value | scenario | attenuation | weakest tone | supervisor actions |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        att = " ".join(f"{x:.1f}" for x in r["attenuation_db"])
        sup = " ".join(f"{x:.1f}" for x in r["min_tone_suppression_db"])
        print(f"| {r['mismatch']} | {r['value']:g} | {r['scenario']} | {att} | {sup} | {r['supervisor_actions']} |")
    worst = min(min(r["attenuation_db"]) for r in rows)
    print(f"worst attenuation {worst:.1f} dB; {time.perf_counter() - t0:.1f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"design": d.name, "rows": rows, "worst_attenuation_db": worst,
                       "worst_tone_suppression_db": min(min(r["min_tone_suppression_db"]) for r in rows),
                       "supervisor_steps": sum(r["supervisor_actions"] for r in rows),
                       "supervisor_steps_nominal": sum(r["supervisor_actions"] for r in rows if r["mismatch"] == "nominal")},
                      f, indent=1)


if __name__ == "__main__":
    main()
