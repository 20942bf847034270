"""Plant models: the built-in strut's physics, the GIPSA data, user model formats."""
import os
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.signal

from ykgen.design import plant, models, realization
from ykgen.errors import YkgenError

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "gipsa_active_suspension.toml"


def test_strut_modes_where_the_paper_puts_them():
    p = plant.strut()
    f = p.notes["suspension_mode_hz"]
    assert 20 <= f <= 60
    i = p.notes["mechanical_modes_hz"].index(f)
    assert p.notes["mechanical_damping"][i] < 0.05  # lightly damped: passive isolation amplifies
    structural = [m for m in p.notes["mechanical_modes_hz"] if m > f]
    assert len(structural) >= 2 and min(structural) > 150
    # the primary path amplifies at the suspension mode (above its low-frequency level)
    g = np.abs(p.primary.freqresp([5.0, f]))
    assert g[1] > 3 * g[0]


def test_strut_is_zoh_discretized_and_strictly_proper():
    p = plant.strut()
    assert p.fs == 2000.0
    assert np.max(np.abs(p.secondary.poles())) < 1
    # strictly proper by construction (no D); the DC gain of force on a free payload is ~0
    assert abs(p.secondary.freqresp(0.0)[0]) < 1e-6 * np.max(np.abs(p.secondary.freqresp(np.linspace(1, 999, 500))))


def test_gipsa_facts_from_the_data_file():
    p = plant.gipsa()
    assert p.fs == 800.0
    assert abs(np.max(np.abs(p.secondary.poles())) - 0.9949) < 1e-4
    assert abs(np.max(np.abs(p.primary.poles())) - 0.9981) < 1e-4
    num = np.array(plant.tomllib.loads(plant._resource_text("ykgen.data", "gipsa_active_suspension.toml"))["secondary"]["num"])
    z = np.roots(np.trim_zeros(num, "f"))
    assert np.sum(np.abs(z) > 1 + 1e-9) == 9
    assert np.sum(np.abs(z - 1) < 1e-3) == 2
    # the model's frequency response equals the polynomials' (freqz), so tf2ss lost nothing
    data = plant.tomllib.loads(plant._resource_text("ykgen.data", "gipsa_active_suspension.toml"))
    w, h = scipy.signal.freqz(data["secondary"]["num"], data["secondary"]["den"], worN=np.linspace(0.01, 3.1, 50))
    np.testing.assert_allclose(p.secondary.freqresp(w / (2 * np.pi) * 800.0), h, rtol=1e-7, atol=1e-10)


@pytest.mark.skipif(not SHARED.exists() and not os.environ.get("YKGEN_REQUIRE_SHARED"),
                    reason="shared/ is not beside the checkout (.ci/run requires it)")
def test_packaged_gipsa_copy_is_verbatim():
    assert plant._resource_text("ykgen.data", "gipsa_active_suspension.toml") == SHARED.read_text()


def test_modal_realization_preserves_the_response():
    for p in (plant.strut(), plant.gipsa()):
        s = p.secondary
        m = realization.modal_form(s.A, [s.B])
        s2 = plant.StateSpace(m.A, m.to_modal(s.B), m.from_modal(s.C), s.dt)
        f = np.linspace(1, 0.5 * p.fs - 1, 300)
        np.testing.assert_allclose(s2.freqresp(f), s.freqresp(f), rtol=1e-7, atol=1e-12)
    # GIPSA's three poles at the origin (more numerator than denominator terms) form one
    # Jordan block: a small dense block in the modal form.
    assert realization.modal_form(plant.gipsa().secondary.A, [plant.gipsa().secondary.B]).n_dense == 3


def _user_sys():
    A = np.array([[0.9, 0.2], [-0.2, 0.9]])
    return A, np.array([1.0, 0.0]), np.array([0.0, 0.5]), 1e-3


