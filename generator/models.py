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

from .errors import YkgenError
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


def _dt_of(d, names, what, file, key):
    if names.get("dt") in d:
        return float(np.asarray(d[names["dt"]]).ravel()[0])
    for k in ("dt", "Ts"):
        if k in d:
            return float(np.asarray(d[k]).ravel()[0])
    if "sample_rate_hz" in d:
        fs = float(np.asarray(d["sample_rate_hz"]).ravel()[0])
        if not fs > 0:
            raise YkgenError(f"{what}: sample_rate_hz must be positive", file, key)
        return 1.0 / fs
    raise YkgenError(f"{what}: no sampling period (give dt, Ts or sample_rate_hz)", file, key)


def from_source(src, what, file=None, key=None, base_dir=".", delay=False):
    """A model from a design-file table (see the module docstring)."""
    names = dict(src.get("variables", {}) or {})
    if "file" in src:
        path = Path(base_dir) / src["file"]
        d = _load_vars(path, file)
        where = f"{what} (from {path.name})"
        extra = [k for k in src if k not in ("file", "variables")]
        if extra:
            raise YkgenError(f"give either file or inline numbers, not both (also: {', '.join(extra)})", file, key)
    else:
        d = {k: v for k, v in src.items() if k != "variables"}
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


