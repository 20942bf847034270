"""The cubic hexapod: its model against independent computations, the design-time check of the
coupled loop, the channels against the single strut bit for bit, the platform C unit against
the reference, and bad platforms."""
import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ykgen import config as cfgmod
from ykgen.design import assembly as D
from ykgen.design import plant as plantmod
from ykgen.design import youla
from ykgen.cli import main
from ykgen.platform import codegen, hexapod, multi, proof
from ykgen.platform import run as prun
from ykgen.analysis import simulate as sim
from ykgen.codegen.verify import compiled


def platform_cfg(**hexapod_keys):
    raw = cfgmod.tomllib.loads(D.example_text("hexapod"))
    raw["hexapod"].update(hexapod_keys)
    return cfgmod.validate(raw, "test")


def hexapod_table(**keys):
    return platform_cfg(**keys)["hexapod"]


@pytest.fixture(scope="module")
def nominal():
    return multi.build(platform_cfg())


# -- the model --------------------------------------------------------------------------------

def _lengths(base, top, q):
    """The exact strut lengths with the payload moved rigidly by q = [translation, rotation
    vector] about the origin."""
    R = Rotation.from_rotvec(q[3:]).as_matrix()
    return np.linalg.norm(top @ R.T + q[:3] - base, axis=1)


