"""The design report: it builds for both built-in plants and for a user plant from a .mat
file; every figure is a valid PNG; the HTML references only files that exist; Table 1 shows
the simulation's own figures; the H-infinity baseline is there (slycot is a test dependency)."""
import json
import re
import struct
import zlib

import numpy as np
import pytest
import scipy.io

from ykgen.design import assembly as D
from ykgen.analysis import report as R, simulate as S

SEG = 1.5  # seconds a segment: the report's content, not its steady-state figures, is tested


def _check_png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    w, h = struct.unpack(">II", data[16:24])
    assert w > 100 and h > 100
    crc = struct.unpack(">I", data[29:33])[0]
    assert crc == zlib.crc32(data[12:29]) & 0xFFFFFFFF   # the IHDR chunk is intact
    assert b"IEND" in data[-12:]


def _check_report(out, doc):
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    refs = re.findall(r'src="([^"]+)"', html)
    assert refs and set(refs) == set(doc["figures"])
    for r in refs:
        assert (out / r).is_file(), r
        _check_png(out / r)
    assert set(re.findall(r"\]\(([^)]+)\)", md)) == set(refs)
    assert not re.search(r'(href|src)="(https?:|/)', html)   # self-contained: nothing outside
    return html


@pytest.fixture(scope="module")
def strut_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "strut"
    d = D.load_design("strut")
    return d, out, R.build(d, out, segment_s=SEG, progress=False)


@pytest.mark.xdist_group("strut_report")
def test_strut_report_files_and_sections(strut_report):
    d, out, doc = strut_report
    html = _check_report(out, doc)
    for title in ("The plant", "The central controller", "Scenario case1", "Scenario case2", "The Q basis",
                  "float32 against float64", "H-infinity baseline"):
        assert title in html, title
    assert set(doc["bases"]) == {"delay", "spaced_delay", "laguerre", "kautz"}
    assert json.loads((out / "report.json").read_text())["design"] == "strut"
    # the fixed-point row: the q31 regulator within 2 dB of float32 on every segment
    assert "float32 / float64 / q31" in html
    for name, p in doc["precisions"].items():
        for a, c in zip(p["float32"]["segments"], p["q31"]["segments"]):
            assert abs(a["attenuation_db"] - c["attenuation_db"]) < 2.0, name


@pytest.mark.xdist_group("strut_report")
def test_table1_equals_the_simulation_metrics(strut_report):
    """The same run outside the report gives the same figures, and the page prints them."""
    d, out, doc = strut_report
    html = (out / "report.html").read_text()
    for name in ("case1", "case2"):
        sc = R._shorten(S.scenario(d, name), SEG)
        m = S.run(d, sc).metrics
        for a, b in zip(m["segments"], doc["scenarios"][name]["segments"]):
            assert a["attenuation_db"] == b["attenuation_db"] and a["sigma_on"] == b["sigma_on"]
            assert f"<td>{a['attenuation_db']:.2f}</td>" in html
            assert f"<td>{a['sigma_on']:.4f}</td>" in html
    assert "<td>0.0077 / 0.1000 / -22.27</td>" in html   # the paper's own figures beside ours


@pytest.mark.xdist_group("strut_report")
def test_hinf_baseline_is_a_stabilizing_design(strut_report):
    d, out, doc = strut_report
    h = doc["hinf"]
    assert h is not None and h["gamma"] > 0
    K, gamma, order, full = R.hinf_baseline(d)
    # the closed loop of the delayed plant and the controller is stable
    G, n = d.G, d.G.n
    Ad = np.zeros((n + 1, n + 1))
    Ad[:n, :n], Ad[:n, n] = G.A, G.B
    Bd, Cd = np.zeros(n + 1), np.concatenate([G.C, [0.0]])
    Bd[n] = 1.0
    Ak, Bk, Ck = np.asarray(K.A), np.asarray(K.B).ravel(), np.asarray(K.C).ravel()
    Dk = float(np.asarray(K.D).ravel()[0])
    m = Ak.shape[0]
    A = np.zeros((n + 1 + m, n + 1 + m))
    A[:n + 1, :n + 1] = Ad - Dk * np.outer(Bd, Cd)
    A[:n + 1, n + 1:] = np.outer(Bd, Ck)
    A[n + 1:, :n + 1] = -np.outer(Bk, Cd)
    A[n + 1:, n + 1:] = Ak
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
    assert np.all(np.isfinite([s["sigma_on"] for s in h["metrics"]["segments"]]))


