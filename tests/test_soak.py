"""Soak: 10 million samples of the compiled step with randomly scheduled faults
(tests/c/soak.c), and the theta-bound safeguard, bit for bit against the reference."""
import subprocess

import pytest
from pathlib import Path

from ykgen.design import assembly as D
from ykgen.codegen import emit, verify as V

HERE = Path(__file__).resolve().parent


def test_soak_ten_million_samples(tmp_path):
    d = D.load_design("strut", {"name": "soak"})
    out = tmp_path / "g"
    emit.generate(d, out)
    exe = tmp_path / "soak"
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-I", str(out), str(HERE / "c" / "soak.c"),
                    str(out / "soak.c"), "-o", str(exe), "-lm"], check=True)
    p = subprocess.run([str(exe), "10000000"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout
    fig = dict(zip(p.stdout.split()[0::2], p.stdout.split()[1::2]))
    assert int(fig["samples"]) == 10_000_000 and int(fig["faults"]) > 100 and int(fig["invalid"]) > 0
    assert float(fig["max_D"]) <= d.d_max
    assert float(fig["max_abs_theta"]) <= d.theta_limit
    print(p.stdout)


def test_theta_bound_restarts_adaptation_bit_exactly(tmp_path):
    """A deliberately tight theta limit: the reference and the C restart together."""
    d = D.load_design("strut", {"name": "tb", "safety.theta_limit": 0.5})
    out = tmp_path / "g"
    emit.generate(d, out)
    from ykgen.analysis import simulate as S
    from ykgen.codegen.reference import Regulator
    ffi, lib, dm = V.build(out, d.name)
    ref = Regulator(D.coefficients(d), d.precision)
    rep = V.Report(d.precision)
    ls = V.Lockstep(V.CRegulator(ffi, lib, dm, d.name, d.precision), ref, rep, "scenario case1")
    S.run(d, S.scenario(d, "case1"), regulator=ref, on_sample=ls.step)
    ls.finish()
    assert rep.ok, rep.mismatch
    assert ref.n_resets > 0 and ref.status & 0x4


def _plant_header(G):
    """The design model as C (double, %.17g: the same numbers), for the closed-loop soak."""
    def row(v):
        return "{" + ", ".join(f"{float(a):.17g}" for a in v) + "}"
    n = G.n
    return "\n".join([
        f"#define PLANT_N {n}",
        f"static const double plant_A[{n}][{n}] = {{{', '.join(row(r) for r in G.A)}}};",
        f"static const double plant_B[{n}] = {row(G.B)};",
        f"static const double plant_C[{n}] = {row(G.C)};",
        "static double plant_y(const double *x) { double acc = 0.0; int i; "
        "for (i = 0; i < PLANT_N; ++i) acc += plant_C[i] * x[i]; return acc; }",
        "#define PLANT_C_X(x) plant_y(x)", ""])


@pytest.mark.parametrize("precision", ["float32", "q31"])
def test_closed_loop_soak_ten_million_samples_without_a_supervisor_step(tmp_path, precision):
    """10 million samples in closed loop on the design model with invalid measurements, abrupt
    changes of the tones and long silences, but no plant fault (tests/c/soak_loop.c): every
    state finite, the invalid measurements counted, and the supervisor takes no step; in q31,
    no word clipped beyond the spikes' own (the measurement's saturation is not a clip)."""
    d = D.load_design("strut", {"name": "soak", "precision": precision})
    out = tmp_path / "g"
    emit.generate(d, out)
    (tmp_path / "plant.h").write_text(_plant_header(d.G))
    exe = tmp_path / "soak_loop"
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-I", str(out), "-I", str(tmp_path),
                    str(HERE / "c" / "soak_loop.c"), str(out / "soak.c"), "-o", str(exe), "-lm"], check=True)
    p = subprocess.run([str(exe), "10000000"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout
    fig = dict(zip(p.stdout.split()[0::2], p.stdout.split()[1::2]))
    assert int(fig["samples"]) == 10_000_000 and int(fig["faults"]) > 50 and int(fig["invalid"]) > 0
    assert int(fig["supervisor_steps"]) == 0 and int(fig["status"], 16) & 0x38 == 0, p.stdout
    # and the regulator did its work: the residual well below the disturbance (about 3 % of
    # the samples are in a fault with the command at 0, which alone bounds this near -15 dB)
    assert float(fig["residual_over_disturbance_db"]) < -10, p.stdout
    assert int(fig["theta_resets"]) == 0 and int(fig["clipped_words"]) == 0, p.stdout
    print(p.stdout)
