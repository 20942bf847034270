"""The model's stated uncertainty ([uncertainty], generator/design/uncertainty.py): bad ranges are
refused in one line, the check finds an unstable corner and a stable one, its modulus margin
is the sensitivity's computed another way, and `generate` writes nothing when it is not met."""
import numpy as np
import pytest

from ykgen.design import assembly as D, uncertainty as U, youla
from ykgen.cli import main

STRUT = '[plant]\nexample = "strut"\n[uncertainty]\n'


def _run(capsys, tmp_path, body, *args):
    p = tmp_path / "u.toml"
    p.write_text(STRUT + body)
    code = main([str(a) for a in args] + [str(p)] if not args or args[0] != "generate" else
                [str(a) for a in args[:1]] + [str(p)] + [str(a) for a in args[1:]])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.parametrize("body, words", [
    ("frequency_scale = [1.05, 0.95]\n", "is inverted: [1.05, 0.95]"),
    ("damping_scale = [-0.5, 2.0]\n", "positive factors only"),
    ("gain_scale = [nan, 1.4]\n", "finite numbers only"),
    ("gain_scale = [1.1, 1.4]\n", "must hold 1"),
    ("frequency_scale = [0.9]\n", "range [low, high]"),
    ("frequency_scale = [0.01, 1.0]\n", "within [0.5, 2]"),
    ("extra_delay = 40\n", "extra_delay"),
    ("extra_delay = 1.5\n", "extra_delay"),
])
def test_bad_ranges_are_one_line_and_exit_2(capsys, tmp_path, body, words):
    code, out, err = _run(capsys, tmp_path, body, "design")
    assert code == 2 and words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_a_range_beyond_nyquist_is_refused():
    # the strut's highest lightly damped mode is near 680 Hz (T12's), its plant's below 1 kHz:
    # x2 on a GIPSA mode near 400 Hz (fs 800 Hz) crosses Nyquist
    with pytest.raises(Exception, match="beyond the Nyquist frequency"):
        D.load_design("gipsa", {"uncertainty.frequency_scale": [0.9, 2.0]})


def test_a_delay_longer_than_a_delay_basis_is_refused():
    with pytest.raises(Exception, match="longer than the delay basis's memory"):
        D.load_design("strut", {"youla.basis": "delay", "youla.n_q": 6, "uncertainty.extra_delay": 6})


def test_the_modulus_margin_is_one_over_the_youla_sensitivity_on_the_model():
    """On the design model the frozen loop's sensitivity is T11 + T12 Q T21 (eq. 14), computed
    from the T blocks: the state-space loop must give the same margin."""
    d = D.load_design("strut")
    f = np.geomspace(1.0, 999.0, 3000)
    S = youla.sensitivity(d.G, d.central, d.basis, d.Fz, d.theta_star, f)
    m = youla.modulus_margin(d.G, d.central, d.basis, d.Fz, d.theta_star, f)
    assert m == pytest.approx(1.0 / np.max(np.abs(S)), rel=1e-8)


def test_the_checks_margin_is_the_loops_on_a_perturbed_plant():
    """The check takes the margin from the true plant's T blocks (an LFT with Q); the frozen
    loop's own state space must give the same, on a plant that is not the model."""
    from ykgen.analysis import simulate as S
    from ykgen.analysis.mismatch import mismatched
    d = D.load_design("strut", {"uncertainty.gain_scale": [1.0, 1.4]})
    row = U.check(d)["rows"][0]
    G = S.true_secondary(d, mismatched(S.scenario(d, "case1"), "gain", 1.4))
    thetas = [np.zeros(d.basis.n_q)] + D.tone_set_thetas(d.G, d.central, d.basis, d.Fz, d.tones_hz)
    f = np.geomspace(1e-3 * d.plant.fs, 0.499 * d.plant.fs, U.MARGIN_POINTS)
    direct = min(youla.modulus_margin(G, d.central, d.basis, d.Fz, th, f) for th in thetas)
    assert row["margin"] == pytest.approx(direct, rel=1e-6)


def test_the_check_tells_a_held_bound_from_a_broken_one(capsys, tmp_path):
    """A design with every key at its default on the strut's plant: its loop with theta*
    frozen holds a gain x0.7 and one sample of delay, and not modal frequencies x0.95. The
    check must say both, and `generate` must then fail and write nothing."""
    p = tmp_path / "all.toml"
    p.write_text(STRUT + "gain_scale = [0.7, 1.0]\nextra_delay = 1\nfrequency_scale = [0.95, 1.0]\n")
    res = U.check(D.load_design(str(p)))
    rows = {(r["kind"], r["value"]): r for r in res["rows"]}
    assert rows[("gain", 0.7)]["margin"] > 0.1 and rows[("delay", 1)]["margin"] > 0.0
    assert rows[("frequency", 0.95)]["margin"] is None and rows[("frequency", 0.95)]["frozen_radius"] > 1.0
    assert not res["met"]
    out = tmp_path / "gen"
    code, stdout, _ = _run(capsys, tmp_path, "frequency_scale = [0.95, 1.0]\n", "generate", "-o", out)
    assert code == 1 and "does not hold its stated uncertainty" in stdout and not out.exists()
    code, stdout, _ = _run(capsys, tmp_path, "frequency_scale = [0.95, 1.0]\n", "design")
    assert code == 1 and "stated uncertainty: NOT met" in stdout and "frequency x0.95" in stdout
    code, stdout, _ = _run(capsys, tmp_path, "gain_scale = [0.7, 1.0]\nextra_delay = 1\n", "design")
    assert code == 0 and "stated uncertainty: met" in stdout


def test_a_real_pole_near_z_minus_one_is_not_a_mode_near_nyquist():
    """A negative real pole's log has the imaginary part pi fs: it is not a lightly damped
    mode, plant.perturbed does not move it, and a frequency range must not be refused for it."""
    import scipy.linalg
    from ykgen.design.plant import StateSpace
    fs, f0, zeta = 2000.0, 100.0, 0.02
    p = np.exp(complex(-zeta * 2 * np.pi * f0, 2 * np.pi * f0 * np.sqrt(1 - zeta ** 2)) / fs)
    A = scipy.linalg.block_diag([[p.real, p.imag], [-p.imag, p.real]], [[-0.9]])
    ss = StateSpace(A, np.array([0.0, 1.0, 1.0]), np.array([1.0, 0.0, 0.1]), 1 / fs)
    d = D.from_model(ss, overrides={"youla.tones_hz": [80.0], "uncertainty.frequency_scale": [1.0, 2.0]})
    assert d.config["uncertainty"]["frequency_scale"] == [1.0, 2.0]


def test_the_window_leaves_the_snapshot_off_the_sample_that_acts():
    """theta's snapshot takes the n_q samples before a window's last; the window's first three
    are where the last window's verdict is made and acted on (which may move theta), so a
    window needs n_q + 4 samples."""
    with pytest.raises(Exception, match="at least n_q \\+ 4 = 14 samples, got 13"):
        D.load_design("strut", {"supervisor.window_s": 13 / 2000})
    D.load_design("strut", {"supervisor.window_s": 14 / 2000})
    # "auto" is that shortest window, for any n_q
    for n_q in (10, 16):
        d = D.load_design("strut", {"supervisor.window_s": "auto", "youla.n_q": n_q})
        assert d.supervisor["window"] == n_q + 4
