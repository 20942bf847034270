"""The TOML design file: its schema (every key documented in docs/design-file.md), defaults and
validation. Every error names the file, the key and the problem."""
import math
from pathlib import Path

from .errors import YkgenError, did_you_mean

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

C_KEYWORDS = set("""auto break case char const continue default do double else enum extern float
for goto if inline int long register restrict return short signed sizeof static struct switch
typedef union unsigned void volatile while _Bool _Complex _Imaginary""".split())

AUTO = "auto"

# Ranges of the numeric keys. Magnitudes from TINY to HUGE are normal numbers in float32 with
# room to spare, so no setting rounds to zero or to infinity in the C; signals (limits,
# amplitudes) stop at MAX_SIGNAL so that their squares and the RLS's products stay finite in
# float32 (the measurement limit's, with the D bound, is checked in design.build).
TINY, HUGE = 1e-12, 1e12
MAX_SIGNAL = 1e8
MAX_RATE_HZ = 1e7
MAX_SEGMENTS = 1000
MAX_SECONDS = 1e6  # a scenario's times; what a run can hold is checked in simulate.scenario


def _num(lo=None, hi=None, lo_open=False, hi_open=False, integer=False, auto=False):
    def check(v, key):
        if auto and v == AUTO:
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            alt = ' or "auto"' if auto else ""
            raise YkgenError(f"must be a number{alt}, got {_short(v)}", key=key)
        if integer and (not isinstance(v, int)):
            raise YkgenError(f"must be an integer, got {v!r}", key=key)
        if not math.isfinite(v):
            raise YkgenError(f"must be finite, got {v!r}", key=key)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise YkgenError(f"must be {'>' if lo_open else '>='} {lo:g}, got {v!r}", key=key)
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise YkgenError(f"must be {'<' if hi_open else '<='} {hi:g}, got {v!r}", key=key)
        return v
    check.range = (lo, hi, lo_open, hi_open, integer)
    return check


def _num_or_tones(inner):
    """A number, "auto", or "tones" (youla.kautz_frequency_hz: a pole pair at each design tone)."""
    def check(v, key):
        if v == "tones":
            return v
        if isinstance(v, str) and v != AUTO:
            raise YkgenError(f'must be a number, "auto" or "tones", got {_short(v)}', key=key)
        return inner(v, key)
    check.range = inner.range
    return check


def range_text(check):
    """The accepted range of a numeric key, as docs/design-file.md states it."""
    lo, hi, lo_open, hi_open, integer = check.range
    if integer:
        lo, hi = (None if lo is None else int(lo)), (None if hi is None else int(hi))
    text = ("an integer " if integer else "") + ("in " if lo is not None and hi is not None else "")
    if lo is not None and hi is not None:
        return text + f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return text + f"{'>' if lo_open else '>='} {lo:g}"
    return text + f"{'<' if hi_open else '<='} {hi:g}"


def numeric_ranges():
    """{key: range text} of every numeric key of the design file."""
    return {(f"{s}.{k}" if s else k): range_text(chk) for s, keys in SCHEMA.items()
            for k, (chk, _) in keys.items() if hasattr(chk, "range")}


def _short(v):
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _choice(*options):
    def check(v, key):
        if v not in options:
            raise YkgenError(f"must be one of {', '.join(map(repr, options))}, got {v!r}", key=key)
        return v
    return check


def _bool(v, key):
    if not isinstance(v, bool):
        raise YkgenError(f"must be true or false, got {v!r}", key=key)
    return v


def _str(v, key):
    if not isinstance(v, str) or not v:
        raise YkgenError(f"must be a non-empty string, got {v!r}", key=key)
    return v


