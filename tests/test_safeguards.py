"""Each runtime safeguard checked by what it must do, in the C and in the reference alike.

``verify`` compares the C with the reference, so it cannot see a change made identically on
both sides. Each check below states the safeguard's contract independently of either
implementation, and a second set of tests makes one-line mutants of both (the bugs a
careless edit would make) and shows that every check fails on them.
"""
import types
from importlib import resources

import numpy as np
import pytest

from ykgen.design import assembly as D
from ykgen.codegen import emit, verify as V
from ykgen.codegen import reference as R
from ykgen.codegen.reference import STATUS_INVALID_INPUT, STATUS_SATURATED, STATUS_THETA_RESET

NAME = "sg"


class RefSide:
    """The reference regulator behind the same small interface as the C."""

    def __init__(self, ref_module, coeffs, precision):
        self.r = ref_module.Regulator(coeffs, precision)
        self.t = self.r.t

    def update(self, y):
        self.r.update(y)

    theta = property(lambda self: np.array(self.r.theta, self.t))
    D = property(lambda self: np.array(self.r.D, self.t))
    status = property(lambda self: int(self.r.status))
    counters = property(lambda self: (self.r.n_invalid, self.r.n_saturated, self.r.n_resets))

    def poke_theta(self, i, v):
        self.r.theta[i] = self.t(v)

    def poke_status(self, bits):
        self.r.status = bits

    def clear_status(self, bits):
        self.r.clear_status(bits)


class CSide:
    def __init__(self, creg):
        self.c = creg
        self.t = creg.t

    def update(self, y):
        self.c.update(y)

    theta = property(lambda self: self.c.theta)
    D = property(lambda self: np.frombuffer(self.c.ffi.buffer(self.c.s.D), self.t).copy())
    status = property(lambda self: self.c.status)
    counters = property(lambda self: (self.c.s.n_invalid, self.c.s.n_saturated, self.c.s.n_resets))

    def poke_theta(self, i, v):
        self.c.s.theta[i] = v

    def poke_status(self, bits):
        self.c.s.status = bits

    def clear_status(self, bits):
        self.c.clear_status(bits)


def _bits(a):
    a = np.asarray(a)
    return a.view(np.uint32 if a.dtype == np.float32 else np.uint64)


# ---- the contracts --------------------------------------------------------------------------

def check_pause_after_clip(make, d):
    """After an update whose prepared command was clipped, the next update leaves theta and
    the U-D factors alone (the adaptation must not chase a disturbance beyond the actuator);
    otherwise the adaptation runs."""
    reg = make()
    fs = d.plant.fs
    k = np.arange(3000)
    y = 0.1 * np.sin(2 * np.pi * 35 * k / fs) + 0.05 * np.sin(2 * np.pi * 70 * k / fs)
    after_clip, moved_free, n_clip = [], [], 0
    for yk in y:
        sat0 = reg.counters[1]
        th0, d0 = _bits(reg.theta).copy(), _bits(reg.D).copy()
        reg.update(yk)
        moved = not (np.array_equal(_bits(reg.theta), th0) and np.array_equal(_bits(reg.D), d0))
        (after_clip if n_clip else moved_free).append(moved)
        n_clip = reg.counters[1] - sat0
    assert len(after_clip) > 100, "the run must clip often enough to test the pause"
    assert not any(after_clip), f"{sum(after_clip)} updates after a clipped command adapted"
    assert np.mean(moved_free) > 0.9, "the adaptation must run on the updates that follow no clip"


