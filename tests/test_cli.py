"""The command line: examples, simulate --json, and bad input (exit 2, a message naming the
file, the key and the problem, nothing written)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from ykgen import config
from ykgen.cli import main


def run(*args):
    p = subprocess.run([sys.executable, "-m", "ykgen.cli", *map(str, args)], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def test_examples_list_and_print(capsys):
    assert main(["examples"]) == 0
    out = capsys.readouterr().out
    assert "strut" in out and "gipsa" in out
    assert main(["examples", "gipsa"]) == 0
    text = capsys.readouterr().out
    assert 'example = "gipsa"' in text


def test_printed_example_is_a_working_design_file(tmp_path, capsys):
    main(["examples", "strut"])
    f = tmp_path / "mine.toml"
    f.write_text(capsys.readouterr().out)
    assert main(["design", str(f)]) == 0
    assert "theta*" in capsys.readouterr().out


def test_simulate_json(tmp_path):
    out = tmp_path / "m.json"
    code, stdout, err = run("simulate", "gipsa", "--scenario", "one_tone", "--json", out)
    assert code == 0, err
    doc = json.loads(out.read_text())
    seg = doc["scenarios"][0]["segments"][0]
    assert doc["plant"] == "gipsa" and doc["sample_rate_hz"] == 800.0
    for k in ("sigma_on", "sigma_off", "attenuation_db", "tone_suppression_db", "max_amplification_db", "response_time_s"):
        assert k in seg
    assert abs(seg["attenuation_db"] - 20 * np.log10(seg["sigma_on"] / seg["sigma_off"])) < 1e-9
    assert "one_tone" in stdout and "20 lg(On/Off)" in stdout


BASE = """name = "t"
[plant]
{plant}
{extra}
"""


def _write(tmp_path, text, name="d.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _npz(tmp_path, name, **arrays):
    np.savez(tmp_path / name, **arrays)
    return name


A2 = np.array([[0.9, 0.2], [-0.2, 0.9]])

BAD = [
    # (design text, expected fragments of the message)
    (BASE.format(plant='example = "strut"', extra="[central]\nbogus = 1"), ["central.bogus", "unknown key"]),
    (BASE.format(plant='example = "strut"', extra="[bogus]\nx = 1"), ["bogus", "unknown section"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nn_q = 4\ntones_hz = [35.0, 70.0, 105.0]"), ["n_q = 4 is too small for 3 tones"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nforgetting = 1.5"), ["adaptation.forgetting", "<= 1"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nbasis = \"fourier\""), ["youla.basis", "must be one of"]),
    (BASE.format(plant='example = "strut"', extra="[central]\ncontrol_weight = nan"), ["central.control_weight", "finite"]),
    ('name = "int"\n[plant]\nexample = "strut"', ["name", "is a C keyword"]),
    ('name = "t"\n[plant]\n', ["plant", "names no plant"]),
    ("name = [", ["not valid TOML"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\nsample_rate_hz = 1000.0\n[plant.primary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\nsample_rate_hz = 2000.0", extra=""), ["sampling-rate mismatch"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.5, 1.0]\nden = [1.0, -0.5]\nsample_rate_hz = 1000.0", extra=""), ["plant.secondary", "direct feedthrough"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\nsample_rate_hz = 1000.0\nbogus = 3", extra=""), ["plant.secondary.bogus"]),
    (BASE.format(plant='example = "strut"\nsample_rate_hz = 1000.0', extra=""), ["plant.sample_rate_hz", "mismatch"]),
    ('name = "t"\nprecision = "float16"\n[plant]\nexample = "strut"', ["precision", "must be one of"]),
    ('name = 5\n[plant]\nexample = "strut"', ["name", "non-empty string"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nn_q = 0"), ["youla.n_q", ">= 1"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nn_q = 6.5"), ["youla.n_q", "integer"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nbasis = \"spaced_delay\"\nspacing = 0"), ["youla.spacing", ">= 1"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nlaguerre_pole = 1.0"), ["youla.laguerre_pole", "< 1"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nfilter_corner_hz = 5000.0"), ["youla", "Nyquist"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\ntones_hz = [1500.0]"), ["youla.tones_hz", "Nyquist"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\ntones_hz = []"), ["youla.tones_hz", "at least 1"]),
    (BASE.format(plant='example = "strut"', extra="[central]\nreference_frequency_hz = 5000.0"), ["central.reference_frequency_hz", "Nyquist"]),
    (BASE.format(plant='example = "strut"', extra="[actuator]\nsaturation = -1.0"), ["actuator.saturation", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\np0 = 0.0"), ["adaptation.p0", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[realization]\nkind = \"sparse\""), ["realization.kind", "must be one of"]),
    (BASE.format(plant='example = "strut"', extra="[simulation]\nadc_bits = 40"), ["simulation.adc_bits", "<= 32"]),
    (BASE.format(plant='example = "strut"', extra="[safety]\ntheta_limit = 0.0"), ["safety.theta_limit", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = \"a\""), ["scenarios.x.segments", "non-empty list"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nbogus = 1"), ["scenarios.x.bogus", "unknown key"]),
    (BASE.format(plant='example = "strut"\n[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\nsample_rate_hz = 1000.0', extra=""), ["plant", "not both"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [0.0, 1.0]\nsample_rate_hz = 1000.0", extra=""), ["plant.secondary", "den[0] must be non-zero"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]", extra=""), ["plant.secondary", "no sampling period"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = 3"), ["scenarios.x.faults", "list of fault tables"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{kind = \"smoke\", start_s = 1, duration_s = 1}]"), ["scenarios.x.faults[0].kind", "must be one of"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{kind = \"nan\", duration_s = 1}]"), ["scenarios.x.faults[0].start_s", "missing"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{kind = \"nan\", start_s = 1, duration_s = 1, when = 2}]"), ["scenarios.x.faults[0].when", "unknown key"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{kind = \"nan\", start_s = 3, duration_s = 2}]"), ["scenarios.x.faults[0]", "after the scenario's end"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{kind = \"stuck\", start_s = 1, duration_s = -1}]"), ["scenarios.x.faults[0].duration_s", "> 0"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{kind = \"spike\", start_s = 1, duration_s = 1, period = 0}]"), ["scenarios.x.faults[0].period", ">= 1"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nplant_frequency_scale = 0.0"), ["scenarios.x.plant_frequency_scale", ">= 0.1"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nplant_damping_scale = 20.0"), ["scenarios.x.plant_damping_scale", "<= 10"]),
    (BASE.format(plant='example = "strut"', extra="[safety]\nresume_holdoff_s = -1.0"), ["safety.resume_holdoff_s", ">= 0"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[70.0], []]"), ["scenarios.x.segments", "at least 1 numbers"]),
    (BASE.format(plant='example = "strut"', extra='[youla]\nbasis = "kautz"\nn_q = 7'), ["youla", "n_q must be even"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nkautz_damping = 1.0"), ["youla.kautz_damping", "< 1"]),
    (BASE.format(plant='example = "strut"', extra="[simulation]\nnoise_std = 0.0"), ["adaptation.noise_std", "noise level"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nregularization = -1.0"), ["adaptation.regularization", ">= 0"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nforgetting_min = 0.995"), ["adaptation.forgetting_min", "must not exceed"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nforgetting_min = 0.95\nforgetting_window_s = 0.0001"),
     ["adaptation.forgetting_window_s", "at least 1 sample period"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nforgetting_min = 0.95\nregularization = 0.0\n[simulation]\nnoise_std = 0.0"),
     ["adaptation.noise_std", "variable forgetting needs"]),
    # numbers a design cannot stand, models it cannot design for, and work it cannot hold
    (BASE.format(plant='example = "strut"', extra="[central]\nobserver_time_constant_s = 0.0"),
     ["central.observer_time_constant_s", "> 0"]),
    (BASE.format(plant='example = "strut"', extra="[central]\nregulator_time_constant_s = 1e-300"),
     ["central.regulator_time_constant_s", "at least 2 sample periods"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\nfilter_corner_hz = 1e-300"), ["youla.filter_corner_hz", "must lie between"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nnoise_std = 1e-300"), ["adaptation.noise_std", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nnoise_std = 1e300"), ["adaptation.noise_std", "<= 1e+06"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\np0 = 1e-320"), ["adaptation.p0", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[adaptation]\nd_max = 1e39"), ["adaptation.d_max", "<= 1e+12"]),
    (BASE.format(plant='example = "strut"', extra="[safety]\nmeasurement_limit = 1e30"), ["safety.measurement_limit", "<= 1e+08"]),
    (BASE.format(plant='example = "strut"', extra="[safety]\nmeasurement_limit = 1e-300"), ["safety.measurement_limit", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[actuator]\nsaturation = 1e-300"), ["actuator.saturation", ">= 1e-12"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\ntones_hz = [35.0, 35.0]"), ["youla.tones_hz", "35 more than once"]),
    (BASE.format(plant='example = "strut"', extra="[youla]\ntones_hz = [1000.0]"), ["youla.tones_hz", "at or above the Nyquist"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -1.0]\nsample_rate_hz = 1000.0", extra=""),
     ["plant.secondary", "pole at z = 1", "on or outside the unit circle"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, 0.0, 1.0]\nsample_rate_hz = 1000.0", extra=""),
     ["plant.secondary", "on or outside the unit circle"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\ndt = 5e-324", extra=""),
     ["plant.secondary", "sampling period must lie between"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1.0]\nden = [1.0, -0.5]\ndt = \"0.001\"", extra=""),
     ["plant.secondary.dt", "numbers only"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, 1e308]\nden = [1.0, -0.5]\ndt = 0.001", extra=""),
     ["plant.secondary", "beyond 1e100"]),
    (BASE.format(plant="[plant.secondary]\nnum = [0.0, \"1\"]\nden = [1.0, -0.5]\ndt = 0.001", extra=""),
     ["plant.secondary.num", "numbers only"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 2e5"),
     ["scenarios.x", "more than the 2e+06"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0]]\nduration_s = 1e9"),
     ["scenarios.x.duration_s", "<= 1e+06"]),
    (BASE.format(plant='example = "strut"', extra="[scenarios.x]\nsegments = [[50.0, 50.0]]"), ["scenarios.x.segments", "more than once"]),
    ("a = " + "[" * 100000 + "]" * 100000, ["nested too deeply"]),
]


def run_here(capsys, *args):
    """The command line in this process (a user's mistake must come back as exit 2 with a
    message, never as an exception, so one escaping fails the test); faster than a subprocess
    for the corpus, which test_corpus_case_in_a_real_process checks is equivalent."""
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.parametrize("text,frags", BAD)
def test_bad_design_files(tmp_path, capsys, text, frags):
    p = _write(tmp_path, text)
    out = tmp_path / "out.json"
    code, stdout, err = run_here(capsys, "simulate", p, "--json", out)
    assert code == 2, (stdout, err)
    assert "Traceback" not in err
    assert str(p) in err
    for f in frags:
        assert f in err, err
    assert not out.exists()
    assert [x.name for x in tmp_path.iterdir()] == ["d.toml"]


def test_corpus_case_in_a_real_process(tmp_path):
    p = _write(tmp_path, BAD[0][0])
    code, _, err = run("simulate", p)
    assert code == 2 and "Traceback" not in err and all(f in err for f in BAD[0][1])


def test_model_file_errors(tmp_path, capsys):
    # unstable modes (one the command does not reach, one the measurement does not see)
    _npz(tmp_path, "ns.npz", A=np.diag([1.2, 0.5]), B=np.array([[0.0], [1.0]]), C=np.array([[1.0, 1.0]]), D=0.0, dt=1e-3)
    _npz(tmp_path, "nd.npz", A=np.diag([1.2, 0.5]), B=np.array([[1.0], [1.0]]), C=np.array([[0.0, 1.0]]), D=0.0, dt=1e-3)
    _npz(tmp_path, "nan.npz", A=np.array([[np.nan]]), B=np.array([[1.0]]), C=np.array([[1.0]]), D=0.0, dt=1e-3)
    _npz(tmp_path, "shape.npz", A=A2, B=np.ones((3, 1)), C=np.ones((1, 2)), D=0.0, dt=1e-3)
    scipy.io.savemat(tmp_path / "ff.mat", {"A": A2, "B": np.ones((2, 1)), "C": np.ones((1, 2)), "D": 0.5, "Ts": 1e-3})
    (tmp_path / "junk.mat").write_bytes(b"not a mat file")
    cases = {
        "ns.npz": "pole at z = 1.2", "nd.npz": "on or outside the unit circle", "nan.npz": "non-finite",
        "shape.npz": "B must be 2x1", "ff.mat": "direct feedthrough", "junk.mat": "cannot read model file",
        "missing.npz": "does not exist",
    }
    for fname, msg in cases.items():
        p = _write(tmp_path, BASE.format(plant=f'[plant.secondary]\nfile = "{fname}"', extra=""))
        code, _, err = run_here(capsys, "design", p)
        assert code == 2 and msg in err and "Traceback" not in err and str(p) in err, (fname, err)


def test_unwritable_json_target_fails_before_work(tmp_path):
    code, _, err = run("simulate", "strut", "--json", tmp_path / "no" / "such" / "dir" / "m.json")
    assert code == 2 and "does not exist" in err


def test_unknown_scenario_and_example():
    code, _, err = run("simulate", "strut", "--scenario", "case9")
    assert code == 2 and "unknown scenario 'case9'" in err
    code, _, err = run("examples", "nosuch")
    assert code == 2 and "unknown example" in err


def test_every_schema_key_is_documented():
    from ykgen.config import SCHEMA, SCENARIO_KEYS
    doc = (Path(__file__).resolve().parents[1] / "docs" / "design-file.md").read_text()
    for sect, keys in SCHEMA.items():
        for k in keys:
            full = k if not sect else f"{sect}.{k}"
            assert f"`{full}`" in doc, full
    for k in SCENARIO_KEYS:
        assert f"`scenarios.NAME.{k}`" in doc, k


def test_api_overrides_are_validated():
    from ykgen.design import assembly as D
    from ykgen.errors import YkgenError
    with pytest.raises(YkgenError, match="youla.n_q"):
        D.load_design("strut", {"youla.n_q": 0})
    assert D.load_design("strut", {"youla.n_q": 8}).basis.n_q == 8


def test_bad_input_corpus_is_documented_and_large_enough():
    import re
    doc = (Path(__file__).resolve().parents[1] / "docs" / "robustness.md").read_text()
    m = re.search(r"design files, (\d+) cases", doc)
    assert m and int(m.group(1)) == len(BAD)
    assert len(BAD) + 7 >= 40


EXTREMES = [0, -1, float("nan"), 1e308, -1e308, 1e-308, 1e-320, "1"]


def _toml(v):
    return '"1"' if isinstance(v, str) else ("nan" if v != v else repr(v))


NUMERIC_KEYS = [(s, k) for s, keys in config.SCHEMA.items() for k, (chk, _) in keys.items()
                if chk.__qualname__.startswith("_num.")]


@pytest.mark.parametrize("section,key", NUMERIC_KEYS)
def test_every_numeric_key_at_its_extremes(tmp_path, capsys, section, key):
    """0, negative, NaN, +/-1e308, 1e-308, 1e-320 and a string: either a working design or
    exit 2 with one line that names the file and the key; never a traceback."""
    full = f"{section}.{key}" if section else key
    for v in EXTREMES:
        if section == "":
            text = f'{key} = {_toml(v)}\n[plant]\nexample = "strut"\n'
        elif section == "plant":
            text = f'name = "t"\n[plant]\nexample = "strut"\n{key} = {_toml(v)}\n'
        else:
            plant = "hexapod" if section == "hexapod" else "strut"
            text = f'name = "t"\n[plant]\nexample = "{plant}"\n[{section}]\n{key} = {_toml(v)}\n'
        p = _write(tmp_path, text)
        code, _, err = run_here(capsys, "design", p)
        # a platform's design exits 1 when its coupled check fails (docs/hexapod.md)
        assert code in ((0, 1, 2) if section == "hexapod" else (0, 2)), (full, v, err)
        if code == 2:
            assert len(err.strip().splitlines()) == 1 and str(p) in err and full in err, (v, err)


SCENARIO_NUMBERS = ["duration_s", "settle_s", "amplitude", "noise_std", "plant_frequency_scale", "plant_damping_scale"]
FAULT_NUMBERS = ["start_s", "duration_s", "value", "period"]
MODEL_NUMBERS = ["dt", "num", "den"]


def test_scenario_fault_and_model_numbers_at_their_extremes(tmp_path):
    from ykgen.design import assembly as D
    from ykgen.analysis import simulate as S
    from ykgen.errors import YkgenError
    cases = []
    for k in SCENARIO_NUMBERS:
        cases += [(f"[scenarios.x]\nsegments = [[50.0]]\n{k} = {_toml(v)}", "scenarios.x") for v in EXTREMES]
    for k in FAULT_NUMBERS:
        f = {"kind": '"spike"', "start_s": "1.0", "duration_s": "1.0"}
        cases += [("[scenarios.x]\nsegments = [[50.0]]\nduration_s = 4.0\nfaults = [{"
                   + ", ".join(f"{a} = {b}" for a, b in {**f, k: _toml(v)}.items()) + "}]", "scenarios.x.faults")
                  for v in EXTREMES]
    for k in MODEL_NUMBERS:
        m = {"num": "[0.0, 1.0]", "den": "[1.0, -0.5]", "dt": "0.001"}
        for v in EXTREMES:
            mm = dict(m, **{k: _toml(v) if k == "dt" else f"[{'0.0' if k == 'num' else '1.0'}, {_toml(v)}]"})
            cases.append(("", "plant.secondary", "[plant.secondary]\n" + "\n".join(f"{a} = {b}" for a, b in mm.items())))
    for case in cases:
        extra, where = case[0], case[1]
        plant = case[2] if len(case) > 2 else 'example = "strut"'
        p = _write(tmp_path, BASE.format(plant=plant, extra=extra))
        try:
            d = D.load_design(p)
            if "scenarios" in extra:
                S.scenario(d, "x")
        except YkgenError as e:
            assert str(p) in str(e) and where in str(e), (extra, plant, str(e))
            assert "\n" not in str(e)


def test_the_documented_ranges_are_the_checked_ones():
    import re
    doc = (Path(__file__).resolve().parents[1] / "docs" / "design-file.md").read_text()
    table = dict(re.findall(r"^\| `([\w.]+)` \| ((?:an integer )?(?:in [\[(].*?[\])]|[<>]=? \S+)) \|$", doc, re.M))
    assert table == config.numeric_ranges()


@pytest.mark.parametrize("args,frag", [
    (["verify", "strut", "--random-samples", "0"], "--random-samples must be positive"),
    (["verify", "strut", "--random-samples", "100000000"], "--random-samples must be at most 1e+06"),
    (["verify", "strut", "--random", "-1"], "--random must be non-negative"),
    (["verify", "strut", "--random", "1000"], "--random must be at most 100"),
    (["size", "strut", "--clock-hz", "nan"], "--clock-hz must be positive and finite, got nan"),
    (["size", "strut", "--clock-hz", "-5"], "--clock-hz must be positive"),
    (["size", "strut", "--fraction", "0"], "--fraction must be positive"),
    (["size", "strut", "--fraction", "2"], "--fraction must be at most 1"),
    (["size", "strut", "--seconds", "inf"], "--seconds must be positive and finite"),
    (["size", "strut", "--budget-cycles", "nan"], "--budget-cycles must be positive"),
    (["pil", "strut", "--target", "cortex-m4f", "--seconds", "0"], "--seconds must be positive"),
    (["report", "strut", "-o", "r", "--segment-seconds", "nan"], "--segment-seconds must be positive"),
])
def test_bad_options(tmp_path, capsys, monkeypatch, args, frag):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_here(capsys, *args)
    assert code == 2 and frag in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_an_order_above_the_bound_is_refused(tmp_path, capsys):
    from ykgen.design.plant import MAX_ORDER, random_stable
    g = random_stable(300, seed=1)
    _npz(tmp_path, "big.npz", A=g.A, B=g.B.reshape(-1, 1), C=g.C.reshape(1, -1), D=0.0, dt=g.dt)
    p = _write(tmp_path, BASE.format(plant='[plant.secondary]\nfile = "big.npz"', extra=""))
    code, _, err = run_here(capsys, "design", p)
    assert code == 2 and f"order 300 is above {MAX_ORDER}" in err and "plant.secondary" in err, err


def test_a_removed_current_directory_is_one_line(tmp_path):
    d = tmp_path / "gone"
    d.mkdir()
    p = subprocess.run(["sh", "-c", f'cd "{d}" && rmdir "{d}" && exec "{sys.executable}" -m ykgen.cli generate strut -o x'],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.strip() == "ykgen: error: the current directory no longer exists; cd to an existing one"


def test_a_command_runs_its_blas_on_one_thread(monkeypatch, capsys):
    """Whatever threading the caller's BLAS has (two threads here), a command runs with one:
    the matrices are small, and on a busy machine threads cost several times the work."""
    from threadpoolctl import threadpool_info, threadpool_limits
    import ykgen.cli as cli
    seen = []

    def record(args):
        seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        return 0
    monkeypatch.setattr(cli, "cmd_design", record)
    with threadpool_limits(limits=2, user_api="blas"):
        outside = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        assert cli.main(["design", "strut"]) == 0
    assert outside and max(outside) == 2
    assert seen and set(seen) == {1}
