"""The reference step: the executable specification that the emitted C must match bit for bit.

Every arithmetic operation here is one IEEE-754 operation in the working type (float32 or
float64), in the order the C runtime performs it. Sums are sequential, left to right,
starting from the first product (``acc = a0*x0; acc = acc + a1*x1; ...``); there is no
numpy.dot, @, BLAS or sum on this path, since they reorder additions. Element-wise vector
operations are used where each element is rounded on its own (the same operation per element
in C).

One sample (docs/algorithm.md), with the command prepared at the end of the previous update:
    output():  u(k), available before y(k)
    update(y): 1. eps = y - C~ x^
               2. v = Ce x_v, c = Ce x_c, phi = -beta(v), e0 = y - c,
                  e~ = e0 - theta.phi, U-D RLS, theta += K e~
               3. advance F(z), the two basis banks, x_v, x_c and the observer
               4. r_F = C_F x_F, psi = beta(r_F), y_Q = theta.psi, u = sat(F x^ + y_Q)
"""
import numpy as np

from ..design.rls import bierman_update

DTYPES = {"float32": np.float32, "float64": np.float64}

#: Status bits (sticky), as the C header defines them.
STATUS_SATURATED = 0x1
STATUS_INVALID_INPUT = 0x2
STATUS_THETA_RESET = 0x4
STATUS_SV_HOLD = 0x8
STATUS_SV_ROLLBACK = 0x10
STATUS_SV_FALLBACK = 0x20
#: the supervisor's levels: armed, adaptation held, theta rolled back, theta = 0
SV_ARMED, SV_HOLD, SV_ROLLBACK, SV_FALLBACK = 0, 1, 2, 3
#: a window's verdict, until the step it calls for: none pending, good, bad, neutral, and
#: diverging (the residual grew window after window: bad, and the step is the fallback)
SV_NONE, SV_GOOD, SV_BAD, SV_NEUTRAL, SV_DIVERGING = 0, 1, 2, 3, 4


def seq_dot(a, x):
    """a0*x0 + a1*x1 + ..., accumulated left to right in the arrays' type."""
    n = a.shape[0]
    t = a.dtype.type
    if n == 0:
        return t(0.0)
    p = a * x  # element-wise products, each rounded alone
    if t is np.float64:
        # Python floats are IEEE binary64: the same operations, faster than numpy scalars.
        pl = p.tolist()
        acc = pl[0]
        for v in pl[1:]:
            acc = acc + v
        return t(acc)
    acc = p[0]
    for i in range(1, n):
        acc = acc + p[i]
    return acc


def _rows_dot(M, x):
    """Each row's sequential dot product with x; vectorized over rows, sequential over columns,
    so each row sums in the same order as ``seq_dot``."""
    if M.shape[1] == 0:
        return np.zeros(M.shape[0], M.dtype)
    acc = M[:, 0] * x[0]
    for j in range(1, M.shape[1]):
        acc = acc + M[:, j] * x[j]
    return acc


#: sv_pending after the window's end: this + the first tests' bits (1 over the ratio bound,
#: 2 grown); then SV_VERDICT_DUE until the verdict replaces it
SV_TESTS_DUE = 8
SV_VERDICT_DUE = 16


def supervisor_window_end(reg, over, grew, zero):
    """The window's last sample, once its ratio test (``over``) and growth test (``grew``) are
    known, for the float and the q31 references alike (``zero`` is 0 in the working type): the
    window's power kept in sv_prev, the sums restarted. The rest of a window's end is spread
    over the next window's first three samples (supervisor_counts, supervisor_verdict,
    supervisor_step), so that no sample carries much of it."""
    reg.sv_prev = reg.sv_sy
    reg.sv_sy = reg.sv_s0 = zero
    reg.sv_n = 0
    reg.sv_pending = SV_TESTS_DUE + (1 if over else 0) + (2 if grew else 0)


