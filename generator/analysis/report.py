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
from ..design import youla
from ..errors import YkgenError
from .. import libm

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


def _run(d, sc, precision, progress, label, regulator=None, make=None):
    """One run with the progress bar; ``make()`` gives each fresh regulator (the compiled C),
    ``regulator`` the one of a single run (the reference's when neither is given)."""
    n = int(round(sc.duration_s * d.plant.fs))
    if regulator is None and make is not None:
        regulator = make()
    if sc.faults:
        r = sim.fault_run(d, sc, precision, on_sample=progress.runner(label, n), regulator=regulator,
                          make_regulator=make)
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
# Each _fig_* builds its figure and returns it (tests inspect the matplotlib objects); with a
# path it also writes the PNG and closes the figure (a closed Figure keeps its axes and lines).
# Marker lines carry a gid: "tone" (a tone of the segment, in the PSD) and "segment_change".

#: theta's legend: every theta_i up to this many; above it the largest THETA_LABELLED by peak
#: |theta| are labelled and the others drawn thin and grey under one "other" entry.
THETA_LEGEND_MAX = 10
THETA_LABELLED = 6


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path):
    if path is None:
        return fig
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    _plt().close(fig)
    return fig


def _freqs(d):
    return libm.geomspace(1.0, 0.5 * d.plant.fs * 0.999, 1200)


#: The unit of the primary path's source where the built-in plant's model says it (the strut:
#: the vibration generator's force on the base plate, plant.strut); unknown otherwise.
_SOURCE_UNITS = {"strut": "N"}


def _units(d):
    """{"u": command, "y": sensor, "src": disturbance source} units, None where unknown: the
    plant's own attributes, else the design file's [plant] input_unit / output_unit, else the
    built-in plant's (emit.BUILTIN_UNITS)."""
    from ..codegen.emit import BUILTIN_UNITS
    p, cfg = d.plant, (d.config or {}).get("plant", {}) or {}
    u0, y0 = BUILTIN_UNITS.get(p.name, (None, None))
    return {"u": getattr(p, "input_unit", None) or cfg.get("input_unit") or u0,
            "y": getattr(p, "output_unit", None) or cfg.get("output_unit") or y0,
            "src": getattr(p, "disturbance_unit", None) or _SOURCE_UNITS.get(p.name)}


def _per(num, den):
    """'V/N' for a gain's unit; None when either is unknown."""
    return f"{num}/{den}" if num and den else None


def _mark_segments(ax, sc):
    for k in range(1, len(sc.segments)):
        ax.axvline(k * sc.segment_s, color="0.4", ls="--", lw=0.8, gid="segment_change")


def _fig_bode(d, path=None):
    """One column a path (their units differ): the secondary path, command -> sensor, and the
    primary path, disturbance source -> sensor; magnitude above, phase below."""
    plt = _plt()
    f = _freqs(d)
    un = _units(d)
    paths = [(d.plant.secondary, "secondary", "G", "secondary path: command", un["u"], "#1f77b4")]
    if d.plant.primary is not None:
        paths.append((d.plant.primary, "primary", "P", "primary path: disturbance source", un["src"], "#d62728"))
    fig, ax = plt.subplots(2, len(paths), figsize=(5.2 * len(paths), 5.2), sharex=True, squeeze=False)
    for j, (ss, gid, sym, what, unit_in, color) in enumerate(paths):
        h = ss.freqresp(f)
        a0, a1 = ax[0, j], ax[1, j]
        a0.semilogx(f, 20 * np.log10(np.abs(h)), color=color, gid=gid, label=f"{gid} path")
        a1.semilogx(f, np.degrees(np.unwrap(np.angle(h))), color=color, gid=gid, label=f"{gid} path")
        per = _per(un["y"], unit_in)
        a0.set_ylabel(f"|{sym}| (dB re 1 {per})" if per else f"|{sym}| (dB)")
        a1.set_ylabel(f"phase of {sym} (deg)")
        a1.set_xlabel("frequency (Hz)")
        yu = f" ({un['y']})" if un["y"] else ""
        a0.set_title(f"{what}{f' ({unit_in})' if unit_in else ''} -> sensor{yu}", fontsize=9)
        for a in (a0, a1):
            a.grid(True, which="both", alpha=0.3)
            a.set_xlim(f[0], f[-1])
    return _save(fig, path)


