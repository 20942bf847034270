"""What reaches the generated text: the prefix is refused where it would give wrong C or shadow
another header, nothing else is pasted unchecked, and regulators with related names live in
one program beside every header of the C library."""
import re
import subprocess
import sys

import control
import pytest

from ykgen import config
from ykgen.design import assembly as D
from ykgen.codegen import emit
from ykgen.cli import main
from ykgen.errors import YkgenError

REFUSED = {
    "ykrt": "runtime's namespace", "ykrt_x": "runtime's namespace", "YKRT": "lowercase", "REG": "lowercase",
    "Reg": "lowercase", "int8": "int8_t", "uint32": "uint32_t", "int64": "int64_t", "intptr": "intptr_t",
    "uintmax": "uintmax_t", "size": "size_t", "stdint": "<stdint.h>", "math": "<math.h>", "stdio": "<stdio.h>",
    "string": "<string.h>", "main": "<main.h>", "arm_math": "<arm_math.h>", "_": "lowercase", "_x": "lowercase",
    "x_": "reserved", "a__b": "reserved", "static": "C keyword", "reg_real": "reg_real_t",
    "reg_clear": "reg_clear_status", "1abc": "lowercase", "caf\u00e9": "lowercase", "a" * 33: "longer than 32",
    "a-b": "lowercase", "a b": "lowercase", "": "non-empty",
}


@pytest.mark.parametrize("prefix", REFUSED)
def test_a_prefix_that_would_give_wrong_c_is_refused(tmp_path, capsys, prefix):
    out = tmp_path / "gen"
    assert main(["generate", "strut", "-o", str(out), "--prefix", prefix]) == 2
    err = capsys.readouterr().err
    assert REFUSED[prefix] in err and "--prefix" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_the_plant_name_cannot_inject_c():
    G = control.tf([0, 1], [1, -0.5], 1 / 2000)
    with pytest.raises(YkgenError, match="plant name"):
        D.from_model(G, name="evil */ int injected_global = 42; /*")
    d = D.from_model(G, name="bench 3, axis-x")
    d.plant.name = "evil */ int injected_global = 42; /*"  # past the check: the renderer refuses it
    with pytest.raises(YkgenError, match="refusing to paste"):
        emit.render(d)


def test_every_identifier_in_the_header_carries_the_prefix():
    """So the clash rules above are complete: every name the header defines is NAME_x or
    NAME_X (or the guard), and the endings that make another regulator's names are refused."""
    h = emit.render(D.load_design("strut", {"name": "reg"}))["reg.h"]
    h = re.sub(r"/\*.*?\*/", " ", h, flags=re.S)
    h = re.sub(r"#(ifdef|ifndef|endif|if|include).*", " ", h)
    defined = set(re.findall(r"#define (\w+)", h)) | set(re.findall(r"\b(\w+)\s*\(", h)) | \
        set(re.findall(r"typedef .*?(\w+);", h)) | set(re.findall(r"} (\w+);", h))
    defined -= {"defined", "if", "for", "while", "sizeof", "return", "extern"}
    ours = {n for n in defined if n.startswith("reg_") or n.startswith("REG_")}
    assert defined == ours, defined - ours
    # a clash between prefixes p and p_x needs an identifier p_x_y with y also a suffix
    clashing = set()
    for stem in ("reg_", "REG_"):
        suffixes = {n[4:] for n in ours if n.startswith(stem)}
        for s in suffixes:
            parts = s.split("_")
            clashing |= {"_".join(parts[:i]).lower() for i in range(1, len(parts)) if "_".join(parts[i:]) in suffixes}
    assert "real" in clashing and "clear" in clashing  # the rule finds the two known clashes
    assert {"_" + c for c in clashing} <= set(config.CLASHING_ENDINGS), clashing


