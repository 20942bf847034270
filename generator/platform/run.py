"""The six regulators on the coupled platform, sample by sample (docs/hexapod.md).

The platform regulator's step, which the C unit performs in the same order with the same
roundings: with a modal design, the measurement of channel j is V[0, j] y_0 + ... + V[5, j]
y_5 and strut i's command V[i, 0] u_0 + ... + V[i, 5] u_5, each summed left to right in the
working type (V rounded to it once); without one, channel i is strut i's.
"""
from dataclasses import dataclass, field

import numpy as np

from ..analysis import simulate as sim
from ..config import DOF_NAMES
from ..design.assembly import coefficients
from ..errors import YkgenError
from ..codegen.reference import DTYPES, Regulator, seq_dot
from .multi import N_CHANNELS

#: the platform's own scenarios: one strut failing or saturating after the loop has converged
STRUT_FAULTS = {
    "strut-fails": ("strut 1's actuator stops at 3 s (its command no longer reaches the piezo)", "dead"),
    "strut-saturates": ("strut 1's amplifier clips at a tenth of the command range from 3 s", "clip"),
}
STRUT_FAULT_START_S = 3.0
STRUT_FAULT_SECONDS = 8.0


class PlatformRegulator:
    """The reference of the platform's C unit: six Regulators and the modal mix."""

    def __init__(self, pd, precision=None):
        precision = precision or pd.precision
        t = self.t = DTYPES[precision]
        coeffs = {id(d): coefficients(d) for d, _ in pd.groups}
        self.regs = [Regulator(coeffs[id(d)], precision) for d in pd.channels]
        self.V = None if pd.mix is None else np.asarray(pd.mix, np.float64).astype(t)
        # rows of the mix as the C stores them: channel j's measurement row, strut i's command row
        if self.V is not None:
            self.V_in = np.ascontiguousarray(self.V.T)
            self.V_out = np.ascontiguousarray(self.V)

    def output(self):
        um = np.array([r.output() for r in self.regs], self.t)
        if self.V is None:
            return um
        return np.array([seq_dot(self.V_out[i], um) for i in range(N_CHANNELS)], self.t)

    def update(self, y):
        y = np.asarray(y, np.float64).astype(self.t)
        if self.V is not None:
            with np.errstate(invalid="ignore", over="ignore"):   # a NaN or inf spreads, as in C
                y = np.array([seq_dot(self.V_in[j], y) for j in range(N_CHANNELS)], self.t)
        for r, v in zip(self.regs, y):
            r.update(v)

    @property
    def theta(self):
        return np.stack([r.theta for r in self.regs])

    @property
    def status(self):
        """The OR of the channels' status words (the C unit's NAME_status())."""
        st = 0
        for r in self.regs:
            st |= int(r.status)
        return st


@dataclass
class PlatformRun:
    e: np.ndarray          # (6, n) strut residuals, regulators on
    e_off: np.ndarray      # (6, n) regulators off
    a: np.ndarray          # (6, n) payload acceleration, on
    a_off: np.ndarray
    u: np.ndarray          # (6, n) strut commands
    theta: np.ndarray      # (6, n, n_q)
    scenario: object
    fs: float
    metrics: dict = field(default_factory=dict)


def scenario(pd, name):
    """A scenario of the strut's list (case1, case2, the fault scenarios, the design's own),
    the sensor faults applied to strut 1, or one of STRUT_FAULTS."""
    d = pd.channels[0]
    if name in STRUT_FAULTS:
        sc = sim.scenario(d, "case1")
        sc = sim.shortened(sc, STRUT_FAULT_SECONDS)
        sc.name, sc.description = name, STRUT_FAULTS[name][0]
        return sc
    sc = sim.scenario(d, name)
    mm = sc.mismatch or {}
    if (sc.plant_frequency_scale != 1.0 or sc.plant_damping_scale != 1.0 or mm.get("gain_scale", 1.0) != 1.0
            or mm.get("extra_delay", 0) or mm.get("extra_mode_hz", 0.0)):
        raise YkgenError(f"scenario '{name}' perturbs a single strut's model; on the platform, perturb the platform "
                         "instead ([hexapod] coupling_scale, strut_spread)")
    if any(f.kind in ("burst", "silence") for f in sc.faults):
        raise YkgenError(f"scenario '{name}' changes the disturbance of a single strut; the platform's scenarios "
                         f"are case1, case2, fault-nan, fault-stuck, fault-spike, {', '.join(STRUT_FAULTS)} and "
                         "the design's own")
    return sc


def scenario_names(pd):
    return ["case1", "case2"] + [n for n in pd.config.get("scenarios", {}) if n not in ("case1", "case2")]


def wrench_response(hx, f_hz):
    """The open-loop response from each base wrench DOF to each strut sensor: (len(f), 6, 6)."""
    from ..design.plant import dense_response
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) * hx.dt)
    return dense_response(hx.A, hx.Bw, hx.Cy, z)


