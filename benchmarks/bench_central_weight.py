"""The central loop's authority against its tolerance and the benchmark specification, on a
design (default: the built-in GIPSA): for each `central.control_weight`, the largest |pole| of
the central loop alone on true plants with the modal frequencies scaled x0.95 to x1.05 and the
dampings x0.5 to x2, that of the loop with theta frozen at theta* (the design tones) with the
frequencies scaled x0.97 and x1.03, and the segments of the benchmark specification met on the
nominal plant (benchmarks/bench_gipsa_spec.py, the generated C). Prints a table; asserts
nothing.

    python benchmarks/bench_central_weight.py [DESIGN] [--weights W ...] [--json FILE]
"""
import argparse
import contextlib
import io
import json
import sys
import time
from pathlib import Path

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

from ykgen.design import assembly as D
from ykgen.design import youla
from ykgen.design.plant import perturbed

WEIGHTS = (0.01, 0.04, 0.1)
CENTRAL_FREQUENCY = (0.95, 0.97, 1.0, 1.03, 1.05)
CENTRAL_DAMPING = (0.5, 1.0, 2.0)
FROZEN_FREQUENCY = (0.97, 1.03)


def measure(design, weight):
    d = D.load_design(design, overrides={"central.control_weight": weight})
    zero = np.zeros(d.basis.n_q)
    central = max(youla.frozen_loop_radius(perturbed(d.G, f, z), d.central, d.basis, d.Fz, zero)
                  for f in CENTRAL_FREQUENCY for z in CENTRAL_DAMPING)
    frozen = max(youla.frozen_loop_radius(perturbed(d.G, f), d.central, d.basis, d.Fz, d.theta_star)
                 for f in FROZEN_FREQUENCY)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_gipsa_spec
    with contextlib.redirect_stdout(io.StringIO()):
        spec = bench_gipsa_spec.main([design, "--no-robustness", "--processes", "1", "--engine", "c",
                                      "--set", f"central.control_weight={weight}"])
    misses = [s for s in spec["segments"] if not s["meets"]]
    return {"control_weight": weight, "central_radius": float(central), "frozen_radius": float(frozen),
            "met": spec["met"], "total": spec["total"],
            "min_tone_suppression_db": spec["min_tone_suppression_db"],
            "misses": [{"tones_hz": s["tones_hz"], "after_step": s["after_step"],
                        "min_tone_suppression_db": s["min_tone_suppression_db"],
                        "max_amplification_db": s["max_amplification_db"]} for s in misses]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="gipsa")
    ap.add_argument("--weights", type=float, nargs="+", default=list(WEIGHTS))
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = [measure(a.design, w) for w in a.weights]
    print(f"design {a.design}: the central loop's control weight against its tolerance and the specification")
    print("| control weight | central loop, largest pole (x0.95-x1.05, dampings x0.5-x2) | "
          "theta* frozen, largest pole (x0.97, x1.03) | specification met | least tone suppression |"
          " segments that miss |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        miss = "; ".join(", ".join(f"{t:g}" for t in m["tones_hz"]) + (" (after a step)" if m["after_step"] else "")
                         for m in r["misses"]) or "none"
        print(f"| {r['control_weight']:g} | {r['central_radius']:.4f}{'' if r['central_radius'] < 1 else ' (unstable)'} | "
              f"{r['frozen_radius']:.4f}{'' if r['frozen_radius'] < 1 else ' (unstable)'} | "
              f"{r['met']} of {r['total']} | {r['min_tone_suppression_db']:.1f} dB | {miss} |")
    print(f"({time.perf_counter() - t0:.0f} s)")
    doc = {"rows": rows}
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main(sys.argv[1:])
