"""Simulation metrics: definitions checked on signals with known answers, and the scenarios."""
import copy

import numpy as np
import pytest

from ykgen.design import assembly as D
from ykgen.analysis import simulate as S


def _fake_run(e_on, e_off, tones, fs=2000.0, seg=6.0):
    sc = S.Scenario("t", [tones], seg, 0.1, settle_s=2.0)
    return S.Run(np.arange(len(e_on)) / fs, e_on, e_off, np.zeros_like(e_on), np.zeros((len(e_on), 1)), sc, fs)


def test_metrics_on_known_signals():
    fs, n = 2000.0, 12000
    k = np.arange(n)
    rng = np.random.default_rng(0)
    noise = 0.001 * rng.standard_normal(n)
    tone = 0.1 * np.sin(2 * np.pi * 50.0 * k / fs)
    off = tone + noise
    on = 0.001 * tone + 2.0 * noise    # tone down 60 dB, noise up 6.02 dB
    m = S.metrics(_fake_run(on, off, [50.0]))["segments"][0]
    assert abs(m["max_amplification_db"] - 20 * np.log10(2.0)) < 0.75  # Welch estimate spread
    assert 50.0 < m["tone_suppression_db"]["50"] < 62.0  # 60 dB, bounded below by the noise floor
    s_on = np.std(on[4000:]); s_off = np.std(off[4000:])
    assert abs(m["attenuation_db"] - 20 * np.log10(s_on / s_off)) < 1e-9


def test_close_tones_are_each_measured_at_their_own_frequency():
    # 60 and 65 Hz over a 4 s window at 800 Hz (the GIPSA rate): a ~1 Hz PSD reads both tones
    # in one bin region; the joint fit must tell them apart, each to well under 1 dB.
    fs, n = 800.0, 4800
    k = np.arange(n) / fs
    rng = np.random.default_rng(3)
    noise = 0.001 * rng.standard_normal(n)
    off = 0.1 * np.sin(2 * np.pi * 60 * k + 0.3) + 0.1 * np.sin(2 * np.pi * 65 * k + 1.1) + noise
    on = 0.01 * np.sin(2 * np.pi * 60 * k + 2.0) + 0.0001 * np.sin(2 * np.pi * 65 * k) + noise
    a = S.tone_amplitudes(off[1600:], fs, [60.0, 65.0])
    assert np.all(np.abs(a - 0.1) < 0.001)
    m = S.metrics(_fake_run(on, off, [60.0, 65.0], fs=fs))["segments"][0]
    assert abs(m["tone_suppression_db"]["60"] - 20.0) < 0.3
    assert 55.0 < m["tone_suppression_db"]["65"] < 61.0  # 60 dB, the noise floor lies beyond 60
    assert m["min_tone_suppression_db"] == m["tone_suppression_db"]["60"]


def test_response_time_definition():
    fs, n = 2000.0, 12000
    k = np.arange(n)
    rng = np.random.default_rng(1)
    noise = 0.001 * rng.standard_normal(n)
    env = np.where(k < 400, 1.0, 0.0)   # the residual's tone vanishes at 0.2 s
    on = 0.1 * env * np.sin(2 * np.pi * 50 * k / fs) + noise
    m = S.metrics(_fake_run(on, noise + 0.1, [50.0]))["segments"][0]
    # centred 50 ms RMS window: the RMS stays above 2 sigma until about 0.2 s + a bit of the window
    assert 0.18 <= m["response_time_s"] <= 0.23


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_float32_and_float64_agree_within_1_db_and_meet_the_acceptance_figures(strut, name, figure_source):
    """The acceptance on the default strut design (noise std 0.002 = 2.5 % of the
    disturbance's sigma): case one <= -25 dB, each case-two segment <= -22 dB, every tone
    down by >= 40 dB, nothing amplified by more than 6 dB, <= 0.15 s after each change.
    float32 is `ykgen simulate strut`'s run, the one the docs quote."""
    sc = S.scenario(strut, name)
    assert sc.noise_std >= 0.02 * 0.08
    _, doc = figure_source("sim-strut")
    assert strut.precision == doc["precision"] == "float32"
    m32 = next(m for m in doc["scenarios"] if m["scenario"] == name)
    m64 = S.run(strut, sc, "float64").metrics
    for m in (m32, m64):
        for i, seg in enumerate(m["segments"]):
            assert seg["attenuation_db"] <= (-25.0 if name == "case1" else -22.0), seg
            assert seg["min_tone_suppression_db"] >= 40.0, seg
            assert seg["max_amplification_db"] <= 6.0, seg
            if i > 0:
                assert seg["response_time_s"] <= 0.15, seg
    for a, b in zip(m32["segments"], m64["segments"]):
        for key in ("attenuation_db", "max_amplification_db"):
            assert abs(a[key] - b[key]) <= 1.0, (key, a[key], b[key])
        # a tone suppressed beyond 60 dB reads at the fit's noise floor (tens of microvolts
        # here), where a dB is not a difference between the precisions
        for t in a["tone_suppression_db"]:
            x, y = a["tone_suppression_db"][t], b["tone_suppression_db"][t]
            assert abs(x - y) <= 1.0 or min(x, y) > 60.0, (t, x, y)


def test_scenarios_are_the_papers(strut):
    assert S.scenario(strut, "case1").segments == [[35.0, 70.0, 105.0]]
    c2 = S.scenario(strut, "case2")
    assert c2.segments == [[60.0, 65.0], [40.0, 55.0], [55.0, 60.0]] and c2.segment_s == 5.0


