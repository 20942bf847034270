"""ykgen identify and ykgen experiment: a known model recovered from simulated records (to
rounding without noise, within a stated bound with it), records as they come off a bench
(quantized, offset, drifting, coloured noise, a few clipped samples), the statistical tests
themselves, the design file written, and every bad record refused with its reason."""
import re
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal

from ykgen.design import assembly as D
from ykgen.analysis import simulate as S
from ykgen.cli import main
from ykgen.identification import experiment as X, identify as I, output, records, validate
from ykgen.design.plant import random_stable

FS = 2000.0
F = np.linspace(5.0, 900.0, 400)


def _gain_error(model, G, f=F):
    return np.max(np.abs(model.freqresp(f) - G.freqresp(f))) / np.max(np.abs(G.freqresp(f)))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_noise_free_record_gives_the_model_to_rounding(seed):
    G = random_stable(6, seed)
    u = X.prbs(FS, 2.048, register=10).u
    y = S.filter_ss(G, u)
    r = I.identify(records.Record(u, y, FS, "sim", "u", "y"), max_order=12)
    assert r.model.order == 6              # the true order, chosen by the criterion
    assert _gain_error(r.model, G) < 1e-11  # rounding, not estimation
    assert r.fit_percent > 99.999999


@pytest.mark.parametrize("seed", [0, 3])
def test_refinement_moves_poles_started_off_to_the_true_ones(seed):
    """The prediction-error refinement alone, from poles 2 % off in radius and angle (as far as
    N4SID's are on a slow mode): a noise-free record, so the true poles are the one minimum."""
    from ykgen.identification import estimate
    G = random_stable(8, seed)
    u = X.chirp(FS, 4.0, f0=1.0, periods=2).u
    y = S.filter_ss(G, u)
    lam = np.linalg.eigvals(G.A)
    off = (1.0 - (1.0 - np.abs(lam)) * 1.02) * np.exp(1j * np.angle(lam) * 0.98)
    A0 = np.zeros((8, 8))
    pairs = off[off.imag > 0]
    for i, z in enumerate(pairs):
        A0[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[z.real, z.imag], [-z.imag, z.real]]
    for j, z in enumerate(off[np.abs(off.imag) == 0].real):
        A0[2 * pairs.size + j, 2 * pairs.size + j] = z
    start = estimate.Model(A0, np.ones(8), np.ones(8), 0.0, 1 / FS, 8, 0, np.zeros(1), {}, "given")
    m, c0, c1 = estimate.refine(start, u, y)
    assert m.refined and c1 < 1e-12 * c0
    got = np.sort_complex(np.linalg.eigvals(m.A))
    want = np.sort_complex(lam)
    assert np.max(np.abs(got - want)) < 1e-7, np.abs(got - want)
    assert _gain_error(m, G) < 1e-5


def _noisy(G, seed, seconds=4.096, snr_db=40.0, coloured=False):
    rng = np.random.default_rng(seed)
    u = X.prbs(FS, seconds, register=11).u
    y0 = S.filter_ss(G, u)
    v = rng.standard_normal(y0.size)
    if coloured:
        v = scipy.signal.lfilter([1.0], [1.0, -0.8], v)
    v *= np.std(y0) * 10 ** (-snr_db / 20) / np.std(v)
    return u, y0 + v


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_noisy_record_within_the_stated_bound(seed):
    """40 dB SNR: where the H1 estimate is coherent (>= 0.9), the model's gain within 1 dB of
    the true plant's; the held-out fit at least 90 %."""
    G = random_stable(6, seed)
    u, y = _noisy(G, seed)
    r = I.identify(records.Record(u, y, FS, "sim", "u", "y"), max_order=16)
    good = r.frequency["good"]
    f = r.frequency["f_hz"][good]
    err_db = np.abs(20 * np.log10(np.abs(r.model.freqresp(f)) / np.abs(G.freqresp(f))))
    assert good.sum() > 50 and err_db.max() < 1.0, err_db.max()
    assert r.fit_percent >= 90.0


