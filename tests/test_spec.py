"""Issue 5's benchmark-grade specification on the real GIPSA plant (ykgen/spec.py): tone sets
and step sequences that neither the design (60/75/90 Hz) nor the benchmark script
(benchmarks/bench_gipsa_spec.py) uses, and the perturbed plants within the tolerance that
docs/report.md states."""
import functools

import pytest

from ykgen.design import assembly as D
from ykgen.analysis import spec
from ykgen.codegen import verify as V

UNSEEN = [[[53.0]], [[67.0]], [[81.0]], [[92.0]],
          [[52.0, 73.0]], [[58.0, 91.0]], [[64.0, 70.0]],
          [[52.0, 66.0, 93.0]], [[57.0, 71.0, 84.0]],
          [[53.0], [91.0]], [[58.0, 84.0], [66.0, 93.0]], [[51.0, 68.0, 86.0], [56.0, 77.0, 94.0]]]
# (frequency scale, damping scale): the tolerance of docs/report.md, at its edges
PERTURBED = [(0.98, 1.0), (1.01, 1.0), (1.0, 0.3), (1.0, 2.0)]
ROBUST_SEQUENCES = [[[58.0, 84.0], [66.0, 93.0]], [[52.0, 66.0, 93.0]]]


@functools.lru_cache(maxsize=1)
def _design():
    return D.load_design("gipsa")


@functools.lru_cache(maxsize=1)
def _engine():
    """The GIPSA regulator compiled on the host: the reference's bits (tests/test_emit.py
    proves them on GIPSA's scenarios), at a fraction of the reference's time."""
    return V.compiled(_design(), "float32")


def _run(segments, segment_s, fs, ds):
    return spec.run(_design(), segments, segment_s, "float32", fs, ds, make_regulator=_engine())


def _map(jobs):
    return [_run(*j) for j in jobs]


def test_gipsa_meets_the_specification_on_tone_sets_it_was_not_tuned_on():
    results = _map([(s, spec.SEGMENT_S, 1.0, 1.0) for s in UNSEEN])
    failures = []
    for segments, (metrics, stability) in zip(UNSEEN, results):
        assert stability["stable"], (segments, stability)
        assert len(metrics) == len(segments)
        for tones, m in zip(segments, metrics):
            assert m["tones_hz"] == tones
            bad = spec.verdict(m)
            if bad:
                failures.append((tones, bad))
    assert not failures


def test_the_tolerance_tested_is_the_one_the_pages_state():
    import re
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    page = (root / "docs" / "report.md").read_text()
    f = re.search(r"modal frequencies .*?\*\*x([\d.]+) to x([\d.]+)\*\*", page, re.S)
    d = re.search(r"modal dampings: \*\*x([\d.]+) to x([\d.]+)\*\*", page)
    stated = [(float(f[1]), 1.0), (float(f[2]), 1.0), (1.0, float(d[1])), (1.0, float(d[2]))]
    assert stated == PERTURBED
    readme = " ".join((root / "README.md").read_text().split())
    assert (f"frequencies scaled by x{f[1]} to x{f[2]} and the modal dampings by x{d[1]} to x{d[2]}"
            in readme)


def test_gipsa_stays_stable_within_the_stated_model_tolerance():
    jobs = [(s, 6.0, fs, ds) for s in ROBUST_SEQUENCES for fs, ds in PERTURBED]
    for (segments, _, fs, ds), (metrics, stability) in zip(jobs, _map(jobs)):
        assert stability["stable"], (segments, fs, ds, stability)
        # stable and still regulating: every tone of the last segment well below open loop
        assert metrics[-1]["min_tone_suppression_db"] > 20.0, (segments, fs, ds, metrics[-1])


def test_the_stability_judge_sees_an_unstable_loop():
    """With every modal frequency 3 or 4 % low the adaptive loop on GIPSA fails (docs/report.md):
    each half of the judge must be able to say so, or the tolerance test above proves nothing.
    At x0.96 the command saturates; at x0.97 the residual stays below open loop but bursts,
    and the loop with theta frozen there is unstable."""
    # the loop as it is without its supervisor, which is there to catch exactly this
    d = D.load_design("gipsa", {"supervisor.enabled": False})
    _, sat = spec.run(d, [[55.0, 80.0], [60.0, 90.0]], 6.0, "float32", 0.96, 1.0)
    assert not sat["simulated"] and not sat["stable"]
    _, burst = spec.run(d, [[55.0, 80.0], [60.0, 90.0]], 6.0, "float32", 0.97, 1.0)
    assert burst["simulated"] and burst["frozen_radius"] > 1.0 and not burst["stable"]