def test_true_plant_may_differ(strut):
    d = D.load_design("strut", {"simulation.plant_frequency_scale": 1.05})
    sc = S.scenario(d, "case2")
    sc.segment_s = 3.0
    m = S.run(d, sc).metrics
    assert all(s["attenuation_db"] < -15 for s in m["segments"])


def test_filter_ss_equals_state_space_simulation():
    from ykgen.design import plant
    for p in (plant.strut(), plant.gipsa()):
        u = np.random.default_rng(0).standard_normal(3000)
        P = p.primary
        x = np.zeros(P.n)
        y = np.empty(len(u))
        for k in range(len(u)):
            y[k] = P.C @ x
            x = P.A @ x + P.B * u[k]
        np.testing.assert_allclose(S.filter_ss(P, u), y, rtol=1e-7, atol=1e-9 * np.max(np.abs(y)))


def test_run_many_gives_each_run_the_bits_of_its_own_run(strut):
    """Several scenarios stepped together (one BatchRegulator) against each run alone: every
    residual, command and theta the same bits, so the same metrics. Different seeds, a
    shifted plant, a sensor fault and an ADC make the runs differ from one another."""
    base = S.shortened(S.scenario(strut, "case1"), 1.0)
    scs = [copy.copy(base) for _ in range(4)]
    scs[1].seed = 7
    scs[2].plant_frequency_scale = 1.05
    scs[3].faults = [S.Fault("nan", 0.3, 0.05)]
    scs[3].adc_bits = 12
    alone = [S.run(strut, sc) for sc in scs]
    together = S.run_many(strut, scs)
    for a, b in zip(alone, together):
        for f in ("e", "e_off", "u", "theta"):
            assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
        assert a.metrics == b.metrics
    assert not np.array_equal(alone[0].e, alone[1].e) and not np.array_equal(alone[0].e, alone[2].e)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_engine_c_gives_the_references_metrics(tmp_path, precision):
    """`ykgen simulate --engine c` runs the compiled C: every metric it prints and writes must
    be the reference's, to the bit (the figures of the docs come from that engine), on a short
    scenario with a fault and a change of tones."""
    import json
    from ykgen.cli import main
    design = tmp_path / "s.toml"
    design.write_text(D.example_text("strut") + "\n[scenarios.q]\nsegments = [[35.0], [70.0, 105.0]]\n"
                      "duration_s = 1.2\nfaults = [{kind = \"spike\", start_s = 0.3, duration_s = 0.05, period = 7}]\n")
    docs = []
    for engine in ("reference", "c"):
        out = tmp_path / f"{engine}.json"
        assert main(["simulate", str(design), "--scenario", "q", "--precision", precision, "--engine", engine,
                     "--json", str(out)]) == 0
        docs.append(json.loads(out.read_text()))
    assert docs[0]["scenarios"][0]["recovery"], "the fault must be in the run"
    assert docs[0] == docs[1]


def test_the_true_secondary_paths_mismatches_are_what_they_say(strut):
    """Each mismatch of the true secondary path against its own definition: the gain scaled,
    the response delayed by whole samples (times z^-d exactly), an unmodelled mode whose added
    response at its own frequency has the stated share of the path's peak gain; and none of
    them by default (the design's own model, the same object)."""
    sc = S.scenario(strut, "case1")
    G0 = S.true_secondary(strut, sc)
    assert G0 is strut.plant.secondary
    f = np.array([20.0, 60.0, 300.0, 700.0])
    z = np.exp(2j * np.pi * f * strut.G.dt)
    m = copy.copy(sc)
    m.mismatch = dict(sc.mismatch, gain_scale=1.7, extra_delay=3)
    np.testing.assert_allclose(S.true_secondary(strut, m).freqresp(f), 1.7 * G0.freqresp(f) * z ** -3, rtol=1e-10)
    m.mismatch = dict(sc.mismatch, extra_mode_hz=300.0, extra_mode_damping=0.01, extra_mode_gain=0.5)
    peak = np.max(np.abs(G0.freqresp(np.geomspace(2.0, 999.0, 2000))))
    added = S.true_secondary(strut, m).freqresp([300.0])[0] - G0.freqresp([300.0])[0]
    assert abs(abs(added) / peak - 0.5) < 0.01   # the peak read on a log grid


def test_mismatch_keys_per_scenario_and_their_checks(tmp_path):
    from ykgen.errors import YkgenError
    f = tmp_path / "m.toml"
    f.write_text(D.example_text("strut") + "\n[scenarios.late]\nsegments = [[35.0]]\nduration_s = 0.5\n"
                 "plant_extra_delay = 2\nplant_gain_scale = 0.8\n")
    d = D.load_design(str(f))
    assert S.scenario(d, "late").mismatch["extra_delay"] == 2 and S.scenario(d, "case1").mismatch["extra_delay"] == 0
    assert S.true_secondary(d, S.scenario(d, "late")).n == d.G.n + 2
    with pytest.raises(YkgenError, match="plant_extra_mode_hz: the unmodelled mode at 1500 Hz"):
        S.scenario(D.load_design("strut", {"simulation.plant_extra_mode_hz": 1500.0}), "case1")
    with pytest.raises(YkgenError, match="plant_extra_delay"):
        D.load_design("strut", {"simulation.plant_extra_delay": 1.5})
