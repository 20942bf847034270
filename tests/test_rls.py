"""Bierman's U-D RLS against the covariance-form textbook RLS."""
import numpy as np
import pytest

from ykgen.design.rls import bierman_update, rls_textbook


def _ud(n, p0, t=np.float64):
    return [[t(1.0) if i == j else t(0.0) for j in range(n)] for i in range(n)], [t(p0)] * n


def _P(U, D):
    U = np.array(U, float)
    return U @ np.diag(np.array(D, float)) @ U.T


@pytest.mark.parametrize("seed", range(5))
def test_ud_equals_textbook(seed):
    rng = np.random.default_rng(seed)
    n, lam = 6, 0.99
    U, D = _ud(n, 1000.0)
    P = 1000.0 * np.eye(n)
    th_ud = np.zeros(n)
    th = np.zeros(n)
    theta_true = rng.standard_normal(n)
    for k in range(400):
        phi = rng.standard_normal(n) * (1 + 5 * rng.random())
        y = phi @ theta_true + 0.01 * rng.standard_normal()
        err_ud = y - phi @ th_ud
        K = np.array(bierman_update(U, D, [np.float64(x) for x in phi], np.float64(1 / lam), np.float64(np.inf)))
        th_ud = th_ud + K * err_ud
        P, th = rls_textbook(P, th, phi, y - phi @ th, lam)
        np.testing.assert_allclose(th_ud, th, rtol=1e-9, atol=1e-11)
        np.testing.assert_allclose(_P(U, D), P, rtol=1e-8, atol=1e-10 * np.max(np.abs(P)))
    np.testing.assert_allclose(th_ud, theta_true, atol=0.01)


def test_p_stays_positive_definite_and_d_bound_holds():
    rng = np.random.default_rng(7)
    n = 8
    U, D = _ud(n, 1000.0)
    for k in range(3000):
        # long stretches of poor excitation (one direction only): windup without the bound
        phi = rng.standard_normal(n) if k < 200 else np.eye(n)[0] * rng.standard_normal()
        bierman_update(U, D, [np.float64(x) for x in phi], np.float64(1 / 0.98), np.float64(1000.0))
        assert max(D) <= 1000.0
        assert min(D) > 0.0
        Ua = np.array(U, float)
        assert np.all(np.diag(Ua) == 1.0) and np.all(np.tril(Ua, -1) == 0.0)
    P = _P(U, D)
    assert np.allclose(P, P.T)
    assert np.min(np.linalg.eigvalsh(P)) > 0


def test_without_bound_d_winds_up():
    """The bound test above can fail: without it, forgetting with no excitation grows D."""
    n = 4
    U, D = _ud(n, 1000.0)
    for k in range(2000):
        bierman_update(U, D, [np.float64(1.0), np.float64(0), np.float64(0), np.float64(0)],
                       np.float64(1 / 0.99), np.float64(np.inf))
    assert max(D) > 1e6


def test_float32_ud_is_float32_arithmetic():
    """Each operation rounds to binary32: compare with a float64 run rounded per operation by hand
    for a 2x2 case, independent of the code's own loops."""
    t = np.float32
    U, D = _ud(2, 10.0, t)
    phi = [t(0.3), t(-1.7)]
    il = t(1 / 0.99)
    K = bierman_update(U, D, phi, il, t(np.inf))
    r = lambda x: float(np.float32(x))  # noqa: E731
    f0, f1 = r(phi[0]), r(r(phi[1]) + r(0.0 * r(phi[0])))
    g0, g1 = r(10.0 * f0), r(10.0 * f1)
    b1 = r(1.0 + r(f0 * g0)); i1 = r(1.0 / b1)
    d0 = r(r(r(10.0 * 1.0) * i1) * float(il))
    b2 = r(b1 + r(f1 * g1)); i2 = r(1.0 / b2)
    mu = -r(f1 * i1)
    d1 = r(r(r(10.0 * b1) * i2) * float(il))
    u01 = r(0.0 + r(g0 * mu))
    k0 = r(g0 + r(0.0 * g1))
    assert float(D[0]) == d0 and float(D[1]) == d1 and float(U[0][1]) == u01
    assert float(K[0]) == r(k0 * i2) and float(K[1]) == r(g1 * i2)
    assert all(type(x) is np.float32 for x in K)
