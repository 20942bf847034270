"""Plant models: the secondary path G (command u -> residual e) and the primary path
(disturbance source -> residual e), both discrete and strictly proper (docs/algorithm.md, eq. 1).

A ``Plant`` holds plain numpy arrays. Builders: :func:`strut` (the physically derived built-in
reference strut), :func:`gipsa` (the identified GIPSA-lab bench), :func:`from_tf` and
:func:`from_ss` for user models.
"""
import math
import warnings
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
import scipy.linalg
import scipy.signal

from ..errors import YkgenError
from .. import libm

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib


#: The eigendecomposition's responses are accepted when they match direct solves at a few
#: check points to this relative error (of the largest response); otherwise every point is
#: solved directly.
RESPONSE_RTOL = 1e-9


def frequency_response(A, B, C, z):
    """C (zI - A)^-1 B at the points z: array (len(z), p, m), for B (n, m) and C (p, n).

    One eigendecomposition A = V diag(lam) V^-1 gives every point for O(n p m) work: with
    W = V^-1 B and Cv = C V, the response is Cv diag(1 / (z - lam)) W. That is as accurate as
    a dense solve per point when V is well conditioned, which the modes of a structure
    usually are; a few points are also solved directly, and if they disagree (nearly
    repeated poles, a defective A) every point is solved directly instead (n^3 a point)."""
    A = np.asarray(A, float)
    B, C = np.asarray(B, float), np.asarray(C, float)
    z = np.atleast_1d(np.asarray(z, complex))
    n = A.shape[0]

    def direct(zs):
        return dense_response(A, B.reshape(n, -1), C.reshape(-1, n), zs)

    if n == 0:
        return np.zeros((len(z), C.shape[0], B.shape[1]), complex)
    try:
        lam, V = np.linalg.eig(A)
        W = np.linalg.solve(V, B)
    except np.linalg.LinAlgError:
        return direct(z)
    Cv = C @ V
    out = np.einsum("pn,fn,nm->fpm", Cv, 1.0 / (z[:, None] - lam[None, :]), W)
    return checked_response(out, direct, z)


#: dense solves per batch: the stack of (z I - A) is batch x n^2 complex numbers
DENSE_BATCH_ELEMENTS = 2_000_000


def dense_response(A, B, C, z):
    """C (zI - A)^-1 B by one dense solve per point, batched so that LAPACK sees a stack of
    systems (a Python loop of small solves costs more in overhead than in arithmetic)."""
    n = A.shape[0]
    z = np.atleast_1d(np.asarray(z, complex))
    out = np.empty((len(z), C.shape[0], B.shape[1]), complex)
    step = max(1, DENSE_BATCH_ELEMENTS // max(1, n * n))
    eye = np.eye(n)
    for i in range(0, len(z), step):
        zs = z[i:i + step]
        M = zs[:, None, None] * eye[None] - A[None]
        out[i:i + step] = C[None] @ np.linalg.solve(M, np.broadcast_to(B, (len(zs),) + B.shape))
    return out


def checked_response(out, direct, z):
    """A fast frequency response ``out`` at the points z, kept only if it is finite and matches
    ``direct`` (dense solves) at a few points to RESPONSE_RTOL; otherwise direct(z)."""
    if not np.all(np.isfinite(out)):
        return direct(z)
    idx = np.unique(np.linspace(0, len(z) - 1, min(len(z), 7)).round().astype(int))
    ref = direct(z[idx])
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    if np.max(np.abs(out[idx] - ref)) > RESPONSE_RTOL * scale:
        return direct(z)
    return out


@dataclass
class StateSpace:
    """A discrete SISO system x(k+1) = A x + B u, y = C x (no feedthrough)."""

    A: np.ndarray
    B: np.ndarray  # shape (n,)
    C: np.ndarray  # shape (n,)
    dt: float

    @property
    def n(self):
        return self.A.shape[0]

    def freqresp(self, f_hz):
        """Complex frequency response at the frequencies f_hz (float64 analysis path)."""
        z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(f_hz, float)) * self.dt)
        return frequency_response(self.A, self.B.reshape(-1, 1), self.C.reshape(1, -1), z)[:, 0, 0]

    def poles(self):
        return np.linalg.eigvals(self.A)

    def to_control(self):
        import control
        return control.ss(self.A, self.B.reshape(-1, 1), self.C.reshape(1, -1), 0.0, self.dt)