def _zeros(ss):
    import control
    return np.asarray(control.zeros(ss.to_control()))


def _pz_zoom_window(p, z):
    """The window of the zoom panel: the poles near z = 1 (angle below pi/4) of radius above
    0.99, else the largest-radius one there, with z = 1 itself; the zeros in that box and a
    margin. Returns (re_lo, re_hi, im_lo, im_hi), re_lo > 0 and re_hi <= 1.1."""
    near = p[(np.abs(np.angle(p)) < np.pi / 4) & (np.abs(p) > 0.1)]
    if len(near) == 0:
        return 0.7, 1.05, -0.35, 0.35
    sel = near[np.abs(near) > 0.99]
    if len(sel) == 0:
        sel = near[np.abs(near) >= np.max(np.abs(near)) - 1e-12]
    re = np.concatenate([sel.real, [1.0]])
    im = float(np.max(np.abs(sel.imag)))
    lo, hi = float(re.min()), float(re.max())
    dx, dy = hi - lo, 2 * im
    px, py = max(0.15 * dx, 0.08 * dy, 2e-3), max(0.15 * dy, 2e-3)
    return max(lo - px, 0.02), min(hi + px, 1.1), -(im + py), im + py


def _fig_pz(d, path=None):
    """The z-plane of the secondary path, whole, and zoomed onto the lightly damped poles near
    z = 1 (each labelled with its frequency and damping)."""
    plt = _plt()
    fs = d.plant.fs
    fig, (ax, az) = plt.subplots(1, 2, figsize=(10, 4.8))
    t = np.linspace(0, 2 * np.pi, 2000)
    p, z = d.G.poles(), _zeros(d.G)
    for a in (ax, az):
        a.plot(np.cos(t), np.sin(t), "k-", lw=0.6, gid="unit_circle", label="unit circle")
        a.plot(p.real, p.imag, "x", color="#1f77b4", ms=7, label="poles")
        a.plot(z.real, z.imag, "o", mfc="none", color="#ff7f0e", label="zeros")
        a.axhline(0, color="0.7", lw=0.5)
        a.axvline(0, color="0.7", lw=0.5)
        a.set_xlabel("Re z")
        a.set_ylabel("Im z")
        a.grid(True, alpha=0.3)
    # zeros far outside (gipsa: -6.5) would shrink the circle to a dot: they are listed instead
    allr = np.abs(np.concatenate([p, z]))
    lim = max(1.2, 1.05 * float(np.max(allr[allr <= 1.6], initial=0.0)))
    far = z[np.abs(z) > lim]
    if len(far):
        ax.text(0.02, 0.02, "off the axes: zeros at " + ", ".join(f"{q.real:.3g}" + (f"{q.imag:+.3g}j" if q.imag else "")
                                                                 for q in far[:4]) + (" ..." if len(far) > 4 else ""),
                transform=ax.transAxes, fontsize=7, color="#ff7f0e")
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("secondary path, z-plane")
    x0, x1, y0, y1 = _pz_zoom_window(p, z)
    az.set_xlim(x0, x1)
    az.set_ylim(y0, y1)
    from matplotlib.patches import Rectangle
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="0.3", ls=":", lw=0.8))
    for q in p:
        if q.imag > 0 and x0 <= q.real <= x1 and y0 <= q.imag <= y1:   # the complex modes
            s = np.log(q) * fs
            fq, zeta = abs(s) / (2 * np.pi), -s.real / abs(s)
            az.annotate(f"{fq:.3g} Hz, ζ {zeta:.2g}", (q.real, q.imag), xytext=(4, 4),
                        textcoords="offset points", fontsize=7, color="#1f77b4")
    az.set_title("zoom: the lightly damped poles near z = 1", fontsize=10)
    return _save(fig, path)


