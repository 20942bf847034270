"""``ykgen verify --matrix``: the emitted C built with several compilers and flag sets, each
run on the inputs of the usual proof, every state compared with the reference as bits.

The reference's states are recorded once per input sequence (its closed-loop scenarios and the
random sequences of ``verify``); each build is a small host program that replays the same
measurements and dumps ``NAME_t`` after init and after every update. A NaN equals a NaN of
any payload, as in ``verify``.
"""
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import YkgenError
from .reference import DTYPES, Regulator
from ..targets.emulate import INT_BYTES
from .verify import (LAYOUT, Mismatch, _dims, _hexbits, delay_length, random_sequence, ref_row, state_sizes,
                     STATUS_FIELDS)

BASE_FLAGS = "-std=c99 -ffp-contract=off"
#: The default matrix: every optimization level, with and without the host's vector units,
#: and GNU C without -ffp-contract=off (the runtime's pragmas keep contraction off there).
DEFAULT_FLAGS = [f"{BASE_FLAGS} {o}" for o in ("-O0", "-O1", "-O2", "-O3", "-Os", "-O2 -march=native",
                                               "-O3 -march=native")] + ["-std=gnu99 -O3 -march=native"]

HARNESS = r"""/* replays measurements from argv[1] and dumps the state to argv[2] after every step */
#include <stdio.h>
#include "NAME.h"
int main(int argc, char **argv)
{
    static NAME_t s;
    unsigned char act;
    NAME_real_t y;
    FILE *in, *out;
    if (argc != 3) { return 2; }
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (!in || !out) { return 2; }
    NAME_init(&s);
    fwrite(&s, sizeof s, 1, out);
    while (fread(&act, 1, 1, in) == 1 && fread(&y, sizeof y, 1, in) == 1) {
        if (act == 1u) { NAME_set_adaptation(&s, NAME_ADAPT_FROZEN); }
        if (act == 2u) { NAME_set_adaptation(&s, NAME_ADAPT_ON); NAME_reset_adaptation(&s); }
        NAME_update(&s, y);
        fwrite(&s, sizeof s, 1, out);
    }
    fclose(in);
    return fclose(out) == 0 ? 0 : 3;
}
"""


def compilers():
    """{name: command} of the host C compilers found: gcc, clang, and zig's clang (ziglang)."""
    out = {}
    for name in ("gcc", "clang"):
        if shutil.which(name):
            out[name] = [name]
    try:
        import ziglang  # noqa: F401
        out["zig"] = [sys.executable, "-m", "ziglang", "cc"]
    except ImportError:
        pass
    return out


def version(cmd):
    try:
        p = subprocess.run(cmd + ["--version"], capture_output=True, text=True, timeout=60)
        return p.stdout.splitlines()[0].strip() if p.stdout else "?"
    except (OSError, subprocess.TimeoutExpired):
        return "?"


@dataclass
class Sequence:
    """One input sequence: the actions (0 update, 1 freeze then update, 2 adapt + reset then
    update), the measurements, and the reference's state vectors and status after init and
    after every update."""
    name: str
    actions: np.ndarray
    ys: np.ndarray
    states: np.ndarray
    status: np.ndarray


def record(design, precision, dm, scenarios, random_runs, random_samples, seed=0):
    """The reference's states on the inputs of ``verify``."""
    from ..analysis import simulate as sim
    from ..design.assembly import coefficients
    coeffs = coefficients(design)
    sizes, t = state_sizes(dm), DTYPES[precision]
    seqs = []
    for name in scenarios:
        sc = sim.scenario(design, name)
        ref = Regulator(coeffs, precision)
        rows, stats, ys = [], [], []
        r0, s0 = ref_row(ref, sizes, t)
        rows.append(r0)
        stats.append(s0)

        def on_sample(k, y, r):
            ys.append(y)
            v, s = ref_row(r, sizes, t)
            rows.append(v)
            stats.append(s)
        run = sim.fault_run if sc.faults else sim.run
        run(design, sc, precision, on_sample=on_sample, regulator=ref)
        seqs.append(Sequence(f"scenario {name}", np.zeros(len(ys), np.uint8), np.asarray(ys, t),
                             np.array(rows), np.array(stats)))
    rng = np.random.default_rng(seed)
    for i in range(random_runs):
        ys, actions = random_sequence(rng, random_samples, coeffs)
        ref = Regulator(coeffs, precision)
        r0, s0 = ref_row(ref, sizes, t)
        rows, stats = [r0], [s0]
        for a, y in zip(actions, ys):
            if a == 1:
                ref.adapt = False
            elif a == 2:
                ref.adapt = True
                ref.reset_adaptation()
            ref.update(t(y))
            v, s = ref_row(ref, sizes, t)
            rows.append(v)
            stats.append(s)
        seqs.append(Sequence(f"random sequence {i}", actions, np.asarray(ys, t), np.array(rows), np.array(stats)))
    return seqs


def build(cmd, flags, directory, name, workdir):
    """The replay program of ``directory``'s regulator, built with ``cmd`` and ``flags``."""
    workdir.mkdir(parents=True, exist_ok=True)
    src = workdir / "replay.c"
    src.write_text(HARNESS.replace("NAME_ADAPT", f"{name.upper()}_ADAPT").replace("NAME", name))
    exe = workdir / "replay"
    p = subprocess.run(cmd + shlex.split(flags) + ["-I", str(directory), str(src), str(directory / f"{name}.c"),
                                                   "-o", str(exe)], capture_output=True, text=True)
    if p.returncode != 0:
        lines = p.stderr.strip().splitlines()
        return None, next((ln for ln in lines if "error" in ln), lines[-1] if lines else "failed").strip()
    return exe, None


