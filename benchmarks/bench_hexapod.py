"""The hexapod platform, measured: the built-in example (one regulator per strut-space mode) on
the coupled platform, case one and case two, against the single strut; the same with the
struts' parameters spread; how far the coupling can grow before the struts' own designs (the
paper's decentralized scheme) fail, by the design-time check and in simulation; and the six
channels sized as one unit. All runs use the compiled C (the reference's bits). Prints tables
and, with --json, the figures; asserts nothing.

    python benchmarks/bench_hexapod.py [--spread S] [--kappas K ...] [--targets T ...] [--json FILE]
"""
import argparse
import json
import time

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

from ykgen import config as cfgmod
from ykgen.design import assembly as D
from ykgen.analysis import simulate as sim
from ykgen.platform import multi, proof, run as prun, sizing

KAPPAS = (0.5, 0.6, 1.0, 1.5, 2.0)
SWEEP_SECONDS = 4.0
#: the coupling at which the struts' own designs also run strut-fails (they pass the check there)
FAIL_KAPPA = 0.5


def platform(**hexapod):
    raw = cfgmod.tomllib.loads(D.example_text("hexapod"))
    raw["hexapod"].update(hexapod)
    return multi.build(cfgmod.validate(raw, "bench"))


def runs(pd, names=("case1", "case2"), seconds=None):
    """Each scenario's metrics; ``seconds`` {name: s} shortens some."""
    make = proof.compiled(pd)
    out = {}
    for n in names:
        sc = prun.scenario(pd, n)
        if seconds and n in seconds:
            sc = sim.shortened(sc, seconds[n])
        r = prun.run(pd, sc, regulator=make())
        out[n] = r.metrics
        # the coupled loop frozen at the theta the adaptation reached by the run's end
        out[n]["reached_theta_radius"] = multi.coupled_radius(pd, [r.theta[j, -1] for j in range(6)])
    return out


def single_strut_case2():
    """The single strut's case two with the same regulator settings: its response per segment."""
    d = D.load_design("strut")
    from ykgen.codegen.verify import compiled
    r = sim.run(d, sim.scenario(d, "case2"), regulator=compiled(d)())
    return [s["response_time_s"] for s in r.metrics["segments"]]


