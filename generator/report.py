"""The design report (``ykgen report``): the paper's figures for the user's own plant, as a
self-contained HTML page and the same content as Markdown, with PNG figures (matplotlib).

Sections: the plant (Bode, poles and zeros, the realization and its conditioning); the central
controller (primary-path transmissibility open loop, with the LQG loop and with the adaptive
loop converged; the sensitivity function; margins); each scenario (residual, PSD and theta over
time, and Table 1 beside the paper's figures); the Q basis compared; float32 against float64;
and the H-infinity baseline of the paper's Section 4.2 when slycot is installed.
"""
import copy
import html
import json
import sys
import warnings

import numpy as np

from . import simulate as sim
from . import youla
from .errors import YkgenError

#: The paper's Table 1 (sigma on, sigma off, 20 lg(On/Off)) per scenario segment.
PAPER_TABLE1 = {
    "case1": [(0.0077, 0.1000, -22.27)],
    "case2": [(0.0061, 0.0860, -22.98), (0.0081, 0.0690, -18.61), (0.0089, 0.1014, -21.13)],
}
#: The paper's H-infinity weights, eqs. (30) and (31), discrete at 2 kHz. Their printed
#: denominator, rounded to four digits, has poles outside the unit circle (|z| up to 1.43: a
#: sixth-order polynomial is that sensitive); it is a third-order Butterworth band-pass of
#: 30-110 Hz (this reproduces every printed coefficient to the digits printed, and W_e's gain
#: 0.001567), so that filter's exact denominator is used, with the printed numerators.
PAPER_FS = 2000.0
PAPER_BAND_HZ = (30.0, 110.0)
WE_NUM = [0.001567, 0.0, -0.004701, 0.0, 0.004701, 0.0, -0.001567]
WU_NUM = [0.007772, -0.04587, 0.1136, -0.1509, 0.1136, -0.04587, 0.007772]
W_DEN_PRINTED = [1.0, -5.409, 12.28, -15.0, 10.38, -3.863, 0.6041]


def paper_weights():
    import scipy.signal
    _, den = scipy.signal.butter(3, PAPER_BAND_HZ, "bandpass", fs=PAPER_FS)
    return list(WE_NUM), list(WU_NUM), list(den)


class Progress:
    """A one-line progress bar on stderr for the scenario runs."""

    def __init__(self, enabled=True, stream=None):
        self.enabled = enabled
        self.stream = stream or sys.stderr

    def runner(self, label, n):
        if not self.enabled:
            return None
        step = max(1, n // 40)

        def on_sample(k, y, reg):
            if k % step == 0 or k == n - 1:
                done = (k + 1) / n
                bar = "#" * int(30 * done)
                self.stream.write(f"\r  {label:<34} [{bar:<30}] {100 * done:5.1f} %")
                if k == n - 1:
                    self.stream.write("\n")
                self.stream.flush()
        return on_sample


def _shorten(sc, segment_s):
    """The scenario with each segment cut to segment_s (for quick reports and tests)."""
    if segment_s is None or segment_s >= sc.segment_s:
        return sc
    s = copy.copy(sc)
    k = float(segment_s) / sc.segment_s
    s.segment_s = float(segment_s)
    s.settle_s = min(sc.settle_s, 0.5 * segment_s)
    # the faults move and shrink with the segments, so none falls off the shortened run
    import dataclasses
    s.faults = [dataclasses.replace(f, start_s=f.start_s * k, duration_s=f.duration_s * k) for f in sc.faults]
    return s


def _run(d, sc, precision, progress, label, regulator=None):
    n = int(round(sc.duration_s * d.plant.fs))
    if sc.faults:
        r = sim.fault_run(d, sc, precision, on_sample=progress.runner(label, n), regulator=regulator)
    else:
        r = sim.run(d, sc, precision, on_sample=progress.runner(label, n), regulator=regulator)
    r.metrics["precision"] = precision
    return r


# -- the H-infinity baseline -------------------------------------------------------------------

def d2c_tustin(sys_d):
    """The continuous model whose Tustin discretization is ``sys_d`` (python-control has c2d,
    ``sample_system``, but no d2c). With M = (A + I)^-1: Ac = (2/T)(A - I)M, Bc = (2/T)MB,
    Cc = 2CM, Dc = D - CMB; then G_c(s) = G_d(z) at s = (2/T)(z - 1)/(z + 1)."""
    import control
    T = float(sys_d.dt)
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (sys_d.A, sys_d.B, sys_d.C, sys_d.D))
    M = np.linalg.inv(np.eye(A.shape[0]) + A)
    return control.ss((2.0 / T) * (A - np.eye(A.shape[0])) @ M, (2.0 / T) * M @ B, 2.0 * C @ M, D - C @ M @ B)


