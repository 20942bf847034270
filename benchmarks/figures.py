"""Every figure the README and docs/ quote, regenerated from fresh runs and compared with the
pages.

A figure on a page carries a tag right after its number: ``-32.47<!--f:sim-strut:PATH-->``,
where ``sim-strut`` names a source below and PATH a value in the source's JSON document
(dotted keys; list indices as numbers). Without a PATH (``4.31<!--f:design-strut-->``) the
number must appear, as quoted, in the source's printed output. An indented block that shows a
command's output is preceded by ``<!--out:SOURCE-->``: each of its lines (other than the
``$ command`` lines and ``...``) must be a line of the fresh output, with every number in it
agreeing; a line that ends in ``...`` need only begin a fresh line.

The agreement rule, which the pages state: a quoted number agrees with a fresh value when
they differ by at most one unit of the quoted number's last digit (``-32.47`` holds for a fresh
value in [-32.48, -32.46]). The runs are seeded, so a fresh run on another machine gives the
same figures up to the last bits of its floating-point library.

    python benchmarks/figures.py [SOURCE ...]     # check; exit status 1 on a disagreement
    python benchmarks/figures.py --update [SOURCE ...]   # rewrite the quoted numbers in place
    python benchmarks/figures.py --list
"""
import argparse
import contextlib
import io
import json
import re
import sys
import tempfile
from pathlib import Path

import ykgen  # noqa: F401  (before numpy: it chooses NumPy's kernels, as the ykgen command does)

ROOT = Path(__file__).resolve().parent.parent


def pages(root=ROOT):
    return ["README.md"] + sorted(f"docs/{p.name}" for p in (root / "docs").glob("*.md"))

NUM = r"[-+]?\d+(?:[ ,]\d{3})*(?:\.\d+)?(?:e[-+]?\d+)?"
TAG = re.compile(rf"(?P<num>{NUM})(?P<gap>[^<\s]{{0,3}})<!--f:(?P<src>[\w-]+)(?::(?P<path>[\w.-]+))?-->")
BLOCK = re.compile(r"<!--out:(?P<src>[\w-]+)-->\n\n(?P<body>(?:(?: {4}.*)?\n)+)")
# a number, not the digits of a name (case2, x0.95, rv32imac): those are text, compared as such
TOKEN = re.compile(rf"(?<![A-Za-z_]){NUM}")


# -- the sources: each returns (printed text, JSON document) ----------------------------------

def _cli(args, json_out=True):
    from ykgen.cli import main
    with tempfile.TemporaryDirectory() as tmp:
        extra = ["--json", str(Path(tmp) / "out.json")] if json_out else []
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(list(args) + extra)
        if rc != 0:
            raise RuntimeError(f"ykgen {' '.join(args)} exited with {rc}")
        doc = json.loads((Path(tmp) / "out.json").read_text()) if json_out else {}
    return buf.getvalue(), doc