def summary(m):
    return {"min_strut_suppression_db": m["min_strut_suppression_db"],
            "reached_theta_radius": m["reached_theta_radius"],
            "min_dof_suppression_db": m["min_dof_suppression_db"],
            "status": m["status"],
            "response_s": [[seg["response_time_s"] for seg in s["segments"]] for s in m["struts"]]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spread", type=float, default=0.05)
    ap.add_argument("--kappas", type=float, nargs="*", default=list(KAPPAS))
    ap.add_argument("--targets", nargs="*", default=["cortex-m4f", "cortex-m7d"])
    ap.add_argument("--json", metavar="FILE")
    a = ap.parse_args(argv)
    doc = {}
    t0 = time.time()
    pd = platform()
    nominal = runs(pd, ("case1", "case2", "strut-fails", "strut-saturates"))
    strut = single_strut_case2()
    resp = np.array(summary(nominal["case2"])["response_s"])
    doc["nominal"] = {k: summary(v) for k, v in nominal.items()}
    doc["nominal"]["coupling_index"] = pd.platform.coupling()
    doc["single_strut_case2_response_s"] = strut
    doc["case2_response_difference_s"] = float(np.max(np.abs(resp - np.array(strut)[None, :])))
    print(f"built-in hexapod (design_on = modal, coupling index {pd.platform.coupling():.4f}):")
    print("| scenario | worst strut: min tone suppression | worst payload DOF | supervisor status | "
          "frozen at the theta reached |")
    print("|---|---|---|---|---|")
    for k, v in doc["nominal"].items():
        if isinstance(v, dict) and k.startswith("case"):
            print(f"| {k} | {v['min_strut_suppression_db']:.1f} dB | {v['min_dof_suppression_db']:.1f} dB | "
                  f"{v['status']:#x} | {v['reached_theta_radius']:.5f} |")
    for k in ("strut-fails", "strut-saturates"):
        v = doc["nominal"][k]
        print(f"{k} ({prun.STRUT_FAULTS[k][0]}): worst strut {v['min_strut_suppression_db']:.1f} dB, worst payload "
              f"DOF {v['min_dof_suppression_db']:.1f} dB, status {v['status']:#x}")
    print(f"case two's response, each strut and segment against the single strut's "
          f"({', '.join(f'{x:.3f}' for x in strut)} s): at most {doc['case2_response_difference_s']:.3f} s apart")
    if a.spread:
        ps = platform(strut_spread=a.spread)
        rows, ok = multi.check(ps)
        spread = runs(ps)
        doc["spread"] = {"spread": a.spread, "coupled_stable": ok,
                         "max_frozen_radius": max(r for _, r in rows),
                         **{k: summary(v) for k, v in spread.items()}}
        doc["spread"]["worst_loss_db"] = max(
            doc["nominal"][k]["min_strut_suppression_db"] - doc["spread"][k]["min_strut_suppression_db"]
            for k in ("case1", "case2"))
        print(f"\nstruts spread by +/-{100 * a.spread:g} % (one design per mode on their mean): coupled loop "
              f"{'stable' if ok else 'UNSTABLE'}; worst strut case one "
              f"{doc['spread']['case1']['min_strut_suppression_db']:.1f} dB, case two "
              f"{doc['spread']['case2']['min_strut_suppression_db']:.1f} dB "
              f"({doc['spread']['worst_loss_db']:.1f} dB below the identical struts at worst)")
    sweep = []
    for k in a.kappas:
        p = platform(coupling_scale=k, design_on="each")
        rows, ok = multi.check(p)
        names = ("case1", "strut-fails") if k == FAIL_KAPPA else ("case1",)
        ms = runs(p, names, {"case1": SWEEP_SECONDS})
        m = ms["case1"]
        sweep.append({"coupling_scale": k, "coupling_index": p.platform.coupling(), "check_stable": ok,
                      "max_frozen_radius": max(r for _, r in rows),
                      "reached_theta_radius": m["reached_theta_radius"],
                      "min_strut_suppression_db": m["min_strut_suppression_db"], "status": m["status"]})
        if k == FAIL_KAPPA:
            f = ms["strut-fails"]
            doc["each_strut_fails"] = {"coupling_scale": k, "status": f["status"],
                                       "strut_suppression_db": [s["segments"][0]["min_tone_suppression_db"]
                                                                for s in f["struts"]]}
    doc["sweep"] = sweep
    if "each_strut_fails" in doc:
        f = doc["each_strut_fails"]
        print(f"\nstrut-fails with the struts' own designs at coupling_scale {f['coupling_scale']:g}: struts "
              + ", ".join(f"{x:.1f}" for x in f["strut_suppression_db"]) + f" dB, status {f['status']:#x}")
    if sweep:
        print(f"\nthe struts' own designs (design_on = \"each\") as the coupling grows; case one's first "
              f"{SWEEP_SECONDS:g} s on the coupled platform:")
        print("| coupling_scale | coupling index | design-time check (largest frozen pole) | worst strut | "
              "supervisor status | frozen at the theta reached |")
        print("|---|---|---|---|---|---|")
        for r in sweep:
            print(f"| {r['coupling_scale']:g} | {r['coupling_index']:.4f} | "
                  f"{'stable' if r['check_stable'] else 'UNSTABLE'} ({r['max_frozen_radius']:.5f}) | "
                  f"{r['min_strut_suppression_db']:.1f} dB | {r['status']:#x} | {r['reached_theta_radius']:.5f} |")
    sizes = [sizing.size_platform(pd, t, 168e6, seconds=0.1) for t in a.targets]
    for s in sizes:
        s["period_percent"] = 100 * s["period_fraction"]
    doc["size"] = sizes
    if sizes:
        print("\nthe six channels as one unit at 168 MHz and 2 kHz:")
        print(sizing.markdown(sizes))
    doc["seconds"] = time.time() - t0
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(doc, fh, indent=1)
    return doc


if __name__ == "__main__":
    main()
