"""C emission: the design's coefficients rounded to the working type, serialized to JSON with
a hash, rendered through the jinja2 templates beside the hand-written runtime.

Output of ``generate(design, outdir)`` (deterministic: the same design gives the same bytes):
    NAME.h, NAME.c     the public API and the design-specific data and glue
    ykrt.h             the runtime, copied from c_runtime/
    NAME.json          the serialized design the templates render from; its sha256 is
                       NAME_DESIGN_HASH in NAME.h
    NAME.cmake         a CMake fragment; README.md for the firmware engineer
Files are written beside ``outdir`` and swapped in whole (ykgen.outputs).
"""
import hashlib
import json
from importlib import resources
from pathlib import Path

import jinja2
import numpy as np

from .. import __version__
from ..design.assembly import coefficients, linear_matrix
from ..errors import YkgenError
from ..outputs import staged_dir
from .reference import DTYPES, SV_PROBATION_DWELLS

RUNTIME_FILES = ("ykrt.h",)


def literal(v, precision):
    """A C literal that parses back to exactly v's bits in the working type."""
    t = DTYPES[precision]
    x = t(v)
    if not np.isfinite(x):
        raise YkgenError(f"a coefficient ({float(v):.6g}) does not fit in {precision}")
    text = ("%.9g" if precision == "float32" else "%.17g") % float(x)
    if not any(ch in text for ch in ".en"):
        text += ".0"
    back = t(float(text))
    if back.tobytes() != x.tobytes():  # cannot happen for %.9g / %.17g; a guard all the same
        raise YkgenError(f"internal: literal {text} does not round-trip")
    return text + ("f" if precision == "float32" else "")


def rounded(coeffs, precision):
    """Every coefficient rounded to the working type (as float64 numbers, exactly)."""
    t = DTYPES[precision]

    def r(x):
        if isinstance(x, dict):
            return {k: r(v) for k, v in x.items()}
        if x is None or isinstance(x, str) or isinstance(x, (int, np.integer)) and not isinstance(x, bool):
            return x
        a = np.asarray(x, dtype=np.float64)
        return a.astype(t).astype(np.float64)

    out = r(coeffs)
    for k in ("n_pairs", "n_real", "n_dense"):
        for part in ("observer", "t12", "fz"):
            if k in out[part]:
                out[part][k] = int(coeffs[part][k])
    out["basis"]["n_q"] = int(coeffs["basis"]["n_q"])
    out["basis"]["spacing"] = int(coeffs["basis"]["spacing"])
    return out


def _tolist(x):
    if isinstance(x, dict):
        return {k: _tolist(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating,)):
        return float(x)
    return x


def serialize(design, precision=None):
    """The serialized design (a dict) and its hash."""
    precision = precision or design.precision
    if precision == "q31":
        from . import emit_q31, fixed
        return emit_q31.serialize(design, fixed.plan(design), serialize(design, "float64")[0])
    c = rounded(coefficients(design), precision)
    doc = {
        "ykgen": __version__, "name": design.name, "precision": precision,
        "realization": design.realization, "plant": design.plant.name,
        "sample_rate_hz": design.plant.fs,
        "coefficients": _tolist(c),
        "design": {"tones_hz": list(design.tones_hz), "theta_star": design.theta_star.tolist(),
                   "forgetting": design.forgetting, "p0": design.p0, "d_max": design.d_max,
                   "saturation": design.saturation, "basis": design.basis.kind,
                   "n_q": design.basis.n_q, "units": units(design)},
    }
    canon = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return doc, hashlib.sha256(canon.encode()).hexdigest()


#: The built-in plants' units: the strut's piezo command and force-sensor voltage (1 V/N), the
#: GIPSA bench's actuator command and residual-force measurement, both in volts.
BUILTIN_UNITS = {"strut": ("V", "V"), "gipsa": ("V", "V")}


def units(design):
    """{"u": unit of the command, "y": unit of the measurement}: the design file's, else the
    built-in plant's, else the model's own units."""
    p = design.config.get("plant", {})
    u0, y0 = BUILTIN_UNITS.get(design.plant.name, ("model-input-units", "model-output-units"))
    return {"u": p.get("input_unit") or u0, "y": p.get("output_unit") or y0}