# The C library's and POSIX's headers: NAME.h sits on the include path the CMake fragment
# exports, so a regulator named like one of them would shadow it. Also STM32Cube's main.h and
# CMSIS-DSP's arm_math.h, which every such firmware includes.
SYSTEM_HEADERS = set("""assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp
signal stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath threads
time uchar wchar wctype aio arpa cpio dirent dlfcn fcntl fmtmsg fnmatch ftw glob grp iconv langinfo
libgen monetary mqueue ndbm netdb nl_types poll pthread pwd regex sched search semaphore spawn strings
stropts syslog tar termios trace ulimit unistd utime utmpx wordexp alloca malloc memory endian features
main arm_math""".split())
# Stems S whose S_t is a type of the C library or POSIX: the regulator's struct is NAME_t.
SYSTEM_TYPE_STEMS = set("""int8 int16 int32 int64 uint8 uint16 uint32 uint64 int_least8 int_least16
int_least32 int_least64 uint_least8 uint_least16 uint_least32 uint_least64 int_fast8 int_fast16
int_fast32 int_fast64 uint_fast8 uint_fast16 uint_fast32 uint_fast64 intptr uintptr intmax uintmax
size ssize ptrdiff wchar wint wctrans wctype mbstate max_align float double fenv fexcept fpos div ldiv
lldiv imaxdiv clock time sig_atomic off pid uid gid mode dev ino nlink blksize blkcnt id key useconds
suseconds timer clockid locale pthread pthread_attr pthread_mutex pthread_cond pthread_key sem
char16 char32 errno rsize""".split())
# Endings that make NAME's identifiers another regulator's: regulator "reg_real" has a struct
# reg_real_t, which is regulator "reg"'s working type; "reg_clear" has reg_clear_status().
CLASHING_ENDINGS = ("_real", "_clear")
MAX_PREFIX = 32


def _prefix(v, key):
    _str(v, key)
    if not (v.isascii() and v.isidentifier() and v == v.lower()) or v[0] == "_":
        raise YkgenError(f"'{v}' is not a valid prefix: lowercase letters, digits and _, starting with "
                         "a letter (NAME.h, NAME_t, NAME_init(), NAME_N, ...)", key=key)
    if len(v) > MAX_PREFIX:
        raise YkgenError(f"'{v}' is longer than {MAX_PREFIX} characters", key=key)
    if "__" in v or v.endswith("_"):
        raise YkgenError(f"'{v}' would give reserved identifiers (a double underscore in NAME_init)", key=key)
    if v in C_KEYWORDS:
        raise YkgenError(f"'{v}' is a C keyword", key=key)
    if v.startswith("ykrt"):
        raise YkgenError(f"'{v}' is in the runtime's namespace (ykrt.h, ykrt_*)", key=key)
    if v in SYSTEM_HEADERS:
        raise YkgenError(f"'{v}' would shadow the header <{v}.h> (of the C library, POSIX, STM32Cube or "
                         "CMSIS-DSP)", key=key)
    if v in SYSTEM_TYPE_STEMS:
        raise YkgenError(f"'{v}' would define {v}_t, a type of the C library or POSIX", key=key)
    for end in CLASHING_ENDINGS:
        if v.endswith(end):
            stem = v[:-len(end)]
            clash = f"{v}_t" if end == "_real" else f"{v}_status()"
            raise YkgenError(f"'{v}' ends in '{end}': its {clash} would collide with regulator '{stem}''s",
                             key=key)
    return v


def _unit(v, key):
    """A unit as the header prints it ("V", "N", "m/s^2"): short, plain, inert in C and Markdown."""
    if not (isinstance(v, str) and 0 < len(v) <= 16 and all(ch.isascii() and (ch.isalnum() or ch in "/^.%-")
                                                            for ch in v)):
        raise YkgenError(f"must be a unit of 1 to 16 letters, digits or / ^ . % -, e.g. \"V\" or \"m/s^2\", "
                         f"got {_short(v)}", key=key)
    return v


def _numlist(min_len=0, positive=False, distinct=False, max_len=64):
    def check(v, key):
        if not isinstance(v, list) or len(v) < min_len:
            raise YkgenError(f"must be a list of at least {min_len} numbers, got {_short(v)}", key=key)
        if len(v) > max_len:
            raise YkgenError(f"must hold at most {max_len} numbers, got {len(v)}", key=key)
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise YkgenError(f"must hold finite numbers only, got {_short(x)}", key=key)
            if positive and x <= 0:
                raise YkgenError(f"must hold positive numbers only, got {x!r}", key=key)
        if distinct and len(set(v)) < len(v):
            dup = sorted({x for x in v if v.count(x) > 1})
            raise YkgenError(f"lists {', '.join(f'{x:g}' for x in dup)} more than once", key=key)
        return [float(x) for x in v]
    return check


