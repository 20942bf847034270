"""The reference step: operation order, precision, adaptation modes, and convergence."""
import struct

import numpy as np

from ykgen.design import assembly as D
from ykgen.analysis import simulate as S
from ykgen.codegen.reference import Regulator, seq_dot
from conftest import bits


def _f32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def test_seq_dot_is_sequential_float32():
    """Independent oracle: Python doubles rounded to binary32 after every operation (exact for
    + and * of binary32 operands, since binary64 has more than 2 x 24 + 2 bits)."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 40))
        a = (rng.standard_normal(n) * 10.0 ** rng.integers(-6, 6, n)).astype(np.float32)
        x = (rng.standard_normal(n) * 10.0 ** rng.integers(-6, 6, n)).astype(np.float32)
        acc = _f32(float(a[0]) * float(x[0]))
        for i in range(1, n):
            acc = _f32(acc + _f32(float(a[i]) * float(x[i])))
        got = seq_dot(a, x)
        assert got.dtype == np.float32
        assert bits(np.float32(got)) == bits(np.float32(acc))


def test_seq_dot_is_not_pairwise():
    """The order matters and is the sequential one: a case where numpy's pairwise sum differs."""
    a = np.array([1e8, 1.0, -1e8, 1.0] + [1.0] * 12, np.float32)
    x = np.ones_like(a)
    assert float(seq_dot(a, x)) == 13.0       # ((1e8 + 1) - 1e8) + 1 + ... in binary32
    assert float(seq_dot(a[::-1].copy(), x)) != 13.0  # another order, another result


def _drive(reg, ys):
    out = []
    for y in ys:
        out.append(reg.output())
        reg.update(y)
    return np.array(out)


def test_precision_changes_the_arithmetic(strut):
    c = D.coefficients(strut)
    ys = np.random.default_rng(0).standard_normal(60) * 0.05
    u32 = _drive(Regulator(c, "float32"), ys)
    u64 = _drive(Regulator(c, "float64"), ys)
    assert u32.dtype == np.float32 and u64.dtype == np.float64
    assert np.any(u32.astype(np.float64) != u64)          # really rounded differently
    np.testing.assert_allclose(u32, u64, rtol=0, atol=1e-4 * np.max(np.abs(u64)))


def test_command_does_not_depend_on_the_current_measurement(strut):
    """u(k) is prepared before y(k): two runs that differ only in y(k) agree on u(k)."""
    c = D.coefficients(strut)
    ys = np.random.default_rng(1).standard_normal(50) * 0.05
    r1, r2 = Regulator(c, "float64"), Regulator(c, "float64")
    _drive(r1, ys[:30]); _drive(r2, ys[:30])
    assert r1.output() == r2.output()
    r1.update(ys[30]); r2.update(-ys[30] + 1.0)
    assert r1.output() != r2.output()


def test_frozen_adaptation_keeps_theta_and_reset_restores(strut):
    c = D.coefficients(strut)
    ys = np.random.default_rng(2).standard_normal(300) * 0.05
    r = Regulator(c, "float32")
    _drive(r, ys[:200])
    th = r.theta.copy()
    assert np.any(th != 0)
    r.adapt = False
    _drive(r, ys[200:])
    assert np.all(bits(r.theta) == bits(th))
    r.reset_adaptation()
    assert np.all(r.theta == 0) and all(d == r.p0 for d in r.D)


def test_dense_and_modal_realizations_agree(strut):
    ys = np.random.default_rng(4).standard_normal(500) * 0.05
    runs = {}
    for adapt in (False, True):
        for kind in ("modal", "dense"):
            r = Regulator(D.coefficients(strut, kind), "float64")
            r.adapt = adapt
            runs[kind, adapt] = _drive(r, ys)
    # The linear part (theta fixed): the same transfer function, to rounding.
    ud = runs["dense", False]
    np.testing.assert_allclose(runs["modal", False], ud, rtol=0, atol=1e-9 * np.max(np.abs(ud)))
    # Adapting: the RLS is a sensitive recursion and carries the realizations' different
    # rounding on (measured 1.6e-7 of the peak), so a looser bound; a real difference in the
    # blocks would show at the percent level.
    ud = runs["dense", True]
    np.testing.assert_allclose(runs["modal", True], ud, rtol=0, atol=1e-6 * np.max(np.abs(ud)))
    assert np.max(np.abs(runs["modal", True] - runs["modal", False])) > 1e-2 * np.max(np.abs(ud))


def test_noise_free_run_converges_to_theta_star():
    """n_q = 2 x tones makes theta* unique; with no noise and no quantization the RLS must reach it."""
    d = D.load_design("strut", {"youla.n_q": 6, "youla.tones_hz": [35.0, 70.0, 105.0],
                                "simulation.noise_std": 0.0, "simulation.adc_bits": 0,
                                "simulation.dac_bits": 0, "precision": "float64",
                                "adaptation.regularization": 0.0,
                                "adaptation.forgetting_min": None})  # the paper's plain RLS
    sc = S.scenario(d, "case1")
    sc.segment_s = 8.0
    r = S.run(d, sc)
    th = r.theta[-1]
    np.testing.assert_allclose(th, d.theta_star, rtol=0, atol=2e-3 * np.max(np.abs(d.theta_star)))
    assert np.max(np.abs(d.theta_star)) > 1.0  # not trivially zero