def conditioned(ss):
    """The same system in coordinates where the design's Riccati equations and realizations are
    well conditioned, whatever coordinates the user's model came in (a transfer function's
    companion form, a state space with |B| ~ 1e-4 and |C| ~ 1e5, a far-from-normal A): its real
    modal form (realization.modal_form), each mode then scaled so that its input and output
    vectors have the same norm. A model whose modes cannot be separated reliably (nearly
    repeated poles) keeps its own coordinates, only balanced by a diagonal similarity
    (scipy's matrix_balance, LAPACK gebal). The transfer function is unchanged up to rounding."""
    import scipy.linalg
    from .realization import modal_form
    try:
        # the eigenvectors in the user's coordinates may be as ill-conditioned as those
        # coordinates (a companion form's are a Vandermonde matrix); what counts here is
        # that the modal form is the same system, which its response shows
        m = modal_form(ss.A, [ss.B], limits=(1e15, np.inf))
        b, c = m.to_modal(ss.B), m.from_modal(ss.C)
        s = np.ones(m.n)
        for sl in m.blocks():
            nb, nc = np.linalg.norm(b[sl]), np.linalg.norm(c[sl])
            if nb > 0 and nc > 0:
                s[sl] = np.sqrt(nb / nc)
        out = StateSpace(m.A.copy(), b / s, c * s, ss.dt)
        if _same_response(ss, out):
            return out
        # The eigenvalues are backward stable, but mapping C through an ill-conditioned
        # eigenvector matrix (a companion form's Vandermonde) is not: fit the output row to the
        # model's own response instead, the poles fixed (the residue step of vector fitting).
        out = _refit_output(ss, out)
        if out is not None and _same_response(ss, out):
            return out
    except (YkgenError, np.linalg.LinAlgError):
        pass
    _, T = scipy.linalg.matrix_balance(ss.A)
    Tinv = np.linalg.inv(T)
    return StateSpace(Tinv @ ss.A @ T, Tinv @ ss.B, ss.C @ T, ss.dt)


def _refit_output(ss, modal):
    """``modal`` with its output row refitted, by linear least squares over conditioned()'s
    grid, to the response of ``ss``; None where the fit is singular."""
    z = _grid(modal)
    g = _response(ss, z)
    n = modal.n
    X = np.empty((len(z), n), complex)
    for i, zi in enumerate(z):
        X[i] = np.linalg.solve(zi * np.eye(n) - modal.A, modal.B)
    M = np.vstack([X.real, X.imag])
    y = np.concatenate([g.real, g.imag])
    col = np.linalg.norm(M, axis=0)
    if not np.all(np.isfinite(col)) or np.min(col) <= 0:
        return None
    c, *_ = np.linalg.lstsq(M / col, y, rcond=None)
    return StateSpace(modal.A, modal.B, c / col, ss.dt)


#: conditioned(): the new coordinates' frequency response must lie within this of the
#: user's, relative to the largest gain, or within CONDITIONED_FACTOR times what one rounding
#: of the user's entries of A does to it (the user's model is not known better than that)
CONDITIONED_RTOL = 1e-6
CONDITIONED_FACTOR = 4.0
CONDITIONED_POINTS = 400


def _grid(ss):
    """A frequency grid from fs/10^5 to Nyquist and every pole's frequency, where a resonance's
    error shows most: the points z on the unit circle."""
    fs = 1.0 / ss.dt
    lam = np.linalg.eigvals(ss.A)
    f = np.concatenate([libm.geomspace(1e-5 * fs, 0.5 * fs, CONDITIONED_POINTS),
                        np.abs(np.angle(lam[np.abs(lam) > 0])) * fs / (2 * np.pi)])
    return np.exp(2j * np.pi * f / fs)


def _response(ss, z):
    return dense_response(ss.A, ss.B.reshape(-1, 1), ss.C.reshape(1, -1), z)[:, 0, 0]


def rounding_sensitivity(ss, z=None, trials=3, seed=0):
    """How far the model's frequency response moves, relative to its largest gain, when every
    entry of A changes by one rounding (a relative 2^-52, random signs): the most any
    realization of it can be trusted to agree with it. Dense solves in the model's own
    coordinates, which are backward stable whatever the coordinates."""
    z = _grid(ss) if z is None else z
    g = _response(ss, z)
    scale = max(float(np.max(np.abs(g))), 1e-300)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(trials):
        Ap = ss.A * (1.0 + np.finfo(float).eps * rng.uniform(-1.0, 1.0, ss.A.shape))
        gp = _response(StateSpace(Ap, ss.B, ss.C, ss.dt), z)
        worst = max(worst, float(np.max(np.abs(gp - g))) / scale)
    return worst


