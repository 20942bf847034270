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


def bierman_update(U, D, phi, inv_lambda, d_max, trace=None):
    """In-place U-D update. ``U`` (list of n lists, unit upper triangular), ``D`` (list of n)
    and ``phi`` (sequence of n) hold numpy scalars of one type t (float32 or float64); every
    + - * / below is one IEEE operation in t, in the order of the docstring above, as the C
    loops run. Returns the gain K as a list. ``trace`` ([f, g, beta], floats) keeps the
    largest |f_j|, the largest |g_j| and |k_i| and the largest final beta seen (the
    fixed-point plan's ranges); it changes nothing of the update."""
    n = len(D)
    t = type(D[0])
    one = t(1.0)
    f = []
    for j in range(n):
        acc = phi[j]
        for i in range(j):
            acc = acc + U[i][j] * phi[i]
        f.append(acc)
    g = [D[j] * f[j] for j in range(n)]
    k = [one] * n
    beta = one
    inv = one
    for j in range(n):
        fj, gj = f[j], g[j]
        beta_new = beta + fj * gj
        inv_new = one / beta_new
        d = ((D[j] * beta) * inv_new) * inv_lambda
        D[j] = d if d <= d_max else d_max
        mu = -(fj * inv)
        for i in range(j):
            uij = U[i][j]
            U[i][j] = uij + k[i] * mu
            k[i] = k[i] + uij * gj
        k[j] = gj
        beta, inv = beta_new, inv_new
    if trace is not None:
        trace[0] = max(trace[0], float(max(abs(x) for x in f)))
        trace[1] = max(trace[1], float(max(abs(x) for x in g)), float(max(abs(x) for x in k)))
        trace[2] = max(trace[2], float(beta))
    return [ki * inv for ki in k]


def rls_textbook(P, theta, phi, err, lam):
    """Covariance-form RLS (eqs. 28-29), float64, numpy linear algebra. Returns (P, theta)."""
    Pphi = P @ phi
    den = 1.0 + phi @ Pphi
    K = Pphi / den
    theta = theta + K * err
    P = (P - np.outer(Pphi, Pphi) / den) / lam
    return 0.5 * (P + P.T), theta