def _fig_transmissibility(d, theta, path=None):
    """Returns (f, S0, S1, fig): the grid and the sensitivity functions for the margins."""
    plt = _plt()
    f = _freqs(d)
    un = _units(d)
    S0 = youla.sensitivity(d.G, d.central, d.basis, d.Fz, np.zeros(d.basis.n_q), f)
    S1 = youla.sensitivity(d.G, d.central, d.basis, d.Fz, theta, f)
    has_p = d.plant.primary is not None
    P = d.plant.primary.freqresp(f) if has_p else np.ones_like(f)
    fig, ax = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    ax[0].semilogx(f, 20 * np.log10(np.abs(P)), "k", label="open loop (passive)")
    ax[0].semilogx(f, 20 * np.log10(np.abs(P * S0)), "--", label="with the LQG loop")
    ax[0].semilogx(f, 20 * np.log10(np.abs(P * S1)), label="with the adaptive loop converged")
    per = _per(un["y"], un["src"]) if has_p else None
    ax[0].set_ylabel(("disturbance -> sensor" if has_p else "|S| (no primary path)")
                     + (f" (dB re 1 {per})" if per else " (dB)"))
    ax[0].set_title("primary-path transmissibility" if has_p else "transmissibility (no primary path: S alone)",
                    fontsize=10)
    ax[0].legend(fontsize=8)
    ax[1].semilogx(f, 20 * np.log10(np.abs(S0)), "--", label="S, LQG loop")
    ax[1].semilogx(f, 20 * np.log10(np.abs(S1)), label="S, adaptive loop converged")
    ax[1].axhline(6.0, color="r", lw=0.5, label="+6 dB")
    ax[1].set_ylabel("sensitivity |S| (dB)")
    ax[1].set_xlabel("frequency (Hz)")
    ax[1].legend(fontsize=8)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.set_xlim(f[0], f[-1])
    return f, S0, S1, _save(fig, path)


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


def _fig_time(r, path=None, title="", unit=None):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(r.t, r.e_off, "k", lw=0.5, label="regulator off")
    ax.plot(r.t, r.e, "r", lw=0.5, label="regulator on")
    _mark_segments(ax, r.scenario)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"residual ({unit})" if unit else "residual (sensor units)")
    ax.set_xlim(r.t[0], r.t[-1])
    ax.set_title(title + (" (dashed: segment changes)" if len(r.scenario.segments) > 1 else ""))
    ax.legend(fontsize=8, loc="upper right")
    return _save(fig, path)


def _fig_psd(r, path=None, title="", unit=None):
    """One row a segment, over the steady-state window of the metrics (simulate.metrics: from
    settle_s, at most half the segment, after the segment's start to its end): the whole band on
    a log axis, and the tone band (0.7 x the lowest to 1.3 x the highest tone) on a linear axis
    with each tone marked."""
    plt = _plt()
    sc, fs = r.scenario, r.fs
    n_seg = int(round(sc.segment_s * fs))
    settle = int(round(min(sc.settle_s, 0.5 * sc.segment_s) * fs))
    segs = r.metrics.get("segments", []) if r.metrics else []
    n = len(sc.segments)
    fig, axes = plt.subplots(n, 2, figsize=(10, 0.6 + 2.6 * n), squeeze=False,
                             gridspec_kw={"width_ratios": [1.15, 1]})
    ylab = f"PSD (dB {unit}²/Hz)" if unit else "PSD (dB re 1 unit²/Hz)"
    for i, tones in enumerate(sc.segments):
        a, b = i * n_seg + settle, min((i + 1) * n_seg, len(r.e))
        f, P_on = sim._welch(r.e[a:b], fs)
        _, P_off = sim._welch(r.e_off[a:b], fs)
        L_on, L_off = 10 * np.log10(P_on), 10 * np.log10(P_off)
        af, az = axes[i]
        tz = ", ".join(f"{t:g}" for t in tones)
        att = f"; 20 lg(On/Off) {segs[i]['attenuation_db']:.1f} dB" if i < len(segs) else ""
        af.semilogx(f[1:], L_off[1:], "k", lw=0.7, label="regulator off")
        af.semilogx(f[1:], L_on[1:], "r", lw=0.7, label="regulator on")
        af.set_xlim(f[1], 0.5 * fs)
        af.set_title(f"{title}, segment {i + 1}/{n}: tones {tz} Hz" if n > 1 else f"{title}: tones {tz} Hz",
                     fontsize=9)
        for t in tones:
            af.axvline(t, color="b", ls=":", lw=0.8, gid="tone")
        if tones:
            lo, hi = max(0.7 * min(tones), f[1]), min(1.3 * max(tones), 0.5 * fs)
            df = f[1] - f[0]
            m = (f >= lo - df) & (f <= hi + df)
            az.plot(f[m], L_off[m], "k", lw=0.8, label="regulator off")
            az.plot(f[m], L_on[m], "r", lw=0.8, label="regulator on")
            az.set_xlim(lo, hi)
            for t in tones:
                az.axvline(t, color="b", ls=":", lw=0.9, gid="tone")
                az.text(t, 0.98, f" {t:g} Hz", transform=az.get_xaxis_transform(), rotation=90,
                        va="top", ha="right", fontsize=7, color="b",
                        bbox={"fc": "white", "ec": "none", "alpha": 0.75, "pad": 0.5})
        else:
            az.text(0.5, 0.5, "no tones in this segment", transform=az.transAxes, ha="center")
        az.set_title(f"tone band, steady state {a / fs:.2f}-{b / fs:.2f} s{att}", fontsize=9)
        for ax in (af, az):
            ax.set_ylabel(ylab, fontsize=8)
            ax.grid(True, which="both", alpha=0.3)
        if i == n - 1:
            af.set_xlabel("frequency (Hz), log axis")
            az.set_xlabel("frequency (Hz)")
        if i == 0:
            af.legend(fontsize=7, loc="lower left")
    return _save(fig, path)


