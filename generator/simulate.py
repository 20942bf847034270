"""Closed-loop simulation: a true plant (which may differ from the design model), the primary
path, multi-tone disturbances with step changes, white sensor noise, ADC and DAC quantization,
actuator saturation; and the metrics of the paper's Table 1.

Metric definitions (docs/simulation.md):
- steady-state window of a segment: from ``settle_s`` after its start to its end;
- sigma_on / sigma_off: standard deviation of the residual over that window, regulator on /
  off (off: no command at all), with the same disturbance and noise sequences;
  attenuation_db = 20 lg(sigma_on / sigma_off) (Table 1's last row);
- tone suppression: Welch PSD (Hann, ~1 Hz bins) over the window; at each tone the bin of the
  off-run's peak within +/- 2 bins; suppression = 10 lg(P_off / P_on) at that bin;
- largest amplification: max over bins above 2 Hz of 10 lg(P_on / P_off);
- response time after a change: the time from the change until the residual's RMS over a
  centred 50 ms window falls to and stays below 2 x the segment's steady-state sigma_on.
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from .errors import YkgenError
from .plant import perturbed
from .reference import Regulator


@dataclass
class Scenario:
    name: str
    segments: list            # list of tone lists (Hz), one per segment
    segment_s: float          # duration of each segment
    amplitude: float          # per tone, at the output or at the primary input
    amplitude_at: str = "output"
    noise_std: float = 0.0
    settle_s: float = 2.0
    seed: int = 1
    adc_bits: int = 0
    adc_full_scale: float = 10.0
    dac_bits: int = 0
    dac_full_scale: float = 10.0
    plant_frequency_scale: float = 1.0
    description: str = ""

    @property
    def duration_s(self):
        return self.segment_s * len(self.segments)


BUILTIN = {
    "case1": ([[35.0, 70.0, 105.0]], 10.0, "the paper's case one: 35, 70 and 105 Hz"),
    "case2": ([[60.0, 65.0], [40.0, 55.0], [55.0, 60.0]], 5.0,
              "the paper's case two: [60, 65] -> [40, 55] -> [55, 60] Hz, 5 s each"),
}


def scenario_names(design):
    return list(BUILTIN) + [n for n in design.config.get("scenarios", {}) if n not in BUILTIN]


def scenario(design, name):
    s = design.config["simulation"]
    user = design.config.get("scenarios", {})
    if name in user:
        u = user[name]
        segs = [list(map(float, x)) for x in u["segments"]]
        seg_s = float(u.get("duration_s", 5.0 * len(segs))) / len(segs)
        desc = f"user scenario {name}"
        amp = float(u.get("amplitude", s["tone_amplitude"]))
        noise = float(u.get("noise_std", s["noise_std"]))
        settle = float(u.get("settle_s", min(2.0, seg_s / 2)))
    elif name in BUILTIN:
        segs, seg_s, desc = BUILTIN[name]
        amp, noise, settle = s["tone_amplitude"], s["noise_std"], 2.0
    else:
        raise YkgenError(f"unknown scenario '{name}'; known: {', '.join(scenario_names(design))}")
    nyq = 0.5 * design.plant.fs
    for seg in segs:
        for f in seg:
            if f >= nyq:
                raise YkgenError(f"scenario '{name}': tone {f:g} Hz is above the Nyquist frequency {nyq:g} Hz")
    return Scenario(name, segs, seg_s, amp, s["amplitude_at"], noise, settle, s["seed"],
                    s["adc_bits"], s["adc_full_scale"], s["dac_bits"], s["dac_full_scale"],
                    s["plant_frequency_scale"], desc)


def disturbance(design, sc):
    """w_d at the sensor, from the tones through the primary path (or directly when the design
    has no primary path). Phases continue across segment changes."""
    pl = design.plant
    fs = pl.fs
    n_seg = int(round(sc.segment_s * fs))
    rng = np.random.default_rng(sc.seed)
    src = np.zeros(n_seg * len(sc.segments))
    k = np.arange(n_seg)
    phase = {}
    for i, seg in enumerate(sc.segments):
        for f in seg:
            ph = phase.setdefault(f, rng.uniform(0, 2 * np.pi))
            amp = sc.amplitude
            if sc.amplitude_at == "output" and pl.primary is not None:
                amp = amp / abs(pl.primary.freqresp(f)[0])
            src[i * n_seg:(i + 1) * n_seg] += amp * np.sin(2 * np.pi * f * (k + i * n_seg) / fs + ph)
    if pl.primary is None:
        return src
    return filter_ss(perturbed(pl.primary, sc.plant_frequency_scale), src)


def filter_ss(ss, u):
    """The response of a strictly proper model to the input sequence u (zero initial state),
    as a parallel sum of its modes, each a second- or first-order lfilter (fast and well
    conditioned, unlike one high-order transfer function)."""
    from .realization import modal_form
    m = modal_form(ss.A, [ss.B])
    b, c = m.to_modal(ss.B), m.from_modal(ss.C)
    blocks = [slice(2 * i, 2 * i + 2) for i in range(m.n_pairs)]
    k = 2 * m.n_pairs
    blocks += [slice(k + i, k + i + 1) for i in range(m.n_real)]
    if m.n_dense:
        blocks.append(slice(k + m.n_real, m.n))
    y = np.zeros(len(u))
    for sl in blocks:
        num, den = scipy.signal.ss2tf(m.A[sl, sl], b[sl].reshape(-1, 1), c[sl].reshape(1, -1), [[0.0]])
        y += scipy.signal.lfilter(np.ravel(num), np.ravel(den), u)
    return y


@dataclass
class Run:
    t: np.ndarray
    e: np.ndarray          # residual, regulator on
    e_off: np.ndarray      # residual, regulator off
    u: np.ndarray
    theta: np.ndarray      # (samples, n_q)
    scenario: Scenario
    fs: float
    metrics: dict = field(default_factory=dict)


def run(design, sc, precision=None, record_states=False, on_sample=None, regulator=None):
    """Simulate the scenario with the regulator on and off; returns a Run with metrics.
    ``on_sample(k, y, reg)``, if given, is called after each update with the measurement the
    regulator consumed (after the ADC), e.g. to run a compiled regulator in lockstep.
    ``regulator``: a fresh reference Regulator to use (default: one built from the design)."""
    precision = precision or design.precision
    from .design import coefficients
    reg = regulator if regulator is not None else Regulator(coefficients(design), precision)
    wd = disturbance(design, sc)
    n = wd.shape[0]
    rng = np.random.default_rng(sc.seed + 1000)
    noise = sc.noise_std * rng.standard_normal(n)
    G = perturbed(design.G, sc.plant_frequency_scale)
    A, B, C = G.A, G.B, G.C
    x = np.zeros(G.n)
    e = np.empty(n)
    u_log = np.empty(n)
    th = np.empty((n, design.basis.n_q))
    adc_b, adc_fs, dac_b, dac_fs = sc.adc_bits, sc.adc_full_scale, sc.dac_bits, sc.dac_full_scale
    lsb_a = 2.0 * adc_fs / 2 ** adc_b if adc_b else 0.0
    lsb_d = 2.0 * dac_fs / 2 ** dac_b if dac_b else 0.0
    states = [] if record_states else None
    for k in range(n):
        u = float(reg.output())
        if lsb_d:
            u = min(max(round(u / lsb_d) * lsb_d, -dac_fs), dac_fs - lsb_d)
        y = float(C @ x) + wd[k] + noise[k]
        e[k] = y
        if lsb_a:
            y = min(max(round(y / lsb_a) * lsb_a, -adc_fs), adc_fs - lsb_a)
        reg.update(y)
        if on_sample is not None:
            on_sample(k, y, reg)
        x = A @ x + B * u
        u_log[k] = u
        th[k] = reg.theta
        if record_states:
            states.append(reg.state())
    e_off = wd + noise
    r = Run(np.arange(n) / design.plant.fs, e, e_off, u_log, th, sc, design.plant.fs)
    r.metrics = metrics(r)
    if record_states:
        r.states = states
    return r


def _welch(x, fs):
    nper = int(2 ** np.floor(np.log2(fs)))  # ~1 Hz bins
    nper = min(nper, len(x))
    return scipy.signal.welch(x, fs, window="hann", nperseg=nper, detrend="constant")


def metrics(r):
    sc, fs = r.scenario, r.fs
    n_seg = int(round(sc.segment_s * fs))
    settle = int(round(min(sc.settle_s, 0.5 * sc.segment_s) * fs))
    segs = []
    win = max(3, int(round(0.05 * fs)))
    for i, tones in enumerate(sc.segments):
        a, b = i * n_seg, (i + 1) * n_seg
        on, off = r.e[a + settle:b], r.e_off[a + settle:b]
        s_on, s_off = float(np.std(on)), float(np.std(off))
        f, P_on = _welch(on, fs)
        _, P_off = _welch(off, fs)
        df = f[1] - f[0]
        supp = {}
        for tone in tones:
            j0 = int(round(tone / df))
            js = np.arange(max(1, j0 - 2), min(len(f), j0 + 3))
            j = js[np.argmax(P_off[js])]
            supp[f"{tone:g}"] = float(10 * np.log10(P_off[j] / P_on[j]))
        mask = f > 2.0
        ratio = 10 * np.log10(P_on[mask] / P_off[mask])
        jmax = int(np.argmax(ratio))
        # Response time: centred moving RMS over 50 ms.
        seg = r.e[a:b]
        ms = np.convolve(seg ** 2, np.ones(win) / win, mode="same")
        rms = np.sqrt(ms)
        thr = 2.0 * s_on
        above = np.nonzero(rms[: len(rms) - win // 2] > thr)[0]
        resp = 0.0 if len(above) == 0 else float((above[-1] + 1) / fs)
        segs.append({
            "tones_hz": tones, "start_s": a / fs, "sigma_on": s_on, "sigma_off": s_off,
            "attenuation_db": float(20 * np.log10(s_on / s_off)),
            "tone_suppression_db": supp, "min_tone_suppression_db": float(min(supp.values())),
            "max_amplification_db": float(ratio[jmax]),
            "max_amplification_hz": float(f[mask][jmax]),
            "response_time_s": resp,
        })
    th = r.theta
    return {
        "scenario": sc.name, "precision": None, "segments": segs,
        "max_abs_theta": float(np.max(np.abs(th))) if th.size else 0.0,
        "max_abs_u": float(np.max(np.abs(r.u))),
        "noise_std": sc.noise_std,
    }
