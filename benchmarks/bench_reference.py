"""Wall time of the float32 reference model on a full Case two run (15 s of signal at the
design's rate), with and without the plant simulation around it. Prints; asserts nothing."""
import sys
import time

import numpy as np

from ykgen import design as D, simulate as S
from ykgen.reference import Regulator


def main(spec="strut"):
    d = D.load_design(spec, {"precision": "float32"})
    sc = S.scenario(d, "case2")
    t0 = time.perf_counter()
    r = S.run(d, sc)
    t_run = time.perf_counter() - t0
    n = len(r.e)
    reg = Regulator(D.coefficients(d), "float32")
    ys = r.e.astype(np.float32)
    t0 = time.perf_counter()
    for y in ys:
        reg.output()
        reg.update(y)
    t_step = time.perf_counter() - t0
    print(f"{spec}: case2, {sc.duration_s:g} s of signal = {n} samples at {d.plant.fs:g} Hz, float32")
    print(f"  closed-loop simulation (reference step + plant + metrics): {t_run:.2f} s")
    print(f"  reference step alone (output + update): {t_step:.2f} s = {1e6 * t_step / n:.1f} us/sample")


if __name__ == "__main__":
    main(*(sys.argv[1:2] or ["strut"]))
