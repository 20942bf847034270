"""The q31 regulator against float32 on the same scenarios: attenuation and the weakest tone's
suppression per segment, both compiled to C on this host (each bit-exact with its reference),
and the words the q31 run clipped. Prints a table and, with --json, the figures; asserts
nothing.

    python benchmarks/bench_fixed.py [DESIGN ...] [--json FILE]
"""
import argparse
import json
from pathlib import Path

from ykgen.analysis import simulate as sim
from ykgen.codegen.verify import compiled
from ykgen.design import assembly as D


def run(names):
    rows = []
    for name in names:
        d = D.load_design(name)
        engines = {p: compiled(d, p) for p in ("float32", "q31")}
        for scn in ("case1", "case2"):
            sc = sim.scenario(d, scn)
            res = {}
            for p, make in engines.items():
                reg = make()
                res[p] = (sim.run(d, sc, p, regulator=reg).metrics, int(reg.s.n_qsat) if p == "q31" else 0)
            for i, (a, b) in enumerate(zip(res["float32"][0]["segments"], res["q31"][0]["segments"])):
                rows.append({"design": name, "scenario": scn, "segment": i,
                             "tones_hz": a["tones_hz"],
                             "float32_db": a["attenuation_db"], "q31_db": b["attenuation_db"],
                             "difference_db": b["attenuation_db"] - a["attenuation_db"],
                             "float32_min_tone_db": a["min_tone_suppression_db"],
                             "q31_min_tone_db": b["min_tone_suppression_db"],
                             "q31_clipped_words": res["q31"][1]})
    worst = max(abs(r["difference_db"]) for r in rows)
    return {"rows": rows, "worst_difference_db": worst,
            "clipped_words": sum(r["q31_clipped_words"] for r in rows if r["segment"] == 0)}


def report(doc):
    out = ["| design | scenario | tones (Hz) | float32 20 lg(On/Off) | q31 | q31 - float32 | weakest tone float32 / q31 |",
           "|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        tones = ", ".join(f"{t:g}" for t in r["tones_hz"])
        out.append(f"| {r['design']} | {r['scenario']} | {tones} | {r['float32_db']:.2f} dB | {r['q31_db']:.2f} dB | "
                   f"{r['difference_db']:+.2f} dB | {r['float32_min_tone_db']:.1f} / {r['q31_min_tone_db']:.1f} dB |")
    out.append(f"largest difference {doc['worst_difference_db']:.2f} dB; words the q31 runs clipped: {doc['clipped_words']}")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("designs", nargs="*", default=["strut", "gipsa"])
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    doc = run(a.designs)
    print(report(doc))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
