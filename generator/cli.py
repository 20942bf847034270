"""The ``ykgen`` command line. A user's mistake prints one line naming the problem and exits 2;
nothing is half-written (files are written to a temporary name, then renamed)."""
import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .errors import YkgenError


def _atomic_write(path, text):
    path = Path(path)
    d = path.parent if str(path.parent) else Path(".")
    if not d.is_dir():
        raise YkgenError(f"cannot write '{path}': the directory '{d}' does not exist")
    try:
        fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as e:
        raise YkgenError(f"cannot write '{path}': {e.strerror}") from None
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _check_writable(path):
    """Fail before any work when the output file's directory is missing."""
    if path is None:
        return
    d = Path(path).parent
    if str(d) and not d.is_dir():
        raise YkgenError(f"cannot write '{path}': the directory '{d}' does not exist")


def cmd_examples(args):
    from .design import EXAMPLES, example_text
    if args.name:
        sys.stdout.write(example_text(args.name))
        return 0
    w = max(map(len, EXAMPLES))
    for k, v in EXAMPLES.items():
        print(f"{k:<{w}}  {v}")
    return 0


def _overrides(args):
    ov = {}
    if getattr(args, "precision", None):
        ov["precision"] = args.precision
    return ov


def cmd_design(args):
    from .design import load_design
    from .report_text import design_summary
    d = load_design(args.design, _overrides(args))
    print(design_summary(d))
    return 0


def cmd_simulate(args):
    from .design import load_design
    from . import simulate as sim
    _check_writable(args.json)
    d = load_design(args.design, _overrides(args))
    names = args.scenario or sim.scenario_names(d)
    scenarios = [sim.scenario(d, n) for n in names]  # all checked before any runs
    results = []
    for sc in scenarios:
        r = sim.run(d, sc)
        m = dict(r.metrics)
        m["precision"] = d.precision
        results.append(m)
        print(_format_metrics(d, m))
    if args.json:
        doc = {"ykgen": __import__("ykgen").__version__, "design": d.name, "plant": d.plant.name,
               "precision": d.precision, "sample_rate_hz": d.plant.fs, "scenarios": results}
        _atomic_write(args.json, json.dumps(doc, indent=2) + "\n")
    return 0


def _format_metrics(d, m):
    lines = [f"scenario {m['scenario']} ({d.plant.name}, {d.precision}, noise std {m['noise_std']:g}):"]
    lines.append("  | tones (Hz) | sigma off | sigma on | 20 lg(On/Off) | min tone suppression | "
                 "max amplification | response |")
    lines.append("  |---|---|---|---|---|---|---|")
    for s in m["segments"]:
        tones = ", ".join(f"{t:g}" for t in s["tones_hz"])
        lines.append(
            f"  | {tones} | {s['sigma_off']:.4f} | {s['sigma_on']:.4f} | {s['attenuation_db']:.2f} dB | "
            f"{s['min_tone_suppression_db']:.1f} dB | {s['max_amplification_db']:.1f} dB at "
            f"{s['max_amplification_hz']:.0f} Hz | {s['response_time_s']:.3f} s |")
    lines.append(f"  max |theta| {m['max_abs_theta']:.2f}, max |u| {m['max_abs_u']:.3f}")
    return "\n".join(lines)


def build_parser():
    p = argparse.ArgumentParser(prog="ykgen", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("examples", help="list the built-in examples, or print one's design file")
    e.add_argument("name", nargs="?")
    e.set_defaults(func=cmd_examples)
    for name, func, helptext in (("design", cmd_design, "print the design: gains, poles, theta*"),
                                 ("simulate", cmd_simulate, "simulate scenarios and print the metrics")):
        s = sub.add_parser(name, help=helptext)
        s.add_argument("design", nargs="?", default="strut",
                       help="a design file (.toml) or an example's name (default: strut)")
        s.add_argument("--precision", choices=("float32", "float64"))
        s.set_defaults(func=func)
        if name == "simulate":
            s.add_argument("--scenario", action="append", help="scenario name (repeatable; default: all)")
            s.add_argument("--json", help="also write the metrics as JSON to this file")
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except YkgenError as e:
        print(f"ykgen: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ykgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
