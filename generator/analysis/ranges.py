"""Signal ranges of the regulator's step: analytic bounds and simulated ranges, and the 32-bit
fixed-point format each signal needs (docs/ranges.md).

Analytic bounds. Every linear part of the step is driven by inputs with known bounds: the
measurement |y| <= the measurement limit (a larger one is rejected), the command |u| <= the
command limit (saturation). With theta frozen or not, the observer is the stable system
x^+ = (A~ - Lp C~) x^ + B~ u + Lp y, so |x^_j| <= ||h_j,y||_1 |y|max + ||h_j,u||_1 |u|max, h the
impulse responses (the l1 norm of a stable system's impulse response is its gain from
bounded input to bounded output, and is reached by an input of the right signs). The
innovation and the central command are outputs of the same system. F(z), the basis bank and
the T12 filters follow in cascade, each driven by a signal bounded before it: a cascade of
l1 bounds is a bound (conservative: the worst input of one stage need not be the worst
output of the one before). Q's output is bounded by the saturation, |y_Q| <= |u|max + |F x^|max,
since the command is clipped and y_Q then set to u - F x^. theta is bounded by the safety
bound (beyond it the adaptation restarts), D by its bound d_max, the variable forgetting's
power by the largest y^2 (it is a running mean of it), the supervisor's window sums by the
window's length times the largest term. The U factor's entries have no bound here: their
range is simulated only.

Simulated ranges: the float64 reference over the design's scenarios, the fault scenarios and
random measurement sequences at the measurement limit.
"""
import math

import numpy as np

from ..design.assembly import coefficients, linear_matrix
from ..codegen.reference import Regulator
from . import simulate as sim

#: the simulated range is multiplied by this (12 dB) where no analytic bound exists, or where
#: the analytic bound is so loose that a format taken from it loses more than HEADROOM's worth
#: of resolution; the signal may then saturate, and a fixed-point step must count it
HEADROOM = 4.0
WORD_BITS = 32
L1_TOL = 1e-12
L1_MAX_STEPS = 400_000


def l1_rows(A, B, tol=L1_TOL, max_steps=L1_MAX_STEPS):
    """sum_k |A^k B| (n x m), the l1 norms of the impulse responses from each input (the
    columns of B) to each state, summed until the remaining tail is below tol of the sum (the
    spectral radius bounds the tail geometrically)."""
    A = np.asarray(A, float)
    X = np.array(B, float).reshape(A.shape[0], -1)
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if rho >= 1.0:
        raise ValueError("l1_rows: the system is not stable")
    acc = np.abs(X)
    for k in range(max_steps):
        X = A @ X
        a = np.abs(X)
        acc += a
        if k % 64 == 63:
            # the tail from here is at most about |X| rho / (1 - rho) (for a normal A)
            if np.max(a) * rho / (1 - rho) <= tol * max(np.max(acc), 1e-300):
                break
    return acc


def l1_rows_impulse(A, B, C, tol=L1_TOL, max_steps=L1_MAX_STEPS):
    """sum_k |C A^k B| per input: the l1 norm of the output's impulse response (strictly proper)."""
    A = np.asarray(A, float)
    X = np.array(B, float).reshape(A.shape[0], -1)
    c = np.asarray(C, float)
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    acc = np.abs(c @ X)
    for k in range(max_steps):
        X = A @ X
        a = np.abs(c @ X)
        acc = acc + a
        if k % 64 == 63 and np.max(np.abs(X)) * np.max(np.abs(c)) * c.size * rho / (1 - rho) <= tol * max(np.max(acc), 1e-300):
            break
    return acc


def _bank_l1(coeffs, n=None):
    """The basis bank's state and outputs per unit-impulse input, summed in absolute value (the
    reference's own Bank in float64, so its states are the C's)."""
    from ..codegen.reference import Bank
    b = Bank(coeffs["basis"], np.float64)
    psi_acc = np.zeros(b.n_q)
    st_acc = np.zeros(len(b.state()))
    steps = n or 200_000
    for k in range(steps):
        psi = b.output(1.0 if k == 0 else 0.0)
        b.advance()
        psi_acc += np.abs(psi)
        s = np.abs(b.state())
        st_acc += s
        if k > 64 and k % 64 == 0 and max(np.max(np.abs(psi)), np.max(s, initial=0.0)) < 1e-14 * max(np.max(psi_acc), 1e-300):
            break
    return psi_acc, st_acc