def _scale_range(lo, hi):
    """[low, high]: a range of factors on a model property that holds 1 (the model itself)."""
    def check(v, key):
        if not isinstance(v, list) or len(v) != 2:
            raise YkgenError(f"must be a range [low, high] of two numbers, got {_short(v)}", key=key)
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise YkgenError(f"must hold finite numbers only, got {_short(x)}", key=key)
            if x <= 0:
                raise YkgenError(f"must hold positive factors only, got {x!r}", key=key)
        a, b = float(v[0]), float(v[1])
        if a > b:
            raise YkgenError(f"is inverted: [{a:g}, {b:g}]; give [low, high]", key=key)
        if not a <= 1.0 <= b:
            raise YkgenError(f"must hold 1 (the model itself), got [{a:g}, {b:g}]", key=key)
        if a < lo or b > hi:
            raise YkgenError(f"must lie within [{lo:g}, {hi:g}], got [{a:g}, {b:g}]", key=key)
        return [a, b]
    return check


def _model_source(v, key):
    if not isinstance(v, dict):
        raise YkgenError("must be a table", key=key)
    allowed = {"file", "num", "den", "A", "B", "C", "D", "dt", "sample_rate_hz", "variables"}
    for k in v:
        if k not in allowed:
            raise YkgenError(f"unknown key '{k}'; allowed: {', '.join(sorted(allowed))}", key=f"{key}.{k}")
    return v


def _vector3(v, key):
    if not isinstance(v, list) or len(v) != 3:
        raise YkgenError(f"must be a point [x, y, z] in metres, got {_short(v)}", key=key)
    return _numlist(3)(v, key)


def _inertia(v, key):
    """"auto", the principal moments [Ixx, Iyy, Izz] or a 3 x 3 matrix (kg m^2, platform frame)."""
    if v == AUTO:
        return v
    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        return [_numlist(3, max_len=3)(r, key) for r in v]
    if isinstance(v, list) and len(v) == 3:
        return _numlist(3, max_len=3)(v, key)
    raise YkgenError(f"must be \"auto\", [Ixx, Iyy, Izz] or a 3 x 3 matrix, got {_short(v)}", key=key)


def _joints(v, key):
    if not (isinstance(v, list) and len(v) == 6 and all(isinstance(r, list) and len(r) == 3 for r in v)):
        raise YkgenError(f"must be six points [[x, y, z], ...] in metres, got {_short(v)}", key=key)
    return [_numlist(3, max_len=3)(r, key) for r in v]


DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")


def _dofs(v, key):
    if not isinstance(v, list) or not v:
        raise YkgenError(f"must be a non-empty list of degrees of freedom ({', '.join(DOF_NAMES)}), got {_short(v)}",
                         key=key)
    for d in v:
        if d not in DOF_NAMES:
            raise YkgenError(f"unknown degree of freedom {d!r}{did_you_mean(str(d), DOF_NAMES)}; known: "
                             f"{', '.join(DOF_NAMES)}", key=key)
    if len(set(v)) < len(v):
        raise YkgenError("lists a degree of freedom more than once", key=key)
    return list(v)


