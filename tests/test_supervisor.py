"""The supervisor in the generated C (docs/robustness.md, "Supervisor"): it acts on a loop that
diverges on a mismatched plant, brings the residual back to the central loop's, stays quiet on
the nominal runs, and takes its bounds from the design."""
import copy
import functools

import numpy as np
import pytest

from ykgen.design import assembly as D, youla
from ykgen.analysis import simulate as S
from ykgen.design.assembly import coefficients
from ykgen.design.plant import perturbed
from ykgen.codegen.reference import STATUS_SV_FALLBACK, STATUS_SV_HOLD, STATUS_SV_ROLLBACK, SV_ARMED, Regulator
from ykgen.codegen.verify import compiled

pytestmark = pytest.mark.slow


@functools.lru_cache(maxsize=None)
def _design(spec, overrides=()):
    return D.load_design(spec, dict(overrides))


@functools.lru_cache(maxsize=None)
def _compiled(spec, overrides=()):
    """The design's C, compiled once for this module (its make())."""
    return compiled(_design(spec, overrides))

# The paper's P(0) = 1000 on the strut with one sample of unmodelled delay: after case two's
# second tone step (10 s) the unsupervised loop diverges for about 3 s (measured below).
ON = {"supervisor.enabled": True}
DIVERGING = {"adaptation.p0": 1000.0, **ON}


def _with(sc, **mismatch):
    sc = copy.copy(sc)
    sc.mismatch = dict(sc.mismatch, **mismatch)
    return sc


def _rms_db(e, a, b):
    return 20 * np.log10(np.sqrt(np.mean(e[a:b] ** 2)))


@pytest.fixture(scope="module")
def diverging():
    d = D.load_design("strut", DIVERGING)
    sc = _with(S.scenario(d, "case2"), extra_delay=1)
    make = compiled(d)
    off = _compiled("strut", tuple(sorted(dict(DIVERGING, **{"supervisor.enabled": False}).items())))
    runs = {}
    for what, mk in (("supervised", make), ("unsupervised", off), ("central", off)):
        reg = mk()
        if what == "central":
            reg.set_adaptation(False)
        runs[what] = (S.run(d, sc, regulator=reg), reg)
    return d, runs


def test_the_supervised_loop_comes_back_to_the_central_loop_within_1_s(diverging):
    d, runs = diverging
    fs = int(d.plant.fs)
    e_sup, e_off, e_cen = (runs[k][0].e for k in ("supervised", "unsupervised", "central"))
    # the unsupervised loop diverges: more than 20 dB above the central loop alone in 10-12 s
    assert _rms_db(e_off, 10 * fs, 12 * fs) > _rms_db(e_cen, 10 * fs, 12 * fs) + 20
    reg = runs["supervised"][1]
    # the supervisor acted, and the status word says which steps
    assert reg.n_supervisor >= 1
    steps = reg.status & (STATUS_SV_HOLD | STATUS_SV_ROLLBACK | STATUS_SV_FALLBACK)
    assert steps, hex(reg.status)
    # from the first 50 ms window more than 3 dB above the central loop's, within 1 s every
    # later 250 ms window is within 3 dB of the central loop's (or quieter); a quarter second
    # spans the beats of the central loop's residual, which the 50 ms windows follow
    w = fs // 20
    onset = next(k for k in range(10 * fs, len(e_sup) - w, w) if _rms_db(e_sup, k, k + w) > _rms_db(e_cen, k, k + w) + 3)
    q = fs // 4
    late = [k for k in range(onset, len(e_sup) - q, w) if _rms_db(e_sup, k, k + q) > _rms_db(e_cen, k, k + q) + 3]
    assert late and late[-1] < onset + fs, (onset / fs, [x / fs for x in late])
    # and it ends adapting again, as good as on the model
    assert reg.sv_level == SV_ARMED
    assert _rms_db(e_sup, 13 * fs, 15 * fs) < _rms_db(e_cen, 13 * fs, 15 * fs) - 20


@pytest.mark.parametrize("spec,names", [("strut", ("case1", "case2")), ("gipsa", ("case1", "case2"))])
def test_no_action_on_the_nominal_runs(spec, names):
    d = _design(spec, tuple(ON.items()))
    make = _compiled(spec, tuple(ON.items()))
    for name in names:
        reg = make()
        S.run(d, S.scenario(d, name), regulator=reg)
        assert reg.n_supervisor == 0 and reg.status & 0x38 == 0, (name, hex(reg.status))


