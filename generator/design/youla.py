"""Youla parameterization (paper, Sec. 3.2; docs/algorithm.md).

Q(z) = sum_q theta_q beta_q(z) F(z). F(z) is a strictly proper low-pass; the basis beta is the
paper's delay line, a spaced delay line, or an orthonormal Laguerre basis. T11, T12, T21, T22
are evaluated from the full interconnection of the design model with the J block, so they are
an independent check of the shortcuts the step uses (T22 = 0, T12 of order n).
"""
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..errors import YkgenError
from .plant import StateSpace, checked_response, dense_response, frequency_response

BASES = ("delay", "spaced_delay", "laguerre", "kautz")


def kautz_parameters(f_hz, damping, dt):
    """The two-parameter Kautz basis (Heuberger, Van den Hof, Wahlberg, ch. 2) with its pole
    pair at an analog f_hz and damping mapped by z = exp(s dt): denominator
    z^2 + b (c - 1) z - c, so c = -|xi|^2 and b = 2 Re(xi) / (1 + |xi|^2)."""
    w = 2 * np.pi * f_hz
    xi = np.exp(complex(-damping * w, w * np.sqrt(1.0 - damping ** 2)) * dt)
    c = -abs(xi) ** 2
    b = 2 * xi.real / (1 - c)
    return float(b), float(c)


def lowpass(corner_hz, dt, order=2):
    """F(z): analog Butterworth low-pass at ``corner_hz`` through a zero-order hold: strictly
    proper, unit gain at DC."""
    if not 0 < corner_hz < 0.5 / dt:
        raise YkgenError(f"the Q filter corner {corner_hz} Hz must lie between 0 and the Nyquist "
                         f"frequency {0.5 / dt:g} Hz")
    b, a = scipy.signal.butter(order, 2 * np.pi * corner_hz, analog=True)
    A, B, C, D = scipy.signal.tf2ss(b, a)
    Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((A, B, C, D), dt, "zoh")
    return StateSpace(Ad, Bd.ravel(), Cd.ravel(), dt)