def test_user_models_npz_mat_control_inline(tmp_path):
    import control
    A, B, C, dt = _user_sys()
    ref = plant.StateSpace(A, B, C, dt)
    f = np.array([1.0, 50.0, 200.0])
    np.savez(tmp_path / "m.npz", A=A, B=B.reshape(-1, 1), C=C.reshape(1, -1), D=0.0, dt=dt)
    scipy.io.savemat(tmp_path / "m.mat", {"A": A, "B": B.reshape(-1, 1), "C": C.reshape(1, -1), "Ts": dt})
    num, den = [0.0, 0.5, -0.3], [1.0, -1.2, 0.5]
    scipy.io.savemat(tmp_path / "tf.mat", {"B": np.array([num]), "A": np.array([den]), "Ts": dt})
    for src in ({"file": "m.npz"}, {"file": "m.mat"}):
        m = models.from_source(src, "secondary", base_dir=tmp_path)
        np.testing.assert_allclose(m.freqresp(f), ref.freqresp(f), rtol=1e-12)
    m = models.from_source({"file": "tf.mat"}, "secondary", base_dir=tmp_path)
    _, h = scipy.signal.freqz(num, den, worN=2 * np.pi * f * dt)
    np.testing.assert_allclose(m.freqresp(f), h, rtol=1e-10)
    m = models.from_source({"num": num, "den": den, "sample_rate_hz": 1 / dt}, "secondary")
    np.testing.assert_allclose(m.freqresp(f), h, rtol=1e-10)
    sys = control.ss(A, B.reshape(-1, 1), C.reshape(1, -1), 0, dt)
    np.testing.assert_allclose(models.from_control(sys).freqresp(f), ref.freqresp(f), rtol=1e-12)
    np.testing.assert_allclose(models.from_control(control.tf(sys)).freqresp(f), ref.freqresp(f), rtol=1e-9)


@pytest.mark.parametrize("kw,msg", [
    (dict(D=0.3), "direct feedthrough"),
    (dict(B=np.ones(3)), "B must be 2x1"),
    (dict(C=np.array([0.0, np.nan])), "non-finite"),
    (dict(dt=0.0), "sampling period"),
])
def test_bad_models(kw, msg):
    A, B, C, dt = _user_sys()
    args = dict(A=A, B=B, C=C, D=0.0, dt=dt)
    args.update(kw)
    with pytest.raises(YkgenError, match=msg):
        plant.from_ss(**args)


def test_feedthrough_with_computational_delay():
    A, B, C, dt = _user_sys()
    m = plant.from_ss(A, B, C, 0.3, dt, delay=True)
    ref = plant.StateSpace(A, B, C, dt)
    f = np.array([3.0, 80.0])
    z = np.exp(2j * np.pi * f * dt)
    np.testing.assert_allclose(m.freqresp(f), (ref.freqresp(f) + 0.3) / z, rtol=1e-12)


def test_perturbed_plant_shifts_the_modes():
    p = plant.strut()
    q = plant.perturbed(p.secondary, 1.1)
    f = np.linspace(30, 55, 2501)
    f0 = f[np.argmax(np.abs(p.secondary.freqresp(f)))]
    f1 = np.linspace(33, 60, 2701)[np.argmax(np.abs(q.freqresp(np.linspace(33, 60, 2701))))]
    assert abs(f1 / f0 - 1.1) < 0.01
    assert plant.perturbed(p.secondary, 1.0) is p.secondary


def test_design_from_python_control_objects():
    import control
    from ykgen.design import assembly as D
    G = control.tf([0.0, 0.5, 0.2], [1.0, -1.6, 0.8], 1e-3)
    d = D.from_model(G, overrides={"youla.tones_hz": [40.0], "youla.n_q": 4})
    f = np.array([10.0, 40.0])
    np.testing.assert_allclose(d.G.freqresp(f), np.ravel(G(np.exp(2j * np.pi * f * 1e-3))), rtol=1e-9)
    assert d.basis.n_q == 4 and d.plant.fs == 1000.0