def test_no_action_on_the_gipsa_benchmark_sequences():
    from ykgen.analysis import spec
    d = _design("gipsa", tuple(ON.items()))
    make = _compiled("gipsa", tuple(ON.items()))
    regs = []

    def counted():
        regs.append(make())
        return regs[-1]

    for segs in ([[50.0], [70.0], [95.0]], [[55.0, 80.0], [60.0, 90.0]], [[50.0, 65.0, 80.0], [60.0, 75.0, 95.0]]):
        spec.run(d, segs, 6.0, None, 1.0, 1.0, make_regulator=counted)
    assert regs and all(r.n_supervisor == 0 for r in regs), [r.n_supervisor for r in regs]


def test_the_bounds_follow_the_plant():
    """kappa is the largest |S_Q / T11|^2 of the design's theta* times the margin: computed
    here from the frequency responses, on two plants, it must be what each design carries."""
    loaded = {"strut": D.load_design("strut", ON), "gipsa": D.load_design("gipsa", ON)}
    for d in (loaded["strut"], D.load_design("strut", {"youla.tones_hz": [60.0, 120.0], **ON}), loaded["gipsa"]):
        f = np.geomspace(0.5, 0.499 * d.plant.fs, 3000)
        T11 = youla.t_blocks(d.G, d.central, f)[0]
        sets = [d.tones_hz] + [[x] for x in np.geomspace(min(d.tones_hz), max(d.tones_hz), 8)]
        worst = max(np.max(np.abs(youla.sensitivity(d.G, d.central, d.basis, d.Fz,
                                                    youla.theta_star(d.G, d.central, d.basis, d.Fz, s), f) / T11))
                    for s in sets) ** 2
        sv = d.supervisor
        margin = 10 ** (d.config["supervisor"]["margin_db"] / 10)
        assert abs(sv["kappa"] / margin / worst - 1) < 0.02, (d.name, d.tones_hz, sv["kappa"] / margin, worst)
        sigma = d.config["simulation"]["noise_std"]
        assert sv["floor"] == pytest.approx(sv["kappa"] * sv["window"] * sigma ** 2, rel=1e-12)
    a, b = loaded["strut"].supervisor, loaded["gipsa"].supervisor
    assert a["kappa"] != b["kappa"] and a["window"] != b["window"]   # 2 kHz and 800 Hz, other loops
    # a noisier sensor raises the floor with the noise power
    c = D.load_design("strut", {"simulation.noise_std": 0.02, **ON}).supervisor
    assert c["floor"] == pytest.approx(100 * a["floor"], rel=1e-9)


def _quiet(reg, windows, W, rng, level=0.002):
    """Sensor noise alone for ``windows`` windows: every window good. Returns the supervisor's
    level at each window's first sample (where the last window's verdict has been acted on)."""
    out = []
    for k in range(windows * W):
        reg.update(level * rng.standard_normal())
        if k % W == 0:
            out.append(reg.sv_level)
    return out


def _rail(reg, windows, W, ylim, rng):
    """A loop stuck at the ADC's rail: finite measurements beyond the limit, one valid sample in
    five. Returns the level and theta at each window's first sample."""
    levels, thetas = [], []
    for k in range(windows * W):
        reg.update(0.002 * rng.standard_normal() if k % 5 == 4 else 2.0 * ylim)
        if k % W == 0:
            levels.append(reg.sv_level)
            thetas.append(reg.theta.copy())
    return levels, thetas