class LTIRegulator:
    """A fixed linear controller with the regulator interface of simulate.run: u(k+1) is
    prepared from y(k), as the adaptive regulator prepares its command."""

    def __init__(self, K, n_q):
        self.A, self.B = np.asarray(K.A), np.asarray(K.B).ravel()
        self.C, self.D = np.asarray(K.C).ravel(), float(np.asarray(K.D).ravel()[0])
        self.x = np.zeros(self.A.shape[0])
        self.u = 0.0
        self.theta = np.zeros(n_q)

    def output(self):
        return self.u

    def update(self, y):
        v = -float(y)  # augw's controller input is w - G u, i.e. minus the residual
        self.u = float(self.C @ self.x + self.D * v)
        self.x = self.A @ self.x + self.B * v


def hinf_baseline(d):
    """The paper's H-infinity controller for this plant, from the weights of eqs. (30)-(31):
    python-control's augw and hinfsyn (slycot), on the Tustin-transformed model with the
    one-sample computation delay that the adaptive regulator has too. Returns (K discrete,
    gamma) or raises ImportError when slycot is missing."""
    import control
    import slycot  # noqa: F401  (hinfsyn needs it; the caller reports its absence)
    G = d.G
    dt = G.dt
    n = G.n
    # G z^-1: the command is applied one sample after the measurement it comes from
    Ad = np.zeros((n + 1, n + 1))
    Ad[:n, :n], Ad[:n, n] = G.A, G.B
    Bd = np.zeros((n + 1, 1))
    Bd[n, 0] = 1.0
    Cd = np.concatenate([G.C, [0.0]]).reshape(1, -1)
    Gd = control.ss(Ad, Bd, Cd, 0.0, dt)
    # the weights: continuous from the paper's 2 kHz design, for any sampling rate
    we_num, wu_num, den = paper_weights()
    we = control.tf(we_num, den, 1.0 / PAPER_FS)
    wu = control.tf(wu_num, den, 1.0 / PAPER_FS)
    Gc, Wec, Wuc = (d2c_tustin(x) for x in (Gd, control.ss(we), control.ss(wu)))
    # A lightly damped mode almost cancelled by a zero (the strut's 1.3 Hz base suspension)
    # fails slycot's rank test on the imaginary axis; then the design model is reduced by
    # removing near pole-zero cancellations (minreal with a growing tolerance), as an engineer would for an H-infinity design.
    from slycot.exceptions import SlycotArithmeticError
    tols = iter([1e-6, 1e-5, 1e-4, 1e-3, 1e-2])
    tol = None
    while True:
        try:
            Gr = Gc if tol is None else control.minreal(Gc, tol=tol, verbose=False)
            with warnings.catch_warnings():
                # python-control 0.10's augw calls its own deprecated connect(): not the user's to fix
                warnings.filterwarnings("ignore", "connect\\(\\) is deprecated", FutureWarning)
                P = control.augw(Gr, Wec, Wuc)
            K, _, gamma, _ = control.hinfsyn(P, 1, 1)
            break
        except (SlycotArithmeticError, ValueError, np.linalg.LinAlgError):
            tol = next(tols, None)
            if tol is None:
                raise YkgenError("the H-infinity synthesis failed, also with near pole-zero cancellations "
                                 "removed from the model") from None
    Kd = control.sample_system(K, dt, method="tustin")
    return Kd, float(gamma), int(Gr.nstates), int(Gc.nstates)


# -- figures ------------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _plt().close(fig)


