"""Bit-for-bit proof of the platform's C: each unit as a single-channel regulator
(verify.verify_dir, every state), then the platform unit, compiled with its units through
cffi, in lockstep with the reference's PlatformRegulator: the six commands and each channel's
theta and status compared as bits every sample, on the coupled platform's scenarios and on
random measurement sequences."""
import tempfile
from pathlib import Path

import numpy as np

from ..analysis import simulate as sim
from ..codegen import verify as ver
from ..errors import YkgenError
from ..codegen.reference import DTYPES
from . import codegen
from . import run as prun
from .multi import N_CHANNELS


def build(directory, pd):
    """Compile the platform unit in ``directory`` with its units; returns (ffi, lib)."""
    import cffi
    directory = Path(directory).resolve()
    name = pd.name
    if not (directory / f"{name}.h").exists():
        raise YkgenError(f"no {name}.h in '{directory}'")
    text = (directory / f"{name}.h").read_text()
    R = "float" if f"typedef float {name}_real_t;" in text else "double"
    ffi = cffi.FFI()
    ffi.cdef(f"""
typedef {R} {name}_real_t;
typedef struct {{ ...; }} {name}_t;
void {name}_init({name}_t *s);
void {name}_output(const {name}_t *s, {R} u[{N_CHANNELS}]);
void {name}_update({name}_t *s, const {R} y[{N_CHANNELS}]);
uint32_t {name}_status(const {name}_t *s);
const {R} *{name}_theta(const {name}_t *s, int channel);
void {name}_set_adaptation({name}_t *s, int mode);
""")
    units = pd.unit_names()
    key = ver.source_key(directory, name, [name] + units)
    if key in _BUILT:   # as verify.build: the same sources and flags, the same stateless library
        return _BUILT[key]
    mod = ver.compile_module(ffi, "_ykp", directory, name, [name] + units, key,
                             f"the platform '{directory / (name + '.c')}'")
    if key is not None:
        _BUILT[key] = (mod.ffi, mod.lib, R)
    return mod.ffi, mod.lib, R


_BUILT = {}


class CPlatform:
    """The compiled platform unit, with PlatformRegulator's interface."""

    def __init__(self, ffi, lib, name, precision, nq):
        self.ffi, self.lib, self.name, self.nq = ffi, lib, name, nq
        self.t = DTYPES[precision]
        self.R = "float" if precision == "float32" else "double"
        self.s = ffi.new(f"{name}_t *")
        getattr(lib, f"{name}_init")(self.s)
        self._u = ffi.new(f"{self.R}[{N_CHANNELS}]")
        self._y = ffi.new(f"{self.R}[{N_CHANNELS}]")
        # views on the C arrays, made once: the state struct does not move while it lives
        self._uv = np.frombuffer(ffi.buffer(self._u), self.t)
        self._yv = np.frombuffer(ffi.buffer(self._y), self.t)
        th = getattr(lib, f"{name}_theta")
        size = np.dtype(self.t).itemsize * nq
        self._thv = [np.frombuffer(ffi.buffer(th(self.s, j), size), self.t) for j in range(N_CHANNELS)]
        self._output = getattr(lib, f"{name}_output")
        self._update = getattr(lib, f"{name}_update")

    def output(self):
        self._output(self.s, self._u)
        return self._uv.copy()

    def update(self, y):
        # float64 to the C type by assignment: the same rounding as cffi's per-element store
        self._yv[:] = np.asarray(y, np.float64)
        self._update(self.s, self._y)

    @property
    def theta(self):
        return np.stack(self._thv)

    @property
    def status(self):
        return int(getattr(self.lib, f"{self.name}_status")(self.s))

    def set_adaptation(self, on):
        getattr(self.lib, f"{self.name}_set_adaptation")(self.s, 1 if on else 0)


