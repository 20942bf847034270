"""Realizations of the regulator's linear parts.

The real modal (block-diagonal) realization is the default: pairs of 2x2 blocks
[[s, w], [-w, s]] for complex poles s +/- jw, then 1x1 real poles, then at most one small
dense block for a cluster of poles at the origin (pure delays, as in a model identified in
powers of z^-1 with more numerator than denominator terms, which forms a Jordan block that no
eigenvector basis can diagonalize). Updating such a state costs O(N) per sample, and the
coordinates are far better conditioned in float32 than a companion form.
"""
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import YkgenError


@dataclass
class Modal:
    """x_original = T z. ``A`` is the block-diagonal matrix in z coordinates."""

    A: np.ndarray
    T: np.ndarray
    Tinv: np.ndarray
    n_pairs: int
    n_real: int
    n_dense: int

    @property
    def n(self):
        return self.A.shape[0]

    @property
    def pair_re(self):
        i = np.arange(self.n_pairs) * 2
        return self.A[i, i].copy()

    @property
    def pair_im(self):
        i = np.arange(self.n_pairs) * 2
        return self.A[i, i + 1].copy()

    @property
    def real_diag(self):
        k = 2 * self.n_pairs
        i = np.arange(k, k + self.n_real)
        return self.A[i, i].copy()

    @property
    def dense_block(self):
        k = 2 * self.n_pairs + self.n_real
        return self.A[k:, k:].copy()

    def blocks(self):
        """The slices of the modes: each pair, each real pole, then the dense block."""
        out = [slice(2 * i, 2 * i + 2) for i in range(self.n_pairs)]
        k = 2 * self.n_pairs
        out += [slice(k + i, k + i + 1) for i in range(self.n_real)]
        if self.n_dense:
            out.append(slice(k + self.n_real, self.n))
        return out

    def to_modal(self, b):
        """Input vector (column) in modal coordinates: T^-1 b."""
        return self.Tinv @ np.asarray(b, float)

    def from_modal(self, c):
        """Output / gain row in modal coordinates: c T."""
        return np.asarray(c, float) @ self.T


DENSE_REMEDY = 'set realization.kind = "dense" in the design file'


def _equilibrated_cond(V, sweeps=8):
    """The condition number of V once its rows and columns are scaled to comparable norms
    (Ruiz's equilibration): what is left is the basis's real ill-conditioning, not the lengths
    its coordinates happen to have (a companion form's rows span many decades)."""
    V = np.array(V, float)
    for _ in range(sweeps):
        r = np.sqrt(np.max(np.abs(V), axis=1))
        c = np.sqrt(np.max(np.abs(V), axis=0))
        r[r == 0] = 1.0
        c[c == 0] = 1.0
        V = V / r[:, None] / c[None, :]
    return float(np.linalg.cond(V))


def _diagonal_blocks(A):
    """The sizes of A's contiguous diagonal blocks (a matrix already in modal form has one per
    mode): the cuts k where A[:k, k:] and A[k:, :k] are zero."""
    n = A.shape[0]
    nz = A != 0
    # the last column of row i's and column i's reach: a cut after k needs no entry crossing it
    reach = np.zeros(n, int)
    for i in range(n):
        cols = np.nonzero(nz[i] | nz[:, i])[0]
        reach[i] = cols.max() if len(cols) else i
    sizes, start, far = [], 0, 0
    for i in range(n):
        far = max(far, reach[i], i)
        if far == i:
            sizes.append(i + 1 - start)
            start = i + 1
    return sizes


