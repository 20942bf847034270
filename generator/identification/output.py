"""What ``ykgen identify`` writes: the design file (the identified paths as ``[plant.secondary]``
and ``[plant.primary]`` tables, the provenance in comments) and the validation page."""
import re
from pathlib import Path

import numpy as np


#: the first line of a design file ykgen identify wrote: such a file may be written again
MARKER = "# ykgen identify:"


def _num(x):
    return repr(float(x))


def _vector(v):
    return "[" + ", ".join(_num(x) for x in np.ravel(v)) + "]"


def _matrix(M):
    return "[\n" + "".join(f"    {_vector(r)},\n" for r in np.atleast_2d(M)) + "]"


def _conditioned(model):
    """The model in the coordinates the design uses (real modal form, each mode's input and
    output vectors of equal norm): the file is readable and its numbers well scaled."""
    from ..design.plant import StateSpace, conditioned
    s = conditioned(StateSpace(model.A, model.B, model.C, model.dt))
    return s.A, s.B, s.C


def without_plant(text):
    """A design file's text without its [plant] tables and top-level plant.* keys (and with
    no name line), so that the identified ones take their place. A table header is a line
    that is only [name] (a name starts with a letter), so that an array's row such as [0.5],
    is not taken for one."""
    out, skip = [], False
    for line in text.splitlines():
        head = re.fullmatch(r"\s*\[\s*([A-Za-z_][\w.-]*)\s*\]\s*(#.*)?", line)
        if head:
            skip = head.group(1) == "plant" or head.group(1).startswith("plant.")
        top = not out_has_header(out)
        if skip or top and re.match(r"\s*(name|plant\.[\w.]+)\s*=", line):
            continue
        out.append(line)
    return "\n".join(out).strip("\n")


def out_has_header(lines):
    return any(re.match(r"\s*\[", ln) for ln in lines)


def design_text(results, name, command, like=None):
    """The design file: a name, the settings of the design file ``like`` (its text; none: the
    defaults), and the identified plant's tables, every number in full precision."""
    lines = [f"{MARKER} identified plant, written by `{command}`"]
    if like is None:
        lines.append("# Add your tones, scenarios and settings (docs/design-file.md), then: ykgen design THIS_FILE")
    lines += [f'name = "{name}"', ""]
    if like is not None:
        lines += [without_plant(like), ""]
    r0 = results[0]
    lines += ["[plant]", f"sample_rate_hz = {_num(r0.record.fs)}"]
    if like is not None:
        # the units of the --like design's plant are the record's too
        try:
            import tomllib
        except ImportError:  # Python 3.10
            import tomli as tomllib
        old = tomllib.loads(like).get("plant", {})
        lines += [f'{k} = "{old[k]}"' for k in ("input_unit", "output_unit") if isinstance(old.get(k), str)]
    if r0.model.D != 0.0 and r0.path == "secondary":
        lines.append("computational_delay = true   # the identified secondary path has a direct feedthrough")
    lines.append("")
    for r in results:
        m, rec, t = r.model, r.record, r.tests
        A, B, C = _conditioned(m)
        lines += [f"# {r.path} path: {rec.source} ({rec.n} samples at {rec.fs:g} Hz, input '{rec.input_name}', "
                  f"output '{rec.output_name}')"]
        lines += [f"#   {n}" for n in rec.notes]
        how = "Akaike's criterion" if m.chosen_by == "aic" else "given"
        lines.append(f"#   method: N4SID (nfoursid, {m.block_rows} block rows) for A and C"
                     + (", its poles refined on the output error" if m.refined else "")
                     + f", B and D by least squares on the output error; order {m.order} ({how})")
        lines += [f"#   {n}" for n in r.notes]
        lines.append(f"#   fit on the held-out {100 * (rec.n - r.split) / rec.n:.0f} %: {r.fit_percent:.1f} % "
                     f"(normalized RMS); residuals white: {'yes' if t['white'] else 'no'} (p = {t['whiteness_p']:.2g}), "
                     f"independent of the input: {'yes' if t['independent'] else 'no'} (p = {t['independence_p']:.2g})")
        f = r.frequency
        if f["band_hz"]:
            lines.append(f"#   gain within {f['max_gain_error_db']:.2f} dB of the H1 estimate over "
                         f"{f['band_hz'][0]:.1f}-{f['band_hz'][1]:.1f} Hz (coherence >= {f['coherence_min']:g})")
        lines += [f"[plant.{r.path}]", f"sample_rate_hz = {_num(rec.fs)}", f"A = {_matrix(A)}", f"B = {_vector(B)}",
                  f"C = {_vector(C)}", f"D = {_num(m.D)}", ""]
    lines += uncertainty_hint(results, like)
    return "\n".join(lines)


def uncertainty_hint(results, like):
    """The secondary path's gain error from the validation, as a commented [uncertainty]
    section that ``ykgen design`` checks once uncommented (docs/robustness.md): a comment, so
    that a design file identify writes never fails ``generate`` by itself."""
    sec = next((r for r in results if r.path == "secondary"), None)
    if sec is None or not sec.frequency["band_hz"] or (like is not None and re.search(r"^\s*\[uncertainty\]", like, re.M)):
        return []
    e = float(sec.frequency["max_gain_error_db"])
    lo, hi = np.floor(1000 * 10 ** (-e / 20)) / 1000, np.ceil(1000 * 10 ** (e / 20)) / 1000
    return [f"# The validation puts the secondary path's gain within {e:.2f} dB of the H1 estimate. To have",
            "# `ykgen design` check the design against that (and against what else you know of the",
            "# model's error, docs/robustness.md, \"Stated uncertainty\"), uncomment:",
            "# [uncertainty]", f"# gain_scale = [{lo:g}, {hi:g}]", ""]


def default_name(out):
    """The design's name from the output file's stem, if it is a C identifier; else 'identified'."""
    stem = Path(out).stem
    return stem if re.fullmatch(r"[a-z][a-z0-9_]{0,30}", stem) else "identified"


def _first_line_is_ours(p):
    try:
        return p.read_text().split("\n", 1)[0].startswith(MARKER)
    except (OSError, UnicodeDecodeError):
        return False


def check_target(out, ours=_first_line_is_ours, who="ykgen identify"):
    """Fail before any work unless ``out`` is new or a file ``who`` wrote (``ours(path)``)."""
    from ..outputs import check_new_or_own
    check_new_or_own(out, ours, who)


def write(out, text):
    from ..outputs import atomic_write
    check_target(out)
    atomic_write(Path(out).resolve(), text, out)
