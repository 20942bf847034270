"""Assembly: from a checked design dict (config.validate) to a Design, and from a Design to
the coefficient set that the reference step and the C code share (float64, before rounding
to the working type)."""
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .. import config as cfgmod
from . import central as centralmod
from . import models
from . import plant as plantmod
from . import youla
from ..errors import YkgenError, did_you_mean
from .realization import DENSE_REMEDY, modal_form
from .. import libm

EXAMPLES = {
    "strut": "the built-in piezo-actuated active-passive isolation strut at 2 kHz (default)",
    "gipsa": "the identified GIPSA-lab active suspension at 800 Hz (Landau et al. benchmark)",
    "hexapod": "the cubic-hexapod Stewart platform: six built-in struts under one payload, one regulator per mode",
}


@dataclass
class Design:
    name: str
    precision: str
    plant: plantmod.Plant
    central: centralmod.Central
    Fz: plantmod.StateSpace
    basis: youla.Basis
    forgetting: float
    p0: float
    d_max: float
    saturation: float
    realization: str
    tones_hz: list
    theta_star: np.ndarray
    theta0: np.ndarray
    config: dict = field(default_factory=dict)
    source: str = ""
    measurement_limit: float = float("inf")
    theta_limit: float = float("inf")
    holdoff: int = 0
    reg_rows: np.ndarray = None    # fictitious regressors, one per row (docs/design.md)
    reg_targets: np.ndarray = None
    reg_period: int = 0            # one fictitious measurement every reg_period updates; 0 = none
    vf: dict = None                # variable forgetting (docs/design.md); None = constant lambda
    filter_corner_hz: float = 0.0  # F(z)'s corner, "auto" resolved
    supervisor: dict = None        # the supervisor's constants (supervisor_bounds); None = off

    @property
    def G(self):
        return self.plant.secondary

    @property
    def A_cl(self):
        """T12's state matrix A + B F_x (docs/algorithm.md: T12 is of order n)."""
        return self.G.A + np.outer(self.G.B, self.central.Fx)


def example_text(name):
    if name not in EXAMPLES:
        raise YkgenError(f"unknown example '{name}'{did_you_mean(name, EXAMPLES)}; known: {', '.join(EXAMPLES)}")
    return resources.files("ykgen.examples").joinpath(f"{name}.toml").read_text()


def load_design(spec, overrides=None):
    """A Design from an example's name or a design file's path; a platform.multi.PlatformDesign
    when the plant is the hexapod."""
    if spec is None:
        spec = "strut"
    spec = str(spec)
    if spec in EXAMPLES and not Path(spec).exists():
        raw = cfgmod.tomllib.loads(example_text(spec))
        cfg = cfgmod.validate(cfgmod.apply_overrides(raw, overrides), f"example '{spec}'")
        base, file = ".", f"example '{spec}'"
    else:
        p = Path(spec)
        if not p.exists():
            raise YkgenError(f"no such design file, and not an example name ({', '.join(EXAMPLES)})", spec)
        cfg = cfgmod.load(p, overrides)
        base, file = p.parent, str(p)
    if cfg["plant"]["example"] == "hexapod":
        from ..platform.multi import build as build_platform
        return build_platform(cfg, file)
    return build(cfg, base, file)


def _plant(cfg, base, file):
    p = cfg["plant"]
    delay = p["computational_delay"]
    if p["example"] == "strut":
        pl = plantmod.strut()
    elif p["example"] == "gipsa":
        pl = plantmod.gipsa()
    elif p["example"] == "hexapod":
        raise YkgenError("the hexapod is a platform of six struts, not one plant: load its design file with "
                         "load_design", file, "plant.example")
    else:
        sec = models.from_source(p["secondary"], "secondary path", file, "plant.secondary", base, delay)
        pri = None
        if p["primary"] is not None:
            pri = models.from_source(p["primary"], "primary path", file, "plant.primary", base)
            models.check_same_rate(sec, pri, "the secondary path", "the primary path", file)
        pl = plantmod.Plant("user", sec, pri)
    if p["sample_rate_hz"] is not None and abs(p["sample_rate_hz"] * pl.dt - 1.0) > 1e-9:
        raise YkgenError(f"sampling-rate mismatch: the design says {p['sample_rate_hz']:g} Hz, the "
                         f"model is at {pl.fs:g} Hz", file, "plant.sample_rate_hz")
    return pl