def test_a_damping_perturbation_is_the_physical_one_on_the_strut():
    """plant.perturbed moves the lightly damped poles and keeps the zeros: against the strut
    rebuilt from its physical parameters with the spring's, rod's and piezo's damping ratios
    scaled, within 2.3 dB (docs/simulation.md) everywhere but around the 1.27 Hz rope
    pendulum, whose damping those parameters do not scale and the rule does."""
    from ykgen.design import plant as P
    G = P.strut().secondary
    f = np.geomspace(0.05, 999.0, 800)
    away = (f < 0.5) | (f > 3.0)
    for scale in (0.5, 2.0):
        phys = P.strut({k: P.STRUT_PARAMETERS[k][0] * scale
                        for k in ("spring_damping_ratio", "rod_damping_ratio", "piezo_damping_ratio")}).secondary
        dev = np.abs(20 * np.log10(np.abs(P.perturbed(G, 1.0, scale).freqresp(f)) / np.abs(phys.freqresp(f))))
        assert dev[away].max() < 2.3, (scale, dev[away].max())
        # and the model did move: the physical change is several dB at the suspension mode
        nominal = np.abs(20 * np.log10(np.abs(G.freqresp(f)) / np.abs(phys.freqresp(f))))
        assert nominal[away].max() > 3.0


def test_conditioned_keeps_a_modal_form_as_close_as_the_models_own_rounding():
    """The family's badly scaled state space of seed 13: its eigenvectors have a condition
    number near 1e11, so its modal form agrees with it only to about 1e-3, yet no closer than
    one rounding of its own A moves it. The modal form is kept (block diagonal), not the
    balanced fallback, and its response is the model's to that accuracy."""
    from ykgen.design.plant import conditioned, random_family, rounding_sensitivity, frequency_response
    _, ss, _, fs = random_family(13)
    c = conditioned(ss)
    off = c.A.copy()
    for k in range(0, c.n - 1, 2):
        off[k:k + 2, k:k + 2] = 0.0
    off[np.diag_indices(c.n)] = 0.0
    assert not off.any()
    z = np.exp(2j * np.pi * np.geomspace(1.0, 0.5 * fs, 300) / fs)
    g = frequency_response(ss.A, ss.B.reshape(-1, 1), ss.C.reshape(1, -1), z)[:, 0, 0]
    gc = frequency_response(c.A, c.B.reshape(-1, 1), c.C.reshape(1, -1), z)[:, 0, 0]
    dev = np.max(np.abs(g - gc)) / np.max(np.abs(g))
    assert 1e-6 < dev <= 4 * rounding_sensitivity(ss)


def test_a_really_unstable_low_order_transfer_function_is_not_blamed_on_its_polynomial():
    """(z - 1.1)^2: one rounding of its coefficients keeps its roots outside the unit circle,
    so the message is the plain one, without the hint about the polynomial."""
    den = np.poly([1.1, 1.1])
    with pytest.raises(YkgenError) as e:
        plant.from_tf([0.0, 1.0], den, 1e-3)
    assert "outside the unit circle" in str(e.value) and "rounding" not in str(e.value)


def test_a_modal_part_is_judged_by_its_response_not_by_its_coordinates():
    """GIPSA with a weak central loop: its T12 filter's modal form, mapped back, is 1.3e-7
    (relative) off the filter's state matrix, past modal_form's 1e-7, which used to refuse it;
    its response from the plant input to the output is what the regulator computes, and that
    agrees with the dense filter's to 1e-6 of its peak."""
    from ykgen.design import assembly as D
    from ykgen.design.plant import dense_response
    d = D.load_design("gipsa", overrides={"central.control_weight": 0.3})
    A = d.A_cl
    Am = D.linear_matrix(D.coefficients(d)["t12"])
    with pytest.raises(YkgenError, match="reconstruction error"):
        realization.modal_form(A, [d.G.B])          # the coordinates alone: refused
    c = D.coefficients(d)
    z = np.exp(1j * np.linspace(0.0, np.pi, 2000))
    h = dense_response(A, d.G.B.reshape(-1, 1), d.G.C.reshape(1, -1), z)[:, 0, 0]
    hm = dense_response(Am, np.asarray(c["t12_B"]).reshape(-1, 1), np.asarray(c["t12_C"]).reshape(1, -1), z)[:, 0, 0]
    assert c["t12"]["kind"] == "modal"
    assert np.max(np.abs(hm - h)) < 1e-6 * np.max(np.abs(h))