def check_nan_theta_restarts(make, d):
    """A theta that is NaN or infinite (or beyond the bound) restarts the adaptation: theta =
    theta0, D = P(0), the THETA_RESET bit and its counter; a finite theta within the bound
    does not."""
    t = R.DTYPES[d.precision]
    for bad in (np.nan, np.inf, -np.inf):
        reg = make()
        for yk in (0.01, -0.02, 0.015):
            reg.update(yk)
        assert reg.counters[2] == 0 and not reg.status & STATUS_THETA_RESET
        reg.poke_theta(0, bad)
        with np.errstate(invalid="ignore"):
            reg.update(0.01)
        assert reg.status & STATUS_THETA_RESET, f"theta[0] = {bad} did not restart the adaptation"
        assert reg.counters[2] == 1
        assert np.array_equal(_bits(reg.theta), _bits(np.asarray(d.theta0, t)))
        assert np.array_equal(_bits(reg.D), _bits(np.full(d.basis.n_q, d.p0, t)))


def check_limit_is_valid(make, d):
    """A measurement exactly at +/- the limit is valid; the next number beyond it, NaN and
    infinities are rejected and counted."""
    t = R.DTYPES[d.precision]
    lim = t(d.measurement_limit)
    reg = make()
    for y in (lim, -lim):
        reg.update(y)
    assert reg.counters[0] == 0 and not reg.status & STATUS_INVALID_INPUT, "a measurement at the limit was rejected"
    beyond = np.nextafter(lim, t(np.inf))
    for i, y in enumerate((beyond, -beyond, t(np.nan), t(np.inf), t(-np.inf)), start=1):
        reg.update(y)
        assert reg.counters[0] == i, f"{y!r} was not rejected"
    assert reg.status & STATUS_INVALID_INPUT


def check_clear_status_clears_only_its_bits(make, d):
    reg = make()
    every = STATUS_SATURATED | STATUS_INVALID_INPUT | STATUS_THETA_RESET
    reg.poke_status(every)
    reg.clear_status(STATUS_INVALID_INPUT)
    assert reg.status == STATUS_SATURATED | STATUS_THETA_RESET
    reg.clear_status(0)
    assert reg.status == STATUS_SATURATED | STATUS_THETA_RESET
    reg.clear_status(STATUS_SATURATED | STATUS_THETA_RESET)
    assert reg.status == 0


CHECKS = {
    "pause_after_clip": check_pause_after_clip,
    "nan_theta_restarts": check_nan_theta_restarts,
    "limit_is_valid": check_limit_is_valid,
    "clear_status": check_clear_status_clears_only_its_bits,
}

# The one-line bugs each check must catch: (C before, C after), (reference before, after).
MUTANTS = {
    "pause_after_clip": (("s->hold = 1u;", ";"), ("self.hold = max(self.hold, 1)", "pass")),
    "nan_theta_restarts": (
        (f"if (!(s->theta[i] >= -{NAME.upper()}_K_TMAX && s->theta[i] <= {NAME.upper()}_K_TMAX))",
         f"if (s->theta[i] < -{NAME.upper()}_K_TMAX || s->theta[i] > {NAME.upper()}_K_TMAX)"),
        ("if not np.all((self.theta >= -self.theta_max) & (self.theta <= self.theta_max)):",
         "if np.any((self.theta < -self.theta_max) | (self.theta > self.theta_max)):")),
    "limit_is_valid": (
        (f"y <= {NAME.upper()}_K_YMAX && y >= -{NAME.upper()}_K_YMAX",
         f"y < {NAME.upper()}_K_YMAX && y > -{NAME.upper()}_K_YMAX"),
        ("y > self.y_max or y < -self.y_max", "y >= self.y_max or y <= -self.y_max")),
    "clear_status": (("s->status &= ~bits;", "s->status = 0u;"),
                     ("self.status &= ~int(bits) & 0xFFFFFFFF", "self.status = 0")),
}


@pytest.fixture(scope="module")
def design():
    # a command limit low enough that a 0.1 V tone clips it about half the time
    # each safeguard on its own: the supervisor (tests/test_supervisor.py) would hold the open-loop
    # adaptation these checks watch
    return D.load_design("strut", {"name": NAME, "actuator.saturation": 0.05, "supervisor.enabled": False})