def from_model(secondary, primary=None, overrides=None, name="user"):
    """A Design for a model given in Python: python-control StateSpace / TransferFunction
    objects (discrete) or ykgen StateSpace objects; ``overrides`` as for load_design."""
    if not (isinstance(name, str) and 0 < len(name) <= 64
            and all(ch.isascii() and (ch.isalnum() or ch in " _.,+-") for ch in name)):
        # the plant's name is printed into the generated files' comments
        raise YkgenError(f"the plant name {str(name)[:40]!r} must be 1 to 64 letters, digits, spaces or _ . , + -")
    if isinstance(secondary, plantmod.StateSpace):
        sec = plantmod.check_model(secondary, "secondary path")
    else:
        sec = models.from_control(secondary, "secondary path")
    pri = None
    if primary is not None:
        pri = (plantmod.check_model(primary, "primary path") if isinstance(primary, plantmod.StateSpace)
               else models.from_control(primary, "primary path"))
        models.check_same_rate(sec, pri, "the secondary path", "the primary path")
    raw = cfgmod.apply_overrides({"plant": {"example": "strut"}}, overrides)  # placeholder source
    cfg = cfgmod.validate(raw, "design from a model")
    return build(cfg, plant=plantmod.Plant(name, sec, pri))


def build(cfg, base=".", file=None, plant=None):
    pl = plant if plant is not None else _plant(cfg, base, file)
    # the design works in well-conditioned coordinates, whatever the user's model came in
    pl = plantmod.Plant(pl.name, plantmod.conditioned(pl.secondary), pl.primary, pl.notes)
    c, y, a = cfg["central"], cfg["youla"], cfg["adaptation"]
    _check_rates(cfg, pl, file)
    fref = None if c["reference_frequency_hz"] == cfgmod.AUTO else c["reference_frequency_hz"]
    try:
        cen = centralmod.design_central(pl, fref, c["reference_damping"], c["control_weight"],
                                        c["band_snr"], c["input_noise_snr"],
                                        c["observer_time_constant_s"], c["regulator_time_constant_s"])
    except YkgenError as e:
        raise e.located(file, "plant")
    tones = y["tones_hz"]
    if tones is None:
        tones = default_tones(pl)
    for f in tones:
        if f >= 0.5 * pl.fs:
            raise YkgenError(f"tone {f:g} Hz is at or above the Nyquist frequency {0.5 * pl.fs:g} Hz", file,
                             "youla.tones_hz")
    _check_tone_depth(pl.secondary, tones, file, given=y["tones_hz"] is not None)
    fc = float(np.sqrt(min(tones) * max(tones)))  # the bases' "auto": the tones' geometric mean
    pole = y["laguerre_pole"]
    if pole == cfgmod.AUTO:
        pole = math.exp(-2 * np.pi * fc * pl.dt)
    try:
        kb = kc = fk = 0.0
        if y["basis"] == "kautz" and kautz_per_tone(y["kautz_frequency_hz"], tones):
            st = sorted(tones)
            fk = [float(st[k % len(st)]) for k in range(y["n_q"] // 2)]
            pairs = [youla.kautz_parameters(f, y["kautz_damping"], pl.dt) for f in fk]
            kb, kc = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
        elif y["basis"] == "kautz":
            fk = fc if y["kautz_frequency_hz"] == cfgmod.AUTO else y["kautz_frequency_hz"]
            if not 0 < fk < 0.5 * pl.fs:
                raise YkgenError(f"the Kautz frequency {fk:g} Hz must lie between 0 and the Nyquist "
                                 f"frequency {0.5 * pl.fs:g} Hz", file, "youla.kautz_frequency_hz")
            kb, kc = youla.kautz_parameters(fk, y["kautz_damping"], pl.dt)
        basis = youla.Basis(y["basis"], y["n_q"], y["spacing"], pole, kb, kc, fk)
        corner = y["filter_corner_hz"]
        if corner == cfgmod.AUTO:
            # above the highest tone, where the basis interpolates, and short of Nyquist
            corner = min(AUTO_CORNER_FACTOR * max(tones), AUTO_CORNER_MAX * pl.fs)
        Fz = youla.lowpass(corner, pl.dt, y["filter_order"])
        th = youla.theta_star(pl.secondary, cen, basis, Fz, tones)
    except YkgenError as e:
        raise e.located(file, "youla")
    p0 = a["p0"]
    if p0 == cfgmod.AUTO:
        # P(0) is theta's prior covariance: in the units of theta^2, which differ by orders of
        # magnitude between plants (theta* ~ 1 / |T12 T21 F beta| at the tones)
        p0 = float(np.clip(P0_PER_THETA2 * np.max(np.abs(th)) ** 2, P0_AUTO_RANGE[0], P0_AUTO_RANGE[1]))
    d_max = p0 if a["d_max"] == cfgmod.AUTO else a["d_max"]
    theta0 = th.copy() if a["theta0"] == "star" else np.zeros(basis.n_q)
    tlim = cfg["safety"]["theta_limit"]
    if tlim == cfgmod.AUTO:
        # far beyond any theta the design tones need, well below overflow of the Q output
        tlim = 50.0 * max(1.0, float(np.max(np.abs(th))))
    ylim = cfg["safety"]["measurement_limit"]
    if ylim == cfgmod.AUTO:
        ylim = cfg["simulation"]["adc_full_scale"]
    rows = targets = None
    period = 0
    sigma = design_noise_std(cfg)
    vf = None
    if a["forgetting_min"] is not None:
        if a["forgetting_min"] > a["forgetting"]:
            raise YkgenError(f"must not exceed adaptation.forgetting ({a['forgetting']:g}), got "
                             f"{a['forgetting_min']:g}", file, "adaptation.forgetting_min")
        if not sigma > 0:
            raise YkgenError("variable forgetting needs the measurement noise level: set adaptation.noise_std "
                             "(or simulation.noise_std), or leave adaptation.forgetting_min out", file,
                             "adaptation.noise_std")
        n_win = a["forgetting_window_s"] * pl.fs
        # 1/lambda_k = 1 + (1 - lambda) s_k / sigma^2 within [1/lambda, 1/lambda_min]: to first
        # order lambda_k = 1 - (1 - lambda) s_k / sigma^2, and no division at run time
        vf = {"inv_lambda_min": 1.0 / a["forgetting_min"], "a": 1.0 / n_win,
              "g": (1.0 - a["forgetting"]) / sigma ** 2, "s0": sigma ** 2}
    if a["regularization"] > 0:
        if not sigma > 0:
            raise YkgenError("the regularizer needs the measurement noise level: set adaptation.noise_std "
                             "(or simulation.noise_std), or adaptation.regularization = 0", file,
                             "adaptation.noise_std")
        R, theta_r = youla.noise_prior(pl.secondary, cen, basis, Fz)
        try:
            W = np.linalg.cholesky(R).T
        except np.linalg.LinAlgError:
            raise YkgenError("the basis responses through the loop are linearly dependent (singular noise "
                             "Gram matrix): reduce youla.n_q or set adaptation.regularization = 0", file,
                             "adaptation.regularization") from None
        period = int(a["regularization_period"])
        # n_q rows, one every `period` updates: on average regularization x sigma^2 x R per update
        rows = np.sqrt(a["regularization"] * sigma ** 2 * basis.n_q * period) * W
        targets = rows @ theta_r
    from .uncertainty import validate as validate_uncertainty   # it simulates with designs: imported late
    validate_uncertainty(cfg, pl, basis, file)
    sv = supervisor_bounds(cfg["supervisor"], pl, cen, basis, Fz, tones, sigma, ylim, file)
    return Design(cfg["name"], cfg["precision"], pl, cen, Fz, basis, a["forgetting"], float(p0),
                  float(d_max), cfg["actuator"]["saturation"], cfg["realization"]["kind"],
                  list(tones), th, theta0, cfg, str(file), float(ylim), float(tlim),
                  int(round(cfg["safety"]["resume_holdoff_s"] * pl.fs)), rows, targets, period, vf, float(corner),
                  sv)


def tone_set_thetas(G, cen, basis, Fz, tones):
    """theta* of the design tones together and of single tones at SUPERVISOR_SINGLE_TONES
    frequencies across their range: the converged values the supervisor's bound and the
    uncertainty check take."""
    sets = [list(tones)]
    if len(tones) > 1:
        sets += [[x] for x in libm.geomspace(min(tones), max(tones), SUPERVISOR_SINGLE_TONES)]
    return [youla.theta_star(G, cen, basis, Fz, ts) if basis.n_q >= 2 * len(ts) else np.zeros(basis.n_q)
            for ts in sets]


#: adaptation.p0 = "auto": this times the largest |theta*|^2, within P0_AUTO_RANGE: a prior
#: standard deviation of about 4.5 |theta*|, wide enough for tones away from the design tones
#: (forgetting erodes the prior within a few hundred samples anyway). A prior far wider than
#: theta's own scale makes the first updates fit single samples: theta then starts at many
#: times theta*, where the loop is unstable, and the burst rings the plant's lightly damped
#: modes for seconds (the random-plant family at 320 x: seeds 3, 66 and 183).
P0_PER_THETA2 = 20.0
P0_AUTO_RANGE = (1e-6, 1e10)


#: The supervisor's running average of its windows' power spans at least this many windows.
SV_AVG_MIN_WINDOWS = 4


#: The tone sets the supervisor's bound is taken over: the design tones together, and single
#: tones at this many frequencies spread over their range.
SUPERVISOR_SINGLE_TONES = 8


def supervisor_bounds(s, pl, cen, basis, Fz, tones, sigma, ylim, file=None):
    """The supervisor's constants (docs/robustness.md, "Supervisor"), from the design.

    kappa bounds the residual's power over the central loop alone's, y^2 / (y - c)^2 summed
    over a window, on the design model: at each frequency y / e0 = (T11 + T12 Q T21) / T11, so
    the largest |S_Q / T11|^2 over frequency and over the theta* of the tone sets the design
    covers, times the margin. The floor keeps the sensor noise alone from counting."""
    if not s["enabled"]:
        return None
    # "auto": the shortest window the basis allows, n_q + 4 samples (below)
    window = basis.n_q + 4 if s["window_s"] == cfgmod.AUTO else int(round(s["window_s"] * pl.fs))
    if window < 4:
        raise YkgenError(f"the window must hold at least 4 samples, got {window} at {pl.fs:g} Hz", file,
                         "supervisor.window_s")
    if window < basis.n_q + 4:
        # theta's snapshot takes the n_q samples before the window's last, and must not share
        # the first three, where the last window's verdict is made and acted on
        raise YkgenError(f"the window must hold at least n_q + 4 = {basis.n_q + 4} samples, got {window} at {pl.fs:g} Hz",
                         file, "supervisor.window_s")
    if window > 100000:
        raise YkgenError(f"the window must hold at most 100000 samples, got {window}", file, "supervisor.window_s")
    f = libm.geomspace(max(1e-3 * pl.fs, MIN_FREQUENCY_FRACTION * pl.fs * 10), 0.499 * pl.fs, 1500)
    # the T blocks do not depend on theta: one evaluation serves every tone set's S_Q
    T11, T12, T21, _ = youla.t_blocks(pl.secondary, cen, f)
    loop = T12 * T21 * Fz.freqresp(f)
    beta = basis.freqresp(np.exp(2j * np.pi * f / pl.fs))
    ratio, th_max = 1.0, 0.0
    for th in tone_set_thetas(pl.secondary, cen, basis, Fz, tones):
        S = T11 + loop * (beta @ th)
        ratio = max(ratio, float(np.max(np.abs(S / T11)) ** 2))
        th_max = max(th_max, float(np.max(np.abs(th))))
    kappa = ratio * 10 ** (s["margin_db"] / 10)
    noise = sigma if sigma > 0 else 1e-6 * ylim
    dwell = max(1, int(np.ceil(s["dwell_s"] * pl.fs / window)))
    # probation's running average spans SV_AVG_MIN_WINDOWS windows, two periods of the lowest
    # design tone and one beat of the closest two (over shorter spans their windows' power
    # swings by several dB), at most half a dwell, so that the start's reference is taken
    # within the start's probation
    span = max(SV_AVG_MIN_WINDOWS * window, 2.0 * pl.fs / min(tones))
    if len(tones) > 1:
        gaps = np.diff(np.sort(np.asarray(tones, float)))
        if np.min(gaps) > 0:
            span = max(span, pl.fs / np.min(gaps))
    avg_windows = int(max(1, min(np.ceil(span / window), dwell // 2)))
    return {"window": window, "kappa": kappa, "floor": kappa * window * noise ** 2,
            "avg": 1.0 / avg_windows, "avg_windows": avg_windows,
            "growth": 10 ** (s["growth_db"] / 10), "growth_windows": int(s["growth_windows"]),
            "theta_watch": s["theta_factor"] * max(th_max, 1e-6), "ratio_windows": int(s["ratio_windows"]),
            "dwell_windows": dwell, "dwell_max_windows": 16 * dwell, "ratio_db": 10 * math.log10(ratio)}


#: The lowest frequency a design key may name, as a fraction of the sample rate: below it the
#: poles it places are within 1e-4 of z = 1 and the design's matrices are singular in float64.
MIN_FREQUENCY_FRACTION = 1e-5


#: youla.kautz_frequency_hz = "auto": one pole pair at the design tones' geometric mean while
#: the highest is at most this many times the lowest (the strut's x3, GIPSA's x1.5: tones that
#: move, as in case two, adapt fastest there), a pair at each tone beyond it, where one pair
#: cannot make Q large at the outer tones without amplifying the sensor noise between them (the
#: random-plant family's single-pair shortfalls begin at x3.9, docs/plant.md).
KAUTZ_AUTO_SPREAD = 3.5


def design_noise_std(cfg):
    """The measurement noise the adaptation's prior and bounds assume: adaptation.noise_std,
    or simulation.noise_std where that is "auto"."""
    a = cfg["adaptation"]
    return cfg["simulation"]["noise_std"] if a["noise_std"] == cfgmod.AUTO else a["noise_std"]


def kautz_per_tone(setting, tones):
    """Whether youla.kautz_frequency_hz = ``setting`` gives each section a pair at a design tone."""
    return setting == "tones" or (setting == cfgmod.AUTO and max(tones) > KAUTZ_AUTO_SPREAD * min(tones))


#: youla.filter_corner_hz = "auto": this factor above the highest design tone (the strut's
#: 105 Hz tone and 135 Hz corner), at most this fraction of the sampling rate.
AUTO_CORNER_FACTOR = 1.3
AUTO_CORNER_MAX = 0.4


def _check_rates(cfg, pl, file):
    """Frequencies between fs * MIN_FREQUENCY_FRACTION and Nyquist, time constants of at least
    two sample periods: outside these the design's poles sit on z = 0 or z = 1."""
    nyq, lo = 0.5 * pl.fs, MIN_FREQUENCY_FRACTION * pl.fs
    for key in ("central.reference_frequency_hz", "youla.kautz_frequency_hz", "youla.filter_corner_hz"):
        sect, k = key.split(".")
        f = cfg[sect][k]
        if f == cfgmod.AUTO or f == "tones":
            continue
        if not lo <= f < nyq:
            raise YkgenError(f"must lie between {lo:g} Hz (fs x {MIN_FREQUENCY_FRACTION:g}) and the Nyquist "
                             f"frequency {nyq:g} Hz, got {f:g}", file, key)
    for key in ("central.observer_time_constant_s", "central.regulator_time_constant_s",
                "adaptation.forgetting_window_s", "safety.resume_holdoff_s"):
        sect, k = key.split(".")
        t = cfg[sect][k]
        if t is None or (k == "resume_holdoff_s" and t == 0):
            continue
        n = 1 if k in ("forgetting_window_s", "resume_holdoff_s") else 2
        if t < n * pl.dt:
            raise YkgenError(f"must be at least {n} sample period{'s' if n > 1 else ''} ({n * pl.dt * 1e3:g} ms), "
                             f"got {t:g} s", file, key)


#: A design tone where the secondary path's gain is more than this far below its peak is
#: refused. Cancelling it takes commands that many times larger, relative to the disturbance,
#: than at the peak, and theta's own variation as it adapts then reaches the sensor through
#: the peak, amplified by the same ratio: in the random-plant family (docs/plant.md) the one
#: plant beyond it (111 dB) ended with its residual above open loop and two tones not
#: cancelled, while the deepest tones of the others (63 dB) are cancelled.
MAX_TONE_DEPTH_DB = 80.0


def _check_tone_depth(G, tones, file, given):
    z = plantmod._grid(G)
    peak = np.abs(plantmod._response(G, z))
    i = int(np.argmax(peak))
    f_peak = abs(np.angle(z[i])) / (2 * np.pi * G.dt)
    depth = libm.db(peak[i] / np.abs(G.freqresp(list(tones))))
    j = int(np.argmax(depth))
    if depth[j] > MAX_TONE_DEPTH_DB:
        which = "" if given else f" (of the default design tones {list(tones)})"
        raise YkgenError(f"the secondary path's gain at the tone {tones[j]:g} Hz{which} is {depth[j]:.0f} dB below its "
                         f"peak at {f_peak:.1f} Hz (at most {MAX_TONE_DEPTH_DB:g} dB): the adaptation cannot cancel it "
                         f"without ringing the path's peak; leave that tone out", file, "youla.tones_hz")


def default_tones(pl):
    """Design tones when none are given (only theta* and the report use them): case one's."""
    return [35.0, 70.0, 105.0] if pl.fs > 1500 else [60.0, 75.0, 90.0]


def _linear(A, inputs, outputs, kind, what, remedy=DENSE_REMEDY):
    """Coefficients of one linear part in the chosen realization: (dict, inputs', outputs')."""
    if kind == "dense":
        return {"kind": "dense", "A": A}, list(inputs), list(outputs)
    # a block-diagonal A (the observer: the plant and the reference model) is realized block
    # by block: modal_form finds the blocks itself
    m = modal_form(A, inputs, what=what, remedy=remedy, outputs=outputs)
    c = {"kind": "modal", "pair_re": m.pair_re, "pair_im": m.pair_im, "real": m.real_diag,
         "dense": m.dense_block, "n_pairs": m.n_pairs, "n_real": m.n_real, "n_dense": m.n_dense}
    return c, [m.to_modal(b) for b in inputs], [m.from_modal(o) for o in outputs]


def _plain(v):
    """A float, or a list of floats (a Kautz basis with a pole pair per section)."""
    v = np.asarray(v, float)
    return float(v) if v.ndim == 0 else [float(x) for x in v]


def _modal_matrix(part):
    npair, nr, nd = part["n_pairs"], part["n_real"], part["n_dense"]
    n = 2 * npair + nr + nd
    A = np.zeros((n, n))
    for i in range(npair):
        s, w = part["pair_re"][i], part["pair_im"][i]
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[s, w], [-w, s]]
    for i in range(nr):
        A[2 * npair + i, 2 * npair + i] = part["real"][i]
    if nd:
        A[n - nd:, n - nd:] = np.asarray(part["dense"]).reshape(nd, nd)
    return A


def linear_matrix(part):
    """The state matrix of a linear part's coefficients, in its own coordinates."""
    return np.asarray(part["A"]) if part["kind"] == "dense" else _modal_matrix(part)


def coefficients(d, realization=None):
    """The float64 coefficient set of the step (the serialized design's core)."""
    kind = realization or d.realization
    cen = d.central
    obs, (oB, oL), (oC, oF) = _linear(cen.Atil, [cen.Btil, cen.Lp], [cen.Ctil, cen.F], kind, "the observer")
    t12, (tB,), (tC,) = _linear(d.A_cl, [d.G.B], [d.G.C], kind, "the T12 filter (the plant under the state feedback)")
    # F(z) is always modal: its canonical form spans 1e-15 .. 1e11, useless in float32, and
    # at order <= 4 the dense comparison has nothing to show there.
    fz, (fB,), (fC,) = _linear(d.Fz.A, [d.Fz.B], [d.Fz.C], "modal", "F(z)",
                               "choose another youla.filter_corner_hz or youla.filter_order")
    b = d.basis
    basis = {"kind": b.kind, "n_q": b.n_q, "spacing": b.spacing, "pole": b.pole,
             "gain": float(np.sqrt(1 - b.pole ** 2)), "allpass_gain": float(1 - b.pole ** 2),
             "kautz_b": _plain(b.kautz_b), "kautz_c": _plain(b.kautz_c),
             "kautz_a1": _plain(np.asarray(b.kautz_b) * (np.asarray(b.kautz_c) - 1)),
             "kautz_g0": _plain(np.sqrt(1 - np.asarray(b.kautz_c) ** 2)),
             "kautz_g1": _plain(np.sqrt((1 - np.asarray(b.kautz_c) ** 2) * (1 - np.asarray(b.kautz_b) ** 2)))}
    return {
        "observer": obs, "obs_B": oB, "obs_L": oL, "obs_C": oC, "obs_F": oF,
        "t12": t12, "t12_B": tB, "t12_C": tC,
        "fz": fz, "fz_B": fB, "fz_C": fC,
        "basis": basis,
        "inv_lambda": 1.0 / d.forgetting, "p0": d.p0, "d_max": d.d_max,
        "u_max": d.saturation, "theta0": d.theta0, "y_max": d.measurement_limit,
        "theta_max": d.theta_limit, "holdoff": d.holdoff,
        "reg_period": d.reg_period,
        "reg_rows": d.reg_rows if d.reg_period else np.zeros((0, d.basis.n_q)),
        "reg_targets": d.reg_targets if d.reg_period else np.zeros(0),
        "vf": d.vf,
        "supervisor": d.supervisor,
    }
