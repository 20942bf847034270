"""Wall time of the float32 reference model on a full Case two run (15 s of signal at the
design's rate), with and without the plant simulation around it, and of BatchRegulator
stepping R runs of the same measurements at once (R = 1, 8, 32, 128). Prints; asserts
nothing."""
import sys
import time

import ykgen  # noqa: F401  (first: it chooses NumPy's kernels, as the ykgen command does)
import numpy as np

from ykgen.design import assembly as D
from ykgen.analysis import simulate as S
from ykgen.codegen.batch import BatchRegulator
from ykgen.codegen.reference import Regulator

BATCH_RUNS = (1, 8, 32, 128)


def _same_bits(a, b):
    return a.keys() == b.keys() and all(a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes() for k in a)


def main(spec="strut"):
    d = D.load_design(spec, {"precision": "float32"})
    sc = S.scenario(d, "case2")
    t0 = time.perf_counter()
    r = S.run(d, sc)
    t_run = time.perf_counter() - t0
    n = len(r.e)
    coeffs = dict(D.coefficients(d), supervisor=None)   # the batch reference has no supervisor
    reg = Regulator(coeffs, "float32")
    ys = r.e.astype(np.float32)
    t0 = time.perf_counter()
    for y in ys:
        reg.output()
        reg.update(y)
    t_step = time.perf_counter() - t0
    print(f"{spec}: case2, {sc.duration_s:g} s of signal = {n} samples at {d.plant.fs:g} Hz, float32")
    print(f"  closed-loop simulation (reference step + plant + metrics): {t_run:.2f} s")
    print(f"  reference step alone (output + update): {t_step:.2f} s = {1e6 * t_step / n:.1f} us/sample")

    # The same measurements in every run, so that each run's final state must be the single
    # Regulator's (the last column says whether it is, bit for bit).
    single = reg.state()
    per_sample = t_step / n
    print(f"  BatchRegulator, the same {n} samples in each of R runs (output + update of all R per step):")
    print(f"  {'R':>5} {'us/step':>10} {'us/run-sample':>14} {'speed-up vs R Regulators':>25}  final states = Regulator's")
    for R in BATCH_RUNS:
        Y = np.repeat(ys[:, None], R, axis=1)
        bat = BatchRegulator(coeffs, "float32", R)
        t0 = time.perf_counter()
        for y in Y:
            bat.output()
            bat.update(y)
        t_b = time.perf_counter() - t0
        same = all(_same_bits(single, bat.state(i)) for i in sorted({0, R - 1}))
        print(f"  {R:>5} {1e6 * t_b / n:>10.1f} {1e6 * t_b / (n * R):>14.2f} {R * per_sample / (t_b / n):>24.1f}x"
              f"  {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main(*(sys.argv[1:2] or ["strut"]))
