"""Many independent runs of the reference step at once, each bit-identical to ``Regulator``.

Why this exists: the reference (reference.py) is scalar Python, about 100 us a sample, so
Monte-Carlo studies, random verification sequences and parameter sweeps spend nearly all
their time in interpreter overhead. ``BatchRegulator`` steps R runs together: every scalar
of ``Regulator`` becomes an array (R,) and every vector an array (R, n) (the two T12 filters,
which share their coefficients, one array (R, 2, n)), so that one numpy call does R runs'
worth of the same work for about the overhead of one.

Why it is exact: an element-wise numpy operation rounds each element on its own, so on an
(R,) array it performs, for each run, exactly the IEEE-754 operation the scalar reference
performs on that run's scalar. Everything here keeps the reference's operations and their
order element by element: every sum is left to right (a Python loop over the summed axis,
or ``np.add.accumulate``, never numpy.sum/dot/@ or ``np.add.reduce``, which may sum
pairwise), the U-D update computes each of ``rls.bierman_update``'s values from the same
operands in the same order, and every branch of the reference is a per-run mask. A run never
sees another branch's arithmetic: the adaptation runs on the rows of the runs that adapt,
and the runs with an invalid measurement get back the state they had before the step (the
valid-path arithmetic done on their rows is thrown away).

U is one array (R, n, n) rather than bierman_update's list of lists with (R,) arrays for
scalars: measured at n = 10 on a busy 2-core machine, the lists took 200-220 us an update
at R = 1 .. 128, the array 43 us at R = 1, 66 at 8, 111 at 32 (accumulate) and 153 at 128
(the loops on a runs-last copy); see ACCUMULATE_MAX_SUMS.

The coefficients come from a ``Regulator`` built from the same ``coeffs``, so that their
rounding to the working type has one source. tests/test_batch.py compares every state of
every run with R single ``Regulator``s bit for bit.
"""
import numpy as np

from .reference import DTYPES, STATUS_INVALID_INPUT, STATUS_SATURATED, STATUS_THETA_RESET, Regulator

_U32 = np.uint32

#: Up to this many independent sums in one call (R x 2 for x^'s two dots, runs x n_q in the
#: U-D update), one ``np.add.accumulate`` (about 7 ns an element, whatever the layout) beats
#: a Python loop over the summed axis (about 1 us a step, whatever the size); above it, the
#: loop. Both sum left to right, so the choice changes the speed only; the tests run both.
ACCUMULATE_MAX_SUMS = 512


def _seq_sum(p):
    """p[..., 0] + p[..., 1] + ... over the last axis, left to right: the reference's seq_dot
    once p holds the element-wise products (each rounded alone, as there). accumulate's
    prefixes are each op(previous prefix, next element), the first one copied, so its last
    one is the left-to-right sum."""
    n = p.shape[-1]
    if n == 0:
        return np.zeros(p.shape[:-1], p.dtype)
    if p.size <= ACCUMULATE_MAX_SUMS * n:
        return np.add.accumulate(p, axis=-1)[..., -1]
    acc = p[..., 0]
    for j in range(1, n):
        acc = acc + p[..., j]
    return acc


def _prefix_sums(p):
    """Every left-to-right prefix sum over the last axis (out[..., j] = p[..., 0] + ... + p[..., j])."""
    n = p.shape[-1]
    if p.size <= ACCUMULATE_MAX_SUMS * n:
        return np.add.accumulate(p, axis=-1)
    out = np.empty_like(p)
    acc = out[..., 0] = p[..., 0]
    for j in range(1, n):
        acc = out[..., j] = acc + p[..., j]
    return out


_TRI = {}


def _triangles(n):
    """(the strictly lower mask, the strictly upper (rows, cols)) of an n x n matrix."""
    if n not in _TRI:
        up = np.triu(np.ones((n, n), bool), 1)
        _TRI[n] = (up.T.copy(), np.nonzero(up))
    return _TRI[n]