def _same_response(a, b):
    """Whether realization b is the system a: their responses agree to CONDITIONED_RTOL or to
    what rounding a's own entries does (rounding_sensitivity), whichever is looser."""
    z = _grid(b)
    ga, gb = _response(a, z), _response(b, z)
    if not (np.all(np.isfinite(ga)) and np.all(np.isfinite(gb))):
        return False
    dev = float(np.max(np.abs(ga - gb))) / max(float(np.max(np.abs(ga))), 1e-300)
    return dev <= CONDITIONED_RTOL or dev <= CONDITIONED_FACTOR * rounding_sensitivity(a, z)


@dataclass
class Plant:
    """Secondary path (design model) and, for simulation, the primary path."""

    name: str
    secondary: StateSpace
    primary: StateSpace = None
    notes: dict = field(default_factory=dict)

    @property
    def dt(self):
        return self.secondary.dt

    @property
    def fs(self):
        return 1.0 / self.secondary.dt


def _finite(x, what, file=None):
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise YkgenError(f"{what} contains non-finite numbers (NaN or inf)", file)
    return x


def from_ss(A, B, C, D=0.0, dt=None, what="model", file=None, delay=False):
    """A strictly proper discrete model from (A, B, C, D, dt).

    Direct feedthrough is refused (the regulator's command would need the same sample's
    measurement) unless ``delay`` asks for one sample of computational delay, which makes the
    model strictly proper: the returned model is G(z) z^-1.
    """
    if dt is None or not np.isfinite(dt) or dt <= 0:
        raise YkgenError(f"{what}: the sampling period dt must be a positive number, got {dt!r}", file)
    A = _finite(np.atleast_2d(A), f"{what} A", file)
    n = A.shape[0]
    if A.ndim != 2 or A.shape != (n, n) or n == 0:
        raise YkgenError(f"{what}: A must be a non-empty square matrix, got shape {A.shape}", file)
    B = _finite(B, f"{what} B", file)
    C = _finite(C, f"{what} C", file)
    D = _finite(D, f"{what} D", file)
    if B.size != n or (B.ndim == 2 and 1 not in B.shape):
        raise YkgenError(f"{what}: B must be {n}x1 (one input) to match A ({n}x{n}), got shape {B.shape}", file)
    if C.size != n or (C.ndim == 2 and 1 not in C.shape):
        raise YkgenError(f"{what}: C must be 1x{n} (one output) to match A ({n}x{n}), got shape {C.shape}", file)
    if D.size != 1:
        raise YkgenError(f"{what}: D must be a scalar (1x1), got shape {D.shape}", file)
    B, C, d = B.reshape(n), C.reshape(n), float(D.reshape(()))
    if d != 0.0:
        if not delay:
            raise YkgenError(
                f"{what} has direct feedthrough (D = {d:g}); the regulator needs a strictly proper "
                "model. Set 'computational_delay = true' in [plant] to add one sample of delay", file)
        # G z^-1: a new state holds the previous input.
        A = np.block([[A, B.reshape(n, 1)], [np.zeros((1, n)), np.zeros((1, 1))]])
        B = np.concatenate([np.zeros(n), [1.0]])
        C = np.concatenate([C, [d]])
    return check_model(StateSpace(A, B, C, float(dt)), what, file)


#: The largest model order ykgen designs for: the design and the C grow with the order (the
#: regulator's state and work per sample linearly in the modal realization, the design's
#: eigendecompositions with its cube); benchmarks/bench_order.py times the commands up to it.
MAX_ORDER = 128
#: Coefficients and the peak gain of a model stay within 1e+/-MAX_EXPONENT, so that the
#: design's products (squares of gains in the LQR weight, Gramians) cannot overflow float64.
MAX_EXPONENT = 100