def test_jacobian_is_the_derivative_of_the_exact_strut_lengths():
    base, top = hexapod.cubic_joints(0.1)
    com = np.array([0.01, -0.02, 0.03])
    J = hexapod.jacobian(base, top, com)
    h = 1e-7
    fd = np.zeros((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        # about the centre of mass: shift, rotate, shift back
        def L(q):
            R = Rotation.from_rotvec(q[3:]).as_matrix()
            p = (top - com) @ R.T + com + q[:3]
            return np.linalg.norm(p - base, axis=1)
        fd[:, j] = (L(e) - L(-e)) / (2 * h)
    assert np.max(np.abs(fd - J)) < 1e-7


def test_cubic_geometry_struts_orthogonal_and_stiffness_decoupled():
    base, top = hexapod.cubic_joints(0.1)
    s = (top - base) / np.linalg.norm(top - base, axis=1, keepdims=True)
    for i in range(6):
        assert abs(s[i] @ s[(i + 1) % 6]) < 1e-12   # adjacent struts orthogonal
    # the stiffness of six unit struts, k J^T J, from the Hessian of the exact potential energy
    # 1/2 sum (L(q) - L0)^2 by finite differences: diag(2, 2, 2, a^2/2, a^2/2, 2 a^2)
    L0 = _lengths(base, top, np.zeros(6))
    h = 1e-5

    def energy(q):
        return 0.5 * np.sum((_lengths(base, top, q) - L0) ** 2)
    H = np.zeros((6, 6))
    for i in range(6):
        for j in range(6):
            ei, ej = np.eye(6)[i] * h, np.eye(6)[j] * h
            H[i, j] = (energy(ei + ej) - energy(ei - ej) - energy(ej - ei) + energy(-ei - ej)) / (4 * h * h)
    a = 0.1
    assert np.allclose(H, np.diag([2, 2, 2, a * a / 2, a * a / 2, 2 * a * a]), atol=1e-6)
    J = hexapod.jacobian(base, top, np.zeros(3))
    assert np.allclose(J.T @ J, H, atol=1e-6)


def test_payload_modes_on_passive_struts():
    """The six rigid-body modes of the payload on the struts, from the full model with the base
    clamped (a huge base) and the struts' inner masses negligible, against the formulas of a
    rigid body on six axial springs in the cubic configuration: translation sqrt(2 k / M),
    tilt sqrt(k a^2 / (2 Ixx)), torsion sqrt(2 k a^2 / Izz) (k the three elements in series;
    the struts undamped)."""
    a, M = 0.1, 4.0
    base, top = hexapod.cubic_joints(a)
    I = np.diag([0.013, 0.017, 0.025])
    struts = []
    for _ in range(6):
        p = dict(plantmod.STRUT_PARAMETERS)
        p["flange_mass_kg"] = (1e-7, "")
        p["actuator_mass_kg"] = (1e-7, "")
        for z in ("spring_damping_ratio", "rod_damping_ratio", "piezo_damping_ratio"):
            p[z] = (0.0, "")   # undamped: the model's |poles| are then the natural frequencies
        struts.append(p)
    v = {k: x for k, (x, _) in struts[0].items()}
    k = 1 / (1 / v["piezo_stiffness_N_per_m"] + 1 / v["spring_stiffness_N_per_m"] + 1 / v["rod_stiffness_N_per_m"])
    Mp = hexapod.body_mass_matrix(M, I, np.zeros(3), np.zeros(3))
    Mb = hexapod.body_mass_matrix(1e9, np.eye(3) * 1e9, np.zeros(3), np.zeros(3))
    hx = hexapod.assemble(base, top, np.zeros(3), Mp, Mb, struts)
    model = np.array(sorted(f for f in hx.notes["mechanical_modes_hz"] if 5 < f < 100))
    w = np.sqrt([2 * k / M] * 3 + [k * a * a / (2 * I[0, 0]), k * a * a / (2 * I[1, 1]), 2 * k * a * a / I[2, 2]])
    assert len(model) == 6
    assert np.allclose(model, np.sort(w / (2 * np.pi)), rtol=1e-4)
    assert np.allclose(np.sort(hexapod.passive_modes(hx.J, Mp, k)), np.sort(w / (2 * np.pi)), rtol=1e-9)


def test_without_coupling_each_strut_is_the_single_strut():
    hx = hexapod.build(hexapod_table(coupling_scale=0.0))
    assert hx.coupling() < 1e-12
    f = np.array([1.0, 10.0, 35.0, 41.0, 70.0, 105.0, 400.0, 650.0])
    for i in range(6):
        single = plantmod.strut({k: v for k, (v, _) in hexapod.strut_parameters(hx, i).items()})
        g0 = single.secondary.freqresp(f)
        assert np.max(np.abs(hexapod.single_path(hx, i).freqresp(f) - g0) / np.abs(g0)) < 1e-7
        for j in range(6):
            if j != i:
                assert np.max(np.abs(hexapod.single_path(hx, i, j).freqresp(f))) < 1e-12 * np.max(np.abs(g0))


def test_the_coupling_grows_with_its_scale_and_splits_the_modes():
    idx = [hexapod.build(hexapod_table(coupling_scale=k)).coupling() for k in (0.0, 0.5, 1.0, 2.0)]
    assert idx[0] < 1e-12 and np.allclose(idx[1:], [0.5 * idx[2], idx[2], 2 * idx[2]])
    m, _, _ = hexapod.modes(hexapod.build(hexapod_table()))
    # the flat payload: five modes carry 2 kg, torsion 1 kg (Izz = M a^2 / 2, not M a^2)
    assert np.allclose(sorted(m), [1.0] + [2.0] * 5)


# -- the design-time check ------------------------------------------------------------------

def test_controller_closed_on_one_strut_gives_the_frozen_loop(nominal):
    """multi.controller's loop on a single strut has the poles of youla.frozen_loop (two
    independent constructions of the same loop)."""
    d = nominal.channels[0]
    for th in (np.zeros(d.basis.n_q), d.theta_star):
        A, B, C = multi.controller(d, th)
        G = d.G
        Acl = np.block([[G.A, np.outer(G.B, C)], [np.outer(B, G.C), A]])
        r = np.max(np.abs(np.linalg.eigvals(Acl)))
        assert abs(r - youla.frozen_loop_radius(G, d.central, d.basis, d.Fz, th)) < 1e-9


def test_modal_design_decouples_the_identical_struts_exactly(nominal):
    """With identical struts, the coupled loop of the modal design has the poles of its six
    single-mode loops: its largest |pole| is the worst of theirs, at every frozen theta."""
    for name, thetas in multi.theta_sets(nominal):
        coupled = multi.coupled_radius(nominal, thetas)
        single = max(youla.frozen_loop_radius(d.G, d.central, d.basis, d.Fz, th)
                     for d, th in zip(nominal.channels, thetas))
        # the largest poles are the base's six-fold pendulum mode: a repeated eigenvalue, which
        # rounding moves by about sqrt(eps)
        assert abs(coupled - single) < 1e-6, name
    # the same channels without the mix (each mode's regulator on one strut) are not decoupled
    wrong = dataclasses.replace(nominal, mix=None)
    thetas = multi.theta_sets(nominal)[1][1]
    assert multi.coupled_radius(wrong, thetas) > 1.01


def test_a_coupling_that_breaks_the_struts_own_designs_is_caught_at_design_time(figure_source):
    """benchmarks/bench_hexapod.py grows the coupling with the struts' own designs and runs case
    one on the coupled platform: every coupling at which the simulation fails (below 20 dB, or
    the supervisor acting) fails the design-time check, the check fails at a smaller coupling
    than the simulation does, and at twice the payload's coupling the loop diverges."""
    sweep = figure_source("hexapod")[1]["sweep"]
    failed = [r for r in sweep if r["min_strut_suppression_db"] < 20 or r["status"]]
    assert failed and all(not r["check_stable"] for r in failed)
    first_check = min(r["coupling_scale"] for r in sweep if not r["check_stable"])
    assert first_check < min(r["coupling_scale"] for r in failed)
    assert [r for r in sweep if r["coupling_scale"] == 2.0][0]["min_strut_suppression_db"] < 0
    # frozen at the theta each run reached: stable where the run held, unstable where it failed
    # with the adaptation still on (a run that ends in the supervisor's fallback reached
    # theta = 0, the central loop)
    for r in sweep:
        if r not in failed:
            assert r["reached_theta_radius"] < 1, r
        elif not r["status"] & 0x20:
            assert r["reached_theta_radius"] >= 1, r
    # the same, at design time alone: the modal design of that platform holds
    assert not multi.check(multi.build(platform_cfg(coupling_scale=2.0, design_on="each")))[1]
    assert multi.check(multi.build(platform_cfg(coupling_scale=2.0)))[1]
    assert multi.check(multi.build(platform_cfg(coupling_scale=0.5, design_on="each")))[1]


def test_acceptance_on_the_coupled_platform(figure_source):
    """The built-in platform: case one's tones through the base in all six DOF, each strut and
    each payload DOF at least 20 dB down; case two's response within 0.1 s of the single strut's;
    struts spread by +/-5 %: stable and within 3 dB; six channels on Cortex-M4F at 168 MHz within
    20 % of the 2 kHz period, bit-exact there and on the double-precision Cortex-M7."""
    doc = figure_source("hexapod")[1]
    for case in ("case1", "case2"):
        assert doc["nominal"][case]["min_strut_suppression_db"] >= 20
        assert doc["nominal"][case]["min_dof_suppression_db"] >= 20
        assert doc["nominal"][case]["status"] == 0
        assert doc["nominal"][case]["reached_theta_radius"] < 1
    assert doc["case2_response_difference_s"] <= 0.1
    assert doc["spread"]["coupled_stable"] and doc["spread"]["worst_loss_db"] <= 3.0
    size = {r["target"]: r for r in doc["size"]}
    assert size["cortex-m4f"]["period_fraction"] <= 0.20 and size["cortex-m4f"]["clock_hz"] == 168e6
    assert size["cortex-m4f"]["bit_exact"] and size["cortex-m7d"]["bit_exact"]


def test_generate_refuses_a_platform_the_check_fails(tmp_path, capsys):
    f = tmp_path / "hx.toml"
    f.write_text(D.example_text("hexapod").replace('design_on = "modal"', 'design_on = "each"'))
    out = tmp_path / "gen"
    assert main(["generate", str(f), "-o", str(out)]) == 1
    assert "not generated: the coupled loop is unstable" in capsys.readouterr().out
    assert not out.exists()
    assert main(["design", str(f)]) == 1


# -- the channels and the C unit --------------------------------------------------------------

def test_without_coupling_each_channel_runs_bit_identical_to_the_single_strut(tmp_path):
    """The platform unit (C) on the uncoupled platform; each channel's commands against a
    single-strut regulator designed on its own from that strut's model (design.from_model) and
    fed the same measurements."""
    pd = multi.build(platform_cfg(coupling_scale=0.0, design_on="each"))
    assert pd.mix is None
    params = {k: v for k, (v, _) in hexapod.strut_parameters(pd.platform, 0).items()}
    st = plantmod.strut(params)
    raw = cfgmod.tomllib.loads(D.example_text("strut"))
    over = {f"{s}.{k}": v for s, t in raw.items() if isinstance(t, dict) and s != "plant" for k, v in t.items()}
    single = D.from_model(st.secondary, st.primary, over, name="strut 1")
    make_single = compiled(single)
    plat = proof.compiled(pd)()
    ys, us = [], []

    def log(k, y, reg):
        ys.append(np.asarray(y, np.float32).copy())
        us.append(reg.output())
    sc = sim.shortened(prun.scenario(pd, "case1"), 1.5)
    prun.run(pd, sc, regulator=plat, on_sample=log)
    for i in range(6):
        r = make_single()
        mine = np.array([r.output()] + [(r.update(y[i]), r.output())[1] for y in ys[:-1]], np.float32)
        theirs = np.array([plat_u[i] for plat_u in [np.zeros(6, np.float32)] + us[:-1]], np.float32)
        # the first command is before any measurement: both 0
        assert np.array_equal(mine[1:].view(np.uint32), theirs[1:].view(np.uint32)), i
    assert len(ys) == 3000


def test_platform_unit_bit_exact_and_a_changed_mix_is_caught(nominal, tmp_path):
    out = tmp_path / "gen"
    files = codegen.generate(nominal, out)
    assert {"hexapod.h", "hexapod.c", "hexapod_ch0.c", "hexapod_ch1.c", "hexapod.cmake"} <= set(files)
    res = proof.verify_platform(nominal, out, "float32", seconds=0.5, random_runs=1, random_samples=600)
    assert res["ok"], res["mismatch"]
    # one mix coefficient one ulp off: the proof must see it
    src = (out / "hexapod.c").read_text()
    body = src.split("hexapod_mix_in[36] = { ", 1)[1]
    first = body.split(",", 1)[0]
    v = np.float32(float(first.rstrip("f")))
    bumped = np.nextafter(v, np.float32(np.inf), dtype=np.float32)
    (out / "hexapod.c").write_text(src.replace(f"hexapod_mix_in[36] = {{ {first},",
                                               f"hexapod_mix_in[36] = {{ {float(bumped):.9g}f,", 1))
    res = proof.verify_platform(nominal, out, "float32", seconds=0.5, random_runs=0)
    assert not res["ok"] and "differs" in res["mismatch"]


STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Werror",
          "-ffp-contract=off", "-O2"]


@pytest.mark.parametrize("design_on", ["modal", "each"])
def test_platform_unit_compiles_strictly_and_exports_only_its_names(tmp_path, design_on):
    import re
    import subprocess
    pd = multi.build(platform_cfg(design_on=design_on, coupling_scale=0.0 if design_on == "each" else 1.0,
                                  strut_spread=0.05))
    out = tmp_path / "gen"
    codegen.generate(pd, out)
    units = pd.unit_names()
    assert len(units) == 6 if design_on == "each" else len(units) == 2   # spread struts: one unit each
    main = tmp_path / "main.c"
    main.write_text('#include "hexapod.h"\nstatic hexapod_t reg;\nint main(void)\n{\n'
                    '    float u[6], y[6] = {0.01f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};\n'
                    '    hexapod_init(&reg);\n    hexapod_output(&reg, u);\n    hexapod_update(&reg, y);\n'
                    '    return (int)hexapod_status(&reg);\n}\n')
    objs = []
    for src in [main] + [out / f"{u}.c" for u in ["hexapod"] + units]:
        obj = tmp_path / (src.stem + ".o")
        subprocess.run(["gcc", *STRICT, "-I", str(out), "-c", str(src), "-o", str(obj)], check=True)
        objs.append(obj)
    subprocess.run(["gcc", *map(str, objs), "-o", str(tmp_path / "fw")], check=True)
    assert subprocess.run([str(tmp_path / "fw")]).returncode == 0
    for obj in objs[1:]:
        syms = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
        exported = [x.split()[-1] for x in syms.splitlines() if re.match(r"^\S*\s+[A-TV-Z]\s", x)]
        assert exported and all(x.startswith("hexapod_") for x in exported), exported


def test_cli_platform_commands(tmp_path, capsys):
    out = tmp_path / "gen"
    assert main(["generate", "hexapod", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["robustness", "hexapod"]) == 2
    err = capsys.readouterr().err
    assert "takes a single-channel design" in err and "Traceback" not in err
    assert main(["report", "hexapod", "-o", str(tmp_path / "rep"), "--segment-seconds", "0.5"]) == 0
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| 6 |" in md and "| rz |" in md and "UNSTABLE" not in md
    assert {p.name for p in (tmp_path / "rep").glob("*.png")} == {"case1_struts.png", "case1_payload.png",
                                                                "case2_struts.png", "case2_payload.png"}


# -- bad platforms --------------------------------------------------------------------------------

BAD = [
    ('payload_mass_kg = 0.0', "hexapod.payload_mass_kg"),
    ('payload_mass_kg = -3.0', "hexapod.payload_mass_kg"),
    ('payload_inertia_kg_m2 = [0.01, -0.01, 0.01]', "positive definite"),
    ('payload_inertia_kg_m2 = [[0.01, 0.02, 0], [0.0, 0.01, 0], [0, 0, 0.01]]', "symmetric"),
    ('payload_inertia_kg_m2 = [0.001, 0.001, 0.01]', "triangle inequality"),
    ('base_joints_m = [[0,0,0],[1,0,0],[0,1,0],[0,0,1],[1,1,0],[0,1,1]]\n'
     'payload_joints_m = [[0,0,0],[1,0,1],[0,1,1],[0,0,2],[1,1,1],[0,1,2]]', "zero length"),
    ('base_joints_m = [[0,0,0],[1,0,0],[0,1,0],[1,1,0],[2,0,0],[0,2,0]]\n'
     'payload_joints_m = [[0,0,1],[1,0,1],[0,1,1],[1,1,1],[2,0,1],[0,2,1]]', "singular"),
    ('coupling_scale = 5.0', "indefinite"),
    ('disturbance_dof = ["x", "q"]', "unknown degree of freedom"),
    ('base_joints_m = [[0,0,0]]', "six points"),
]


@pytest.mark.parametrize("line,frag", BAD)
def test_bad_platforms_exit_2_with_one_line(tmp_path, capsys, line, frag):
    text = D.example_text("hexapod").replace("[hexapod]\n", "[hexapod]\n" + line + "\n", 1)
    # a key given twice is TOML's own error: drop the example's line of the same key
    key = line.split(" = ")[0]
    lines = text.splitlines()
    first = next(i for i, x in enumerate(lines) if x.startswith(key + " ="))
    lines = [x for i, x in enumerate(lines) if i == first or not x.startswith(key + " =")]
    f = tmp_path / "bad.toml"
    f.write_text("\n".join(lines) + "\n")
    out = tmp_path / "gen"
    code = main(["generate", str(f), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and frag in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()
