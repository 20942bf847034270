"""Elementary functions of real arrays whose bits do not depend on the CPU.

NumPy dispatches exp, log, log10, pow and their kin on float64 arrays to AVX-512 kernels
where the CPU has them, and to the C library elsewhere; the two differ in the last bit. A
design is a chain of such results (a frequency grid, a peak found on it, a Riccati equation
weighted by it), so one bit in a grid point gives different coefficients in the generated C
on two x86-64 machines. What feeds a design computes these functions here, element by element
with the C library (Python's math module), which gives the same bits as NumPy on a CPU
without AVX-512, whether or not NumPy was imported before ykgen; the rest relies on NumPy's
AVX-512-free kernels, which ykgen asks for when it is imported first (ykgen/__init__.py).
"""
import math

import numpy as np


def _each(f, edge, x):
    """f on each element; where f refuses its argument (a logarithm of zero, an exponential
    that overflows), NumPy's ``edge`` gives its infinity or NaN and its warning."""
    def one(v):
        try:
            return f(v)
        except (ValueError, OverflowError):
            return float(edge(v))
    a = np.asarray(x, float)
    out = np.fromiter((one(v) for v in a.ravel()), float, a.size).reshape(a.shape)
    return out if out.ndim else float(out)


def exp(x):
    return _each(math.exp, np.exp, x)


def log10(x):
    return _each(math.log10, np.log10, x)


def db(x):
    """20 log10(x)."""
    return 20.0 * log10(x)


def arctanh(x):
    return _each(math.atanh, np.arctanh, x)


def geomspace(start, stop, num):
    """np.geomspace(start, stop, num) for positive scalars: the same arithmetic (log10 of the
    ends, a linspace, 10 to its powers, the ends set exactly), each power from the C library."""
    y = np.linspace(math.log10(start), math.log10(stop), int(num))
    out = _each(lambda v: math.pow(10.0, v), lambda v: np.power(10.0, v), y)
    out = np.atleast_1d(out)
    if num > 0:
        out[0] = start
        if num > 1:
            out[-1] = stop
    return out
