"""The RTL soft-core target: the regulator on VexRiscv simulated by Verilator, bit for bit
against the reference, its cycles beside the emulator's estimate; and, without Verilator, a
clear refusal that leaves the other targets working."""
import os

import pytest

from ykgen import design as D
from ykgen.cli import main
from ykgen.targets import rtl

# CI installs Verilator and the Verilog (.ci/run sets YKGEN_REQUIRE_RTL): there it must run
needs_rtl = pytest.mark.skipif(rtl.missing() is not None and not os.environ.get("YKGEN_REQUIRE_RTL"),
                               reason=f"RTL target not available: {rtl.missing()}")


@needs_rtl
def test_rtl_cycles_bit_exact_and_calibrated(figure_source):
    """The docs' figures: every command on the RTL equals the reference's as bits, the cycles
    are of the estimate's order, and one factor brings the estimate within 15 % of every
    sample's cycles on the RTL."""
    doc = figure_source("rtl-strut")[1]["rtl"]
    assert doc["bit_exact"] and doc["samples"] == 20, doc["mismatch"]
    assert 0.5 < doc["cycles_median"] / doc["estimate_median"] < 2.0
    assert doc["calibrated_error"] < 0.15 and doc["calibrated_error"] < doc["uncalibrated_error"]
    assert doc["rtl_cpi"] > 1.0


@needs_rtl
def test_rtl_runs_the_q31_regulator_bit_exact(figure_source):
    """The fixed-point firmware on the same core: every command word the integer reference's,
    and the calibration of the estimate against the RTL measured for that code too."""
    doc = figure_source("rtl-q31")[1]["rtl"]
    assert doc["precision"] == "q31"
    assert doc["bit_exact"] and doc["samples"] == 20, doc["mismatch"]
    assert doc["calibrated_error"] < 0.15 and doc["rtl_cpi"] > 1.0


def test_without_verilator_the_rtl_target_says_what_is_missing(monkeypatch, capsys):
    monkeypatch.setattr(rtl.shutil, "which", lambda name: None)
    assert main(["size", "strut", "--target", "vexriscv-rtl"]) == 2
    err = capsys.readouterr().err
    assert "Verilator is not installed (Debian: apt-get install verilator)" in err and "Traceback" not in err
    assert main(["size", "--list-targets"]) == 0
    assert "vexriscv-rtl" in capsys.readouterr().out
