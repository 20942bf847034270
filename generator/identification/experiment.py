"""The identification experiment: the excitation (the paper's chirp, a maximum-length PRBS,
band-limited noise) and its run on a design's plant, with the sensor noise and the
converters of its simulation settings, written as a record that ``ykgen identify`` reads.

On the bench the same excitation comes from the firmware (``excitation_c``): the record's
input is then exactly what the firmware played."""
import io

import numpy as np
import scipy.signal

from ..errors import YkgenError

SIGNALS = ("chirp", "prbs", "noise")
#: PRBS register lengths offered: scipy's maximum-length sequences, one period at most 2^20 - 1
REGISTER_RANGE = (2, 20)


def chirp(fs, seconds, f0=1.0, f1=None, amplitude=1.0, periods=2, method="logarithmic"):
    """``periods`` identical sweeps from f0 to f1 Hz (default: 0.5 fs, the paper's 1 to 1000 Hz
    at 2 kHz), logarithmic (as long a time in each decade), filling ``seconds``. Two periods
    let ``identify`` estimate on one sweep and validate on the other, which both cover the
    band."""
    f1 = 0.5 * fs if f1 is None else f1
    if not (0 < f0 < f1 <= 0.5 * fs):
        raise YkgenError(f"the chirp needs 0 < f0 < f1 <= fs/2 = {0.5 * fs:g} Hz, got f0 = {f0:g}, f1 = {f1:g}")
    if periods < 1 or int(periods) != periods:
        raise YkgenError(f"--periods must be a positive integer, got {periods}")
    n = _samples(fs, seconds)
    m = n // int(periods)
    if m < 16:
        raise YkgenError(f"--seconds {seconds:g} in {periods} periods is too short a sweep")
    t = np.arange(m) / fs
    one = scipy.signal.chirp(t, f0, t[-1], f1, method=method, phi=-90.0)
    return amplitude * np.resize(one, n)


def prbs(fs, seconds, register=11, divider=1, amplitude=1.0):
    """A maximum-length binary sequence of a ``register``-bit shift register (scipy's
    max_len_seq), each bit held ``divider`` samples, +/-amplitude, repeated to length."""
    lo, hi = REGISTER_RANGE
    if not (lo <= register <= hi) or int(register) != register:
        raise YkgenError(f"--register must be an integer from {lo} to {hi}, got {register}")
    if divider < 1 or int(divider) != divider:
        raise YkgenError(f"--divider must be a positive integer, got {divider}")
    n = _samples(fs, seconds)
    bits = prbs_bits(int(register))
    seq = np.repeat(bits, int(divider))
    seq = np.tile(seq, -(-n // seq.size))[:n]
    return amplitude * (2.0 * seq - 1.0)


def prbs_bits(register):
    seq, _ = scipy.signal.max_len_seq(register)
    return seq.astype(np.uint8)


def noise(fs, seconds, band=None, amplitude=1.0, seed=0):
    """Gaussian noise through a 4th-order Butterworth band-pass ``band`` = (lo, hi) Hz (default
    the whole band), scaled to a standard deviation of ``amplitude``."""
    n = _samples(fs, seconds)
    w = np.random.default_rng(seed).standard_normal(n)
    if band is not None:
        lo, hi = band
        if not (0 < lo < hi < 0.5 * fs):
            raise YkgenError(f"--band needs 0 < low < high < fs/2 = {0.5 * fs:g} Hz, got {lo:g} {hi:g}")
        w = scipy.signal.sosfilt(scipy.signal.butter(4, [lo, hi], "bandpass", fs=fs, output="sos"), w)
    return amplitude * w / w.std()


def _samples(fs, seconds):
    if not (np.isfinite(seconds) and seconds > 0):
        raise YkgenError(f"--seconds must be positive, got {seconds:g}")
    n = int(round(seconds * fs))
    if n < 16:
        raise YkgenError(f"--seconds {seconds:g} gives {n} samples at {fs:g} Hz: too short for a record")
    if n > 10_000_000:
        raise YkgenError(f"--seconds {seconds:g} gives {n} samples: at most 10 000 000")
    return n


def default_amplitude(design, path):
    """A level that keeps the response at most 30 % of the ADC's full scale at the path's
    largest gain (and, for the command, at most a fifth of the actuator's limit): clear of
    clipping, far above the sensor noise."""
    from .. import simulate as S
    sc = S.scenario(design, "case1")
    ss = design.plant.secondary if path == "secondary" else design.plant.primary
    if ss is None:
        raise YkgenError(f"design '{design.name}' has no primary path to excite")
    f = np.geomspace(0.5, 0.499 * design.plant.fs, 4000)
    peak = float(np.max(np.abs(ss.freqresp(f))))
    a = 0.3 * sc.adc_full_scale / peak
    return min(a, 0.2 * design.saturation) if path == "secondary" else a


def excitation(design, kind, seconds, amplitude=None, path="secondary", **kw):
    """The excitation for ``path`` of the design (``default_amplitude`` unless given)."""
    fs = design.plant.fs
    if amplitude is None:
        amplitude = default_amplitude(design, path)
    if not (np.isfinite(amplitude) and amplitude > 0):
        raise YkgenError(f"--amplitude must be positive, got {amplitude:g}")
    if kind == "chirp":
        return chirp(fs, seconds, kw.get("f0", 1.0), kw.get("f1"), amplitude, kw.get("periods", 2))
    if kind == "prbs":
        return prbs(fs, seconds, kw.get("register", 11), kw.get("divider", 1), amplitude)
    if kind == "noise":
        return noise(fs, seconds, kw.get("band"), amplitude, kw.get("seed", 0))
    raise YkgenError(f"unknown excitation '{kind}' (one of {', '.join(SIGNALS)})")


def run(design, u, path="secondary", seed=None):
    """The design's plant driven by ``u``: the secondary path (u the command, through the DAC)
    or the primary path (u the disturbance source), plus the sensor noise, through the ADC of
    the simulation settings. Returns the measured output."""
    from .. import simulate as S
    pl = design.plant
    sc = S.scenario(design, "case1")
    lsb_a, adc_fs, lsb_d, dac_fs = S._converters(sc)
    if path == "secondary":
        if lsb_d:
            u = np.clip(np.round(u / lsb_d) * lsb_d, -dac_fs, dac_fs - lsb_d)
        y = S.filter_ss(pl.secondary, u)
    elif path == "primary":
        if pl.primary is None:
            raise YkgenError(f"design '{design.name}' has no primary path to excite")
        y = S.filter_ss(pl.primary, u)
    else:
        raise YkgenError(f"unknown path '{path}' (secondary or primary)")
    rng = np.random.default_rng(sc.seed + 7 if seed is None else seed)
    y = y + sc.noise_std * rng.standard_normal(y.size)
    if lsb_a:
        y = np.clip(np.round(y / lsb_a) * lsb_a, -adc_fs, adc_fs - lsb_a)
    return u, y


def record_bytes(u, y, fs, description):
    """The record as .npz bytes: u, y, fs and a line saying what it is."""
    buf = io.BytesIO()
    np.savez(buf, u=np.asarray(u, float), y=np.asarray(y, float), fs=np.float64(fs),
             ykgen_experiment=np.array(description))
    return buf.getvalue()