def check_precision(design, coeffs, prec):
    """Refuse a precision whose rounding moves a pole of the regulator onto or outside the unit
    circle (observer loop with the design plant, the T12 filters, F(z), the Laguerre pole)."""
    G = design.G
    Ao = linear_matrix(coeffs["observer"])
    B, L, C, F = (np.asarray(coeffs[k]) for k in ("obs_B", "obs_L", "obs_C", "obs_F"))
    cl = np.block([[G.A, np.outer(G.B, F)], [np.outer(L, G.C), Ao + np.outer(B, F) - np.outer(L, C)]])
    checks = {
        "the closed loop of the plant and the central controller": cl,
        "the T12 filters": linear_matrix(coeffs["t12"]),
        "F(z)": linear_matrix(coeffs["fz"]),
    }
    for what, A in checks.items():
        rho = np.max(np.abs(np.linalg.eigvals(A))) if A.size else 0.0
        if not rho < 1.0:
            hint = "use float64" + ("" if design.realization == "modal" else " or the modal realization")
            raise YkgenError(f"precision {prec}: rounding the coefficients moves a pole of "
                             f"{what} to |z| = {rho:.9f}; {hint}")
    b = coeffs["basis"]
    if b["kind"] == "laguerre" and not abs(b["pole"]) < 1.0:
        raise YkgenError(f"precision {prec}: the Laguerre pole rounds onto the unit circle")
    if b["kind"] == "kautz":
        t = np.float32 if prec == "float32" else np.float64
        if not (np.all(np.abs(np.asarray(b["kautz_b"], t)) < 1) and np.all(np.abs(np.asarray(b["kautz_c"], t)) < 1)):
            raise YkgenError(f"precision {prec}: the Kautz pole pair rounds onto the unit circle; "
                             "use float64 or a larger youla.kautz_damping")


def kautz_sections(basis):
    """Whether a Kautz basis has a pole pair of its own in each section (lists of constants)
    rather than one pair for all."""
    return basis["kind"] == "kautz" and np.ndim(basis["kautz_b"]) > 0


def _arr(name, values, precision):
    v = np.atleast_1d(np.asarray(values, float)).ravel()
    if v.size == 0:
        v = np.zeros(1)  # C has no empty arrays; the element is never read
    return {"name": name, "size": v.size, "body": ", ".join(literal(x, precision) for x in v)}


def _linear_part(prefix, part, state, n_macro, inputs, precision, arrays, name):
    """The in-place update call of one linear part; ``inputs`` [(vector, scalar), ...], one
    or two. Returns the call and the tmp size it needs."""
    (v1, s1), (v2, s2) = inputs[0], (inputs[1] if len(inputs) > 1 else (None, "0"))
    b2 = f"{name}_{v2}" if v2 else "0"
    s2 = s2 if v2 else f"({'float' if precision == 'float32' else 'double'})0"
    tail = f"s->{state}, {name}_{v1}, {s1}, {b2}, {s2}, tmp);"
    if part["kind"] == "dense":
        arrays.append(_arr(f"{prefix}_A", part["A"], precision))
        return {"call": f"ykrt_dense_step({n_macro}, {name}_{prefix}_A, {tail}",
                "tmp": int(np.asarray(part["A"]).shape[0])}
    for k in ("re", "im", "real", "dense"):
        key = {"re": "pair_re", "im": "pair_im", "real": "real", "dense": "dense"}[k]
        arrays.append(_arr(f"{prefix}_{k}", part[key], precision))
    call = (f"ykrt_modal_step({part['n_pairs']}, {part['n_real']}, {part['n_dense']}, {name}_{prefix}_re, "
            f"{name}_{prefix}_im, {name}_{prefix}_real, {name}_{prefix}_dense, {tail}")
    return {"call": call, "tmp": int(part["n_dense"])}


