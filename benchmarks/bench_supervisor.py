"""What the supervisor costs on a target: the design (default: the built-in strut) sized with
and without it (`[supervisor] enabled = false`), instructions per sample (median and worst
sample) and flash, on Cortex-M4F unless told otherwise. Prints a table and, with --json, the
figures; asserts nothing.

    python benchmarks/bench_supervisor.py [DESIGN] [--target T] [--seconds S] [--json FILE]
"""
import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

from ykgen.design import assembly as D
from ykgen.cli import main as ykgen


def _size(design_file, target, seconds, tmp):
    out = Path(tmp) / f"{Path(design_file).stem}.json"
    with contextlib.redirect_stdout(io.StringIO()):
        rc = ykgen(["size", str(design_file), "--target", target, "--seconds", str(seconds), "--no-compare",
                    "--json", str(out)])
    if rc != 0:
        raise SystemExit(f"ykgen size {design_file} exited with {rc}")
    t = json.loads(out.read_text())["targets"][0]
    return {"median": t["instructions"]["median"], "max": t["instructions"]["max"], "flash_bytes": t["flash_bytes"],
            "state_bytes": t["state_bytes"]}


def measure(spec="strut", target="cortex-m4f", seconds=0.5):
    """Both sizings of the design; the design text comes from the example or the file."""
    p = Path(spec)
    text = p.read_text() if p.exists() else D.example_text(spec)
    if "[supervisor]" in text:
        raise SystemExit("the design file has a [supervisor] section of its own: give one without it")
    with tempfile.TemporaryDirectory() as tmp:
        on, off = Path(tmp) / "with_supervisor.toml", Path(tmp) / "without.toml"
        on.write_text(text)
        off.write_text(text + "\n[supervisor]\nenabled = false\n")
        # (copies in a temporary folder: a design whose model files are named relative to it
        # needs them named absolutely here)
        a, b = _size(on, target, seconds, tmp), _size(off, target, seconds, tmp)
    return {"target": target, "with": a, "without": b,
            "median_overhead_pct": 100.0 * (a["median"] / b["median"] - 1.0),
            "max_overhead_pct": 100.0 * (a["max"] / b["max"] - 1.0)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", nargs="?", default="strut")
    ap.add_argument("--target", default="cortex-m4f")
    ap.add_argument("--seconds", type=float, default=0.5)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    doc = measure(a.design, a.target, a.seconds)
    print(f"the supervisor on {doc['target']}: instructions per sample, median / worst sample; flash")
    for k in ("with", "without"):
        r = doc[k]
        print(f"  {k:8s} supervisor: {r['median']:.0f} / {r['max']} instructions, {r['flash_bytes']} B")
    print(f"  overhead: {doc['median_overhead_pct']:.1f} % median, {doc['max_overhead_pct']:.1f} % worst sample")
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=1))
    return doc


if __name__ == "__main__":
    main()
