"""The q31 precision: 32-bit words, 64-bit products and accumulators, a binary point per signal
and per coefficient array (docs/fixed-point.md).

``plan(design)`` chooses every format at design time, from the range analysis
(analysis/ranges.py): each signal's bound is its analytic bound, or 4 x its largest value over
the design's scenarios and fault scenarios where the analytic bound is more than 16 x that.
Coefficient arrays take the most fraction bits their largest element allows, less guard bits:
a sum of T products of 32-bit words cannot overflow 64 bits when each coefficient word is
below 2^(31 - ceil(log2 T)). So every 64-bit sum is exact and its order free; the only
roundings are the right shifts that store a sum in a 32-bit word (round half up:
(a + 2^(s-1)) >> s), and every such store saturates symmetrically at +/-(2^31 - 1) and counts.

``QRegulator`` is the step in integer arithmetic (Python ints and numpy int64, exact), the
specification the emitted C matches bit for bit. Its interface is the float reference's: the
measurement in and the command out in the design's units, converted at the boundary
(round(y 2^F_y), saturated) exactly as a firmware converts its ADC codes.

Before the formats are chosen, each linear part's states are scaled (a diagonal similarity,
one factor per mode, so the modal pairs keep their form) so that every state has the same
analytic bound: one format per state array then loses no resolution on a small mode.
"""
import contextlib
import math

import numpy as np

from ..design.assembly import coefficients, linear_matrix
from ..errors import YkgenError
from .reference import (STATUS_INVALID_INPUT, STATUS_SATURATED, STATUS_THETA_RESET, SV_ARMED, SV_NONE,
                        supervisor_counts, supervisor_rail_window, supervisor_stage, supervisor_step,
                        supervisor_verdict, supervisor_window_end)

#: a word beyond the signal's format was clipped (sticky, like the others)
STATUS_Q_SATURATED = 0x40
WMAX = (1 << 31) - 1
#: the measurement word that says "no measurement" (a failed conversion; NaN in float)
Y_NONE = -(1 << 31)
HEADROOM = 4.0
#: the fraction bits of the reciprocal and the other ratios in (0, 1]
F_ONE = 30
#: Newton's reciprocal: x0 = 48/17 - 32/17 m on m in [0.5, 1), three iterations, in Q2.29
NEWTON_C1 = round(48 / 17 * 2 ** 29)
NEWTON_C2 = round(32 / 17 * 2 ** 29)
NEWTON_ITERATIONS = 3


def rnd(a, s):
    """a / 2^s rounded half up (s > 0), a itself (s = 0), a * 2^-s (s < 0): ints or int64 arrays."""
    if s > 0:
        return (a + (1 << (s - 1))) >> s
    if s < 0:
        return a * (1 << -s)
    return a


def guard(terms):
    return max(0, math.ceil(math.log2(terms))) if terms > 1 else 0


def qfmt(maxabs, g=0):
    """The most fraction bits F with round(maxabs 2^F) <= 2^(31-g) - 1."""
    lim = (1 << (31 - g)) - 1
    if not maxabs > 0:
        return 31 - g
    F = math.floor(math.log2(lim / maxabs))
    while math.floor(maxabs * 2.0 ** F + 0.5) > lim:
        F -= 1
    return F


def words(values, F, what):
    """The words of values in format F (round half up), refused when one does not fit."""
    v = np.atleast_1d(np.asarray(values, float)) * 2.0 ** F
    w = np.floor(v + 0.5)
    if w.size and np.max(np.abs(w)) > WMAX:
        raise YkgenError(f"q31: {what} does not fit in 32 bits with {F} fraction bits")
    return w.astype(np.int64)


def fmt_of(bound):
    """Fraction bits of the signed 32-bit format that holds +/- bound (ranges.fixed_format)."""
    if not bound > 0:
        return 31
    return 31 - max(-31, math.floor(math.log2(bound)) + 1)


# --- the state scaling ---------------------------------------------------------------------

def _groups(part, n):
    if part["kind"] == "dense":
        return [[i] for i in range(n)]
    npair, nr = int(part["n_pairs"]), int(part["n_real"])
    g = [[2 * i, 2 * i + 1] for i in range(npair)] + [[2 * npair + i] for i in range(nr)]
    return g + [[i] for i in range(2 * npair + nr, n)]


def _scale_part(part, bounds):
    """The scaling T (a vector) that brings every group's bound to the largest."""
    n = len(bounds)
    T = np.ones(n)
    top = float(np.max(bounds)) if n else 1.0
    for g in _groups(part, n):
        b = float(np.max(bounds[g]))
        if b > 0:
            T[g] = top / b
    return T


def _apply(part, T):
    p = dict(part)
    if part["kind"] == "dense":
        A = np.asarray(part["A"], float)
        p["A"] = (T[:, None] * A) / T[None, :]
    elif int(part["n_dense"]):
        nd = int(part["n_dense"])
        Td = T[len(T) - nd:]
        D = np.asarray(part["dense"], float).reshape(nd, nd)
        p["dense"] = (Td[:, None] * D) / Td[None, :]
    return p


def scaled(c):
    """The coefficient set with each linear part's states scaled to equal analytic bounds."""
    from ..analysis.ranges import l1_rows
    c = dict(c)
    ymax, umax = float(c["y_max"]), float(c["u_max"])
    Ao = linear_matrix(c["observer"]) - np.outer(c["obs_L"], c["obs_C"])
    b = l1_rows(Ao, np.column_stack([c["obs_L"], c["obs_B"]])) @ np.array([ymax, umax])
    T = _scale_part(c["observer"], b)
    c["observer"] = _apply(c["observer"], T)
    c["obs_B"], c["obs_L"] = T * np.asarray(c["obs_B"]), T * np.asarray(c["obs_L"])
    c["obs_C"], c["obs_F"] = np.asarray(c["obs_C"]) / T, np.asarray(c["obs_F"]) / T
    for part, B, C in (("t12", "t12_B", "t12_C"), ("fz", "fz_B", "fz_C")):
        b = l1_rows(linear_matrix(c[part]), c[B])[:, 0]
        T = _scale_part(c[part], b)
        c[part] = _apply(c[part], T)
        c[B], c[C] = T * np.asarray(c[B]), np.asarray(c[C]) / T
    return c


# --- the ranges ----------------------------------------------------------------------------

def _ud_probe(store):
    """A wrapper of the float64 U-D update that records the largest f, g (and k) and beta in
    ``store`` ([f, g, beta])."""
    from . import reference as ref
    real = ref.bierman_update

    def probe(U, D, phi, inv_lambda, d_max):
        return real(U, D, phi, inv_lambda, d_max, trace=store)
    return ref, real, probe


