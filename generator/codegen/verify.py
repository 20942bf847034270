"""Bit-for-bit verification of the emitted C against the reference model.

The generated files are compiled through cffi with the host C compiler
(``-std=c99 -O2 -ffp-contract=off``) and run in lockstep with the Python reference: the same
measurement every sample, then every state compared as bits (command, theta, U, D, observer,
T12 filters, F(z), both basis banks, the prepared Q output and the status word). NaNs compare
equal to NaNs of any payload (x86 and ARM differ in the default NaN); everything else by bits.
"""
import importlib.util
import itertools
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import YkgenError
from .reference import DTYPES, Regulator

CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math"]
# the work a verify run may ask for: its random sequences are held in memory whole
MAX_RANDOM_RUNS = 100
MAX_RANDOM_SAMPLES = 1_000_000
_counter = itertools.count()



def _dims(header_text, NAME):
    d = {}
    for k in ("N", "NT", "NF", "NQ", "NBANK", "NU"):
        m = re.search(rf"#define {NAME}_{k} (\d+)", header_text)
        if not m:
            raise YkgenError(f"{NAME}.h: no {NAME}_{k}; not a ykgen header")
        d[k] = int(m.group(1))
    m = re.search(r"typedef (float|double|int32_t) \w+_real_t;", header_text)
    if not m:
        raise YkgenError(f"{NAME}.h: no working type; not a ykgen header")
    d["real"] = m.group(1)
    if d["real"] == "int32_t":
        for k in ("Y", "U", "THETA"):
            m = re.search(rf"#define {NAME}_{k}_FRAC_BITS (\d+)", header_text)
            if not m:
                raise YkgenError(f"{NAME}.h: no {NAME}_{k}_FRAC_BITS; not a ykgen q31 header")
            d["F_" + k.lower()] = int(m.group(1))
    return d


#: the C type of each precision's words
C_TYPES = {"float32": "float", "float64": "double", "q31": "int32_t"}
#: numpy's
NP_TYPES = {"float32": np.float32, "float64": np.float64, "q31": np.int32}


def precision_of(real):
    return {v: k for k, v in C_TYPES.items()}[real]


def build(directory, name):
    """Compile the regulator in ``directory`` into a cffi module; returns (ffi, lib, dims)."""
    import cffi
    directory = Path(directory).resolve()  # cffi compiles from its own temporary directory
    hdr = directory / f"{name}.h"
    if not hdr.exists():
        raise YkgenError(f"no {name}.h in '{directory}'")
    # One process often compiles the same C again (verify, then simulate on the C engine, for
    # each scenario): the same sources and flags give the same library, which keeps no state
    # of its own (the regulator's state is the caller's struct).
    key = source_key(directory, name)
    if key in _BUILT:
        return _BUILT[key]
    NAME = name.upper()
    dm = _dims(hdr.read_text(), NAME)
    R = dm["real"]
    ffi = cffi.FFI()
    ffi.cdef(f"""
typedef {R} {name}_real_t;
typedef struct {{
    {R} xh[{dm['N']}]; {R} xv[{dm['NT']}]; {R} xc[{dm['NT']}]; {R} xf[{dm['NF']}];
    {R} bank_r[{dm['NBANK']}]; {R} bank_v[{dm['NBANK']}]; {R} psi[{dm['NQ']}];
    {R} theta[{dm['NQ']}]; {R} D[{dm['NQ']}]; {R} U[{dm['NU']}];
    {R} r; {R} p_r; {R} yq; {R} u; {R} vf_s; {R} sv_sy; {R} sv_s0; {R} sv_prev; {R} sv_avg; {R} sv_ref;
    {R} theta_snap[{3 * dm['NQ']}];
    int head_r; int head_v; uint32_t status; int adapt;
    uint32_t n_invalid; uint32_t n_saturated; uint32_t n_resets; uint32_t hold; uint32_t phase;
    uint32_t sv_level; uint32_t sv_n; uint32_t sv_grow; uint32_t sv_timer; uint32_t sv_dwell;
    uint32_t n_supervisor; uint32_t sv_slot; uint32_t sv_flag; uint32_t sv_over; uint32_t sv_skip; uint32_t sv_pending; uint32_t sv_rail;
    uint32_t sv_probe;
    {"uint32_t n_qsat;" if R == "int32_t" else ""}
}} {name}_t;
void {name}_init({name}_t *s);
{R} {name}_output(const {name}_t *s);
void {name}_update({name}_t *s, {R} y);
void {name}_set_adaptation({name}_t *s, int mode);
void {name}_reset_adaptation({name}_t *s);
uint32_t {name}_status(const {name}_t *s);
void {name}_clear_status({name}_t *s, uint32_t bits);
""")
    mod = compile_module(ffi, "_ykv", directory, name, [name], key, f"'{directory / (name + '.c')}'")
    if key is not None:
        _BUILT[key] = (mod.ffi, mod.lib, dm)
    return mod.ffi, mod.lib, dm


