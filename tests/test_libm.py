"""The design's bits do not depend on the CPU: ykgen.libm against NumPy without its AVX-512
kernels, the generated files with and without them, and ykgen's request to NumPy."""
import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

from ykgen import libm


def _avx512_dispatch():
    """NumPy's dispatch targets that use AVX-512 when this CPU has any (their names change
    between NumPy versions: AVX512F, AVX512_SKX in 1.x, X86_V4 in 2.x), else []."""
    try:
        from numpy._core import _multiarray_umath as mu
    except ImportError:  # NumPy 1.x
        from numpy.core import _multiarray_umath as mu
    names = [n for n in mu.__cpu_dispatch__ if "AVX512" in n or n == "X86_V4"]
    probe = ("import sys\ntry:\n    from numpy._core import _multiarray_umath as mu\nexcept ImportError:\n"
             f"    from numpy.core import _multiarray_umath as mu\nsys.exit(0 if any(mu.__cpu_features__.get(n) for n in {names!r}) else 1)")
    return names if subprocess.run([sys.executable, "-c", probe],
                                   env={k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
                                   ).returncode == 0 else []


def _run(code, disable=None):
    """``code``'s output in a fresh interpreter, with NumPy's AVX-512 kernels off (disable
    True), or with whatever NumPy chooses on this CPU (False: nothing asked of it)."""
    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    if disable:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(_avx512_dispatch() or ["AVX512F"])
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


X = "np.random.default_rng(7).uniform(-40.0, 40.0, 5000)"


def test_libm_gives_numpy_s_bits_where_numpy_uses_the_c_library():
    code = f"""import numpy as np
x = {X}
ax = np.abs(x)
print(np.exp(x).tobytes().hex()[:4000], np.log10(ax).tobytes().hex(),
      np.arctanh(x / 41).tobytes().hex(), np.geomspace(0.5, 998.0, 4000).tobytes().hex(),
      np.geomspace(1.0, 1e3, 7).tobytes().hex())"""
    x = eval(X)
    ax = np.abs(x)
    ours = " ".join([libm.exp(x).tobytes().hex()[:4000], libm.log10(ax).tobytes().hex(),
                     libm.arctanh(x / 41).tobytes().hex(), libm.geomspace(0.5, 998.0, 4000).tobytes().hex(),
                     libm.geomspace(1.0, 1e3, 7).tobytes().hex()])
    assert _run(code, disable=True) == ours


def test_libm_keeps_numpy_s_infinities_and_nans():
    with np.errstate(all="ignore"):
        assert libm.log10(0.0) == -np.inf and np.isnan(libm.log10(-1.0))
        assert libm.exp(1000.0) == np.inf and libm.exp(-1000.0) == 0.0
        assert libm.arctanh(1.0) == np.inf and np.isnan(libm.arctanh(2.0))
        assert libm.log10(np.array([[1.0, 100.0]])).tolist() == [[0.0, 2.0]]
    g = libm.geomspace(3.0, 7.0, 5)
    assert g[0] == 3.0 and g[-1] == 7.0 and np.all(np.diff(g) > 0)


RENDER = """import hashlib
from ykgen.design.assembly import load_design
from ykgen.codegen import emit
for name in ("gipsa", "strut"):
    files = emit.render(load_design(name), "float32")
    print(name, hashlib.sha256(repr(sorted(files.items())).encode()).hexdigest())"""

#: NumPy's elementary functions of float64, each result one unit in the last place up: what
#: another CPU's kernels may give, on any CPU
NUDGED = """import numpy as np
def _nudge(f):
    def g(*a, **k):
        r = f(*a, **k)
        if isinstance(r, (np.ndarray, np.floating)) and r.dtype == np.float64:
            return np.nextafter(r, np.inf)
        return r
    return g
for n in ("exp", "log", "log10", "power", "arctan2", "arctan", "arcsin", "arccos", "tan", "sinh", "cosh",
          "expm1", "log1p", "arctanh", "cbrt", "geomspace", "logspace"):
    setattr(np, n, _nudge(getattr(np, n)))
"""


@pytest.mark.slow
def test_generated_files_do_not_follow_numpy_s_last_bits():
    ours = _run(RENDER, disable=True)
    # NumPy imported before ykgen, its functions a bit off: the design computes its own
    assert _run(NUDGED + RENDER, disable=True) == ours
    if _avx512_dispatch():
        # and with NumPy's real AVX-512 kernels, where this CPU has them
        assert _run("import numpy\n" + RENDER, disable=False) == ours


def test_ykgen_asks_numpy_for_its_avx512_free_kernels_and_keeps_a_setting_of_the_user_s():
    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    r = subprocess.run([sys.executable, "-c", "import os, ykgen\nprint(os.environ['NPY_DISABLE_CPU_FEATURES'])"],
                       capture_output=True, text=True, env=env, check=True)
    assert "AVX512F" in r.stdout.split() and "X86_V4" in r.stdout.split()
    r = subprocess.run([sys.executable, "-c", "import os, ykgen\nprint(repr(os.environ['NPY_DISABLE_CPU_FEATURES']))"],
                       capture_output=True, text=True, env=dict(env, NPY_DISABLE_CPU_FEATURES=""), check=True)
    assert r.stdout.strip() == "''"
    if _avx512_dispatch():
        # the request takes effect: NumPy's bits are those without its AVX-512 kernels, which
        # differ from its own choice on this CPU
        code = f"import numpy as np\nprint(np.angle(np.exp(1j * {X})).tobytes().hex(), np.power({X}, 0.3).tobytes().hex())"
        ours = _run("import ykgen\n" + code, disable=False)
        assert ours == _run(code, disable=True)
        assert ours != _run(code, disable=False)


@pytest.mark.slow
def test_ykgen_asks_openblas_for_its_haswell_kernels():
    from ykgen import _cpu_flags
    if not {"avx2", "fma"} <= _cpu_flags():
        # CI's x86-64 machines have both: .ci/run sets YKGEN_REQUIRE_FMA so that this runs there
        assert not os.environ.get("YKGEN_REQUIRE_FMA"), "YKGEN_REQUIRE_FMA is set but /proc/cpuinfo has no avx2 and fma"
        pytest.skip("this CPU has no AVX2 and FMA (or is not x86-64 Linux): OpenBLAS keeps its own choice")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    probe = "import os, ykgen\nprint(os.environ.get('OPENBLAS_CORETYPE'))\n" + RENDER.replace('"gipsa", "strut"', '"gipsa",')
    ours = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True).stdout
    assert ours.split("\n")[0] == "Haswell"
    # an AVX-512 Intel CPU would pick SkylakeX kernels, whose design differs in the last bits
    theirs = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                            env=dict(env, OPENBLAS_CORETYPE="Haswell")).stdout
    assert ours == theirs