def _bierman(U, D, phi, inv_lambda, d_max, t):
    """``rls.bierman_update`` for m runs at once: U (m, n, n; U[:, i, j] for i < j holds the
    reference's U[i][j], the diagonal is 1, below it 0), D (m, n), phi (m, n), inv_lambda a
    scalar or (m,). Returns the updated (U, D), new arrays, and the gain K (m, n).

    Every value is computed by the same IEEE operations on the same operands in the same
    order as in the scalar loops; only the schedule differs. The scalar code's sequential
    chains are left-to-right sums, and everything else is element-wise:
      f_j    = phi_j + U_0j phi_0 + ... + U_j-1,j phi_j-1
      beta_j = 1 + f_0 g_0 + ... + f_j-1 g_j-1        (the scalar beta_j+1 = beta_j + f_j g_j)
      D_j'   = min(((D_j beta_j) inv_j+1) / lambda, d_max),  mu_j = -(f_j inv_j)
      k_i after step l >= i:  g_i + U_i,i+1 g_i+1 + ... + U_il g_l, with the old U (k_i = g_i
        at step i; at each step l > i, k_i <- k_i + U_il g_l with U_il read before its store)
      U_ij'  = U_ij + (k_i after step j-1) mu_j,      K_i = (k_i after step n-1) inv_n
    For few runs each of the f and k sums is one accumulate (_bierman_few); for many, loops
    over the triangle's columns on a runs-last copy (_bierman_many) cost less than
    accumulate's per-element time."""
    m, n = D.shape
    few = m * n <= ACCUMULATE_MAX_SUMS
    return (_bierman_few if few else _bierman_many)(U, D, phi, inv_lambda, d_max, t)


def _beta_d_mu(D, f, g, inv_lambda, d_max, t):
    """Runs first (m, n): the inverses inv_0 .. inv_n (m, n + 1), the new D, and mu."""
    one = t(1.0)
    m, n = D.shape
    fg = np.empty((m, n + 1), t)
    fg[:, 0] = one
    fg[:, 1:] = f * g
    beta = _prefix_sums(fg)                       # beta_0 .. beta_n
    inv = one / beta                              # inv_0 = 1/1 = 1, the scalar code's inv_0
    il = inv_lambda[:, None] if np.ndim(inv_lambda) else inv_lambda
    d = ((D * beta[:, :-1]) * inv[:, 1:]) * il
    # `d if d <= d_max else d_max`: fmin gives d_max for a NaN d, as that expression does
    return inv, np.fmin(d, d_max), -(f * inv[:, :-1])


def _bierman_few(U, D, phi, inv_lambda, d_max, t):
    """_bierman by accumulates. The f and k triangles are laid out in the scalar loops'
    order, their unused slots -0.0, the exact additive identity (x + -0 = x for every x, +0
    included); 1 * g_i = g_i exactly on U's diagonal."""
    m, n = D.shape
    nzero = t(-0.0)
    low, (iu, ju) = _triangles(n)
    terms = np.empty((m, n, n + 1), t)       # [run, j, term]: phi_j, then U_ij phi_i, i < j
    terms[:, :, 0] = phi
    terms[:, :, 1:] = np.where(low, U.transpose(0, 2, 1) * phi[:, None, :], nzero)
    f = np.add.accumulate(terms, axis=2)[:, :, -1]
    g = D * f
    inv, D_new, mu = _beta_d_mu(D, f, g, inv_lambda, d_max, t)
    k = np.add.accumulate(np.where(low, nzero, U * g[:, None, :]), axis=2)   # [run, i, l]
    U_new = U.copy()
    U_new[:, iu, ju] = U[:, iu, ju] + k[:, iu, ju - 1] * mu[:, ju]
    return U_new, D_new, k[:, :, -1] * inv[:, -1:]


