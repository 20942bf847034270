"""User models: python-control objects, inline TOML tables, .npz and MATLAB .mat files.

A model source (the [plant.secondary] / [plant.primary] tables of the design file) is either
inline (``num``/``den`` in powers of z^-1, or ``A``/``B``/``C``/``D``, with ``dt`` or
``sample_rate_hz``) or ``file = "model.npz"`` / ``"model.mat"``. In a file, the variables are
found by name: ``num``/``den`` (a transfer function), ``A``, ``B``, ``C`` (and ``D``) with ``A``
square (a state space), or, as MATLAB's identification scripts save them, row vectors ``B``
(numerator) and ``A`` (denominator); the period in ``dt``, ``Ts`` or ``sample_rate_hz``.
``variables = {num = "Bp", den = "Ap", dt = "Ts"}`` names other variables.
"""
from pathlib import Path

import numpy as np

from ..config import MAX_RATE_HZ
from ..errors import YkgenError
from . import plant
from .plant import from_ss, from_tf


def from_control(sys, what="model", delay=False):
    """A python-control StateSpace or TransferFunction (discrete, SISO)."""
    import control
    if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
        raise YkgenError(f"{what}: expected a python-control StateSpace or TransferFunction, got {type(sys).__name__}")
    if not sys.isdtime(strict=True):
        raise YkgenError(f"{what}: the model is continuous; discretize it first (e.g. control.c2d(sys, dt, 'zoh'))")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise YkgenError(f"{what}: must be SISO, has {sys.ninputs} inputs and {sys.noutputs} outputs")
    dt = float(sys.dt) if sys.dt is not True else None
    if dt is None:
        raise YkgenError(f"{what}: the model has an unspecified sampling period (dt=True); give a number")
    s = control.ss(sys)
    if isinstance(sys, control.TransferFunction):
        den = np.asarray(sys.den[0][0], float)
        with plant.polynomial_hint(s.nstates, den / den[0] if den.size and den[0] else None):
            return from_ss(s.A, s.B, s.C, s.D, dt, what, delay=delay)
    return from_ss(s.A, s.B, s.C, s.D, dt, what, delay=delay)


def _load_vars(path, file):
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        if suffix == ".mat":
            import scipy.io
            return {k: v for k, v in scipy.io.loadmat(str(path)).items() if not k.startswith("__")}
    except FileNotFoundError:
        raise YkgenError(f"model file '{path}' does not exist", file) from None
    except Exception as e:  # corrupt file: say which
        raise YkgenError(f"cannot read model file '{path}': {e}", file) from None
    raise YkgenError(f"model file '{path}': unsupported type '{suffix}' (use .npz or .mat)", file)


def _numbers(v, what, name, file, key):
    """The numbers of a model variable; strings, booleans and tables are refused (numpy would
    convert "0.5" silently)."""
    def bad(x):
        return isinstance(x, (str, bytes, bool, dict)) or (isinstance(x, list) and any(bad(y) for y in x))
    if bad(v):
        raise YkgenError(f"{what}: {name} must hold numbers only", file, f"{key}.{name}" if key else None)
    a = np.asarray(v)
    if a.dtype.kind not in "iuf":
        raise YkgenError(f"{what}: {name} must hold real numbers only (found {a.dtype})", file,
                         f"{key}.{name}" if key else None)
    return a.astype(float)


def _dt_of(d, names, what, file, key):
    def scalar(k):
        a = _numbers(d[k], what, k, file, key).ravel()
        if a.size != 1:
            raise YkgenError(f"{what}: {k} must be one number, got {a.size}", file, key)
        return float(a[0])
    for k in ([names["dt"]] if names.get("dt") in d else []) + ["dt", "Ts"]:
        if k in d:
            dt = scalar(k)
            break
    else:
        if "sample_rate_hz" not in d:
            raise YkgenError(f"{what}: no sampling period (give dt, Ts or sample_rate_hz)", file, key)
        fs = scalar("sample_rate_hz")
        if not (np.isfinite(fs) and 1.0 <= fs <= MAX_RATE_HZ):
            raise YkgenError(f"{what}: sample_rate_hz must lie between 1 Hz and {MAX_RATE_HZ:g} Hz, got {fs:g}",
                             file, key)
        return 1.0 / fs
    if not (np.isfinite(dt) and 1.0 / MAX_RATE_HZ <= dt <= 1.0):
        raise YkgenError(f"{what}: the sampling period must lie between {1 / MAX_RATE_HZ:g} s and 1 s, got {dt:g}",
                         file, key)
    return dt


def from_source(src, what, file=None, key=None, base_dir=".", delay=False):
    """A model from a design-file table (see the module docstring)."""
    names = src.get("variables", {}) or {}
    if not (isinstance(names, dict) and all(isinstance(v, str) for v in names.values())):
        raise YkgenError(f"{what}: variables must be a table of variable names, e.g. {{num = \"Bp\"}}", file,
                         f"{key}.variables" if key else None)
    if "file" in src:
        if not isinstance(src["file"], str) or not src["file"]:
            raise YkgenError(f"{what}: file must be a file name", file, f"{key}.file" if key else None)
        path = Path(base_dir) / src["file"]
        d = _load_vars(path, file)
        where = f"{what} (from {path.name})"
        extra = [k for k in src if k not in ("file", "variables")]
        if extra:
            raise YkgenError(f"give either file or inline numbers, not both (also: {', '.join(extra)})", file, key)
    else:
        d = {k: v for k, v in src.items() if k != "variables"}
        for k in ("num", "den", "A", "B", "C", "D"):
            if k in d:
                d[k] = _numbers(d[k], what, k, file, key)
        where = what
    try:
        dt = _dt_of(d, names, where, file, key)
        num_k, den_k = names.get("num", "num"), names.get("den", "den")
        if num_k in d and den_k in d:
            return from_tf(d[num_k], d[den_k], dt, where, file, delay)
        if "A" in d and "B" in d:
            A = np.atleast_2d(np.asarray(d["A"], float))
            if "C" in d and A.shape[0] == A.shape[1] and A.shape[0] >= 1 and not (A.shape[0] == 1 and np.asarray(d["C"]).size != 1):
                return from_ss(A, d["B"], d["C"], d.get("D", 0.0), dt, where, file, delay)
            if A.shape[0] == 1:  # MATLAB identification convention: B = numerator, A = denominator
                return from_tf(np.asarray(d["B"], float).ravel(), A.ravel(), dt, where, file, delay)
        raise YkgenError(f"{where}: found neither num/den nor A/B/C (variables present: "
                         f"{', '.join(sorted(d)) or 'none'})", file, key)
    except YkgenError as e:
        raise e.located(file, key)
    except (TypeError, ValueError) as e:
        raise YkgenError(f"{where}: malformed numbers ({e})", file, key) from None


def check_same_rate(a, b, what_a, what_b, file=None):
    if abs(a.dt - b.dt) > 1e-12 * max(a.dt, b.dt):
        raise YkgenError(f"sampling-rate mismatch: {what_a} is at {1 / a.dt:g} Hz but {what_b} at "
                         f"{1 / b.dt:g} Hz", file)