# section -> key -> (validator, default)
SCHEMA = {
    "": {
        "name": (_prefix, "ykgen_reg"),
        "precision": (_choice("float32", "float64", "q31"), "float32"),
    },
    "plant": {
        "example": (_choice("strut", "gipsa", "hexapod"), None),
        "secondary": (_model_source, None),
        "primary": (_model_source, None),
        "computational_delay": (_bool, False),
        "sample_rate_hz": (_num(1.0, MAX_RATE_HZ), None),
        "input_unit": (_unit, None),
        "output_unit": (_unit, None),
    },
    "central": {
        "reference_frequency_hz": (_num(0, lo_open=True, auto=True), AUTO),
        "reference_damping": (_num(1e-4, 1, hi_open=True), 0.6),
        "control_weight": (_num(1e-12, 1e12), 1.0),
        "band_snr": (_num(0, 1e12), 1000.0),
        "input_noise_snr": (_num(0, 1e12), 1000.0),
        "observer_time_constant_s": (_num(0, 1e4, lo_open=True), None),
        "regulator_time_constant_s": (_num(0, 1e4, lo_open=True), None),
    },
    "youla": {
        "basis": (_choice("delay", "spaced_delay", "laguerre", "kautz"), "kautz"),
        "n_q": (_num(1, 64, integer=True), 10),
        "spacing": (_num(1, 1000, integer=True), 6),
        "laguerre_pole": (_num(0, 1, hi_open=True, auto=True), AUTO),
        "kautz_frequency_hz": (_num_or_tones(_num(0, lo_open=True, auto=True)), AUTO),
        "kautz_damping": (_num(1e-4, 1, hi_open=True), 0.3),
        "filter_corner_hz": (_num(0, lo_open=True, auto=True), AUTO),
        "filter_order": (_num(1, 4, integer=True), 4),
        "tones_hz": (_numlist(1, positive=True, distinct=True), None),
    },
    "adaptation": {
        "forgetting": (_num(0.5, 1), 0.99),
        "forgetting_min": (_num(0.5, 1), None),
        "forgetting_window_s": (_num(0, 1e4, lo_open=True), 0.005),
        "p0": (_num(TINY, HUGE, auto=True), AUTO),
        "d_max": (_num(TINY, HUGE, auto=True), AUTO),
        "theta0": (_choice("zero", "star"), "zero"),
        "regularization": (_num(0, 1e6), 3.0),
        "regularization_period": (_num(2, 1000, integer=True), 4),
        "noise_std": (_num(TINY, 1e6, auto=True), AUTO),
    },
    "actuator": {
        "saturation": (_num(TINY, HUGE), 10.0),
    },
    "realization": {
        "kind": (_choice("modal", "dense"), "modal"),
    },
    "fixed_point": {
        "division": (_choice("newton", "divide"), "newton"),
    },
    "safety": {
        "measurement_limit": (_num(TINY, MAX_SIGNAL, auto=True), AUTO),
        "theta_limit": (_num(TINY, HUGE, auto=True), AUTO),
        "resume_holdoff_s": (_num(0, 10), 0.05),
    },
    "uncertainty": {
        "frequency_scale": (_scale_range(0.5, 2.0), None),
        "damping_scale": (_scale_range(0.05, 20.0), None),
        "gain_scale": (_scale_range(0.1, 10.0), None),
        "extra_delay": (_num(0, 16, integer=True), 0),
    },
    "supervisor": {
        "enabled": (_bool, True),
        "window_s": (_num(0, 10, lo_open=True, auto=True), 0.05),
        "margin_db": (_num(0, 60), 6.0),
        "growth_db": (_num(0, 60, lo_open=True), 3.0),
        "growth_windows": (_num(1, 1000, integer=True), 3),
        "theta_factor": (_num(1, 1e6), 10.0),
        "ratio_windows": (_num(1, 1000, integer=True), 2),
        "dwell_s": (_num(0, 3600, lo_open=True), 1.0),
    },
    "hexapod": {
        "cube_edge_m": (_num(1e-3, 10), 0.1),
        "payload_mass_kg": (_num(1e-3, 1e5), 4.0),
        "payload_inertia_kg_m2": (_inertia, AUTO),
        "payload_com_m": (_vector3, [0.0, 0.0, 0.0]),
        "base_mass_kg": (_num(1e-3, 1e5), 12.0),
        "base_inertia_kg_m2": (_inertia, AUTO),
        "base_joints_m": (_joints, None),
        "payload_joints_m": (_joints, None),
        "coupling_scale": (_num(0, 10), 1.0),
        "strut_spread": (_num(0, 0.5), 0.0),
        "spread_seed": (_num(0, 2 ** 32 - 1, integer=True), 1),
        "disturbance_dof": (_dofs, list(DOF_NAMES)),
        "design_on": (_choice("each", "nominal", "modal"), "each"),
    },
    "simulation": {
        "noise_std": (_num(0, MAX_SIGNAL), 0.002),
        "tone_amplitude": (_num(TINY, MAX_SIGNAL), 0.08),
        "amplitude_at": (_choice("output", "input"), "output"),
        "adc_bits": (_num(0, 32, integer=True), 16),
        "adc_full_scale": (_num(TINY, MAX_SIGNAL), 10.0),
        "dac_bits": (_num(0, 32, integer=True), 16),
        "dac_full_scale": (_num(TINY, MAX_SIGNAL), 10.0),
        "seed": (_num(0, 2 ** 32 - 1, integer=True), 1),
        "plant_frequency_scale": (_num(0.1, 10), 1.0),
        "plant_damping_scale": (_num(0.1, 10), 1.0),
        "plant_gain_scale": (_num(0.1, 10), 1.0),
        "plant_extra_delay": (_num(0, 100, integer=True), 0),
        "plant_extra_mode_hz": (_num(0, 1e9), 0.0),
        "plant_extra_mode_damping": (_num(1e-4, 0.999), 0.02),
        "plant_extra_mode_gain": (_num(0, 100), 0.3),
    },
}
#: the true plant's mismatch keys, in [simulation] and in each scenario
MISMATCH_KEYS = ("plant_frequency_scale", "plant_damping_scale", "plant_gain_scale", "plant_extra_delay",
                 "plant_extra_mode_hz", "plant_extra_mode_damping", "plant_extra_mode_gain")