def test_related_names_and_every_c_header_in_one_program(tmp_path):
    names = ["reg", "reg_b", "reg2", "regb", "config"]
    dirs = []
    for n in names:
        out = tmp_path / n
        emit.generate(D.load_design("strut", {"name": n}), out)
        dirs.append(out)
    headers = sorted(config.SYSTEM_HEADERS & set("""assert complex ctype errno fenv float inttypes iso646
        limits locale math setjmp signal stdarg stdbool stddef stdint stdio stdlib string tgmath time wchar
        wctype""".split()))
    body = "".join(f"#include <{h}.h>\n" for h in headers) + "".join(f'#include "{n}.h"\n' for n in names)
    body += "int main(void) {\n" + "".join(f"    static {n}_t s_{n};\n" for n in names)
    body += "".join(f"    {n}_init(&s_{n}); {n}_update(&s_{n}, 0.01f);\n" for n in names)
    body += "    return (" + " + ".join(f"(int)({n}_output(&s_{n}) != {n}_output(&s_{n}))" for n in names) + ");\n}\n"
    (tmp_path / "main.c").write_text(body)
    exe = tmp_path / "prog"
    cmd = ["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off", "-O1"]
    for d in dirs:
        cmd += ["-I", str(d)]
    cmd += [str(tmp_path / "main.c")] + [str(d / f"{d.name}.c") for d in dirs] + ["-o", str(exe), "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert subprocess.run([str(exe)]).returncode == 0
    guards = {re.search(r"#ifndef (\w+)", (d / f"{d.name}.h").read_text()).group(1) for d in dirs}
    assert len(guards) == len(names) and all(g.endswith("_YKGEN_H") for g in guards)


def test_an_empty_prefix_is_refused_not_ignored(tmp_path):
    p = subprocess.run([sys.executable, "-m", "ykgen.cli", "generate", "strut", "-o", str(tmp_path / "g"),
                        "--prefix", ""], capture_output=True, text=True)
    assert p.returncode == 2 and "non-empty" in p.stderr and not (tmp_path / "g").exists()


def test_the_header_states_units_scales_limits_rate_and_flags(tmp_path):
    """The macros a firmware engineer scales by, from the design file's own keys, usable in C."""
    d = D.load_design("strut", {"name": "hm", "plant.output_unit": "N", "plant.input_unit": "um",
                                "actuator.saturation": 7.5, "simulation.adc_full_scale": 5.0,
                                "simulation.dac_full_scale": 2.5})
    out = tmp_path / "g"
    emit.generate(d, out)
    (tmp_path / "m.c").write_text("""#include <stdio.h>
#include <string.h>
#include "hm.h"
int main(void) {
    static hm_t s; int k; float worst = 0.0f;
    hm_init(&s);
    for (k = 0; k < 4000; ++k) {
        float u = hm_output(&s);
        if (u > worst) { worst = u; } if (-u > worst) { worst = -u; }
        hm_update(&s, (k % 50 < 25) ? 4.0f : -4.0f);
    }
    printf("%s %s %g %g %g %g %g %s %d\\n", HM_Y_UNIT, HM_U_UNIT, (double)HM_Y_FULL_SCALE, (double)HM_U_FULL_SCALE,
           (double)HM_COMMAND_LIMIT, HM_SAMPLE_RATE_HZ * HM_SAMPLE_PERIOD_S, (double)HM_MEASUREMENT_LIMIT,
           HM_REQUIRED_CFLAGS, worst <= HM_COMMAND_LIMIT);
    return 0;
}
""")
    exe = tmp_path / "m"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-I", str(out), str(tmp_path / "m.c"), str(out / "hm.c"),
                    "-o", str(exe)], check=True)
    words = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert words[:5] == ["N", "um", "5", "2.5", "7.5"]
    assert float(words[5]) == 1.0 and words[6] == "5"  # the limit defaults to the ADC's full scale
    assert " ".join(words[7:-1]) == "-std=c99 -ffp-contract=off" and words[-1] == "1"
