"""A state-space model from one record: N4SID for A and C (the ``nfoursid`` package, a
maintained PO-MOESP/N4SID implementation on PyPI), then the input matrix B, the feedthrough D
and the initial state by linear least squares on the output error, with the order chosen by
Akaike's criterion over the candidates (or given).

Why B and D by least squares: with A and C fixed the simulated output is linear in B, D and
x0, so the output-error optimum is one linear solve. N4SID's own B and D come from a
one-step-ahead fit that weighs high-frequency noise as much as the lightly damped modes; the
output-error refit is what the validation (the simulated output on held-out data) judges, and
it lets D be held at zero: a sampled plant with a hold and a computation delay has none.
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from ..errors import YkgenError

#: samples of estimation data per block row that N4SID's Hankel matrices need at the least
SAMPLES_PER_BLOCK_ROW = 8
#: the longer horizon tried, in multiples of (the largest order + 1)
BLOCK_ROWS_LONG = 2.5


@dataclass
class Model:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    dt: float
    order: int
    block_rows: int
    singular_values: np.ndarray
    aic: dict                      # order -> Akaike's criterion on the estimation data
    chosen_by: str                 # "aic" or "given"
    notes: list = field(default_factory=list)

    def freqresp(self, f_hz):
        from ..design.plant import frequency_response
        z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(f_hz, float)) * self.dt)
        return frequency_response(self.A, self.B.reshape(-1, 1), self.C.reshape(1, -1), z)[:, 0, 0] + self.D


def markov_rows(A, C, n):
    """C A^k for k = 0 .. n-1, as rows: by doubling (rows m .. 2m-1 are rows 0 .. m-1 times
    A^m), log2(n) matrix products instead of n vector products."""
    out = np.empty((n, A.shape[0]))
    if n == 0:
        return out
    out[0] = C
    m, P = 1, np.asarray(A, float)
    while m < n:
        k = min(m, n - m)
        out[m:m + k] = out[:k] @ P
        m += k
        P = P @ P
    return out


def output_regressors(A, C, u, feedthrough):
    """Columns whose combination with (B, x0[, D]) is the simulated output of (A, B, C, D) from
    x0: y(k) = sum_m C A^(k-1-m) B u(m) + C A^k x0 + D u(k)."""
    N = u.shape[0]
    H = markov_rows(A, C, N)
    conv = scipy.signal.fftconvolve(H, u[:, None], axes=0)[:N]
    phi_b = np.vstack([np.zeros((1, A.shape[0])), conv[:-1]])
    cols = [phi_b, H]
    if feedthrough:
        cols.append(u[:, None])
    return np.hstack(cols)


def fit_bd(A, C, u, y, feedthrough):
    """Least-squares B, x0 and D (0 unless ``feedthrough``) for fixed A, C; returns
    (B, x0, D, simulated output)."""
    n = A.shape[0]
    R = output_regressors(A, C, u, feedthrough)
    scale = np.linalg.norm(R, axis=0)
    scale[scale == 0] = 1.0
    theta, *_ = np.linalg.lstsq(R / scale, y, rcond=None)
    theta = theta / scale
    B, x0 = theta[:n], theta[n:2 * n]
    D = float(theta[2 * n]) if feedthrough else 0.0
    return B, x0, D, R @ theta


def _stabilized(A):
    """A with every eigenvalue on or outside the unit circle reflected inside (lambda ->
    lambda / |lambda|^2, which keeps the frequency and the damping's magnitude); the number moved."""
    lam, V = np.linalg.eig(A)
    out = np.abs(lam) >= 1.0
    if not out.any():
        return A, 0
    lam = np.where(out, lam / np.abs(lam) ** 2 * (1 - 1e-9), lam)
    return np.real(V @ np.diag(lam) @ np.linalg.inv(V)), int(out.sum())


def _observability_decomposition(nf, u, y, i):
    """The SVD of N4SID's oblique projection, as nfoursid's system identification computes it
    (R32 R22^+ [U; Y] over the block Hankel matrices), but thin: nfoursid takes the full SVD,
    whose right factor has N^2 entries (3 GB for a 20 000-sample record), of which only the
    first rows are used. Computed once; each candidate order's state sequence is its leading
    rows (nfoursid's reduce_decomposition), where system_identification(rank=n) would take
    an SVD per order."""
    from nfoursid.utils import Decomposition, Utils
    uy = np.concatenate([Utils.block_hankel_matrix(u.reshape(-1, 1), i), Utils.block_hankel_matrix(y.reshape(-1, 1), i)])
    obs = nf.R32 @ np.linalg.pinv(nf.R22) @ uy
    lu, s, vh = np.linalg.svd(obs, full_matrices=False)
    return Decomposition(lu, np.diag(s), vh)


def n4sid(u, y, fs, order=None, max_order=40, block_rows=None, feedthrough=False):
    """Identify (A, B, C, D) from the input ``u`` and the output ``y`` sampled at ``fs``."""
    try:
        import pandas as pd
        from nfoursid.nfoursid import NFourSID
        from nfoursid.utils import Utils
    except ImportError:
        raise YkgenError("ykgen identify needs the nfoursid package: pip install 'ykgen[identify]' "
                         "(or pip install nfoursid==1.0.2)") from None

    N = u.shape[0]
    top = int(order) if order is not None else int(max_order)
    if block_rows is not None:
        rows = [int(block_rows)]
        if rows[0] <= top:
            what = "--order" if order is not None else "--max-order"
            raise YkgenError(f"--block-rows must exceed {what} ({top}), got {rows[0]}")
    else:
        # the horizon: one past the largest order, and a longer one (which sees slow, lightly
        # damped modes that a short horizon at a high sample rate misses), where the record
        # allows it; the criterion compares them
        rows = [top + 1] + [r for r in (int(BLOCK_ROWS_LONG * (top + 1)),) if SAMPLES_PER_BLOCK_ROW * r <= N]
    if N < SAMPLES_PER_BLOCK_ROW * rows[0]:
        raise YkgenError(f"too few samples for order {top}: {N} to estimate from, N4SID with {rows[0]} block rows "
                         f"needs at least {SAMPLES_PER_BLOCK_ROW * rows[0]}; give a longer record or a lower "
                         "--order/--max-order")
    best = None
    for i in rows:
        m = _n4sid_rows(NFourSID, Utils, pd, u, y, fs, order, top, i, feedthrough)
        if best is None or min(m.aic.values()) < min(best.aic.values()):
            best = m
    return best


def _n4sid_rows(NFourSID, Utils, pd, u, y, fs, order, top, i, feedthrough):
    N = u.shape[0]
    nf = NFourSID(pd.DataFrame({"u": u, "y": y}), output_columns=["y"], input_columns=["u"], num_block_rows=i)
    nf.subspace_identification()
    sv = np.diag(nf.R32_decomposition.eigenvalues).copy()
    full = _observability_decomposition(nf, u, y, i)
    candidates = [top] if order is not None else list(range(1, top + 1))
    aic, fits = {}, {}
    for n in candidates:
        nf.x_dim = n
        ss, _ = nf._identify_state_space(Utils.reduce_decomposition(full, n))
        A, C = np.asarray(ss.a, float), np.asarray(ss.c, float).ravel()
        if not np.all(np.isfinite(A)) or not np.all(np.isfinite(C)):
            continue
        A, moved = _stabilized(A)
        B, x0, D, yhat = fit_bd(A, C, u, y, feedthrough)
        err = y - yhat
        # below rounding every order fits alike: the floor lets the penalty pick the smallest
        var = max(float(err @ err) / N, 1e-24 * float(y @ y) / N)
        p = 3 * n + (1 if feedthrough else 0)   # A's n eigenvalues' worth, B, and the initial state
        aic[n] = N * np.log(max(var, 1e-300)) + 2 * p
        fits[n] = (A, B, C, D, moved)
    if not fits:
        raise YkgenError("N4SID found no usable model in the record (every candidate order failed)")
    best = min(aic, key=aic.get) if order is None else top
    A, B, C, D, moved = fits[best]
    m = Model(A, B, C, D, 1.0 / fs, best, i, sv, aic, "aic" if order is None else "given")
    if moved:
        m.notes.append(f"{moved} pole(s) on or outside the unit circle reflected inside (a stable structure has none)")
    return m


def reduce(model, order):
    """Discrete-time balanced truncation to ``order`` states (slycot's AB09AD, square-root
    method, dico = 'D'); D is kept. Returns (reduced Model, the error bound 2 x the sum of the
    discarded Hankel singular values on |G - G_r| over the unit circle, the Hankel singular
    values)."""
    if order >= model.order:
        raise YkgenError(f"--reduce {order} is not below the identified order {model.order}")
    if order < 1:
        raise YkgenError(f"--reduce must be at least 1, got {order}")
    try:
        from slycot import ab09ad
    except ImportError:
        raise YkgenError("--reduce needs slycot (pip install slycot)") from None
    n = model.order
    nr, Ar, Br, Cr, hsv = ab09ad("D", "B", "N", n, 1, 1, model.A.copy(), model.B.reshape(-1, 1).copy(),
                                 model.C.reshape(1, -1).copy(), nr=order)
    hsv = np.asarray(hsv)
    bound = 2.0 * float(np.sum(hsv[nr:]))
    r = Model(np.asarray(Ar)[:nr, :nr], np.asarray(Br)[:nr, 0], np.asarray(Cr)[0, :nr], model.D, model.dt, int(nr),
              model.block_rows, model.singular_values, model.aic, model.chosen_by, list(model.notes))
    r.notes.append(f"reduced from order {n} to {nr} by balanced truncation: |G - G_r| at most {bound:.3g}")
    return r, bound, hsv