def _compile(design, out, mutation=None):
    emit.generate(design, out)
    if mutation:
        src = out / f"{NAME}.c"
        text = src.read_text()
        assert text.count(mutation[0]) == 1, mutation[0]
        src.write_text(text.replace(*mutation))
    ffi, lib, dm = V.build(out, NAME)
    return lambda: CSide(V.CRegulator(ffi, lib, dm, NAME, design.precision))


def _mutant_reference(mutation):
    src = resources.files("ykgen.codegen").joinpath("reference.py").read_text()
    assert src.count(mutation[0]) == 1, mutation[0]
    mod = types.ModuleType("ykgen.codegen._mutant_reference")
    mod.__package__ = "ykgen.codegen"
    exec(compile(src.replace(*mutation), "mutant reference", "exec"), mod.__dict__)
    return mod


@pytest.fixture(scope="module")
def c_side(design, tmp_path_factory):
    return _compile(design, tmp_path_factory.mktemp("sg") / "gen")


@pytest.mark.parametrize("check", CHECKS)
def test_safeguard_in_the_reference(design, check):
    coeffs = D.coefficients(design)
    CHECKS[check](lambda: RefSide(R, coeffs, design.precision), design)


@pytest.mark.parametrize("check", CHECKS)
def test_safeguard_in_the_c(design, c_side, check):
    CHECKS[check](c_side, design)


@pytest.mark.parametrize("check", CHECKS)
def test_each_check_catches_its_mutant_on_both_sides(design, tmp_path, check):
    c_mut, ref_mut = MUTANTS[check]
    make_c = _compile(design, tmp_path / "gen", c_mut)
    with pytest.raises(AssertionError):
        CHECKS[check](make_c, design)
    mod = _mutant_reference(ref_mut)
    coeffs = D.coefficients(design)
    with pytest.raises(AssertionError):
        CHECKS[check](lambda: RefSide(mod, coeffs, design.precision), design)


# The largest settings the design file accepts (config.MAX_SIGNAL and config.HUGE).
EXTREME = {"safety.measurement_limit": 1e8, "adaptation.p0": 1e12, "adaptation.d_max": 1e12,
           "safety.theta_limit": 1e12}


@pytest.mark.parametrize("spec,saturation", [("strut", 1e12), ("gipsa", 10.0)])
def test_the_largest_accepted_limits_keep_every_state_finite(tmp_path, spec, saturation):
    """Measurements anywhere within the largest accepted limit, with the largest P(0), D
    bound and theta bound: every state of the C and of the reference stays finite, and the
    two agree bit for bit."""
    from ykgen import config
    assert max(EXTREME.values()) == config.HUGE and EXTREME["safety.measurement_limit"] == config.MAX_SIGNAL
    d = D.load_design(spec, {**EXTREME, "name": NAME, "actuator.saturation": saturation})
    emit.generate(d, tmp_path / "gen")
    ffi, lib, dm = V.build(tmp_path / "gen", NAME)
    lim, fs, k = d.measurement_limit, d.plant.fs, np.arange(1500)
    for run, y in {"alternating": lim * (-1.0) ** k, "tone": lim * np.sin(2 * np.pi * d.tones_hz[0] * k / fs),
                   "uniform": np.random.default_rng(3).uniform(-lim, lim, k.size),
                   "small": 1e-3 * np.sin(2 * np.pi * d.tones_hz[-1] * k / fs)}.items():
        ref = R.Regulator(D.coefficients(d), d.precision)
        c = V.CRegulator(ffi, lib, dm, NAME, d.precision)
        rep = V.Report(d.precision)
        ls = V.Lockstep(c, ref, rep, run)
        with np.errstate(over="ignore", invalid="ignore"):
            for i, yk in enumerate(y):
                c.update(yk)
                ref.update(yk)
                assert ls.check(i), rep.mismatch
                vec, _ = ls._ref_vector()
                assert np.all(np.isfinite(vec)), (run, i)
        assert ref.n_invalid == 0, run  # all of them within the limit