def check_model(ss, what="model", file=None):
    """Refuse a model ykgen cannot design for, with the reason: too large an order, numbers so
    large or small that the design's products overflow, or a pole on or outside the unit circle
    (ykgen designs for stable structures; the central controller's noise model and every
    analysis take the open loop's steady state)."""
    n = ss.n
    if n > MAX_ORDER:
        raise YkgenError(f"{what}: order {n} is above {MAX_ORDER}, the largest ykgen designs for; reduce "
                         "it first (e.g. control.balred(sys, order))", file)
    big = max(float(np.max(np.abs(x))) for x in (ss.A, ss.B, ss.C))
    if big > 10.0 ** MAX_EXPONENT:
        raise YkgenError(f"{what}: a coefficient of {big:.3g} is beyond 1e{MAX_EXPONENT}; rescale the model's "
                         "input or output units", file)
    poles = np.linalg.eigvals(ss.A)
    worst = poles[np.argmax(np.abs(poles))]
    if not abs(worst) < 1.0 - 1e-12:
        where = f"z = {worst.real:.6g}" + (f" {'+' if worst.imag >= 0 else '-'} {abs(worst.imag):.6g}j" if worst.imag else "")
        raise YkgenError(f"{what}: a pole at {where} (|z| = {abs(worst):.9g}) is on or outside the unit circle; "
                         "ykgen designs for stable structures (give the model of the structure without "
                         "integrators or unstable modes)", file)
    with np.errstate(all="ignore"):
        f = libm.geomspace(1e-3 / ss.dt, 0.5 / ss.dt, 400)
        peak = float(np.max(np.abs(ss.freqresp(f))))
    if not (np.isfinite(peak) and 10.0 ** -MAX_EXPONENT < peak < 10.0 ** MAX_EXPONENT):
        raise YkgenError(f"{what}: its peak gain ({peak:.3g}) is beyond 1e+/-{MAX_EXPONENT}; rescale the "
                         "model's input or output units", file)
    return ss


def from_tf(num, den, dt, what="model", file=None, delay=False):
    """A strictly proper model from num(z^-1)/den(z^-1), index 0 first (MATLAB filter order)."""
    num = _finite(np.atleast_1d(np.asarray(num, float)).ravel(), f"{what} num", file)
    den = _finite(np.atleast_1d(np.asarray(den, float)).ravel(), f"{what} den", file)
    if den.size == 0 or den[0] == 0.0:
        raise YkgenError(f"{what}: den[0] must be non-zero (polynomials in z^-1, index 0 first)", file)
    if num.size == 0 or not np.any(num):
        raise YkgenError(f"{what}: num is empty or all zero", file)
    m = max(num.size, den.size)
    num = np.concatenate([num, np.zeros(m - num.size)]) / den[0]
    den = np.concatenate([den, np.zeros(m - den.size)]) / den[0]
    with warnings.catch_warnings():
        # tf2ss warns about the leading zero of a strictly proper numerator: that is the point.
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        A, B, C, D = scipy.signal.tf2ss(num, den)
    if A.shape[0] == 0:
        raise YkgenError(f"{what}: the transfer function has no dynamics (a pure gain)", file)
    with polynomial_hint(A.shape[0], den):
        return from_ss(A, B, C, D, dt, what, file, delay)


class polynomial_hint:
    """A model given by polynomial coefficients whose poles come out unstable: say why that
    may not be the structure's fault. The roots of a high-order polynomial with lightly damped
    poles near z = 1 move by many orders of magnitude more than its coefficients' rounding;
    given the denominator, the message says by how much (its largest root with every
    coefficient changed by one rounding, a few random times)."""

    def __init__(self, order, den=None):
        self.order = order
        self.den = None if den is None else np.asarray(den, float)

    def spread(self):
        """(lowest, highest) largest |root| over one-rounding changes of the coefficients."""
        rng = np.random.default_rng(0)
        r = [np.max(np.abs(np.roots(self.den * (1.0 + np.finfo(float).eps * rng.uniform(-1, 1, self.den.shape)))))
             for _ in range(5)]
        return min(r), max(r)

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb):
        if not (isinstance(err, YkgenError) and "outside the unit circle" in str(err)):
            return False
        moved = ""
        if self.den is not None and self.den.size > 2:
            lo, hi = self.spread()
            if lo < 1.0 <= hi or (hi - lo > 1e-9 and self.order > 8):
                moved = (f"; changing each coefficient by one rounding (a relative 2.2e-16 at most) puts its "
                         f"largest |root| anywhere from {lo:.6g} to {hi:.6g}")
        if self.order > 8 or moved:
            raise YkgenError(
                f"{err.problem}. This model came as a transfer function of order {self.order}: its "
                f"polynomial's roots are far more sensitive than its coefficients' last digit{moved}, so "
                "the coefficients may describe an unstable system although the structure is "
                "stable; give it as a state space (A, B, C) instead", err.file, err.key) from None
        return False


