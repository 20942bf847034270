"""``ykgen identify`` and ``ykgen experiment``."""
import math
import sys
from pathlib import Path

from ..errors import YkgenError


def _record_args(s, prefix=""):
    s.add_argument(f"--{prefix}input", metavar="NAME",
                   help="the record's input variable or column (default: the first of u, input, command)")
    s.add_argument(f"--{prefix}output", metavar="NAME",
                   help="the record's output variable or column (default: the first of y, output, e, residual)")


def add_parsers(sub, command):
    s = command(sub, "identify", cmd_identify,
                "identify the plant from bench records and write it as a design file")
    s.add_argument("record", help="the secondary path's record (command -> residual): .npz, .mat or .csv")
    s.add_argument("-o", "--output-file", required=True, metavar="FILE",
                   help="the design file to write (a new file, or one ykgen identify wrote)")
    _record_args(s)
    s.add_argument("--primary", metavar="RECORD",
                   help="also identify the primary path (disturbance source -> residual) from this record")
    _record_args(s, "primary-")
    s.add_argument("--fs", type=float, metavar="HZ",
                   help="sample rate in Hz, when the record holds none (fs, sample_rate_hz, dt, Ts or a time "
                        "column); if it holds one, the two must agree")
    s.add_argument("--time", metavar="NAME", help="the record's time variable or column (default: t or time)")
    s.add_argument("--order", type=int, metavar="N",
                   help="the model order (default: chosen by Akaike's criterion up to --max-order)")
    s.add_argument("--max-order", type=int, default=40, metavar="N",
                   help="the largest order tried when --order is not given (default: 40)")
    s.add_argument("--no-refine", action="store_true",
                   help="keep N4SID's poles (default: refine them by minimizing the simulated output's error)")
    s.add_argument("--reduce", type=int, metavar="N",
                   help="reduce the identified model to N states by balanced truncation (needs slycot)")
    s.add_argument("--feedthrough", action="store_true",
                   help="estimate a direct feedthrough D (default: D = 0, as a sampled plant with a hold has)")
    s.add_argument("--holdout", type=float, default=0.5, metavar="F",
                   help="the fraction of each record, its end, held out for validation (default: 0.5)")
    s.add_argument("--name", help="the design's name in the file (default: the file's stem if it is a C name)")
    s.add_argument("--like", metavar="DESIGN",
                   help="write this design's settings (a built-in name or a design file) with the identified "
                        "plant in place of its own (default: the plant alone, every other key at its default)")
    s.add_argument("--report", metavar="DIR", help="also write the validation page with its plots to DIR")
    s.add_argument("--allow-clipped", action="store_true",
                   help="accept an output that sits at its extremes for runs of samples (a coarse ADC), "
                        "which is otherwise refused as clipped")

    e = command(sub, "experiment", cmd_experiment,
                "run an identification experiment on a design's plant and write its record")
    e.add_argument("design", nargs="?", default="strut", help="a built-in example's name or a design file "
                                                              "(default: strut)")
    e.add_argument("-o", "--output-file", required=True, metavar="FILE",
                   help="the record to write (.npz, a new file or one ykgen experiment wrote)")
    e.add_argument("--signal", choices=("chirp", "prbs", "noise"), default="chirp",
                   help="the excitation (default: chirp, the paper's sweep)")
    e.add_argument("--path", choices=("secondary", "primary"), default="secondary",
                   help="what is excited: the actuator (secondary) or the disturbance source (primary)")
    e.add_argument("--seconds", type=float, default=10.0, metavar="S", help="duration in s (default: 10)")
    e.add_argument("--amplitude", type=float, metavar="A",
                   help="peak (chirp, PRBS) or standard deviation (noise), in the input's unit (default: a level "
                        "that keeps the response within 30 %% of the ADC's full scale)")
    e.add_argument("--f0", type=float, default=1.0, metavar="HZ", help="chirp start frequency (default: 1 Hz)")
    e.add_argument("--f1", type=float, metavar="HZ", help="chirp end frequency (default: fs/2)")
    e.add_argument("--periods", type=int, default=2, metavar="P",
                   help="identical sweeps in the chirp (default: 2: identify estimates on one, validates on the other)")
    e.add_argument("--register", type=int, default=11, metavar="BITS",
                   help="PRBS shift-register length, 2 to 20 (default: 11, a period of 2047 bits)")
    e.add_argument("--divider", type=int, default=1, metavar="K", help="PRBS clock divider: samples a bit "
                                                                       "(default: 1)")
    e.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), help="noise band in Hz (default: all)")
    e.add_argument("--seed", type=int, default=0, help="the noise excitation's seed (default: 0)")
    e.add_argument("--emit-c", metavar="DIR",
                   help="also write the excitation as C (NAME_excite.h, NAME_excite.c) to DIR, for the firmware to "
                        "play on the bench: its samples are the record's input, bit for bit")


def _finite(v, opt, positive=True):
    if v is not None and not (math.isfinite(v) and (v > 0 or not positive)):
        raise YkgenError(f"{opt} must be {'positive and ' if positive else ''}finite, got {v:g}")


