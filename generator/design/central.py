"""The LQG central controller (paper, Sec. 3.1; docs/algorithm.md, "Central controller").

Band-limited reference model Sigma_b (eq. 3), augmented model Sigma (eq. 4), state feedback
F = -K_lqr and the one-step *predictor* Kalman gain L_p. The observer is
    x^(k+1) = A~ x^(k) + B~ u(k) + L_p (y(k) - C~ x^(k)),
which is the paper's eq. (5) with its L = -L_p.
"""
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import YkgenError
from .plant import StateSpace
from .. import libm


@dataclass
class Central:
    Atil: np.ndarray   # N x N, diag(A, A_b)
    Btil: np.ndarray   # N
    Ctil: np.ndarray   # N, [Ce, C_b]
    F: np.ndarray      # N, u = F x^  (F = -K)
    Lp: np.ndarray     # N, predictor gain
    n_plant: int
    ref: StateSpace    # Sigma_b
    ref_frequency_hz: float
    weights: dict

    @property
    def N(self):
        return self.Atil.shape[0]

    @property
    def Fx(self):
        return self.F[: self.n_plant]


def reference_model(f_hz, damping, dt):
    """Sigma_b: a band-pass resonator 2 z w s / (s^2 + 2 z w s + w^2) at the structure's natural
    frequency, discretized with a zero-order hold (strictly proper)."""
    w = 2 * np.pi * f_hz
    num, den = [2 * damping * w, 0.0], [1.0, 2 * damping * w, w * w]
    A, B, C, D = scipy.signal.tf2ss(num, den)
    Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((A, B, C, D), dt, "zoh")
    return StateSpace(Ad, Bd.ravel(), Cd.ravel(), dt)


def natural_frequency(plant, fmin=1.0):
    """The frequency where passive isolation amplifies most: the peak of the primary path's
    gain (the secondary path's when there is no primary path), below 0.4 fs."""
    ss = plant.primary if plant.primary is not None else plant.secondary
    f = libm.geomspace(fmin, 0.4 * plant.fs, 4000)
    return float(f[np.argmax(np.abs(ss.freqresp(f)))])


def _pbh(A, M, kind):
    """PBH test on the eigenvalues of A outside the open unit disk."""
    lam = np.linalg.eigvals(A)
    n = A.shape[0]
    for l in lam:
        if abs(l) >= 1.0 - 1e-9:
            if kind == "stabilizable":
                mat = np.hstack([A - l * np.eye(n), M.reshape(n, -1)])
            else:
                mat = np.vstack([A - l * np.eye(n), M.reshape(-1, n)])
            if np.linalg.matrix_rank(mat, tol=1e-8 * max(1.0, np.linalg.norm(mat))) < n:
                return l
    return None


def check_plant(ss, file=None):
    l = _pbh(ss.A, ss.B, "stabilizable")
    if l is not None:
        raise YkgenError(f"the secondary path is not stabilizable: the mode at z = {l:.6g} "
                         "(|z| >= 1) cannot be moved by the command", file)
    l = _pbh(ss.A, ss.C, "detectable")
    if l is not None:
        raise YkgenError(f"the secondary path is not detectable: the mode at z = {l:.6g} "
                         "(|z| >= 1) does not appear in the measurement", file)


def _radius(time_constant_s, dt):
    """alpha = exp(-T/tau) of a prescribed degree of stability; 1 (none) without a tau."""
    return 1.0 if time_constant_s is None else math.exp(-dt / time_constant_s)


