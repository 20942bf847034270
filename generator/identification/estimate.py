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
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from ..errors import YkgenError
from .. import libm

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
    refined: bool = False          # the poles moved from N4SID's by refine()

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
        aic[n] = N * math.log(max(var, 1e-300)) + 2 * p
        fits[n] = (A, B, C, D, moved)
    if not fits:
        raise YkgenError("N4SID found no usable model in the record (every candidate order failed)")
    best = min(aic, key=aic.get) if order is None else top
    A, B, C, D, moved = fits[best]
    m = Model(A, B, C, D, 1.0 / fs, best, i, sv, aic, "aic" if order is None else "given")
    if moved:
        m.notes.append(f"{moved} pole(s) on or outside the unit circle reflected inside (a stable structure has none)")
    return m


#: the refinement's iterations at the most (each one Jacobian; it usually stops in 5 to 20)
REFINE_MAX_EVALUATIONS = 60
#: it stops when a step lowers the sum of squares by less than this fraction
REFINE_FTOL = 1e-5
#: directions of the regressors' Gram matrix below this fraction of its largest eigenvalue
#: are left out (they are rounding)
GRAM_RCOND = 1e-13


def _modal_poles(A):
    """A's eigenvalues as (complex ones with positive imaginary part, real ones)."""
    lam = np.linalg.eigvals(A)
    tol = 1e-10 * max(1.0, float(np.max(np.abs(lam))))
    pairs = lam[lam.imag > tol]
    real = lam[np.abs(lam.imag) <= tol].real
    return pairs, real


class _OutputError:
    """The output error of a model with the given poles, B, x0 (and D) by least squares, as a
    function of the poles (variable projection, Golub and Pereyra): each pole pair is a
    second-order section 1 / (1 - 2 r cos(t) z^-1 + r^2 z^-2) and each real pole a first-order
    one, whose outputs for u and whose free responses span every model with those poles. The
    parameters are atanh(r) and t per pair and atanh(lambda) per real pole, so that every
    step stays stable. The Jacobian is Kaufman's: the derivative of the fitted output, projected
    off the span of the regressors; each section's derivative is its fitted output filtered once
    more by its own denominator."""

    def __init__(self, u, y, n_pairs, feedthrough):
        self.u, self.y, self.k, self.feedthrough = u, y, n_pairs, feedthrough
        self.imp = np.zeros(u.shape[0])
        self.imp[0] = 1.0
        self._at = None

    def poles(self, p):
        k = self.k
        return np.tanh(p[:k]), p[k:2 * k], np.tanh(p[2 * k:])

    def _solve(self, p):
        if self._at is not None and np.array_equal(self._at[0], p):
            return self._at[1]
        r, t, lam = self.poles(p)
        u, N = self.u, self.u.shape[0]
        cols, dens = [], []
        for ri, ti in zip(r, t):
            a = np.array([1.0, -2.0 * ri * np.cos(ti), ri * ri])
            x = scipy.signal.lfilter([0.0, 1.0], a, u)
            h = scipy.signal.lfilter([1.0], a, self.imp)
            cols += [x, np.concatenate([[0.0], x[:-1]]), h, np.concatenate([[0.0], h[:-1]])]
            dens.append(a)
        for li in lam:
            a = np.array([1.0, -li])
            cols += [scipy.signal.lfilter([0.0, 1.0], a, u), scipy.signal.lfilter([1.0], a, self.imp)]
            dens.append(a)
        if self.feedthrough:
            cols.append(u)
        R = np.column_stack(cols)
        scale = np.linalg.norm(R, axis=0)
        scale[scale == 0] = 1.0
        Rs = R / scale
        # the span of the regressors from their Gram matrix (a tenth of a QR's time on records
        # of 10^4 samples), without the directions that add nothing to it, and one step of
        # refinement of the least-squares solution for the accuracy the squared condition loses
        w, V = np.linalg.eigh(Rs.T @ Rs)
        keep = w > w[-1] * GRAM_RCOND
        Uq = (Rs @ V[:, keep]) / np.sqrt(w[keep])
        G_inv = (V[:, keep] / w[keep]) @ V[:, keep].T
        th = G_inv @ (Rs.T @ self.y)
        th += G_inv @ (Rs.T @ (self.y - Rs @ th))
        fitted = Rs @ th
        self._at = (p.copy(), (R, th / scale, Uq, dens, fitted))
        return self._at[1]

    def residual(self, p):
        return self.y - self._solve(p)[4]

    def jacobian(self, p):
        R, coef, Uq, dens, _ = self._solve(p)
        r, t, lam = self.poles(p)
        k, N = self.k, self.u.shape[0]
        J = np.empty((N, p.shape[0]))
        for i, a in enumerate(dens):
            if i < k:
                sec = R[:, 4 * i:4 * i + 4] @ coef[4 * i:4 * i + 4]
                w = scipy.signal.lfilter([0.0, 1.0], a, sec)          # d sec / d a1 = -w
                w2 = np.concatenate([[0.0], w[:-1]])                   # d sec / d a2 = -w2
                ri, ti = r[i], t[i]
                # a1 = -2 r cos t, a2 = r^2, r = tanh(p); the residual's derivative is the
                # fitted output's with the opposite sign
                J[:, i] = -(2.0 * np.cos(ti) * w - 2.0 * ri * w2) * (1.0 - ri * ri)
                J[:, k + i] = 2.0 * ri * np.sin(ti) * w
            else:
                j = 4 * k + 2 * (i - k)
                sec = R[:, j:j + 2] @ coef[j:j + 2]
                w = scipy.signal.lfilter([0.0, 1.0], a, sec)           # d sec / d lambda
                J[:, 2 * k + (i - k)] = -w * (1.0 - lam[i - k] ** 2)
        return J - Uq @ (Uq.T @ J)