class _Maxima:
    """The largest |value| of every recorded signal, one vectorized update a sample."""


    def __init__(self, ymax):
        self.ymax, self.acc, self.sizes, self.y = ymax, None, None, 0.0

    def parts(self, g):
        n = g.n_q
        return (np.array([g.u, g.eps]), g.xh, g.xf, np.array([g.r]), g.bank_r.state(), g.bank_r.psi,
                np.array([g.yq]), g.xv, g.xc, g.bank_v.state(), g.bank_v.psi, g.theta,
                np.array([g.U[i][j] for j in range(n) for i in range(j)] or [0.0]), np.array(g.D, float),
                np.array([g.vf_s, g.sv_sy, g.fx, g.v, g.c, g.et]))

    def __call__(self, k, y, g):
        if np.isfinite(y) and abs(y) <= self.ymax:
            self.y = max(self.y, abs(float(y)))
        ps = self.parts(g)
        vec = np.abs(np.concatenate(ps).astype(float))
        vec[~np.isfinite(vec)] = 0.0
        if self.acc is None:
            self.sizes = [len(p) for p in ps]
            self.acc = vec
        else:
            np.maximum(self.acc, vec, out=self.acc)

    def result(self):
        out = {"y": self.y}
        if self.acc is None:
            return out
        chunks = np.split(self.acc, np.cumsum(self.sizes)[:-1])
        names = [["u", "eps"], ["xh"], ["xf"], ["r"], ["bank_r"], ["psi"], ["yq"], ["xv"], ["xc"], ["bank_v"],
                 ["phi"], ["theta"], ["U"], ["D"], ["vf_s", "sv_sy", "fx", "v", "c", "e"]]
        for ns, ch in zip(names, chunks):
            if len(ns) == 1:
                out[ns[0]] = float(np.max(ch, initial=0.0))
            else:
                out.update({n: float(v) for n, v in zip(ns, ch)})
        return out


def measured_ranges(design, cs, seconds=2.0, names=None):
    """{signal: largest |value|} of the float64 reference on the scaled coefficients over the
    design's scenarios and the fault scenarios (each shortened to ``seconds`` and a second
    after its fault)."""
    import warnings
    from ..analysis import simulate as sim
    from .reference import Regulator
    rec = _Maxima(float(cs["y_max"]))
    ud = [0.0, 0.0, 0.0]
    if names is None:
        names = sim.scenario_names(design) + [n for n in sim.FAULTS if n.startswith("fault-") and n != "fault-silence"]
    names = list(names)
    ref, real, probe = _ud_probe(ud)
    ref.bierman_update = probe
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for name in names:
                sc = sim.scenario(design, name)
                sc = sim.shortened(sc, max([seconds] + [f.end_s + 1.0 for f in sc.faults]))
                reg = Regulator(cs, "float64")
                if any(f.kind == "burst" for f in sc.faults):
                    # a burst's size comes from its fault-free twin's command (fault_run)
                    sim.fault_run(design, sc, "float64", regulator=reg, on_sample=rec,
                                  make_regulator=lambda: Regulator(cs, "float64"))
                else:
                    sim.run(design, sc, "float64", regulator=reg, on_sample=rec)
    finally:
        ref.bierman_update = real
    m = rec.result()
    m.update(f=ud[0], g=ud[1], beta=ud[2])
    return m, names


def _choose(analytic, simulated):
    """(bound, where it comes from): the rule of the module docstring."""
    s = simulated if simulated > 0 else 1e-6
    if analytic is None:
        return HEADROOM * s, "simulated"
    if HEADROOM * s < analytic / HEADROOM:
        return HEADROOM * s, "simulated"
    return analytic, "analytic"


# --- the plan ------------------------------------------------------------------------------

def _linear_words(part, Fx, inputs, what, FA=None):
    """Words of one linear part: A's parts in one format FA (at most ``FA`` when given), input
    vector b_i in FA + Fx - F_si, so every product of a row sums in format FA + Fx.
    inputs: [(values, F_s)]."""
    if part["kind"] == "dense":
        A = np.asarray(part["A"], float)
        terms = A.shape[0] + len(inputs)
        amax = float(np.max(np.abs(A))) if A.size else 0.0
    else:
        nd = int(part["n_dense"])
        terms = max(2, nd) + len(inputs)
        amax = max([float(np.max(np.abs(np.asarray(part[k], float)))) for k in ("pair_re", "pair_im", "real", "dense")
                    if np.asarray(part[k]).size] + [0.0])
    g = guard(terms)
    FA = min(qfmt(amax, g), 99 if FA is None else FA)
    for vals, Fs in inputs:
        FA = min(FA, qfmt(float(np.max(np.abs(vals))), g) - Fx + Fs)
    w = {"kind": part["kind"], "FA": FA}
    if part["kind"] == "dense":
        w["A"] = words(part["A"], FA, f"the {what}'s matrix").reshape(np.asarray(part["A"]).shape)
    else:
        for k in ("pair_re", "pair_im", "real"):
            w[k] = words(part[k], FA, f"the {what}'s poles") if np.asarray(part[k]).size else np.zeros(0, np.int64)
        nd = int(part["n_dense"])
        w["dense"] = (words(part["dense"], FA, f"the {what}'s dense block").reshape(nd, nd) if nd
                      else np.zeros((0, 0), np.int64))
        w["n_pairs"], w["n_real"], w["n_dense"] = int(part["n_pairs"]), int(part["n_real"]), nd
    w["b"] = [words(vals, FA + Fx - Fs, f"the {what}'s input vector") for vals, Fs in inputs]
    w["Fb"] = [FA + Fx - Fs for _, Fs in inputs]
    return w


def _dot_words(vals, n_extra, what, limit=None):
    vals = np.asarray(vals, float)
    g = guard(vals.size + n_extra)
    F = qfmt(float(np.max(np.abs(vals))) if vals.size else 0.0, g)
    if limit is not None:
        F = min(F, limit)
    return words(vals, F, what), F


_PLANS = {}