def test_a_bench_record_quantized_offset_drifting_coloured_and_clipped(tmp_path):
    """What a real record brings: a 12-bit ADC, a DC offset and a drift on the output, an
    offset on the input, coloured noise, five clipped samples. Identification removes the
    offsets and drifts (and says so) and still fits."""
    G = random_stable(6, 8)
    u, y = _noisy(G, 8, coloured=True)
    n = y.size
    y = y + 0.3 * np.std(y) + 0.2 * np.std(y) * np.arange(n) / n
    top = np.sort(y)[-6]
    y = np.minimum(y, top)                          # the largest samples at the rail
    lsb = 2 * np.max(np.abs(y)) / 2 ** 12
    y = np.round(y / lsb) * lsb
    u = u + 0.05
    np.savez(tmp_path / "rec.npz", u=u, y=y, fs=FS)
    rec = records.load(tmp_path / "rec.npz")
    assert any("removed from y: offset" in n for n in rec.notes)
    assert any("extremes" in n for n in rec.notes)
    r = I.identify(rec, max_order=16)
    good = r.frequency["good"]
    f = r.frequency["f_hz"][good]
    err_db = np.abs(20 * np.log10(np.abs(r.model.freqresp(f)) / np.abs(G.freqresp(f))))
    assert err_db.max() < 1.5 and r.fit_percent >= 90.0


def test_residual_tests_accept_white_and_reject_what_is_not():
    rng = np.random.default_rng(3)
    N = 4000
    chirp = X.chirp(FS, N / FS, 1.0, 900.0, periods=1).u
    white = rng.standard_normal(N)
    t = validate.residual_tests(white, chirp)
    assert t["white"] and t["independent"]          # a coloured input is accounted for
    coloured = scipy.signal.lfilter([1.0], [1.0, -0.5], rng.standard_normal(N))
    assert not validate.residual_tests(coloured, rng.standard_normal(N))["white"]
    u = rng.standard_normal(N)
    leak = rng.standard_normal(N) + 0.2 * np.concatenate([[0.0, 0.0], u[:-2]])   # the input, two samples late
    t = validate.residual_tests(leak, u)
    assert t["white"] and not t["independent"]
    assert t["band"] == pytest.approx(2.5758 / np.sqrt(N), rel=1e-4)


def test_prbs_is_a_maximum_length_sequence():
    """One period of a 7-bit register: 127 samples, 64 ones and 63 zeros, and a two-valued
    periodic autocorrelation (1 at lag 0, -1/127 elsewhere)."""
    s = X.prbs(FS, 127 / FS, register=7, amplitude=1.0).u
    assert s.size == 127 and np.sum(s > 0) == 64
    r = np.array([s @ np.roll(s, k) for k in range(127)]) / 127
    assert r[0] == 1.0 and np.allclose(r[1:], -1 / 127)
    held = X.prbs(FS, 254 / FS, register=7, divider=2).u
    assert np.array_equal(held[0::2], s) and np.array_equal(held[1::2], s)


def test_chirp_sweeps_its_band_twice():
    c = X.chirp(FS, 10.0, 1.0, 1000.0, periods=2).u
    half = c.size // 2
    assert np.array_equal(c[:half], c[half:])
    # the instantaneous frequency from the analytic signal at the start and the end of a sweep
    ph = np.unwrap(np.angle(scipy.signal.hilbert(c[:half])))
    f = np.diff(ph) * FS / (2 * np.pi)
    assert abs(np.median(f[200:400]) - 1.0 * (1000.0 ** (300 / half))) < 0.5
    assert f[-300:-200].mean() > 800


# -- the command line -----------------------------------------------------------------------

def _record(tmp_path, name="rec.npz", **kw):
    G = random_stable(6, 11)
    u, y = _noisy(G, 11)
    arrays = {"u": u, "y": y, "fs": FS}
    arrays.update(kw)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(tmp_path / name, **arrays)
    return tmp_path / name


