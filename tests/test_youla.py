"""The interpolation condition, the Q bases and F(z)."""
import warnings

import numpy as np
import pytest
import scipy.signal

from ykgen.design import youla
from ykgen.errors import YkgenError


@pytest.mark.parametrize("tones", [[35.0, 70.0, 105.0], [60.0, 65.0], [40.0]])
def test_theta_star_puts_transmission_zeros_at_the_tones(strut, tones):
    d = strut
    th = youla.theta_star(d.G, d.central, d.basis, d.Fz, tones)
    S = youla.sensitivity(d.G, d.central, d.basis, d.Fz, th, tones)
    assert np.max(np.abs(S)) < 1e-8
    # Not zero everywhere: 3 Hz away the loop passes the disturbance.
    S_near = youla.sensitivity(d.G, d.central, d.basis, d.Fz, th, np.array(tones) + 3.0)
    assert np.min(np.abs(S_near)) > 1e-3


def test_theta_star_zeros_of_the_realized_closed_loop(strut):
    """Independent of the frequency-response path: realize Q as a state space, close the loop
    and ask scipy for the transmission zeros of w_d -> e."""
    d = strut
    tones = [35.0, 70.0, 105.0]
    # A delay basis makes Q an exact FIR times F(z): Q(z^-1) = F(z^-1) sum theta_q z^(1-q).
    b = youla.Basis("delay", 6)
    th = youla.theta_star(d.G, d.central, b, d.Fz, tones)
    fnum, fden = scipy.signal.ss2tf(d.Fz.A, d.Fz.B.reshape(-1, 1), d.Fz.C.reshape(1, -1), [[0.0]])
    qnum = np.convolve(np.ravel(fnum), th)
    qden = np.concatenate([np.ravel(fden), np.zeros(len(th) - 1)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        Aq, Bq, Cq, Dq = scipy.signal.tf2ss(qnum, qden)
    A, B, C, _ = youla.interconnection(d.G, d.central)
    n1, nq = A.shape[0], Aq.shape[0]
    # Close y_Q = Q eps, eps = C[1] x + w_d; e = C[0] x + w_d.
    B1 = B[:, 1:2]
    Acl = np.block([[A + B1 @ Dq @ C[1:2], B1 @ Cq], [Bq @ C[1:2], Aq]])
    Bcl = np.concatenate([B[:, 0] + (B1 @ Dq).ravel(), Bq.ravel()])
    Ccl = np.concatenate([C[0], np.zeros(nq)])
    z = np.exp(2j * np.pi * np.array(tones) * d.G.dt)
    resp = [Ccl @ np.linalg.solve(zi * np.eye(n1 + nq) - Acl, Bcl) + 1.0 for zi in z]
    assert np.max(np.abs(resp)) < 1e-6
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1  # and the loop with theta* is stable


def test_n_q_too_small_for_the_tones(strut):
    with pytest.raises(YkgenError, match="n_q = 4 is too small for 3 tones"):
        youla.theta_star(strut.G, strut.central, youla.Basis("laguerre", 4, pole=0.8), strut.Fz, [35, 70, 105])


def test_lowpass_is_strictly_proper_with_unit_dc_gain():
    F = youla.lowpass(150.0, 1 / 2000, 4)
    assert abs(F.freqresp(0.0)[0] - 1.0) < 1e-9
    # strictly proper: first Markov parameter C B and D = 0 -> impulse response starts at k = 1
    assert abs(F.freqresp(999.99)[0]) < 0.05
    assert np.max(np.abs(np.linalg.eigvals(F.A))) < 1


def test_laguerre_basis_is_orthonormal():
    b = youla.Basis("laguerre", 6, pole=0.7)
    w = np.linspace(-np.pi, np.pi, 20001)[:-1]
    Bz = b.freqresp(np.exp(1j * w))
    G = (Bz.conj().T @ Bz).real / len(w)
    np.testing.assert_allclose(G, np.eye(6), atol=1e-6)


def test_delay_bases_are_delays():
    b = youla.Basis("spaced_delay", 4, spacing=3)
    z = np.exp(1j * 0.3)
    np.testing.assert_allclose(b.freqresp(z)[0], z ** -np.array([0, 3, 6, 9]))
    assert youla.Basis("delay", 4, spacing=9).spacing == 1


def _kautz_impulse(b, c, n_q, n):
    """Impulse responses of the Kautz functions from their transfer functions in z^-1,
    filtered by scipy (independent of the bank's own recursion)."""
    den = [1.0, b * (c - 1.0), -c]
    ap_num = [-c, b * (c - 1.0), 1.0]
    x = np.zeros(n)
    x[0] = 1.0
    out = []
    for k in range(n_q // 2):
        out.append(np.sqrt(1 - c * c) * scipy.signal.lfilter([1.0, -b], den, x))
        out.append(np.sqrt((1 - c * c) * (1 - b * b)) * scipy.signal.lfilter([0.0, 1.0], den, x))
        x = scipy.signal.lfilter(ap_num, den, x)
    return np.array(out).T


def test_kautz_bank_is_the_kautz_basis_and_orthonormal():
    from ykgen.design import assembly as D
    from ykgen.codegen import reference
    d = D.load_design("strut", {"youla.basis": "kautz", "youla.n_q": 8, "youla.kautz_frequency_hz": 70.0,
                                "youla.kautz_damping": 0.3})
    b, c = d.basis.kautz_b, d.basis.kautz_c
    # the pole pair is where it was asked for: 70 Hz, damping 0.3
    s = np.log(np.roots([1.0, b * (c - 1.0), -c]).astype(complex)) * d.plant.fs
    assert np.allclose(abs(s) / (2 * np.pi), 70.0) and np.allclose(-s.real / abs(s), 0.3)
    bank = reference.Bank(D.coefficients(d)["basis"], np.float64)
    n = 6000
    H = np.zeros((n, 8))
    for k in range(n):
        H[k] = bank.output(1.0 if k == 0 else 0.0)
        bank.advance()
    assert np.allclose(H, _kautz_impulse(b, c, 8, n), atol=1e-12)
    assert np.allclose(H.T @ H, np.eye(8), atol=1e-9)
    # and the analysis path's frequency response is the same basis
    f = np.fft.rfftfreq(n, d.G.dt)
    assert np.allclose(np.fft.rfft(H, axis=0), d.basis.freqresp(np.exp(2j * np.pi * f * d.G.dt)), atol=1e-9)


def test_a_kautz_basis_with_a_pole_pair_at_each_tone_is_orthonormal_and_is_what_the_bank_runs():
    """youla.kautz_frequency_hz = "tones": section k's pair at the k-th design tone (cycled),
    the Takenaka-Malmquist construction, still orthonormal; the reference bank's impulse
    response is the basis's frequency response, and Q's block-built state space agrees."""
    from ykgen.design import assembly as D
    from ykgen.codegen import reference
    d = D.load_design("strut", {"youla.kautz_frequency_hz": "tones", "youla.tones_hz": [30.0, 90.0, 300.0]})
    assert list(d.basis.kautz_hz) == [30.0, 90.0, 300.0, 30.0, 90.0]
    for k, f in enumerate(d.basis.kautz_hz):
        b, c = d.basis.section(k)
        s = np.log(np.roots([1.0, b * (c - 1.0), -c]).astype(complex)) * d.plant.fs
        assert np.allclose(abs(s) / (2 * np.pi), f) and np.allclose(-s.real / abs(s), 0.3)
    bank = reference.Bank(D.coefficients(d)["basis"], np.float64)
    n, nq = 8000, d.basis.n_q
    H = np.zeros((n, nq))
    for k in range(n):
        H[k] = bank.output(1.0 if k == 0 else 0.0)
        bank.advance()
    assert np.allclose(H.T @ H, np.eye(nq), atol=1e-9)
    f = np.fft.rfftfreq(n, d.G.dt)
    assert np.allclose(np.fft.rfft(H, axis=0), d.basis.freqresp(np.exp(2j * np.pi * f * d.G.dt)), atol=1e-9)
    th = np.random.default_rng(4).standard_normal(nq)
    fr = np.array([3.0, 30.0, 91.0, 310.0, 700.0])
    z = np.exp(2j * np.pi * fr * d.plant.dt)
    A, B, C, Dq = youla.q_state_space(d.basis, d.Fz, th)
    got = np.array([C @ np.linalg.solve(zi * np.eye(len(A)) - A, B) + Dq for zi in z])
    ref = (d.basis.freqresp(z) @ th) * d.Fz.freqresp(fr)
    assert np.max(np.abs(got - ref)) < 1e-9 * np.max(np.abs(ref))


def test_noise_prior_is_the_least_noise_amplifying_theta(strut):
    """theta_R minimizes the white-noise power of the residual, mean |S(theta)|^2 over
    frequency, computed here from the sensitivity itself on a finer grid."""
    R, theta_r = youla.noise_prior(strut.G, strut.central, strut.basis, strut.Fz)
    # a grid of its own (10007 midpoints, none shared with the prior's 4096)
    f = (np.arange(10007) + 0.5) * (0.5 * strut.plant.fs) / 10007
    def power(th):
        return np.mean(np.abs(youla.sensitivity(strut.G, strut.central, strut.basis, strut.Fz, th, f)) ** 2)
    p0 = power(theta_r)
    rng = np.random.default_rng(3)
    for _ in range(4):
        d = rng.standard_normal(strut.basis.n_q) * 0.05
        # the quadratic form R predicts the excess, and it is positive
        excess = power(theta_r + d) - p0
        assert excess > 0
        assert abs(excess - d @ R @ d) < 1e-3 * (d @ R @ d)


def test_regularizer_rows_supply_kappa_sigma2_R_per_update(strut):
    R, theta_r = youla.noise_prior(strut.G, strut.central, strut.basis, strut.Fz)
    a = strut.config["adaptation"]
    kappa, m, sigma = a["regularization"], strut.reg_period, strut.config["simulation"]["noise_std"]
    W = strut.reg_rows
    assert m == a["regularization_period"] and W.shape == (strut.basis.n_q, strut.basis.n_q)
    per_update = W.T @ W / (strut.basis.n_q * m)
    assert np.allclose(per_update, kappa * sigma ** 2 * R, rtol=1e-9, atol=0)
    # fed to the U-D RLS alone, round after round, the fictitious measurements lead theta from
    # 0 to theta_R: rows and targets are those of the prior's optimum
    from ykgen.design.rls import bierman_update
    t = np.float64
    n = strut.basis.n_q
    U = [[t(1.0) if i == j else t(0.0) for j in range(n)] for i in range(n)]
    # a broad prior of its own (the design's P(0) is the adaptation's choice, not the rows')
    Dg = [t(1000.0)] * n
    theta = np.zeros(n)
    g = 1.0 / np.linalg.norm(W, 2)   # rows and targets scaled alike: the same equations, faster
    for _ in range(200):
        for w, y in zip(W * g, strut.reg_targets * g):
            K = bierman_update(U, Dg, [t(x) for x in w], t(1.0), t(1000.0))
            theta = theta + np.array(K) * (y - theta @ w)
    # (what is left is the pull of P(0) = p0 I towards 0, about 1e-5 here)
    np.testing.assert_allclose(theta, theta_r, rtol=1e-3, atol=1e-6 * np.max(np.abs(theta_r)))


@pytest.mark.parametrize("kind,n_q,spacing,pole", [("kautz", 10, 1, 0.0), ("laguerre", 6, 1, 0.7),
                                                   ("delay", 5, 1, 0.0), ("spaced_delay", 4, 3, 0.0)])
def test_q_state_space_matches_the_basis_frequency_response(kind, n_q, spacing, pole):
    """The block-built state space of Q (for the frozen-loop analysis) against
    Basis.freqresp x F, an independent closed form."""
    from ykgen.design import assembly as D

    d = D.load_design("gipsa")
    if kind == "kautz":
        basis = d.basis
    else:
        basis = youla.Basis(kind, n_q, spacing, pole)
    th = np.random.default_rng(3).standard_normal(basis.n_q)
    f = np.array([1.0, 13.0, 47.0, 95.0, 230.0, 399.0])
    z = np.exp(2j * np.pi * f * d.plant.dt)
    A, B, C, Dq = youla.q_state_space(basis, d.Fz, th)
    got = np.array([C @ np.linalg.solve(zi * np.eye(len(A)) - A, B) + Dq for zi in z])
    ref = (basis.freqresp(z) @ th) * d.Fz.freqresp(f)
    assert np.max(np.abs(got - ref)) < 1e-9 * np.max(np.abs(ref))
