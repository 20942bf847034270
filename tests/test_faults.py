"""Fault scenarios: each safeguard triggered in closed loop, the C and the reference bit for
bit, and the recovery after each fault measured against the fault-free twin run."""
import numpy as np
import pytest

from ykgen.design import assembly as D
from ykgen.codegen import emit, verify as V
from ykgen.analysis import simulate as S
from ykgen.codegen.reference import Regulator, STATUS_INVALID_INPUT, STATUS_SATURATED


@pytest.fixture(scope="module")
def compiled():
    d = D.load_design("strut", {"name": "flt"})
    return d, V.compiled(d)


def _lockstep(d, make_c, name):
    """The fault scenario in closed loop, the C in lockstep with the reference."""
    sc = S.scenario(d, name)
    ref = Regulator(D.coefficients(d), d.precision)
    rep = V.Report(d.precision)
    ls = V.Lockstep(make_c(), ref, rep, f"scenario {name}")
    r = S.fault_run(d, sc, regulator=ref, on_sample=ls.step, make_regulator=make_c)
    ls.finish()
    return r, ref, rep


@pytest.mark.parametrize("name", ["fault-nan", "fault-spike", "fault-stuck", "fault-saturation"])
def test_fault_scenario_bit_exact_and_safeguard_fires(compiled, name):
    d, make_c = compiled
    r, ref, rep = _lockstep(d, make_c, name)
    assert rep.ok, rep.mismatch
    assert rep.values > 1_000_000
    f = r.scenario.faults[0]
    n_fault = int(round(f.duration_s * d.plant.fs))
    if name == "fault-nan":
        assert ref.n_invalid == n_fault and ref.status & STATUS_INVALID_INPUT
    elif name == "fault-spike":
        assert ref.n_invalid == len(range(0, n_fault, f.period)) and ref.status & STATUS_INVALID_INPUT
    elif name == "fault-stuck":
        # a repeated value within range is a valid measurement: nothing rejected
        assert ref.n_invalid == 0
    else:
        # the burst needs twice the command limit: the command clips for a good part of it
        assert ref.n_saturated > n_fault // 4 and ref.status & STATUS_SATURATED
        assert np.max(np.abs(r.u)) == pytest.approx(d.saturation)
    assert np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.u))


def test_dropout_holds_command_at_zero_and_pauses_adaptation(compiled):
    """During a NaN dropout the command is 0 and theta does not move; the adaptation resumes
    by itself HOLDOFF valid samples after the dropout."""
    d, make_c = compiled
    sc = S.scenario(d, "fault-nan")
    c = make_c()
    fs = d.plant.fs
    f = sc.faults[0]
    a, b = int(round(f.start_s * fs)), int(round(f.end_s * fs))
    r = S.run(d, sc, regulator=c)
    assert np.all(r.u[a + 1:b + 1] == 0.0)   # u(k+1) is prepared after the bad y(k)
    assert np.all(r.u[a - 50:a] != 0.0) and r.u[b + 1] != 0.0
    th = r.theta                             # theta after each update
    assert np.array_equal(th[a - 1], th[b + d.holdoff - 1])       # frozen through the holdoff
    assert not np.array_equal(th[b + d.holdoff - 1], th[b + d.holdoff + 5])  # then adapting again
    assert d.holdoff == round(0.05 * fs)


def _faults(figure_source, name):
    """`ykgen simulate strut --scenario faults`'s metrics of one scenario: the run the docs
    quote (with the reference; the C is the same bits, test_fault_scenario_bit_exact...)."""
    _, doc = figure_source("faults-strut")
    return next(m for m in doc["scenarios"] if m["scenario"] == name)


@pytest.mark.parametrize("name", ["fault-nan", "fault-stuck", "fault-spike", "fault-silence", "fault-saturation"])
def test_recovery_within_one_db_of_fault_free_run_within_one_second(figure_source, name):
    rec = _faults(figure_source, name)["recovery"]
    assert len(rec) == 1
    assert rec[0]["recovery_s"] <= 1.0
    # and over the rest of the run after the recovery, the residual is the fault-free run's
    # within 1 dB
    assert 20 * np.log10(rec[0]["sigma_recovered"] / rec[0]["twin_sigma_recovered"]) <= 1.0


@pytest.mark.parametrize("name", ["fault-jumps", "plant-low", "plant-high"])
def test_recovery_after_each_change_within_one_second(figure_source, name):
    # Each change of tones against a run that had the new tones from its start; with the plant
    # shifted, against the shifted plant with those tones from the start.
    m = _faults(figure_source, name)
    segs = m["segments"][1:]
    assert len(segs) >= 2
    for seg in segs:
        assert seg["recovery_s"] <= 1.0
    # the shifted plants stay stable and the regulator still works on them
    assert max(s["attenuation_db"] for s in m["segments"]) <= -20.0


