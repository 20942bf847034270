"""Recursive least squares with forgetting, in Bierman's U-D form (paper, eqs. 28-29).

P = U D U^T, U unit upper triangular, D diagonal. One update with regressor phi:
    f = U^T phi,  g = D f,  beta_0 = 1
    for j = 0 .. n-1:
        beta_j+1 = beta_j + f_j g_j          inv_j+1 = 1 / beta_j+1   (the one division)
        mu = -f_j * inv_j        (inv_0 = 1)
        D_j <- D_j * beta_j * inv_j+1 * (1/lambda), then D_j <- min(D_j, d_max)
        for i < j:  U_ij' = U_ij + k_i mu ;  k_i <- k_i + U_ij g_j   (old U_ij)
        k_j = g_j
    K = k * inv_n ,   theta <- theta + K e~
Exactly n divisions a sample. ``bierman_update`` is the executable specification of that
order of operations: every line is one IEEE operation in the working type, as the C runtime
performs it. ``rls_textbook`` is the plain covariance form, for tests.
"""
import numpy as np


def bierman_update(U, D, phi, inv_lambda, d_max):
    """In-place U-D update. U (n, n) unit upper triangular, D (n,), phi (n,): arrays of one
    dtype. Returns the gain K (n,). Sequential scalar arithmetic in the arrays' dtype."""
    n = D.shape[0]
    t = D.dtype.type
    one = t(1.0)
    # f = U^T phi: f_j = phi_j + sum_{i<j} U_ij phi_i, summed i = 0, 1, ...
    f = phi.copy()
    for j in range(1, n):
        acc = f[j]
        for i in range(j):
            acc = acc + U[i, j] * phi[i]
        f[j] = acc
    g = D * f  # element-wise: each element rounded alone
    k = np.zeros(n, D.dtype)
    beta = one
    inv = one
    for j in range(n):
        beta_new = beta + f[j] * g[j]
        inv_new = one / beta_new
        mu = -(f[j] * inv)
        d = D[j] * beta
        d = d * inv_new
        d = d * inv_lambda
        D[j] = d if d <= d_max else d_max
        gj = g[j]
        for i in range(j):
            uij = U[i, j]
            U[i, j] = uij + k[i] * mu
            k[i] = k[i] + uij * gj
        k[j] = gj
        beta, inv = beta_new, inv_new
    return k * inv


def rls_textbook(P, theta, phi, err, lam):
    """Covariance-form RLS (eqs. 28-29), float64, numpy linear algebra. Returns (P, theta)."""
    Pphi = P @ phi
    den = 1.0 + phi @ Pphi
    K = Pphi / den
    theta = theta + K * err
    P = (P - np.outer(Pphi, Pphi) / den) / lam
    return 0.5 * (P + P.T), theta