def modal_form_blocks(A, inputs, sizes, what="the model", remedy=DENSE_REMEDY, limits=None, outputs=None):
    """The modal form of a block-diagonal A (blocks of ``sizes``), one block at a time and then
    put in modal_form's order (pairs, reals, the dense block). Poles shared between blocks
    (the observer's plant modes and its reference model, both at the structure's resonance)
    make one eigenvector basis of the whole ill-conditioned; the blocks' own are not."""
    A = np.asarray(A, float)
    n = A.shape[0]
    edges = np.cumsum([0] + list(sizes))
    off = A.copy()
    for a, b in zip(edges[:-1], edges[1:]):
        off[a:b, a:b] = 0.0
    if edges[-1] != n or np.any(off):
        return modal_form(A, inputs, what=what, remedy=remedy, limits=limits, outputs=outputs)
    parts = [modal_form(A[a:b, a:b], [np.asarray(v, float)[a:b] for v in inputs], what=what, remedy=remedy,
                        limits=limits, outputs=None if outputs is None else [np.asarray(o, float)[a:b] for o in outputs])
             for a, b in zip(edges[:-1], edges[1:])]
    if sum(p.n_dense > 0 for p in parts) > 1:
        return modal_form(A, inputs, what=what, remedy=remedy, limits=limits, outputs=outputs)
    # the order: every part's pairs, then every part's reals, then the dense block
    order = []
    for kind in ("pairs", "reals", "dense"):
        for a, p in zip(edges[:-1], parts):
            k2, kr = 2 * p.n_pairs, 2 * p.n_pairs + p.n_real
            rng = {"pairs": range(0, k2), "reals": range(k2, kr), "dense": range(kr, p.n)}[kind]
            order += [a + i for i in rng]
    T = scipy.linalg.block_diag(*[p.T for p in parts])[:, order]
    Tinv = scipy.linalg.block_diag(*[p.Tinv for p in parts])[order, :]
    Am = scipy.linalg.block_diag(*[p.A for p in parts])[np.ix_(order, order)]
    return Modal(Am, T, Tinv, sum(p.n_pairs for p in parts), sum(p.n_real for p in parts),
                 sum(p.n_dense for p in parts))


def _response_error(A, Am, T, Tinv, inputs, outputs, n_grid=256):
    """The largest error of the modal form's responses from ``inputs`` to ``outputs``,
    relative to each response's peak, on the unit circle and at every pole's angle."""
    from .plant import dense_response
    B = np.column_stack([np.asarray(b, float) for b in inputs])
    C = np.vstack([np.asarray(c, float) for c in outputs])
    ang = np.concatenate([np.linspace(0.0, np.pi, n_grid), np.abs(np.angle(np.linalg.eigvals(A)))])
    z = np.exp(1j * ang)
    h = dense_response(A, B, C, z)
    hm = dense_response(Am, Tinv @ B, C @ T, z)
    peak = np.max(np.abs(h), axis=0)
    peak[peak == 0] = 1.0
    return float(np.max(np.abs(hm - h) / peak))


#: modal_form's refusals: the eigenvector basis's condition number after equilibration, and
#: the reconstruction error of A, relative
MODAL_LIMITS = (1e10, 1e-7)