def test_each_step_in_order_and_the_rearm():
    """After the start's probation, bad windows step hold -> rollback -> fallback (theta = 0),
    one a window; good windows re-arm after the dwell; the re-arm restarts theta from theta0,
    keeps P, doubles the next wait and puts the loop on probation, held to the last fallback
    window's power."""
    d = D.load_design("strut", ON)
    c = coefficients(d)
    sv = c["supervisor"]
    W, dwell = sv["window"], sv["dwell_windows"]
    reg = Regulator(c)
    rng = np.random.default_rng(3)
    assert reg.sv_probe == dwell
    _quiet(reg, dwell + 2, W, rng)
    assert reg.sv_probe == 0 and reg.n_supervisor == 0
    levels, thetas = _rail(reg, 6, W, float(c["y_max"]), rng)
    first = levels.index(1)
    assert levels[first:first + 3] == [1, 2, 3], levels
    assert not np.any(thetas[first + 2]), "the fallback sets theta to 0"
    assert reg.status & 0x38 == 0x38 and reg.n_supervisor == 3
    # the fallback holds while the loop stays bad
    assert levels[first + 2:] == [3] * len(levels[first + 2:])
    # factors the adaptation would have learnt (the fallback holds them): the re-arm keeps them
    reg.D = [reg.t(reg.p0 / (2 + i)) for i in range(len(reg.D))]
    D_before = list(reg.D)
    ys, rearm = [], None
    for k in range((dwell + 4) * W):
        ys.append(np.float32(0.002 * rng.standard_normal()))
        reg.update(ys[-1])
        if reg.sv_level == 0:
            rearm = k
            break
    # the rest of the last rail window and the next are neutral (after rejected measurements),
    # then a dwell of good windows; the re-arm acts at the third sample of the next window
    assert reg.sv_n == 3 and (dwell + 1) * W <= rearm < (dwell + 2) * W, (rearm, reg.sv_n)
    assert np.array_equal(reg.theta, reg.theta0) and list(reg.D) == D_before != [reg.p0] * len(D_before)
    assert reg.sv_dwell == 2 * dwell and reg.sv_probe == 4 * reg.sv_dwell
    # the reference is the running average of the fallback's windows (the central loop alone),
    # carried on from its value when the fallback began
    assert reg.sv_ref == reg.sv_avg > 0
    assert reg.sv_avg == pytest.approx(W * 0.002 ** 2, rel=0.3)


