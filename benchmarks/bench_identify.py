"""The identification chain without a bench, measured; prints, asserts nothing.

1. Strut: the paper's chirp experiment (1 Hz to fs/2, two sweeps, 10 s) on each path of the
   built-in strut with its sensor noise and converters; ``ykgen identify`` of both records
   with the example's settings (``--like strut``); the design from the identified model run on
   the true strut (case one and case two, ``--true-plant strut``) beside the design from the
   true model; ``ykgen generate`` and ``ykgen verify`` of the identified design (with
   ``--verify``).
2. GIPSA: the same from a PRBS experiment (10-bit register, clock divider 2, 40 s), and the
   benchmark specification of bench_gipsa_spec.py on the published plant.
3. The time ``ykgen identify`` takes on a 4096-sample record.

    python benchmarks/bench_identify.py [--verify] [--no-gipsa]
"""
import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

from ykgen.cli import main as ykgen

ROOT = Path(__file__).resolve().parent.parent
EXPERIMENTS = {
    "strut": ["--signal", "chirp", "--seconds", "10"],
    "gipsa": ["--signal", "prbs", "--register", "10", "--divider", "2", "--seconds", "40"],
}


def _quiet(args):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = ykgen(args)
    if rc != 0:
        raise RuntimeError(f"ykgen {' '.join(args)} exited with {rc}")
    return buf.getvalue()


def _simulate(design, tmp, true_plant=None):
    js = Path(tmp) / f"sim-{time.perf_counter_ns()}.json"
    args = ["simulate", design, "--engine", "c", "--json", str(js)] + (["--true-plant", true_plant] if true_plant else [])
    _quiet(args)
    return {s["scenario"]: [seg["attenuation_db"] for seg in s["segments"]] for s in json.loads(js.read_text())["scenarios"]}


def chain(name, tmp, verify=False):
    """Experiment, identification and the regulator from the identified model on the true plant."""
    tmp = Path(tmp)
    recs = {}
    for path in ("secondary", "primary"):
        recs[path] = tmp / f"{name}-{path}.npz"
        _quiet(["experiment", name, "--path", path, "-o", str(recs[path])] + EXPERIMENTS[name])
    ident = tmp / f"{name}_ident.toml"
    t0 = time.perf_counter()
    text = _quiet(["identify", str(recs["secondary"]), "--primary", str(recs["primary"]), "-o", str(ident),
                   "--like", name, "--report", str(tmp / f"{name}-page")])
    t_ident = time.perf_counter() - t0
    page = json.loads((tmp / f"{name}-page" / "identify.json").read_text())
    doc = {"identify_s": t_ident, "summary": text, "paths": {}}
    for p in page["paths"]:
        doc["paths"][p["path"]] = {"order": p["order"], "fit_percent": p["fit_percent"],
                                   "white": p["tests"]["white"], "independent": p["tests"]["independent"],
                                   "max_gain_error_db": p["frequency"]["max_gain_error_db"],
                                   "band_hz": p["frequency"]["band_hz"]}
    # what the refinement did: the validation of N4SID's own poles, from the same run
    doc["unrefined"] = {p["path"]: p["unrefined"] for p in page["paths"] if p.get("unrefined")}
    doc["identified"] = _simulate(str(ident), tmp, name)
    doc["true_model"] = _simulate(name, tmp)
    doc["worst_shortfall_db"] = max(a - b for s in doc["identified"]
                                    for a, b in zip(doc["identified"][s], doc["true_model"][s]))
    if verify:
        _quiet(["generate", str(ident), "-o", str(tmp / f"{name}-gen")])
        doc["verify"] = _quiet(["verify", str(ident), "--against", str(tmp / f"{name}-gen")]).strip()
    return doc, ident


def gipsa_spec(ident):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bench_gipsa_spec
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        doc = bench_gipsa_spec.main([str(ident), "--true-plant", "gipsa", "--no-robustness", "--processes", "1",
                                     "--engine", "c"])
    return doc


def timing(tmp):
    rec = Path(tmp) / "t4096.npz"
    _quiet(["experiment", "strut", "-o", str(rec), "--seconds", "2.048"])
    t0 = time.perf_counter()
    _quiet(["identify", str(rec), "-o", str(Path(tmp) / "t.toml")])
    return time.perf_counter() - t0


def run(verify=False, gipsa=True):
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        out["strut"], _ = chain("strut", tmp, verify)
        if gipsa:
            out["gipsa"], ident = chain("gipsa", tmp, verify)
            spec = gipsa_spec(ident)
            out["gipsa"]["spec"] = {k: spec[k] for k in ("met", "total", "min_tone_suppression_db", "max_response_s")}
            out["gipsa"]["spec"]["max_amplification_db"] = {k: v["max_amplification_db"]
                                                           for k, v in spec["by_tone_count"].items()}
        out["identify_4096_s"] = timing(tmp)
    return out


def report(doc):
    lines = []
    for name in ("strut", "gipsa"):
        if name not in doc:
            continue
        d = doc[name]
        lines.append(f"{name}: {' '.join(EXPERIMENTS[name])}, identified in {d['identify_s']:.1f} s")
        for p, v in d["paths"].items():
            lines.append(f"  {p}: order {v['order']}, held-out fit {v['fit_percent']:.1f} %, residuals white "
                         f"{'yes' if v['white'] else 'no'}, independent of the input {'yes' if v['independent'] else 'no'}, "
                         f"gain within {v['max_gain_error_db']:.2f} dB of H1 over {v['band_hz'][0]:.1f}-{v['band_hz'][1]:.1f} Hz")
        for p, v in d.get("unrefined", {}).items():
            lines.append(f"  {p} with N4SID's poles (--no-refine): held-out fit {v['fit_percent']:.1f} %, residuals white "
                         f"{'yes' if v['white'] else 'no'}")
        for sc in d["identified"]:
            pairs = ", ".join(f"{a:.2f} (true model {b:.2f})" for a, b in zip(d["identified"][sc], d["true_model"][sc]))
            lines.append(f"  {sc} on the true plant, 20 lg(On/Off) dB: {pairs}")
        lines.append(f"  worst shortfall against the design from the true model: {d['worst_shortfall_db']:.2f} dB")
        if "spec" in d:
            s = d["spec"]
            lines.append(f"  benchmark specification on the published plant: {s['met']} of {s['total']} segments meet "
                         f"every limit, least suppression {s['min_tone_suppression_db']:.1f} dB")
        if "verify" in d:
            lines.append(f"  verify: {d['verify']}")
    lines.append(f"identify on a 4096-sample record: {doc['identify_4096_s']:.2f} s")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--verify", action="store_true", help="also generate and verify the identified designs")
    ap.add_argument("--no-gipsa", action="store_true")
    a = ap.parse_args(argv)
    doc = run(a.verify, not a.no_gipsa)
    print(report(doc))
    return doc


if __name__ == "__main__":
    main()
