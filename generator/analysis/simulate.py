"""Closed-loop simulation: a true plant (which may differ from the design model), the primary
path, multi-tone disturbances with step changes, white sensor noise, ADC and DAC quantization,
actuator saturation; and the metrics of the paper's Table 1.

Metric definitions (docs/simulation.md):
- steady-state window of a segment: from ``settle_s`` after its start to its end;
- sigma_on / sigma_off: standard deviation of the residual over that window, regulator on /
  off (off: no command at all), with the same disturbance and noise sequences;
  attenuation_db = 20 lg(sigma_on / sigma_off) (Table 1's last row);
- tone suppression: each tone's amplitude at its own frequency, from one Hann-weighted
  least-squares fit over the window of a constant and a cosine and sine at every tone of the
  segment (``tone_amplitudes``); suppression = 20 lg(A_off / A_on);
- largest amplification: max over bins above 2 Hz of 10 lg(P_on / P_off);
- response time after a change: the time from the change until the residual's RMS over a
  centred 50 ms window falls to and stays below 2 x the segment's steady-state sigma_on;
- recovery after a fault: the time t from the fault's end such that, for every 500 ms window
  starting t or later after it, the residual's RMS is no more than 1 dB above the fault-free
  twin run's RMS over the same window (same disturbance and noise sequences, no fault).
"""
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from ..config import MISMATCH_KEYS
from ..errors import YkgenError, did_you_mean
from ..design.plant import StateSpace, perturbed
from ..codegen.reference import Regulator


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
    faults: list = field(default_factory=list)
    twin_segments: bool = False   # judge each change against a run that had the new tones all along
    plant_damping_scale: float = 1.0
    # the secondary path's other mismatches (config.MISMATCH_KEYS): gain_scale, extra_delay,
    # extra_mode_hz (0: none), extra_mode_damping, extra_mode_gain
    mismatch: dict = field(default_factory=dict)

    @property
    def duration_s(self):
        return self.segment_s * len(self.segments)


@dataclass
class Fault:
    """One fault of a scenario, from ``start_s`` for ``duration_s``:
    - ``nan``: the measurement the regulator receives is NaN (a sensor dropout);
    - ``stuck``: it repeats the last value before the fault (a frozen ADC or bus);
    - ``spike``: every ``period`` samples it is ``value`` x the ADC full scale (a corrupted
      transfer; an ADC itself would clip);
    - ``burst``: the disturbance is ``value`` times larger (drives the command into saturation);
    - ``silence``: no disturbance at all, sensor noise only."""
    kind: str
    start_s: float
    duration_s: float
    value: float = 0.0
    period: int = 1

    @property
    def end_s(self):
        return self.start_s + self.duration_s


from ..config import FAULT_KINDS  # noqa: E402,F401  (one list for the file check and the simulator)
from .. import libm

BUILTIN = {
    "case1": ([[35.0, 70.0, 105.0]], 10.0, "the paper's case one: 35, 70 and 105 Hz"),
    "case2": ([[60.0, 65.0], [40.0, 55.0], [55.0, 60.0]], 5.0,
              "the paper's case two: [60, 65] -> [40, 55] -> [55, 60] Hz, 5 s each"),
}


# Fault scenarios (issue: robustness): case one's tones, 8 s, one fault from 3 s; the
# regulator has converged by then, and 4 s remain to watch the recovery. "jumps" and the
# plant shifts have no fault window; they are judged by the response after each change.
CASE1 = [35.0, 70.0, 105.0]
FAULTS = {
    "fault-nan": ([CASE1], 8.0, [Fault("nan", 3.0, 0.5)], 1.0, "sensor dropout: NaN for 0.5 s"),
    "fault-stuck": ([CASE1], 8.0, [Fault("stuck", 3.0, 0.5)], 1.0, "stuck sensor for 0.5 s"),
    "fault-spike": ([CASE1], 8.0, [Fault("spike", 3.0, 0.5, 100.0, 50)], 1.0,
                    "spikes of 100 x full scale, every 25 ms for 0.5 s"),
    "fault-saturation": ([CASE1], 8.0, [Fault("burst", 3.0, 2.0, 0.0)], 1.0,
                         "actuator saturated for 2 s: a disturbance burst that needs twice the command limit"),
    "fault-silence": ([CASE1], 25.0, [Fault("silence", 3.0, 15.0)], 1.0,
                      "15 s without any disturbance, then the tones return"),
    "fault-jumps": ([CASE1, [50.0, 90.0], [120.0], [40.0, 75.0, 110.0]], 12.0, [], 1.0,
                    "abrupt tone jumps every 3 s"),
    "plant-low": ([[60.0, 65.0], [40.0, 55.0], [55.0, 60.0]], 15.0, [], 0.9,
                  "case two on a true plant with its resonances 10 % lower than the model's"),
    "plant-high": ([[60.0, 65.0], [40.0, 55.0], [55.0, 60.0]], 15.0, [], 1.1,
                   "case two on a true plant with its resonances 10 % higher than the model's"),
}