def _bierman_many(U, D, phi, inv_lambda, d_max, t):
    """_bierman by loops over the triangle's columns, on runs-last copies (U as (n, n, m),
    vectors as (n, m)), so that every operation works on contiguous rows of m values."""
    n = D.shape[1]
    Ut = np.ascontiguousarray(U.transpose(1, 2, 0))
    phit = np.ascontiguousarray(phi.T)
    f = phit.copy()
    for i in range(n - 1):        # row i into every later column: each column's order kept
        f[i + 1:] = f[i + 1:] + Ut[i, i + 1:] * phit[i]
    g = D.T * f
    inv, D_new, mu = _beta_d_mu(D, f.T, g.T, inv_lambda, d_max, t)
    mu = np.ascontiguousarray(mu.T)
    k = np.empty_like(f)
    U_new = Ut.copy()
    for j in range(n):
        if j:
            uij, ki = Ut[:j, j], k[:j]
            # both right-hand sides read the old U_ij and the old k_i before either store
            new_u = uij + ki * mu[j]
            k[:j] = ki + uij * g[j]
            U_new[:j, j] = new_u
        k[j] = g[j]
    return U_new.transpose(2, 0, 1), D_new, (k * inv[:, -1]).T


def _const(x, t):
    # a 0-d array, not a numpy scalar: the same dtype and values, and about half the cost of
    # a numpy scalar in an operation with an array
    return np.array(x, t)


class _Linear:
    """reference.LinearPart.advance on the last axis of x, with any leading (run) axes."""

    def __init__(self, part):
        self.modal = part.kind == "modal"
        if self.modal:
            self.diag, self.off, self.partner = part.diag, part.off, part.partner
            self.np2, self.k = part.np2, part.np2 + part.nr
            self.dense = part.dense
        else:
            self.A = part.A

    def advance(self, x, inputs):
        if self.modal:
            k = self.k
            if self.dense.shape[0]:
                new = np.empty_like(x)
                new[..., :k] = self.diag * x[..., :k]
                # (..., row, col) products, then each row summed over col in order: _rows_dot
                new[..., k:] = _seq_sum(x[..., None, k:] * self.dense)
            else:
                new = self.diag * x
            if self.np2:
                new[..., :self.np2] += self.off * x[..., self.partner]
        else:
            new = _seq_sum(x[..., None, :] * self.A)
        for b, s in inputs:
            new = new + b * s[..., None]
        return new