def supervisor_counts(reg, probation_over):
    """The next window's first sample: the counts of windows over a bound and of windows that
    grew, from the window-end tests and probation's test (``probation_over``)."""
    bits = reg.sv_pending
    reg.sv_over = reg.sv_over + 1 if (bits & 1 or probation_over) else 0
    reg.sv_grow = reg.sv_grow + 1 if bits & 2 else 0
    reg.sv_pending = SV_VERDICT_DUE


def supervisor_verdict(reg, zero):
    """The next window's second sample: the window's verdict, acted on at the third."""
    bad = reg.sv_over >= reg.sv_ratio_windows
    diverging = reg.sv_grow >= reg.sv_grow_windows
    neutral = reg.sv_skip > 0
    if neutral:
        # a window with a rejected measurement, or the one after it: the command was 0 and
        # the observer coasted, so the residual says nothing about the loop; only theta's
        # bound counts, and the window counts neither as bad nor as good
        reg.sv_skip -= 1
        reg.sv_over = reg.sv_grow = 0
        bad = diverging = False
    elif reg.sv_probe > 0 and reg.sv_ref == zero and reg.sv_timer + 1 >= reg.sv_avg_windows:
        # on probation with no reference yet (after a reset): once the running average spans
        # its windows, it is the reference the next ones are held to
        reg.sv_ref = reg.sv_avg
    # theta far beyond any theta* of the design's tones (NaN too): the adaptation is running away
    bad = bad or reg.sv_flag != 0
    reg.sv_flag = 0
    reg.sv_rail = 0
    reg.sv_pending = (SV_DIVERGING if diverging else SV_BAD if bad else SV_NEUTRAL if neutral else SV_GOOD)


def supervisor_stage(reg, window):
    """Which of the supervisor's stages this valid sample runs (after its sums): 'end' at the
    window's last, then 'counts', 'verdict' and 'step' at the next window's first three, or
    None."""
    n, p = reg.sv_n, reg.sv_pending
    if n == window:
        return "end"
    if n == 1 and p >= SV_TESTS_DUE:
        return "counts"
    if n == 2 and p == SV_VERDICT_DUE:
        return "verdict"
    if n == 3 and p:
        return "step"
    return None


def supervisor_rail_window(reg, zero):
    """A window's worth of measurements beyond the limit: a bad window, and the next starts
    (float and q31 alike; ``zero`` is 0 in the working type). sv_skip, set by the caller,
    makes the next window neutral, as after any rejected measurement; a verdict not yet acted
    on is overridden: bad wins."""
    reg.sv_rail = reg.sv_n = reg.sv_flag = reg.sv_over = reg.sv_grow = 0
    reg.sv_sy = reg.sv_s0 = zero
    reg.sv_pending = SV_BAD


#: after a re-arm from the fallback, the probation lasts this many dwells of good windows
SV_PROBATION_DWELLS = 4