def compiled(pd, precision=None):
    """``make()`` giving a fresh CPlatform of the design: the engine of ``simulate --engine c``."""
    precision = precision or pd.precision
    with tempfile.TemporaryDirectory(prefix="ykgen-engine-") as tmp:
        codegen.generate(pd, tmp, precision)
        ffi, lib, _ = build(tmp, pd)
    nq = pd.channels[0].basis.n_q
    return lambda: CPlatform(ffi, lib, pd.name, precision, nq)


def _bits(a):
    a = np.asarray(a)
    u = a.view(np.uint32 if a.dtype == np.float32 else np.uint64).copy()
    u[np.isnan(a)] = 0      # NaN payloads differ between hosts; a NaN is a NaN
    return u


class _Lockstep:
    def __init__(self, creg, ref, run_name):
        self.creg, self.ref, self.run = creg, ref, run_name
        self.samples = 0
        self.mismatch = None

    def check(self, k):
        if self.mismatch is not None:
            return
        for what, a, b in (("command", self.creg.output(), self.ref.output()),
                           ("theta", self.creg.theta, self.ref.theta)):
            if not np.array_equal(_bits(a), _bits(b)):
                self.mismatch = f"{self.run}: sample {k}: the {what} differs (C {a.ravel()[:6]}, reference {b.ravel()[:6]})"
                return
        st = self.ref.status
        if self.creg.status != st:
            self.mismatch = f"{self.run}: sample {k}: the status differs (C {self.creg.status:#x}, reference {st:#x})"
        self.samples += 1


def verify_platform(pd, directory, precision, scenarios=("case1", "case2"), seconds=2.0, random_runs=2,
                    random_samples=2000, seed=0):
    """The platform unit against the reference: returns {"runs": [...], "ok": bool, "mismatch": str|None}."""
    ffi, lib, R = build(directory, pd)
    if R != ("float" if precision == "float32" else "double"):
        raise YkgenError(f"'{directory}' holds {R} code, not {precision}")
    nq = pd.channels[0].basis.n_q
    out = {"runs": [], "ok": True, "mismatch": None}

    def fresh():
        return CPlatform(ffi, lib, pd.name, precision, nq), prun.PlatformRegulator(pd, precision)

    for name in scenarios:
        sc = sim.shortened(prun.scenario(pd, name), seconds)
        creg, ref = fresh()
        ls = _Lockstep(creg, ref, f"scenario {name}")

        def step(k, y, reg):
            creg.update(y)
            ls.check(k)
        prun.run(pd, sc, precision, regulator=ref, on_sample=step)
        out["runs"].append({"run": ls.run, "samples": ls.samples})
        if ls.mismatch:
            out.update(ok=False, mismatch=ls.mismatch)
            return out
    rng = np.random.default_rng(seed)
    from ..design.assembly import coefficients
    coeffs = coefficients(pd.channels[0])
    for i in range(random_runs):
        creg, ref = fresh()
        ls = _Lockstep(creg, ref, f"random sequence {i}")
        cols = [ver.random_sequence(rng, random_samples, coeffs) for _ in range(N_CHANNELS)]
        ys = np.stack([c[0] for c in cols], axis=1)
        actions = cols[0][1]
        for k in range(random_samples):
            if actions[k]:
                on = actions[k] == 2
                creg.set_adaptation(on)
                for r in ref.regs:
                    r.adapt = on
            ref.update(ys[k])
            creg.update(ys[k])
            ls.check(k)
            if ls.mismatch:
                break
        out["runs"].append({"run": ls.run, "samples": ls.samples})
        if ls.mismatch:
            out.update(ok=False, mismatch=ls.mismatch)
            return out
    return out


def verify_all(pd, directory, precision, scenarios=("case1", "case2"), random_runs=2, random_samples=2000,
               platform_seconds=2.0):
    """Every unit (verify.verify_dir on its own strut's scenarios) and the platform unit."""
    units = []
    for u, d, idx in codegen.channel_designs(pd):
        rep = ver.verify_dir(d, directory, precision, scenarios, random_runs, random_samples)
        units.append((u, idx, rep))
        if not rep.ok:
            return units, None
    return units, verify_platform(pd, directory, precision, scenarios, platform_seconds, random_runs, random_samples)