# ----------------------------------------------------------------------------------------
# The built-in reference strut
# ----------------------------------------------------------------------------------------

#: Physical parameters of the built-in strut, SI units. Each value carries its reason.
STRUT_PARAMETERS = {
    "payload_mass_kg": (2.0, "the share of one strut in a cubic hexapod carrying a 4 kg payload: "
                        "the struts pair up along each axis, so each carries half (docs/hexapod.md)"),
    "base_mass_kg": (6.0, "one strut's share (half, as the payload's) of a 12 kg base plate with the "
                     "vibration generator's armature"),
    "base_suspension_hz": (1.5, "hanging-rope suspension of the base plate (microgravity "
                           "simulation): a pendulum mode far below the band of interest"),
    "spring_stiffness_N_per_m": (1.35e5, "the special-shaped metal spring; with the payload it "
                                 "puts the suspension mode near 40 Hz, inside the paper's 20-60 Hz band"),
    "spring_damping_ratio": (0.02, "metal spring with a thin viscoelastic layer: light damping, "
                             "so passive isolation amplifies near the suspension mode"),
    "flange_mass_kg": (0.12, "spring top flange with the force sensor (KF24-class) housing"),
    "rod_stiffness_N_per_m": (6.0e5, "the flexible rod / flexure joint to the payload, axial; "
                              "gives a structural mode near 400 Hz"),
    "rod_damping_ratio": (0.01, "metal flexure: very light damping"),
    "actuator_mass_kg": (0.25, "piezo stack housing and end cap (P06.X60-class actuator)"),
    "piezo_stiffness_N_per_m": (4.0e6, "amplified piezo stack in its flexure housing, 4 N/um; "
                                "gives a structural mode near 650 Hz"),
    "piezo_damping_ratio": (0.015, "piezo ceramic with preload flexure"),
    "piezo_gain_m_per_V": (4.0e-6, "free stroke per volt of DAC command: a 60 um stack at 150 V "
                           "behind a 10 V/V driver"),
    "sensor_gain_V_per_N": (1.0, "force sensor (KF24-class) and charge amplifier (BZ2105-class) "
                            "set to 1 V/N"),
    "charge_amp_highpass_hz": (0.5, "charge amplifier's first-order high-pass (time constant 0.32 s)"),
    "antialias_hz": (450.0, "second-order Butterworth anti-alias filter, below the 1 kHz Nyquist rate"),
    "sample_rate_hz": (2000.0, "the paper's sampling rate"),
}


def _strut_continuous(p):
    """Continuous model of the strut. Chain: base plate m_b (on its rope suspension, driven by
    the vibration generator's force) -[piezo k_a, c_a, stroke]- actuator head m_a -[spring
    k_s, c_s]- flange m_f -[rod k_r, c_r, force sensor]- payload M (free: microgravity).
    Inputs [u (V of piezo command), f_d (N of vibration generator force)]; output: the rod
    force (N), which the force sensor measures."""
    v = {k: val for k, (val, _) in p.items()}
    M, ks, mf = v["payload_mass_kg"], v["spring_stiffness_N_per_m"], v["flange_mass_kg"]
    kr, ma, ka = v["rod_stiffness_N_per_m"], v["actuator_mass_kg"], v["piezo_stiffness_N_per_m"]
    mb = v["base_mass_kg"]
    kh = mb * (2 * np.pi * v["base_suspension_hz"]) ** 2
    # Viscous dampers from each element's damping ratio about its local mode.
    cs = 2 * v["spring_damping_ratio"] * np.sqrt(ks * M)
    cr = 2 * v["rod_damping_ratio"] * np.sqrt(kr * mf)
    ca = 2 * v["piezo_damping_ratio"] * np.sqrt(ka * ma)
    ch = 2 * 0.05 * np.sqrt(kh * mb)
    # Coordinates [x_b, x_a, x_f, x_p].
    Mm = np.diag([mb, ma, mf, M])
    K = np.array([[kh + ka, -ka, 0, 0], [-ka, ka + ks, -ks, 0], [0, -ks, ks + kr, -kr], [0, 0, -kr, kr]], float)
    Cd = np.array([[ch + ca, -ca, 0, 0], [-ca, ca + cs, -cs, 0], [0, -cs, cs + cr, -cr], [0, 0, -cr, cr]], float)
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Minv @ K, -Minv @ Cd]])
    # The piezo's blocked force k_a * stroke pushes the head and reacts on the base plate.
    fu = ka * v["piezo_gain_m_per_V"] * np.array([-1.0, 1.0, 0.0, 0.0])
    fd = np.array([1.0, 0.0, 0.0, 0.0])
    Bu = np.concatenate([np.zeros(4), Minv @ fu])
    Bw = np.concatenate([np.zeros(4), Minv @ fd])
    Cf = np.array([0.0, 0.0, kr, -kr, 0.0, 0.0, cr, -cr])
    return A, np.column_stack([Bu, Bw]), Cf, v