def _freqs(d):
    return np.geomspace(1.0, 0.5 * d.plant.fs * 0.999, 1200)


def _fig_bode(d, path):
    plt = _plt()
    f = _freqs(d)
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for ss, label in ((d.plant.secondary, "secondary path (command -> sensor)"),
                      (d.plant.primary, "primary path (disturbance -> sensor)")):
        if ss is None:
            continue
        h = ss.freqresp(f)
        ax[0].semilogx(f, 20 * np.log10(np.abs(h)), label=label)
        ax[1].semilogx(f, np.degrees(np.unwrap(np.angle(h))), label=label)
    ax[0].set_ylabel("magnitude (dB)")
    ax[1].set_ylabel("phase (deg)")
    ax[1].set_xlabel("frequency (Hz)")
    ax[0].legend(fontsize=8)
    ax[0].grid(True, which="both", alpha=0.3)
    ax[1].grid(True, which="both", alpha=0.3)
    _save(fig, path)


def _zeros(ss):
    import control
    return np.asarray(control.zeros(ss.to_control()))


def _fig_pz(d, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 5))
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), "k-", lw=0.5)
    p, z = d.G.poles(), _zeros(d.G)
    ax.plot(p.real, p.imag, "x", label="poles")
    ax.plot(z.real, z.imag, "o", mfc="none", label="zeros")
    lim = max(1.2, float(np.max(np.abs(np.concatenate([p, z])))) * 1.05 if len(z) else 1.2)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("secondary path, z-plane")
    _save(fig, path)


def _fig_transmissibility(d, theta, path):
    plt = _plt()
    f = _freqs(d)
    S0 = youla.sensitivity(d.G, d.central, d.basis, d.Fz, np.zeros(d.basis.n_q), f)
    S1 = youla.sensitivity(d.G, d.central, d.basis, d.Fz, theta, f)
    P = d.plant.primary.freqresp(f) if d.plant.primary is not None else np.ones_like(f)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].semilogx(f, 20 * np.log10(np.abs(P)), "k", label="open loop (passive)")
    ax[0].semilogx(f, 20 * np.log10(np.abs(P * S0)), "--", label="with the LQG loop")
    ax[0].semilogx(f, 20 * np.log10(np.abs(P * S1)), label="with the adaptive loop converged")
    ax[0].set_ylabel("primary path (dB)")
    ax[0].legend(fontsize=8)
    ax[1].semilogx(f, 20 * np.log10(np.abs(S0)), "--", label="S, LQG loop")
    ax[1].semilogx(f, 20 * np.log10(np.abs(S1)), label="S, adaptive loop converged")
    ax[1].axhline(6.0, color="r", lw=0.5)
    ax[1].set_ylabel("sensitivity (dB)")
    ax[1].set_xlabel("frequency (Hz)")
    ax[1].legend(fontsize=8)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    _save(fig, path)
    return f, S0, S1