def supervisor_step(reg, zero):
    """The supervisor's step on the last window's verdict (docs/robustness.md), for the float
    and the q31 references alike: the control flow is the same, and only theta's rollback,
    zeroing and restart (``reg._theta_rollback()``, ``reg._theta_zero()``,
    ``reg._theta_restart()``) depend on the working type; ``zero`` is 0 in it."""
    verdict, reg.sv_pending = reg.sv_pending, SV_NONE
    if verdict == SV_BAD or verdict == SV_DIVERGING:
        reg.sv_timer = 0
        if reg.sv_level < SV_FALLBACK:
            reg.n_supervisor = (reg.n_supervisor + 1) & 0xFFFFFFFF
            # a growing residual is a loop going unstable, and on probation the loop did worse
            # than the reference it was measured against: neither waits for hold and rollback
            if verdict == SV_DIVERGING or reg.sv_probe > 0:
                reg.sv_level = SV_FALLBACK
            else:
                reg.sv_level += 1
            reg.sv_probe = 0
            if reg.sv_level == SV_HOLD:
                reg.status |= STATUS_SV_HOLD
            elif reg.sv_level == SV_ROLLBACK:
                reg._theta_rollback()
                reg.status |= STATUS_SV_ROLLBACK
            else:
                reg._theta_zero()
                # the running average starts again with the fallback's first window: at the
                # re-arm it is the central loop alone's, not the windows that called for it
                reg.sv_avg = zero
                reg.status |= STATUS_SV_FALLBACK
        return
    if verdict == SV_NEUTRAL:
        return
    reg.sv_timer += 1
    if reg.sv_level == SV_ARMED:
        # a theta becomes the good one after a whole good window of its own: the candidate
        # becomes the good one, this window's theta the candidate
        reg.sv_slot = (reg.sv_slot + 1) % 3
        if reg.sv_timer >= 4 * reg.sv_dwell:
            reg.sv_dwell = reg.sv_dwell_base
        if reg.sv_probe > 0:
            reg.sv_probe -= 1
    elif reg.sv_timer >= reg.sv_dwell:
        if reg.sv_level == SV_FALLBACK:
            # theta restarts from theta0 and P keeps what the adaptation learnt: a restart from
            # P(0) fits single samples, and on a plant the model misses those first steps are
            # what carries the loop away again
            reg._theta_restart()
            # each fallback in a row waits twice as long before the next try
            reg.sv_dwell = min(2 * reg.sv_dwell, reg.sv_dwell_max)
            # the running average is the central loop alone's, measured: the re-armed loop is
            # held to it for its probation
            reg.sv_ref = reg.sv_avg
            reg.sv_probe = SV_PROBATION_DWELLS * reg.sv_dwell
        reg.sv_level = SV_ARMED
        reg.sv_timer = 0


class LinearPart:
    """x(k+1) = A x(k) + sum_i b_i s_i, in the modal or dense realization."""

    def __init__(self, c, t):
        self.kind = c["kind"]
        if self.kind == "modal":
            self.re = np.asarray(c["pair_re"], t)
            self.im = np.asarray(c["pair_im"], t)
            self.real = np.asarray(c["real"], t)
            self.dense = np.asarray(c["dense"], t).reshape(len(c["dense"]), -1) if len(c["dense"]) else np.zeros((0, 0), t)
            self.np2 = 2 * self.re.shape[0]
            self.nr = self.real.shape[0]
            # diag: s of each pair twice, then the real poles; off: +w, -w of each pair,
            # applied to the partner coordinate (x_odd for an even row and vice versa).
            self.diag = np.concatenate([np.repeat(self.re, 2), self.real])
            self.off = np.empty(self.np2, t)
            self.off[0::2] = self.im
            self.off[1::2] = -self.im
            self.partner = np.arange(self.np2) ^ 1
        else:
            self.A = np.asarray(c["A"], t)

    def advance(self, x, inputs):
        if self.kind == "modal":
            # pair rows: s*x_e + w*x_o and s*x_o + (-w)*x_e (= s*x_o - w*x_e, bit for bit)
            k = self.np2 + self.nr
            new = np.empty_like(x)
            new[:k] = self.diag * x[:k]
            new[:self.np2] += self.off * x[self.partner]
            if self.dense.shape[0]:
                new[k:] = _rows_dot(self.dense, x[k:])
        else:
            new = _rows_dot(self.A, x)
        for b, s in inputs:
            new = new + b * s
        return new


