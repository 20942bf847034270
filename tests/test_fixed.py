"""The q31 precision: the integer reference against the emitted C, bit for bit; saturation
instead of wrap-around; the formats against runs they were not chosen from; bad input."""
import fcntl
import pickle
import subprocess
from pathlib import Path
import sys

import numpy as np
import pytest

from ykgen.analysis import simulate as sim
from ykgen.codegen import emit, fixed, verify
from ykgen.design import assembly as D
from ykgen.errors import YkgenError



@pytest.fixture(scope="session")
def qdesign(tmp_path_factory):
    """qdesign(example, **overrides) -> a design whose q31 plan every worker shares (the plan's
    range runs take seconds): computed once, pickled under a lock, put into fixed's cache."""
    root = tmp_path_factory.getbasetemp()
    if root.name.startswith("popen-gw"):
        root = root.parent
    folder = root / "q31-plans"
    folder.mkdir(exist_ok=True)

    def get(example, quick=False, **ov):
        """quick: formats from half a second of case one only (for the bit-exactness of a
        variant, where what the formats are does not matter)."""
        d = D.load_design(example, dict(ov))
        h = fixed.plan_key(d)
        division = d.config["fixed_point"]["division"]
        seconds, names = (0.5, ("case1",)) if quick else (2.0, None)
        path = folder / f"{h}-{division}-{quick}.pickle"
        with open(folder / f"{h}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if path.exists():
                P = pickle.loads(path.read_bytes())
            else:
                P = fixed.plan(d, seconds=seconds, scenarios=names)
                path.write_bytes(pickle.dumps(P))
        # the default plan of the design, for what generates and runs it
        fixed._PLANS[(h, division, 2.0, None)] = P
        return d, P
    return get


def _compiled(d, tmp_path):
    emit.generate(d, tmp_path / "g", "q31")
    ffi, lib, dm = verify.build(tmp_path / "g", d.name)
    return lambda: verify.CRegulator(ffi, lib, dm, d.name, "q31", verify.delay_length(D.coefficients(d)["basis"]))


@pytest.fixture(scope="session")
def strut_q31(qdesign, tmp_path_factory):
    """The strut's q31 design and its compiled C, once per worker."""
    d, _ = qdesign("strut")
    return d, _compiled(d, tmp_path_factory.mktemp("strut-q31"))


def _lockstep(d, make_c, ys, name="run"):
    rep = verify.Report("q31")
    ref = fixed.regulator(d)
    ls = verify.Lockstep(make_c(), ref, rep, name)
    for k, y in enumerate(ys):
        ref.update(y)
        ls.step(k, y, ref)
        if not rep.ok:
            break
    ls.finish()
    return rep, ref


def test_rounding_and_reciprocal_are_exact():
    # round half up, in both directions, and left shifts for negative counts
    assert [fixed.rnd(v, 1) for v in (-3, -2, -1, 0, 1, 2, 3)] == [-1, -1, 0, 0, 1, 1, 2]
    assert fixed.rnd(-5, -2) == -20
    # 1/b by Newton's iteration within one unit of the exact rounded quotient, over the range
    # of beta's words
    Fb = 26
    for b in [1 << Fb, (1 << Fb) + 1, 3 << (Fb - 1), 7 << Fb, (1 << 31) - 1]:
        exact = round(2 ** (Fb + 30) / b)
        assert abs(fixed.recip_newton(b, Fb) - exact) <= 1, b
        assert fixed.recip_divide(b, Fb) == exact


def test_formats_follow_the_design(qdesign):
    # the measurement's and the command's formats come from the design's limits
    _, P = qdesign("strut")
    assert P["F"]["y"] == 27 and P["F"]["u"] == 27            # +/- 10 in Q4.27
    d2, P2 = qdesign("strut", quick=True, **{"actuator.saturation": 2.0})
    assert P2["F"]["u"] == 29                                 # +/- 2 in Q2.29
    assert P2["UMAX_u"] == 2 << 29
    # every 64-bit sum holds by construction: each linear row's words times full-scale words
    for part in ("obs", "t12v", "t12c", "fz"):
        w = P[part]
        A = np.abs(fixed._int_matrix(w))
        rows = A.sum(axis=1) + sum(np.abs(b) for b in w["b"])
        assert np.max(rows) * 2.0 ** 31 < 2.0 ** 63, part


def test_bit_exact_host_strut(strut_q31):
    d, make = strut_q31
    rng = np.random.default_rng(3)
    c = D.coefficients(d)
    for i in range(2):
        ys, _ = verify.random_sequence(rng, 2500, c)
        rep, _ = _lockstep(d, make, ys, f"random {i}")
        assert rep.ok, rep.mismatch
    # two scenarios, and a fault, shortened
    for name in ("case1", "case2", "fault-nan"):
        sc = sim.shortened(sim.scenario(d, name), 1.5 if name != "fault-nan" else 3.0)
        rep = verify.Report("q31")
        ref = fixed.regulator(d)
        ls = verify.Lockstep(make(), ref, rep, name)
        sim.run(d, sc, "q31", regulator=ref, on_sample=ls.step)
        assert rep.ok, rep.mismatch


@pytest.mark.parametrize("example, ov", [
    ("gipsa", {}),
    ("strut", {"youla.basis": "laguerre"}),
    ("strut", {"youla.basis": "delay"}),
    ("strut", {"realization.kind": "dense"}),
    ("strut", {"fixed_point.division": "divide"}),
    ("strut", {"youla.kautz_frequency_hz": "tones"}),
])
def test_bit_exact_every_basis_and_form(qdesign, tmp_path, example, ov):
    d, _ = qdesign(example, quick=True, **ov)
    make = _compiled(d, tmp_path)
    rng = np.random.default_rng(5)
    ys, _ = verify.random_sequence(rng, 3000, D.coefficients(d))
    rep, ref = _lockstep(d, make, ys)
    assert rep.ok, rep.mismatch


def test_saturates_and_counts_never_wraps(strut_q31):
    """At and beyond the bounds: a full-scale square wave at the measurement limit, far beyond
    what the structure makes, clips words to their formats' limits; the C clips the same words
    at the same samples (bit for bit, the counters equal), and the command stays within its
    limit. The reference's clip is to the limit of the value's sign, counted once."""
    d, make = strut_q31
    P = fixed.plan(d)
    q = fixed.QRegulator(P)
    assert q.sat(1 << 40) == fixed.WMAX and q.sat(-(1 << 40)) == -fixed.WMAX and q.n_qsat == 2
    assert q.sat(fixed.WMAX) == fixed.WMAX and q.n_qsat == 2
    y = P["YMAX"] * 2.0 ** -P["F"]["y"]
    ys = np.where((np.arange(6000) // 37) % 2 == 0, y, -y)
    ys[3000:3100] = 2 * y          # beyond the limit: rejected
    rep, ref = _lockstep(d, make, ys, "full scale")
    assert rep.ok, rep.mismatch
    assert ref.n_qsat > 0 and ref.status & fixed.STATUS_Q_SATURATED
    assert abs(ref.u) <= P["UMAX_u"]


def test_formats_hold_runs_they_were_not_chosen_from(strut_q31):
    """The formats come from 2 s of each scenario at the design's seed; whole scenarios at
    another noise seed and a 30 % louder disturbance clip nothing (the compiled C, bit-exact
    with the reference, counts the clips)."""
    d, make = strut_q31
    d2 = D.load_design("strut", {"simulation.seed": 7, "simulation.tone_amplitude": 0.104})
    for name in ("case1", "case2"):
        reg = make()
        r = sim.run(d2, sim.scenario(d2, name), "q31", regulator=reg)
        assert int(reg.s.n_qsat) == 0, name
        assert r.metrics["segments"][0]["attenuation_db"] < -20


def test_unrepresentable_design_refused(tmp_path):
    text = D.example_text("strut").replace("[actuator]", "[safety]\nmeasurement_limit = 1e8\n\n[actuator]")
    f = tmp_path / "big.toml"
    f.write_text(text)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "ykgen.cli", "generate", str(f), "--precision", "q31", "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "q31: the signal" in line and "would need the format Q" in line
    assert not out.exists()


def test_q31_generate_and_verify_against(qdesign, tmp_path):
    d, _ = qdesign("strut")
    from ykgen.cli import main
    out = tmp_path / "q"
    assert main(["generate", "strut", "--precision", "q31", "-o", str(out)]) == 0
    text = (out / "strut.c").read_text()
    assert "float" not in text and "double" not in text     # integer arithmetic only
    hdr = (out / "strut.h").read_text()
    assert "typedef int32_t strut_real_t;" in hdr and "#define STRUT_Y_FRAC_BITS 27" in hdr
    assert (out / "ykrt_q31.h").exists() and not (out / "ykrt.h").exists()
    assert main(["verify", "strut", "--precision", "q31", "--against", str(out), "--random", "1",
                 "--random-samples", "1000", "--scenario", "case1"]) == 0
    # one rounding shift changed by one bit: the lockstep finds it
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in out.iterdir():
        (bad / f.name).write_text(f.read_text())
    (bad / "strut.c").write_text(text.replace("#define STRUT_K_SH_ET (", "#define STRUT_K_SH_ET (1+", 1))
    ffi, lib, dm = verify.build(bad, "strut")
    ys, _ = verify.random_sequence(np.random.default_rng(1), 1000, D.coefficients(d))
    rep, _ = _lockstep(d, lambda: verify.CRegulator(ffi, lib, dm, "strut", "q31"), ys)
    assert not rep.ok


def test_bad_plan_inputs():
    with pytest.raises(YkgenError):
        fixed.words([3.0], 30, "x")         # 3 * 2^30 does not fit in 32 bits


def test_plan_cache_round_trips_and_survives_damage(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    d = D.load_design("strut", {"youla.n_q": 6})
    fresh = fixed.plan(d, seconds=0.5, scenarios=("case1",))
    files = list((tmp_path / "ykgen-q31").glob("*.json"))
    assert len(files) == 1
    fixed._PLANS.clear()
    again = fixed.plan(d, seconds=0.5, scenarios=("case1",))
    assert again is not fresh
    for k in ("obs_C", "theta0", "reg_rows"):
        assert np.array_equal(again[k], fresh[k])
    assert again["SH"] == fresh["SH"] and again["F"] == fresh["F"]
    assert np.array_equal(again["obs"]["dense"], fresh["obs"]["dense"])
    fixed._PLANS.clear()
    files[0].write_text("{not json")
    third = fixed.plan(d, seconds=0.5, scenarios=("case1",))
    assert third["SH"] == fresh["SH"]
    # the key: not the name nor the precision, but every setting the range runs depend on
    key = fixed.plan_key(d)
    assert fixed.plan_key(D.load_design("strut", {"youla.n_q": 6, "name": "other", "precision": "q31"})) == key
    assert fixed.plan_key(D.load_design("strut", {"youla.n_q": 6, "simulation.seed": 3})) != key
    assert fixed.plan_key(D.load_design("strut", {"youla.n_q": 6, "simulation.noise_std": 0.003})) != key


SANITIZE_Q31 = r"""
#include <stdint.h>
#include <stdio.h>
#include "strut.h"
int main(void) {
    strut_t s;
    uint32_t x = 12345u;
    long k;
    strut_init(&s);
    for (k = 0; k < 40000; ++k) {
        int32_t y;
        x = x * 1664525u + 1013904223u;
        /* full scale both ways, beyond the limit, the no-measurement word and small values */
        switch ((x >> 28) & 7u) {
        case 0: y = STRUT_Y_NONE; break;
        case 1: y = 2147483647; break;
        case 2: y = -2147483647; break;
        case 3: y = (k & 64) ? 1342177280 : -1342177280; break;
        default: y = (int32_t)(x >> 8) - (1 << 23); break;
        }
        if (k == 20000) strut_set_adaptation(&s, STRUT_ADAPT_FROZEN);
        if (k == 30000) { strut_set_adaptation(&s, STRUT_ADAPT_ON); strut_reset_adaptation(&s); }
        strut_update(&s, y);
        (void)strut_output(&s);
    }
    printf("%u %u\n", (unsigned)s.n_qsat, (unsigned)s.status);
    return 0;
}
"""


def test_no_undefined_behaviour_under_sanitizers(qdesign, tmp_path):
    """Every sum stays inside 64 bits and every shift is defined: the q31 C under
    AddressSanitizer and UndefinedBehaviorSanitizer (signed overflow traps) on 40 000 samples
    of full-scale, out-of-range and missing measurements."""
    d, _ = qdesign("strut")
    out = tmp_path / "g"
    emit.generate(d, out, "q31")
    main = tmp_path / "main.c"
    main.write_text(SANITIZE_Q31)
    exe = tmp_path / "t"
    subprocess.run(["gcc", "-std=c99", "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    "-I", str(out), str(main), str(out / "strut.c"), "-o", str(exe)], check=True)
    p = subprocess.run([str(exe)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "runtime error" not in p.stderr
    n_qsat, status = map(int, p.stdout.split())
    assert n_qsat > 0 and status & fixed.STATUS_Q_SATURATED   # the run did reach the formats' limits


MUL_16X16 = r"""
#include <stdio.h>
#define YKQ_FA 30
#define YKQ_FK 30
#define YKQ_F_U 30
#define YKQ_F_PHI 30
#define YKQ_F_F 30
#define YKQ_F_D 30
#define YKQ_F_G 30
#define YKQ_F_BETA 30
#define YKQ_MUL_16X16
#include "ykrt_q31.h"
int main(void)
{
    long a, b;
    while (scanf("%ld %ld", &a, &b) == 2) {
        printf("%lld\n", (long long)YKQ_MUL((int32_t)a, (int32_t)b));
    }
    return 0;
}
"""


def test_the_sixteen_bit_product_is_exact(tmp_path):
    """The product of Cortex-M0+ (four 16 x 16 partial products), forced on the host under
    UndefinedBehaviorSanitizer, against Python's exact products: every pair of the values at
    and next to the edges of 16 and 32 bits, and 100 000 random pairs."""
    root = Path(__file__).resolve().parent.parent
    (tmp_path / "m.c").write_text(MUL_16X16)
    exe = tmp_path / "m"
    subprocess.run(["gcc", "-std=c99", "-O2", "-fsanitize=undefined", "-fno-sanitize-recover=all",
                    "-I", str(root / "c_runtime"), str(tmp_path / "m.c"), "-o", str(exe)], check=True)
    edges = sorted({v for e in (0, 1 << 15, 1 << 16, 1 << 31) for d in (-2, -1, 0, 1, 2) for v in (e + d, -e + d)
                    if -(1 << 31) <= v < (1 << 31)})
    rng = np.random.default_rng(5)
    pairs = [(a, b) for a in edges for b in edges]
    pairs += [tuple(map(int, p)) for p in rng.integers(-(1 << 31), 1 << 31, size=(100_000, 2))]
    out = subprocess.run([str(exe)], input="\n".join(f"{a} {b}" for a, b in pairs), capture_output=True,
                         text=True, check=True)
    got = [int(v) for v in out.stdout.split()]
    assert len(got) == len(pairs)
    bad = [(a, b, g) for (a, b), g in zip(pairs, got) if g != a * b]
    assert not bad, bad[:5]


def test_a_random_plant_in_q31():
    """A plant ykgen was not tuned on (the random family's seed 6, order 20, in its badly
    scaled state space): generated, verified bit for bit and run in q31, its tone suppressed
    as the family's trials require, with no word clipped."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_random_plants.py"
    spec = importlib.util.spec_from_file_location("bench_random_plants", path)
    B = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(B)
    q = B.trial(6, "ss", "q31")
    assert q["stage"] == "ok", q
    assert q["clipped_words"] == 0
    assert q["min_tone_suppression_db"] >= B.ATTENUATION_DB and q["attenuation_db"] < -20


@pytest.mark.parametrize("name, seconds", [("fault-stuck", 4.0), ("fault-spike", 4.0), ("fault-saturation", 5.5),
                                           ("fault-jumps", 2.0)])
def test_bit_exact_fault_scenarios(strut_q31, name, seconds):
    """The fault scenarios, each to half a second after its fault (the saturation burst with
    its fault-free twin, which sets the burst's size), the C against the reference."""
    d, make = strut_q31
    sc = sim.shortened(sim.scenario(d, name), seconds)
    rep = verify.Report("q31")
    ref = fixed.regulator(d)
    ls = verify.Lockstep(make(), ref, rep, name)
    if sc.faults:
        sim.fault_run(d, sc, "q31", regulator=ref, on_sample=ls.step)
    else:
        sim.run(d, sc, "q31", regulator=ref, on_sample=ls.step)
    assert rep.ok, rep.mismatch
    assert ls.samples == int(round(seconds * d.plant.fs))


def test_gipsa_on_a_core_without_fpu(qdesign):
    """The other built-in plant in q31 on Cortex-M0+ (emulated): bit-exact."""
    from ykgen.targets import sizing
    d, _ = qdesign("gipsa")
    d.precision = "q31"
    row = sizing.size_target(d, "cortex-m0plus", seconds=0.02)
    assert row["precision"] == "q31" and row["bit_exact"], row["mismatch"]
    assert row["library_bytes"] < 1024      # no soft float: the compiler's 64-bit shifts at most


def test_one_plan_is_computed_once_by_processes_that_need_it_together(tmp_path):
    """The plan's lock: a second holder waits for the first (then loads what it stored)
    instead of running the same range runs beside it."""
    import threading
    import time
    path = tmp_path / "cache" / "plan.json"
    order = []

    def other():
        with fixed._locked(path):
            order.append("second")

    t = threading.Thread(target=other)
    with fixed._locked(path):
        t.start()
        time.sleep(0.3)
        order.append("first")
    t.join()
    assert order == ["first", "second"]