def _margins(f, S):
    """Gain, phase and modulus margins of the loop L = 1/S - 1 (S = 1/(1 + L)) from its
    frequency response on the grid f. By hand: control.stability_margins on an FRD reports the
    phase margin with the phase wrapped (-145 deg where the loop has +145 deg)."""
    L = 1.0 / S - 1.0
    mag, ph = np.abs(L), np.angle(L)   # ph in (-pi, pi]: the distance to -1 is pi - |ph|
    pm = gm = None
    cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    if len(cross):
        pm = float(np.degrees(np.min(np.pi - np.abs(ph[cross]))))
    pc = np.nonzero((np.abs(np.diff(np.unwrap(ph) // np.pi)) > 0) & (np.abs(ph[:-1]) > np.pi / 2))[0]
    pc = pc[mag[pc] < 1.0]   # the gain increase that reaches -1 (a loop with more gain there is
    if len(pc):              # conditionally stable: the modulus margin is the figure to read)
        gm = float(-20 * np.log10(np.max(mag[pc])))
    return {"gain_margin_db": gm, "phase_margin_deg": pm,
            "modulus_margin": float(1.0 / np.max(np.abs(S))),
            "sensitivity_peak_db": float(20 * np.log10(np.max(np.abs(S)))),
            "sensitivity_peak_hz": float(f[int(np.argmax(np.abs(S)))])}


def _fig_time(r, path, title):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(r.t, r.e_off, "k", lw=0.5, label="regulator off")
    ax.plot(r.t, r.e, "r", lw=0.5, label="regulator on")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("residual (V)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper right")
    _save(fig, path)


def _fig_psd(r, path, title):
    plt = _plt()
    sc, fs = r.scenario, r.fs
    n_seg = int(round(sc.segment_s * fs))
    settle = int(round(min(sc.settle_s, 0.5 * sc.segment_s) * fs))
    f, P_on = sim._welch(r.e[settle:n_seg], fs)
    _, P_off = sim._welch(r.e_off[settle:n_seg], fs)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(f, 10 * np.log10(P_off), "k", lw=0.7, label="regulator off")
    ax.plot(f, 10 * np.log10(P_on), "r", lw=0.7, label="regulator on")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("PSD (dB V^2/Hz)")
    ax.set_xlim(0, 0.5 * fs)
    ax.set_title(title + " (first segment, steady state)")
    ax.legend(fontsize=8)
    _save(fig, path)


def _fig_theta(r, path, title):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(r.t, r.theta, lw=0.7)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("theta")
    ax.set_title(title)
    _save(fig, path)


# -- the report ---------------------------------------------------------------------------

def _table(header, rows):
    return {"header": header, "rows": rows}


def _md_table(t):
    out = ["| " + " | ".join(t["header"]) + " |", "|" + "---|" * len(t["header"])]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in t["rows"]]
    return "\n".join(out)


def _html_table(t):
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in t["header"])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in t["rows"])
    return f"<table><tr>{h}</tr>{body}</table>"


def _table1(name, metrics):
    paper = PAPER_TABLE1.get(name, [])
    rows = []
    for i, s in enumerate(metrics["segments"]):
        p = paper[i] if i < len(paper) else None
        rows.append([", ".join(f"{t:g}" for t in s["tones_hz"]), f"{s['sigma_on']:.4f}", f"{s['sigma_off']:.4f}",
                     f"{s['attenuation_db']:.2f}", f"{s['min_tone_suppression_db']:.1f}",
                     f"{s['max_amplification_db']:.1f}", f"{s['response_time_s']:.3f}",
                     f"{p[0]:.4f} / {p[1]:.4f} / {p[2]:.2f}" if p else "-"])
    return _table(["tones (Hz)", "on (sigma, V)", "off (sigma, V)", "20 lg(On/Off) (dB)", "min tone suppression (dB)",
                   "max amplification (dB)", "response (s)", "the paper: on / off / dB"], rows)


def build(design, outdir, segment_s=None, progress=True, bases=("delay", "spaced_delay", "laguerre", "kautz"), hinf=True):
    """Write report.html, report.md, report.json and the PNG figures into ``outdir``
    (written beside it and swapped in whole, ykgen.outputs; ``outdir`` must be new, empty or
    an unchanged earlier report). ``segment_s`` shortens every
    scenario segment (quick reports and tests)."""
    from .outputs import staged_dir
    prog = Progress(progress)
    with staged_dir(outdir, "report", "the report", {"design": design.name}) as tmp:
        doc = _build(design, tmp, segment_s, prog, bases, hinf)
    return doc


TOLERANCE_SCALES = (("frequency", (0.9, 0.95, 0.98, 0.99, 1.01, 1.02, 1.05, 1.1)),
                    ("damping", (0.3, 0.5, 0.9, 1.1, 2.0, 3.0)))


def _tolerance_table(d, theta, doc):
    from .plant import perturbed
    from .youla import frozen_loop_radius

    rows, rec = [], []
    zero = np.zeros(d.basis.n_q)
    for kind, scales in TOLERANCE_SCALES:
        for s in scales:
            G = perturbed(d.G, s, 1.0) if kind == "frequency" else perturbed(d.G, 1.0, s)
            r0 = frozen_loop_radius(G, d.central, d.basis, d.Fz, zero)
            r1 = frozen_loop_radius(G, d.central, d.basis, d.Fz, np.asarray(theta, float))
            rec.append({"perturbation": kind, "scale": s, "central_radius": r0, "converged_radius": r1})
            rows.append([f"{kind} x{s:g}", f"{r0:.5f}{'' if r0 < 1 else ' (unstable)'}",
                         f"{r1:.5f}{'' if r1 < 1 else ' (unstable)'}"])
    doc["tolerance"] = rec
    return _table(["true plant", "central loop (theta = 0)", "theta frozen, converged"], rows)


def _build(d, out, segment_s, prog, bases, hinf):
    sections = []   # (title, [items]); an item is ("p", text) | ("img", file, caption) | ("table", t)
    doc = {"design": d.name, "plant": d.plant.name, "sample_rate_hz": d.plant.fs, "precision": d.precision,
           "scenarios": {}, "bases": {}, "precisions": {}, "hinf": None, "figures": []}

    def img(name, caption):
        doc["figures"].append(name)
        return ("img", name, caption)

    # the plant
    _fig_bode(d, out / "plant_bode.png")
    _fig_pz(d, out / "plant_pz.png")
    from .realization import modal_form
    m = modal_form(d.G.A, [d.G.B])
    cond = float(np.linalg.cond(m.T))
    poles = d.G.poles()
    zeros = _zeros(d.G)
    nmp = int(np.sum(np.abs(zeros) > 1.0 + 1e-9))
    doc["plant_info"] = {"order": d.G.n, "max_pole_radius": float(np.max(np.abs(poles))),
                         "non_minimum_phase_zeros": nmp, "realization": d.realization,
                         "modal_transform_condition": cond}
    sections.append(("The plant", [
        ("p", f"{d.plant.name}: order {d.G.n}, sampled at {d.plant.fs:g} Hz; largest pole radius "
              f"{np.max(np.abs(poles)):.6f}; {nmp} zeros outside the unit circle (non-minimum phase). "
              f"Realization of the regulator: {d.realization}; the condition number of the plant's modal "
              f"transform is {cond:.3g}."),
        img("plant_bode.png", "Bode diagram of the secondary and primary paths (the paper's Fig. 8)"),
        img("plant_pz.png", "Poles and zeros of the secondary path")]))

    # the scenarios, float32 (the design's precision) first
    runs = {}
    for name in sim.scenario_names(d):
        sc = _shorten(sim.scenario(d, name), segment_s)
        r = _run(d, sc, d.precision, prog, f"{name} ({d.precision})")
        runs[name] = r
        doc["scenarios"][name] = r.metrics
    first = runs[sim.scenario_names(d)[0]]
    theta_conv = first.theta[-1]

    # the central controller
    f, S0, S1 = _fig_transmissibility(d, theta_conv, out / "transmissibility.png")
    mg0, mg1 = _margins(f, S0), _margins(f, S1)
    doc["margins"] = {"lqg": mg0, "adaptive": mg1}
    fmt = lambda v, u: "-" if v is None else f"{v:.2f}{u}"  # noqa: E731
    sections.append(("The central controller and the converged loop", [
        ("p", f"LQG central controller: reference model at {d.central.ref_frequency_hz:.2f} Hz; the adaptive "
              f"loop converged is theta at the end of {sim.scenario_names(d)[0]}."),
        img("transmissibility.png", "Primary-path transmissibility open loop, with the LQG loop and with the "
                                    "adaptive loop converged (the paper's Fig. 12); the sensitivity function"),
        ("table", _table(["loop", "sensitivity peak", "at", "modulus margin", "gain margin", "phase margin"],
                         [["LQG", f"{mg0['sensitivity_peak_db']:.2f} dB", f"{mg0['sensitivity_peak_hz']:.0f} Hz",
                           f"{mg0['modulus_margin']:.3f}", fmt(mg0["gain_margin_db"], " dB"),
                           fmt(mg0["phase_margin_deg"], " deg")],
                          ["adaptive, converged", f"{mg1['sensitivity_peak_db']:.2f} dB",
                           f"{mg1['sensitivity_peak_hz']:.0f} Hz", f"{mg1['modulus_margin']:.3f}",
                           fmt(mg1["gain_margin_db"], " dB"), fmt(mg1["phase_margin_deg"], " deg")]])),
        ("p", "Model tolerance: the largest pole radius of each loop on true plants whose modal frequencies or "
              "dampings are scaled (the simulator's perturbation, docs/simulation.md), with theta = 0 (the central "
              "loop, and Q's own stable poles) and with theta frozen at its converged value "
              "(youla.frozen_loop_radius). Below 1: stable. The "
              "adaptive loop's theta moves with the disturbance, so benchmarks/bench_gipsa_spec.py judges "
              "whole runs; this table is the linear picture at one theta."),
        ("table", _tolerance_table(d, theta_conv, doc))]))

    for name, r in runs.items():
        _fig_time(r, out / f"{name}_time.png", f"{name}: residual")
        _fig_psd(r, out / f"{name}_psd.png", f"{name}: PSD")
        _fig_theta(r, out / f"{name}_theta.png", f"{name}: theta")
        sections.append((f"Scenario {name}", [
            ("p", f"{r.scenario.description or name}; sensor noise sigma {r.scenario.noise_std:g}; "
                  f"{r.scenario.segment_s:g} s a segment."),
            ("table", _table1(name, r.metrics)),
            img(f"{name}_time.png", "Residual, regulator off and on (the paper's Figs. 13 and 16)"),
            img(f"{name}_psd.png", "PSD, regulator off and on (Fig. 14)"),
            img(f"{name}_theta.png", "theta over time (Figs. 15 and 17)")]))

    # the Q basis compared, on the first scenario
    base_name = sim.scenario_names(d)[0]
    rows = []
    for kind in bases:
        if kind == d.basis.kind:
            r = first
        else:
            db = _with_basis(d, kind)
            r = _run(db, _shorten(sim.scenario(db, base_name), segment_s), d.precision, prog,
                     f"{base_name}, basis {kind}")
        s0 = r.metrics["segments"][0]
        doc["bases"][kind] = {"attenuation_db": s0["attenuation_db"], "max_abs_theta": r.metrics["max_abs_theta"],
                              "min_tone_suppression_db": s0["min_tone_suppression_db"],
                              "max_amplification_db": s0["max_amplification_db"]}
        label = kind + (" (the design's)" if kind == d.basis.kind else "")
        if r is not first and db.basis.n_q != d.basis.n_q:
            label += f" (n_q = {db.basis.n_q})"
        rows.append([label, f"{s0['attenuation_db']:.2f}",
                     f"{s0['min_tone_suppression_db']:.1f}", f"{s0['max_amplification_db']:.1f}",
                     f"{r.metrics['max_abs_theta']:.2f}"])
    sections.append((f"The Q basis ({base_name})", [
        ("table", _table(["basis", "20 lg(On/Off) (dB)", "min tone suppression (dB)", "max amplification (dB)",
                          "max |theta|"], rows))]))

    # float32 against float64
    other = "float64" if d.precision == "float32" else "float32"
    rows = []
    for name, r in runs.items():
        r2 = _run(d, _shorten(sim.scenario(d, name), segment_s), other, prog, f"{name} ({other})")
        doc["precisions"][name] = {d.precision: r.metrics, other: r2.metrics}
        for i, (a, b) in enumerate(zip(r.metrics["segments"], r2.metrics["segments"])):
            rows.append([f"{name} [{i}]", f"{a['attenuation_db']:.2f} / {b['attenuation_db']:.2f}",
                         f"{a['min_tone_suppression_db']:.1f} / {b['min_tone_suppression_db']:.1f}",
                         f"{a['max_amplification_db']:.1f} / {b['max_amplification_db']:.1f}"])
    sections.append((f"{d.precision} against {other}", [
        ("table", _table(["segment", f"20 lg(On/Off) {d.precision} / {other}", "min tone suppression",
                          "max amplification"], rows))]))

    # the H-infinity baseline
    items = [("p", "Left out on request.")]
    try:
        if not hinf:
            raise LookupError
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            K, gamma, order, full = hinf_baseline(d)
        sc = _shorten(sim.scenario(d, base_name), segment_s)
        sc.faults = []
        rh = _run(d, sc, "float64", prog, f"{base_name}, H-infinity", regulator=LTIRegulator(K, d.basis.n_q))
        hs, ad = rh.metrics["segments"][0], first.metrics["segments"][0]
        doc["hinf"] = {"gamma": gamma, "model_order": order, "full_order": full, "metrics": rh.metrics}
        _fig_time(rh, out / "hinf_time.png", f"{base_name}: residual with the H-infinity controller")
        _fig_psd(rh, out / "hinf_psd.png", f"{base_name}: PSD with the H-infinity controller")
        items = [
            ("p", f"H-infinity controller from the weights of the paper's eqs. (30)-(31) (augw, hinfsyn; "
                  f"gamma = {gamma:.3f}; model order {order} of {full}, with the one-sample computation delay). "
                  "The paper: about 10 dB of attenuation against more than 20 dB for the adaptive regulator."),
            ("table", _table(["controller", "20 lg(On/Off) (dB)", "min tone suppression (dB)", "max amplification (dB)"],
                             [["H-infinity", f"{hs['attenuation_db']:.2f}", f"{hs['min_tone_suppression_db']:.1f}",
                               f"{hs['max_amplification_db']:.1f}"],
                              ["adaptive (this design)", f"{ad['attenuation_db']:.2f}",
                               f"{ad['min_tone_suppression_db']:.1f}", f"{ad['max_amplification_db']:.1f}"]])),
            img("hinf_time.png", "Residual with the H-infinity controller (the paper's Fig. 10)"),
            img("hinf_psd.png", "PSD with the H-infinity controller (Fig. 11)")]
    except LookupError:
        pass
    except ImportError:
        items = [("p", "slycot is not installed (pip install slycot), so the H-infinity baseline is left out.")]
    except Exception as e:  # noqa: BLE001  (a plant the paper's weights do not fit: say so, keep the rest)
        msg = e.problem if isinstance(e, YkgenError) else f"{e.__class__.__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
        items = [("p", f"The H-infinity synthesis failed for this plant ({msg}).")]
        doc["hinf"] = {"error": msg}
    sections.append(("The H-infinity baseline (the paper's Section 4.2)", items))

    _write_pages(d, out, sections)
    (out / "report.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    return doc


def _with_basis(d, kind):
    """The same design with another Q basis (designs given in Python, with no file to reload).
    Kautz functions come in pairs: an odd n_q is rounded up for that row."""
    from .design import build
    cfg = copy.deepcopy(d.config)
    cfg["youla"]["basis"] = kind
    if kind == "kautz" and cfg["youla"]["n_q"] % 2:
        cfg["youla"]["n_q"] += 1
    return build(cfg, plant=d.plant)


def _write_pages(d, out, sections):
    md = [f"# ykgen design report: {d.name}", "",
          f"Plant {d.plant.name}, {d.plant.fs:g} Hz, {d.precision}. Figures are PNG files beside this page.", ""]
    body = []
    for title, items in sections:
        md += [f"## {title}", ""]
        body.append(f"<h2>{html.escape(title)}</h2>")
        for it in items:
            if it[0] == "p":
                md += [it[1], ""]
                body.append(f"<p>{html.escape(it[1])}</p>")
            elif it[0] == "img":
                md += [f"![{it[2]}]({it[1]})", "", f"*{it[2]}*", ""]
                body.append(f'<figure><img src="{html.escape(it[1])}" alt="{html.escape(it[2])}">'
                            f"<figcaption>{html.escape(it[2])}</figcaption></figure>")
            else:
                md += [_md_table(it[1]), ""]
                body.append(_html_table(it[1]))
    (out / "report.md").write_text("\n".join(md) + "\n")
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;padding:0.2em 0.6em}"
             "img{max-width:100%}figcaption{font-size:90%;color:#444}")
    page = (f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>ykgen report: {html.escape(d.name)}</title>"
            f"<style>{style}</style></head><body><h1>ykgen design report: {html.escape(d.name)}</h1>"
            f"<p>Plant {html.escape(d.plant.name)}, {d.plant.fs:g} Hz, {d.precision}.</p>"
            + "".join(body) + "</body></html>\n")
    (out / "report.html").write_text(page)