def test_identify_writes_a_design_file_and_its_page(tmp_path, capsys):
    rec = _record(tmp_path)
    out = tmp_path / "mine.toml"
    assert main(["identify", str(rec), "-o", str(out), "--max-order", "12", "--report", str(tmp_path / "page")]) == 0
    text = out.read_text()
    assert text.startswith(output.MARKER) and 'name = "mine"' in text
    assert "held-out" in text and "N4SID" in text
    d = D.load_design(str(out))
    assert d.plant.fs == FS and d.G.n >= 6
    assert (tmp_path / "page" / "identify.html").exists()
    assert (tmp_path / "page" / "secondary_frequency.png").exists()
    printed = capsys.readouterr().out
    assert "chosen by Akaike's criterion" in printed and "fit (normalized RMS" in printed
    # the validation's gain error as a commented [uncertainty] section: uncommented, the
    # range is the stated error in dB, and the design checks it
    import json
    err = [p for p in json.loads((tmp_path / "page" / "identify.json").read_text())["paths"]
           if p["path"] == "secondary"][0]["frequency"]["max_gain_error_db"]
    lo, hi = map(float, re.search(r"^# gain_scale = \[(\S+), (\S+)\]$", text, re.M).groups())
    assert 20 * np.log10(hi) == pytest.approx(err, abs=0.01) and 20 * np.log10(lo) == pytest.approx(-err, abs=0.01)
    live = tmp_path / "live.toml"
    live.write_text(text.replace("# [uncertainty]\n# gain_scale", "[uncertainty]\ngain_scale"))
    assert D.load_design(str(live)).config["uncertainty"]["gain_scale"] == [lo, hi]
    # its own earlier output is replaced; a file it did not write is refused and kept
    assert main(["identify", str(rec), "-o", str(out), "--order", "6"]) == 0
    assert "order 6 (given)" in out.read_text()
    theirs = tmp_path / "theirs.toml"
    theirs.write_text("name = 'x'\n")
    assert main(["identify", str(rec), "-o", str(theirs)]) == 2
    assert theirs.read_text() == "name = 'x'\n"


def test_identify_like_a_design_keeps_its_settings(tmp_path):
    G = D.load_design("strut").G
    u = X.prbs(G.dt ** -1, 4.096, register=11).u
    y = S.filter_ss(G, u) + 1e-4 * np.random.default_rng(0).standard_normal(u.size)
    np.savez(tmp_path / "s.npz", u=u, y=y, fs=1 / G.dt)
    out = tmp_path / "ident.toml"
    assert main(["identify", str(tmp_path / "s.npz"), "-o", str(out), "--like", "strut", "--max-order", "16"]) == 0
    d = D.load_design(str(out))
    s = D.load_design("strut")
    assert d.name == "ident" and d.basis.n_q == s.basis.n_q and d.tones_hz == s.tones_hz
    assert 'example = "strut"' not in out.read_text()