@dataclass
class Basis:
    """The basis bank beta(z): one input, n_q outputs."""

    kind: str
    n_q: int
    spacing: int = 1      # delay kinds
    pole: float = 0.0     # laguerre
    kautz_b: float = 0.0  # kautz: denominator z^2 + b (c - 1) z - c
    kautz_c: float = 0.0
    kautz_hz: float = 0.0  # kautz: the pole pair's natural frequency, for the record

    def __post_init__(self):
        if self.kind not in BASES:
            raise YkgenError(f"unknown Q basis '{self.kind}'; choose one of {', '.join(BASES)}")
        if self.n_q < 1:
            raise YkgenError(f"n_q must be at least 1, got {self.n_q}")
        if self.kind == "delay":
            self.spacing = 1
        if self.kind in ("delay", "spaced_delay") and self.spacing < 1:
            raise YkgenError(f"the delay spacing must be a positive integer, got {self.spacing}")
        if self.kind == "laguerre" and not 0.0 <= self.pole < 1.0:
            raise YkgenError(f"the Laguerre pole must lie in [0, 1), got {self.pole}")
        if self.kind == "kautz":
            if self.n_q % 2:
                raise YkgenError(f"the Kautz basis comes in pairs: n_q must be even, got {self.n_q}")
            if not (np.all(np.abs(self.kautz_b) < 1.0) and np.all(np.abs(self.kautz_c) < 1.0)):
                raise YkgenError("the Kautz pole pair must lie inside the unit circle")

    def section(self, k):
        """(b, c) of the Kautz basis's section k: one pair for all, or one pair per section."""
        b, c = np.atleast_1d(self.kautz_b), np.atleast_1d(self.kautz_c)
        return float(b[k % len(b)]), float(c[k % len(c)])

    @property
    def n_states(self):
        if self.kind == "laguerre":
            return self.n_q  # p(k-1) and one state per all-pass section
        if self.kind == "kautz":
            # w(k-1), w(k-2) of each second-order section, then the sections' newest w,
            # kept from the output until the advance
            return 3 * self.n_q // 2
        return (self.n_q - 1) * self.spacing

    def freqresp(self, z):
        """beta_q(z) at the points z: array (len(z), n_q)."""
        z = np.atleast_1d(np.asarray(z, complex))
        q = np.arange(self.n_q)
        if self.kind == "laguerre":
            a = self.pole
            zi = 1.0 / z
            first = np.sqrt(1 - a * a) / (1 - a * zi)
            allpass = (zi - a) / (1 - a * zi)
            return first[:, None] * allpass[:, None] ** q[None, :]
        if self.kind == "kautz" and np.ndim(self.kautz_b) == 0:
            # one pair for all sections: the all-pass to a power, not the per-section product
            # below, so that theta* and the bounds built on it keep their last bits
            b, c = self.kautz_b, self.kautz_c
            den = z * z + b * (c - 1) * z - c
            ap = (-c * z * z + b * (c - 1) * z + 1) / den
            even = np.sqrt(1 - c * c) * z * (z - b) / den
            odd = np.sqrt((1 - c * c) * (1 - b * b)) * z / den
            pair = ap[:, None] ** (q[None, :] // 2)
            return np.where(q[None, :] % 2 == 0, even[:, None], odd[:, None]) * pair
        if self.kind == "kautz":
            # a pole pair per section: the all-pass factors of the sections before q multiply
            out = np.empty((len(z), self.n_q), complex)
            pair = np.ones(len(z), complex)
            for k in range(self.n_q // 2):
                b, c = self.section(k)
                den = z * z + b * (c - 1) * z - c
                out[:, 2 * k] = np.sqrt(1 - c * c) * z * (z - b) / den * pair
                out[:, 2 * k + 1] = np.sqrt((1 - c * c) * (1 - b * b)) * z / den * pair
                pair = pair * (-c * z * z + b * (c - 1) * z + 1) / den
            return out
        return z[:, None] ** (-(q * self.spacing))[None, :]


def interconnection(G, central):
    """State space of the design model G with the J block. States [x (n), x^ (N)];
    inputs [w_d, y_Q]; outputs [e, eps]. Returns (A, B, C) with B (n+N, 2), C (2, n+N)."""
    n, N = G.n, central.N
    F, Lp, At, Bt, Ct = central.F, central.Lp, central.Atil, central.Btil, central.Ctil
    A = np.zeros((n + N, n + N))
    A[:n, :n] = G.A
    A[:n, n:] = np.outer(G.B, F)
    A[n:, :n] = np.outer(Lp, G.C)
    A[n:, n:] = At + np.outer(Bt, F) - np.outer(Lp, Ct)
    B = np.zeros((n + N, 2))
    B[:n, 1] = G.B
    B[n:, 0] = Lp
    B[n:, 1] = Bt
    C = np.zeros((2, n + N))
    C[0, :n] = G.C
    C[1, :n] = G.C
    C[1, n:] = -Ct
    D = np.array([[1.0, 0.0], [1.0, 0.0]])
    return A, B, C, D


def t_blocks(G, central, f_hz):
    """T11, T12, T21, T22 at the frequencies f_hz (complex arrays)."""
    A, B, C, D = interconnection(G, central)
    z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(f_hz, float)) * G.dt)
    out = _interconnection_response(G, central, A, B, C, z) + D
    return out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1]