def modal_form(A, inputs, zero_tol=1e-3, what="the model", remedy=DENSE_REMEDY, limits=None, outputs=None):
    """Real modal form of A. ``inputs`` are the vectors entering the state (B, L, ...): each
    mode's coordinates are scaled so that the largest of its input entries is 1, which keeps
    float32 rounding even across modes of very different gains. ``what`` and ``remedy`` name
    the part and the way out in the error a failure raises; ``limits`` replaces MODAL_LIMITS
    for a caller that checks the result its own way."""
    max_cond, max_err = MODAL_LIMITS if limits is None else limits
    A = np.asarray(A, float)
    n = A.shape[0]
    sizes = _diagonal_blocks(A)
    if len(sizes) > 1:
        return modal_form_blocks(A, inputs, sizes, what=what, remedy=remedy, limits=limits, outputs=outputs)
    # 1. Split off the cluster of eigenvalues at the origin with an ordered real Schur form and
    #    a Sylvester equation (block diagonalization).
    scale_a = max(1.0, np.max(np.abs(np.linalg.eigvals(A))))
    S, Z, sdim = scipy.linalg.schur(A, output="real",
                                    sort=lambda re, im: np.hypot(re, im) >= zero_tol * scale_a)
    n_dense = n - sdim
    if n_dense == 1:
        sdim, n_dense = n, 0  # a single pole at the origin is an ordinary real mode
    if n_dense:
        T11, T12, T22 = S[:sdim, :sdim], S[:sdim, sdim:], S[sdim:, sdim:]
        X = scipy.linalg.solve_sylvester(T11, -T22, -T12)
        W = np.eye(n)
        W[:sdim, sdim:] = X
        base = Z @ W
        A11 = T11
    else:
        base = np.eye(n)
        A11 = A
    # 2. Eigenvectors of the rest.
    lam, V = scipy.linalg.eig(A11)
    m = A11.shape[0]
    used = np.zeros(m, bool)
    pairs, reals = [], []
    for i in np.argsort(np.abs(lam), kind="stable"):
        if used[i]:
            continue
        used[i] = True
        if abs(lam[i].imag) > 1e-12 * max(1.0, abs(lam[i])):
            cand = [j for j in range(m) if not used[j]]
            j = min(cand, key=lambda j: abs(lam[j] - np.conj(lam[i])))
            used[j] = True
            k = i if lam[i].imag > 0 else j
            pairs.append((lam[k], V[:, k]))
        else:
            reals.append((lam[i].real, np.real(V[:, i])))
    cols = []
    for _, v in pairs:
        cols += [np.real(v), np.imag(v)]
    cols += [v for _, v in reals]
    Vr = np.column_stack(cols) if cols else np.zeros((m, 0))
    cond = _equilibrated_cond(Vr) if m else 1.0
    if not np.isfinite(cond) or cond > max_cond:
        raise YkgenError(
            f"modal realization of {what}: its poles are repeated or nearly repeated (the "
            f"eigenvector matrix has condition number {cond:.3g} after diagonal scaling), so "
            f"its modes cannot be separated in float arithmetic; {remedy}")
    Tm = np.zeros((n, n))
    Tm[:m, :m] = Vr
    if n_dense:
        Tm[m:, m:] = np.eye(n_dense)
    T = base @ Tm
    Tinv = np.linalg.inv(T)
    # 3. Scale each block by its input entries.
    U = Tinv @ np.column_stack([np.asarray(b, float) for b in inputs]) if inputs else np.ones((n, 1))
    scale = np.ones(n)
    k = 0
    for _ in pairs:
        s = np.max(np.abs(U[k:k + 2]))
        scale[k:k + 2] = s if s > 0 else 1.0
        k += 2
    for _ in reals:
        s = np.max(np.abs(U[k]))
        scale[k] = s if s > 0 else 1.0
        k += 1
    T = T * scale
    Tinv = np.linalg.inv(T)
    Am = np.zeros((n, n))
    k = 0
    for li, _ in pairs:
        Am[k, k] = Am[k + 1, k + 1] = li.real
        Am[k, k + 1] = li.imag
        Am[k + 1, k] = -li.imag
        k += 2
    for lr, _ in reals:
        Am[k, k] = lr
        k += 1
    if n_dense:
        Am[k:, k:] = (Tinv @ A @ T)[k:, k:]
    err = np.max(np.abs(T @ Am @ Tinv - A)) / max(1.0, np.max(np.abs(A)))
    if not err <= max_err and outputs is not None and inputs:
        # A rebuilt in the user's coordinates carries the conditioning of those coordinates;
        # what the regulator computes is the part's response from its inputs to its outputs,
        # and that must agree as closely as two realizations of one model do (plant.conditioned)
        from .plant import CONDITIONED_RTOL
        if _response_error(A, Am, T, Tinv, inputs, outputs) <= CONDITIONED_RTOL:
            err = 0.0
    if not err <= max_err:
        raise YkgenError(f"modal realization of {what}: its reconstruction error {err:.3g} is too large; "
                         f"{remedy}")
    return Modal(Am, T, Tinv, len(pairs), len(reals), n_dense)