# A run holds every sample's signals in memory: 228 bytes a sample at its peak (measured with
# tracemalloc on a 10 s strut run), so MAX_SAMPLES bounds a run to about 0.5 GB (and about
# 200 s of the reference's time at 100 us a sample).
MAX_SAMPLES = 2_000_000
BYTES_PER_SAMPLE = 228


def scenario_names(design, faults=False):
    """The paper's scenarios and the design's own; with ``faults``, the fault scenarios too."""
    names = list(BUILTIN) + [n for n in design.config.get("scenarios", {}) if n not in BUILTIN]
    return names + [n for n in FAULTS if n not in names] if faults else names


def shortened(sc, seconds):
    """The first ``seconds`` of a scenario (whole segments, the last one cut); None or a
    longer time: the whole scenario."""
    if seconds is None or seconds >= sc.duration_s:
        return sc
    if seconds <= 0:
        raise YkgenError(f"--seconds must be positive, got {seconds:g}")
    import copy
    sc = copy.copy(sc)
    sc.segments = sc.segments[:max(1, int(np.ceil(seconds / sc.segment_s)))]
    sc.segment_s = min(sc.segment_s, seconds)
    return sc


def expand_names(design, names):
    """Scenario names with "faults" standing for every fault scenario."""
    out = []
    for n in names:
        out += [f for f in FAULTS if f not in out] if n == "faults" else ([n] if n not in out else [])
    return out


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
        faults = [Fault(**f) for f in u.get("faults", [])]
        twins = False
        scale = float(u.get("plant_frequency_scale", s["plant_frequency_scale"]))
        damping = float(u.get("plant_damping_scale", s["plant_damping_scale"]))
        mismatch = {k[len("plant_"):]: u.get(k, s[k]) for k in MISMATCH_KEYS[2:]}
    elif name in BUILTIN:
        segs, seg_s, desc = BUILTIN[name]
        amp, noise, settle = s["tone_amplitude"], s["noise_std"], 2.0
        faults, scale, twins = [], s["plant_frequency_scale"], False
        damping = s["plant_damping_scale"]
    elif name in FAULTS:
        segs, dur, faults, scale, desc = FAULTS[name]
        seg_s = dur / len(segs)
        amp, noise, settle = s["tone_amplitude"], s["noise_std"], min(2.0, seg_s / 2)
        # the built-in spike comes every 25 ms whatever the sample rate
        faults = [Fault(f.kind, f.start_s, f.duration_s, f.value, max(1, round(0.025 * design.plant.fs)))
                  if f.kind == "spike" else f for f in faults]
        twins = len(segs) > 1
        damping = s["plant_damping_scale"]
    else:
        known = scenario_names(design, True) + ["faults"]
        raise YkgenError(f"unknown scenario '{name}'{did_you_mean(name, known)}; known: {', '.join(known)}")
    if name not in user:
        mismatch = {k[len("plant_"):]: s[k] for k in MISMATCH_KEYS[2:]}
    nyq = 0.5 * design.plant.fs
    where = dict(file=design.source or None, key=f"scenarios.{name}") if name in user else {}
    if mismatch["extra_mode_hz"] >= nyq:
        key = f"scenarios.{name}.plant_extra_mode_hz" if name in user else "simulation.plant_extra_mode_hz"
        raise YkgenError(f"{key}: the unmodelled mode at {mismatch['extra_mode_hz']:g} Hz is at or above the Nyquist "
                         f"frequency {nyq:g} Hz", file=design.source or None)
    for seg in segs:
        for f in seg:
            if f >= nyq:
                raise YkgenError(f"scenario '{name}': tone {f:g} Hz is at or above the Nyquist frequency "
                                 f"{nyq:g} Hz", **where)
    n = int(round(seg_s * design.plant.fs))
    if n < 1:
        raise YkgenError(f"scenario '{name}': its segments are shorter than one sample", **where)
    if n * len(segs) > MAX_SAMPLES:
        raise YkgenError(f"scenario '{name}': {n * len(segs):.3g} samples ({seg_s * len(segs):g} s at "
                         f"{design.plant.fs:g} Hz) is more than the {MAX_SAMPLES:.0e} a run holds in memory "
                         f"(about {MAX_SAMPLES * BYTES_PER_SAMPLE / 1e9:.1f} GB); split it into shorter scenarios",
                         **where)
    for f in faults:
        if f.end_s > seg_s * len(segs) + 1e-9:
            raise YkgenError(f"scenario '{name}': the {f.kind} fault ends at {f.end_s:g} s, after the "
                             f"scenario's end ({seg_s * len(segs):g} s)")
    return Scenario(name, segs, seg_s, amp, s["amplitude_at"], noise, settle, s["seed"],
                    s["adc_bits"], s["adc_full_scale"], s["dac_bits"], s["dac_full_scale"],
                    scale, desc, faults, twins, damping, mismatch)


