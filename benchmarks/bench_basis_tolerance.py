"""The Q basis against the tolerance of the model, on a design (default: the built-in GIPSA):
for each (n_q, Kautz damping), the largest |pole| of the loop with theta frozen at theta* (the
design tones) on true plants with every modal frequency scaled, and theta*'s largest element.
A design-time figure (no simulation); benchmarks/bench_gipsa_spec.py measures the adaptive
loop itself. Prints a table; asserts nothing.

    python benchmarks/bench_basis_tolerance.py [DESIGN] [--json FILE]
"""
import argparse
import json
import sys
from pathlib import Path

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

from ykgen.design import assembly as D
from ykgen.design import youla
from ykgen.design.plant import perturbed

#: (youla.n_q, youla.kautz_damping): the library default, the GIPSA example's, a larger one
BASES = ((10, 0.3), (20, 0.2), (24, 0.25))
SCALES = (0.97, 0.98, 1.02, 1.03)


def measure(design, n_q, damping):
    d = D.load_design(design, overrides={"youla.n_q": n_q, "youla.kautz_damping": damping})
    radii = [float(youla.frozen_loop_radius(perturbed(d.G, s), d.central, d.basis, d.Fz, d.theta_star))
             for s in SCALES]
    return {"n_q": n_q, "kautz_damping": damping, "radii": radii,
            "max_theta_star": float(np.max(np.abs(d.theta_star)))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="gipsa")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    rows = [measure(a.design, n, z) for n, z in BASES]
    print(f"design {a.design}: the loop with theta* frozen, largest |pole| with every modal frequency scaled")
    print("| n_q | Kautz damping | " + " | ".join(f"x{s:g}" for s in SCALES) + " | max \\|theta*\\| |")
    print("|---|---|" + "---|" * len(SCALES) + "---|")
    for r in rows:
        print(f"| {r['n_q']} | {r['kautz_damping']:g} | "
              + " | ".join(f"{x:.5f}{'' if x < 1 else ' (unstable)'}" for x in r["radii"])
              + f" | {r['max_theta_star']:.3f} |")
    doc = {"rows": rows}
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main(sys.argv[1:])