def design_central(plant, ref_frequency_hz=None, ref_damping=0.05, control_weight=1.0,
                   band_snr=100.0, input_noise_snr=1.0, observer_time_constant_s=None,
                   regulator_time_constant_s=None):
    """LQG central controller.

    LQR: minimise sum e^2 + rho u^2 on the augmented model, e = C~ x~, with
    rho = control_weight * max|G|^2 so that the weight means the same on any plant's scale.
    Kalman: measurement noise of unit variance; the band model's noise scaled so that its output
    variance is ``band_snr``; noise at the plant input scaled so that its output variance is
    ``input_noise_snr``.
    """
    G = plant.secondary
    check_plant(G)
    dt = G.dt
    f_b = natural_frequency(plant) if ref_frequency_hz is None else float(ref_frequency_hz)
    ref = reference_model(f_b, ref_damping, dt)
    n, nb = G.n, ref.n
    N = n + nb
    Atil = scipy.linalg.block_diag(G.A, ref.A)
    Btil = np.concatenate([G.B, np.zeros(nb)])
    Ctil = np.concatenate([G.C, ref.C])
    f = libm.geomspace(1.0, 0.5 * plant.fs, 3000)
    gmax = float(np.max(np.abs(G.freqresp(f))))
    rho = control_weight * gmax ** 2
    Qx = np.outer(Ctil, Ctil)
    try:
        # method="scipy" always: with slycot installed python-control would switch solvers,
        # and the coefficients (and their hash) must not depend on what else is installed
        # A prescribed degree of stability for the state feedback too: LQR on (A/alpha, B/alpha)
        # puts every pole of A + B F inside |z| = alpha. It is what damps a slow, lightly damped
        # mode (the strut's rope pendulum) that the plain LQR leaves alone because it costs
        # nothing in the weighted output.
        a_r = _radius(regulator_time_constant_s, dt)
        K = dlqr(Atil / a_r, Btil.reshape(-1, 1) / a_r, Qx, np.array([[rho]]))
    except (np.linalg.LinAlgError, ValueError) as e:
        raise YkgenError(f"the LQR Riccati equation has no stabilizing solution ({e})") from None
    F = -np.asarray(K).ravel()
    # Output variances for unit-variance noise, to normalize the noise intensities.
    var_b = _output_variance(ref.A, ref.B, ref.C)
    var_u = _output_variance(G.A, G.B, G.C)
    Gn = np.zeros((N, 2))
    Gn[:n, 0] = G.B
    Gn[n:, 1] = ref.B
    Qn = np.diag([input_noise_snr / var_u, band_snr / var_b])
    try:
        # G Q G^T formed here and symmetrized: python-control checks the product it would
        # form itself for exact symmetry, which rounding can break.
        W = Gn @ Qn @ Gn.T
        W = 0.5 * (W + W.T)
        # A prescribed degree of stability: the Kalman gain of the model scaled by 1/alpha puts
        # every observer pole inside |z| = alpha, so that no observer transient outlives the
        # time constant, however weakly the mode shows in the measurement.
        alpha = _radius(observer_time_constant_s, dt)
        Ls = dlqe(Atil / alpha, np.eye(N), Ctil.reshape(1, -1), W, np.array([[1.0]]))
        Lp = alpha * np.asarray(Ls).ravel()
    except (np.linalg.LinAlgError, ValueError) as e:
        raise YkgenError(f"the Kalman Riccati equation has no stabilizing solution ({e}); a pole "
                         "may be too close to the unit circle") from None
    weights = dict(rho=rho, Qn=Qn, Rn=1.0, gmax=gmax, alpha_regulator=a_r, alpha_observer=alpha)
    return Central(Atil, Btil, Ctil, F, Lp, n, ref, f_b, weights)


# The Riccati equations are scipy's solve_discrete_are, called and finished exactly as
# python-control 0.10's dlqr and dlqe do with method="scipy" (tests/test_central.py checks
# the bits against them): importing python-control loads matplotlib, about a second of
# every command, for two calls.

def _dare_gain(A, B, Q, R, S=None):
    """solve_discrete_are and the gain (B'XB + R)^-1 (B'XA + S'), on C-ordered copies of the
    matrices (the memory layout decides the BLAS calls, and so the bits)."""
    A, B, Q, R = (np.array(M, ndmin=2) for M in (A, B, Q, R))
    if S is None:
        X = scipy.linalg.solve_discrete_are(A, B, Q, R, e=None, s=None)
        return scipy.linalg.solve(B.T @ X @ B + R, B.T @ X @ A)
    S = np.array(S, ndmin=2)
    X = scipy.linalg.solve_discrete_are(A, B, Q, R, e=None, s=S)
    return scipy.linalg.solve(B.T @ X @ B + R, B.T @ X @ A + S.T)


def dlqr(A, B, Q, R):
    """The LQR gain K (u = -K x) of x+ = A x + B u for the cost x'Qx + u'Ru."""
    A, B, Q, R = (np.array(M, ndmin=2, dtype=float) for M in (A, B, Q, R))
    return _dare_gain(A, B, Q, R, np.zeros((Q.shape[0], R.shape[1])))


def dlqe(A, G, C, QN, RN):
    """The Kalman predictor gain L of x+ = A x + G w, y = C x + v, E ww' = QN, E vv' = RN."""
    A, G, C, QN, RN = (np.array(M, ndmin=2, dtype=float) for M in (A, G, C, QN, RN))
    return _dare_gain(A.T, C.T, G @ QN @ G.T, RN).T


def _output_variance(A, B, C):
    X = scipy.linalg.solve_discrete_lyapunov(A, np.outer(B, B))
    return float(C @ X @ C)
