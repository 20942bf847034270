"""The random-plant family (ykgen.design.plant.random_family, docs/plant.md): plants ykgen was not
tuned on, in a transfer function's coordinates and in badly scaled ones, must design,
generate, verify bit for bit and suppress their tones; benchmarks/bench_random_plants.py
runs 200 of them and prints the rate."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from ykgen.design import assembly as D
from ykgen.errors import YkgenError
from ykgen.design.plant import random_family

_path = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_random_plants.py"
_spec = importlib.util.spec_from_file_location("bench_random_plants", _path)
B = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(B)


def test_the_family_is_what_its_documentation_says():
    for seed in range(40):
        tf, ss, tones, fs = random_family(seed)
        assert 4 <= ss.n <= 40 and 1000 <= fs <= 10000 and 1 <= len(tones) <= 3
        assert np.max(np.abs(np.linalg.eigvals(ss.A))) < 1.0
        assert np.allclose(np.abs(ss.B), 1e-4, rtol=1e-12) and np.max(np.abs(ss.C)) > 1e2
        assert all(0 < t < 0.3 * fs for t in tones)
        # the two forms are one plant (where a polynomial can hold it: low orders)
        if ss.n > 10:
            continue
        f = np.array(tones)
        tf_resp = np.array([complex(tf(np.exp(2j * np.pi * x / fs))) for x in f])
        assert np.allclose(ss.freqresp(f), tf_resp, rtol=1e-5)


@pytest.mark.parametrize("seed, form", [(0, "ss"), (1, "ss"), (2, "ss"), (5, "ss"), (8, "ss"), (11, "ss"),
                                        (11, "tf")])
def test_random_plants_in_bad_coordinates_design_verify_and_suppress(seed, form):
    r = B.trial(seed, form)
    assert r["stage"] == "ok", r
    assert r["min_tone_suppression_db"] >= B.ATTENUATION_DB


def test_the_design_does_not_depend_on_the_models_coordinates():
    """One plant as a transfer function (a companion form) and as the family's badly scaled,
    far-from-normal state space: the same design, to within what the two representations'
    rounding makes of the plant itself (theta* and the loop's sensitivity)."""
    import control
    tf, ss, tones, fs = random_family(11)
    ov = {"youla.tones_hz": tones}
    a, b = D.from_model(ss, overrides=ov), D.from_model(tf, overrides=ov)
    g = np.geomspace(1.0, 0.45 * fs, 400)
    tf_resp = np.array([complex(tf(np.exp(2j * np.pi * x / fs))) for x in g])
    model_change = float(np.max(np.abs(ss.freqresp(g) - tf_resp) / np.abs(tf_resp)))
    assert model_change < 1e-3
    assert not np.allclose(ss.A, control.ss(tf).A)   # really other coordinates
    assert np.max(np.abs(a.theta_star - b.theta_star)) < 1e2 * model_change * np.max(np.abs(a.theta_star))
    from ykgen.design import youla
    Sa = youla.sensitivity(a.G, a.central, a.basis, a.Fz, a.theta_star, g)
    Sb = youla.sensitivity(b.G, b.central, b.basis, b.Fz, b.theta_star, g)
    assert np.max(np.abs(Sa - Sb)) < 1e2 * model_change


def test_a_tone_far_below_the_paths_peak_is_refused_with_its_depth():
    """Seed 27's upper tones lie 106 and 111 dB below its path's peak (at 36 Hz): the one plant
    of the family whose residual ended above open loop. Its tones and the path's response,
    computed here on a fine grid, say the same depth the refusal names; the other plants of
    the first 60 keep their tones more than 10 dB inside the bound."""
    tf, ss, tones, fs = random_family(27)
    f = np.geomspace(1.0, 0.5 * fs, 200000)
    depth = 20 * np.log10(np.max(np.abs(ss.freqresp(f))) / np.abs(ss.freqresp(tones)))
    assert depth.max() > D.MAX_TONE_DEPTH_DB
    for model in (ss, tf):
        with pytest.raises(YkgenError, match=rf"tone 1463 Hz is {depth.max():.0f} dB below its peak at 36.\d Hz") as e:
            D.from_model(model, overrides={"youla.tones_hz": tones})
        assert "youla.tones_hz" in str(e.value) and "\n" not in str(e.value)
    for seed in range(60):
        if seed == 27:
            continue
        _, ss, tones, fs = random_family(seed)
        if tones:
            # a coarse grid and every pole's frequency, where the peaks are
            f = np.concatenate([np.geomspace(1e-3 * fs, 0.5 * fs, 500),
                                np.abs(np.angle(np.linalg.eigvals(ss.A))) * fs / (2 * np.pi)])
            depth = 20 * np.log10(np.max(np.abs(ss.freqresp(f))) / np.abs(ss.freqresp(tones)))
            assert np.max(depth) < D.MAX_TONE_DEPTH_DB - 10, seed


def test_a_high_order_transfer_function_says_why_it_is_refused():
    tf, _, tones, _ = random_family(0)
    with pytest.raises(YkgenError, match="transfer function of order .*state space"):
        D.from_model(tf, overrides={"youla.tones_hz": tones})


def test_default_central_loops_hold_five_percent_mode_shifts():
    """The default central loop (control weight 1, input noise 1000: docs/design-file.md) on
    plants it was not tuned on stays stable with every lightly damped mode shifted by -5 % to
    +5 %; with the earlier defaults (2e-3, 1) 1 of these 5 did."""
    from ykgen.design import youla
    from ykgen.design.plant import perturbed
    n = 0
    for seed in range(5):
        tf, ss, tones, fs = random_family(seed)
        d = D.from_model(ss, overrides={"youla.tones_hz": tones, "simulation.noise_std": 0.01, "name": f"rp{seed}"})
        radii = [youla.frozen_loop_radius(perturbed(d.G, s), d.central, d.basis, d.Fz, np.zeros(d.basis.n_q))
                 for s in (0.95, 0.97, 1.03, 1.05)]
        assert max(radii) < 1.0, (seed, radii)
        n += 1
    assert n == 5


def test_a_transfer_function_refusal_names_the_polynomial_as_the_cause():
    """The family's transfer functions of high order: python-control's coefficients put poles
    outside the unit circle although the plant is stable. The refusal must say that the
    polynomial is the cause (with the spread one rounding gives its largest root), and the
    same plant given as a state space designs."""
    tf, ss, tones, _ = random_family(0)
    assert np.max(np.abs(np.roots(tf.den[0][0]))) > 1.0 > np.max(np.abs(np.linalg.eigvals(ss.A)))
    with pytest.raises(YkgenError, match=r"transfer function of order 35.*one rounding.*anywhere from"):
        D.from_model(tf, overrides={"youla.tones_hz": tones})
    D.from_model(ss, overrides={"youla.tones_hz": tones})


def test_models_in_poor_coordinates_design_across_the_family():
    """The badly scaled state spaces whose modal form the conditioning used to discard (its
    eigenvectors worse than 1e10), which then left the LQR Riccati equation unsolvable:
    every one of them designs now."""
    for seed in (10, 13, 29, 33, 39):
        _, ss, tones, _ = random_family(seed)
        d = D.from_model(ss, overrides={"youla.tones_hz": tones})
        assert np.max(np.abs(np.linalg.eigvals(d.central.Atil + np.outer(d.central.Btil, d.central.F)))) < 1.0


def test_tones_a_decade_apart_need_a_pole_pair_at_each():
    """Seed 47: tones at 101.8, 1209.8 and 2168.4 Hz (8 kHz). One Kautz pair at their geometric
    mean cannot make Q large at the highest without making it large between them too: the
    least-squares adaptation then keeps theta small there (the sensor noise it would amplify
    outweighs the tone) and the tone stays. A pair at each tone (docs/design-file.md), which
    "auto" chooses for tones this far apart, lets every tone be cancelled."""
    mean = float(np.sqrt(101.8 * 2168.4))
    one = B.trial(47, "ss", extra={"youla.kautz_frequency_hz": mean}, check=False)
    assert one["tones"] == [101.8, 1209.8, 2168.4] and one["fs"] == 8000.0   # as docs/plant.md says
    auto = B.trial(47, "ss", check=False)
    assert one["stage"] == "simulate" and one["min_tone_suppression_db"] < 3.0, one   # not at all
    assert auto["stage"] == "ok" and auto["min_tone_suppression_db"] >= B.ATTENUATION_DB, auto


def test_auto_kautz_pairs_follow_the_spread_of_the_design_tones():
    """One pair at the geometric mean for tones within KAUTZ_AUTO_SPREAD of each other (the
    built-in examples), a pair per tone beyond it; a number always gives one pair."""
    strut = D.load_design("strut")
    assert np.ndim(strut.basis.kautz_hz) == 0 and strut.basis.kautz_hz == pytest.approx(np.sqrt(35.0 * 105.0))
    _, ss, tones, _ = random_family(47)
    wide = D.from_model(ss, overrides={"youla.tones_hz": tones})
    assert list(wide.basis.kautz_hz) == [101.8, 1209.8, 2168.4, 101.8, 1209.8]
    assert D.kautz_per_tone("auto", [10.0, 10.0 * D.KAUTZ_AUTO_SPREAD]) is False
    assert D.kautz_per_tone("auto", [10.0, 10.0 * D.KAUTZ_AUTO_SPREAD * 1.01]) is True
    one = D.from_model(ss, overrides={"youla.tones_hz": tones, "youla.kautz_frequency_hz": 500.0})
    assert np.ndim(one.basis.kautz_hz) == 0


def test_a_transfer_function_with_an_ill_conditioned_eigenbasis_is_realized_modally():
    """Seed 51 as a transfer function (order 18): its companion form's eigenvector matrix maps
    the output row with a 1.7 % error, beyond what the polynomial itself is known to (one
    rounding of its entries moves the response by 0.25 %), so the plant kept the companion
    coordinates and the observer's modal realization was refused. With the output row fitted to
    the model's response, the plant is in modal form and the response is the polynomial's."""
    import control
    from ykgen.design import plant as P
    from ykgen.design.realization import _diagonal_blocks
    tf, _, tones, _ = random_family(51)
    s = control.ss(tf)
    user = P.StateSpace(s.A, s.B.ravel(), s.C.ravel(), float(tf.dt))
    c = P.conditioned(user)
    assert max(_diagonal_blocks(c.A)) <= 2
    z = P._grid(c)
    g, gc = P._response(user, z), P._response(c, z)
    dev = np.max(np.abs(g - gc)) / np.max(np.abs(g))
    assert dev <= P.CONDITIONED_FACTOR * P.rounding_sensitivity(user, z)
    d = D.from_model(tf, overrides={"youla.tones_hz": tones})
    from ykgen.codegen import emit
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        emit.generate(d, Path(tmp) / "g")


def test_the_design_warns_of_a_tone_the_adaptation_will_leave():
    """`ykgen design`'s steady-state line (youla.adapted_theta): on seed 47 with one Kautz
    pair, the least-squares optimum leaves the 2168.4 Hz tone (and 1209.8 Hz below 20 dB), as the
    simulation does
    (test_tones_a_decade_apart_need_a_pole_pair_at_each); with a pair per tone it does not.
    The optimum is checked against a brute-force minimization of the same cost."""
    from ykgen.analysis.report_text import adaptation_outlook
    from ykgen.design import youla
    _, ss, tones, fs = random_family(47)
    g = np.abs(ss.freqresp(tones))
    amp = float(min(B.TONE_AMPLITUDE, B.MAX_COMMAND_PER_TONE * np.min(g)))
    ov = {"youla.tones_hz": tones, "simulation.noise_std": B.NOISE_FRACTION * amp, "simulation.tone_amplitude": amp,
          "youla.kautz_frequency_hz": float(np.sqrt(101.8 * 2168.4))}
    one = D.from_model(ss, overrides=ov)
    lines = adaptation_outlook(one)
    assert len(lines) == 2 and "2168.4 Hz (0.0 dB)" in lines[1] and "101.8 Hz" not in lines[1], lines
    del ov["youla.kautz_frequency_hz"]
    each = D.from_model(ss, overrides=ov)
    assert len(adaptation_outlook(each)) == 1
    # the cost it minimizes, evaluated directly from the sensitivity on a frequency grid
    sigma = B.NOISE_FRACTION * amp
    th, S_t = youla.adapted_theta(one.G, one.central, one.basis, one.Fz, tones, amp, sigma)
    n = 4096
    f = (np.arange(n) + 0.5) * (0.5 * fs) / n

    def cost(t):
        St = youla.sensitivity(one.G, one.central, one.basis, one.Fz, t, tones)
        Sg = youla.sensitivity(one.G, one.central, one.basis, one.Fz, t, f)
        return 0.5 * amp ** 2 * np.sum(np.abs(St) ** 2) + sigma ** 2 * np.mean(np.abs(Sg) ** 2)
    assert np.allclose(S_t, np.abs(youla.sensitivity(one.G, one.central, one.basis, one.Fz, th, tones)))
    rng = np.random.default_rng(0)
    c0 = cost(th)
    for _ in range(5):
        assert cost(th + 1e-2 * np.max(np.abs(th)) * rng.standard_normal(th.size)) > c0