def refine(model, u, y, feedthrough=False):
    """The model's poles moved to minimize the simulated output's error on (u, y), from N4SID's
    as the start (the prediction-error refinement of MATLAB's ``ssest``; for an output-error
    model the prediction error is the simulation error), by scipy's least_squares; then B and D
    by least squares as for N4SID's own poles. Returns (the refined Model, cost before, cost
    after); the model unchanged if the refinement does not lower the cost."""
    pairs, real = _modal_poles(model.A)
    if pairs.size * 2 + real.size != model.order:
        return model, None, None
    # no pole slower than ten records: a slower one is a trend the record cannot tell from
    # an integrator, and at 1 the model would be one
    rmax = 1.0 - 0.1 / u.shape[0]
    hi = math.atanh(rmax)
    k = pairs.size
    p0 = np.concatenate([libm.arctanh(np.minimum(np.abs(pairs), rmax)), np.angle(pairs),
                         libm.arctanh(np.clip(real, -rmax, rmax))])
    lo_b = np.concatenate([np.full(k, -hi), np.full(k, -np.inf), np.full(real.size, -hi)])
    hi_b = np.concatenate([np.full(k, hi), np.full(k, np.inf), np.full(real.size, hi)])
    p0 = np.clip(p0, np.nextafter(lo_b, 0), np.nextafter(hi_b, 0))
    oe = _OutputError(u, y, k, feedthrough)
    c0 = float(np.sum(oe.residual(p0) ** 2))
    try:
        sol = scipy.optimize.least_squares(oe.residual, p0, jac=oe.jacobian, bounds=(lo_b, hi_b), method="trf",
                                           x_scale="jac", ftol=REFINE_FTOL, max_nfev=REFINE_MAX_EVALUATIONS)
    except (np.linalg.LinAlgError, ValueError):
        return model, c0, c0
    c1 = float(np.sum(oe.residual(sol.x) ** 2))
    if not np.isfinite(c1) or c1 >= c0:
        return model, c0, c0
    r, t, lam = oe.poles(sol.x)
    n = model.order
    A = np.zeros((n, n))
    C = np.zeros(n)
    for i, (ri, ti) in enumerate(zip(r, t)):
        sg, om = ri * np.cos(ti), ri * np.sin(ti)
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[sg, om], [-om, sg]]
        C[2 * i] = 1.0
    for j, li in enumerate(lam):
        A[2 * r.size + j, 2 * r.size + j] = li
        C[2 * r.size + j] = 1.0
    B, _, D, _ = fit_bd(A, C, u, y, feedthrough)
    out = Model(A, B, C, D, model.dt, n, model.block_rows, model.singular_values, model.aic, model.chosen_by,
                list(model.notes), refined=True)
    out.notes.append(f"poles refined by minimizing the simulated output's error (prediction-error method, "
                     f"{sol.nfev} evaluations): its sum of squares {c0:.4g} -> {c1:.4g} on the estimation data")
    return out, c0, c1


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
              model.block_rows, model.singular_values, model.aic, model.chosen_by, list(model.notes), model.refined)
    r.notes.append(f"reduced from order {n} to {nr} by balanced truncation: |G - G_r| at most {bound:.3g}")
    return r, bound, hsv