def disturbance(pd, sc):
    """The base wrench (n, 6): each tone in each excited DOF, with a random phase that carries
    across segments, scaled so that the DOFs together put at most the scenario's amplitude on
    the strut that each reaches most ("output"), or in N and N m ("input")."""
    hx = pd.platform
    dofs = [DOF_NAMES.index(x) for x in pd.config["hexapod"]["disturbance_dof"]]
    n_seg = int(round(sc.segment_s * hx.fs))
    rng = np.random.default_rng(sc.seed)
    w = np.zeros((n_seg * len(sc.segments), N_CHANNELS))
    k = np.arange(n_seg)
    phase, gain = {}, {}
    for i, seg in enumerate(sc.segments):
        for f in seg:
            if f not in gain:
                gain[f] = np.max(np.abs(wrench_response(hx, [f])[0]), axis=0)
            for dof in dofs:
                ph = phase.setdefault((f, dof), rng.uniform(0, 2 * np.pi))
                amp = sc.amplitude / len(dofs)
                if sc.amplitude_at == "output":
                    amp = amp / gain[f][dof]
                w[i * n_seg:(i + 1) * n_seg, dof] += amp * np.sin(2 * np.pi * f * (k + i * n_seg) / hx.fs + ph)
    return w


def run(pd, sc, precision=None, regulator=None, on_sample=None):
    """The scenario on the coupled platform with the six regulators on and off.
    ``on_sample(k, y, reg)``, if given, is called after each update with the six measurements
    the regulator consumed (after the ADC), e.g. to run a compiled one in lockstep."""
    hx = pd.platform
    reg = regulator if regulator is not None else PlatformRegulator(pd, precision)
    w = disturbance(pd, sc)
    n = w.shape[0]
    rng = np.random.default_rng(sc.seed + 1000)
    noise = sc.noise_std * rng.standard_normal((n, N_CHANNELS))
    lsb_a, adc_fs, lsb_d, dac_fs = sim._converters(sc)
    fs = hx.fs
    sensor = [(f, int(round(f.start_s * fs)), int(round(f.end_s * fs))) for f in sc.faults]
    fault = STRUT_FAULTS.get(sc.name, (None, None))[1]
    k_fault = int(round(STRUT_FAULT_START_S * fs))
    # the disturbance's own response, once: the loop adds the commands' to it
    Ad, Bu, Bw, Cy, Ca = hx.A, hx.Bu, hx.Bw, hx.Cy, hx.Ca
    x_off = np.zeros(hx.n)
    x = np.zeros(hx.n)
    e, e_off = np.empty((N_CHANNELS, n)), np.empty((N_CHANNELS, n))
    a, a_off = np.empty((N_CHANNELS, n)), np.empty((N_CHANNELS, n))
    u_log = np.empty((N_CHANNELS, n))
    nq = pd.channels[0].basis.n_q
    th = np.empty((N_CHANNELS, n, nq))
    held = 0.0
    for k in range(n):
        u = np.asarray(reg.output(), np.float64)
        if lsb_d:  # np.clip's own overhead is most of a sample's cost on six values
            u = np.minimum(np.maximum(np.rint(u / lsb_d) * lsb_d, -dac_fs), dac_fs - lsb_d)
        if fault is not None and k >= k_fault:
            if fault == "dead":
                u[0] = 0.0
            else:
                u[0] = float(np.clip(u[0], -0.1 * dac_fs, 0.1 * dac_fs))
        y = Cy @ x + noise[k]
        e[:, k] = y
        e_off[:, k] = Cy @ x_off + noise[k]
        a[:, k] = Ca @ x
        a_off[:, k] = Ca @ x_off
        if lsb_a:
            y = np.minimum(np.maximum(np.rint(y / lsb_a) * lsb_a, -adc_fs), adc_fs - lsb_a)
        y0, faulty = sim._sensor_fault(sensor, k, float(y[0]), held, adc_fs)
        if not faulty:
            held = y0
        y[0] = y0
        reg.update(y)
        if on_sample is not None:
            on_sample(k, y, reg)
        x = Ad @ x + Bu @ u + Bw @ w[k]
        x_off = Ad @ x_off + Bw @ w[k]
        u_log[:, k] = u
        th[:, k] = reg.theta
    r = PlatformRun(e, e_off, a, a_off, u_log, th, sc, fs)
    r.metrics = metrics(r)
    r.metrics["status"] = reg.status
    return r


def metrics(r):
    """Per strut, the strut's metrics (simulate.metrics); per payload DOF, the tones'
    suppression in its acceleration; and the worst of each."""
    sc, fs = r.scenario, r.fs
    struts = []
    for i in range(N_CHANNELS):
        run = sim.Run(np.arange(r.e.shape[1]) / fs, r.e[i], r.e_off[i], r.u[i], r.theta[i], sc, fs)
        struts.append(sim.metrics(run))
    n_seg = int(round(sc.segment_s * fs))
    settle = int(round(min(sc.settle_s, 0.5 * sc.segment_s) * fs))
    dof = []
    for j, name in enumerate(DOF_NAMES):
        segs = []
        for s, tones in enumerate(sc.segments):
            lo, hi = s * n_seg + settle, (s + 1) * n_seg
            on = sim.tone_amplitudes(r.a[j, lo:hi], fs, tones)
            off = sim.tone_amplitudes(r.a_off[j, lo:hi], fs, tones)
            segs.append({f"{t:g}": float(20 * np.log10(off[q] / on[q])) for q, t in enumerate(tones)})
        dof.append({"dof": name, "tone_suppression_db": segs,
                    "min_tone_suppression_db": float(min(min(s.values()) for s in segs))})
    return {
        "scenario": sc.name, "struts": struts, "dofs": dof,
        "min_strut_suppression_db": float(min(seg["min_tone_suppression_db"] for m in struts for seg in m["segments"])),
        "min_dof_suppression_db": float(min(d["min_tone_suppression_db"] for d in dof)),
        "max_abs_u": float(np.max(np.abs(r.u))),
    }
