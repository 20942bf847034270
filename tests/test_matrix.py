"""The emitted C keeps its bits under every compiler and flag set of the default matrix, and
the matrix sees it when they do not (a build that fuses multiply-adds, an old runtime)."""
import os
import shutil
import subprocess

import pytest

from ykgen.design import assembly as D
from ykgen.codegen import emit, matrix

SHORT = {"name": "mx", "scenarios.q.segments": [[35.0, 70.0]], "scenarios.q.duration_s": 0.5}


def _host_has_fma():
    if not shutil.which("gcc"):
        return False
    p = subprocess.run(["gcc", "-march=native", "-dM", "-E", "-x", "c", "/dev/null"], capture_output=True, text=True)
    return "__FMA__" in p.stdout


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = D.load_design("strut", SHORT)
    out = tmp_path_factory.mktemp("mx") / "gen"
    emit.generate(d, out)
    dm = {k: v for k, v in matrix._dims((out / "mx.h").read_text(), "MX").items()}
    seqs = matrix.record(d, d.precision, dm, ["q"], 1, 600)
    return d, out, seqs, tmp_path_factory.mktemp("mxw")


def test_every_build_of_the_default_matrix_is_bit_exact(setup):
    d, out, seqs, wd = setup
    found = matrix.compilers()
    assert "gcc" in found and "zig" in found  # the test extras and the machine provide both
    rows = matrix.run_matrix(d, out, d.precision, seqs, ["gcc", "zig"], None, wd / "all")
    assert len(rows) == 2 * len(matrix.DEFAULT_FLAGS)
    assert all(r["ok"] for r in rows), matrix.markdown(rows)


@pytest.mark.skipif(not _host_has_fma() and not os.environ.get("YKGEN_REQUIRE_FMA"),
                    reason="the host has no fused multiply-add to fuse with")
def test_the_matrix_sees_fused_multiply_adds(setup, tmp_path):
    # CI's x86-64 machines have FMA3: .ci/run sets YKGEN_REQUIRE_FMA so that this runs there
    assert _host_has_fma(), "YKGEN_REQUIRE_FMA is set but gcc -march=native has no __FMA__"
    d, out, seqs, wd = setup
    rows = matrix.run_matrix(d, out, d.precision, seqs, ["zig"], ["-std=c99 -O2 -march=native -ffp-contract=fast"],
                             wd / "fast")
    assert not rows[0]["ok"] and rows[0]["mismatch"] is not None and not rows[0]["error"]
    # the runtime as it was before its pair update was written as two additions: gcc's
    # vectorizer fuses it into vfmaddsub at -O3 with FMA, -ffp-contract=off notwithstanding
    old = tmp_path / "old"
    shutil.copytree(out, old)
    rt = (old / "ykrt.h").read_text()
    fixed = "        const ykrt_real nim = -im[i];\n        ykrt_real ne = re[i] * xe + im[i] * xo;\n" \
            "        ykrt_real no = re[i] * xo + nim * xe;"
    assert fixed in rt
    (old / "ykrt.h").write_text(rt.replace(fixed, "        ykrt_real ne = re[i] * xe + im[i] * xo;\n"
                                                  "        ykrt_real no = re[i] * xo - im[i] * xe;"))
    rows = matrix.run_matrix(d, old, d.precision, seqs, ["gcc"], ["-std=c99 -ffp-contract=off -O3 -march=native",
                                                                  "-std=c99 -ffp-contract=off -O2"], wd / "old")
    assert not rows[0]["ok"] and rows[1]["ok"], matrix.markdown(rows)


def test_fast_math_is_refused_at_compile_time(setup):
    d, out, seqs, wd = setup
    rows = matrix.run_matrix(d, out, d.precision, seqs, ["gcc"], ["-std=c99 -O2 -ffast-math"], wd / "ffm")
    assert rows[0]["error"] and "-ffast-math" in rows[0]["error"]