def test_paper_weights_are_stable_and_match_the_printed_denominator():
    we, wu, den = R.paper_weights()
    assert np.max(np.abs(np.roots(den))) < 1.0
    assert np.max(np.abs(np.roots(R.W_DEN_PRINTED))) > 1.0          # why the printed one is not used
    np.testing.assert_allclose(den, R.W_DEN_PRINTED, atol=5e-3)


def test_d2c_tustin_keeps_the_frequency_response():
    d = D.load_design("gipsa")
    Gc = R.d2c_tustin(d.G.to_control())
    f = np.array([5.0, 50.0, 90.0, 300.0])
    T = d.G.dt
    z = np.exp(2j * np.pi * f * T)
    s = (2 / T) * (z - 1) / (z + 1)
    got = np.array([complex(np.squeeze(Gc(si))) for si in s])
    np.testing.assert_allclose(got, d.G.freqresp(f), rtol=1e-7)


def test_gipsa_report(tmp_path):
    d = D.load_design("gipsa")
    doc = R.build(d, tmp_path / "gipsa", segment_s=SEG, progress=False, bases=("kautz",), fixed_point=False)
    assert set(doc["precisions"]["case1"]) == {"float32", "float64"}     # the q31 column left out
    _check_report(tmp_path / "gipsa", doc)


def test_mat_plant_report_without_slycot(tmp_path, monkeypatch):
    """A user plant from a MATLAB file (the strut's model saved as A, B, C, D, Ts), on a machine
    without slycot: the H-infinity section says why it is missing."""
    import sys
    monkeypatch.setitem(sys.modules, "slycot", None)   # import slycot now raises ImportError
    s = D.load_design("strut")
    G = s.G
    scipy.io.savemat(tmp_path / "p.mat", {"A": G.A, "B": G.B.reshape(-1, 1), "C": G.C.reshape(1, -1), "D": 0.0,
                                          "Ts": G.dt})
    (tmp_path / "u.toml").write_text('name = "matplant"\n[plant.secondary]\nfile = "p.mat"\n')
    du = D.load_design(str(tmp_path / "u.toml"))
    doc = R.build(du, tmp_path / "user", segment_s=SEG, progress=False, bases=("kautz",), fixed_point=False)
    html = _check_report(tmp_path / "user", doc)
    assert doc["plant_info"]["order"] == G.n
    assert doc["hinf"] is None and "slycot is not installed" in html and "hinf_psd.png" not in html


def test_report_cli_bad_output(tmp_path, monkeypatch, capsys):
    """Exit 2 with a message, and nothing of the user's is touched: a file in the way, a
    directory of other files, the current directory."""
    from ykgen.cli import main
    (tmp_path / "f").write_text("x")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "data.txt").write_text("keep me")
    assert main(["report", "strut", "-o", str(tmp_path / "f")]) == 2
    assert main(["report", "strut", "-o", str(mine)]) == 2
    assert "holds files ykgen did not write" in capsys.readouterr().err
    assert (mine / "data.txt").read_text() == "keep me"
    monkeypatch.chdir(mine)
    assert main(["report", "strut", "-o", "."]) == 2
    assert (mine / "data.txt").read_text() == "keep me"
    assert main(["report", "strut", "-o", str(tmp_path / "r"), "--segment-seconds", "-1"]) == 2
    assert not (tmp_path / "r").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "mine"]   # no temporary left behind


@pytest.mark.xdist_group("strut_report")
def test_an_earlier_report_is_replaced_whole(tmp_path, strut_report):
    """A copy of another design's report, unchanged, is ykgen's own: a new report replaces it
    whole (the parents of a new output directory are created as for generate, test_emit.py)."""
    import shutil
    _, earlier, _ = strut_report
    out = tmp_path / "rep"
    shutil.copytree(earlier, out)
    first = (out / "report.json").read_text()
    assert (out / "hinf_psd.png").exists()
    d = D.load_design("strut", {"adaptation.forgetting": 0.98})
    doc = R.build(d, out, segment_s=0.5, progress=False, bases=("kautz",), hinf=False, fixed_point=False)
    assert (out / "report.json").read_text() != first
    assert not (out / "hinf_psd.png").exists()     # nothing of the earlier report lingers
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert doc["scenarios"]["case1"]["precision"] == d.precision


