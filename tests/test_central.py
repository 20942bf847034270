"""LQR and Kalman gains against an independent Riccati solution (scipy), and the predictor form."""
import numpy as np
import pytest
import scipy.linalg

from ykgen.design import assembly as D, youla


def test_lqr_gain_matches_independent_riccati(strut):
    c = strut.central
    # the strut prescribes a degree of stability: the Riccati equation of (A/alpha, B/alpha)
    a = c.weights["alpha_regulator"]
    assert a < 1.0
    A, B = c.Atil / a, c.Btil.reshape(-1, 1) / a
    Q = np.outer(c.Ctil, c.Ctil)
    R = np.array([[c.weights["rho"]]])
    X = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    np.testing.assert_allclose(c.F, -K.ravel(), rtol=1e-6, atol=1e-9 * np.max(np.abs(K)))


def test_kalman_gain_is_the_predictor_gain(strut):
    c = strut.central
    n = c.n_plant
    a = c.weights["alpha_observer"]
    assert a < 1.0
    A, C = c.Atil / a, c.Ctil.reshape(1, -1)
    Gn = np.zeros((c.N, 2))
    Gn[:n, 0] = c.Btil[:n]
    Gn[n:, 1] = c.ref.B
    W = Gn @ c.weights["Qn"] @ Gn.T
    P = scipy.linalg.solve_discrete_are(A.T, C.T, W, np.array([[1.0]]))
    M = P @ C.T / (C @ P @ C.T + 1.0)      # filter (current-estimate) gain
    Lp = a * A @ M                          # one-step predictor gain of the scaled model, scaled back
    np.testing.assert_allclose(c.Lp, Lp.ravel(), rtol=1e-6, atol=1e-9 * np.max(np.abs(Lp)))
    # and it is not the filter gain: the two differ by A, which is far from identity here
    assert np.max(np.abs(c.Lp - M.ravel())) > 1e-3 * np.max(np.abs(M))


def test_closed_loop_and_observer_stable(strut, gipsa):
    for d in (strut, gipsa):
        c = d.central
        assert np.max(np.abs(np.linalg.eigvals(c.Atil + np.outer(c.Btil, c.F)))) < 1
        assert np.max(np.abs(np.linalg.eigvals(c.Atil - np.outer(c.Lp, c.Ctil)))) < 1


def test_prescribed_degree_of_stability(strut):
    # Every pole of A + B F and of A - L C inside |z| = exp(-T/tau); the plain design leaves the
    # strut's 1.27 Hz rope pendulum at its open-loop |z| (tau about 3 s), so this can fail.
    from ykgen.design import assembly as D
    c = strut.central
    tau_r = strut.config["central"]["regulator_time_constant_s"]
    tau_o = strut.config["central"]["observer_time_constant_s"]
    dt = strut.G.dt
    assert np.max(np.abs(np.linalg.eigvals(c.Atil + np.outer(c.Btil, c.F)))) <= np.exp(-dt / tau_r) + 1e-12
    assert np.max(np.abs(np.linalg.eigvals(c.Atil - np.outer(c.Lp, c.Ctil)))) <= np.exp(-dt / tau_o) + 1e-12
    plain = D.load_design("strut", {"central.regulator_time_constant_s": None,
                                     "central.observer_time_constant_s": None})
    pc = plain.central
    assert np.max(np.abs(np.linalg.eigvals(pc.Atil + np.outer(pc.Btil, pc.F)))) > np.exp(-dt / 2.5)
    assert np.max(np.abs(np.linalg.eigvals(pc.Atil - np.outer(pc.Lp, pc.Ctil)))) > np.exp(-dt / 2.5)


def test_t22_is_zero_and_t12_is_order_n(strut, gipsa):
    f = np.linspace(1, 0.5 * strut.plant.fs - 1, 200)
    for d in (strut, gipsa):
        T11, T12, T21, T22 = youla.t_blocks(d.G, d.central, f)
        assert np.max(np.abs(T22)) < 1e-9 * max(1.0, np.max(np.abs(T21)))
        assert np.max(np.abs(T21)) > 0.1  # the test above is not vacuous
        # The step's T12 is (A + B F_x, B, Ce): the same as the full interconnection's.
        from ykgen.design.plant import StateSpace
        t12 = StateSpace(d.A_cl, d.G.B, d.G.C, d.G.dt).freqresp(f)
        np.testing.assert_allclose(t12, T12, rtol=1e-7, atol=1e-12)


def test_lqg_shapes_the_loop_near_the_natural_frequency(strut):
    c = strut.central
    T11 = youla.t_blocks(strut.G, c, [c.ref_frequency_hz])[0][0]
    assert 20 * np.log10(abs(T11)) < -3.0  # the paper's Fig. 12: attenuation at the suspension mode


@pytest.mark.parametrize("spec", ["strut", "gipsa"])
def test_riccati_gains_are_python_controls_to_the_bit(spec):
    """central.dlqr and dlqe finish scipy's DARE as python-control's dlqr and dlqe do with
    method="scipy" (the design's coefficients, and their hash, must not move): compared as
    bits on the design's own augmented plant, and on a random one."""
    import control
    from ykgen.design import central as C
    d = D.load_design(spec)
    c = d.central
    rng = np.random.default_rng(7)
    cases = [(c.Atil, c.Btil.reshape(-1, 1), c.Ctil.reshape(1, -1))]
    n = 6
    A = np.diag(rng.uniform(-0.9, 0.9, n)) + 0.05 * rng.standard_normal((n, n))
    cases.append((A, rng.standard_normal((n, 1)), rng.standard_normal((1, n))))
    for A, B, Cm in cases:
        N = A.shape[0]
        Q, R = Cm.T @ Cm, np.array([[0.3]])
        K, _, _ = control.dlqr(A, B, Q, R, method="scipy")
        assert np.asarray(K).tobytes() == C.dlqr(A, B, Q, R).tobytes()
        W = np.diag(rng.uniform(0.1, 1.0, N))
        L, _, _ = control.dlqe(A, np.eye(N), Cm, W, np.array([[1.0]]), method="scipy")
        assert np.asarray(L).tobytes() == C.dlqe(A, np.eye(N), Cm, W, np.array([[1.0]])).tobytes()