def test_a_growing_residual_and_probation_fall_back_at_once():
    """A residual whose power grows by 6 dB a window is a loop going unstable: the fallback,
    in one step. On probation (the start's) a residual held above the reference measured for
    it by more than growth_db is too, and one at its level is not."""
    d = D.load_design("strut", ON)
    c = coefficients(d)
    sv = c["supervisor"]
    W = sv["window"]
    rng = np.random.default_rng(5)
    reg = Regulator(c)
    _quiet(reg, sv["dwell_windows"] + 2, W, rng)
    levels = []
    for k in range(8 * W):
        reg.update(0.01 * 2.0 ** (k // W) * rng.standard_normal())
        if k % W == 0:
            levels.append(reg.sv_level)
    first = levels.index(3)
    assert set(levels[:first]) == {0} and first >= sv["growth_windows"], levels
    assert reg.n_supervisor == 1 and reg.status & 0x38 == STATUS_SV_FALLBACK
    # the start's probation: the running average over its first avg_windows windows is the
    # reference; a residual that then stays 4 dB above it falls back, one at its level does not
    n = sv["avg_windows"]
    for gain, steps in ((1.0, 0), (1.6, 1)):
        reg = Regulator(c)
        # in open loop the adaptation would chase what it cannot reach: frozen, theta stays 0
        # and only the residual's power counts
        reg.adapt = False
        for k in range((n + 8) * W):
            reg.update((0.02 if k < n * W else 0.02 * gain) * rng.standard_normal())
        assert reg.n_supervisor == steps, (gain, reg.n_supervisor)
        assert reg.sv_ref == pytest.approx(W * 0.02 ** 2, rel=0.3)
        if steps:
            assert reg.sv_level == 3 and reg.status & 0x38 == STATUS_SV_FALLBACK


def test_a_loop_at_the_rail_steps_and_nan_alone_does_not():
    """Finite measurements beyond the limit, as a loop stuck at the ADC's rail gives them (one
    valid sample in five): a window's worth of them is a bad window, so the supervisor steps
    (on the start's probation straight to the fallback). Non-finite ones (a sensor dropout) stay
    neutral: no step."""
    d = D.load_design("strut", ON)
    c = coefficients(d)
    W, ylim = c["supervisor"]["window"], float(c["y_max"])
    rng = np.random.default_rng(4)
    rail = Regulator(c)
    _rail(rail, 5, W, ylim, rng)
    assert rail.sv_level == 3 and rail.n_supervisor == 1 and rail.status & 0x38 == STATUS_SV_FALLBACK
    assert not np.any(rail.theta)
    dropout = Regulator(c)
    for k in range(5 * W):
        dropout.update(0.002 * rng.standard_normal() if k % 5 == 4 else float("nan"))
    assert dropout.sv_level == 0 and dropout.n_supervisor == 0


def test_the_supervisor_off_is_the_loop_without_it():
    """supervisor.enabled = false: no supervisor state moves, whatever happens."""
    d = D.load_design("strut", {"supervisor.enabled": False})
    assert d.supervisor is None and coefficients(d)["supervisor"] is None
    reg = Regulator(coefficients(d))
    for k in range(5000):
        reg.update(0.05 * np.sin(0.2 * k))
    assert reg.n_supervisor == 0 and reg.sv_level == 0 and reg.status & 0x38 == 0


def test_the_worst_window_measure():
    """mismatch.worst_window_db: 1 s windows after the first second, the largest RMS ratio."""
    from ykgen.analysis import mismatch
    fs = 100.0
    rng = np.random.default_rng(1)
    e_c = rng.standard_normal(500)
    e = e_c.copy()
    assert mismatch.worst_window_db(e, e_c, fs) == pytest.approx(0.0, abs=1e-12)
    e[300:350] *= 10.0       # half a second ten times louder: that window's power ratio
    expect = 10 * np.log10((np.sum(e_c[250:350] ** 2) - np.sum(e_c[300:350] ** 2) + 100 * np.sum(e_c[300:350] ** 2))
                           / np.sum(e_c[250:350] ** 2))
    got = mismatch.worst_window_db(e, e_c, fs)
    assert got >= expect - 1e-9 and got > 10.0
    e2 = e_c.copy()
    e2[:100] *= 100.0        # the first second does not count
    assert mismatch.worst_window_db(e2, e_c, fs) < 1e-9


def test_closed_loop_rows_say_where_the_loop_is_worse_than_the_central_one():
    """mismatch.closed_loop runs case two on the row's true plant with and without the
    supervisor: with the strut's modes 10 % low the loop holds in closed loop, both runs more
    than 10 dB below the central loop alone's worst window."""
    import dataclasses
    from ykgen.analysis import mismatch
    d = _design("strut", tuple(ON.items()))
    rows = [{"mismatch": k, "value": v, "central_radius": 0.0, "frozen_radius": 0.0, "holds": False}
            for k, v, _ in mismatch.mismatches(d)[:2]]
    make = _compiled("strut", tuple(ON.items()))
    mismatch.closed_loop(d, rows[:2], make, compiled(dataclasses.replace(d, supervisor=None)))
    r09 = rows[1]
    assert r09["value"] == 0.9
    assert r09["with_supervisor_db"] < -10 and r09["without_supervisor_db"] < -10
    assert "without / with the supervisor" in mismatch.markdown(rows[:2])


def test_closed_loop_without_a_supervisor_is_a_clear_error(tmp_path, capsys):
    from ykgen.cli import main
    f = tmp_path / "d.toml"
    f.write_text('[plant]\nexample = "strut"\n\n[supervisor]\nenabled = false\n')
    assert main(["robustness", str(f), "--engine", "c", "--closed-loop"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "enabled = false" in err[0] and "Traceback" not in err[0]


def test_gipsa_supervised_on_plants_the_model_misses(figure_source):
    """GIPSA's modes moved x0.95 to x1.05, dampings x0.5 and x2 (benchmarks/bench_mismatch.py):
    no step on the model itself; with the supervisor no run diverges (each ends, over its last
    second, within 1 dB of the central loop alone, or in the fallback, which is the central loop
    alone and stable on every plant tried, with a caught burst still ringing); where the
    unsupervised loop does worse than the central loop by more than 10 dB, the supervised one
    does better than it on every run, and by at least 6 dB on average (single runs on a plant
    the model misses swing by several dB with the timing of their re-arms); and the central
    loop alone, the last step, is stable on every plant tried."""
    doc = figure_source("mismatch-gipsa")[1]
    rows = doc["rows"]
    assert {(r["mismatch"], r["value"]) for r in rows} >= {("frequency", 0.95), ("frequency", 1.05),
                                                          ("damping", 0.5), ("damping", 2.0)}
    assert doc["supervisor_steps_nominal"] == 0
    gains = []
    for r in rows:
        assert r["last_second_over_central_db"] < 1.0 or r["final_level"] == 3, r
        if r["unsupervised_worst_window_over_central_db"] > 10.0:
            gains.append(r["unsupervised_worst_window_over_central_db"] - r["worst_window_over_central_db"])
            assert gains[-1] > 0.0, r
    assert gains and np.mean(gains) >= 6.0, gains
    assert any(r["unsupervised_worst_window_over_central_db"] > 10.0 for r in rows)
    d = _design("gipsa")
    for fs, ds in ((0.95, 1.0), (1.05, 1.0), (1.0, 0.5), (1.0, 2.0)):
        A, _, _, _ = youla.interconnection(perturbed(d.G, fs, ds), d.central)
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0, (fs, ds)