def _interconnection_response(G, central, A, B, C, z):
    """C (zI - A)^-1 B of the interconnection at the points z, by the separation principle.

    In the coordinates (x, x^ - [x; 0]) the interconnection is block upper triangular,
    [[A + B F_x, B F], [0, A~ - L_p C~]]: the plant under the state feedback and the observer's
    error. Their poles can coincide (a prescribed degree of stability puts both sets on one
    circle), which makes one eigendecomposition of the whole useless, but each block's own is
    well conditioned; the resolvent of a block-triangular matrix needs only those two. Each
    block's response is O(n^2) a point instead of a dense solve of order n + N. The full
    interconnection is still solved directly at a few points, and if the fast path disagrees
    there every point is solved directly."""
    n, N = G.n, central.N
    E = np.zeros((N, n))
    E[:n, :n] = np.eye(n)
    P = np.eye(n + N)
    P[n:, :n] = -E
    Pinv = np.eye(n + N)
    Pinv[n:, :n] = E
    At, Bt, Ct = P @ A @ Pinv, P @ B, C @ Pinv
    A11, A12, A22 = At[:n, :n], At[:n, n:], At[n:, n:]

    def direct(zs):
        return dense_response(A, B, C, zs)

    try:
        l1, V1 = np.linalg.eig(A11)
        l2, V2 = np.linalg.eig(A22)
        b1, b2 = np.linalg.solve(V1, Bt[:n]), np.linalg.solve(V2, Bt[n:])
        M = np.linalg.solve(V1, A12 @ V2)
    except np.linalg.LinAlgError:
        return direct(z)
    c1, c2 = Ct[:, :n] @ V1, Ct[:, n:] @ V2
    d1 = 1.0 / (z[:, None] - l1[None, :])
    d2 = 1.0 / (z[:, None] - l2[None, :])
    # three batched products (BLAS) rather than einsum, whose contraction of the cross term
    # was 25 to 50 times slower at orders 50 to 128
    cd1 = c1[None, :, :] * d1[:, None, :]            # (f, p, n)
    out = cd1 @ b1 + (c2[None, :, :] * d2[:, None, :]) @ b2 + ((cd1 @ M) * d2[:, None, :]) @ b2
    return checked_response(out, direct, z)


def theta_star(G, central, basis, Fz, tones_hz):
    """The interpolation condition (eq. 16): A_theta theta + B_theta = 0 at the tones.
    Minimum-norm solution when n_q > 2 k0."""
    tones = np.atleast_1d(np.asarray(tones_hz, float))
    if basis.n_q < 2 * len(tones):
        raise YkgenError(f"n_q = {basis.n_q} is too small for {len(tones)} tones: the interpolation "
                         f"condition needs n_q >= 2 x (number of tones) = {2 * len(tones)}")
    T11, T12, T21, _ = t_blocks(G, central, tones)
    z = np.exp(2j * np.pi * tones * G.dt)
    V1 = (T12 * Fz.freqresp(tones) * T21)[:, None] * basis.freqresp(z)
    A_th = np.vstack([V1.real, V1.imag])
    B_th = np.concatenate([T11.real, T11.imag])
    theta, *_ = np.linalg.lstsq(A_th, -B_th, rcond=None)
    return theta


def sensitivity(G, central, basis, Fz, theta, f_hz):
    """w_d -> e with Q(theta): T11 + T12 Q T21 (eq. 14)."""
    f = np.atleast_1d(np.asarray(f_hz, float))
    T11, T12, T21, _ = t_blocks(G, central, f)
    z = np.exp(2j * np.pi * f * G.dt)
    Q = (basis.freqresp(z) @ np.asarray(theta, float)) * Fz.freqresp(f)
    return T11 + T12 * Q * T21


def _through_loop(G, central, basis, Fz, f):
    """T11 and V = T12 T21 F beta (the basis responses through the loop) at the frequencies f:
    S(theta) = T11 + V theta."""
    T11, T12, T21, _ = t_blocks(G, central, f)
    z = np.exp(2j * np.pi * f * G.dt)
    return T11, (T12 * T21 * Fz.freqresp(f))[:, None] * basis.freqresp(z)