def true_plant(design):
    """The plant the runs simulate: the design's own, or the one ``on_plant`` set."""
    return getattr(design, "true_plant", None) or design.plant


def true_secondary(design, sc):
    """The secondary path a run of ``sc`` simulates: the true plant's (``true_plant``) with
    its modes' frequencies and dampings scaled (plant.perturbed), its gain scaled, an extra
    delay of whole samples at its input, and an unmodelled lightly damped mode in parallel
    whose peak gain is ``extra_mode_gain`` times the path's own peak gain."""
    G = perturbed(true_plant(design).secondary, sc.plant_frequency_scale, sc.plant_damping_scale)
    mm = sc.mismatch or {}
    A, B, C = G.A, G.B, G.C
    if mm.get("extra_mode_hz", 0.0) > 0.0:
        f = libm.geomspace(1e-3 * design.plant.fs, 0.499 * design.plant.fs, 2000)
        peak = float(np.max(np.abs(G.freqresp(f))))
        wn, zeta = 2 * np.pi * mm["extra_mode_hz"], mm["extra_mode_damping"]
        z = np.exp(complex(-zeta * wn, wn * np.sqrt(1 - zeta ** 2)) * G.dt)
        Am = np.array([[z.real, z.imag], [-z.imag, z.real]])
        Bm, Cm = np.array([0.0, 1.0]), np.array([1.0, 0.0])
        mode = StateSpace(Am, Bm, Cm, G.dt)
        Cm = Cm * mm["extra_mode_gain"] * peak / abs(mode.freqresp([mm["extra_mode_hz"]])[0])
        A = scipy.linalg.block_diag(A, Am)
        B, C = np.concatenate([B, Bm]), np.concatenate([C, Cm])
    if mm.get("gain_scale", 1.0) != 1.0:
        C = C * mm["gain_scale"]
    d = int(mm.get("extra_delay", 0))
    if d:
        # u -> d shift registers -> the plant: x_d(k+1) = [u(k), x_d(k)[:-1]]
        n = A.shape[0]
        Ad = np.zeros((n + d, n + d))
        Ad[:n, :n] = A
        Ad[:n, n + d - 1] = B
        Ad[n + 1:, n:n + d - 1] = np.eye(d - 1)
        Bd = np.zeros(n + d)
        Bd[n] = 1.0
        A, B, C = Ad, Bd, np.concatenate([C, np.zeros(d)])
    return StateSpace(A, B, C, G.dt) if (A is not G.A or C is not G.C) else G


def on_plant(design, plant, what="the true plant"):
    """A copy of ``design`` whose runs simulate ``plant`` (a plant.Plant at the design's
    sample rate): the regulator designed from one model (an identified one) on another (the
    structure it was identified from)."""
    import copy
    if abs(plant.fs - design.plant.fs) > 1e-9 * design.plant.fs:
        raise YkgenError(f"{what} is sampled at {plant.fs:g} Hz, the design at {design.plant.fs:g} Hz")
    if design.plant.primary is not None and plant.primary is None:
        raise YkgenError(f"{what} has no primary path: the disturbance needs one, as the design's has")
    d = copy.copy(design)
    d.true_plant = plant
    return d