def test_recovery_metric_can_fail(compiled):
    """The same metric on a regulator that is switched off after the fault never recovers."""
    d, make_c = compiled
    sc = S.scenario(d, "fault-nan")

    class Broken:
        def __init__(self):
            self.c, self.k = make_c(), 0

        def output(self):
            return self.c.output() if self.k < int(4.0 * d.plant.fs) else np.float32(0.0)

        def update(self, y):
            self.k += 1
            self.c.update(y)

        @property
        def theta(self):
            return self.c.theta

    r = S.fault_run(d, sc, regulator=Broken(), make_regulator=make_c)
    assert r.metrics["recovery"][0]["recovery_s"] > 2.0


def test_fault_scenarios_listed_and_expandable():
    d = D.load_design("strut")
    names = S.expand_names(d, ["case1", "faults"])
    assert names[0] == "case1" and set(S.FAULTS) <= set(names)
    for n in S.FAULTS:
        sc = S.scenario(d, n)
        assert sc.duration_s > 0
    assert S.scenario(d, "plant-low").plant_frequency_scale == 0.9
    assert S.scenario(d, "plant-high").plant_frequency_scale == 1.1


def _arr(name, a):
    return f"static const double {name}[{a.size}] = {{ {', '.join(repr(float(v)) for v in np.ravel(a))} }};\n"


def _converged_at(e, ref_sigma, fs):
    """Seconds until the centred 50 ms RMS falls to and stays below 2 x ref_sigma."""
    win = int(round(0.05 * fs))
    rms = np.sqrt(np.convolve(e ** 2, np.ones(win) / win, mode="same"))[: len(e) - win // 2]
    above = np.nonzero(rms > 2.0 * ref_sigma)[0]
    return 0.0 if len(above) == 0 else (above[-1] + 1) / fs


def test_hour_of_silence_then_a_tone_converges_as_fast_as_a_fresh_start(tmp_path):
    """3600 s of sensor noise only (lambda < 1: P must stay bounded), then a tone: the
    regulator converges as fast as a freshly initialized one on the same tone."""
    import subprocess
    from pathlib import Path
    d = D.load_design("strut", {"name": "sil"})
    out = tmp_path / "g"
    emit.generate(d, out)
    G, sim = d.G, d.config["simulation"]
    lsb = 2.0 * sim["adc_full_scale"] / 2 ** sim["adc_bits"]
    (out / "plant.h").write_text(
        f"#define PLANT_N {G.n}\n#define PLANT_TONE_HZ 70.0\n#define PLANT_TONE_AMP 0.08\n"
        f"#define PLANT_TONE_S 2.0\n#define PLANT_NOISE {sim['noise_std']!r}\n#define PLANT_LSB {lsb!r}\n"
        f"#define PLANT_FS {float(sim['adc_full_scale'])!r}\n"
        + _arr("plant_A", G.A) + _arr("plant_B", G.B) + _arr("plant_C", G.C))
    exe = tmp_path / "silence"
    here = Path(__file__).resolve().parent
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-I", str(out), str(here / "c" / "silence.c"),
                    str(out / "sil.c"), "-o", str(exe), "-lm"], check=True)
    p = subprocess.run([str(exe), "3600", str(tmp_path / "e.bin")], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    print(p.stdout)
    fig = dict(zip(p.stdout.split()[0::2], p.stdout.split()[1::2]))
    assert int(fig["silence_samples"]) == 3600 * int(d.plant.fs)
    assert float(fig["max_D"]) <= d.d_max               # P bounded through the silence
    e = np.fromfile(tmp_path / "e.bin", np.float64).reshape(2, -1)
    fs = d.plant.fs
    ref_sigma = float(np.std(e[0][-int(0.5 * fs):]))
    t_fresh, t_after = _converged_at(e[0], ref_sigma, fs), _converged_at(e[1], ref_sigma, fs)
    print(f"converged: fresh {t_fresh:.3f} s, after an hour of silence {t_after:.3f} s")
    assert 0.0 < t_fresh < 1.0
    assert t_after <= t_fresh + 0.05
    # and it gets as good: the last half second as quiet as the fresh run's, within 1 dB
    assert 20 * np.log10(np.std(e[1][-int(0.5 * fs):]) / ref_sigma) <= 1.0