def plan_key(design):
    """The hash a plan is cached under: the float64 design and the design file's settings (its
    scenarios and simulation settings make the range runs), without the design's name (a
    renamed or prefixed design has the same plan)."""
    import hashlib
    import json
    from .emit import serialize
    doc = {k: v for k, v in serialize(design, "float64")[0].items() if k != "name"}
    cfg = {k: v for k, v in design.config.items() if k not in ("name", "precision")}
    text = json.dumps([doc, cfg, design.plant.name], sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def plan(design, division=None, seconds=2.0, scenarios=None):
    """The q31 plan of a design: formats, shifts and words (cached per design content and
    division: the range simulation behind it takes seconds). ``division``: the reciprocal of
    the U-D update, by Newton's iteration or one integer division (default: the design file's
    fixed_point.division). ``scenarios``: the runs the ranges come from (default: the design's
    scenarios and the fault scenarios)."""
    division = division or design.config.get("fixed_point", {}).get("division", "newton")
    h = plan_key(design)
    key = (h, division, seconds, None if scenarios is None else tuple(scenarios))
    if key not in _PLANS:
        if len(_PLANS) >= 8:
            _PLANS.pop(next(iter(_PLANS)))
        path = _cache_path(key)
        P = _load(path)
        if P is None:
            with _locked(path):
                P = _load(path)     # another process may have written it while this one waited
                if P is None:
                    P = _build_plan(design, division, seconds, scenarios)
                    _store(path, P)
        _PLANS[key] = P
    return _PLANS[key]


# The plan on disk, so that a second generate, verify or size of the same design skips the
# range runs: in the user's cache folder (XDG_CACHE_HOME), keyed by the design's float64
# hash, the options and the source of every module the plan depends on, as JSON (never
# pickle: nothing in the folder can run code).
_ARRAYS = ("obs_C", "obs_F", "t12_C", "fz_C", "theta0", "reg_rows", "reg_targets")
_PARTS = ("obs", "t12v", "t12c", "fz")


def _cache_path(key):
    import hashlib
    import os
    from pathlib import Path
    from .. import __version__
    here = Path(__file__).resolve().parent.parent
    src = b"".join((here / f).read_bytes() for f in ("codegen/fixed.py", "codegen/reference.py", "design/rls.py",
                                                      "analysis/ranges.py", "analysis/simulate.py"))
    text = repr(key).encode() + __version__.encode() + src
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ykgen-q31" / (hashlib.sha256(text).hexdigest()[:32] + ".json")


@contextlib.contextmanager
def _locked(path):
    """Hold an exclusive lock on the plan's lock file: processes that need one plan at the same
    time (parallel builds, a test run's workers) compute it once. Where the platform or the
    folder has no locks, nothing is held."""
    try:
        import fcntl
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = open(path.with_suffix(".lock"), "a")
    except (ImportError, OSError):
        yield
        return
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError:
            pass
        yield


def _store(path, P):
    import json
    import os
    import tempfile
    from .emit_q31 import _jsonable
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            json.dump(_jsonable(P), fh)
        os.replace(tmp, path)
    except OSError:
        pass    # a read-only or full cache folder: the plan is computed again next time


def _load(path):
    import json
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    try:
        for k in _ARRAYS:
            doc[k] = np.asarray(doc[k], np.int64)
        for k in _PARTS:
            w = doc[k]
            w["b"] = [np.asarray(b, np.int64) for b in w["b"]]
            if w["kind"] == "dense":
                w["A"] = np.asarray(w["A"], np.int64)
            else:
                for a in ("pair_re", "pair_im", "real"):
                    w[a] = np.asarray(w[a], np.int64)
                nd = int(w["n_dense"])
                w["dense"] = np.asarray(w["dense"], np.int64).reshape(nd, nd)
        return doc
    except (KeyError, TypeError, ValueError):
        return None


def _build_plan(design, division="newton", seconds=2.0, scenarios=None):
    from ..analysis import ranges as rg
    c0 = coefficients(design)
    cs = scaled(c0)
    an = rg.analytic(cs)
    an_fx = an.get("F x^ (the central command)")
    _early_check(cs)
    sim, scenarios = measured_ranges(design, cs, seconds, scenarios)
    nq = int(cs["basis"]["n_q"])
    kind = cs["basis"]["kind"]
    bound, origin = {}, {}

    def pick(name, a, s):
        bound[name], origin[name] = _choose(a, s)

    for k in ("eps", "xh", "xf", "r", "yq", "xv", "xc", "v", "c", "sv_sy"):
        pick(k, an.get(k), sim.get(k, 0.0))
    # theta's format holds its restart bound, so that the q31 regulator restarts where float does
    bound["theta"], origin["theta"] = float(cs["theta_max"]), "analytic"
    pick("fx", an_fx, sim["fx"])
    # one format for a bank's states and outputs (the Laguerre and Kautz sections' values and
    # outputs are of one size; the delay bank holds its input)
    if kind == "delay":
        bound["bank_r"], bound["bank_v"] = bound["r"], bound["v"]
        origin["bank_r"], origin["bank_v"] = origin["r"], origin["v"]
    else:
        pick("bank_r", max(an["bank_r"], an["psi"]), max(sim["bank_r"], sim["psi"]))
        pick("bank_v", max(an["bank_v"], an["phi"]), max(sim["bank_v"], sim["phi"]))
    reg_rows = np.asarray(cs["reg_rows"], float)
    if reg_rows.size:
        bound["bank_v"] = max(bound["bank_v"], 2.0 * float(np.max(np.abs(reg_rows))))
    for k in ("U", "f", "g", "beta", "e"):
        pick(k, None, sim.get(k, 0.0))
    if reg_rows.size:
        bound["e"] = max(bound["e"], 2.0 * float(np.max(np.abs(cs["reg_targets"]))))
    bound["beta"] = max(bound["beta"], 2.0)
    bound["y"], origin["y"] = float(cs["y_max"]), "analytic"
    bound["u"], origin["u"] = float(cs["u_max"]), "analytic"
    bound["D"], origin["D"] = max(float(cs["d_max"]), float(cs["p0"])), "analytic"
    sv = cs.get("supervisor")
    if sv:
        # the window's sums, of y^2 and of (y - c)^2: the analytic bound of the first (a
        # window of full-scale samples); the second takes the same format and saturates
        bound["sv_sy"] = int(sv["window"]) * float(cs["y_max"]) ** 2
        origin["sv_sy"] = "analytic"
    vf = cs.get("vf")
    if vf:
        # a running mean of y^2: the analytic bound
        bound["vf_s"], origin["vf_s"] = max(float(vf["s0"]), float(cs["y_max"]) ** 2), "analytic"
    F = {k: fmt_of(v) for k, v in bound.items()}
    # the fx and yq of one command share a format, the coarser (u_raw = fx + yq)
    F["fx"] = F["yq"] = min(F["fx"], F["yq"])
    F["psi"], F["phi"] = F["bank_r"], F["bank_v"]
    # state words that multiply state words in sums of nq terms carry the guard bits
    gq = guard(nq + 1)
    F["theta"] -= gq
    # and U's implicit unit diagonal (phi_j 2^F_U) is a term of the same sums
    F["U"] = min(F["U"] - gq, 30 - gq)
    F["k"] = F["g"]
    F["sv_s0"] = F["sv_sy"]
    # the supervisor's y - c: any valid measurement less c
    bound["ec"] = float(cs["y_max"]) + bound["c"]
    origin["ec"] = "y's limit + c's bound"
    F["ec"] = fmt_of(bound["ec"])
    F["vf_s"] = F.get("vf_s", 31)
    return _words(design, c0, cs, F, bound, origin, sim, scenarios, division)


def _words(design, c0, cs, F, bound, origin, sim, scenarios, division):
    nq = int(cs["basis"]["n_q"])
    P = {"F": F, "bound": bound, "origin": origin, "simulated": sim, "scenarios": scenarios,
         "division": division, "nq": nq, "basis": dict(cs["basis"])}
    parts = {
        "obs": (cs["observer"], F["xh"], [(cs["obs_B"], F["u"]), (cs["obs_L"], F["eps"])], "observer"),
        "t12v": (cs["t12"], F["xv"], [(cs["t12_B"], F["r"])], "T12 filter"),
        "t12c": (cs["t12"], F["xc"], [(cs["t12_B"], F["yq"])], "T12 filter"),
        "fz": (cs["fz"], F["xf"], [(cs["fz_B"], F["eps"])], "F(z)"),
    }
    # one format for every linear part's poles (the two T12 filters share their words): the
    # kernel's rounding shift is then one constant, which a 32-bit core shifts without a loop
    FA = min(_linear_words(*a)["FA"] for a in parts.values())
    for k, a in parts.items():
        P[k] = _linear_words(*a, FA=FA)
    P["FA"] = FA
    N = len(cs["obs_C"])
    # eps = y - C~ x^: the y term, shifted to the sum's format, must stay within the guard
    g = guard(N + 1)
    P["obs_C"], P["F_obsC"] = _dot_words(cs["obs_C"], 1, "the observer's output vector",
                                         limit=F["y"] + 31 - g - F["xh"])
    P["obs_F"], P["F_obsF"] = _dot_words(cs["obs_F"], 0, "the state feedback")
    P["t12_C"], P["F_t12C"] = _dot_words(cs["t12_C"], 0, "the T12 output vector")
    P["fz_C"], P["F_fzC"] = _dot_words(cs["fz_C"], 0, "F(z)'s output vector")
    b = cs["basis"]
    if b["kind"] == "kautz":
        consts = {"kb": b["kautz_b"], "kc": b["kautz_c"], "ka1": b["kautz_a1"],
                  "kmc": (-np.asarray(b["kautz_c"], float)).tolist(), "kg0": b["kautz_g0"], "kg1": b["kautz_g1"]}
    elif b["kind"] == "laguerre":
        consts = {"pole": b["pole"], "gain": b["gain"], "allpass": b["allpass_gain"]}
    else:
        consts = {}
    FK = min(qfmt(max([float(np.max(np.abs(v))) for v in consts.values()] + [0.0]), 2), 30)
    P["FK"] = FK
    # one word a constant, or a list of words where each Kautz section has its own pole pair
    P["bank_consts"] = {k: (int(words(v, FK, "a basis constant")[0]) if np.ndim(v) == 0
                            else [int(w) for w in words(np.asarray(v, float), FK, "a basis constant")])
                        for k, v in consts.items()}
    # coefficients quantized onto their own formats
    P["theta0"] = words(cs["theta0"], F["theta"], "theta0")
    P["reg_rows"] = words(np.asarray(cs["reg_rows"], float).ravel(), F["phi"], "the regularization rows") \
        if np.asarray(cs["reg_rows"]).size else np.zeros(0, np.int64)
    P["reg_targets"] = words(cs["reg_targets"], F["e"], "the regularization targets") \
        if np.asarray(cs["reg_targets"]).size else np.zeros(0, np.int64)
    one = lambda v, f, what: int(words(v, f, what)[0])  # noqa: E731
    P["UMAX_u"] = one(cs["u_max"], F["u"], "the command limit")
    P["UMAX_yq"] = one(cs["u_max"], F["yq"], "the command limit")
    P["YMAX"] = one(cs["y_max"], F["y"], "the measurement limit")
    # theta's words stay within the guard of the sums of nq products they enter: the restart
    # bound is the float design's, or the format's guarded reach where that is smaller
    th_lim = ((1 << (31 - guard(nq + 1))) - 1) * 2.0 ** -F["theta"]
    P["TMAX"] = one(min(cs["theta_max"], th_lim), F["theta"], "the theta bound")
    P["P0"] = one(cs["p0"], F["D"], "p0")
    P["DMAX"] = one(cs["d_max"], F["D"], "d_max")
    P["F_il"] = F_ONE
    P["IL"] = one(cs["inv_lambda"], F_ONE, "1/lambda")
    vf = cs.get("vf")
    P["vf"] = vf is not None
    if vf:
        P["IL_MIN"] = one(vf["inv_lambda_min"], F_ONE, "1/lambda_min")
        P["VF_A"] = one(vf["a"], F_ONE, "the variable forgetting's rate")
        P["F_vfg"] = qfmt(vf["g"])
        P["VF_G"] = one(vf["g"], P["F_vfg"], "the variable forgetting's gain")
        P["VF_S0"] = one(vf["s0"], F["vf_s"], "the variable forgetting's start")
        # the power's word from which 1/lambda is at its largest: at and beyond it the product
        # is not formed (it may not fit 64 bits), below it it stays small
        sh = F["vf_s"] + P["F_vfg"] - F_ONE
        lo, hi = 0, WMAX + 1
        while lo < hi:
            mid = (lo + hi) // 2
            if (1 << F_ONE) + rnd(mid * P["VF_G"], sh) > P["IL_MIN"]:
                hi = mid
            else:
                lo = mid + 1
        P["VF_SMAX"] = lo
    sv = cs.get("supervisor")
    P["sv"] = sv is not None
    if sv:
        P["F_kappa"] = qfmt(max(sv["kappa"], sv["growth"]))
        P["KAPPA"] = one(sv["kappa"], P["F_kappa"], "the supervisor's ratio")
        P["GROWTH"] = one(sv["growth"], P["F_kappa"], "the supervisor's growth")
        P["SV_AVG"] = one(sv["avg"], P["F_kappa"], "the supervisor's running-average weight")
        P["FLOOR"] = one(min(sv["floor"], WMAX / 2.0 ** F["sv_sy"]), F["sv_sy"], "the supervisor's floor")
        P["THETA_WATCH"] = one(min(sv["theta_watch"], th_lim), F["theta"], "the supervisor's theta bound")
        for k in ("window", "growth_windows", "ratio_windows", "dwell_windows", "dwell_max_windows", "avg_windows"):
            P["sv_" + k] = int(sv[k])
    # U's words stay within the guard of the sums they enter
    P["U_LIM"] = (1 << (31 - guard(nq + 1))) - 1
    # the format of the a-priori error's sum: theta.phi's, unless the measurement's or c's
    # term would then pass 2^59
    P["F_esum"] = min(F["theta"] + F["phi"], F["y"] + 28, F["c"] + 28, F["e"] + 28)
    P["holdoff"] = int(cs["holdoff"])
    P["reg_period"] = int(cs.get("reg_period", 0))
    P["SH"] = _shifts(P)
    _check(design, P, cs)
    return P


def _shifts(P):
    """Every rounding shift of the step, by name: the reference and the emitted C read these."""
    F, FK, kind = P["F"], P["FK"], P["basis"]["kind"]
    Pc = P["F_obsC"] + F["xh"]
    Pe = P["F_esum"]
    lag = FK if kind == "laguerre" else 0
    sh = {
        "R": P["F_fzC"] + F["xf"] - F["r"], "BANK_R": F["r"] - F["psi"] - lag,
        "BANK_V": F["v"] - F["phi"] - lag, "YQ": F["theta"] + F["psi"] - F["yq"],
        "FX": P["F_obsF"] + F["xh"] - F["fx"], "U": F["yq"] - F["u"],
        "EPS_Y": F["y"] - Pc, "EPS": Pc - F["eps"],
        "V": P["F_t12C"] + F["xv"] - F["v"], "C": P["F_t12C"] + F["xc"] - F["c"],
        "EC_Y": F["y"] - F["ec"], "EC_C": F["c"] - F["ec"], "SV_Y2": 2 * F["y"] - F["sv_sy"],
        "SV_EC2": 2 * F["ec"] - F["sv_s0"],
        "E0_T": F["e"] - Pe, "E0_Y": F["y"] - Pe, "E0_C": F["c"] - Pe,
        "TPHI": F["theta"] + F["phi"] - Pe, "ET": Pe - F["e"], "THETA": F["k"] + F["e"] - F["theta"],
        "VF_Y2": 2 * F["y"] - F["vf_s"],
    }
    if P["vf"]:
        sh["VF_G"] = F["vf_s"] + P["F_vfg"] - F_ONE
    return sh


def _early_check(cs):
    """The signals whose bounds are analytic alone, before the range runs: the measurement,
    the command, and the supervisor's window sums."""
    b = {"y": float(cs["y_max"]), "u": float(cs["u_max"])}
    sv = cs.get("supervisor")
    if sv:
        b["sv_sy"] = int(sv["window"]) * float(cs["y_max"]) ** 2
    _refuse_unreachable({k: fmt_of(v) for k, v in b.items()}, b)


def _refuse_unreachable(F, bound):
    for k, f in F.items():
        if f < 0:
            what = SIGNAL_NAMES.get(k, k)
            raise YkgenError(f"q31: the signal {k} ({what}) reaches {bound[k]:.4g}, beyond a 32-bit word's "
                             f"reach: it would need the format Q{31 - f}.{f}; lower the limits that bound it "
                             "(actuator.saturation, safety.measurement_limit) or use float32")


def _check(design, P, cs):
    """Refuse a plan that cannot hold the design: a format beyond the word's reach, a
    coefficient that rounds to zero, a pole that rounds onto or outside the unit circle."""
    _refuse_unreachable(P["F"], P["bound"])
    small = {"obs_C": P["obs_C"], "obs_F": P["obs_F"], "t12_C": P["t12_C"], "fz_C": P["fz_C"],
             "obs_B": P["obs"]["b"][0], "obs_L": P["obs"]["b"][1], "t12_B": P["t12v"]["b"][0],
             "fz_B": P["fz"]["b"][0]}
    for k, w in small.items():
        top = int(np.max(np.abs(w))) if np.asarray(w).size else 0
        if top < 256 and np.any(np.asarray(cs[k]) != 0):
            raise YkgenError(f"q31: the coefficients {k} underflow in their format (largest word {top}, fewer than "
                             "8 significant bits): the signals around them span more than a 32-bit word holds; "
                             "use float32")
    for part in ("obs", "t12v", "t12c", "fz"):
        w = P[part]
        A = _int_matrix(w) * 2.0 ** -w["FA"]
        rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
        if not rho < 1.0:
            raise YkgenError(f"q31: rounding moves a pole of the {part} to |z| = {rho:.9f}; use float32")


def _int_matrix(w):
    if w["kind"] == "dense":
        return np.asarray(w["A"], float)
    npair, nr, nd = w["n_pairs"], w["n_real"], w["n_dense"]
    n = 2 * npair + nr + nd
    A = np.zeros((n, n))
    for i in range(npair):
        s, o = float(w["pair_re"][i]), float(w["pair_im"][i])
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[s, o], [-o, s]]
    for i in range(nr):
        A[2 * npair + i, 2 * npair + i] = float(w["real"][i])
    if nd:
        A[n - nd:, n - nd:] = np.asarray(w["dense"], float)
    return A