def cmd_identify(args):
    from . import identify as I, output, records
    output.check_target(args.output_file)   # before any work
    like = _like_text(args.like)
    if args.reduce is not None and args.reduce < 1:
        raise YkgenError(f"--reduce must be at least 1, got {args.reduce}")
    _writable_dir(args.output_file)
    _finite(args.fs, "--fs")
    _finite(args.holdout, "--holdout")
    if args.name is not None:
        from ..config import _prefix
        try:
            _prefix(args.name, None)
        except YkgenError as e:
            raise YkgenError(f"--name: {e.problem}") from None
    if args.report:
        from ..outputs import check_dir
        _apart(args.output_file, args.report, "-o", "--report")
        check_dir(Path(args.report), "identify", "the validation page")
    jobs = [("secondary", args.record, args.input, args.output)]
    if args.primary:
        jobs.append(("primary", args.primary, args.primary_input, args.primary_output))
    recs = [(path, records.load(f, i, o, args.fs, args.time, args.allow_clipped))
            for path, f, i, o in jobs]   # all read first
    if len(recs) == 2 and abs(recs[0][1].fs - recs[1][1].fs) > 1e-9 * recs[0][1].fs:
        raise YkgenError(f"the records' sample rates differ: {recs[0][1].fs:g} Hz and {recs[1][1].fs:g} Hz")
    results = []
    for path, rec in recs:
        r = I.identify(rec, path, args.order, args.max_order, args.reduce, args.feedthrough and path == "secondary",
                       args.holdout, refine=not args.no_refine)
        print("\n".join(I.summary(r)))
        results.append(r)
    name = args.name or output.default_name(args.output_file)
    import shlex
    argv = getattr(args, "argv", None) or sys.argv[1:]
    command = "ykgen " + shlex.join(argv) if argv and argv[0] == "identify" else "ykgen identify"
    text = output.design_text(results, name, command, like)
    # the file must load as a design: a model the design would refuse is refused here
    _check_loads(text, args.output_file)
    if args.report:
        from .page import write_page
        write_page(args.report, results)
    output.write(args.output_file, text)
    print(f"wrote {args.output_file}" + (f" and the validation page {args.report}/identify.html" if args.report else ""))
    return 0


def _like_text(like):
    """The --like design's text, read and parsed up front."""
    if like is None:
        return None
    from ..design.assembly import EXAMPLES, example_text
    if like in EXAMPLES:
        return example_text(like)
    try:
        text = Path(like).read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise YkgenError(f"--like: cannot read '{like}': {getattr(e, 'strerror', None) or e}") from None
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    try:
        tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise YkgenError(f"--like: '{like}' is not valid TOML ({e})") from None
    return text


def _apart(a, b, opt_a, opt_b):
    """Two outputs of one command may not be the same path, nor one inside the other."""
    pa, pb = Path(a).resolve(), Path(b).resolve()
    if pa == pb or pa in pb.parents or pb in pa.parents:
        raise YkgenError(f"{opt_a} '{a}' and {opt_b} '{b}' must be different places")


def _writable_dir(out):
    import os
    d = Path(out).resolve().parent
    if not os.access(d, os.W_OK | os.X_OK):
        raise YkgenError(f"cannot write '{out}': the directory '{d}' is not writable")


def _check_loads(text, out):
    import tempfile
    from ..design.assembly import load_design
    with tempfile.TemporaryDirectory(prefix="ykgen-identify-") as tmp:
        f = Path(tmp) / Path(out).name
        f.write_text(text)
        try:
            load_design(str(f))
        except YkgenError as e:
            raise YkgenError(f"the identified model cannot be designed for: {e.problem}") from None


def cmd_experiment(args):
    import numpy as np
    from ..design.assembly import load_design
    from ..outputs import atomic_write
    from . import experiment as X
    _check_record_target(args.output_file)
    _writable_dir(args.output_file)
    if args.seed < 0:
        raise YkgenError(f"--seed must be non-negative, got {args.seed}")
    for v, opt in ((args.seconds, "--seconds"), (args.amplitude, "--amplitude"), (args.f0, "--f0"), (args.f1, "--f1")):
        _finite(v, opt)
    if args.emit_c:
        from ..outputs import check_dir
        _apart(args.output_file, args.emit_c, "-o", "--emit-c")
        check_dir(Path(args.emit_c), "experiment", "the excitation's C")
    d = load_design(args.design)
    exc = X.excitation(d, args.signal, args.seconds, args.amplitude, args.path, f0=args.f0, f1=args.f1,
                       periods=args.periods, register=args.register, divider=args.divider, band=args.band,
                       seed=args.seed)
    if np.ptp(exc.u) == 0:
        raise YkgenError(f"the excitation is constant over its {exc.n} samples (a PRBS bit held longer than the "
                         "record?): nothing would be excited")
    X.check_range(d, exc.u, args.path)
    u, y = X.run(d, exc.u, args.path)
    desc = (f"ykgen experiment {d.name}: {exc.description} on the {args.path} path, {u.size} samples at "
            f"{d.plant.fs:g} Hz")
    files = []
    if args.emit_c:
        from ..codegen.emit import units
        unit = units(d)["u"] if args.path == "secondary" else "source-units"
        files = X.emit_c(exc, d.name, unit, args.emit_c)
    atomic_write(Path(args.output_file).resolve(), X.record_bytes(u, y, d.plant.fs, desc), args.output_file)
    print(f"{desc}; input peak {abs(u).max():.4g}, output peak {abs(y).max():.4g}; wrote {args.output_file}"
          + (f" and {', '.join(files)} to {args.emit_c}" if files else ""))
    return 0


def _is_record(p):
    import numpy as np
    try:
        with np.load(p, allow_pickle=False) as z:
            return "ykgen_experiment" in z.files
    except Exception:
        return False


def _check_record_target(out):
    from .output import check_target
    if Path(out).suffix != ".npz":
        raise YkgenError(f"cannot write '{out}': a record is written as .npz")
    check_target(out, _is_record, "ykgen experiment")