def strut(parameters=None):
    """The built-in single-axis piezo-actuated active-passive isolation strut (paper, Sec. 2).

    Secondary path: piezo command (V) -> force sensor (V); primary path: vibration generator
    force on the base plate (N) -> force sensor (V). Chain: mechanics, charge amplifier
    high-pass, anti-alias filter, then zero-order hold at 2 kHz (the DAC holds the command,
    the ADC samples the output). The primary path is discretized the same way (a model of the
    source, not an exact hold).
    """
    p = dict(STRUT_PARAMETERS)
    if parameters:
        for k, val in parameters.items():
            if k not in p:
                raise YkgenError(f"unknown strut parameter '{k}'; known: {', '.join(sorted(p))}")
            p[k] = (float(val), p[k][1])
    Am, Bm, Cf, v = _strut_continuous(p)
    nm = Am.shape[0]
    g = v["sensor_gain_V_per_N"]
    w_hp = 2 * np.pi * v["charge_amp_highpass_hz"]
    w_aa = 2 * np.pi * v["antialias_hz"]
    # Series: mechanics -> charge amplifier high-pass s/(s + w_hp) -> Butterworth low-pass.
    hp = scipy.signal.tf2ss([1.0, 0.0], [1.0, w_hp])
    aa = scipy.signal.tf2ss([w_aa ** 2], [1.0, np.sqrt(2) * w_aa, w_aa ** 2])
    Ah, Bh, Ch, Dh = hp
    Aa, Ba, Ca, _ = aa
    n = nm + 3
    A = np.zeros((n, n))
    A[:nm, :nm] = Am
    A[nm:nm + 1, :nm] = Bh @ (g * Cf.reshape(1, nm))
    A[nm:nm + 1, nm:nm + 1] = Ah
    A[nm + 1:, :nm] = Ba @ (Dh * g * Cf.reshape(1, nm))
    A[nm + 1:, nm:nm + 1] = Ba @ Ch
    A[nm + 1:, nm + 1:] = Aa
    C = np.concatenate([np.zeros(nm + 1), Ca.ravel()])
    dt = 1.0 / v["sample_rate_hz"]
    out = []
    for j in range(2):
        B = np.concatenate([Bm[:, j], np.zeros(3)])
        Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete(
            (A, B.reshape(-1, 1), C.reshape(1, -1), np.zeros((1, 1))), dt, "zoh")
        out.append(StateSpace(Ad, Bd.ravel(), Cd.ravel(), dt))
    lam = np.linalg.eigvals(Am)
    damp = sorted((round(abs(l) / (2 * np.pi), 1), round(-l.real / abs(l), 4)) for l in lam if l.imag > 0)
    notes = {
        "mechanical_modes_hz": [f for f, _ in damp],
        "mechanical_damping": [z for _, z in damp],
        "suspension_mode_hz": [f for f, _ in damp if f > 10][0],
        "parameters": {k: {"value": val, "reason": why} for k, (val, why) in p.items()},
    }
    return Plant("strut", out[0], out[1], notes)


def _resource_text(package, name):
    return resources.files(package).joinpath(name).read_text()


def gipsa():
    """The identified GIPSA-lab active suspension (800 Hz); a verbatim copy of
    ``shared/data/gipsa_active_suspension.toml`` ships in the package."""
    data = tomllib.loads(_resource_text("ykgen.data", "gipsa_active_suspension.toml"))
    return plant_from_toml_data(data, "gipsa", "gipsa_active_suspension.toml")


def plant_from_toml_data(data, name, file):
    dt = 1.0 / float(data["sample_rate_hz"])
    sec = from_tf(data["secondary"]["num"], data["secondary"]["den"], dt, "secondary path", file)
    pri = from_tf(data["primary"]["num"], data["primary"]["den"], dt, "primary path", file)
    notes = {k: data[k] for k in ("noise_std", "saturation", "tone_amplitude") if k in data}
    return Plant(name, sec, pri, notes)