def analytic(coeffs):
    """{signal: bound}: each signal's (or state array's largest element's) analytic bound."""
    ymax, umax = float(coeffs["y_max"]), float(coeffs["u_max"])
    obs = coeffs["observer"]
    Ao = linear_matrix(obs) - np.outer(coeffs["obs_L"], coeffs["obs_C"])
    Bo = np.column_stack([coeffs["obs_L"], coeffs["obs_B"]])    # inputs y, u
    xh = l1_rows(Ao, Bo) @ np.array([ymax, umax])
    # eps = y - C~ x^: impulse response delta - C~ Ao^(k-1) Lp from y, -C~ Ao^(k-1) B~ from u
    ce = l1_rows_impulse(Ao, Bo, coeffs["obs_C"])
    eps = (1.0 + ce[0]) * ymax + ce[1] * umax
    cf = l1_rows_impulse(Ao, Bo, coeffs["obs_F"])
    fx = cf[0] * ymax + cf[1] * umax
    Af = linear_matrix(coeffs["fz"])
    xf = l1_rows(Af, coeffs["fz_B"])[:, 0] * eps
    r = float(l1_rows_impulse(Af, coeffs["fz_B"], coeffs["fz_C"])[0]) * eps
    psi_l1, bank_l1 = _bank_l1(coeffs)
    yq = umax + fx
    At = linear_matrix(coeffs["t12"])
    t_x = l1_rows(At, coeffs["t12_B"])[:, 0]
    t_y = float(l1_rows_impulse(At, coeffs["t12_B"], coeffs["t12_C"])[0])
    v = t_y * r
    out = {
        "y": ymax, "u": umax, "eps": eps, "F x^ (the central command)": fx, "xh": float(np.max(xh)),
        "xf": float(np.max(xf)), "r": r, "bank_r": float(np.max(bank_l1, initial=0.0)) * r,
        "psi": float(np.max(psi_l1)) * r, "yq": yq, "xv": float(np.max(t_x)) * r, "v": v,
        "xc": float(np.max(t_x)) * yq, "c": t_y * yq,
        "bank_v": float(np.max(bank_l1, initial=0.0)) * v, "phi": float(np.max(psi_l1)) * v,
        "theta": float(coeffs["theta_max"]), "D": float(coeffs["d_max"]),
    }
    vf = coeffs.get("vf")
    if vf:
        # s <- s + a (y^2 - s) with 0 < a <= 1: a convex combination of s and y^2
        out["vf_s"] = max(float(vf["s0"]), ymax * ymax)
    sv = coeffs.get("supervisor")
    if sv:
        # a window's sums of y^2 and of (y - c)^2 over its valid samples
        w = int(sv["window"])
        out["sv_sy"] = w * ymax * ymax
        out["sv_s0"] = w * (ymax + out["c"]) ** 2
    return out


#: the signals whose ranges the simulation records, and how to read each from the reference
READ = {
    "y": None, "u": lambda g: g.u, "eps": lambda g: g.eps, "xh": lambda g: g.xh, "xf": lambda g: g.xf,
    "r": lambda g: g.r, "bank_r": lambda g: g.bank_r.state(), "psi": lambda g: g.bank_r.psi, "yq": lambda g: g.yq,
    "xv": lambda g: g.xv, "xc": lambda g: g.xc, "bank_v": lambda g: g.bank_v.state(),
    "phi": lambda g: g.bank_v.psi, "theta": lambda g: g.theta, "D": lambda g: g.D,
    "U": lambda g: np.concatenate([np.ravel(x) for x in g.U]) if len(g.U) else np.zeros(1),
    "vf_s": lambda g: g.vf_s, "sv_sy": lambda g: g.sv_sy, "sv_s0": lambda g: g.sv_s0,
}


class _Recorder:
    def __init__(self, ymax):
        self.m = {k: 0.0 for k in READ}
        self.ymax = ymax

    def __call__(self, k, y, reg):
        if np.isfinite(y) and abs(y) <= self.ymax:
            self.m["y"] = max(self.m["y"], abs(float(y)))
        for k2, f in READ.items():
            if f is None:
                continue
            v = np.abs(np.asarray(f(reg), float))
            if v.size:
                mx = float(np.max(v))
                if np.isfinite(mx):
                    self.m[k2] = max(self.m[k2], mx)