@pytest.mark.xdist_group("strut_report")
def test_tolerance_table_central_loop_against_python_control(strut_report):
    """The report's central-loop radius on a perturbed plant against the closed loop of the
    plant and the LQG controller assembled by python-control (independent of the J-block
    interconnection the report uses)."""
    import control
    from ykgen.design.plant import perturbed

    d, _, doc = strut_report
    rows = {(r["perturbation"], r["scale"]): r for r in doc["tolerance"]}
    c = d.central
    Ak = c.Atil + np.outer(c.Btil, c.F) - np.outer(c.Lp, c.Ctil)
    K = control.ss(Ak, c.Lp.reshape(-1, 1), c.F.reshape(1, -1), 0.0, d.G.dt)
    for key in (("frequency", 0.9), ("frequency", 1.05), ("damping", 0.3)):
        fs, ds = (key[1], 1.0) if key[0] == "frequency" else (1.0, key[1])
        G = perturbed(d.G, fs, ds)
        P = control.ss(G.A, G.B.reshape(-1, 1), G.C.reshape(1, -1), 0.0, G.dt)
        loop = control.feedback(P, K, sign=1)
        # Q = 0 leaves Q's own poles (F and the basis bank) in the loop, stable and slower
        q_poles = np.concatenate([np.linalg.eigvals(d.Fz.A), np.roots([1.0, d.basis.kautz_b * (d.basis.kautz_c - 1),
                                                                       -d.basis.kautz_c])])
        expect = max(float(np.max(np.abs(loop.poles()))), float(np.max(np.abs(q_poles))))
        assert abs(rows[key]["central_radius"] - expect) < 1e-9, (key, rows[key], expect)
        assert rows[key]["converged_radius"] > 0


# -- the figures, read from their matplotlib objects ----------------------------------------

def _markers(ax, gid):
    return sorted(float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_gid() == gid)


@pytest.fixture(scope="module")
def strut_case2():
    """case two (three segments of two tones), shortened as the report shortens it."""
    d = D.load_design("strut")
    return d, S.run(d, R._shorten(S.scenario(d, "case2"), SEG))


@pytest.mark.xdist_group("strut_case2")
def test_psd_figure_a_row_per_segment_log_band_and_tone_zoom(strut_case2, tmp_path):
    d, r = strut_case2
    sc, fs = r.scenario, r.fs
    fig = R._fig_psd(r, tmp_path / "psd.png", "case2: PSD", "V")
    _check_png(tmp_path / "psd.png")
    assert len(sc.segments) == 3 and len(fig.axes) == 2 * len(sc.segments)   # full band, zoom: a row each
    n_seg = int(round(sc.segment_s * fs))
    settle = int(round(min(sc.settle_s, 0.5 * sc.segment_s) * fs))
    for i, tones in enumerate(sc.segments):
        full, zoom = fig.axes[2 * i], fig.axes[2 * i + 1]
        assert full.get_xscale() == "log" and full.get_xlim()[0] > 0
        assert ", ".join(f"{t:g}" for t in tones) in full.get_title()
        lo, hi = zoom.get_xlim()
        assert zoom.get_xscale() == "linear" and 0 < lo < min(tones) and max(tones) < hi < 0.5 * fs
        np.testing.assert_allclose((lo, hi), (0.7 * min(tones), 1.3 * max(tones)))
        assert _markers(zoom, "tone") == sorted(tones) and _markers(full, "tone") == sorted(tones)
        assert {f"{t:g} Hz" for t in tones} <= {t.get_text().strip() for t in zoom.texts}
        assert zoom.get_ylabel() and "V" in full.get_ylabel()
        # the metrics' steady-state window of this segment, not the first segment's
        f, P = S._welch(r.e[i * n_seg + settle:(i + 1) * n_seg], fs)
        on = [ln for ln in full.get_lines() if ln.get_label() == "regulator on"][0]
        np.testing.assert_allclose(on.get_ydata(), 10 * np.log10(P[1:]))
    assert fig.axes[-2].get_xlabel() and fig.axes[-1].get_xlabel()