def _noise_information(G, central, basis, Fz, n_freq):
    """R = mean over w of Re(V^H V) and r = mean of Re(V^H T11), on the midpoints of (0, Nyquist)."""
    f = (np.arange(n_freq) + 0.5) * (0.5 / G.dt) / n_freq
    T11, V = _through_loop(G, central, basis, Fz, f)
    R = (V.conj().T @ V).real / n_freq
    r = (V.conj().T @ T11).real / n_freq
    return 0.5 * (R + R.T), r


def noise_prior(G, central, basis, Fz, n_freq=4096):
    """The design model's knowledge of white measurement noise, for the regularizer
    (docs/design.md, "Regularization"). With V(w) = T12 T21 F beta the basis responses through
    the loop, white noise of unit variance at the measurement adds the information
    R = mean over w of Re(V^H V) per sample, and pulls theta towards theta_R = -R^-1 r,
    r = mean of Re(V^H T11): the theta that amplifies such noise least. Returns (R, theta_R)."""
    R, r = _noise_information(G, central, basis, Fz, n_freq)
    return R, -np.linalg.solve(R, r)


def adapted_theta(G, central, basis, Fz, tones, amplitude, sigma, prior=0.0, n_freq=4096):
    """Where the least-squares adaptation settles on tones of ``amplitude`` each at the sensor
    with white sensor noise of standard deviation ``sigma``: the theta that minimizes the
    residual's power, sum over tones of A^2 / 2 |S(f_t)|^2 plus (1 + prior) sigma^2 times the
    mean of |S|^2 over frequency (``prior``: the noise prior's strength, docs/design.md). S is
    affine in theta, so this is one linear solve. Unlike theta* (the tones cancelled whatever it
    costs elsewhere), it weighs each tone against the noise that cancelling it amplifies.
    Returns (theta, |S| at each tone)."""
    T11, V = _through_loop(G, central, basis, Fz, np.asarray(tones, float))
    w = 0.5 * amplitude ** 2
    H = w * (V.conj().T @ V).real
    g = w * (V.conj().T @ T11).real
    if sigma > 0:
        R, r = _noise_information(G, central, basis, Fz, n_freq)
        H = H + (1.0 + prior) * sigma ** 2 * R
        g = g + (1.0 + prior) * sigma ** 2 * r
    theta = np.linalg.lstsq(H, -g, rcond=None)[0]
    return theta, np.abs(T11 + V @ theta)


def _block(num, den):
    """A low-order SISO filter (num, den in descending powers of z) as (A, B, C, D) arrays.
    scipy's tf2ss, not python-control's: that one switches to slycot when it is installed."""
    with warnings.catch_warnings():
        # the basis's odd sections have a numerator with leading zeros (z / den): exact, not
        # the ill-conditioning scipy warns about
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        A, B, C, D = scipy.signal.tf2ss(num, den)
    return A, B.ravel(), C.ravel(), float(D.item())


class _Chain:
    """Signals made from one input by a network of small filters, as one state space: each
    signal is C x + D u. Built block by block, so that no high-order polynomial is formed (a
    bank's repeated poles make canonical forms useless in floating point)."""

    def __init__(self, A, B, C, D):
        self.A, self.B = np.atleast_2d(A), np.asarray(B, float).reshape(-1)
        self.signals = [(np.asarray(C, float).reshape(-1), float(D))]

    def filter(self, j, block):
        Ah, Bh, Ch, Dh = block
        Cj, Dj = self.signals[j]
        n, nh = self.A.shape[0], Ah.shape[0]
        A = np.zeros((n + nh, n + nh))
        A[:n, :n], A[n:, :n], A[n:, n:] = self.A, np.outer(Bh, Cj), Ah
        self.A, self.B = A, np.concatenate([self.B, Bh * Dj])
        self.signals = [(np.concatenate([c, np.zeros(nh)]), d) for c, d in self.signals]
        self.signals.append((np.concatenate([Dh * Cj, Ch]), Dh * Dj))
        return len(self.signals) - 1