class Bank:
    """The basis bank beta: output(r) gives psi(k); advance() moves the state on."""

    def __init__(self, c, t):
        self.kind = c["kind"]
        self.n_q = int(c["n_q"])
        self.t = t
        if self.kind == "laguerre":
            self.a = t(c["pole"])
            self.g = t(c["gain"])
            self.c = t(c["allpass_gain"])
            self.p_prev = t(0.0)
            self.s = np.zeros(self.n_q - 1, t)
            self.p = t(0.0)
        elif self.kind == "kautz":
            nk = self.n_q // 2
            sec = lambda v: np.broadcast_to(np.asarray(v, t), (nk,)).copy()  # noqa: E731
            self.b = sec(c["kautz_b"])
            self.c = sec(c["kautz_c"])
            self.a1 = sec(c["kautz_a1"])      # b (c - 1)
            self.mc = -sec(c["kautz_c"])
            self.g0 = sec(c["kautz_g0"])      # sqrt(1 - c^2)
            self.g1 = sec(c["kautz_g1"])      # sqrt((1 - c^2)(1 - b^2))
            self.w1 = np.zeros(self.n_q // 2, t)
            self.w2 = np.zeros(self.n_q // 2, t)
            self.w = np.zeros(self.n_q // 2, t)    # the newest section values, until the advance
        else:
            self.spacing = int(c["spacing"])
            self.buf = np.zeros((self.n_q - 1) * self.spacing, t)
            self.r = t(0.0)
        self.psi = np.zeros(self.n_q, t)

    def output(self, r):
        psi = self.psi
        if self.kind == "laguerre":
            self.p = self.a * self.p_prev + r
            psi[0] = self.g * self.p
            for q in range(self.n_q - 1):
                psi[q + 1] = self.s[q] - self.a * psi[q]
        elif self.kind == "kautz":
            # section k: w = s - a1 w1 + c w2 (the pole pair), psi_2k = g0 (w - b w1),
            # psi_2k+1 = g1 w1, and the all-pass output -c w + a1 w1 + w2 feeds section k + 1
            s = r
            for k in range(self.n_q // 2):
                w1, w2 = self.w1[k], self.w2[k]
                aw = self.a1[k] * w1
                w = (s - aw) + self.c[k] * w2
                self.w[k] = w
                psi[2 * k] = self.g0[k] * (w - self.b[k] * w1)
                psi[2 * k + 1] = self.g1[k] * w1
                s = (self.mc[k] * w + aw) + w2
        else:
            self.r = r
            psi[0] = r
            for q in range(1, self.n_q):
                psi[q] = self.buf[q * self.spacing - 1]
        return psi

    def advance(self):
        if self.kind == "laguerre":
            self.p_prev = self.p
            self.s = self.a * self.s + self.c * self.psi[: self.n_q - 1]
        elif self.kind == "kautz":
            self.w2 = self.w1.copy()
            self.w1 = self.w.copy()
        elif self.buf.shape[0]:
            self.buf[1:] = self.buf[:-1].copy()
            self.buf[0] = self.r

    def state(self):
        if self.kind == "laguerre":
            return np.concatenate([[self.p_prev], self.s]).astype(self.t)
        if self.kind == "kautz":
            return np.concatenate([np.stack([self.w1, self.w2], axis=1).ravel(), self.w]).astype(self.t)
        return self.buf.copy()


class Regulator:
    """The regulator in the working type ``precision``: coefficients rounded to it once."""

    def __init__(self, coeffs, precision="float32"):
        t = DTYPES[precision]
        self.t = t
        self.precision = precision
        c = coeffs
        arr = lambda k: np.asarray(c[k], dtype=np.float64).astype(t)  # noqa: E731
        self.obs = LinearPart(c["observer"], t)
        self.obs_B, self.obs_L = arr("obs_B"), arr("obs_L")
        self.obs_C, self.obs_F = arr("obs_C"), arr("obs_F")
        self.t12 = LinearPart(c["t12"], t)
        self.t12_B, self.t12_C = arr("t12_B"), arr("t12_C")
        self.fz = LinearPart(c["fz"], t)
        self.fz_B, self.fz_C = arr("fz_B"), arr("fz_C")
        self.bank_c = c["basis"]
        self.inv_lambda = t(c["inv_lambda"])
        self.p0 = t(c["p0"])
        self.d_max = t(c["d_max"])
        self.u_max = t(c["u_max"])
        self.y_max = t(c["y_max"])
        self.theta_max = t(c["theta_max"])
        self.holdoff = int(c.get("holdoff", 0))
        self.reg_period = int(c.get("reg_period", 0))
        self.reg_rows = np.asarray(c.get("reg_rows", np.zeros((0, 0))), t)
        self.reg_targets = np.asarray(c.get("reg_targets", np.zeros(0)), t)
        self.theta0 = arr("theta0")
        vf = c.get("vf")
        self.vf = vf is not None
        if self.vf:
            self.vf_a, self.vf_g = t(vf["a"]), t(vf["g"])
            self.inv_lambda_min, self.vf_s0 = t(vf["inv_lambda_min"]), t(vf["s0"])
        else:
            self.vf_s0 = t(0.0)
        self.n_q = int(c["basis"]["n_q"])
        sv = c.get("supervisor")
        self.sv = sv is not None
        if self.sv:
            self.sv_window = int(sv["window"])
            self.sv_kappa, self.sv_floor = t(sv["kappa"]), t(sv["floor"])
            self.sv_growth = t(sv["growth"])
            self.sv_theta = t(sv["theta_watch"])
            self.sv_grow_windows = int(sv["growth_windows"])
            self.sv_ratio_windows = int(sv["ratio_windows"])
            self.sv_dwell_base = int(sv["dwell_windows"])
            self.sv_dwell_max = int(sv["dwell_max_windows"])
            self.sv_a = t(sv["avg"])
            self.sv_avg_windows = int(sv["avg_windows"])
        self.adapt = True
        self.reset_state()

    def reset_state(self):
        t = self.t
        self.xh = np.zeros(self.obs_C.shape[0], t)
        self.xv = np.zeros(self.t12_C.shape[0], t)
        self.xc = np.zeros(self.t12_C.shape[0], t)
        self.xf = np.zeros(self.fz_C.shape[0], t)
        self.bank_r = Bank(self.bank_c, t)
        self.bank_v = Bank(self.bank_c, t)
        self.reset_adaptation()
        self.eps = t(0.0)
        # the last values of these intermediates, read by the range analysis
        self.fx = self.v = self.c = self.et = t(0.0)
        self.vf_s = self.vf_s0
        self.status = 0
        self.n_invalid = 0
        self.n_saturated = 0
        self.n_resets = 0
        self.hold = 0
        self.sv_sy = self.sv_s0 = self.sv_prev = t(0.0)
        # three snapshots of theta in rotation: the good one (sv_slot), the candidate (the
        # next), and the one each window's end writes (the third); a rotation, not copies
        self.theta_snap = np.zeros((3, self.n_q), t)
        self.sv_slot = 0
        self.sv_flag = 0
        self.sv_over = 0
        self.sv_skip = 0
        self.sv_pending = SV_NONE
        self.sv_rail = 0
        self.sv_level = self.sv_n = self.sv_grow = self.sv_timer = 0
        self.sv_dwell = self.sv_dwell_base if self.sv else 0
        # a probation of one dwell from the start, against the running average once it spans
        # its windows (sv_ref 0: not measured yet)
        self.sv_avg = self.sv_ref = t(0.0)
        self.sv_probe = self.sv_dwell
        self.n_supervisor = 0
        self._prepare()

    def reset_adaptation(self):
        t, n = self.t, self.n_q
        self.theta = self.theta0.copy()
        self.phase = 0
        # U and D live as lists of scalars of type t: the U-D update is scalar code.
        self.U = [[t(1.0) if i == j else t(0.0) for j in range(n)] for i in range(n)]
        self.D = [self.p0] * n

    def output(self):
        return self.u

    def clear_status(self, bits):
        """NAME_clear_status(): the given bits only."""
        self.status &= ~int(bits) & 0xFFFFFFFF

    def _sat(self, u):
        if u > self.u_max:
            return self.u_max
        if u < -self.u_max:
            return -self.u_max
        return u

    def _prepare(self):
        self.r = seq_dot(self.fz_C, self.xf)
        psi = self.bank_r.output(self.r)
        self.yq = seq_dot(self.theta, psi)
        fx = seq_dot(self.obs_F, self.xh)
        self.fx = fx
        u_raw = fx + self.yq
        if u_raw > self.u_max or u_raw < -self.u_max:
            self.status |= STATUS_SATURATED
            self.n_saturated = (self.n_saturated + 1) & 0xFFFFFFFF
            self.u = self._sat(u_raw)
            # the Q part actually applied: the T12 filter of y_Q must see what the plant gets
            self.yq = self.u - fx
            # and the next update does not adapt: a clipped command means a disturbance beyond
            # the actuator, which theta must not chase
            self.hold = max(self.hold, 1)
        else:
            self.u = u_raw

    def _supervisor_stage(self):
        """The supervisor's stage of this sample (supervisor_stage; docs/robustness.md,
        "Supervisor")."""
        stage = supervisor_stage(self, self.sv_window)
        if stage == "end":
            # the residual above the central loop's, for ratio_windows windows in a row: one
            # window is what an abrupt end of the disturbance costs while Q's output dies away;
            # or grown
            sy = self.sv_sy
            over = sy > self.sv_kappa * self.sv_s0 + self.sv_floor
            grew = sy > self.sv_growth * self.sv_prev and sy > self.sv_floor
            supervisor_window_end(self, over, grew, self.t(0.0))
        elif stage == "counts":
            sy = self.sv_prev
            if self.sv_skip == 0:
                # the running average of the windows' power: tones that beat, or are slower
                # than a window, make single windows swing by several dB
                self.sv_avg = sy if self.sv_avg == 0 else self.sv_avg + self.sv_a * (sy - self.sv_avg)
            # on probation: the average more than growth_db above the reference measured for it
            supervisor_counts(self, self.sv_probe > 0 and self.sv_ref > 0 and self.sv_avg > self.sv_growth * self.sv_ref
                              and sy > self.sv_floor)
        elif stage == "verdict":
            supervisor_verdict(self, self.t(0.0))
        elif stage == "step":
            supervisor_step(self, self.t(0.0))

    def _rail_window(self):
        supervisor_rail_window(self, self.t(0.0))

    def _theta_rollback(self):
        self.theta = self.theta_snap[self.sv_slot].copy()

    def _theta_zero(self):
        self.theta = np.zeros(self.n_q, self.t)

    def _theta_restart(self):
        self.theta = self.theta0.copy()

    def update(self, y):
        y = self.t(y)
        # 0. a non-finite or out-of-range measurement: the observer coasts on the command it
        #    applied (a time update without a measurement), the command is 0, the adaptation
        #    and the Youla filters stop, and the adaptation stays paused for `holdoff` valid
        #    samples after the last bad one, while the observer re-converges
        if not np.isfinite(y) or y > self.y_max or y < -self.y_max:
            self.status |= STATUS_INVALID_INPUT
            if self.sv:
                self.sv_skip = 2
                # a finite measurement beyond the limit may be the loop at the rail, which a
                # neutral window would never see: as many of them as a window holds, before a
                # window of valid samples completes, make a bad window and start the next one
                if np.isfinite(y):
                    self.sv_rail += 1
                    if self.sv_rail >= self.sv_window:
                        self._rail_window()
            self.n_invalid = (self.n_invalid + 1) & 0xFFFFFFFF
            self.hold = self.holdoff
            self.xh = self.obs.advance(self.xh, [(self.obs_B, self.u), (self.obs_L, self.t(0.0))])
            self.u = self.t(0.0)
            return
        if self.vf:
            self.vf_s = self.vf_s + self.vf_a * (y * y - self.vf_s)
        # 1. innovation
        eps = y - seq_dot(self.obs_C, self.xh)
        self.eps = eps
        # 2. adaptation
        v = seq_dot(self.t12_C, self.xv)
        c = seq_dot(self.t12_C, self.xc)
        phi = -self.bank_v.output(v)
        self.v, self.c = v, c
        if self.sv:
            # the supervisor's window sums: the residual, and y - c, the residual the model says
            # the central loop alone would give (c = T12 y_Q)
            ec = y - c
            self.sv_sy = self.sv_sy + y * y
            self.sv_s0 = self.sv_s0 + ec * ec
            self.sv_n += 1
        if self.hold > 0:
            self.hold -= 1
        elif self.adapt and self.sv_level == SV_ARMED:
            reg = self.reg_period and self.phase % self.reg_period == self.reg_period - 1
            if reg:
                # this update takes a fictitious measurement of the design-time noise prior
                # instead of the data (docs/design.md, "Regularization")
                i = self.phase // self.reg_period
                phi = self.reg_rows[i]
                e0 = self.reg_targets[i]
            else:
                e0 = y - c
            if self.reg_period:
                self.phase = self.phase + 1 if self.phase + 1 < self.reg_period * self.n_q else 0
            et = e0 - seq_dot(self.theta, phi)
            self.et = et
            inv_lambda = self.inv_lambda
            if self.vf:
                # variable forgetting: the residual's short-term power (vf_s, updated on every
                # valid measurement) against the design noise level shortens the memory after a
                # change (docs/design.md, "Variable forgetting")
                inv_lambda = self.t(1.0) + self.vf_s * self.vf_g
                if inv_lambda < self.inv_lambda:
                    inv_lambda = self.inv_lambda
                if inv_lambda > self.inv_lambda_min:
                    inv_lambda = self.inv_lambda_min
            K = bierman_update(self.U, self.D, list(phi), inv_lambda, self.d_max)
            self.theta = self.theta + np.array(K, self.t) * et
            # theta beyond its design-time bound (or NaN): restart the adaptation
            if not np.all((self.theta >= -self.theta_max) & (self.theta <= self.theta_max)):
                self.reset_adaptation()
                self.status |= STATUS_THETA_RESET
                self.n_resets = (self.n_resets + 1) & 0xFFFFFFFF
        if self.sv:
            # theta's bound and its snapshot, one element a sample over the n_q samples before
            # the window's last: the window's end, which judges it, then does none of this
            i = self.sv_n - (self.sv_window - self.n_q)
            if 0 <= i < self.n_q:
                self.theta_snap[(self.sv_slot + 2) % 3, i] = self.theta[i]
                if not (-self.sv_theta <= self.theta[i] <= self.sv_theta):
                    self.sv_flag = 1
            self._supervisor_stage()
        # 3. advance the states
        self.xf = self.fz.advance(self.xf, [(self.fz_B, eps)])
        self.bank_r.advance()
        self.bank_v.advance()
        self.xv = self.t12.advance(self.xv, [(self.t12_B, self.r)])
        self.xc = self.t12.advance(self.xc, [(self.t12_B, self.yq)])
        self.xh = self.obs.advance(self.xh, [(self.obs_B, self.u), (self.obs_L, eps)])
        # 4. the next command
        self._prepare()

    def state(self):
        """Every state, for bit comparisons: a dict of arrays of the working type."""
        t = self.t
        return {
            "u": np.array([self.u], t), "theta": self.theta.copy(), "D": np.array(self.D, t),
            "U": np.array([self.U[i][j] for j in range(self.n_q) for i in range(j)], t),
            "xh": self.xh.copy(),
            "xv": self.xv.copy(), "xc": self.xc.copy(), "xf": self.xf.copy(),
            "bank_r": self.bank_r.state(), "bank_v": self.bank_v.state(),
            "psi": self.bank_r.psi.copy(),
            "p_r": np.array([self.bank_r.p if self.bank_r.kind == "laguerre" else 0.0], t), "r": np.array([self.r], t), "yq": np.array([self.yq], t),
            "vf_s": np.array([self.vf_s], t),
            "sv_sums": np.array([self.sv_sy, self.sv_s0, self.sv_prev, self.sv_avg, self.sv_ref], t),
            "theta_snap": self.theta_snap.ravel().copy(),
            "status": self.status_fields(),
        }

    def status_fields(self):
        """The integer fields, in the order verify.STATUS_FIELDS names them."""
        return np.array([self.status, self.n_invalid, self.n_saturated, self.n_resets, self.hold,
                         self.phase, self.sv_level, self.sv_n, self.sv_grow,
                         self.sv_timer, self.sv_dwell, self.n_supervisor, self.sv_slot, self.sv_flag, self.sv_over,
                         self.sv_skip, self.sv_pending, self.sv_rail, self.sv_probe], np.uint32)