@pytest.mark.xdist_group("strut_case2")
def test_theta_figure_legend_and_segment_changes(strut_case2):
    import dataclasses
    d, r = strut_case2
    fig = R._fig_theta(r, None, "case2: theta")
    ax = fig.axes[0]
    n_q = r.theta.shape[1]
    assert n_q == d.basis.n_q <= R.THETA_LEGEND_MAX
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [rf"$\theta_{{{j}}}$" for j in range(n_q)]
    np.testing.assert_allclose(_markers(ax, "segment_change"), [SEG, 2 * SEG])
    # a long theta: only the largest few are named, the rest under one entry
    n = 16
    scale = np.array([(j * 7) % n + 1.0 for j in range(n)])        # a permutation of 1..16
    big = dataclasses.replace(r, theta=np.outer(np.sin(r.t), scale))
    texts = [t.get_text() for t in R._fig_theta(big, None, "x").axes[0].get_legend().get_texts()]
    largest = sorted(np.argsort(-scale)[:R.THETA_LABELLED])
    assert texts == [rf"$\theta_{{{j}}}$" for j in largest] + [f"the other {n - R.THETA_LABELLED}"]


@pytest.mark.xdist_group("strut_case2")
def test_time_figure_segment_changes_and_unit(strut_case2):
    d, r = strut_case2
    ax = R._fig_time(r, None, "case2: residual", R._units(d)["y"]).axes[0]
    assert ax.get_ylabel() == "residual (V)" and ax.get_xlabel() == "time (s)"
    np.testing.assert_allclose(_markers(ax, "segment_change"), [SEG, 2 * SEG])


@pytest.mark.parametrize("name", ["strut", "gipsa"])
def test_pz_figure_labels_unit_circle_and_zoom_near_one(name):
    d = D.load_design(name)
    fig = R._fig_pz(d)
    assert len(fig.axes) == 2
    full, zoom = fig.axes
    for ax in (full, zoom):
        assert ax.get_xlabel() == "Re z" and ax.get_ylabel() == "Im z"
        assert any(ln.get_gid() == "unit_circle" for ln in ax.get_lines())
    (x0, x1), (y0, y1) = zoom.get_xlim(), zoom.get_ylim()
    assert 0 < x0 < x1 <= 1.1 and y0 < 0 < y1
    assert x1 - x0 < 0.5 * (full.get_xlim()[1] - full.get_xlim()[0])
    # the lightly damped poles near z = 1 are in the window: strut's 42 Hz mode, gipsa's 47 Hz mode
    p = d.G.poles()
    near = p[(np.abs(p) > 0.99) & (np.abs(np.angle(p)) < np.pi / 4)]
    assert len(near) and np.all((near.real > x0) & (near.real < x1) & (near.imag > y0) & (near.imag < y1))
    hz = [float(t.get_text().split()[0]) for t in zoom.texts]
    f_main = {"strut": 41.8, "gipsa": 47.4}[name]
    assert any(abs(h - f_main) < 0.1 for h in hz), hz


def test_bode_and_transmissibility_paths_on_their_own_axes():
    d = D.load_design("strut")
    fig = R._fig_bode(d)
    where = {g: [ax for ax in fig.axes if any(ln.get_gid() == g for ln in ax.get_lines())]
             for g in ("secondary", "primary")}
    assert len(where["secondary"]) == 2 and len(where["primary"]) == 2       # magnitude and phase each
    assert not set(map(id, where["secondary"])) & set(map(id, where["primary"]))
    assert "V/V" in where["secondary"][0].get_ylabel() and "V/N" in where["primary"][0].get_ylabel()
    assert all(ax.get_xscale() == "log" for ax in fig.axes)
    f, S0, S1, fig = R._fig_transmissibility(d, np.zeros(d.basis.n_q))
    assert "V/N" in fig.axes[0].get_ylabel() and "|S|" in fig.axes[1].get_ylabel()
    # the design file's units win; a unit nobody knows leaves a generic label
    du = D.load_design("strut", {"plant.output_unit": "mV"})
    assert R._units(du) == {"u": "V", "y": "mV", "src": "N"}
    assert "mV/V" in R._fig_bode(du).axes[0].get_ylabel()
    du.plant.name = "other"
    mag = R._fig_bode(du).axes[1].get_ylabel()
    assert mag == "|P| (dB)" and R._units(du) == {"u": None, "y": "mV", "src": None}