def _hinf(name):
    """The report's H-infinity section alone: gamma and case one's attenuation with the paper's
    H-infinity controller, beside the adaptive regulator's."""
    import warnings
    from ykgen.design import assembly as D
    from ykgen.analysis import report as R, simulate as S
    from ykgen.codegen import verify as V
    d = D.load_design(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K, gamma, order, full = R.hinf_baseline(d)
    sc = S.scenario(d, "case1")
    rh = S.run(d, sc, "float64", regulator=R.LTIRegulator(K, d.basis.n_q))
    make = V.compiled(d)   # the reference's bits, faster
    doc = {"gamma": gamma, "model_order": order, "full_order": full,
           "attenuation_db": rh.metrics["segments"][0]["attenuation_db"],
           "adaptive_attenuation_db": S.run(d, sc, regulator=make()).metrics["segments"][0]["attenuation_db"]}
    return json.dumps(doc), doc


def _spec(name, precision="float32"):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bench_gipsa_spec
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        doc = bench_gipsa_spec.main([name, "--no-robustness", "--processes", "1", "--engine", "c",
                                     "--precision", precision])
    return buf.getvalue(), doc


def _modes(name):
    """The secondary path's poles and zeros as natural frequency (Hz) and damping, one a line
    (the numbers a page quotes about the plant)."""
    import numpy as np
    from ykgen.design import assembly as D
    from ykgen.analysis import report as R
    d = D.load_design(name)
    lines = []
    for kind, roots in (("pole", d.G.poles()), ("zero", R._zeros(d.G))):
        for z in roots:
            if abs(z) < 1e-9 or z.imag < 0:
                continue
            s_ = np.log(z) / d.G.dt
            wn = abs(s_)
            lines.append(f"{kind} {wn / (2 * np.pi):.1f} Hz {wn / (2 * np.pi):.2f} Hz damping "
                         f"{-s_.real / wn:.3f} {-s_.real / wn:.2f} decay {-1 / s_.real:.1f} s {-1 / s_.real:.0f} s")
    return "\n".join(lines), {}


#: the model error the strut's robustness pages quote: the issue's own mismatch grid
STATED = {"uncertainty.frequency_scale": [0.95, 1.05], "uncertainty.damping_scale": [0.5, 2.0],
          "uncertainty.gain_scale": [0.7, 1.4], "uncertainty.extra_delay": 1}


def _uncertainty(name):
    """`ykgen design`'s stated-uncertainty lines for the example with STATED added."""
    from ykgen.design import assembly as D, uncertainty as U
    d = D.load_design(name, STATED)
    res = U.check(d)
    return U.summary(d, res), res


def _identify():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bench_identify
    doc = bench_identify.run(verify=False, gipsa=False)
    return bench_identify.report(doc), doc


def _bench(module, args):
    """A benchmark script's printed table and its --json document."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    mod = __import__(module)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            mod.main(list(args) + ["--json", str(out)])
        return buf.getvalue(), json.loads(out.read_text())


SIZE_TARGETS = ["cortex-m4f", "cortex-m7d", "cortex-m0plus", "rv32imf", "rv32imac"]

SOURCES = {
    "modes-strut": lambda: _modes("strut"),
    "modes-gipsa": lambda: _modes("gipsa"),
    "sim-strut": lambda: _cli(["simulate", "strut", "--engine", "c"]),
    "faults-strut": lambda: _cli(["simulate", "strut", "--scenario", "faults", "--engine", "c"]),
    "design-strut": lambda: _cli(["design", "strut"], json_out=False),
    "verify-strut": lambda: _cli(["verify", "strut"]),
    "hinf-strut": lambda: _hinf("strut"),
    "hinf-gipsa": lambda: _hinf("gipsa"),
    "size-strut": lambda: _cli(["size", "strut", "--seconds", "0.1"]
                               + [a for t in SIZE_TARGETS for a in ("--target", t)]),
    "size-fit": lambda: _cli(["size", "strut", "--target", "cortex-m4f", "--fit-orders", "--seconds", "0.05"]),
    "pil-strut": lambda: _cli(["pil", "strut", "--target", "cortex-m4f", "--scenario", "case1", "--seconds", "2"]),
    "spec-gipsa": lambda: _spec("gipsa"),
    "identify-strut": _identify,
    "uncertainty-strut": lambda: _uncertainty("strut"),
    "uncertainty-gipsa": lambda: _uncertainty("gipsa"),
    "robustness-strut": lambda: _cli(["robustness", "strut", "--engine", "c"]),
    "supervisor-strut": lambda: _bench("bench_supervisor", ["strut", "--seconds", "0.2"]),
    "mismatch-strut": lambda: _bench("bench_mismatch", ["strut", "--no-central"]),
    "mismatch-gipsa": lambda: _bench("bench_mismatch", ["gipsa", "--frequency", "0.95", "0.97", "1.03", "1.05",
                                                        "--damping", "0.5", "2", "--gain", "--delay",
                                                        "--unsupervised"]),
    "hexapod": lambda: _bench("bench_hexapod", []),
    "rtl-strut": lambda: _cli(["size", "strut", "--target", "vexriscv-rtl", "--seconds", "0.01"]),
    "rtl-q31": lambda: _cli(["size", "strut", "--precision", "q31", "--target", "vexriscv-rtl", "--seconds", "0.01"]),
    "spec-gipsa-q31": lambda: _spec("gipsa", "q31"),
    "ranges-strut": lambda: _cli(["ranges", "strut", "--scenario", "case1", "--seconds", "2"]),
    "ranges-q31": lambda: _cli(["ranges", "strut", "--precision", "q31"]),
    "fixed": lambda: _bench("bench_fixed", []),
    "size-q31": lambda: _cli(["size", "strut", "--precision", "q31", "--seconds", "0.05", "--no-compare"]
                             + [a for t in ("cortex-m0plus", "rv32imac", "rv32imf", "cortex-m4f", "cortex-m7d")
                                for a in ("--target", t)]),
    "design-hexapod": lambda: _cli(["design", "hexapod"], json_out=False),
    "central-weight-gipsa": lambda: _bench("bench_central_weight", []),
    "basis-tolerance-gipsa": lambda: _bench("bench_basis_tolerance", []),
}


# -- the pages ----------------------------------------------------------------------------

def parse(root=ROOT):
    """Every tag and every output block: ([(page, num, src, path)], [(page, src, [lines])])."""
    tags, blocks = [], []
    for page in pages(root):
        text = (root / page).read_text()
        for m in TAG.finditer(text):
            tags.append((page, m["num"], m["src"], m["path"]))
        for m in BLOCK.finditer(text):
            lines = [ln[4:] for ln in m["body"].splitlines() if ln.strip()]
            blocks.append((page, m["src"], [ln for ln in lines if not ln.startswith("$") and ln.strip() != "..."]))
    return tags, blocks


def _value(quoted):
    return float(quoted.replace(" ", "").replace(",", ""))


def _unit(quoted):
    """One unit of the quoted number's last digit."""
    mant = quoted.lower().split("e")[0]
    exp = int(quoted.lower().split("e")[1]) if "e" in quoted.lower() else 0
    dec = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (exp - dec)


def agrees(quoted, fresh):
    """The pages' rule: at most one unit of the quoted number's last digit apart."""
    return abs(_value(quoted) - float(fresh)) <= _unit(quoted) * (1 + 1e-9)


def lookup(doc, path):
    """A value by dotted path; in a list of records, a key that is not a number picks the record
    whose "scenario" or "target" is that key (``scenarios.case1.segments.0.sigma_on``)."""
    v = doc
    for k in path.split("."):
        if isinstance(v, list) and not k.isdigit():
            hits = [x for x in v if isinstance(x, dict) and k in (x.get("scenario"), x.get("target"))]
            if not hits:
                raise KeyError(f"no record '{k}' in the source's document (path {path})")
            v = hits[0]
        elif isinstance(v, list):
            v = v[int(k)]
        elif k in v:
            v = v[k]
        else:
            raise KeyError(f"no '{k}' in the source's document (path {path})")
    return v


def line_agrees(quoted, fresh, prefix=False):
    """Same text (or, with ``prefix``, the start of it), and every number agreeing by the rule."""
    q_nums, f_nums = TOKEN.findall(quoted), TOKEN.findall(fresh)
    qs, fs = TOKEN.sub("#", quoted), TOKEN.sub("#", fresh)
    if prefix:
        if not fs.startswith(qs):
            return False
        f_nums = f_nums[:len(q_nums)]
    elif qs != fs or len(q_nums) != len(f_nums):
        return False
    return all(agrees(q, _value(f)) for q, f in zip(q_nums, f_nums))


def check_source(src, text, doc, root=ROOT):
    """Disagreements of the pages with one source's fresh (text, doc): a list of strings."""
    tags, blocks = parse(root)
    bad = []
    fresh_lines = text.splitlines()
    for page, num, s, path in tags:
        if s != src:
            continue
        if path:
            try:
                v = lookup(doc, path)
            except (KeyError, IndexError, ValueError) as e:
                bad.append(f"{page}: {num} <{src}:{path}>: {e}")
                continue
            if not agrees(num, v):
                bad.append(f"{page}: {num} <{src}:{path}>: fresh {v!r}")
        elif not any(agrees(num, _value(t)) and _unit(t) == _unit(num) for t in TOKEN.findall(text)):
            bad.append(f"{page}: {num} <{src}>: not in the fresh output")
    for page, s, lines in blocks:
        if s != src:
            continue
        for ln in lines:
            if ln.endswith("..."):
                ok = any(line_agrees(ln[:-3].rstrip(), f, prefix=True) for f in fresh_lines)
            else:
                ok = any(line_agrees(ln, f) for f in fresh_lines)
            if not ok:
                bad.append(f"{page}: block <{src}>: no fresh line agrees with: {ln}")
    return bad


def _closest(quoted, fresh_lines):
    """The fresh line of the same text as ``quoted`` (numbers aside) with the fewest numbers
    that disagree; a quoted line ending in '...' keeps its length."""
    tail = quoted.endswith("...")
    head = quoted[:-3].rstrip() if tail else quoted
    hs = TOKEN.sub("#", head)
    best, score = None, None
    for f in fresh_lines:
        fs = TOKEN.sub("#", f)
        if not (fs.startswith(hs) if tail else fs == hs):
            continue
        qn, fn = TOKEN.findall(head), TOKEN.findall(f)
        sc = sum(not agrees(a, _value(b)) for a, b in zip(qn, fn))
        if score is None or sc < score:
            # the fresh line, cut after as many numbers and as much text as the quote had
            cut = f
            if tail:
                n = len(TOKEN.findall(head))
                ms = list(TOKEN.finditer(f))
                end = ms[n - 1].end() if n else 0
                rest = len(hs) - len(TOKEN.sub("#", f[:end]))
                cut = f[:end + max(rest, 0)] + " ..."
            best, score = cut, sc
    return best


def update_source(src, text, doc, root=ROOT):
    """Rewrite the pages' tagged numbers of ``src`` with the fresh values, keeping each one's
    digits; returns the number of figures changed."""
    changed = 0
    for page in pages(root):
        p = root / page
        old = p.read_text()

        def repl(m):
            nonlocal changed
            if m["src"] != src or not m["path"]:
                return m[0]
            v = float(lookup(doc, m["path"]))
            num = m["num"]
            mant = num.split("e")[0]
            dec = len(mant.split(".")[1]) if "." in mant else 0
            new = f"{v:.{dec}f}"
            if " " in num and "." not in num:
                new = f"{int(round(v)):,}".replace(",", " ")
            changed += new != num
            return new + m["gap"] + m[0][len(num) + len(m["gap"]):]
        new = TAG.sub(repl, old)

        def block(m):
            nonlocal changed
            if m["src"] != src:
                return m[0]
            out = []
            for ln in m["body"].split("\n"):
                body = ln[4:]
                if ln.startswith("    ") and body.strip() not in ("", "...") and not body.startswith("$"):
                    fresh = _closest(body, text.splitlines())
                    if fresh is not None and fresh != body:
                        changed += 1
                        ln = "    " + fresh
                out.append(ln)
            return m[0][:m.start("body") - m.start()] + "\n".join(out)
        new = BLOCK.sub(block, new)
        if new != old:
            p.write_text(new)
    return changed


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sources", nargs="*", help="sources to run (default: all)")
    ap.add_argument("--update", action="store_true", help="rewrite the quoted numbers from the fresh runs")
    ap.add_argument("--list", action="store_true", help="list the sources and how many figures each has")
    a = ap.parse_args(argv)
    tags, blocks = parse()
    if a.list:
        for s in SOURCES:
            n = sum(t[2] == s for t in tags) + sum(len(b[2]) for b in blocks if b[1] == s)
            print(f"{s:14s} {n} figures")
        return 0
    unknown = sorted({t[2] for t in tags} - set(SOURCES)) + [s for s in a.sources if s not in SOURCES]
    if unknown:
        print(f"unknown sources: {', '.join(unknown)}", file=sys.stderr)
        return 2
    bad = []
    for s in a.sources or list(SOURCES):
        text, doc = SOURCES[s]()
        if a.update:
            print(f"{s}: {update_source(s, text, doc)} figures rewritten")
        b = check_source(s, text, doc)
        print(f"{s}: {'all agree' if not b else f'{len(b)} disagree'}")
        for x in b:
            print("  " + x)
        bad += b
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
