"""Every figure the README and docs quote against a fresh run of the source that produces it
(benchmarks/figures.py), by the rule the pages state: at most one unit of the quoted number's
last digit apart."""
import pytest

from conftest import FIGURES as F


def test_the_rule_is_one_unit_of_the_last_digit():
    assert F.agrees("-32.47", -32.4651) and F.agrees("-32.47", -32.48)
    assert not F.agrees("-32.47", -32.4799 - 0.0002) and not F.agrees("-32.47", -32.45)
    assert F.agrees("8 400 750", 8400750) and not F.agrees("8 400 750", 8400752)
    assert F.agrees("3", 2.1) and not F.agrees("3", 1.9)
    assert F.agrees("1e-3", 0.0015) and not F.agrees("1e-3", 0.0025)
    assert F.line_agrees("| 35, 70 | -32.47 dB |", "| 35, 70 | -32.466 dB |")
    assert not F.line_agrees("| 35, 70 | -32.47 dB |", "| 35, 70 | -32.47 dB at |")
    assert F.line_agrees("a 1 / 2", "a 1 / 2 / 3 b", prefix=True)
    assert not F.line_agrees("a 1 / 2", "a 1 / 5 / 3 b", prefix=True)
    # the digits of a name are text: case2 is not case1 give or take one unit
    assert not F.line_agrees("scenario case2 (strut):", "scenario case1 (strut):")
    assert F.line_agrees("x0.95 on rv32imac: 1.5 dB", "x0.95 on rv32imac: 1.54 dB")


def test_tags_and_blocks_are_found_and_a_disagreement_is_reported(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text(
        "gamma 0.880<!--f:src:a.0.b--> and 4.31<!--f:src--> dB\n\n<!--out:src-->\n\n"
        "    $ cmd\n    x 1.50 y\n    ...\n    z 2 / 3 ...\n\ntext\n")
    tags, blocks = F.parse(tmp_path)
    assert [(t[1], t[2], t[3]) for t in tags] == [("0.880", "src", "a.0.b"), ("4.31", "src", None)]
    assert blocks == [("README.md", "src", ["x 1.50 y", "z 2 / 3 ..."])]
    text, doc = "the peak 4.31 dB\nx 1.504 y\nz 2 / 3 / 4\n", {"a": [{"b": 0.8804}]}
    assert F.check_source("src", text, doc, tmp_path) == []
    assert len(F.check_source("src", text, {"a": [{"b": 0.8825}]}, tmp_path)) == 1
    assert len(F.check_source("src", "the peak 4.33 dB\nx 1.52 y\nz 2 / 5\n", doc, tmp_path)) == 3
    # --update writes the fresh numbers back, with the quoted digits
    F.update_source("src", "x 1.534 y\nz 2 / 3 / 4\n", {"a": [{"b": 0.8861}]}, tmp_path)
    page = (tmp_path / "README.md").read_text()
    assert "gamma 0.886<!--f:src:a.0.b-->" in page and "    x 1.534 y\n" in page


def test_every_tag_names_a_known_source():
    tags, blocks = F.parse()
    assert len(tags) + len(blocks) > 20
    assert {t[2] for t in tags} | {b[1] for b in blocks} <= set(F.SOURCES)


@pytest.mark.parametrize("src", sorted(F.SOURCES))
def test_quoted_figures_agree_with_a_fresh_run(src, figure_source):
    text, doc = figure_source(src)
    bad = F.check_source(src, text, doc)
    assert not bad, "\n".join(bad)