SCENARIO_KEYS = {"duration_s", "segments", "settle_s", "amplitude", "noise_std", "faults", *MISMATCH_KEYS}
FAULT_KEYS = {"kind": True, "start_s": True, "duration_s": True, "value": False, "period": False}
FAULT_KINDS = ("nan", "stuck", "spike", "burst", "silence")


def validate(raw, file=None):
    """Checked design dict with every default filled in. ``raw`` is the parsed TOML."""
    if not isinstance(raw, dict):
        raise YkgenError("the design file must be a TOML table", file)
    out = {}
    for sect, keys in SCHEMA.items():
        if sect == "":
            src = {k: v for k, v in raw.items() if not isinstance(v, dict)}
        else:
            src = raw.get(sect, {})
            if not isinstance(src, dict):
                raise YkgenError("must be a table ([section])", file, sect)
        dst = out if sect == "" else out.setdefault(sect, {})
        for k, v in src.items():
            full = k if sect == "" else f"{sect}.{k}"
            if k not in keys:
                raise YkgenError(f"unknown key{did_you_mean(k, keys)}; known keys here: {', '.join(sorted(keys))}",
                                 file, full)
            try:
                dst[k] = keys[k][0](v, full)
            except YkgenError as e:
                raise e.located(file, full)
        for k, (_, default) in keys.items():
            dst.setdefault(k, default)
    for k, v in raw.items():
        if isinstance(v, dict) and k not in SCHEMA and k != "scenarios":
            known = [s for s in SCHEMA if s] + ["scenarios"]
            raise YkgenError(f"unknown section{did_you_mean(k, known)}; known: {', '.join(known)}", file, k)
    scen = raw.get("scenarios", {})
    if not isinstance(scen, dict):
        raise YkgenError("must be a table of scenarios", file, "scenarios")
    out["scenarios"] = {}
    for name, s in scen.items():
        try:
            key = f"scenarios.{name}"
            if not isinstance(s, dict):
                raise YkgenError("must be a table", file, key)
            for k in s:
                if k not in SCENARIO_KEYS:
                    raise YkgenError(f"unknown key{did_you_mean(k, SCENARIO_KEYS)}; known: "
                                     f"{', '.join(sorted(SCENARIO_KEYS))}", file, f"{key}.{k}")
            segs = s.get("segments")
            if isinstance(segs, list) and len(segs) > MAX_SEGMENTS:
                raise YkgenError(f"must hold at most {MAX_SEGMENTS} segments, got {len(segs)}", file, f"{key}.segments")
            if not isinstance(segs, list) or not segs:
                raise YkgenError("must be a non-empty list of tone lists, e.g. [[60, 65], [40, 55]]", file, f"{key}.segments")
            for seg in segs:
                _numlist(1, positive=True, distinct=True)(seg, f"{key}.segments")
            for k in ("duration_s", "settle_s"):
                if k in s:
                    _num(0, MAX_SECONDS, lo_open=True)(s[k], f"{key}.{k}")
            for k in ("amplitude", "noise_std"):
                if k in s:
                    _num(0, MAX_SIGNAL)(s[k], f"{key}.{k}")
            for k in MISMATCH_KEYS:
                if k in s:
                    SCHEMA["simulation"][k][0](s[k], f"{key}.{k}")
            s = dict(s)
            s["faults"] = _faults(s.get("faults", []), file, f"{key}.faults")
            n_seg = len(segs)
            total = float(s.get("duration_s", 5.0 * n_seg))
            for i, f in enumerate(s["faults"]):
                if f["start_s"] + f["duration_s"] > total + 1e-9:
                    raise YkgenError(f"ends at {f['start_s'] + f['duration_s']:g} s, after the scenario's end "
                                     f"({total:g} s)", file, f"{key}.faults[{i}]")
            out["scenarios"][name] = s
        except YkgenError as e:
            raise e.located(file) from None
    p = out["plant"]
    if p["example"] is None and p["secondary"] is None:
        raise YkgenError("the design names no plant: set plant.example (\"strut\" or \"gipsa\") "
                         "or a [plant.secondary] model", file, "plant")
    if p["example"] is not None and p["secondary"] is not None:
        raise YkgenError("give either plant.example or [plant.secondary], not both", file, "plant")
    if "hexapod" in raw and p["example"] != "hexapod":
        raise YkgenError("[hexapod] describes the platform of plant.example = \"hexapod\"; this design's plant is "
                         "another", file, "hexapod")
    return out