def render(design, precision=None):
    """{filename: text} of everything ``generate`` writes."""
    precision = precision or design.precision
    q31 = precision == "q31"
    if q31:
        from . import emit_q31, fixed
        P = fixed.plan(design)
        doc, h = serialize(design, "q31")
        # the header's descriptive limits stay decimal literals (float32 spelling)
        precision = "float32"
    else:
        doc, h = serialize(design, precision)
    c = doc["coefficients"]
    if not q31:
        check_precision(design, c, precision)
    name, NAME = design.name, design.name.upper()
    real = "float" if precision == "float32" else "double"
    arrays = []
    for k in ("obs_B", "obs_L", "obs_C", "obs_F", "t12_B", "t12_C", "fz_B", "fz_C", "theta0"):
        arrays.append(_arr(k, c[k], precision))
    linear = [
        _linear_part("fz", c["fz"], "xf", f"{NAME}_NF", [("fz_B", "eps")], precision, arrays, name),
        _linear_part("t12", c["t12"], "xv", f"{NAME}_NT", [("t12_B", "s->r")], precision, arrays, name),
        _linear_part("t12", c["t12"], "xc", f"{NAME}_NT", [("t12_B", "s->yq")], precision, [], name),
        _linear_part("obs", c["observer"], "xh", f"{NAME}_N", [("obs_B", "s->u"), ("obs_L", "eps")],
                     precision, arrays, name),
    ]
    b = c["basis"]
    nq = b["n_q"]
    bank_len = {"laguerre": nq, "kautz": 3 * nq // 2}.get(b["kind"], (nq - 1) * b["spacing"])
    consts = [{"name": "umax", "value": literal(c["u_max"], precision)},
              {"name": "ymax", "value": literal(c["y_max"], precision)},
              {"name": "tmax", "value": literal(c["theta_max"], precision)},
              {"name": "p0", "value": literal(c["p0"], precision)},
              {"name": "d_max", "value": literal(c["d_max"], precision)},
              {"name": "inv_lambda", "value": literal(c["inv_lambda"], precision)},
              {"name": "holdoff", "value": f"{int(c['holdoff'])}u"}]
    if b["kind"] == "laguerre":
        consts += [{"name": "pole", "value": literal(b["pole"], precision)},
                   {"name": "gain", "value": literal(b["gain"], precision)},
                   {"name": "allpass", "value": literal(b["allpass_gain"], precision)}]
    sections = kautz_sections(b)
    if b["kind"] == "kautz":
        pairs = (("kb", b["kautz_b"]), ("kc", b["kautz_c"]), ("ka1", b["kautz_a1"]),
                 ("kmc", -np.asarray(b["kautz_c"], float)), ("kg0", b["kautz_g0"]), ("kg1", b["kautz_g1"]))
        if sections:
            arrays += [_arr(f"kautz_{k[1:]}", v, precision) for k, v in pairs]
        else:
            consts += [{"name": k, "value": literal(v, precision)} for k, v in pairs]
    vf = c.get("vf")
    if vf:
        consts += [{"name": k, "value": literal(vf[v], precision)} for k, v in
                   (("vf_a", "a"), ("vf_g", "g"), ("inv_lambda_min", "inv_lambda_min"))]
    vf_s0 = literal(vf["s0"] if vf else 0.0, precision)
    sv = c.get("supervisor")
    if sv:
        consts += [{"name": k, "value": literal(sv[k], precision)} for k in ("kappa", "floor", "growth", "theta_watch", "avg")]
        consts += [{"name": "sv_" + k, "value": f"{int(sv[k])}u"} for k in
                   ("window", "growth_windows", "ratio_windows", "dwell_windows", "dwell_max_windows", "avg_windows")]
        consts.append({"name": "sv_probation_dwells", "value": f"{SV_PROBATION_DWELLS}u"})
    reg_period = int(c.get("reg_period", 0))
    if reg_period:
        arrays.append(_arr("reg_rows", c["reg_rows"], precision))
        arrays.append(_arr("reg_targets", c["reg_targets"], precision))
    N, NT, NF = len(c["obs_C"]), len(c["t12_C"]), len(c["fz_C"])
    ctx = dict(name=name, NAME=NAME, version=__version__, hash=h, plant=design.plant.name,
               fs=f"{design.plant.fs:g}", fs_literal=f"{design.plant.fs:.17g}", precision="q31" if q31 else precision,
               ylim_literal=literal(c["y_max"], precision), tlim_literal=literal(c["theta_max"], precision),
               ulim_literal=literal(c["u_max"], precision), units=doc["design"]["units"],
               period_literal=repr(float(design.plant.dt)),
               y_fs_literal=literal(design.config["simulation"]["adc_full_scale"], precision),
               u_fs_literal=literal(design.config["simulation"]["dac_full_scale"], precision),
               realization=design.realization, basis=b["kind"], nq=nq, real=real, N=N, NT=NT, NF=NF,
               kautz_sections=sections, NBANK_decl=max(1, bank_len), NU_decl=max(1, nq * (nq - 1) // 2), bank_len=bank_len,
               spacing=b["spacing"], arrays=arrays, consts=consts, linear=linear,
               tmp_size=max([1] + [part["tmp"] for part in linear]), holdoff=int(c["holdoff"]),
               reg_period=reg_period, vf=bool(vf), vf_s0=vf_s0, sv=bool(sv),
               sv_window=int(sv["window"]) if sv else 0, sv_dwell_s=(f"{sv['dwell_windows'] * sv['window'] * design.plant.dt:g}" if sv else "0"),
               q31=False, q={})
    runtime = RUNTIME_FILES
    source = "source.c.j2"
    if q31:
        ctx.update(emit_q31.context(design, P, NAME, name), real="int32_t")
        runtime, source = ("ykrt_q31.h",), "source_q31.c.j2"
    mem = memory(ctx, ctx["arrays"], ctx["consts"])
    env = jinja2.Environment(loader=jinja2.FunctionLoader(_template), keep_trailing_newline=True,
                             undefined=jinja2.StrictUndefined, autoescape=False, finalize=_inert)
    files = {
        f"{name}.h": env.get_template("header.h.j2").render(**ctx),
        f"{name}.c": env.get_template(source).render(**ctx),
        f"{name}.json": json.dumps(dict(doc, hash=h), indent=1, sort_keys=True) + "\n",
        f"{name}.cmake": env.get_template("cmake.j2").render(**ctx),
        "README.md": env.get_template("readme.md.j2").render(**ctx, flops=flop_count(c), **mem),
    }
    for f in runtime:
        files[f] = resources.files("ykgen.c_runtime").joinpath(f).read_text()
    return files


# What no value pasted into C, CMake or Markdown may hold: an end or start of a comment, a line
# break (a CMake or // comment ends there), a backslash (line continuation), a quote, or a
# trigraph (gcc -std=c99 reads ??/ as a backslash).
_UNSAFE = ("*/", "/*", "\n", "\r", "\\", '"', "??", "`")


def _inert(value):
    """jinja2's finalize: every interpolated value is checked to be inert text."""
    text = str(value)
    if not text.isascii() or not text.isprintable() or any(u in text for u in _UNSAFE):
        raise YkgenError(f"refusing to paste {text[:40]!r} into the generated files: it is not plain "
                         "printable ASCII without quotes, backslashes or comment markers")
    return text


def memory(ctx, arrays, consts):
    """Host-independent memory figures for the firmware README: the state struct (reals, then
    its 32-bit integer fields) and the coefficient data."""
    size = 8 if ctx["real"] == "double" else 4
    nq = ctx["nq"]
    reals = (ctx["N"] + 2 * ctx["NT"] + ctx["NF"] + 2 * ctx["NBANK_decl"] + 6 * nq + ctx["NU_decl"] + 10)
    # head_r, head_v, status, adapt, the three counters, hold, phase, and the supervisor's
    # thirteen (and q31's clip counter)
    ints = (23 if ctx["q31"] else 22) * 4
    pad = (-ints) % size
    # q31's constants are macros, folded into the code
    n_real_consts = 0 if ctx["q31"] else len([c for c in consts if c["name"] != "holdoff"
                                              and not c["name"].startswith("sv_")])
    return {"state_bytes": reals * size + ints + pad, "coeff_bytes": (sum(a["size"] for a in arrays) + n_real_consts) * size}


def _template(name):
    # ykgen.templates is its own package (the design card's top-level templates/ folder).
    return resources.files("ykgen.templates").joinpath(name).read_text()


def flop_count(c):
    """Floating-point operations of one output + update, as designed (for the firmware README
    and the sizing report)."""
    def lin(part, n, n_inputs):
        if part["kind"] == "dense":
            body = 2 * n * n - n
        else:
            np2, nr, nd = 2 * part["n_pairs"], part["n_real"], part["n_dense"]
            body = 3 * np2 + nr + nd * (2 * nd - 1)
        return body + 2 * n * n_inputs
    N, NT, NF, nq = len(c["obs_C"]), len(c["t12_C"]), len(c["fz_C"]), c["basis"]["n_q"]
    dot = lambda n: 2 * n - 1  # noqa: E731
    kind = c["basis"]["kind"]
    # per section: pole pair 4, even output 3, odd output 1, all-pass 3 (a1 w1 shared)
    bank = {"laguerre": 2 + 2 * (nq - 1), "kautz": 11 * (nq // 2)}.get(kind, 0)
    bank_adv = 2 * (nq - 1) * 3 // 2 if kind == "laguerre" else 0
    ud = nq * (nq - 1) + nq + (nq * 8) + nq * (nq - 1) * 2 + nq
    total = (1 + dot(N)            # eps
             + 2 * dot(NT)         # v, c
             + 2 * bank + nq       # both banks' outputs, phi
             + 2 + dot(nq) + ud + 2 * nq   # e0, e~, U-D, theta
             + lin(c["fz"], NF, 1) + 2 * bank_adv
             + 2 * lin(c["t12"], NT, 1) + lin(c["observer"], N, 2)
             + dot(NF) + dot(nq) + dot(N) + 1 + 2   # prepare
             + (6 if c.get("vf") else 0))  # variable forgetting: power 4, 1/lambda 2
    return int(total)


def generate(design, outdir, precision=None):
    """Render, then write through :func:`ykgen.outputs.staged_dir`: ``outdir`` must be new,
    empty or an unchanged earlier output of ``ykgen generate``; it is replaced in one step."""
    files = render(design, precision)
    with staged_dir(Path(outdir), "generate", "the generated code", {"design": design.name}) as tmp:
        for fname, text in files.items():
            (tmp / fname).write_text(text)
    return sorted(files)
