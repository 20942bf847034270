"""ykgen: adaptive Youla-parameterized vibration regulators, from a plant model to proven C.

The design math lives in small modules, each a set of pure functions on plain data:
``plant`` (models), ``central`` (LQG), ``youla`` (T blocks, Q basis, theta*),
``realization`` (modal / dense), ``rls`` (U-D RLS), ``reference`` (the exact step),
``simulate`` (scenarios and metrics), ``design`` (assembly from a design file).
"""

import os
import sys

__version__ = "0.1.0"

# NumPy computes exp, log, pow, arctan2 and their kin on float64 arrays with AVX-512 kernels
# where the CPU has them and with the C library's elsewhere, and OpenBLAS picks its matrix
# kernels by CPU (SkylakeX, Haswell, Sandybridge, ...): each choice rounds differently in the
# last bit, which a design and a closed-loop run carry into different coefficients and
# figures. So ykgen asks NumPy for its AVX-512-free kernels and, on an x86-64 CPU with AVX2
# and FMA (Linux), OpenBLAS for its Haswell kernels: the same files and figures on such
# machines, with AVX-512 or without (docs/generate.md). Both libraries read these once, when
# first imported; a caller that imported NumPy before ykgen, or set a variable itself, keeps
# its own choice (ykgen.libm still gives the design's grids the C library's bits). Names a
# NumPy version does not know are ignored by it.


def _cpu_flags():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


if "numpy" not in sys.modules:
    os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX "
                                                      "AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR")
    if {"avx2", "fma"} <= _cpu_flags():
        os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")

from .errors import YkgenError  # noqa: E402,F401