def replay(exe, seq, dm, precision, delay_len, workdir):
    """Run ``exe`` on ``seq``; the first Mismatch or None."""
    t = DTYPES[precision]
    rec = np.zeros(len(seq.ys), dtype=[("a", np.uint8), ("y", t)])
    rec["a"], rec["y"] = seq.actions, seq.ys
    inp, out = workdir / "in.bin", workdir / "out.bin"
    inp.write_bytes(rec.tobytes())  # packed: one action byte, then the measurement
    p = subprocess.run([str(exe), str(inp), str(out)], capture_output=True, text=True)
    if p.returncode != 0:
        return Mismatch(seq.name, -1, "run", 0, "exit 0", f"exit {p.returncode}")
    raw = np.frombuffer(out.read_bytes(), np.uint8)
    n_rows = len(seq.ys) + 1
    if raw.size % n_rows:
        return Mismatch(seq.name, -1, "dump", 0, f"{n_rows} rows", f"{raw.size} bytes")
    rows = raw.reshape(n_rows, -1)
    m = seq.states.shape[1]
    nbytes = m * np.dtype(t).itemsize
    vec = rows[:, :nbytes].copy().view(t)
    ints = rows[:, nbytes:nbytes + INT_BYTES].copy().view(np.uint32)  # head_r, head_v, status, adapt, counters
    heads = ints[:, :2].astype(np.int64)
    stat = ints[:, [2] + list(range(4, INT_BYTES // 4))]
    sizes = state_sizes(dm)
    offs = np.cumsum([0] + [sizes[f] for f in LAYOUT])
    if delay_len:
        # the C's circular buffers in the reference's shift order
        for j, f in enumerate(("bank_r", "bank_v")):
            o = offs[LAYOUT.index(f)]
            idx = o + (heads[:, j:j + 1] + np.arange(delay_len)) % delay_len
            vec[:, o:o + delay_len] = np.take_along_axis(vec, idx, axis=1)
    itype = np.uint32 if t == np.float32 else np.uint64
    same = (vec.view(itype) == seq.states.view(itype)) | (np.isnan(vec) & np.isnan(seq.states))
    bad = ~same.all(axis=1) | (stat != seq.status).any(axis=1)
    if not bad.any():
        return None
    k = int(np.argmax(bad))
    if not same[k].all():
        i = int(np.argmin(same[k]))
        j = int(np.searchsorted(offs, i, side="right") - 1)
        return Mismatch(seq.name, k - 1, LAYOUT[j], i - int(offs[j]), _hexbits(seq.states[k, i]), _hexbits(vec[k, i]))
    j = int(np.argmax(stat[k] != seq.status[k]))
    return Mismatch(seq.name, k - 1, STATUS_FIELDS[j], 0, _hexbits(seq.status[k, j]), _hexbits(stat[k, j]))


def run_matrix(design, directory, precision, seqs, compiler_names=None, flag_sets=None, workdir=None):
    """[{compiler, version, flags, ok, mismatch or error}] for every compiler x flag set."""
    found = compilers()
    names = compiler_names or [c for c in ("gcc", "zig", "clang") if c in found]
    for c in names:
        if c not in found:
            raise YkgenError(f"--cc {c}: not found (known: gcc, clang, zig; found: {', '.join(found) or 'none'})")
    if not names:
        raise YkgenError("no C compiler found for the matrix (gcc, clang, or pip install ziglang)")
    directory = Path(directory).resolve()
    name = design.name
    dm = _dims((directory / f"{name}.h").read_text(), name.upper())
    from ..design.assembly import coefficients
    delay_len = delay_length(coefficients(design)["basis"])
    rows = []
    for c in names:
        ver = version(found[c])
        for i, flags in enumerate(flag_sets or DEFAULT_FLAGS):
            wd = Path(workdir) / f"{c}-{i}"
            exe, err = build(found[c], flags, directory, name, wd)
            row = {"compiler": c, "version": ver, "flags": flags, "ok": False, "mismatch": None, "error": err}
            if exe is not None:
                mm = None
                for seq in seqs:
                    mm = replay(exe, seq, dm, precision, delay_len, wd)
                    if mm:
                        break
                row["ok"], row["mismatch"] = mm is None, (mm.__dict__ if mm else None)
            rows.append(row)
    return rows


def markdown(rows):
    lines = ["| compiler | flags | result |", "|---|---|---|"]
    for r in rows:
        if r["error"]:
            res = f"does not build: {r['error'][:80]}"
        elif r["ok"]:
            res = "identical"
        else:
            m = r["mismatch"]
            res = (f"MISMATCH: {m['run']}, " + ("after init" if m["sample"] < 0 else f"after update {m['sample']}")
                   + f", '{m['field']}'[{m['index']}]: reference {m['reference']}, C {m['c']}")
        lines.append(f"| {r['compiler']} ({r['version'][:40]}) | `{r['flags']}` | {res} |")
    return "\n".join(lines)