def test_the_command_line_in_a_real_process(tmp_path):
    """The console command as a user runs it: the bad record's one line, no traceback."""
    p, _ = _bad(tmp_path, "constant")
    r = subprocess.run([sys.executable, "-m", "ykgen.cli", "identify", str(p), "-o", str(tmp_path / "o.toml")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [f"ykgen: error: '{p}': the input 'u' is constant: nothing is excited"]


def _bad(tmp_path, case):
    n = 4096
    rng = np.random.default_rng(1)
    u, y = rng.standard_normal(n), rng.standard_normal(n)
    p = tmp_path / "bad.npz"
    extra = []
    if case == "nan":
        y[100] = np.nan
        np.savez(p, u=u, y=y, fs=FS)
    elif case == "inf":
        u[7] = np.inf
        np.savez(p, u=u, y=y, fs=FS)
    elif case == "lengths":
        np.savez(p, u=u, y=y[:-3], fs=FS)
    elif case == "constant":
        np.savez(p, u=np.ones(n), y=y, fs=FS)
    elif case == "few":
        np.savez(p, u=u[:300], y=y[:300], fs=FS)
        extra = ["--order", "30"]
    elif case == "rates":
        np.savez(p, u=u, y=y, fs=FS, dt=1 / 1000.0)
    elif case == "rate_flag":
        np.savez(p, u=u, y=y, fs=FS)
        extra = ["--fs", "1000"]
    elif case == "no_rate":
        np.savez(p, u=u, y=y)
    elif case == "names":
        np.savez(p, u=u, y=y, fs=FS)
        extra = ["--input", "v"]
    elif case == "saturated":
        # a response twice the ADC's range: flat runs at both rails
        np.savez(p, u=u, y=np.clip(2.0 * np.sin(2 * np.pi * 5.0 * np.arange(n) / FS), -1.0, 1.0), fs=FS)
    elif case == "format":
        p = tmp_path / "bad.xlsx"
        p.write_text("x")
    elif case == "csv_text":
        p = tmp_path / "bad.csv"
        p.write_text("u,y\n1,2\n3,oops\n")
        extra = ["--fs", "2000"]
    return p, extra


@pytest.mark.parametrize("case,phrase", [
    ("nan", "NaN or infinite samples"), ("inf", "NaN or infinite samples"), ("lengths", "same length"),
    ("constant", "is constant: nothing is excited"), ("few", "too few samples for order 30"),
    ("rates", "sample rates disagree"), ("rate_flag", "sample rates disagree"), ("no_rate", "no sample rate"),
    ("names", "no variable 'v'"), ("saturated", "looks clipped"), ("format", "a record is .npz, .mat or .csv"),
    ("csv_text", "'oops' is not a number"),
])
def test_bad_records_exit_2_with_the_reason_and_write_nothing(tmp_path, case, phrase, capsys):
    p, extra = _bad(tmp_path, case)
    out = tmp_path / "out.toml"
    before = sorted(q.name for q in tmp_path.iterdir())
    # in process: an exception other than ykgen's own one-line error would fail the test
    assert main(["identify", str(p), "-o", str(out), "--report", str(tmp_path / "page"), *extra]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and phrase in lines[0], lines
    assert sorted(q.name for q in tmp_path.iterdir()) == before


def test_csv_and_mat_records_with_named_columns(tmp_path):
    import scipy.io
    G = random_stable(6, 11)
    u, y = _noisy(G, 11)
    t = np.arange(u.size) / FS
    with open(tmp_path / "r.csv", "w") as f:
        f.write("time,cmd,force\n")
        for a, b, c in zip(t, u, y):
            f.write(f"{float(a)!r},{float(b)!r},{float(c)!r}\n")
    rc = records.load(tmp_path / "r.csv", "cmd", "force")
    assert rc.fs == pytest.approx(FS) and rc.n == u.size
    scipy.io.savemat(tmp_path / "r.mat", {"cmd": u.reshape(-1, 1), "force": y.reshape(-1, 1), "Ts": 1 / FS})
    rm = records.load(tmp_path / "r.mat", "cmd", "force")
    assert rm.fs == pytest.approx(FS)
    np.testing.assert_allclose(rm.u, rc.u, atol=1e-12)
    np.testing.assert_allclose(rm.y, rc.y, atol=1e-12)


def test_experiment_writes_a_record_identify_reads(tmp_path):
    out = tmp_path / "chirp.npz"
    assert main(["experiment", "strut", "-o", str(out), "--seconds", "2"]) == 0
    rec = records.load(out)
    assert rec.fs == 2000.0 and rec.n == 4000
    assert main(["experiment", "strut", "-o", str(out), "--signal", "prbs", "--seconds", "1"]) == 0   # its own
    mine = tmp_path / "mine.npz"
    np.savez(mine, a=np.zeros(3))
    assert main(["experiment", "strut", "-o", str(mine)]) == 2
    assert list(np.load(mine).files) == ["a"]


def test_strut_from_its_chirp_experiment_designs_within_3_db(figure_source):
    """The whole chain without a bench (benchmarks/bench_identify.py, the run docs/identify.md
    quotes): the paper's chirp on the built-in strut (both paths, its sensor noise and
    converters), identify, design with the example's settings, run on the true strut. Every
    segment of case one and case two within 3 dB of the design from the true model, the
    secondary path's validation passed."""
    _, doc = figure_source("identify-strut")
    d = doc["strut"]
    assert set(d["identified"]) == {"case1", "case2"} and len(d["identified"]["case2"]) == 3
    for sc, got in d["identified"].items():
        for a, b in zip(got, d["true_model"][sc]):
            assert a < b + 3.0 and a < -20.0, (sc, got, d["true_model"][sc])
    for path in ("secondary", "primary"):
        p = d["paths"][path]
        assert p["fit_percent"] >= 90.0 and p["white"] and p["independent"], (path, p)
    # what the page says the refinement is for: N4SID's own slow poles leave coloured residuals
    assert not d["unrefined"]["primary"]["white"]


def _compile_excitation(directory, name):
    import importlib.util
    import cffi
    ffi = cffi.FFI()
    ffi.cdef(f"typedef struct {{ uint32_t k; }} {name}_excite_t; void {name}_excite_init({name}_excite_t *s); "
             f"float {name}_excite_next({name}_excite_t *s);")
    mod = f"_ykx_{name}_{abs(hash(str(directory))) % 10 ** 8}"
    ffi.set_source(mod, f'#include "{name}_excite.h"', sources=[str(directory / f"{name}_excite.c")],
                   include_dirs=[str(directory)], extra_compile_args=["-std=c99", "-O2", "-Wall", "-Werror",
                                                                     "-Wconversion", "-ffp-contract=off"])
    so = ffi.compile(tmpdir=str(directory / "build"))
    spec = importlib.util.spec_from_file_location(mod, so)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m.ffi, m.lib


@pytest.mark.parametrize("signal", [["--signal", "prbs", "--register", "9", "--divider", "3"],
                                    ["--signal", "chirp", "--periods", "2"],
                                    ["--signal", "noise", "--band", "5", "400"]])
def test_the_emitted_excitation_plays_the_records_input_bit_for_bit(tmp_path, signal):
    rec, cdir = tmp_path / "r.npz", tmp_path / "exc"
    assert main(["experiment", "strut", "-o", str(rec), "--seconds", "3", "--emit-c", str(cdir), *signal]) == 0
    u = np.load(rec)["u"]
    ffi, lib = _compile_excitation(cdir, "strut")
    s = ffi.new("strut_excite_t *")
    lib.strut_excite_init(s)
    played = np.array([lib.strut_excite_next(s) for _ in range(u.size)], np.float32)
    assert np.array_equal(played.view(np.uint32), u.astype(np.float32).view(np.uint32))
    assert np.array_equal(u.astype(np.float32).astype(np.float64), u)   # the record holds float32 values
    period = int(re.search(r"STRUT_EXCITE_PERIOD (\d+)u", (cdir / "strut_excite.h").read_text()).group(1))
    if signal[1] == "noise":
        assert period == u.size                  # one period: the whole record
    else:
        expect = (2 ** 9 - 1) * 3 if signal[1] == "prbs" else u.size // 2
        assert period == expect and np.array_equal(played[:period], played[period:2 * period])


def test_an_excitation_too_long_for_a_table_is_refused(tmp_path, capsys):
    rec, cdir = tmp_path / "r.npz", tmp_path / "exc"
    assert main(["experiment", "strut", "-o", str(rec), "--signal", "noise", "--seconds", "40",
                 "--emit-c", str(cdir)]) == 2
    assert "more than the 65536 a table" in capsys.readouterr().err
    assert not rec.exists() and not cdir.exists()


@pytest.mark.parametrize("args,phrase", [
    (["--seconds", "-1"], "--seconds must be positive"),
    (["--seconds", "0.001"], "too short for a record"),
    (["--signal", "prbs", "--register", "30"], "--register must be an integer from 2 to 20"),
    (["--signal", "prbs", "--divider", "0"], "--divider must be a positive integer"),
    (["--signal", "noise", "--band", "500", "100"], "--band needs 0 < low < high"),
    (["--f0", "900", "--f1", "100"], "the chirp needs 0 < f0 < f1"),
    (["--amplitude", "nan"], "--amplitude must be positive and finite"),
    (["--periods", "0"], "--periods must be a positive integer"),
])
def test_bad_experiment_options_exit_2_and_write_nothing(tmp_path, capsys, args, phrase):
    out = tmp_path / "r.npz"
    assert main(["experiment", "strut", "-o", str(out), "--emit-c", str(tmp_path / "c"), *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and phrase in lines[0], lines
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args,phrase", [
    (["--order", "0"], "--order must be at least 1"), (["--max-order", "0"], "--max-order must be at least 1"),
    (["--holdout", "1.5"], "--holdout must be between 0 and 1"), (["--name", "9x"], "--name"),
    (["--like", "nosuchdesign.toml"], "--like: cannot read"), (["--reduce", "50", "--order", "6"], "--reduce 50 is not below"),
])
def test_bad_identify_options_exit_2_and_write_nothing(tmp_path, capsys, args, phrase):
    rec = _record(tmp_path)
    out = tmp_path / "o.toml"
    assert main(["identify", str(rec), "-o", str(out), *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and phrase in lines[0], lines
    assert not out.exists()


def test_reduce_keeps_its_error_bound():
    """Discrete balanced truncation: |G - G_r| over the unit circle within 2 x the discarded
    Hankel singular values (a bound of the method, computed independently of the result)."""
    G = random_stable(10, 21)
    u, y = _noisy(G, 21, snr_db=60.0)
    r = I.identify(records.Record(u, y, FS, "sim", "u", "y"), order=10, reduce_to=6)
    assert r.model.order == 6 and r.reduction["from"] == 10
    full = I.identify(records.Record(u, y, FS, "sim", "u", "y"), order=10).model
    f = np.linspace(0.0, 999.0, 4000)
    err = np.max(np.abs(full.freqresp(f) - r.model.freqresp(f)))
    assert err <= r.reduction["bound"] * (1 + 1e-6) and r.reduction["bound"] > 0


def test_independence_test_holds_its_level_with_coloured_residuals():
    """Coloured residuals independent of a coloured input: the 99 % test rejects about 1 % of
    the time, not a quarter (it whitens both first)."""
    rng = np.random.default_rng(5)
    rejected = 0
    for _ in range(100):
        e = scipy.signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(2000))
        u = scipy.signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(2000))
        rejected += not validate.residual_tests(e, u)["independent"]
    assert rejected <= 6


def test_clean_quantized_output_is_not_clipping(tmp_path):
    """A PRBS into a first-order plant through a 12-bit ADC at 30 % of its range reaches its
    extremes often but is not clipped; a sine twice the range is."""
    u = X.prbs(FS, 4.096, register=11).u
    y = scipy.signal.lfilter([0.0, 0.2], [1.0, -0.8], u)
    lsb = 2 * 10.0 / 2 ** 12
    np.savez(tmp_path / "q.npz", u=u, y=np.round(0.3 * 10.0 * y / np.max(np.abs(y)) / lsb) * lsb, fs=FS)
    records.load(tmp_path / "q.npz")


@pytest.mark.parametrize("case,phrase", [
    ("halfconst", "constant over the validation part"), ("corrupt", "cannot read"), ("npy", "cannot read"),
    ("time_len", "the time variable 't' has 5 samples"), ("fs_text", "must be one positive real number"),
    ("short_holdout", "the held-out part has"), ("collide", "must be different places"),
])
def test_more_bad_records(tmp_path, capsys, case, phrase):
    rng = np.random.default_rng(2)
    n = 4096
    u, y = rng.standard_normal(n), rng.standard_normal(n)
    p, extra = tmp_path / "r.npz", []
    if case == "halfconst":
        u[n // 2:] = 0.0
        np.savez(p, u=u, y=y, fs=FS)
    elif case == "corrupt":
        p.write_bytes(b"PK\x03\x04 not a zip")
    elif case == "npy":
        np.save(tmp_path / "a.npy", u)
        (tmp_path / "a.npy").rename(p)
    elif case == "time_len":
        np.savez(p, u=u, y=y, t=np.arange(5) / FS)
    elif case == "fs_text":
        np.savez(p, u=u, y=y, fs=np.array("2 kHz"))
    elif case == "short_holdout":
        np.savez(p, u=u, y=y, fs=FS)
        extra = ["--holdout", "0.005"]
    elif case == "collide":
        np.savez(p, u=u, y=y, fs=FS)
        extra = ["--report", str(tmp_path / "o.toml")]
    before = sorted(q.name for q in tmp_path.iterdir())
    assert main(["identify", str(p), "-o", str(tmp_path / "o.toml"), *extra]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and phrase in lines[0], lines
    assert sorted(q.name for q in tmp_path.iterdir()) == before


def test_like_keeps_the_plant_units(tmp_path):
    like = tmp_path / "mine.toml"
    like.write_text('name = "mine"\n[plant]\nexample = "strut"\ninput_unit = "N"\noutput_unit = "um"\n'
                    "[youla]\ntones_hz = [35.0, 70.0]\n")
    rec = _record(tmp_path)
    out = tmp_path / "ident.toml"
    assert main(["identify", str(rec), "-o", str(out), "--like", str(like), "--max-order", "12"]) == 0
    d = D.load_design(str(out))
    from ykgen.codegen.emit import units
    assert units(d) == {"u": "N", "y": "um"} and d.tones_hz == [35.0, 70.0]


def test_feedthrough_is_estimated_only_when_asked(tmp_path):
    """A plant with a direct feedthrough D = 0.5: --feedthrough finds it and the design file
    adds the computational delay the design then needs; by default D stays 0."""
    G = random_stable(4, 31)
    u = X.prbs(FS, 4.096, register=11).u
    y = S.filter_ss(G, u) + 0.5 * u + 1e-4 * np.random.default_rng(1).standard_normal(u.size)
    np.savez(tmp_path / "d.npz", u=u, y=y, fs=FS)
    r = I.identify(records.load(tmp_path / "d.npz"), max_order=8, feedthrough=True)
    assert abs(r.model.D - 0.5) < 1e-3
    assert I.identify(records.load(tmp_path / "d.npz"), order=4).model.D == 0.0
    out = tmp_path / "ft.toml"
    assert main(["identify", str(tmp_path / "d.npz"), "-o", str(out), "--feedthrough", "--max-order", "8"]) == 0
    assert "computational_delay = true" in out.read_text()
    assert D.load_design(str(out)).G.n >= 5          # the model and its added sample of delay
