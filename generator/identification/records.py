"""A bench record: the excitation (input) and the measured response (output), read from
``.npz``, ``.mat`` or ``.csv``, checked, and cleaned of offsets and trends."""
import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import YkgenError

#: names tried, in order, when the user names no variable
INPUT_NAMES = ("u", "input", "command")
OUTPUT_NAMES = ("y", "output", "e", "residual")
RATE_NAMES = ("fs", "sample_rate_hz")
PERIOD_NAMES = ("dt", "Ts", "ts")
TIME_NAMES = ("t", "time")
#: the output counts as clipped when more than this fraction of its samples sit at its
#: extremes, some of them CLIPPED_RUN or more in a row
SATURATED_FRACTION = 0.01
CLIPPED_RUN = 5
MIN_SAMPLES = 64


@dataclass
class Record:
    u: np.ndarray
    y: np.ndarray
    fs: float
    source: str
    input_name: str
    output_name: str
    notes: list = field(default_factory=list)   # what cleaning did, for the user and the provenance
    u_raw: np.ndarray = None                     # the input as recorded, before the cleaning

    @property
    def n(self):
        return self.u.shape[0]


def _columns_csv(path):
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError) as e:
        raise YkgenError(f"cannot read '{path}': {getattr(e, 'strerror', None) or e}") from None
    rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 2:
        raise YkgenError(f"'{path}': a CSV record needs a header row of names and at least one row of values")
    names = [h.strip() for h in rows[0]]
    if len(names) == 1 and (";" in names[0] or "\t" in names[0]):
        raise YkgenError(f"'{path}': a CSV record's columns are separated by commas, not ';' or tabs")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise YkgenError(f"'{path}': the column name {dup[0]!r} appears more than once")
    cols = {n: [] for n in names}
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(names):
            raise YkgenError(f"'{path}', row {i}: {len(r)} values for {len(names)} columns")
        for n, v in zip(names, r):
            try:
                cols[n].append(float(v))
            except ValueError:
                raise YkgenError(f"'{path}', row {i}, column '{n}': '{v.strip()}' is not a number") from None
    return {n: np.asarray(v) for n, v in cols.items()}


def _variables(path):
    p = Path(path)
    if not p.is_file():
        raise YkgenError(f"no record file '{path}'")
    ext = p.suffix.lower()
    # a file that is not what its name says fails in the readers in many ways: each is the
    # user's file, not ykgen's fault, so every one is the same one-line refusal
    if ext == ".npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                return {k: np.asarray(z[k]) for k in z.files}
        except Exception as e:  # noqa: BLE001
            raise YkgenError(f"cannot read '{path}' as .npz ({type(e).__name__}: {e})") from None
    if ext == ".mat":
        import scipy.io
        try:
            m = scipy.io.loadmat(p)
        except Exception as e:  # noqa: BLE001
            raise YkgenError(f"cannot read '{path}' as .mat ({type(e).__name__}: {e})") from None
        return {k: np.asarray(v) for k, v in m.items() if not k.startswith("__")}
    if ext == ".csv":
        return _columns_csv(p)
    raise YkgenError(f"'{path}': a record is .npz, .mat or .csv, not '{ext or p.name}'")


def _pick(vars_, name, defaults, what, flag, path):
    if name is not None:
        if name not in vars_:
            raise YkgenError(f"'{path}' has no variable '{name}' for the {what} (it has: {', '.join(sorted(vars_))})")
        return name
    for n in defaults:
        if n in vars_:
            return n
    raise YkgenError(f"'{path}': no {what} variable ({' or '.join(defaults)}); it has {', '.join(sorted(vars_))}: "
                     f"name it with {flag}")


def _signal(vars_, name, what, path):
    v = np.asarray(vars_[name])
    if v.dtype.kind not in "biuf":
        raise YkgenError(f"'{path}': the {what} '{name}' is not numeric")
    v = v.astype(float)
    if v.ndim == 2 and 1 in v.shape:
        v = v.ravel()
    if v.ndim != 1:
        raise YkgenError(f"'{path}': the {what} '{name}' must be one signal (a vector), it has shape {v.shape}")
    bad = ~np.isfinite(v)
    if bad.any():
        raise YkgenError(f"'{path}': the {what} '{name}' has {int(bad.sum())} NaN or infinite samples "
                         f"(the first at sample {int(np.argmax(bad))})")
    return v


def _scalar(vars_, name, path):
    v = np.asarray(vars_[name])
    if v.dtype.kind not in "biuf" or v.size != 1 or not np.isfinite(v.ravel()[0]) or v.ravel()[0] <= 0:
        raise YkgenError(f"'{path}': '{name}' must be one positive real number")
    return float(v.ravel()[0])