def q_state_space(basis, Fz, theta):
    """Q(z) = sum theta_q beta_q(z) F(z) as (A, B, C, D): F, then the basis bank."""
    ch = _Chain(Fz.A, Fz.B, Fz.C, 0.0)
    out = []
    if basis.kind == "kautz":
        sig = 0
        for k in range(basis.n_q // 2):
            b, c = basis.section(k)
            den = [1.0, b * (c - 1), -c]
            even = _block(np.sqrt(1 - c * c) * np.array([1.0, -b, 0.0]), den)
            odd = _block(np.sqrt((1 - c * c) * (1 - b * b)) * np.array([0.0, 1.0, 0.0]), den)
            ap = _block([-c, b * (c - 1), 1.0], den)
            out += [ch.filter(sig, even), ch.filter(sig, odd)]
            if k + 1 < basis.n_q // 2:
                sig = ch.filter(sig, ap)
    elif basis.kind == "laguerre":
        a = basis.pole
        out.append(ch.filter(0, _block([np.sqrt(1 - a * a), 0.0], [1.0, -a])))
        for _ in range(basis.n_q - 1):
            out.append(ch.filter(out[-1], _block([-a, 1.0], [1.0, -a])))
    else:
        out.append(0)
        delay = np.zeros(basis.spacing + 1)
        delay[0] = 1.0
        for _ in range(basis.n_q - 1):
            out.append(ch.filter(out[-1], _block([1.0], delay)))
    th = np.asarray(theta, float)
    C = sum(t * ch.signals[j][0] for t, j in zip(th, out))
    D = sum(t * ch.signals[j][1] for t, j in zip(th, out))
    return ch.A, ch.B, C, float(D)


def frozen_loop(G_true, central, basis, Fz, theta):
    """The Youla loop with theta frozen, on the true plant G_true, from a disturbance w_d at
    the measurement to the measurement e: (A, B, C, D). The interconnection of G_true with
    the J block (T22 = 0 only on the design model) is closed through Q by y_Q = Q eps, with
    eps = C1 x1 + w_d and e = C0 x1 + w_d."""
    A1, B, C, D = interconnection(G_true, central)
    B0, B1, C0, C1 = B[:, 0], B[:, 1], C[0], C[1]
    assert D[1, 1] == 0.0 and D[0, 1] == 0.0
    A2, B2, C2, D2 = q_state_space(basis, Fz, theta)
    n1 = A1.shape[0]
    A = np.zeros((n1 + A2.shape[0],) * 2)
    A[:n1, :n1] = A1 + D2 * np.outer(B1, C1)
    A[:n1, n1:] = np.outer(B1, C2)
    A[n1:, :n1] = np.outer(B2, C1)
    A[n1:, n1:] = A2
    Bw = np.concatenate([B0 + D2 * B1 * D[1, 0], B2 * D[1, 0]])
    Cw = np.concatenate([C0, np.zeros(A2.shape[0])])
    return A, Bw, Cw, float(D[0, 0])


def frozen_loop_radius(G_true, central, basis, Fz, theta):
    """Largest |pole| of the loop with theta frozen on the true plant (frozen_loop). Below 1:
    stable."""
    A = frozen_loop(G_true, central, basis, Fz, theta)[0]
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def modulus_margin(G_true, central, basis, Fz, theta, f_hz):
    """1 / max |S| over the frequencies f_hz, S the frozen loop's sensitivity from a
    disturbance at the measurement to the measurement: the smallest distance of the loop's
    Nyquist curve to the critical point. None where the loop is unstable."""
    A, B, C, D = frozen_loop(G_true, central, basis, Fz, theta)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return None
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) * G_true.dt)
    S = frequency_response(A, B.reshape(-1, 1), C.reshape(1, -1), z)[:, 0, 0] + D
    return float(1.0 / np.max(np.abs(S)))