def _fig_theta(r, path=None, title=""):
    """theta_i over time, each labelled (THETA_LEGEND_MAX, THETA_LABELLED: the compact rule for
    a long theta), with the segment changes marked."""
    plt = _plt()
    th = np.asarray(r.theta)
    n_q = th.shape[1] if th.ndim == 2 else 0
    fig, ax = plt.subplots(figsize=(9, 3.4))
    if n_q <= THETA_LEGEND_MAX:
        labelled = range(n_q)
    else:
        labelled = sorted(np.argsort(-np.max(np.abs(th), axis=0))[:THETA_LABELLED])
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    named, rest = [], []
    for j in range(n_q):
        if j in labelled:
            named += ax.plot(r.t, th[:, j], lw=0.8, color=cycle[j % len(cycle)] if n_q <= len(cycle) else None,
                             label=rf"$\theta_{{{j}}}$")
        else:
            rest += ax.plot(r.t, th[:, j], lw=0.5, color="0.65", zorder=1)
    if rest:
        rest[0].set_label(f"the other {len(rest)}")
    _mark_segments(ax, r.scenario)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("theta")
    ax.set_xlim(r.t[0], r.t[-1])
    ax.set_title(title + (" (dashed: segment changes)" if len(r.scenario.segments) > 1 else ""))
    if n_q:
        ax.legend(handles=named + rest[:1], fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  handlelength=1.2, borderaxespad=0)
    return _save(fig, path)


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


def build(design, outdir, segment_s=None, progress=True, bases=("delay", "spaced_delay", "laguerre", "kautz"), hinf=True,
          fixed_point=True):
    """Write report.html, report.md, report.json and the PNG figures into ``outdir``
    (written beside it and swapped in whole, ykgen.outputs; ``outdir`` must be new, empty or
    an unchanged earlier report). ``segment_s`` shortens every
    scenario segment (quick reports and tests); ``fixed_point=False`` leaves the q31 column
    out (its range analysis takes about 13 s for a design it has not seen)."""
    from ..outputs import staged_dir
    prog = Progress(progress)
    with staged_dir(outdir, "report", "the report", {"design": design.name}) as tmp:
        doc = _build(design, tmp, segment_s, prog, bases, hinf, fixed_point)
    return doc


TOLERANCE_SCALES = (("frequency", (0.9, 0.95, 0.98, 0.99, 1.01, 1.02, 1.05, 1.1)),
                    ("damping", (0.3, 0.5, 0.9, 1.1, 2.0, 3.0)))


def _tolerance_table(d, theta, doc):
    from ..design.plant import perturbed
    from ..design.youla import frozen_loop_radius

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