def _faults(v, file, key):
    """A scenario's faults: a list of tables {kind, start_s, duration_s[, value][, period]}."""
    if not isinstance(v, list):
        raise YkgenError("must be a list of fault tables, e.g. [{kind = \"nan\", start_s = 3, duration_s = 0.5}]",
                         file, key)
    out = []
    for i, f in enumerate(v):
        k = f"{key}[{i}]"
        if not isinstance(f, dict):
            raise YkgenError("must be a table {kind, start_s, duration_s}", file, k)
        for name in f:
            if name not in FAULT_KEYS:
                raise YkgenError(f"unknown key{did_you_mean(name, FAULT_KEYS)}; known: {', '.join(FAULT_KEYS)}",
                                 file, f"{k}.{name}")
        for name, required in FAULT_KEYS.items():
            if required and name not in f:
                raise YkgenError("missing", file, f"{k}.{name}")
        if f["kind"] not in FAULT_KINDS:
            raise YkgenError(f"must be one of {', '.join(FAULT_KINDS)}, got {f['kind']!r}", file, f"{k}.kind")
        g = {"kind": f["kind"]}
        try:
            g["start_s"] = float(_num(0, MAX_SECONDS)(f["start_s"], f"{k}.start_s"))
            g["duration_s"] = float(_num(0, MAX_SECONDS, lo_open=True)(f["duration_s"], f"{k}.duration_s"))
            g["value"] = float(_num(0, MAX_SIGNAL)(f.get("value", 0.0), f"{k}.value"))
            g["period"] = int(_num(1, 10 ** 9, integer=True)(f.get("period", 1), f"{k}.period"))
        except YkgenError as e:
            raise e.located(file) from None
        if g["kind"] == "spike" and not g["value"]:
            g["value"] = 100.0
        out.append(g)
    return out


def load(path, overrides=None):
    """The checked design of a file; ``overrides`` ({"section.key": value}) are applied to the
    parsed TOML before validation, so they are checked like the file's own keys."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise YkgenError("no such design file", path) from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as e:
        raise YkgenError(f"cannot read the design file ({e.__class__.__name__})", path) from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise YkgenError(f"not valid TOML: {e}", path) from None
    except RecursionError:
        raise YkgenError("not a design file: its tables or arrays are nested too deeply", path) from None
    return validate(apply_overrides(raw, overrides), path)


def apply_overrides(raw, overrides):
    for k, v in (overrides or {}).items():
        sect, _, key = k.rpartition(".")
        dst = raw
        for part in sect.split(".") if sect else []:
            dst = dst.setdefault(part, {})
        if v is None:
            dst.pop(key, None)     # None: back to the key's default
        else:
            dst[key] = v
    return raw