class _Bank:
    """reference.Bank for R runs. Its arrays are rebound, never written in place once
    published, so that a snapshot or an alias (p_prev is p after an advance) cannot change
    behind the code's back."""

    def __init__(self, ref, R):
        self.kind, self.n_q, self.t, self.R = ref.kind, ref.n_q, ref.t, R
        t = self.t
        if self.kind == "laguerre":
            self.a, self.g, self.c = (_const(v, t) for v in (ref.a, ref.g, ref.c))
            self.p_prev = np.zeros(R, t)
            self.s = np.zeros((R, self.n_q - 1), t)
            self.p = np.zeros(R, t)
            self.fields = ("p_prev", "s", "p", "psi")
        elif self.kind == "kautz":
            self.b, self.c, self.a1, self.mc, self.g0, self.g1 = (
                _const(v, t) for v in (ref.b, ref.c, ref.a1, ref.mc, ref.g0, ref.g1))
            self.mcs = list(np.broadcast_to(self.mc, (self.n_q // 2,)))   # each section's -c
            self.w1 = np.zeros((R, self.n_q // 2), t)
            self.w2 = np.zeros((R, self.n_q // 2), t)
            self.w = np.zeros((R, self.n_q // 2), t)
            self.fields = ("w1", "w2", "w", "psi")
        else:
            self.taps = np.arange(1, self.n_q) * ref.spacing - 1
            self.buf = np.zeros((R, ref.buf.shape[0]), t)
            self.r = np.zeros(R, t)
            self.fields = ("buf", "r", "psi")
        self.psi = np.zeros((R, self.n_q), t)

    def output(self, r):
        psi = np.empty((self.R, self.n_q), self.t)
        if self.kind == "laguerre":
            self.p = self.a * self.p_prev + r
            prev = psi[:, 0] = self.g * self.p
            if self.n_q > 1:
                ps = []
                for sq in self.s.T:
                    prev = sq - self.a * prev
                    ps.append(prev)
                psi[:, 1:] = np.array(ps).T
        elif self.kind == "kautz":
            # a1*w1 and c*w2 do not depend on the section's input s: all sections at once;
            # only the all-pass chain s -> w -> s is sequential
            # (iterating over the transposes hands out the sections' columns more cheaply
            # than indexing them one by one)
            ws, s = [], r
            for awk, cw2k, w2k, mck in zip((self.a1 * self.w1).T, (self.c * self.w2).T, self.w2.T, self.mcs):
                wk = (s - awk) + cw2k
                ws.append(wk)
                s = (mck * wk + awk) + w2k
            self.w = w = np.array(ws).T
            psi[:, 0::2] = self.g0 * (w - self.b * self.w1)
            psi[:, 1::2] = self.g1 * self.w1
        else:
            self.r = r
            psi[:, 0] = r
            psi[:, 1:] = self.buf[:, self.taps]
        self.psi = psi
        return psi

    def advance(self):
        if self.kind == "laguerre":
            self.p_prev = self.p
            self.s = self.a * self.s + self.c * self.psi[:, : self.n_q - 1]
        elif self.kind == "kautz":
            self.w2 = self.w1
            self.w1 = self.w
        elif self.buf.shape[1]:
            buf = np.empty_like(self.buf)
            buf[:, 1:] = self.buf[:, :-1]
            buf[:, 0] = self.r
            self.buf = buf

    def snapshot(self):
        return {f: getattr(self, f) for f in self.fields}

    def restore(self, keep_new, snap):
        for f, old in snap.items():
            new = getattr(self, f)
            setattr(self, f, np.where(keep_new.reshape((-1,) + (1,) * (new.ndim - 1)), new, old))

    def state(self, i):
        """Bank.state() of run i: laguerre p_prev, s; kautz w1, w2 interleaved, then w; delay buf."""
        if self.kind == "laguerre":
            out = np.empty(self.n_q, self.t)
            out[0], out[1:] = self.p_prev[i], self.s[i]
            return out
        if self.kind == "kautz":
            h = self.n_q // 2
            out = np.empty(3 * h, self.t)
            out[0:2 * h:2], out[1:2 * h:2], out[2 * h:] = self.w1[i], self.w2[i], self.w[i]
            return out
        return self.buf[i].copy()


class BatchRegulator:
    """R independent runs of ``Regulator(coeffs, precision)``. ``output()`` gives and
    ``update(y)`` takes arrays (R,); ``state(i)`` is ``Regulator.state()`` of run i; ``adapt``
    is a boolean array (R,), each run's ``Regulator.adapt``; ``reset_adaptation(mask)`` and
    ``clear_status(bits, mask)`` act on the runs where mask is True (all without one)."""

    # what the valid-measurement path writes and an invalid measurement leaves alone, which
    # the runs with an invalid one get back (theta, U, D and phase are written only for the
    # runs that adapt, x^ coasts in the same advance)
    _PATH_FIELDS = ("eps", "vf_s", "xf", "xvc", "r", "yq", "status", "n_saturated")

    def __init__(self, coeffs, precision="float32", runs=1):
        if coeffs.get("supervisor"):
            # the supervisor's window logic is per-run branching that has no batched form here yet
            raise ValueError("BatchRegulator runs designs without a supervisor ([supervisor] enabled = false)")
        ref = Regulator(coeffs, precision)
        t = self.t = DTYPES[precision]
        self.precision = precision
        self.R = R = int(runs)
        if R < 1:
            raise ValueError("runs must be >= 1")
        self.obs, self.obs_B, self.obs_L = _Linear(ref.obs), ref.obs_B, ref.obs_L
        self.obs_C, self.obs_F = ref.obs_C, ref.obs_F
        # eps needs C x^, the command F x^, of the same x^ (the one after each advance): one
        # pass over x^ gives both
        self._obs_CF = np.stack([ref.obs_C, ref.obs_F])
        self.t12, self.t12_B, self.t12_C = _Linear(ref.t12), ref.t12_B, ref.t12_C
        self.fz, self.fz_B, self.fz_C = _Linear(ref.fz), ref.fz_B, ref.fz_C
        self._bank_ref = ref.bank_r
        for k in ("inv_lambda", "p0", "d_max", "u_max", "y_max", "theta_max", "vf_s0"):
            setattr(self, k, _const(getattr(ref, k), t))
        for k in ("holdoff", "reg_period", "reg_rows", "reg_targets", "theta0", "vf", "n_q"):
            setattr(self, k, getattr(ref, k))
        self._neg_u_max, self._neg_y_max, self._neg_theta_max = (_const(-v, t) for v in (ref.u_max, ref.y_max, ref.theta_max))
        if self.vf:
            self.vf_a, self.vf_g, self.inv_lambda_min = (_const(v, t) for v in (ref.vf_a, ref.vf_g, ref.inv_lambda_min))
        n = self.n_q
        self._eye = np.eye(n, dtype=t)
        # the reference's state() order of U: column by column, the rows above the diagonal
        self._iu = (np.array([i for j in range(n) for i in range(j)], np.intp),
                    np.array([j for j in range(n) for i in range(j)], np.intp))
        self.adapt = np.ones(R, bool)
        self.reset_state()

    # ---- the reference's interface, per run ------------------------------------------------

    def reset_state(self):
        t, R = self.t, self.R
        self.xh = np.zeros((R, self.obs_C.shape[0]), t)
        self.xvc = np.zeros((R, 2, self.t12_C.shape[0]), t)   # [:, 0] = x_v, [:, 1] = x_c
        self.xf = np.zeros((R, self.fz_C.shape[0]), t)
        self.bank_r = _Bank(self._bank_ref, R)
        self.bank_v = _Bank(self._bank_ref, R)
        self.theta = np.tile(self.theta0, (R, 1))
        self.U = np.tile(self._eye, (R, 1, 1))
        self.D = np.full((R, self.n_q), self.p0)
        self.phase = np.zeros(R, _U32)
        self.eps = np.zeros(R, t)
        self.vf_s = np.full(R, self.vf_s0)
        self.status = np.zeros(R, _U32)
        self.n_invalid = np.zeros(R, _U32)
        self.n_saturated = np.zeros(R, _U32)
        self.n_resets = np.zeros(R, _U32)
        self.hold = np.zeros(R, _U32)
        with np.errstate(all="ignore"):
            self._observe()
            self._prepare()

    def reset_adaptation(self, mask=None):
        """Regulator.reset_adaptation() on the runs where ``mask`` is True (all if None)."""
        m = np.ones(self.R, bool) if mask is None else np.asarray(mask, bool)
        self.theta = np.where(m[:, None], self.theta0, self.theta)
        self.U = np.where(m[:, None, None], self._eye, self.U)
        self.D = np.where(m[:, None], self.p0, self.D)
        self.phase = np.where(m, _U32(0), self.phase)

    def output(self):
        return self.u

    def clear_status(self, bits, mask=None):
        """NAME_clear_status(bits) on the runs where ``mask`` is True (all if None)."""
        cleared = self.status & _U32(~int(bits) & 0xFFFFFFFF)
        self.status = cleared if mask is None else np.where(np.asarray(mask, bool), cleared, self.status)

    def state(self, i):
        """Regulator.state() of run i: the same keys, dtypes and values."""
        t, b = self.t, self.bank_r
        return {
            "u": np.array([self.u[i]], t), "theta": self.theta[i].copy(), "D": self.D[i].copy(),
            "U": self.U[i][self._iu],
            "xh": self.xh[i].copy(),
            "xv": self.xvc[i, 0].copy(), "xc": self.xvc[i, 1].copy(), "xf": self.xf[i].copy(),
            "bank_r": b.state(i), "bank_v": self.bank_v.state(i),
            "psi": b.psi[i].copy(),
            "p_r": np.array([b.p[i] if b.kind == "laguerre" else 0.0], t), "r": np.array([self.r[i]], t),
            "yq": np.array([self.yq[i]], t),
            "vf_s": np.array([self.vf_s[i]], t),
            # no supervisor here: its fields stay as a Regulator without one keeps them
            "sv_sums": np.zeros(5, t), "theta_snap": np.zeros(3 * self.n_q, t),
            "status": np.array([self.status[i], self.n_invalid[i], self.n_saturated[i], self.n_resets[i],
                                self.hold[i], self.phase[i]] + [0] * 13, np.uint32),
        }

    # ---- the step --------------------------------------------------------------------------

    def _observe(self):
        acc = _seq_sum(self.xh[:, None, :] * self._obs_CF)
        self._cxh, self._fx = acc[:, 0], acc[:, 1]

    def _prepare(self):
        self.r = _seq_sum(self.xf * self.fz_C)
        psi = self.bank_r.output(self.r)
        yq = _seq_sum(self.theta * psi)
        fx = self._fx
        u = fx + yq
        # NaN compares false both ways: not saturated and passed on, as in Regulator._sat
        hi, lo = u > self.u_max, u < self._neg_u_max
        sat = hi | lo
        if np.count_nonzero(sat):
            u = np.where(hi, self.u_max, np.where(lo, self._neg_u_max, u))
            # the Q part actually applied, computed (and kept) for the clipped runs only
            yq = np.where(sat, u - fx, yq)
            s32 = sat.astype(_U32)
            self.status = self.status | (s32 * _U32(STATUS_SATURATED))
            self.n_saturated = self.n_saturated + s32
            self.hold = np.maximum(self.hold, s32)     # max(hold, 1) where clipped
        self.u, self.yq = u, yq

    def update(self, y):
        """Regulator.update(y[i]) for every run i; y an array (R,)."""
        t = self.t
        y = np.asarray(y)
        if y.dtype != t:
            y = y.astype(t)
        if y.shape != (self.R,):
            y = y.reshape(self.R)
        # NaN, infinities and overflows are inputs here, not errors: the reference meets them
        # as values, and the rows that get them are thrown away or reset as there
        with np.errstate(all="ignore"):
            valid = np.isfinite(y) & (y <= self.y_max) & (y >= self._neg_y_max)
            n_valid = np.count_nonzero(valid)
            if n_valid == self.R:
                self._step(y, valid, True)
            elif n_valid:
                snap = {f: getattr(self, f) for f in self._PATH_FIELDS}
                snaps = (self.bank_r.snapshot(), self.bank_v.snapshot())
                self._step(y, valid, False)
                for f, old in snap.items():
                    new = getattr(self, f)
                    setattr(self, f, np.where(valid.reshape((-1,) + (1,) * (new.ndim - 1)), new, old))
                self.bank_r.restore(valid, snaps[0])
                self.bank_v.restore(valid, snaps[1])
                self._invalid(~valid)
            else:
                # every run coasts: the observer only, on the command it applied
                self.xh = self.obs.advance(self.xh, [(self.obs_B, self.u), (self.obs_L, np.zeros(self.R, t))])
                self._observe()
                self._invalid(np.ones(self.R, bool))

    def _invalid(self, bad):
        """An invalid measurement's bookkeeping on the runs ``bad``, whose x^ has coasted."""
        b32 = bad.astype(_U32)
        self.status = self.status | (b32 * _U32(STATUS_INVALID_INPUT))
        self.n_invalid = self.n_invalid + b32
        self.hold = np.where(bad, _U32(self.holdoff), self.hold)
        self.u = np.where(bad, self.t(0.0), self.u)

    def _step(self, y, valid, all_valid):
        """The valid-measurement path, on every run; of the runs not in ``valid`` only x^ is
        right afterwards (it coasted), the caller puts the rest back."""
        t, R = self.t, self.R
        if self.vf:
            self.vf_s = self.vf_s + self.vf_a * (y * y - self.vf_s)
        # 1. innovation
        eps = y - self._cxh
        self.eps = eps
        # 2. adaptation
        vc = _seq_sum(self.xvc * self.t12_C)
        phi = -self.bank_v.output(vc[:, 0])
        held = self.hold > 0
        adapting = ~held & np.asarray(self.adapt, bool)
        if not all_valid:
            held &= valid
            adapting &= valid
        self.hold = self.hold - held.astype(_U32)
        if np.count_nonzero(adapting):
            self._adapt(adapting, phi, y - vc[:, 1])
        # 3. advance the states
        self.xf = self.fz.advance(self.xf, [(self.fz_B, eps)])
        self.bank_r.advance()
        self.bank_v.advance()
        ry = np.empty((R, 2), t)
        ry[:, 0], ry[:, 1] = self.r, self.yq
        self.xvc = self.t12.advance(self.xvc, [(self.t12_B, ry)])
        # an invalid run coasts: the same advance with the measurement term L * (+0.0)
        eps_l = eps if all_valid else np.where(valid, eps, t(0.0))
        self.xh = self.obs.advance(self.xh, [(self.obs_B, self.u), (self.obs_L, eps_l)])
        self._observe()
        # 4. the next command
        self._prepare()

    def _adapt(self, mask, phi, e_data):
        """The adaptation of the runs in ``mask``, on copies of their rows when not every run
        adapts, so that the others' theta, U, D and phase are not touched."""
        t, n = self.t, self.n_q
        full = np.count_nonzero(mask) == self.R
        if full:
            theta, U, Dm, phase = self.theta, self.U, self.D, self.phase
            ph, e0, vf_s = phi, e_data, self.vf_s
        else:
            idx = np.flatnonzero(mask)
            theta, U, Dm, phase = self.theta[idx], self.U[idx], self.D[idx], self.phase[idx]
            ph, e0, vf_s = phi[idx], e_data[idx], self.vf_s[idx]
        if self.reg_period:
            P = self.reg_period
            reg = phase % P == P - 1
            if np.count_nonzero(reg):
                # the fictitious measurement of the noise prior instead of the data; the
                # clamp only keeps the rows that do not use it in range
                i = np.minimum(phase // P, self.reg_rows.shape[0] - 1)
                ph = np.where(reg[:, None], self.reg_rows[i], ph)
                e0 = np.where(reg, self.reg_targets[i], e0)
            p1 = phase + _U32(1)
            phase = np.where(p1 < P * n, p1, _U32(0))
        et = e0 - _seq_sum(theta * ph)
        inv_lambda = self.inv_lambda
        if self.vf:
            # `if il < lo: il = lo`, then `if il > hi: il = hi`: maximum then minimum, which
            # pass a NaN on as those comparisons do (and give hi if lo > hi, as they do)
            il = t(1.0) + vf_s * self.vf_g
            inv_lambda = np.minimum(np.maximum(il, self.inv_lambda), self.inv_lambda_min)
        U, Dm, K = _bierman(U, Dm, ph, inv_lambda, self.d_max, t)
        theta = theta + K * et[:, None]
        # not all within the bound, NaN included (NaN fails both comparisons)
        within = (theta >= self._neg_theta_max) & (theta <= self.theta_max)
        if np.count_nonzero(within) < within.size:
            bad = ~within.all(axis=1)
            theta[bad] = self.theta0
            U[bad] = self._eye
            Dm[bad] = self.p0
            phase = np.where(bad, _U32(0), phase)
            g = np.flatnonzero(bad) if full else idx[bad]
            status, n_resets = self.status.copy(), self.n_resets.copy()
            status[g] |= _U32(STATUS_THETA_RESET)
            n_resets[g] += _U32(1)
            self.status, self.n_resets = status, n_resets
        if full:
            self.theta, self.U, self.D, self.phase = theta, U, Dm, phase
        else:
            for f, v in (("theta", theta), ("U", U), ("D", Dm), ("phase", phase)):
                a = getattr(self, f).copy()
                a[idx] = v
                setattr(self, f, a)