def _build(d, out, segment_s, prog, bases, hinf, fixed_point=True):
    sections = []   # (title, [items]); an item is ("p", text) | ("img", file, caption) | ("table", t)
    doc = {"design": d.name, "plant": d.plant.name, "sample_rate_hz": d.plant.fs, "precision": d.precision,
           "scenarios": {}, "bases": {}, "precisions": {}, "hinf": None, "figures": []}

    def img(name, caption):
        doc["figures"].append(name)
        return ("img", name, caption)

    # the plant
    _fig_bode(d, out / "plant_bode.png")
    _fig_pz(d, out / "plant_pz.png")
    from ..design.realization import modal_form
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
        img("plant_bode.png", "Bode diagram of the secondary path (left) and the primary path (right), each on "
                              "its own axes (the paper's Fig. 8)"),
        img("plant_pz.png", "Poles and zeros of the secondary path; right: zoom onto the lightly damped poles "
                            "near z = 1")]))

    # the scenarios, float32 (the design's precision) first. Every run is the generated C
    # compiled on this host: the reference's bits (what `ykgen verify` proves), many times faster
    from ..codegen.verify import compiled
    make = compiled(d)
    runs = {}
    for name in sim.scenario_names(d):
        sc = _shorten(sim.scenario(d, name), segment_s)
        r = _run(d, sc, d.precision, prog, f"{name} ({d.precision})", make=make)
        runs[name] = r
        doc["scenarios"][name] = r.metrics
    first = runs[sim.scenario_names(d)[0]]
    theta_conv = first.theta[-1]

    # the central controller
    f, S0, S1, _ = _fig_transmissibility(d, theta_conv, out / "transmissibility.png")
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

    y_unit = _units(d)["y"]
    for name, r in runs.items():
        _fig_time(r, out / f"{name}_time.png", f"{name}: residual", y_unit)
        _fig_psd(r, out / f"{name}_psd.png", f"{name}: PSD", y_unit)
        _fig_theta(r, out / f"{name}_theta.png", f"{name}: theta")
        sections.append((f"Scenario {name}", [
            ("p", f"{r.scenario.description or name}; sensor noise sigma {r.scenario.noise_std:g}; "
                  f"{r.scenario.segment_s:g} s a segment."),
            ("table", _table1(name, r.metrics)),
            img(f"{name}_time.png", "Residual, regulator off and on (the paper's Figs. 13 and 16)"),
            img(f"{name}_psd.png", "PSD, regulator off and on, each segment's steady state: the whole band "
                                   "(log axis) and the tone band with the tones dotted (Fig. 14)"),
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
                     f"{base_name}, basis {kind}", make=compiled(db))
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

    # float32 against float64, and the fixed-point regulator (docs/fixed-point.md) beside them
    other = "float64" if d.precision == "float32" else "float32"
    make_other = compiled(d, other)
    q31 = compiled(d, "q31") if fixed_point else None
    rows = []
    for name, r in runs.items():
        sc = _shorten(sim.scenario(d, name), segment_s)
        r2 = _run(d, sc, other, prog, f"{name} ({other})", make=make_other)
        runs_p = [r.metrics, r2.metrics]
        doc["precisions"][name] = {d.precision: r.metrics, other: r2.metrics}
        if q31 is not None:
            r3 = _run(d, sc, "q31", prog, f"{name} (q31)", make=q31)
            doc["precisions"][name]["q31"] = r3.metrics
            runs_p.append(r3.metrics)
        for i, segs in enumerate(zip(*(m["segments"] for m in runs_p))):
            rows.append([f"{name} [{i}]", " / ".join(f"{x['attenuation_db']:.2f}" for x in segs),
                         " / ".join(f"{x['min_tone_suppression_db']:.1f}" for x in segs),
                         " / ".join(f"{x['max_amplification_db']:.1f}" for x in segs)])
    cols = f"{d.precision} / {other}" + (" / q31" if q31 is not None else "")
    sections.append((f"{d.precision} against {other}" + (" and q31" if q31 is not None else ""), [
        ("table", _table(["segment", f"20 lg(On/Off) {cols}", "min tone suppression",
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
        _fig_time(rh, out / "hinf_time.png", f"{base_name}: residual with the H-infinity controller",
                  _units(d)["y"])
        _fig_psd(rh, out / "hinf_psd.png", f"{base_name}: PSD, H-infinity controller", _units(d)["y"])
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
    from ..design.assembly import build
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