# --- the integer reference -----------------------------------------------------------------

def recip_newton(b, Fb):
    """1/b in Q1.30 for a word b >= 2^Fb (b_real >= 1) in format Fb, by Newton's iteration."""
    n = 32 - int(b).bit_length()        # clz of the 32-bit word
    m = b << (n - 1)                    # in [2^30, 2^31): m_real = m 2^-31 in [0.5, 1)
    x = NEWTON_C1 - rnd(NEWTON_C2 * m, 31)
    for _ in range(NEWTON_ITERATIONS):
        t = rnd(m * x, 31)
        x = rnd(x * ((2 << 29) - t), 29)
    E = 32 - n - Fb                     # b_real = m_real 2^E
    return rnd(x, 29 + E - F_ONE)


def recip_divide(b, Fb):
    """1/b in Q1.30 by one 64-by-32-bit division, rounded to nearest."""
    num = 1 << (Fb + F_ONE)
    return (num + (b >> 1)) // b


class QRegulator:
    """The q31 step on integer words (see the module docstring)."""

    precision = "q31"

    def __init__(self, plan_):
        P = self.P = plan_
        self.F = P["F"]
        self.n_q = P["nq"]
        self.kind = P["basis"]["kind"]
        self.spacing = int(P["basis"]["spacing"])
        self.sv = P["sv"]
        self.vf = P["vf"]
        self.recip = recip_newton if P["division"] == "newton" else recip_divide
        self.adapt = True
        nq = self.n_q
        self.bank_len = {"laguerre": nq, "kautz": 3 * nq // 2}.get(self.kind, (nq - 1) * self.spacing)
        if self.kind == "kautz":
            # each section's (kb, kc, ka1, kmc, kg0, kg1): one pair for all, or one a section
            K = P["bank_consts"]
            self.sections = [tuple(K[n][k] if isinstance(K[n], list) else K[n]
                                   for n in ("kb", "kc", "ka1", "kmc", "kg0", "kg1")) for k in range(nq // 2)]
        self.reset_state()

    # -- helpers --
    def sat(self, a):
        if a > WMAX:
            self.n_qsat = (self.n_qsat + 1) & 0xFFFFFFFF
            self.status |= STATUS_Q_SATURATED
            return WMAX
        if a < -WMAX:
            self.n_qsat = (self.n_qsat + 1) & 0xFFFFFFFF
            self.status |= STATUS_Q_SATURATED
            return -WMAX
        return int(a)

    def sat_to(self, a, lim):
        if a > lim or a < -lim:
            self.n_qsat = (self.n_qsat + 1) & 0xFFFFFFFF
            self.status |= STATUS_Q_SATURATED
            return lim if a > 0 else -lim
        return int(a)

    def satv(self, a):
        over = int(np.count_nonzero((a > WMAX) | (a < -WMAX)))
        if over:
            self.n_qsat = (self.n_qsat + over) & 0xFFFFFFFF
            self.status |= STATUS_Q_SATURATED
            a = np.clip(a, -WMAX, WMAX)
        return a.astype(np.int64)

    def advance(self, w, x, inputs):
        """x <- A x + sum b_i s_i, each row one 64-bit sum rounded once to x's format."""
        if w["kind"] == "dense":
            A = w["A"]
            acc = np.zeros(A.shape[0], np.int64)
            for j in range(A.shape[1]):
                acc = acc + A[:, j] * x[j]
        else:
            np2, nr, nd = 2 * w["n_pairs"], w["n_real"], w["n_dense"]
            acc = np.empty(x.shape[0], np.int64)
            re, im = w["pair_re"], w["pair_im"]
            acc[0:np2:2] = re * x[0:np2:2] + im * x[1:np2:2]
            acc[1:np2:2] = re * x[1:np2:2] - im * x[0:np2:2]
            acc[np2:np2 + nr] = w["real"] * x[np2:np2 + nr]
            if nd:
                k = np2 + nr
                acc[k:] = 0
                for j in range(nd):
                    acc[k:] = acc[k:] + w["dense"][:, j] * x[k + j]
        for b, s in zip(w["b"], inputs):
            acc = acc + b * int(s)
        return self.satv(rnd(acc, w["FA"]))

    def dot(self, a, x):
        # each product fits 64 bits; the sum in Python ints, exact: a sum beyond 64 bits (which
        # the guard bits rule out) would then differ from the C, and verify would say so
        return sum((a * x).tolist()) if a.size else 0

    # -- the banks: one format for a bank's states and outputs --
    def bank_out(self, st, s_in, shift):
        """psi of this sample from the bank state st (dict); s_in comes in with ``shift`` more
        fraction bits than the bank takes (Laguerre: than its constants-times-states sums)."""
        K, FK, nq = self.P["bank_consts"], self.P["FK"], self.n_q
        psi = np.zeros(nq, np.int64)
        if self.kind == "kautz":
            s = self.sat(rnd(s_in, shift))
            for k, (kb, kc, ka1, kmc, kg0, kg1) in enumerate(self.sections):
                w1, w2 = int(st["w1"][k]), int(st["w2"][k])
                aw = ka1 * w1
                w = self.sat(rnd((s << FK) - aw + kc * w2, FK))
                st["w"][k] = w
                t = self.sat(rnd((w << FK) - kb * w1, FK))
                psi[2 * k] = self.sat(rnd(kg0 * t, FK))
                psi[2 * k + 1] = self.sat(rnd(kg1 * w1, FK))
                s = self.sat(rnd(kmc * w + aw + (w2 << FK), FK))
        elif self.kind == "laguerre":
            p = self.sat(rnd(K["pole"] * int(st["p_prev"]) + rnd(s_in, shift), FK))
            st["p"] = p
            psi[0] = self.sat(rnd(K["gain"] * p, FK))
            for q in range(nq - 1):
                psi[q + 1] = self.sat(rnd((int(st["s"][q]) << FK) - K["pole"] * int(psi[q]), FK))
        else:
            r = self.sat(rnd(s_in, shift))
            st["in"] = r
            psi[0] = r
            for q in range(1, nq):
                psi[q] = st["buf"][q * self.spacing - 1]
        st["psi"] = psi
        return psi

    def bank_adv(self, st):
        K, FK, nq = self.P["bank_consts"], self.P["FK"], self.n_q
        if self.kind == "kautz":
            st["w2"] = st["w1"].copy()
            st["w1"] = st["w"].copy()
        elif self.kind == "laguerre":
            st["p_prev"] = st["p"]
            st["s"] = self.satv(rnd(K["pole"] * st["s"] + K["allpass"] * st["psi"][: nq - 1], FK))
        elif st["buf"].shape[0]:
            st["buf"][1:] = st["buf"][:-1].copy()
            st["buf"][0] = st["in"]

    def bank_new(self):
        nq = self.n_q
        z = lambda n: np.zeros(n, np.int64)  # noqa: E731
        if self.kind == "kautz":
            return {"w1": z(nq // 2), "w2": z(nq // 2), "w": z(nq // 2), "psi": z(nq)}
        if self.kind == "laguerre":
            return {"p_prev": 0, "p": 0, "s": z(nq - 1), "psi": z(nq)}
        return {"buf": z((nq - 1) * self.spacing), "in": 0, "psi": z(nq)}

    def bank_state(self, st):
        if self.kind == "kautz":
            return np.concatenate([np.stack([st["w1"], st["w2"]], axis=1).ravel(), st["w"]])
        if self.kind == "laguerre":
            return np.concatenate([[st["p_prev"]], st["s"]])
        return st["buf"].copy()

    # -- state --
    def reset_state(self):
        P = self.P
        self.n_qsat = 0
        self.status = 0
        self.xh = np.zeros(len(P["obs_C"]), np.int64)
        self.xv = np.zeros(len(P["t12_C"]), np.int64)
        self.xc = np.zeros(len(P["t12_C"]), np.int64)
        self.xf = np.zeros(len(P["fz_C"]), np.int64)
        self.bank_r, self.bank_v = self.bank_new(), self.bank_new()
        self.reset_adaptation()
        self.vf_s = P["VF_S0"] if self.vf else 0
        self.n_invalid = self.n_saturated = self.n_resets = self.hold = 0
        self.sv_sy = self.sv_s0 = self.sv_prev = 0
        self.theta_snap = np.zeros((3, self.n_q), np.int64)
        self.sv_slot = self.sv_flag = self.sv_over = self.sv_skip = self.sv_rail = 0
        self.sv_pending = SV_NONE
        self.sv_level = self.sv_n = self.sv_grow = self.sv_timer = 0
        self.sv_dwell = P["sv_dwell_windows"] if self.sv else 0
        self.sv_dwell_base = P.get("sv_dwell_windows", 0)
        self.sv_dwell_max = P.get("sv_dwell_max_windows", 0)
        self.sv_ratio_windows = P.get("sv_ratio_windows", 0)
        self.sv_grow_windows = P.get("sv_growth_windows", 0)
        self.sv_avg_windows = P.get("sv_avg_windows", 0)
        self.sv_avg = self.sv_ref = 0
        self.sv_probe = self.sv_dwell
        self.n_supervisor = 0
        self.eps = 0
        self._prepare()

    def reset_adaptation(self):
        n = self.n_q
        self.th = self.P["theta0"].astype(np.int64).copy()
        self.phase = 0
        self.U = [[0] * n for _ in range(n)]
        self.D = [self.P["P0"]] * n

    @property
    def theta(self):
        return self.th * 2.0 ** -self.F["theta"]

    def clear_status(self, bits):
        self.status &= ~int(bits) & 0xFFFFFFFF

    def output(self):
        return self.u * 2.0 ** -self.F["u"]

    def output_word(self):
        return self.u

    def _prepare(self):
        P = self.P
        S = P["SH"]
        self.r = self.sat(rnd(self.dot(P["fz_C"], self.xf), S["R"]))
        psi = self.bank_out(self.bank_r, self.r, S["BANK_R"])
        self.yq = self.sat(rnd(self.dot(self.th, psi), S["YQ"]))
        fx = self.sat(rnd(self.dot(P["obs_F"], self.xh), S["FX"]))
        u_raw = fx + self.yq
        lim = P["UMAX_yq"]
        if u_raw > lim or u_raw < -lim:
            self.status |= STATUS_SATURATED
            self.n_saturated = (self.n_saturated + 1) & 0xFFFFFFFF
            self.u = P["UMAX_u"] if u_raw > 0 else -P["UMAX_u"]
            self.yq = self.sat((lim if u_raw > 0 else -lim) - fx)
            self.hold = max(self.hold, 1)
        else:
            self.u = self.sat(rnd(u_raw, S["U"]))

    def measurement_word(self, y):
        return word_of(y, self.F["y"])

    def update(self, y):
        self.update_word(self.measurement_word(y))

    def _supervisor_stage(self):
        """The supervisor's stage of this sample, as reference.Regulator's, on words."""
        P = self.P
        stage = supervisor_stage(self, P["sv_window"])
        if stage == "end":
            sy = self.sv_sy
            over = sy > rnd(P["KAPPA"] * self.sv_s0, P["F_kappa"]) + P["FLOOR"]
            grew = sy > rnd(P["GROWTH"] * self.sv_prev, P["F_kappa"]) and sy > P["FLOOR"]
            supervisor_window_end(self, over, grew, 0)
        elif stage == "counts":
            sy = self.sv_prev
            if self.sv_skip == 0:
                # between the last average and this window's power: no saturation
                self.sv_avg = sy if self.sv_avg == 0 else self.sv_avg + rnd(P["SV_AVG"] * (sy - self.sv_avg), P["F_kappa"])
            supervisor_counts(self, self.sv_probe > 0 and self.sv_ref > 0
                              and self.sv_avg > rnd(P["GROWTH"] * self.sv_ref, P["F_kappa"]) and sy > P["FLOOR"])
        elif stage == "verdict":
            supervisor_verdict(self, 0)
        elif stage == "step":
            supervisor_step(self, 0)

    def _theta_rollback(self):
        self.th = self.theta_snap[self.sv_slot].copy()

    def _theta_zero(self):
        self.th = np.zeros(self.n_q, np.int64)

    def _theta_restart(self):
        self.th = self.P["theta0"].astype(np.int64).copy()

    def _ud(self, phi, il):
        """Bierman's U-D update on words (the float order of design/rls.py, with the D update
        as D (beta_j / beta_j+1) / lambda). Returns the gain K (format F_k)."""
        P, F = self.P, self.F
        n, U, D = self.n_q, self.U, self.D
        FU, Fphi, Ff, FD, Fg, Fb = F["U"], F["phi"], F["f"], F["D"], F["g"], F["beta"]
        f = []
        for j in range(n):
            acc = int(phi[j]) << FU
            for i in range(j):
                acc += U[i][j] * int(phi[i])
            f.append(self.sat(rnd(acc, FU + Fphi - Ff)))
        g = [self.sat(rnd(D[j] * f[j], FD + Ff - Fg)) for j in range(n)]
        k = [0] * n
        beta = 1 << Fb
        inv = 1 << F_ONE
        for j in range(n):
            fj, gj = f[j], g[j]
            beta_new = self.sat(beta + rnd(fj * gj, Ff + Fg - Fb))
            if beta_new < (1 << Fb):
                beta_new = 1 << Fb
            inv_new = self.recip(beta_new, Fb)
            ratio = rnd(beta * inv_new, Fb)
            d = self.sat(rnd(D[j] * ratio, F_ONE))
            d = self.sat(rnd(d * il, F_ONE))
            D[j] = d if d <= P["DMAX"] else P["DMAX"]
            mu = -self.sat(rnd(fj * inv, F_ONE))
            for i in range(j):
                uij = U[i][j]
                U[i][j] = self.sat_to(uij + rnd(k[i] * mu, Fg + Ff - FU), P["U_LIM"])
                k[i] = self.sat(k[i] + rnd(uij * gj, FU))
            k[j] = gj
            beta, inv = beta_new, inv_new
        return [self.sat(rnd(ki * inv, F_ONE)) for ki in k]

    def update_word(self, y):
        P = self.P
        S = P["SH"]
        if y > P["YMAX"] or y < -P["YMAX"]:
            self.status |= STATUS_INVALID_INPUT
            if self.sv:
                self.sv_skip = 2
                # a measurement beyond the limit (not the no-measurement word) may be the loop
                # at the rail, as in float
                self.sv_rail += y != Y_NONE
                if self.sv_rail >= P["sv_window"]:
                    supervisor_rail_window(self, 0)
            self.n_invalid = (self.n_invalid + 1) & 0xFFFFFFFF
            self.hold = P["holdoff"]
            self.xh = self.advance(P["obs"], self.xh, [self.u, 0])
            self.u = 0
            return
        if self.vf:
            y2 = self.sat(rnd(y * y, S["VF_Y2"]))
            self.vf_s = self.sat(self.vf_s + rnd(P["VF_A"] * (y2 - self.vf_s), F_ONE))
        # 1. innovation
        eps = self.sat(rnd(rnd(y, S["EPS_Y"]) - self.dot(P["obs_C"], self.xh), S["EPS"]))
        self.eps = eps
        # 2. adaptation
        v = self.sat(rnd(self.dot(P["t12_C"], self.xv), S["V"]))
        c = self.sat(rnd(self.dot(P["t12_C"], self.xc), S["C"]))
        psi_v = self.bank_out(self.bank_v, v, S["BANK_V"])
        phi = -psi_v
        if self.sv:
            ec = self.sat(rnd(y, S["EC_Y"]) - rnd(c, S["EC_C"]))
            self.sv_sy = self.sat(self.sv_sy + rnd(y * y, S["SV_Y2"]))
            self.sv_s0 = self.sat(self.sv_s0 + rnd(ec * ec, S["SV_EC2"]))
            self.sv_n += 1
        if self.hold > 0:
            self.hold -= 1
        elif self.adapt and self.sv_level == SV_ARMED:
            per = P["reg_period"]
            reg = per and self.phase % per == per - 1
            if reg:
                i = self.phase // per
                phi = P["reg_rows"][i * self.n_q:(i + 1) * self.n_q].copy()
                e0 = rnd(int(P["reg_targets"][i]), S["E0_T"])
            else:
                e0 = rnd(y, S["E0_Y"]) - rnd(c, S["E0_C"])
            if per:
                self.phase = self.phase + 1 if self.phase + 1 < per * self.n_q else 0
            tp = rnd(self.dot(self.th, phi), S["TPHI"])
            et = self.sat(rnd(e0 - tp, S["ET"]))
            il = P["IL"]
            if self.vf:
                if self.vf_s >= P["VF_SMAX"]:
                    il = P["IL_MIN"]
                else:
                    il = (1 << F_ONE) + rnd(self.vf_s * P["VF_G"], S["VF_G"])
                if il < P["IL"]:
                    il = P["IL"]
                if il > P["IL_MIN"]:
                    il = P["IL_MIN"]
            K = self._ud(phi, il)
            self.th = np.array([self.sat(int(self.th[i]) + rnd(K[i] * et, S["THETA"])) for i in range(self.n_q)], np.int64)
            if np.any(np.abs(self.th) > P["TMAX"]):
                self.reset_adaptation()
                self.status |= STATUS_THETA_RESET
                self.n_resets = (self.n_resets + 1) & 0xFFFFFFFF
        if self.sv:
            i = self.sv_n - (P["sv_window"] - self.n_q)
            if 0 <= i < self.n_q:
                th = int(self.th[i])
                self.theta_snap[(self.sv_slot + 2) % 3, i] = th
                if th > P["THETA_WATCH"] or th < -P["THETA_WATCH"]:
                    self.sv_flag = 1
            self._supervisor_stage()
        # 3. advance the states
        self.xf = self.advance(P["fz"], self.xf, [eps])
        self.bank_adv(self.bank_r)
        self.bank_adv(self.bank_v)
        self.xv = self.advance(P["t12v"], self.xv, [self.r])
        self.xc = self.advance(P["t12c"], self.xc, [self.yq])
        self.xh = self.advance(P["obs"], self.xh, [self.u, eps])
        # 4. the next command
        self._prepare()

    def state(self):
        """Every state as int32 words, named as the float reference's."""
        i32 = lambda a: np.asarray(a, np.int64).astype(np.int32)  # noqa: E731
        n = self.n_q
        return {
            "u": i32([self.u]), "theta": i32(self.th), "D": i32(self.D),
            "U": i32([self.U[i][j] for j in range(n) for i in range(j)]),
            "xh": i32(self.xh), "xv": i32(self.xv), "xc": i32(self.xc), "xf": i32(self.xf),
            "bank_r": i32(self.bank_state(self.bank_r)), "bank_v": i32(self.bank_state(self.bank_v)),
            "psi": i32(self.bank_r["psi"]),
            "p_r": i32([self.bank_r.get("p", 0)]), "r": i32([self.r]), "yq": i32([self.yq]),
            "vf_s": i32([self.vf_s]),
            "sv_sums": i32([self.sv_sy, self.sv_s0, self.sv_prev, self.sv_avg, self.sv_ref]),
            "theta_snap": i32(self.theta_snap.ravel()),
            "status": self.status_fields(),
        }

    def row(self, sizes, layout):
        """The state in the C struct's layout (verify.LAYOUT, arrays padded to the C sizes)
        as int32 words, and the status fields."""
        st = self.state()
        parts = []
        for k in layout:
            a = st[k]
            parts.append(a)
            if len(a) < sizes[k]:
                parts.append(np.zeros(sizes[k] - len(a), np.int32))
        return np.concatenate(parts), st["status"]

    def status_fields(self):
        return np.array([self.status, self.n_invalid, self.n_saturated, self.n_resets, self.hold,
                         self.phase, self.sv_level, self.sv_n, self.sv_grow,
                         self.sv_timer, self.sv_dwell, self.n_supervisor, self.sv_slot, self.sv_flag, self.sv_over,
                         self.sv_skip, self.sv_pending, self.sv_rail, self.sv_probe, self.n_qsat], np.uint32)


def word_of(y, F):
    """The measurement's word round(y 2^F), saturated at +/-(2^31 - 1); a NaN or an infinity
    (no measurement) is Y_NONE."""
    y = float(y)
    if not np.isfinite(y):
        return Y_NONE
    return max(-WMAX, min(WMAX, math.floor(y * 2.0 ** F + 0.5)))


def regulator(design):
    """A fresh q31 reference of the design."""
    return QRegulator(plan(design))


#: the plan's signals in the order of the step, with what each is
SIGNAL_NAMES = {
    "y": "measurement", "u": "command", "eps": "innovation", "xh": "observer states",
    "fx": "central command F x^", "xf": "F(z) states", "r": "F(z) eps", "bank_r": "basis bank on r, psi",
    "yq": "Q's output", "xv": "T12 states (of r)", "v": "T12 F eps", "xc": "T12 states (of y_Q)",
    "c": "T12 y_Q", "bank_v": "basis bank on v, phi", "e": "a-priori error", "theta": "theta",
    "U": "U-D factor U", "D": "U-D factor D", "f": "U-D f = U^T phi", "g": "U-D gains g, k",
    "beta": "U-D beta", "vf_s": "residual power (variable forgetting)", "sv_sy": "supervisor sums",
    "ec": "supervisor's y - c",
}


def table(P):
    """[{signal, what, bound, from, format, fraction_bits, simulated, headroom_db}] of a plan:
    headroom is the format's range over the largest simulated value."""
    rows = []
    for k, what in SIGNAL_NAMES.items():
        if k not in P["F"] or k not in P["bound"]:
            continue
        F = P["F"][k]
        sim_max = P["simulated"].get(k, P["simulated"].get("y") if k == "y" else None)
        rng = (2.0 ** 31 - 1) * 2.0 ** -F
        head = 20 * math.log10(rng / sim_max) if sim_max else None
        rows.append({"signal": k, "what": what, "bound": float(P["bound"][k]), "from": P["origin"].get(k, "analytic"),
                     "format": f"Q{31 - F}.{F}", "fraction_bits": int(F),
                     "simulated": None if sim_max is None else float(sim_max),
                     "headroom_db": None if head is None else float(head)})
    return rows


def markdown(P):
    out = ["| signal | what | bound | from | format | largest simulated | headroom |", "|---|---|---|---|---|---|---|"]
    for r in table(P):
        s = "-" if r["simulated"] is None else f"{r['simulated']:.4g}"
        h = "-" if r["headroom_db"] is None else f"{r['headroom_db']:.1f} dB"
        out.append(f"| {r['signal']} | {r['what']} | {r['bound']:.4g} | {r['from']} | {r['format']} | {s} | {h} |")
    return "\n".join(out)