def disturbance(design, sc):
    """w_d at the sensor, from the tones through the primary path (or directly when the design
    has no primary path). Phases continue across segment changes."""
    pl = true_plant(design)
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
    return filter_ss(perturbed(pl.primary, sc.plant_frequency_scale, sc.plant_damping_scale), src)


def filter_ss(ss, u):
    """The response of a strictly proper model to the input sequence u (zero initial state),
    as a parallel sum of its modes, each a second- or first-order lfilter (fast and well
    conditioned, unlike one high-order transfer function)."""
    from ..design.realization import modal_form
    m = modal_form(ss.A, [ss.B])
    b, c = m.to_modal(ss.B), m.from_modal(ss.C)
    blocks = m.blocks()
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


def _inputs(design, sc):
    """What a run of ``sc`` feeds the loop: the disturbance at the sensor (with the bursts and
    silences applied), the sensor noise, the sensor faults as (fault, first, end) samples, and
    the true plant."""
    wd = disturbance(design, sc)
    n = wd.shape[0]
    rng = np.random.default_rng(sc.seed + 1000)
    noise = sc.noise_std * rng.standard_normal(n)
    fs = design.plant.fs
    windows = [(f, int(round(f.start_s * fs)), int(round(f.end_s * fs))) for f in sc.faults]
    for f, a, b in windows:
        if f.kind == "burst":
            if not f.value:
                raise YkgenError(f"scenario '{sc.name}': a burst with no factor is sized from a fault-free run; "
                                 "run it with fault_run (ykgen simulate does)")
            wd[a:b] *= f.value
        elif f.kind == "silence":
            wd[a:b] = 0.0
    sensor = [(f, a, b) for f, a, b in windows if f.kind in ("nan", "stuck", "spike")]
    return wd, noise, sensor, true_secondary(design, sc)


def _converters(sc):
    lsb_a = 2.0 * sc.adc_full_scale / 2 ** sc.adc_bits if sc.adc_bits else 0.0
    lsb_d = 2.0 * sc.dac_full_scale / 2 ** sc.dac_bits if sc.dac_bits else 0.0
    return lsb_a, sc.adc_full_scale, lsb_d, sc.dac_full_scale


def _sensor_fault(sensor, k, y, held, adc_fs):
    """The measurement the regulator gets at sample k, and whether a sensor fault made it."""
    faulty = False
    for f, a, b in sensor:
        if a <= k < b:
            faulty = True
            if f.kind == "nan":
                y = float("nan")
            elif f.kind == "stuck":
                y = held
            elif (k - a) % f.period == 0:
                y = f.value * adc_fs
    return y, faulty


def new_regulator(design, precision=None):
    """A fresh reference of the design in ``precision`` (the integer one for q31)."""
    precision = precision or design.precision
    if precision == "q31":
        from ..codegen import fixed
        return fixed.regulator(design)
    from ..design.assembly import coefficients
    return Regulator(coefficients(design), precision)


def run(design, sc, precision=None, record_states=False, on_sample=None, regulator=None):
    """Simulate the scenario with the regulator on and off; returns a Run with metrics.
    ``on_sample(k, y, reg)``, if given, is called after each update with the measurement the
    regulator consumed (after the ADC), e.g. to run a compiled regulator in lockstep.
    ``regulator``: a fresh reference Regulator to use (default: one built from the design)."""
    precision = precision or design.precision
    reg = regulator if regulator is not None else new_regulator(design, precision)
    wd, noise, sensor, G = _inputs(design, sc)
    n = wd.shape[0]
    held = 0.0
    A, B, C = G.A, G.B, G.C
    x = np.zeros(G.n)
    e = np.empty(n)
    u_log = np.empty(n)
    th = np.empty((n, design.basis.n_q))
    lsb_a, adc_fs, lsb_d, dac_fs = _converters(sc)
    states = [] if record_states else None
    for k in range(n):
        u = float(reg.output())
        if lsb_d:
            u = min(max(round(u / lsb_d) * lsb_d, -dac_fs), dac_fs - lsb_d)
        y = float(C @ x) + wd[k] + noise[k]
        e[k] = y
        if lsb_a:
            y = min(max(round(y / lsb_a) * lsb_a, -adc_fs), adc_fs - lsb_a)
        y, faulty = _sensor_fault(sensor, k, y, held, adc_fs)
        if not faulty:
            held = y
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
    # what the supervisor did (docs/robustness.md): its steps, and the status word's bits
    r.metrics["supervisor_steps"] = int(getattr(reg, "n_supervisor", 0))
    r.metrics["status"] = int(getattr(reg, "status", 0))
    if record_states:
        r.states = states
    return r


