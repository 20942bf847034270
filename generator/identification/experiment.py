"""The identification experiment: the excitation (the paper's chirp, a maximum-length PRBS,
band-limited noise) and its run on a design's plant, with the sensor noise and the
converters of its simulation settings, written as a record that ``ykgen identify`` reads.

On the bench the same excitation comes from the firmware (``emit_c``): the record's input is
exactly what the emitted C plays, sample for sample and bit for bit."""
import io
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..errors import YkgenError
from .. import libm

SIGNALS = ("chirp", "prbs", "noise")
#: PRBS register lengths offered: scipy's maximum-length sequences, one period at most 2^20 - 1
REGISTER_RANGE = (2, 20)


#: the most samples a table of the emitted C may hold (two bytes each)
MAX_TABLE_SAMPLES = 65536
INT16_MAX = 32767


@dataclass
class Excitation:
    """One excitation: ``period``, the samples of one period exactly as the emitted C computes
    them (float32 values), repeated to ``n`` samples; ``table`` the C's data (the PRBS's bits,
    or 16-bit integers times ``scale``)."""
    kind: str
    fs: float
    n: int
    period: np.ndarray
    description: str
    table: np.ndarray
    scale: np.float32           # the PRBS's amplitude, or the integers' scale
    divider: int = 1
    register: int = 0

    @property
    def u(self):
        return np.resize(self.period, self.n).astype(np.float64)


def _from_table(kind, fs, n, values, description):
    """A period of ``values`` as 16-bit integers times a float32 scale: each sample one float32
    product, as the C computes it."""
    peak = float(np.max(np.abs(values)))
    if peak == 0:
        raise YkgenError(f"the {kind} is zero")
    table = np.round(values / peak * INT16_MAX).astype(np.int16)
    scale = np.float32(peak / INT16_MAX)
    period = table.astype(np.float32) * scale
    return Excitation(kind, fs, n, period, description, table, scale)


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
    one = amplitude * scipy.signal.chirp(t, f0, t[-1], f1, method=method, phi=-90.0)
    return _from_table("chirp", fs, n, one, f"{method} chirp {f0:g}-{f1:g} Hz, {periods} sweeps of {m} samples")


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
    a = np.float32(amplitude)
    period = np.where(np.repeat(bits, int(divider)) > 0, a, -a).astype(np.float32)
    return Excitation("prbs", fs, n, period, f"PRBS, {register}-bit register, divider {divider}",
                      bits, a, int(divider), int(register))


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
    where = f", {band[0]:g}-{band[1]:g} Hz" if band is not None else ""
    return _from_table("noise", fs, n, amplitude * w / w.std(), f"Gaussian noise{where}, seed {seed}")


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
    from ..analysis import simulate as S
    sc = S.scenario(design, "case1")
    ss = design.plant.secondary if path == "secondary" else design.plant.primary
    if ss is None:
        raise YkgenError(f"design '{design.name}' has no primary path to excite")
    f = libm.geomspace(0.5, 0.499 * design.plant.fs, 4000)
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


def check_range(design, u, path):
    """Refuse an excitation the converters would clip: the command beyond the DAC's range."""
    from ..analysis import simulate as S
    sc = S.scenario(design, "case1")
    if path == "secondary" and sc.dac_bits and np.max(np.abs(u)) > sc.dac_full_scale:
        raise YkgenError(f"the excitation's peak {np.max(np.abs(u)):g} is beyond the DAC's full scale "
                         f"{sc.dac_full_scale:g} (simulation.dac_full_scale): the plant would get a clipped command; "
                         "lower --amplitude")


def run(design, u, path="secondary", seed=None):
    """The design's plant driven by ``u``: the secondary path (u the command, through the DAC)
    or the primary path (u the disturbance source), plus the sensor noise, through the ADC of
    the simulation settings. Returns the measured output."""
    from ..analysis import simulate as S
    pl = design.plant
    sc = S.scenario(design, "case1")
    lsb_a, adc_fs, lsb_d, dac_fs = S._converters(sc)
    if path == "secondary":
        # the record keeps the command the firmware computed; the plant gets it through the DAC
        applied = np.clip(np.round(u / lsb_d) * lsb_d, -dac_fs, dac_fs - lsb_d) if lsb_d else u
        y = S.filter_ss(pl.secondary, applied)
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


def emit_c(exc, name, unit, outdir):
    """``NAME_excite.h`` and ``NAME_excite.c`` into ``outdir`` (an output directory of ykgen's
    own, as for generate): the excitation as the firmware plays it."""
    from pathlib import Path
    import jinja2
    from importlib import resources
    from .. import __version__
    from ..codegen.emit import literal
    from ..outputs import staged_dir
    if exc.kind != "prbs" and exc.table.size > MAX_TABLE_SAMPLES:
        raise YkgenError(f"the {exc.kind}'s period is {exc.table.size} samples, more than the {MAX_TABLE_SAMPLES} a "
                         "table of the emitted C holds: use a PRBS, fewer --seconds, or more --periods")
    env = jinja2.Environment(undefined=jinja2.StrictUndefined, keep_trailing_newline=True, trim_blocks=True,
                             lstrip_blocks=True)
    ctx = {"name": name, "NAME": name.upper(), "version": __version__, "description": exc.description,
           "fs": f"{exc.fs:g}", "fs_literal": literal(np.float64(exc.fs), "float64"), "samples": exc.n,
           "period": exc.period.size, "unit": unit, "kind": exc.kind, "divider": exc.divider,
           "register": exc.register}
    if exc.kind == "prbs":
        packed = np.packbits(exc.table, bitorder="little")
        ctx.update(table=[f"0x{b:02x}u" for b in packed], bits=exc.table.size, amplitude=literal(exc.scale, "float32"))
    else:
        ctx.update(table=[str(int(v)) for v in exc.table], scale=literal(exc.scale, "float32"))
    files = {}
    for tmpl, fname in (("excite.h.j2", f"{name}_excite.h"), ("excite.c.j2", f"{name}_excite.c")):
        text = resources.files("ykgen.templates").joinpath(tmpl).read_text()
        files[fname] = env.from_string(text).render(**ctx)
    with staged_dir(Path(outdir), "experiment", "the excitation's C") as tmp:
        for fname, text in files.items():
            (tmp / fname).write_text(text)
    return sorted(files)
