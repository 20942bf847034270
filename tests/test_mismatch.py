"""ykgen robustness: the map of where the loop holds on a true plant that differs from the
design model, checked row by row against an independent assembly of the loop."""
import numpy as np
from ykgen.design import assembly as D
from ykgen.analysis import mismatch, simulate as S
from ykgen.cli import main


def _central_radius_by_python_control(d, G):
    """The central loop (Q = 0) on the true plant G, assembled by python-control from the LQG
    controller (not the J-block interconnection ykgen uses), with Q's own poles beside it."""
    import control
    c = d.central
    Ak = c.Atil + np.outer(c.Btil, c.F) - np.outer(c.Lp, c.Ctil)
    K = control.ss(Ak, c.Lp.reshape(-1, 1), c.F.reshape(1, -1), 0.0, d.G.dt)
    P = control.ss(G.A, G.B.reshape(-1, 1), G.C.reshape(1, -1), 0.0, G.dt)
    loop = control.feedback(P, K, sign=1)
    q = np.concatenate([np.linalg.eigvals(d.Fz.A),
                        np.roots([1.0, d.basis.kautz_b * (d.basis.kautz_c - 1), -d.basis.kautz_c])])
    return max(float(np.max(np.abs(loop.poles()))), float(np.max(np.abs(q))))


def test_the_map_against_an_independent_loop(figure_source):
    _, doc = figure_source("robustness-strut")
    rows = {(r["mismatch"], r["value"]): r for r in doc["rows"]}
    d = D.load_design("strut")
    base = S.scenario(d, "case1")
    for kind, value, apply in mismatch.mismatches(d):
        if (kind, value) not in {("gain", 2.0), ("delay", 2), ("frequency", 0.9), ("damping", 0.3)}:
            continue
        sc = S.scenario(d, "case1")
        sc.mismatch = dict(base.mismatch)
        apply(sc)
        r = rows[(kind, value)]
        assert abs(r["central_radius"] - _central_radius_by_python_control(d, S.true_secondary(d, sc))) < 1e-9
        assert r["holds"] == (r["central_radius"] < 1 and r["frozen_radius"] < 1)
    assert doc["thetas"] > 50
    assert len(doc["rows"]) == len(mismatch.mismatches(d))


def test_robustness_plot_and_bad_input(tmp_path, capsys, figure_source):
    _, doc = figure_source("robustness-strut")
    mismatch.plot(doc["rows"], tmp_path / "map.png")
    assert (tmp_path / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["robustness", "strut", "--plot", str(tmp_path / "m.txt")]) == 2
    assert "must be a .png file" in capsys.readouterr().err
    theirs = tmp_path / "theirs.png"
    theirs.write_bytes(b"x")
    assert main(["robustness", "strut", "--plot", str(theirs)]) == 2
    assert theirs.read_bytes() == b"x"