def run_many(design, scenarios, precision=None):
    """``run`` of each scenario (all of the same length), stepped together: the reference as
    one ``BatchRegulator``, which gives each run the bits a ``Regulator`` of its own would
    (tests/test_batch.py), at a fraction of the cost from about two runs on. The plant of each
    run takes the same operations as in ``run``, so each Run, metrics included, is the one
    ``run`` returns."""
    from ..codegen.batch import BatchRegulator
    from ..design.assembly import coefficients
    precision = precision or design.precision
    R = len(scenarios)
    if R == 1 or design.supervisor is not None or precision == "q31":
        return [run(design, sc, precision) for sc in scenarios]
    ins = [_inputs(design, sc) for sc in scenarios]
    n = ins[0][0].shape[0]
    if any(i[0].shape[0] != n for i in ins):
        raise ValueError("run_many: the scenarios must have the same length")
    conv = [_converters(sc) for sc in scenarios]
    reg = BatchRegulator(coefficients(design), precision, R)
    xs = [np.zeros(i[3].n) for i in ins]
    held = [0.0] * R
    e = np.empty((R, n))
    u_log = np.empty((R, n))
    th = np.empty((R, n, design.basis.n_q))
    y = np.empty(R)
    for k in range(n):
        us = reg.output().tolist()
        for j in range(R):
            wd, noise, sensor, G = ins[j]
            lsb_a, adc_fs, lsb_d, dac_fs = conv[j]
            u = us[j]
            if lsb_d:
                u = min(max(round(u / lsb_d) * lsb_d, -dac_fs), dac_fs - lsb_d)
            yj = float(G.C @ xs[j]) + wd[k] + noise[k]
            e[j, k] = yj
            if lsb_a:
                yj = min(max(round(yj / lsb_a) * lsb_a, -adc_fs), adc_fs - lsb_a)
            yj, faulty = _sensor_fault(sensor, k, yj, held[j], adc_fs)
            if not faulty:
                held[j] = yj
            y[j] = yj
            xs[j] = G.A @ xs[j] + G.B * u
            u_log[j, k] = u
        reg.update(y)
        th[:, k] = reg.theta
    runs = []
    for j, sc in enumerate(scenarios):
        r = Run(np.arange(n) / design.plant.fs, e[j], ins[j][0] + ins[j][1], u_log[j], th[j], sc, design.plant.fs)
        r.metrics = metrics(r)
        runs.append(r)
    return runs


def _welch(x, fs):
    nper = int(2 ** np.floor(np.log2(fs)))  # ~1 Hz bins
    nper = min(nper, len(x))
    return scipy.signal.welch(x, fs, window="hann", nperseg=nper, detrend="constant")


def tone_amplitudes(x, fs, tones):
    """Amplitude of each tone in ``x`` at exactly its frequency: a Hann-weighted least-squares
    fit of a constant plus a cosine and sine per tone, all tones at once. Unlike a PSD bin, the
    joint fit separates tones closer than the window's resolution (60 and 65 Hz over 3 s), and
    the taper keeps the rest of the spectrum from leaking into the estimate."""
    n = len(x)
    t = np.arange(n) / fs
    w = np.sqrt(np.hanning(n + 2)[1:-1])
    cols = [np.ones(n)]
    for f in tones:
        cols += [np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)]
    M = np.stack(cols, axis=1) * w[:, None]
    coef = np.linalg.lstsq(M, np.asarray(x, float) * w, rcond=None)[0]
    return np.hypot(coef[1::2], coef[2::2])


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
        a_on, a_off = tone_amplitudes(on, fs, tones), tone_amplitudes(off, fs, tones)
        supp = {f"{tone:g}": float(20 * np.log10(a_off[i] / a_on[i])) for i, tone in enumerate(tones)}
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


