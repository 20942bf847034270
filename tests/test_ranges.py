"""The range analysis (ykgen ranges): its l1 norms against closed forms and worst-case inputs,
its analytic bounds against simulations it did not use, and the formats it gives."""
import numpy as np
import pytest

from ykgen import design as D
from ykgen.analysis import ranges
from ykgen.codegen.reference import Regulator
from ykgen.cli import main


def test_l1_of_a_first_order_system_is_its_closed_form():
    for a in (0.5, -0.9, 0.99):
        got = ranges.l1_rows(np.array([[a]]), np.array([1.0]))[0, 0]
        assert abs(got - 1 / (1 - abs(a))) < 1e-9 / (1 - abs(a))


def test_l1_is_reached_by_the_worst_input():
    """A lightly damped pair: the input of the impulse response's signs, reversed, drives the
    output to its l1 norm (the bound is the gain, not just a bound)."""
    r, w = 0.995, 2 * np.pi * 40 / 2000
    A = r * np.array([[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]])
    B, C = np.array([1.0, 0.0]), np.array([0.3, 0.7])
    bound = ranges.l1_rows_impulse(A, B, C)[0]
    n = 20000
    h = np.empty(n)
    x = B.copy()
    for k in range(n):
        h[k] = C @ x
        x = A @ x
    u = np.sign(h[::-1])
    x = np.zeros(2)
    for k in range(n):
        x = A @ x + B * u[k]
    # the output one step on is sum_k h_k u_(n-1-k) = sum |h_k|
    assert abs(C @ x - bound) < 1e-9 * bound


def test_fixed_formats():
    assert ranges.fixed_format(10.0) == (4, 27)
    assert ranges.fixed_format(16.0) == (5, 26)      # 16 needs the fifth bit
    assert ranges.fixed_format(0.3) == (-1, 32)


@pytest.fixture(scope="module")
def strut_bounds():
    d = D.load_design("strut")
    return d, ranges.analytic(D.coefficients(d))


def _drive(d, ys):
    reg = Regulator(D.coefficients(d), "float64")
    peak = {k: 0.0 for k in ranges.READ if ranges.READ[k] is not None}
    for y in ys:
        reg.update(y)
        for k in peak:
            v = np.abs(np.asarray(ranges.READ[k](reg), float))
            if v.size:
                peak[k] = max(peak[k], float(np.max(v)))
    return peak


def test_analytic_bounds_hold_on_sequences_the_analysis_did_not_use(strut_bounds):
    """Chirps and two-level sequences at the measurement limit, and a constant at it: every
    signal with an analytic bound stays within it."""
    d, bound = strut_bounds
    ymax, fs = d.measurement_limit, d.plant.fs
    t = np.arange(6000) / fs
    seqs = [ymax * np.sin(2 * np.pi * (5 + 95 * t / t[-1]) * t),
            ymax * np.sign(np.sin(2 * np.pi * 41.0 * t)),
            np.full(3000, ymax)]
    for ys in seqs:
        peak = _drive(d, ys)
        for k, v in peak.items():
            if k in bound:
                assert v <= bound[k] * (1 + 1e-9), (k, v, bound[k])


def test_the_report_and_its_formats(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["ranges", "strut", "--scenario", "case1", "--seconds", "0.5", "--json", str(out)]) == 0
    import json
    doc = json.loads(out.read_text())
    rows = {r["signal"]: r for r in doc["signals"]}
    # each format holds its bound and not twice it
    for r in rows.values():
        assert 2.0 ** r["integer_bits"] >= r["bound"] > 2.0 ** (r["integer_bits"] - 1) or r["bound"] == 0
        assert r["integer_bits"] + r["fraction_bits"] == 31
        if r["analytic"] is not None:
            assert r["simulated"] <= r["analytic"] * (1 + 1e-9), r
    assert rows["y"]["format"] == "Q4.27" and not rows["y"]["saturation_possible"]
    assert rows["U"]["analytic"] is None and rows["U"]["saturation_possible"]
    assert "| theta | 50 |" in capsys.readouterr().out
    assert main(["ranges", "strut", "--scenario", "case9"]) == 2