_BUILT = {}


def source_key(directory, name, sources=None):
    """A digest of what the compiler reads (the sources, ``name``.c by default, and every header
    beside them) and of the flags; None where a source is missing (the compiler's own message
    then says so)."""
    import hashlib
    # the compiler and flags distutils takes from the environment count as much as our own
    env = [os.environ.get(v) for v in ("CC", "CFLAGS", "CPPFLAGS", "LDSHARED", "LDFLAGS")]
    h = hashlib.sha256(repr((name, list(CFLAGS), env)).encode())
    paths = [directory / f"{s}.c" for s in (sources or [name])]
    if not all(p.exists() for p in paths):
        return None
    for path in paths + sorted(directory.glob("*.h")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def compile_module(ffi, prefix, directory, name, sources, key, what):
    """The cffi module of ``name``.h over ``sources`` (.c files in ``directory``), compiled with
    CFLAGS and imported; named by ``key`` (source_key) where there is one, so that the build
    cache can keep it."""
    modname = f"{prefix}_{name}_{key[:24]}" if key else f"{prefix}_{name}_{os.getpid()}_{next(_counter)}"
    ffi.set_source(modname, f'#include "{name}.h"', sources=[str(directory / f"{s}.c") for s in sources],
                   include_dirs=[str(directory)], extra_compile_args=CFLAGS, extra_link_args=["-Wl,-Bsymbolic"])
    return load_module(ffi, modname, what, cached=key is not None)


#: A folder where compiled modules are kept between processes, named by their sources' digest
#: (the test suite sets it, so that its workers compile each regulator once); unset, every
#: process compiles its own.
BUILD_CACHE_VARIABLE = "YKGEN_BUILD_CACHE"


def load_module(ffi, modname, what, cached=False):
    """Compile a cffi module set up with ``set_source`` and import it. The build directory goes
    once the module is loaded: the mapped library outlives its file. ``cached``: ``modname``
    names the sources' digest, and the folder BUILD_CACHE_VARIABLE names (if set) keeps the
    module for other processes."""
    cache = os.environ.get(BUILD_CACHE_VARIABLE) if cached else None
    kept = Path(cache) / f"{modname}.so" if cache else None
    if kept is not None and kept.exists():
        return _import(modname, kept)
    with tempfile.TemporaryDirectory(prefix="ykgen-verify-") as tmp:
        try:
            so = ffi.compile(tmpdir=tmp, verbose=False)
        except Exception as e:  # the compiler's message is in the exception
            raise YkgenError(f"compiling {what} failed: {e}") from None
        if kept is not None:
            import shutil
            kept.parent.mkdir(parents=True, exist_ok=True)
            part = kept.with_name(f"{kept.name}.{os.getpid()}.part")
            shutil.copyfile(so, part)
            os.replace(part, kept)   # whole or absent, for a process reading it meanwhile
        return _import(modname, so)


def _import(modname, so):
    spec = importlib.util.spec_from_file_location(modname, so)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class CRegulator:
    """The compiled regulator: output, update, adaptation modes."""

    def __init__(self, ffi, lib, dm, name, precision, delay_len=0):
        self.ffi, self.lib, self.dm, self.name = ffi, lib, dm, name
        self.delay_len = delay_len
        self.t = NP_TYPES[precision]
        self.q31 = precision == "q31"
        self.s = ffi.new(f"{name}_t *")
        getattr(lib, f"{name}_init")(self.s)
        self._update = getattr(lib, f"{name}_update")
        self._output = getattr(lib, f"{name}_output")

    def output(self):
        if self.q31:
            return self._output(self.s) * 2.0 ** -self.dm["F_u"]
        return self.t(self._output(self.s))

    @property
    def theta(self):
        th = np.frombuffer(self.ffi.buffer(self.s.theta), self.t).copy()
        return th * 2.0 ** -self.dm["F_theta"] if self.q31 else th

    @property
    def status(self):
        return int(self.s.status)

    @property
    def n_saturated(self):
        return int(self.s.n_saturated)

    @property
    def n_supervisor(self):
        return int(self.s.n_supervisor)

    @property
    def sv_level(self):
        return int(self.s.sv_level)

    def update(self, y):
        if self.q31:
            from .fixed import word_of
            self._update(self.s, word_of(y, self.dm["F_y"]))
        else:
            self._update(self.s, float(y))

    def raw_state(self, nbytes):
        """(the real-typed fields as one array, (head_r, head_v), status)."""
        s = self.s
        return (np.frombuffer(self.ffi.buffer(s, nbytes), self.t), (s.head_r, s.head_v),
                (s.status, s.n_invalid, s.n_saturated, s.n_resets, s.hold, s.phase, s.sv_level, s.sv_n,
                 s.sv_grow, s.sv_timer, s.sv_dwell, s.n_supervisor, s.sv_slot, s.sv_flag, s.sv_over, s.sv_skip, s.sv_pending, s.sv_rail,
                 s.sv_probe)
                + ((s.n_qsat,) if self.q31 else ()))

    def set_adaptation(self, on):
        getattr(self.lib, f"{self.name}_set_adaptation")(self.s, 1 if on else 0)

    def clear_status(self, bits):
        getattr(self.lib, f"{self.name}_clear_status")(self.s, bits)

    def reset_adaptation(self):
        getattr(self.lib, f"{self.name}_reset_adaptation")(self.s)

def compiled(design, precision=None):
    """The design's regulator as C: emitted into a temporary directory, compiled on this host
    (``CFLAGS``) and loaded. Returns ``make()``, which gives a fresh ``CRegulator`` each call:
    the engine ``ykgen simulate --engine c`` runs, the same bits as the reference (which is
    what ``verify`` checks) and many times faster."""
    from ..design.assembly import coefficients
    from .emit import generate
    precision = precision or design.precision
    with tempfile.TemporaryDirectory(prefix="ykgen-engine-") as tmp:
        generate(design, tmp, precision)
        ffi, lib, dm = build(tmp, design.name)
    delay_len = delay_length(coefficients(design)["basis"])
    return lambda: CRegulator(ffi, lib, dm, design.name, precision, delay_len)


def delay_length(basis):
    """Length of a delay bank's circular buffer (0 for the recursive banks)."""
    return (basis["n_q"] - 1) * basis["spacing"] if basis["kind"] in ("delay", "spaced_delay") else 0


@dataclass
class Mismatch:
    run: str
    sample: int
    field: str
    index: int
    reference: str
    c: str


@dataclass
class Report:
    precision: str
    runs: list = field(default_factory=list)      # [{"run", "samples", "values"}]
    mismatch: Mismatch = None

    @property
    def ok(self):
        return self.mismatch is None

    @property
    def values(self):
        return sum(r["values"] for r in self.runs)


def _hexbits(x):
    x = np.asarray(x)
    if x.dtype == np.uint32:
        return f"0x{int(x):08x}"
    if x.dtype == np.int32:
        return f"{int(x)} (0x{int(x.view(np.uint32)):08x})"
    w = 8 if x.dtype == np.float32 else 16
    return f"0x{int(x.view(np.uint32 if x.dtype == np.float32 else np.uint64)):0{w}x} ({float(x):.9g})"


# The real-typed fields of NAME_t, in declaration order (they are contiguous: one type, no
# padding), with the reference's state() key each corresponds to.
STATUS_FIELDS = ("status", "n_invalid", "n_saturated", "n_resets", "hold", "phase", "sv_level", "sv_n",
                 "sv_grow", "sv_timer", "sv_dwell", "n_supervisor", "sv_slot", "sv_flag", "sv_over", "sv_skip", "sv_pending", "sv_rail",
                 "sv_probe")
LAYOUT = ("xh", "xv", "xc", "xf", "bank_r", "bank_v", "psi", "theta", "D", "U", "r", "p_r", "yq", "u", "vf_s",
          "sv_sums", "theta_snap")


def state_sizes(dm):
    """Elements of each LAYOUT field, from the header's dimensions."""
    return {"xh": dm["N"], "xv": dm["NT"], "xc": dm["NT"], "xf": dm["NF"], "bank_r": dm["NBANK"],
            "bank_v": dm["NBANK"], "psi": dm["NQ"], "theta": dm["NQ"], "D": dm["NQ"], "U": dm["NU"],
            "r": 1, "p_r": 1, "yq": 1, "u": 1, "vf_s": 1, "sv_sums": 5, "theta_snap": 3 * dm["NQ"]}


def ref_row(ref, sizes, t):
    """The reference's real-typed state in NAME_t's layout (LAYOUT), and its status fields:
    Regulator.state() in LAYOUT's order, read straight from the regulator's fields (it runs
    after every sample of a proof, where the dictionary and its small arrays cost more than
    the comparison)."""
    n, U = ref.n_q, ref.U
    arrays = (ref.xh, ref.xv, ref.xc, ref.xf, ref.bank_r.state(), ref.bank_v.state(), ref.bank_r.psi, ref.theta,
              np.array(ref.D, t), np.array([U[i][j] for j in range(n) for i in range(j)], t))
    parts = []
    for k, a in zip(LAYOUT, arrays):
        parts.append(a)
        if len(a) < sizes[k]:  # C pads empty arrays to one element
            parts.append(np.zeros(sizes[k] - len(a), t))
    # r, p_r, yq, u, vf_s and sv_sums, one element each but sv_sums' five
    parts.append(np.array([ref.r, ref.bank_r.p if ref.bank_r.kind == "laguerre" else 0.0, ref.yq, ref.u,
                           ref.vf_s, ref.sv_sy, ref.sv_s0, ref.sv_prev, ref.sv_avg, ref.sv_ref], t))
    parts.append(ref.theta_snap.ravel())
    return np.concatenate(parts), ref.status_fields()


def _ref_row(ref, sizes, t):
    if hasattr(ref, "row"):
        return ref.row(sizes, LAYOUT)
    return ref_row(ref, sizes, t)


class Lockstep:
    """Compares the C regulator with the reference after init and after every update: all
    real-typed state as one vector of bits, and the status word."""

    def __init__(self, creg, ref, report, run_name):
        self.c, self.ref, self.report, self.run = creg, ref, report, run_name
        sizes = state_sizes(creg.dm)
        self.sizes = sizes
        self.offsets = np.cumsum([0] + [sizes[k] for k in LAYOUT])
        self.m = int(self.offsets[-1])
        self.t = creg.t
        self.itype = np.uint64 if self.t == np.float64 else np.uint32
        self.nbytes = self.m * np.dtype(self.t).itemsize
        dl = creg.delay_len
        if dl:
            # map the C buffers' logical order (circular) onto the reference's shift order
            self.rot = [(self.offsets[LAYOUT.index(k)], dl) for k in ("bank_r", "bank_v")]
        else:
            self.rot = []
        self.samples = 0
        self.values = 0
        self.check(-1)

    def _ref_vector(self):
        return _ref_row(self.ref, self.sizes, self.t)

    def _c_vector(self):
        vec, heads, status = self.c.raw_state(self.nbytes)
        vec = vec.copy()
        for (off, dl), head in zip(self.rot, heads):
            vec[off:off + dl] = vec[off + (head + np.arange(dl)) % dl]
        return vec, np.array(status, np.uint32)

    def check(self, k):
        if self.report.mismatch is not None:
            return False
        rv, rstat = self._ref_vector()
        cv, cstat = self._c_vector()
        ia, ib = rv.view(self.itype), cv.view(self.itype)
        self.values += self.m + 1
        if not np.array_equal(ia, ib):
            same = (ia == ib) if self.t == np.int32 else (ia == ib) | (np.isnan(rv) & np.isnan(cv))
            if not same.all():
                i = int(np.argmin(same))
                j = int(np.searchsorted(self.offsets, i, side="right") - 1)
                f = LAYOUT[j]
                self.report.mismatch = Mismatch(self.run, k, f, i - int(self.offsets[j]),
                                                _hexbits(rv[i]), _hexbits(cv[i]))
                return False
        if not np.array_equal(rstat, cstat):
            j = int(np.argmax(rstat != cstat))
            f = (STATUS_FIELDS + ("n_qsat",))[j]
            self.report.mismatch = Mismatch(self.run, k, f, 0, _hexbits(rstat[j]), _hexbits(cstat[j]))
            return False
        return True

    def step(self, k, y, ref):
        if self.report.mismatch is not None:
            return
        self.c.update(y)
        self.samples += 1
        self.check(k)

    def finish(self):
        self.report.runs.append({"run": self.run, "samples": self.samples, "values": self.values})


def verify_dir(design, directory, precision, scenarios=("case1", "case2"), random_runs=3,
               random_samples=2000, seed=0, progress=None):
    """Build ``directory``'s code and run it in lockstep with the reference."""
    from ..analysis import simulate as sim
    from ..design.assembly import coefficients
    ffi, lib, dm = build(directory, design.name)
    if dm["real"] != C_TYPES[precision]:
        raise YkgenError(f"'{directory}' holds {precision_of(dm['real'])} code, not {precision}")
    coeffs = coefficients(design)

    def reference():
        if precision == "q31":
            from .fixed import regulator
            return regulator(design)
        return Regulator(coeffs, precision)
    b = coeffs["basis"]
    delay_len = delay_length(b)
    rep = Report(precision)
    for name in scenarios:
        sc = sim.scenario(design, name)
        creg = CRegulator(ffi, lib, dm, design.name, precision, delay_len)
        ref = reference()
        ls = Lockstep(creg, ref, rep, f"scenario {name}")
        if sc.faults:
            sim.fault_run(design, sc, precision, on_sample=ls.step, regulator=ref)
        else:
            sim.run(design, sc, precision, on_sample=ls.step, regulator=ref)
        ls.finish()
        if progress:
            progress(rep)
        if not rep.ok:
            return rep
    rng = np.random.default_rng(seed)
    for i in range(random_runs):
        ref = reference()
        creg = CRegulator(ffi, lib, dm, design.name, precision, delay_len)
        ls = Lockstep(creg, ref, rep, f"random sequence {i}")
        ys, actions = random_sequence(rng, random_samples, coeffs)
        for k, (a, y) in enumerate(zip(actions, ys)):
            if a == 1:
                ref.adapt = False
                creg.set_adaptation(False)
            elif a == 2:
                ref.adapt = True
                creg.set_adaptation(True)
                ref.reset_adaptation()
                creg.reset_adaptation()
            ref.update(y if precision == "q31" else DTYPES[precision](y))
            ls.step(k, y, ref)
            if not rep.ok:
                break
        ls.finish()
        if not rep.ok:
            break
    return rep


def random_sequence(rng, n, coeffs):
    """One random input sequence of ``verify``: (measurements, actions). Amplitudes from 1e-3 to
    1, with NaN, infinities and spikes beyond the measurement limit now and then, and for a
    supervised design a stretch at the rail; action 1
    (at half time) freezes the adaptation, action 2 (at three quarters) turns it on again and
    resets it, so that every mode is exercised."""
    scale = 10.0 ** rng.uniform(-3, 0)
    ys = scale * rng.standard_normal(n)
    bad = rng.choice(n, size=max(1, n // 200), replace=False)
    ys[bad] = rng.choice([np.nan, np.inf, -np.inf, 100.0 * float(coeffs["y_max"])], size=len(bad))
    sv = coeffs.get("supervisor")
    if sv:
        # a loop at the rail: finite measurements beyond the limit, one in five valid, from an
        # eighth of the way in, for three and a half windows or a quarter of the sequence,
        # whichever is shorter (the supervisor's rail steps, where a window fits in it)
        w = int(sv["window"])
        a, m = n // 8, min(7 * w // 2, n // 4)
        rail = np.where(np.arange(m) % 2 == 0, 2.0, -2.0) * float(coeffs["y_max"])
        rail[np.arange(m) % 5 == 4] = 0.5 * scale
        ys[a:a + m] = rail
    actions = np.zeros(n, np.uint8)
    actions[n // 2] = 1
    if 3 * n // 4 != n // 2:
        actions[3 * n // 4] = 2
    return ys, actions


def check_against(directory, name, serialize, render, doc):
    """``verify --against DIRECTORY``: the directory's NAME.json against the design's own hash
    (``serialize(precision)`` gives (document, hash)) and every file against a fresh
    ``render(precision)``. Records the hash and the differing files in ``doc`` (``ok`` false on
    any), prints each difference, and returns the directory's precision."""
    import json
    js = directory / f"{name}.json"
    if not directory.is_dir():
        raise YkgenError(f"--against '{directory}': no such directory")
    if not js.is_file():
        raise YkgenError(f"'{directory}' holds no {name}.json file: not a directory generated for design '{name}'")
    try:
        have = json.loads(js.read_text(encoding="utf-8"))
    except (ValueError, OSError) as e:
        raise YkgenError(f"'{js}' is not a readable JSON file ({e.__class__.__name__}); regenerate the "
                         "directory with ykgen generate") from None
    if not isinstance(have, dict):
        raise YkgenError(f"'{js}' is not a serialized ykgen design; regenerate the directory with ykgen generate")
    prec = have.get("precision")
    if prec not in ("float32", "float64", "q31"):
        raise YkgenError(f"'{js}' names no precision")
    _, fresh = serialize(prec)
    doc["hash"] = {"directory": have.get("hash"), "design": fresh}
    if have.get("hash") != fresh:
        doc["ok"] = False
        print(f"design hash mismatch: {js} has {have.get('hash')}, the design gives {fresh}")
    diffs = diff_dir(render(prec), directory)
    doc["files"] = diffs
    for line in diffs:
        doc["ok"] = False
        print(line)
    return prec


def diff_dir(fresh, directory):
    """Files of ``directory`` that differ from the freshly rendered ``fresh`` ({name: text}):
    a list of 'file:line: ...' strings."""
    out = []
    directory = Path(directory)
    for fname, text in sorted(fresh.items()):
        p = directory / fname
        if not p.is_file():
            out.append(f"{p}: {'not a file' if p.exists() else 'missing'}")
            continue
        try:
            have = p.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as e:
            out.append(f"{p}: unreadable ({e.__class__.__name__})")
            continue
        want = text.splitlines()
        for i, (a, b) in enumerate(itertools.zip_longest(have, want), start=1):
            if a != b:
                a, b = a or "", b or ""
                col = next((j for j, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
                lo = max(0, col - 30)
                out.append(f"{p}:{i}:{col + 1}: differs from what the generator writes: has "
                           f"'...{a[lo:col + 30]}...', expected '...{b[lo:col + 30]}...'")
                break
    return out