def _forward_rms(x, win):
    """RMS over [k, k + win) for each k (shorter windows at the end)."""
    c = np.concatenate([[0.0], np.cumsum(np.asarray(x, float) ** 2)])
    k = np.arange(len(x))
    hi = np.minimum(k + win, len(x))
    return np.sqrt((c[hi] - c[k]) / np.maximum(hi - k, 1))


def _settle_time(rms, limit, a, b, win):
    """Samples from a until rms (a forward-window RMS) stays at or below limit for every
    window that lies wholly inside [a, b)."""
    stop = max(a + 1, b - win + 1)
    lim = limit[a:stop] if np.ndim(limit) else limit
    above = np.nonzero(rms[a:stop] > lim)[0]
    return 0 if len(above) == 0 else int(above[-1] + 1)


RECOVERY_WINDOW_S = 0.5
RECOVERY_DB = 1.0


def fault_run(design, sc, precision=None, regulator=None, on_sample=None, make_regulator=None):
    """Run a scenario with its faults and its fault-free twin; the Run's metrics gain
    ``recovery``: per fault, the seconds from its end until the residual's RMS over every
    later 500 ms window is no more than 1 dB above the twin's (to the next fault or the scenario's end),
    and, per segment, ``recovery_1db_s``: the seconds from the segment's start until that RMS
    is within 1 dB of the segment's own steady-state sigma_on.
    ``make_regulator()``, if given, makes the fresh regulator of each run (e.g. the compiled C,
    which is faster); ``regulator`` is the one for the faulty run."""
    import copy
    fresh = make_regulator or (lambda: None)
    fs = design.plant.fs
    twin = None
    if sc.faults:
        twin_sc = copy.copy(sc)
        twin_sc.faults = []
        twin = run(design, twin_sc, precision, regulator=fresh())
        # A burst with no factor given needs twice the command limit: the factor from the
        # largest command of the fault-free run (after its first half second, the start-up).
        faults = []
        u_ref = float(np.max(np.abs(twin.u[min(len(twin.u) - 1, int(0.5 * fs)):])))
        for f in sc.faults:
            if f.kind == "burst" and not f.value:
                f = Fault(f.kind, f.start_s, f.duration_s, 2.0 * design.saturation / max(u_ref, 1e-12), f.period)
            faults.append(f)
        sc = copy.copy(sc)
        sc.faults = faults
    r = run(design, sc, precision, on_sample=on_sample, regulator=regulator if regulator is not None else fresh())
    win = int(round(RECOVERY_WINDOW_S * fs))
    rms = _forward_rms(r.e, win)
    k = 10 ** (RECOVERY_DB / 20)
    n_seg = int(round(sc.segment_s * fs))
    for i, seg in enumerate(r.metrics["segments"]):
        a = i * n_seg
        seg["recovery_1db_s"] = _settle_time(rms, k * seg["sigma_on"], a, a + n_seg, win) / fs
    if sc.twin_segments:
        for i, seg in enumerate(r.metrics["segments"][1:], start=1):
            tw = copy.copy(sc)
            tw.segments = [sc.segments[i]] * len(sc.segments)
            tw.faults, tw.twin_segments = [], False
            tw_rms = _forward_rms(run(design, tw, precision, regulator=fresh()).e, win)
            a = i * n_seg
            seg["recovery_s"] = _settle_time(rms, k * tw_rms, a, a + n_seg, win) / fs
    rec = []
    if twin is not None:
        twin_rms = _forward_rms(twin.e, win)
        starts = sorted(int(round(f.start_s * fs)) for f in sc.faults)
        for f in sc.faults:
            b = int(round(f.end_s * fs))
            nxt = min([s for s in starts if s >= b] + [len(r.e)])
            t = _settle_time(rms, k * twin_rms, b, nxt, win) / fs
            c = min(b + int(round(t * fs)), nxt - 1)
            rec.append({"kind": f.kind, "start_s": f.start_s, "end_s": f.end_s, "value": f.value, "recovery_s": t,
                        "twin_sigma": float(np.std(twin.e[b:nxt])), "sigma": float(np.std(r.e[b:nxt])),
                        "twin_sigma_recovered": float(np.std(twin.e[c:nxt])),
                        "sigma_recovered": float(np.std(r.e[c:nxt]))})
        r.twin = twin
    r.metrics["recovery"] = rec
    return r