def simulated(design, scenarios, seconds=None, random_runs=2, random_samples=4000, seed=0):
    """{signal: largest |value|} over the scenarios (float64 reference) and random sequences."""
    import warnings
    coeffs = coefficients(design)
    rec = _Recorder(float(coeffs["y_max"]))
    with warnings.catch_warnings():
        # the runs' own metrics (not used here) on short segments warn about empty windows
        warnings.simplefilter("ignore", RuntimeWarning)
        _simulate_into(rec, design, coeffs, scenarios, seconds, random_runs, random_samples, seed)
    return rec.m


def _simulate_into(rec, design, coeffs, scenarios, seconds, random_runs, random_samples, seed):
    for name in scenarios:
        sc = sim.scenario(design, name)
        if seconds:
            # a fault scenario keeps its fault and a second after it
            sc = sim.shortened(sc, max([seconds] + [f.end_s + 1.0 for f in sc.faults]))
        reg = Regulator(coeffs, "float64")
        if sc.faults:
            sim.fault_run(design, sc, "float64", regulator=reg, on_sample=rec)
        else:
            sim.run(design, sc, "float64", regulator=reg, on_sample=rec)
    rng = np.random.default_rng(seed)
    ymax = float(coeffs["y_max"])
    for _ in range(random_runs):
        reg = Regulator(coeffs, "float64")
        # full-scale: uniform within the limit, and runs of one sign that load the filters
        ys = ymax * np.where(rng.random(random_samples) < 0.5, rng.uniform(-1, 1, random_samples),
                             np.sign(np.sin(2 * np.pi * rng.uniform(20, 200) * np.arange(random_samples) / design.plant.fs)))
        for k, y in enumerate(ys):
            reg.update(y)
            rec(k, y, reg)


def fixed_format(bound):
    """The Qm.n format of a signed 32-bit word that holds +/- bound: m integer bits (sign not
    counted), n = 31 - m fractional bits; m may be negative (a small signal, more resolution)."""
    if not bound > 0:
        return 0, WORD_BITS - 1
    m = max(-(WORD_BITS - 1), math.floor(math.log2(bound)) + 1)
    return m, WORD_BITS - 1 - m


def analyse(design, scenarios=None, seconds=None, random_runs=2, random_samples=4000):
    """Each signal's analytic bound, simulated range, the bound its format takes and that format."""
    coeffs = coefficients(design)
    an = analytic(coeffs)
    names = scenarios or (sim.scenario_names(design) + [n for n in sim.FAULTS if n.startswith("fault-")
                                                          and n not in ("fault-silence",)])
    simd = simulated(design, names, seconds, random_runs, random_samples)
    rows = []
    for k in READ:
        a = an.get(k)
        s = simd[k]
        if a is None:
            chosen, why = HEADROOM * s, f"simulated x {HEADROOM:g}"
        elif HEADROOM * s < a / HEADROOM:
            chosen, why = HEADROOM * s, f"simulated x {HEADROOM:g} (analytic: {a / max(s, 1e-300):.3g} x the simulated max)"
        else:
            chosen, why = a, "analytic"
        m, n = fixed_format(chosen)
        rows.append({"signal": k, "analytic": None if a is None else float(a), "simulated": float(s),
                     "bound": float(chosen), "from": why, "format": f"Q{m}.{n}", "integer_bits": int(m),
                     "fraction_bits": int(n), "saturation_possible": bool(a is None or chosen < a)})
    return {"design": design.name, "scenarios": names, "headroom": HEADROOM, "signals": rows,
            "analytic_extra": {k: float(v) for k, v in an.items() if k not in READ}}


def markdown(doc):
    out = ["| signal | analytic bound | simulated max | format's bound (from) | Q format | may saturate |",
           "|---|---|---|---|---|---|"]
    for r in doc["signals"]:
        a = "-" if r["analytic"] is None else f"{r['analytic']:.4g}"
        out.append(f"| {r['signal']} | {a} | {r['simulated']:.4g} | {r['bound']:.4g} ({r['from']}) | {r['format']} | "
                   f"{'yes' if r['saturation_possible'] else 'no'} |")
    return "\n".join(out)