def test_invalid_measurements_freeze_the_state(strut):
    """A NaN, an infinity or a spike beyond the limit: that sample the prepared command becomes
    0, the status bit and counter are set, the observer coasts (x <- A x + B u_applied, no
    measurement update), the adaptation is paused for the holdoff, and no other state changes;
    valid samples then run on (and stay finite)."""
    from ykgen.design.assembly import linear_matrix
    c = D.coefficients(strut)
    A = linear_matrix(c["observer"])
    ys = np.random.default_rng(8).standard_normal(400) * 0.05
    r = Regulator(c, "float32")
    for k, y in enumerate(ys):
        if k in (50, 120, 121, 200):
            before = r.state()
            u_applied = float(r.output())
            r.update({50: np.nan, 120: np.inf, 121: -np.inf, 200: 1e3}[k])
            after = r.state()
            assert after["u"][0] == 0.0 and after["status"][0] & 0x2
            assert after["status"][4] == strut.holdoff > 0
            # the coasting observer: a time update in float64 agrees to float32 rounding
            xh = A @ before["xh"].astype(np.float64) + np.asarray(c["obs_B"]) * u_applied
            np.testing.assert_allclose(after["xh"], xh, rtol=1e-5, atol=1e-6)
            for key in before:
                if key not in ("u", "status", "xh"):
                    assert np.array_equal(bits(before[key]), bits(after[key])), key
        r.update(y)
    s = r.state()
    assert s["status"][1] == 4
    assert all(np.all(np.isfinite(v)) for k, v in s.items() if k != "status")
    assert np.any(s["theta"] != 0)


def test_regularizer_step_is_an_rls_step_on_the_prior_row_and_ignores_the_data(strut):
    """Every regularization_period-th update is one textbook RLS step on (W_i, y_i) of the
    design-time prior, whatever y the sensor gave that sample."""
    from ykgen.design.rls import rls_textbook
    m = strut.reg_period
    assert m >= 2
    regs = [Regulator(D.coefficients(strut), "float64") for _ in range(2)]
    rng = np.random.default_rng(7)
    ys = 0.05 * rng.standard_normal(m - 1)
    for reg in regs:
        for y in ys:
            reg.update(y)
    r0 = regs[0]
    assert r0.phase == m - 1
    n = r0.n_q
    U = np.array([[float(r0.U[i][j]) for j in range(n)] for i in range(n)])
    P = U @ np.diag([float(x) for x in r0.D]) @ U.T
    w, yf = strut.reg_rows[0], strut.reg_targets[0]
    _, theta_expected = rls_textbook(P, r0.theta.astype(float), w, yf - r0.theta @ w, strut.forgetting)
    regs[0].update(0.3)
    regs[1].update(-0.7)
    assert np.array_equal(regs[0].theta, regs[1].theta)
    np.testing.assert_allclose(regs[0].theta, theta_expected, rtol=1e-9, atol=1e-12)
    assert regs[0].phase == m


def test_variable_forgetting_power_and_law(monkeypatch):
    """The strut's variable forgetting: the residual's short-term power follows its recursion
    and each update's 1/lambda its law (an independent oracle: float64 rounded to binary32
    after every operation); lambda_min = lambda reproduces constant forgetting bit for bit."""
    import ykgen.codegen.reference as refmod
    d = D.load_design("strut")
    assert d.vf is not None and d.forgetting == 0.99
    # the design-time constants from the example file's figures: 5 ms at 2 kHz, sigma 0.002
    assert d.vf["a"] == 1 / 10.0 and d.vf["s0"] == 0.002 ** 2
    assert np.isclose(d.vf["g"], 0.01 / 0.002 ** 2, rtol=1e-12) and np.isclose(d.vf["inv_lambda_min"], 1 / 0.95)
    ys = np.random.default_rng(7).standard_normal(600) * 0.002
    ys[300:340] *= 40.0                     # a change: the residual 32 dB above the noise
    used = []
    real_update = refmod.bierman_update
    monkeypatch.setattr(refmod, "bierman_update", lambda U, Dd, phi, inv, dmax: (used.append(inv), real_update(U, Dd, phi, inv, dmax))[1])
    reg = Regulator(D.coefficients(d), "float32")
    a, g = float(np.float32(d.vf["a"])), float(np.float32(d.vf["g"]))
    lo, hi = float(np.float32(1 / d.forgetting)), float(np.float32(d.vf["inv_lambda_min"]))
    s_oracle = float(np.float32(d.vf["s0"]))
    expect = []
    for y in ys:
        y32 = float(np.float32(y))
        s_oracle = _f32(s_oracle + _f32(a * _f32(_f32(y32 * y32) - s_oracle)))
        n = len(used)
        reg.update(y)
        assert bits(reg.state()["vf_s"][0]) == bits(np.float32(s_oracle))
        if len(used) > n:                   # this sample adapted
            expect.append(min(max(_f32(1.0 + _f32(s_oracle * g)), lo), hi))
    assert len(used) == len(expect) > 400
    assert [bits(np.float32(u)) for u in used] == [bits(np.float32(e)) for e in expect]
    assert max(expect) == hi and expect.count(lo) > 200   # both clips are reached
    # lambda_min = lambda: the clip makes every update use 1/lambda, the same bits as without
    same = D.load_design("strut", {"adaptation.forgetting_min": 0.99})
    const = D.load_design("strut", {"adaptation.forgetting_min": None})
    assert const.vf is None
    runs = {}
    for key, dd in (("same", same), ("const", const), ("vf", d)):
        r = Regulator(D.coefficients(dd), "float32")
        runs[key] = np.array([(r.update(y), r.theta.copy())[1] for y in ys])
    assert np.array_equal(bits(runs["same"]), bits(runs["const"]))
    assert not np.array_equal(bits(runs["vf"]), bits(runs["const"]))