#: The modes a perturbation moves: poles with a damping ratio below this are the structure's
#: lightly damped modes; better damped poles (a Butterworth anti-alias pair at 0.71, a
#: charge amplifier's high-pass, real poles) are electronics and stay.
LIGHT_DAMPING = 0.2


def perturbed(ss, freq_scale=1.0, damping_scale=1.0):
    """The same model with each lightly damped mode's natural frequency scaled by
    ``freq_scale`` and its damping ratio by ``damping_scale`` (through z = exp(s dt)); every
    zero of the model and its high-frequency gain stay where they were.

    G_true(z) = G(z) H(z), H(z) = prod (z - p_i) / (z - p_i') over the moved poles: H cancels
    each moved pole and puts the new one in its place. Keeping the zeros is what keeps a
    structure's anti-resonances and the exact zeros at z = 1 of a force or velocity sensor
    behind a high-pass; keeping the modal residues instead would put a static gain where the
    sensor has none (on the strut, 60 to 118 dB off the physical model with its damping ratios
    scaled, below 30 Hz; this rule stays within 2.3 dB of it, docs/simulation.md). Each
    unmoved block (A_b, B_b, C_b) of the modal form becomes (A_b, H(A_b) B_b, C_b); each moved
    pair takes its residue at p_i' from G(p_i') directly, so nothing goes through a polynomial.
    Used for true plants that differ from the design model."""
    if freq_scale == 1.0 and damping_scale == 1.0:
        return ss
    from .realization import modal_form

    m = modal_form(ss.A, [ss.B])
    Am, Bm, Cm = m.A, m.to_modal(ss.B), m.from_modal(ss.C)
    old, new, moved = [], [], set()
    for i in range(m.n_pairs):
        k = 2 * i
        z = complex(Am[k, k], Am[k, k + 1])
        s = np.log(z) / ss.dt
        wn, zeta = abs(s), -s.real / abs(s)
        if zeta >= LIGHT_DAMPING:
            continue
        wn2, z2 = wn * freq_scale, min(zeta * damping_scale, 0.999)
        z2d = complex(np.exp(complex(-z2 * wn2, wn2 * np.sqrt(1 - z2 ** 2)) * ss.dt))
        if z2d != z:
            old.append(z)
            new.append(z2d)
            moved.add(i)
    if not moved:
        return ss
    p_old = np.array(old + [p.conjugate() for p in old])
    p_new = np.array(new + [p.conjugate() for p in new])

    def H_of(M):
        eye = np.eye(M.shape[0])
        out = eye.astype(complex)
        for a, b in zip(p_old, p_new):
            out = out @ (M - a * eye) @ np.linalg.inv(M - b * eye)
        return out.real     # the poles come in conjugate pairs: H is real on a real matrix

    blocks_A, blocks_B, blocks_C = [], [], []
    for i, sl in enumerate(m.blocks()):
        if i < m.n_pairs and i in moved:
            continue
        blocks_A.append(Am[sl, sl])
        blocks_B.append(H_of(Am[sl, sl]) @ Bm[sl])
        blocks_C.append(Cm[sl])
    eye = np.eye(ss.n)
    for a, b in zip(old, new):
        # the residue of G H at b: G(b) (b - a) prod over the other moved poles
        R = complex(ss.C @ np.linalg.solve(b * eye - ss.A, ss.B.astype(complex))) * (b - a)
        for a2, b2 in zip(p_old, p_new):
            if b2 != b:
                R *= (b - a2) / (b - b2)
        # a pair [[Re b, Im b], [-Im b, Re b]] with B = [1, 0] has the residue (c1 + j c2) / 2 at b
        blocks_A.append(np.array([[b.real, b.imag], [-b.imag, b.real]]))
        blocks_B.append(np.array([1.0, 0.0]))
        blocks_C.append(np.array([2 * R.real, 2 * R.imag]))
    return StateSpace(scipy.linalg.block_diag(*blocks_A), np.concatenate(blocks_B), np.concatenate(blocks_C), ss.dt)