def test_frozen_loop_on_the_design_model_is_the_central_loop_and_q():
    """On the design model T22 = 0, so the frozen loop's poles are those of the interconnection
    and of Q alone, whatever theta: the radius is the larger of the two radii."""
    import numpy as np
    from ykgen.design import youla

    d = D.load_design("gipsa")
    A, _, _, _ = youla.interconnection(d.G, d.central)
    th = 3.0 * np.random.default_rng(5).standard_normal(d.basis.n_q)
    Aq = youla.q_state_space(d.basis, d.Fz, th)[0]
    expect = max(np.abs(np.linalg.eigvals(A)).max(), np.abs(np.linalg.eigvals(Aq)).max())
    got = youla.frozen_loop_radius(d.G, d.central, d.basis, d.Fz, th)
    assert abs(got - expect) < 1e-9


@pytest.mark.parametrize("tones,supp,amp,resp,expect", [
    ([60.0], 40.0, 6.0, 2.0, []),
    ([60.0], 39.9, 6.0, 2.0, ["suppression"]),
    ([60.0], 45.0, 6.1, 2.0, ["amplification"]),
    ([60.0, 70.0], 45.0, 6.9, 2.0, []),
    ([60.0, 70.0, 80.0], 45.0, 9.1, 2.5, ["amplification", "response"]),
])
def test_verdict_applies_the_limits_by_number_of_tones(tones, supp, amp, resp, expect):
    m = {"tones_hz": tones, "min_tone_suppression_db": supp, "max_amplification_db": amp,
         "response_time_s": resp}
    assert [b.split()[0] for b in spec.verdict(m)] == expect


@pytest.mark.parametrize("scale", [1.0, 0.96])
def test_frozen_loop_radius_is_the_regulators_growth_rate(monkeypatch, scale):
    """youla.frozen_loop_radius against the reference regulator itself (float64, the RLS
    update replaced by a zero gain so that theta stays at theta*, no saturation) running
    the true plant after a kick: the envelope's growth per sample is the radius. Pins the
    sign of the Youla loop's closure, which the design-model test above cannot see."""
    import numpy as np
    from ykgen.codegen import reference as refmod
    from ykgen.design import youla
    from ykgen.design.plant import perturbed

    d = D.load_design("gipsa", {"actuator.saturation": 1e6, "safety.measurement_limit": 1e6,
                                "precision": "float64", "supervisor.enabled": False})
    G = perturbed(d.G, scale)
    radius = youla.frozen_loop_radius(G, d.central, d.basis, d.Fz, d.theta_star)
    monkeypatch.setattr(refmod, "bierman_update", lambda U, Dd, phi, inv, dmax: [0.0] * len(phi))
    reg = refmod.Regulator(D.coefficients(d), "float64")
    reg.theta = np.array(d.theta_star, float)
    x = np.zeros(G.n)
    # long enough for the fastest-growing mode to dominate; short enough that a growth of 1.0046 a
    # sample stays below the measurement limit
    n, win = (8000, 200) if scale == 1.0 else (4000, 100)
    y_log = np.empty(n)
    for k in range(n):
        u = float(reg.output())
        y = float(G.C @ x) + (1e-3 if k < 5 else 0.0)
        y_log[k] = y
        reg.update(y)
        x = G.A @ x + G.B * u
    assert np.array_equal(reg.theta, np.array(d.theta_star, float))
    env = np.log([np.max(np.abs(y_log[i:i + win])) for i in range(n // 2, n, win)])
    growth = float(np.exp(np.polyfit(np.arange(len(env)) * win, env, 1)[0]))
    assert abs(growth - radius) < 2e-4, (growth, radius)
    assert (growth > 1.0) == (scale == 0.96)