def _rate(vars_, fs, path, time_name, n_samples):
    found = []
    for n in RATE_NAMES:
        if n in vars_:
            found.append((n, _scalar(vars_, n, path)))
    for n in PERIOD_NAMES:
        if n in vars_:
            found.append((n, 1.0 / _scalar(vars_, n, path)))
    t = time_name if time_name is not None else next((n for n in TIME_NAMES if n in vars_), None)
    if time_name is not None and time_name not in vars_:
        raise YkgenError(f"'{path}' has no time variable '{time_name}'")
    if t is not None:
        tv = _signal(vars_, t, "time", path)
        if tv.size != n_samples:
            raise YkgenError(f"'{path}': the time variable '{t}' has {tv.size} samples, the signals {n_samples}")
        dt = np.diff(tv)
        # a logged time stamp is rounded: evenly spaced to within a thousandth of a period
        if dt.size == 0 or np.any(dt <= 0) or np.max(np.abs(dt - np.median(dt))) > 1e-3 * np.median(dt):
            raise YkgenError(f"'{path}': the time variable '{t}' is not evenly spaced and increasing")
        found.append((t, 1.0 / float(np.median(dt))))
    if fs is not None:
        found.insert(0, ("--fs", float(fs)))
    if not found:
        raise YkgenError(f"'{path}': no sample rate (no {', '.join(RATE_NAMES + PERIOD_NAMES)} or time column); give --fs")
    name0, f0 = found[0]
    for name, f in found[1:]:
        tol = 1e-3 if name in TIME_NAMES or name == time_name else 1e-6
        if abs(f - f0) > tol * f0:
            raise YkgenError(f"'{path}': the sample rates disagree: {name0} gives {f0:g} Hz, {name} gives {f:g} Hz")
    return f0


def load(path, input_name=None, output_name=None, fs=None, time_name=None, allow_clipped=False):
    """Read, check and clean one record; raise YkgenError naming the problem."""
    if fs is not None and not (np.isfinite(fs) and fs > 0):
        raise YkgenError(f"--fs must be positive and finite, got {fs:g}")
    vars_ = _variables(path)
    ui = _pick(vars_, input_name, INPUT_NAMES, "input", "--input", path)
    yi = _pick(vars_, output_name, OUTPUT_NAMES, "output", "--output", path)
    if ui == yi:
        raise YkgenError(f"'{path}': the input and the output are the same variable '{ui}'")
    u = _signal(vars_, ui, "input", path)
    y = _signal(vars_, yi, "output", path)
    if u.shape != y.shape:
        raise YkgenError(f"'{path}': the input '{ui}' has {u.size} samples and the output '{yi}' {y.size}: "
                         "they must be the same length")
    if u.size < MIN_SAMPLES:
        raise YkgenError(f"'{path}': {u.size} samples; a record needs at least {MIN_SAMPLES}")
    rate = _rate(vars_, fs, path, time_name, u.size)
    rec = Record(u, y, rate, str(path), ui, yi, u_raw=u.copy())
    if np.ptp(u) == 0:
        raise YkgenError(f"'{path}': the input '{ui}' is constant: nothing is excited")
    if np.ptp(y) == 0:
        raise YkgenError(f"'{path}': the output '{yi}' is constant: the record holds no response")
    _saturation(rec, allow_clipped)
    _detrend(rec)
    return rec


def _longest_run(mask):
    """The longest run of True in ``mask``."""
    best = cur = 0
    for v in mask:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best


def _saturation(rec, allow_clipped):
    """A clipped output is not the plant's response. It shows as runs of samples held at the
    output's extremes: more than SATURATED_FRACTION of them, with a run of CLIPPED_RUN or
    more, is refused (unless ``allow_clipped``); fewer are noted. A quantized output reaches
    its extremes too, but seldom for long."""
    y = rec.y
    at_hi, at_lo = y == y.max(), y == y.min()
    at = int(at_hi.sum() + at_lo.sum())
    run = max(_longest_run(at_hi), _longest_run(at_lo))
    n = y.size
    if at > SATURATED_FRACTION * n and run >= CLIPPED_RUN and not allow_clipped:
        raise YkgenError(f"'{rec.source}': the output '{rec.output_name}' looks clipped: {at} samples "
                         f"({100 * at / n:.1f} %) at its extremes {y.min():g} and {y.max():g}, up to {run} in a row; "
                         "lower the excitation (or --allow-clipped if that is the ADC's resolution)")
    if at > 2:
        rec.notes.append(f"{at} output samples at the output's extremes (up to {run} in a row: clipped, or "
                         "quantized); kept")


def _detrend(rec):
    """Offsets and linear drifts are not the plant's response to the excitation."""
    k = np.arange(rec.n) / rec.fs
    for name in ("u", "y"):
        v = getattr(rec, name)
        slope, offset = np.polyfit(k, v, 1)
        setattr(rec, name, v - (offset + slope * k))
        label = rec.input_name if name == "u" else rec.output_name
        rec.notes.append(f"removed from {label}: offset {offset:.4g}, trend {slope:.4g} per s")