def random_stable(n, seed, dt=1 / 2000):
    """A random stable, strictly proper plant of order n with lightly damped modes, in
    non-modal coordinates (for property-based tests and scaling benchmarks)."""
    rng = np.random.default_rng(seed)
    A = np.zeros((n, n))
    k = 0
    while k + 1 < n:
        r, w = rng.uniform(0.6, 0.995), rng.uniform(0.05, 2.5)
        A[k:k + 2, k:k + 2] = r * np.array([[np.cos(w), np.sin(w)], [-np.sin(w), np.cos(w)]])
        k += 2
    if k < n:
        A[k, k] = rng.uniform(-0.9, 0.9)
    T = rng.standard_normal((n, n)) + 3 * np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    return StateSpace(A, rng.standard_normal(n), rng.standard_normal(n) / n, dt)


def random_family(seed):
    """One member of the documented random-plant family (docs/plant.md, "Random plants"):
    stable and lightly damped, of order 4 to 40, sampled at 1 to 10 kHz, with 1 to 3 tones
    inside its bandwidth. Returns (plant as a python-control TransferFunction, the same plant
    as a badly scaled state space (StateSpace: every entry of B of magnitude 1e-4, C with
    the gain, often 1e5 and more, A far from normal), tones in Hz, fs).

    The plant is a sum of modes k_i w_i^2 / (s^2 + 2 z_i w_i s + w_i^2) (one real pole when
    the order is odd) with natural frequencies log-uniform between fs/400 and 0.35 fs, dampings
    0.005 to 0.05 (at least 3 % apart) and gains of either sign, through a zero-order hold. The tones lie between the
    lowest mode and 0.3 fs where the gain is at least a tenth of its median over that band,
    at least 5 % apart from each other and from every mode."""
    import control
    rng = np.random.default_rng(seed)
    order = int(rng.integers(4, 41))
    fs = float(rng.choice([1000.0, 2000.0, 4000.0, 8000.0, 10000.0]))
    n_modes = order // 2
    while True:   # modes at least 3 % apart: nearly repeated ones have no modal realization
        f_modes = np.sort(libm.exp(rng.uniform(math.log(fs / 400), math.log(0.35 * fs), n_modes)))
        if n_modes < 2 or np.min(f_modes[1:] / f_modes[:-1]) > 1.03:
            break
    num, den = np.zeros(1), np.ones(1)
    for f in f_modes:
        w, z, k = 2 * np.pi * f, rng.uniform(0.005, 0.05), rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-1, 0.5)
        n_i, d_i = np.array([k * w * w]), np.array([1.0, 2 * z * w, w * w])
        num = np.polyadd(np.polymul(num, d_i), np.polymul(n_i, den))
        den = np.polymul(den, d_i)
    if order % 2:
        a = 2 * np.pi * f_modes[0] * rng.uniform(0.2, 2.0)
        num = np.polyadd(np.polymul(num, [1.0, a]), np.polymul([rng.uniform(0.3, 1.0) * a], den))
        den = np.polymul(den, [1.0, a])
    sysc = control.ss(control.tf(num, den))
    sysd = control.c2d(sysc, 1.0 / fs, "zoh")
    tf = control.tf(sysd)
    A, B, C = np.asarray(sysd.A), np.asarray(sysd.B).ravel(), np.asarray(sysd.C).ravel()
    # badly scaled: a far-from-normal similarity (condition number 1e3), then the scaling below
    Q1, _ = np.linalg.qr(rng.standard_normal((order, order)))
    Q2, _ = np.linalg.qr(rng.standard_normal((order, order)))
    T = Q1 @ np.diag(libm.geomspace(1.0, 1e3, order)) @ Q2
    Tinv = np.linalg.inv(T)
    A2, B2, C2 = Tinv @ A @ T, Tinv @ B, C @ T
    # every entry of B of magnitude 1e-4 (a diagonal state scaling), C then carries the gain
    sc = np.maximum(np.abs(B2), 1e-12 * np.max(np.abs(B2))) / 1e-4
    ss = StateSpace(A2 * sc[None, :] / sc[:, None], B2 / sc, C2 * sc, 1.0 / fs)
    lo, hi = 1.05 * f_modes[0], 0.3 * fs
    grid = libm.geomspace(lo, hi, 2000)
    g = np.abs(StateSpace(A, B, C, 1.0 / fs).freqresp(grid))
    ok = (g >= 0.1 * np.median(g))
    for f in f_modes:
        ok &= np.abs(grid / f - 1) > 0.05
    cand = grid[ok]
    tones = []
    for _ in range(int(rng.integers(1, 4))):
        free = [f for f in cand if all(abs(f / t - 1) > 0.05 for t in tones)]
        if not free:
            break
        tones.append(float(np.round(rng.choice(free), 1)))
    return tf, ss, sorted(tones), fs
