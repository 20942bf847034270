"""Soak: 10 million samples of the compiled step with randomly scheduled faults
(tests/c/soak.c), and the theta-bound safeguard, bit for bit against the reference."""
import subprocess
from pathlib import Path

from ykgen import design as D, emit, verify as V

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
    from ykgen import simulate as S
    from ykgen.reference import Regulator
    ffi, lib, dm = V.build(out, d.name)
    ref = Regulator(D.coefficients(d), d.precision)
    rep = V.Report(d.precision)
    ls = V.Lockstep(V.CRegulator(ffi, lib, dm, d.name, d.precision), ref, rep, "scenario case1")
    S.run(d, S.scenario(d, "case1"), regulator=ref, on_sample=ls.step)
    ls.finish()
    assert rep.ok, rep.mismatch
    assert ref.n_resets > 0 and ref.status & 0x4
