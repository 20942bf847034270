"""Host speed of the emitted C step, and how it grows with the model order for the modal and
the dense realizations. Compiles with the host gcc (-O2 -ffp-contract=off) and times
NAME_output + NAME_update in C (clock_gettime), so Python is not in the measurement.
Prints; asserts nothing."""
import subprocess
import sys
import tempfile
from pathlib import Path

from ykgen.design import assembly as D
from ykgen.codegen import emit
from ykgen.design.plant import random_stable

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "NAME.h"
int main(void) {
    static NAME_t s;
    NAME_real_t acc = 0, y[64];
    struct timespec a, b;
    long k, n = NSAMPLES;
    int i;
    for (i = 0; i < 64; ++i) { y[i] = (NAME_real_t)(0.05 * ((i * 37 % 64) - 32) / 32.0); }
    NAME_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (k = 0; k < n; ++k) {
        acc += NAME_output(&s);
        NAME_update(&s, y[k & 63]);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f %g\n", (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec), (double)acc);
    return 0;
}
"""


def time_step(d, n_samples):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "g"
        emit.generate(d, out)
        src = Path(tmp) / "main.c"
        src.write_text(HARNESS.replace("NAME", d.name).replace("NSAMPLES", str(n_samples)))
        exe = Path(tmp) / "bench"
        subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-I", str(out), str(src),
                        str(out / f"{d.name}.c"), "-o", str(exe)], check=True)
        secs = float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()[0])
    return secs / n_samples


def main():
    d = D.load_design("strut", {"name": "bench", "precision": "float32"})
    s = time_step(d, 2_000_000)
    print(f"strut, float32, modal: {1e9 * s:.0f} ns/sample = {1 / s / 1e6:.2f} million samples/s")
    print("\nfloat32 step time against model order (random stable plants, n_q = 6, Laguerre):")
    print("| n | N = n + 2 | modal ns/sample | dense ns/sample |")
    print("|---|---|---|---|")
    for n in (10, 20, 40, 60, 80, 100):
        row = []
        for kind in ("modal", "dense"):
            dd = D.from_model(random_stable(n, n), overrides={
                "name": "bench", "precision": "float32", "realization.kind": kind, "youla.n_q": 6,
                "youla.tones_hz": [100.0, 200.0, 300.0]})
            row.append(1e9 * time_step(dd, 200_000))
        print(f"| {n} | {n + 2} | {row[0]:.0f} | {row[1]:.0f} |")


if __name__ == "__main__":
    sys.exit(main())
