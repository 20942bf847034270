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
for prec in ("float32",):
    files = emit.render(load_design("gipsa"), prec)
    print(prec, hashlib.sha256(repr(sorted(files.items())).encode()).hexdigest())"""


@pytest.mark.slow
def test_generated_files_do_not_depend_on_avx512():
    if not _avx512_dispatch():
        pytest.skip("this CPU has no AVX-512: NumPy's two paths cannot be compared here")
    # numpy imported first keeps its AVX-512 kernels: the design's own functions must not care
    assert _run("import numpy\n" + RENDER, disable=False) == _run(RENDER, disable=True)


def test_ykgen_asks_numpy_for_its_avx512_free_kernels():
    if not _avx512_dispatch():
        pytest.skip("this CPU has no AVX-512: NumPy's two paths cannot be compared here")
    code = f"import numpy as np\nprint(np.angle(np.exp(1j * {X})).tobytes().hex(), np.power({X}, 0.3).tobytes().hex())"
    ours = _run("import ykgen\n" + code, disable=False)
    assert ours == _run(code, disable=True)
    assert ours != _run(code, disable=False)   # that NumPy's own choice differs here


def test_a_setting_of_the_user_s_own_is_kept():
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="")
    r = subprocess.run([sys.executable, "-c", "import os, ykgen\nprint(repr(os.environ['NPY_DISABLE_CPU_FEATURES']))"],
                       capture_output=True, text=True, env=env, check=True)
    assert r.stdout.strip() == "''"
    env.pop("NPY_DISABLE_CPU_FEATURES")
    r = subprocess.run([sys.executable, "-c", "import os, ykgen\nprint(os.environ['NPY_DISABLE_CPU_FEATURES'])"],
                       capture_output=True, text=True, env=env, check=True)
    assert "AVX512F" in r.stdout.split() and "X86_V4" in r.stdout.split()


@pytest.mark.slow
def test_ykgen_asks_openblas_for_its_haswell_kernels():
    from ykgen import _cpu_flags
    if not {"avx2", "fma"} <= _cpu_flags():
        pytest.skip("this CPU has no AVX2 and FMA (or is not x86-64 Linux): OpenBLAS keeps its own choice")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    probe = "import os, ykgen\nprint(os.environ.get('OPENBLAS_CORETYPE'))\n" + RENDER
    ours = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, check=True).stdout
    assert ours.split("\n")[0] == "Haswell"
    # an AVX-512 Intel CPU would pick SkylakeX kernels, whose design differs in the last bits
    theirs = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                            env=dict(env, OPENBLAS_CORETYPE="Haswell")).stdout
    assert ours == theirs
