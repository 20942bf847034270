"""The regulator on true plants that differ from its design model, in closed loop: case one and
case two of a design (default: the built-in strut), the design unchanged, the true plant's
modal frequencies, dampings and gain scaled and one sample of extra delay. Prints, for each
mismatch and each segment, the residual's attenuation and the weakest tone's suppression (dB)
against the regulator off, the supervisor's actions, and the worst 1 s window after the first
second and the last second against the same windows of the central loop alone (theta = 0, no
adaptation): above 0 dB the adaptive loop did worse than no adaptation there. With
``--unsupervised``, also the worst window of the same design without its supervisor. Asserts
nothing.

    python benchmarks/bench_mismatch.py [DESIGN] [--precision P] [--frequency F ...]
        [--damping D ...] [--gain G ...] [--delay N ...] [--unsupervised] [--json FILE]

The runs use the generated C compiled on this host (the reference's bits, docs/verify.md).
"""
import argparse
import dataclasses
import json
import time

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

from ykgen.design import assembly as D
from ykgen.analysis import simulate as S
from ykgen.analysis.mismatch import mismatched, worst_window_db
from ykgen.codegen.verify import compiled

FREQUENCY, DAMPING, GAIN, DELAY = (0.95, 1.05), (0.5, 2.0), (0.7, 1.4), (1,)


def grid(frequency=FREQUENCY, damping=DAMPING, gain=GAIN, delay=DELAY):
    return ([("frequency", v) for v in frequency] + [("damping", v) for v in damping]
            + [("gain", v) for v in gain] + [("delay", int(v)) for v in delay])


def measure(design, precision=None, mismatches=None, central=True, unsupervised=False):
    make = compiled(design, precision)
    plain = compiled(dataclasses.replace(design, supervisor=None), precision) if unsupervised else None
    rows = []
    for kind, value in [("nominal", 1.0)] + (grid() if mismatches is None else mismatches):
        for name in ("case1", "case2"):
            sc = mismatched(S.scenario(design, name), kind, value)
            reg = make()
            r = S.run(design, sc, precision, regulator=reg)
            worst = worst_plain = last = None
            if central:
                alone = make()
                alone.set_adaptation(False)
                e_c = S.run(design, sc, precision, regulator=alone).e
                worst = worst_window_db(r.e, e_c, r.fs)
                # the last second: where the run ends against the central loop alone
                n = int(r.fs)
                last = 10 * np.log10(np.mean(r.e[-n:] ** 2) / np.mean(e_c[-n:] ** 2))
                if plain is not None:
                    worst_plain = worst_window_db(S.run(design, sc, precision, regulator=plain()).e, e_c, r.fs)
            segs = r.metrics["segments"]
            rows.append({"mismatch": kind, "value": value, "scenario": name,
                         "attenuation_db": [-s["attenuation_db"] for s in segs],
                         "min_tone_suppression_db": [s["min_tone_suppression_db"] for s in segs],
                         "supervisor_actions": int(getattr(reg, "n_supervisor", 0)),
                         "final_level": int(reg.sv_level) if hasattr(reg, "sv_level") else 0,
                         "worst_window_over_central_db": worst, "last_second_over_central_db": last,
                         "unsupervised_worst_window_over_central_db": worst_plain})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="strut")
    ap.add_argument("--precision", default=None)
    ap.add_argument("--frequency", type=float, nargs="*", default=list(FREQUENCY))
    ap.add_argument("--damping", type=float, nargs="*", default=list(DAMPING))
    ap.add_argument("--gain", type=float, nargs="*", default=list(GAIN))
    ap.add_argument("--delay", type=int, nargs="*", default=list(DELAY))
    ap.add_argument("--no-central", action="store_true", help="skip the runs of the central loop alone")
    ap.add_argument("--unsupervised", action="store_true",
                    help="also run the design without its supervisor (its worst 1 s window over the central loop)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    d = D.load_design(a.design)
    t0 = time.perf_counter()
    rows = measure(d, a.precision, grid(a.frequency, a.damping, a.gain, a.delay), central=not a.no_central,
                   unsupervised=a.unsupervised)
    print(f"design {d.name}: case one and case two on perturbed true plants "
          f"(attenuation / weakest tone's suppression, dB, per segment)")
    extra = " worst 1 s over central, no supervisor |" if a.unsupervised else ""
    print("| mismatch | value | scenario | attenuation | weakest tone | supervisor actions | worst 1 s over central |"
          " last 1 s over central |" + extra)
    print("|---|---|---|---|---|---|---|---|" + ("---|" if a.unsupervised else ""))

    def db(x):
        return "-" if x is None else f"{x:.1f} dB"
    for r in rows:
        att = " ".join(f"{x:.1f}" for x in r["attenuation_db"])
        sup = " ".join(f"{x:.1f}" for x in r["min_tone_suppression_db"])
        print(f"| {r['mismatch']} | {r['value']:g} | {r['scenario']} | {att} | {sup} | {r['supervisor_actions']} | "
              f"{db(r['worst_window_over_central_db'])} | {db(r['last_second_over_central_db'])} |"
              + (f" {db(r['unsupervised_worst_window_over_central_db'])} |" if a.unsupervised else ""))
    worst = min(min(r["attenuation_db"]) for r in rows)
    print(f"worst attenuation {worst:.1f} dB; {time.perf_counter() - t0:.1f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"design": d.name, "rows": rows, "worst_attenuation_db": worst,
                       "worst_tone_suppression_db": min(min(r["min_tone_suppression_db"]) for r in rows),
                       "supervisor_steps": sum(r["supervisor_actions"] for r in rows),
                       "supervisor_steps_nominal": sum(r["supervisor_actions"] for r in rows if r["mismatch"] == "nominal"),
                       "worst_window_over_central_db": max((r["worst_window_over_central_db"] for r in rows
                                                            if r["worst_window_over_central_db"] is not None),
                                                           default=None),
                       "unsupervised_worst_window_over_central_db": max(
                           (r["unsupervised_worst_window_over_central_db"] for r in rows
                            if r["unsupervised_worst_window_over_central_db"] is not None), default=None)},
                      f, indent=1)


if __name__ == "__main__":
    main()
